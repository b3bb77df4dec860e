"""The numbers that set no shape are data of the compiled programs (run.RUNTIME, issue 37): the
episode budget, the stopping rule's patience and the reference cadence (and eval_every where the
stopping rule does not read the evaluations). Configurations that differ only in them share one
compiled program, and that program gives, bit for bit, what a program with the same numbers
compiled in as constants gives (the programs before issue 37: run_chunk with nums=None)."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.sharding import PartitionSpec as P

from aerojax import env, grid, run, schedule, stopping, train
from aerojax.learners import pg

PG = run.TrainConfig(episodes=20, chunk=10, stop_return="discounted", eval_every=10, eval_runs=2,
                     stop=stopping.StopRule(window=10, patience=5, delta=1e9, delta_mode="absolute"))
"""A small policy-gradient training whose stopping rule fires at W + P (no window improves by 1e9);
the shapes of test_train's CFG and tests/trainings.py's PG, so the shared programs are theirs."""
SAC = dataclasses.replace(run.preset("sac"), episodes=4, chunk=2, eval_every=2, eval_runs=2,
                          spec=env.EpisodeSpec(duration=10.0),
                          stop=stopping.StopRule(window=2, patience=2),
                          sac=run.SacConfig(sac_buffer=300, sac_warmup=50, sac_batch=32))


@functools.lru_cache(maxsize=8)
def _constants_chunk(cfg, devices, critic, learner):
    """The chunk program with every number a compile-time constant of cfg (nums=None)."""
    body = jax.vmap(functools.partial(train.run_chunk, cfg, critic=critic, learner=learner))
    return jax.jit(jax.shard_map(body, mesh=schedule.make_mesh(devices), in_specs=P("runs"), out_specs=P("runs"),
                                 check_vma=False))


@functools.lru_cache(maxsize=8)
def _constants_eval(cfg, devices):
    def one(s):
        ev = train.evaluate_policy(cfg, s.params["actor"], s.hyper)
        return train.eval_decide(cfg, s, ev), ev
    return jax.jit(jax.shard_map(jax.vmap(one), mesh=schedule.make_mesh(devices), in_specs=P("runs"),
                                 out_specs=P("runs"), check_vma=False))


def _assert_same(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("episodes", [3, 40, 20_000])
def test_the_decay_is_optax_linear_schedule_bit_for_bit_with_a_constant_or_a_traced_budget(episodes):
    kappa = jnp.float32(3e-4)
    counts = jnp.arange(episodes + 3, dtype=jnp.int32)
    want = jax.jit(jax.vmap(optax.linear_schedule(kappa, 0.0, episodes)))(counts)
    constant = jax.jit(jax.vmap(pg.linear_decay(kappa, episodes)))(counts)
    traced = jax.jit(lambda e: jax.vmap(pg.linear_decay(kappa, e))(counts))(jnp.int32(episodes))
    np.testing.assert_array_equal(constant, want)
    np.testing.assert_array_equal(traced, want)
    # the horizon's rate is 0 to float32 rounding (count / episodes is not always exactly 1)
    assert abs(float(want[episodes])) <= 1e-7 * float(kappa) and float(want[0]) == float(kappa)


def test_the_program_configuration_keeps_every_shape_and_drops_only_the_numbers():
    cfg = dataclasses.replace(PG, episodes=123, ref_every=7,
                              stop=dataclasses.replace(PG.stop, patience=9, delta=0.25, delta_mode="spread"))
    assert run.program_config(cfg) == run.program_config(PG)
    nums = run.numbers(cfg)
    assert nums == {"episodes": 123, "patience": 9, "ref_every": 7, "delta": 0.25, "delta_mode": 2, "stop_return": 0}
    # the return the rule reads is data too, but for the evaluations' reading (its buffer)
    assert run.program_config(dataclasses.replace(PG, stop_return="undiscounted")) == run.program_config(PG)
    assert run.numbers(dataclasses.replace(PG, stop_return="undiscounted"))["stop_return"] == 1
    assert nums["delta"].dtype == np.float32 and nums["delta_mode"].dtype == np.int32
    assert [run.numbers(dataclasses.replace(PG, stop=dataclasses.replace(PG.stop, delta_mode=m)))["delta_mode"]
            for m in stopping.MODES] == [0, 1, 2]
    # the training programs do not read eval_runs (the evaluation's) nor, for policy-gradient runs,
    # the SAC settings: one chunk program for all of them; the evaluation's key keeps eval_runs
    apart = dataclasses.replace(PG, eval_runs=3, sac=SAC.sac)
    assert run.train_program_config(apart) == run.train_program_config(PG)
    assert schedule.chunk_program(apart, 2)[0] is schedule.chunk_program(PG, 2)[0]
    assert run.train_program_config(apart, "sac") != run.train_program_config(PG, "sac")
    assert run.program_config(apart) != run.program_config(PG)
    for other in (dataclasses.replace(PG, chunk=5), dataclasses.replace(PG, stop=dataclasses.replace(PG.stop, window=6)),
                  dataclasses.replace(PG, gamma=0.99), dataclasses.replace(PG, eval_runs=3)):
        assert run.program_config(other) != run.program_config(PG)
    ev = dataclasses.replace(PG, stop_return="eval", stop=stopping.StopRule(20, 20), eval_every=10)
    # with stop_return eval the evaluations' window W / eval_every sizes a buffer: eval_every stays
    assert run.program_config(dataclasses.replace(ev, eval_every=5)) != run.program_config(ev)
    assert run.program_config(dataclasses.replace(ev, episodes=60)) == run.program_config(ev)


def _chunks(cfg, runs, learner, critic, n):
    """(the shared program's states and outputs, the constants program's) over n chunks."""
    shared, _ = schedule.chunk_program(cfg, 2, critic, learner)
    const = _constants_chunk(cfg, 2, critic, learner)
    host = schedule.init_host_state(cfg, runs, 2)
    a = schedule.shard(jax.tree.map(np.copy, host), cfg, 2)
    b = schedule.shard(jax.tree.map(np.copy, host), cfg, 2)
    got = []
    for _ in range(n):
        a, oa = shared(a, run.numbers(cfg))
        b, ob = const(b)
        got.append((jax.tree.map(np.asarray, a), np.asarray(oa), jax.tree.map(np.asarray, b), np.asarray(ob)))
    return got, shared


@pytest.mark.slow
def test_configurations_that_differ_in_numbers_share_one_program_with_the_constants_results():
    """Two budgets, patiences, reference cadences, thresholds, units of the threshold and returns the
    rule reads, a grid over gamma, both algorithms: one
    compiled chunk program per algorithm, and every state and output equal to the program with
    the numbers as constants, through the budget's end and early stops."""
    runs = grid.grid(["baseline"], [1e-3, 1e-4], 1, settings=[{"gamma": 0.99}, {"gamma": 0.999}])
    other = dataclasses.replace(PG, episodes=15, ref_every=3, eval_every=5, stop_return="undiscounted",
                                stop=dataclasses.replace(PG.stop, patience=3, delta=2e9, delta_mode="spread"))
    sizes, both = [], []
    for cfg in (PG, other):
        got, shared = _chunks(cfg, runs, "pg", True, 2)
        for a, oa, b, ob in got:
            _assert_same(a, b)
            np.testing.assert_array_equal(oa, ob)
        sizes.append(shared._cache_size())
        both.append(got)
    assert schedule.chunk_program(PG, 2)[0] is schedule.chunk_program(other, 2)[0]
    assert sizes[1] == sizes[0]  # the second configuration compiled nothing
    final = got[-1][0]
    assert set(np.asarray(final.reason)) == {train.EARLY_STOP}  # patience 3 of `other` fired (not PG's 5)
    assert np.all(np.asarray(final.stop.stop_episode) == 10 + 3)
    # and the reference cadence 3 (not PG's 400) drew new references: the runs' returns differ from PG's
    assert not np.array_equal(got[0][1][:, 3:8], both[0][0][1][:, 3:8])
    reinforce = grid.grid(["reinforce"], [1e-3], 2)
    for a, oa, b, ob in _chunks(PG, reinforce, "pg", False, 2)[0]:
        _assert_same(a, b)
        np.testing.assert_array_equal(oa, ob)


@pytest.mark.slow
def test_a_budget_ends_every_run_where_the_data_says():
    """The budget is read from the data: 15 episodes stop every run at 15 (BUDGET), in the middle of
    the second chunk of 10, in the program compiled for 20, and the learning rate has decayed to
    0 by then."""
    cfg = dataclasses.replace(PG, episodes=15, eval_every=0, stop=dataclasses.replace(PG.stop, patience=100))
    runs = grid.grid(["baseline"], [1e-3], 2)
    got, _ = _chunks(cfg, runs, "pg", True, 2)
    s = got[-1][0]
    assert np.all(np.asarray(s.reason) == train.BUDGET) and np.all(np.asarray(s.stop.stop_episode) == 15)
    count = np.asarray(jax.tree.leaves(s.opt_actor)[0])  # optax's update count of each run
    lr = pg.linear_decay(jnp.float32(1e-3), 15)(count[0])
    assert int(count[0]) == 15 and abs(float(lr)) <= 1e-10


@pytest.mark.slow
def test_sac_and_the_evaluation_stopping_rule_give_the_constants_results():
    """SAC's chunks (reference cadence from the data) and the periodic evaluation with
    stop_return eval (its patience P / eval_every from the data): bit for bit the constants'."""
    runs = grid.grid(["sac"], [3e-4], 2)
    for a, oa, b, ob in _chunks(SAC, runs, "sac", True, 2)[0]:
        _assert_same(a, b)
        np.testing.assert_array_equal(oa, ob)
    ev = dataclasses.replace(PG, stop_return="eval", eval_every=5, chunk=5, stop=stopping.StopRule(5, 10, 1e9, "absolute"))
    runs = grid.grid(["baseline"], [1e-3], 2)
    shared, const = schedule.eval_program(ev, 2), _constants_eval(ev, 2)
    program, _ = schedule.chunk_program(ev, 2)
    s = schedule.shard(schedule.init_host_state(ev, runs, 2), ev, 2)
    for _ in range(3):
        s, _ = program(s, run.numbers(ev))
        host = jax.tree.map(np.asarray, s)
        a, ea = shared(schedule.shard(jax.tree.map(np.copy, host), ev, 2), np.asarray(True), run.numbers(ev))
        b, eb = const(schedule.shard(jax.tree.map(np.copy, host), ev, 2))
        _assert_same(a, b)
        np.testing.assert_array_equal(np.asarray(ea), np.asarray(eb))
        s = a
    assert np.all(np.asarray(s.reason) == train.EARLY_STOP)  # window 1 + patience 2 evaluations: at episode 15


@pytest.mark.slow
def test_the_draw_and_the_evaluation_are_shared_by_what_they_read_and_give_the_whole_programs_bits():
    """The init is two programs, the networks' draw keyed by cfg.net alone and the rest; the
    evaluation with stop_return discounted reads only the actors, keyed by run.eval_program_config.
    Configurations that differ in the chunk, the stopping rule and the learner share both, and
    both give what the programs over the whole configuration give (the init in one jit, the
    evaluation of the whole state), bit for bit, with traced initial scalars and gamma."""
    other = dataclasses.replace(PG, chunk=5, stop=stopping.StopRule(window=3, patience=3))
    assert schedule.eval_program(PG, 2) is schedule.eval_program(other, 2)
    assert schedule.eval_program(PG, 2) is schedule.eval_program(dataclasses.replace(SAC, stop_return="discounted",
                                                                                     net=PG.net, spec=PG.spec), 2)
    assert schedule.eval_program(PG, 2) is not schedule.eval_program(dataclasses.replace(PG, eval_runs=3), 2)
    runs = grid.grid(["baseline"], [1e-3], 1, settings=[{"log_std_init": -0.5, "actor_out_gain": 0.1},
                                                        {"gamma": 0.9}])
    for cfg in (PG, other):
        seeds, hyper, _ = train.run_specs(runs, 2, cfg)
        host = schedule.init_host_state(cfg, runs, 2)
        whole = jax.jit(functools.partial(train.init_state, cfg))
        for i in range(2):
            _assert_same(jax.tree.map(lambda x: x[i], host), whole(seeds[i], jax.tree.map(lambda x: x[i], hyper)))
        s = schedule.shard(host, cfg, 2)  # the drawn actors: the evaluation's bits do not need trained ones
        _, ev = schedule.eval_program(cfg, 2)(s, np.asarray(True), run.numbers(cfg))
        np.testing.assert_array_equal(np.asarray(ev), np.asarray(_constants_eval(cfg, 2)(s)[1]))


def test_a_grids_delta_stays_the_runs_own_and_the_stored_hyper_comes_back():
    """with_numbers fills in only the RUNTIME values a run does not carry: a run whose grid sets
    delta keeps it (the configuration's is the others'); without_numbers gives back the Hyper the
    state was stored with."""
    from flax import struct

    @struct.dataclass
    class State:
        hyper: run.Hyper

    nums = run.numbers(PG)
    for own in (None, np.float32(7.0)):
        s = State(run.Hyper(kappa=np.float32(1e-3), w_baseline=np.float32(1.0), delta=own))
        h = run.with_numbers(s, nums).hyper
        assert float(h.delta) == (1e9 if own is None else 7.0)
        assert (int(h.episodes), int(h.patience), int(h.delta_mode)) == (20, 5, stopping.MODES.index("absolute"))
        assert run.without_numbers(run.with_numbers(s, nums), s).hyper is s.hyper
    assert run.with_numbers(s, None) is s
