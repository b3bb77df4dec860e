import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from aerojax import compensators, env, evaluate, grid, networks, rollout, run, schedule, stopping, sweep, train
from aerojax.learners import pg

QUIET = sweep.HostConfig(progress=False)

CFG = run.TrainConfig(episodes=40, chunk=10, stop_return="discounted",
                        stop=stopping.StopRule(window=10, patience=10, delta=5.0, delta_mode="absolute"))
RUNS = grid.grid(["baseline", "reinforce"], [1e-3, 1e-4], 1)


def _params(state, i):
    return jax.tree.map(lambda x: np.asarray(x)[i], state.params)


def _assert_trees_close(a, b, **kw):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, **kw)


@pytest.mark.slow
def test_a_sweep_equals_its_runs_trained_one_by_one():
    st, prog, summ = sweep.run(CFG, RUNS, devices=2, host=QUIET)
    for i, r in enumerate(RUNS):
        st1, prog1, summ1 = sweep.run(CFG, [r], devices=1, host=QUIET)
        # identical programs up to the batch size: equal to float32 rounding (see README, determinism)
        np.testing.assert_allclose(prog.history[i], prog1.history[0], rtol=2e-5, atol=1e-4)
        _assert_trees_close(_params(st, i), _params(st1, 0), rtol=1e-4, atol=1e-5)
        assert summ[i]["stop_episode"] == summ1[0]["stop_episode"]


@pytest.mark.slow
def test_chunk_size_does_not_change_results():
    _, a, _ = sweep.run(CFG, RUNS[:2], devices=2, host=QUIET)
    _, b, _ = sweep.run(run.TrainConfig(**{**CFG.__dict__, "chunk": 20}), RUNS[:2], devices=2, host=QUIET)
    np.testing.assert_array_equal(a.history, b.history)


@pytest.mark.slow
def test_runs_that_differ_only_in_learning_rate_differ():
    runs = grid.grid(["baseline"], [1e-3, 1e-5], 1)
    st, prog, _ = sweep.run(CFG, runs, devices=2, host=QUIET)
    ret = prog.history[:, :, 0]
    assert ret[0, 0] == ret[1, 0]  # same seed: same networks, same first episode
    assert not np.allclose(ret[0, 5:20], ret[1, 5:20])
    actor = [_params(st, i)["actor"] for i in range(2)]
    init = sweep.init_states(CFG, runs, 2)[0]
    moved = [max(float(np.max(np.abs(np.asarray(a) - np.asarray(b)[i])))
                 for a, b in zip(jax.tree.leaves(actor[i]), jax.tree.leaves(init.params["actor"])))
             for i in range(2)]
    assert moved[0] > 10 * moved[1] > 0, moved


@pytest.mark.slow
def test_a_stopped_run_is_frozen_while_the_others_go_on():
    program, _ = schedule.chunk_program(CFG, 2)
    state, _ = sweep.init_states(CFG, RUNS, 2)
    nums = run.numbers(CFG)
    state, _ = program(state, nums)
    frozen = state.replace(reason=state.reason.at[1].set(train.EARLY_STOP))
    before = jax.tree.map(np.asarray, frozen)
    after, outs = program(frozen, nums)
    outs = np.asarray(outs)
    for x, y in zip(jax.tree.leaves(jax.tree.map(lambda v: v[1], before)),
                    jax.tree.leaves(jax.tree.map(lambda v: np.asarray(v)[1], after))):
        np.testing.assert_array_equal(x, y)
    assert np.all(np.isnan(outs[1])) and np.all(np.isfinite(outs[0]))
    assert int(after.episode[0]) == 20 and int(after.episode[1]) == 10


@pytest.mark.slow
def test_early_stopping_ends_runs_and_the_program():
    cfg = run.TrainConfig(**{**CFG.__dict__, "episodes": 200, "stop": stopping.StopRule(10, 10, 1e9, "absolute")})
    st, prog, summ = sweep.run(cfg, RUNS, devices=2, host=QUIET)
    assert all(s["stop_reason"] == "early_stop" and s["stop_episode"] == 20 for s in summ)
    assert prog.next_chunk == 2  # the host loop ended once every run had stopped
    assert np.all(np.isfinite(prog.history[:, :20, 0])) and np.all(np.isnan(prog.history[:, 20:, 0]))


@pytest.mark.slow
def test_the_chunk_compiles_once():
    program, _ = schedule.chunk_program(CFG, 2)
    state, _ = sweep.init_states(CFG, RUNS, 2)
    state, _ = program(state, run.numbers(CFG))
    size = program._cache_size()
    for _ in range(3):
        state, _ = program(state, run.numbers(CFG))
    assert program._cache_size() == size  # later chunks reuse the first compilation


@pytest.mark.slow
def test_baseline_learns_to_cut_the_fl_steady_error():
    """300 episodes of REINFORCE-with-baseline at lr 1e-4 on the paper's task."""
    cfg = run.TrainConfig(chunk=10)  # default horizon and stopping; 30 chunks only (test_cli's programs)
    st, prog, _ = sweep.run(cfg, grid.grid(["baseline"], [1e-4], 1), devices=1, host=QUIET, max_chunks=30)
    ret = prog.history[0, :300, 0]
    assert ret[-50:].mean() > ret[:50].mean() + 20.0, (ret[:50].mean(), ret[-50:].mean())
    actor = jax.tree.map(lambda x: np.asarray(x)[0], st.params["actor"])
    ev = evaluate.evaluate(evaluate.EvalConfig(runs=10), {
        "fl": (compensators.zero_compensator, None),
        "fl_rl": (lambda p, obs: networks.d_hat_deploy(cfg.net, p, obs), actor)})
    fl, rl = ev["fl"]["rmse_steady"].mean(), ev["fl_rl"]["rmse_steady"].mean()
    assert rl < 0.7 * fl, (rl, fl)
    # the periodic deterministic evaluation (episodes 0 and 200 of the 300) sees the same learning
    k = train.EVAL_OUTPUTS.index("eval_steady_rmse")
    assert prog.evals[0, 1, k] < 0.8 * prog.evals[0, 0, k], prog.evals[0, :, k]


@pytest.mark.slow
def test_the_periodic_evaluation_is_the_mean_policy_on_fixed_conditions():
    """Evaluation 0 (before training) equals an independent computation: the deterministic
    policy of the initial parameters on the eval_runs fixed initial states, G_0 discounted in
    float64 numpy, the plain sum, the steady RMSE at the control instants. Chunking does not
    change the evaluations."""
    # W + P = 50 > 40: no run stops (CFG's window, so CFG's chunk program)
    cfg = run.TrainConfig(**{**CFG.__dict__, "eval_every": 20, "eval_runs": 3, "stop": stopping.StopRule(10, 40)})
    _, a, summ = sweep.run(cfg, RUNS[:2], devices=2, host=QUIET)
    _, b, _ = sweep.run(run.TrainConfig(**{**cfg.__dict__, "chunk": 20}), RUNS[:2], devices=2, host=QUIET)
    np.testing.assert_array_equal(a.evals, b.evals)
    assert train.eval_episodes(cfg) == (0, 20, 40) and np.all(np.isfinite(a.evals))
    init = sweep.init_states(cfg, RUNS[:2], 2)[0]
    actor = jax.tree.map(lambda x: np.asarray(x)[0], init.params["actor"])
    params = train.env_params(cfg)
    t = np.asarray(rollout.control_times(cfg.spec))

    def independent(d_hat):
        rows = []
        for x0 in np.asarray(train.eval_conditions(cfg)):
            tr = rollout.episode(params, env.init_state(params, jnp.asarray(x0)), d_hat, jnp.zeros(cfg.spec.steps))
            r = np.asarray(tr.reward, np.float64)
            err = np.asarray(tr.error, np.float64)[t >= 10.0]
            rows.append([np.sum(r * 0.999 ** np.arange(r.size)), r.sum(), np.sqrt(np.mean(err ** 2))])
        return np.mean(rows, axis=0)

    np.testing.assert_allclose(a.evals[0, 0], independent(lambda obs, xi: networks.d_hat_deploy(cfg.net, actor, obs)),
                               rtol=1e-4)
    assert summ[0]["final_eval_steady_rmse"] == pytest.approx(float(a.evals[0, -1, 2]))
    # FL alone (the reference line and the progress line's level): the same evaluation with d_hat = 0
    np.testing.assert_allclose(a.fl[0], independent(lambda obs, xi: jnp.zeros(())), rtol=1e-4)
    np.testing.assert_array_equal(a.fl[0], a.fl[1])  # one environment: the same for every run
    assert not np.array_equal(a.fl[0], a.evals[0, 0])  # the untrained policy is not exactly FL alone
    assert summ[0]["fl_eval_steady_rmse"] == pytest.approx(float(a.fl[0, 2]))


@pytest.mark.slow
def test_the_stopping_rule_sees_the_return_it_is_told_to():
    """stop_return = "undiscounted": the rule runs on the logged plain sum of rewards (applying it
    afterwards to that column gives the same stop episodes), which is not the discounted G_0."""
    cfg = run.TrainConfig(**{**CFG.__dict__, "episodes": 60, "stop_return": "undiscounted",
                               "stop": stopping.StopRule(window=10, patience=10, delta=0.01, delta_mode="relative")})
    _, prog, summ = sweep.run(cfg, RUNS, devices=2, host=QUIET)
    col = train.OUTPUTS.index("return_sum")
    for i, s in enumerate(summ):
        full = prog.history[i, :, col]
        assert s["stop_episode"] == (stopping.stop_episode(full[np.isfinite(full)], cfg.stop) or 60)
        g0 = prog.history[i, :, 0]
        ok = np.isfinite(g0)
        assert np.all(full[ok] < g0[ok])  # the plain sum of negative rewards is below G_0 (gamma < 1)


@pytest.mark.slow
def test_the_eval_reading_stops_on_the_periodic_evaluations():
    """stop_return = "eval": the rule sees G_0 of the periodic deterministic evaluations (window
    and patience in evaluations). Each run stops at the evaluation where the rule, applied
    afterwards to the evaluations of the same runs trained without stopping, fires; up to there
    the two trainings are identical (the rule only ends runs)."""
    rule = stopping.StopRule(window=20, patience=20, delta=0.02, delta_mode="relative")
    cfg = run.TrainConfig(**{**CFG.__dict__, "episodes": 100, "eval_every": 10, "eval_runs": 2,
                               "stop_return": "eval", "stop": rule})
    full = run.TrainConfig(**{**cfg.__dict__, "stop": stopping.StopRule(20, 200, 0.02, "relative")})
    _, a, summ = sweep.run(cfg, RUNS, devices=2, host=QUIET)
    _, b, _ = sweep.run(full, RUNS, devices=2, host=QUIET)
    er = train.eval_rule(cfg)
    assert (er.window, er.patience) == (2, 2)
    stops = []
    for i, s in enumerate(summ):
        ev = b.evals[i, 1:, 0]  # the evaluations after 10, 20, ... episodes
        e = stopping.stop_episode(ev, er)
        want = min(10 * e, 100) if e is not None else 100
        assert s["stop_episode"] == want and s["stop_reason"] == ("early_stop" if want < 100 else "budget")
        np.testing.assert_array_equal(a.history[i, :want], b.history[i, :want])
        np.testing.assert_array_equal(a.evals[i, : want // 10 + 1], b.evals[i, : want // 10 + 1])
        assert np.all(np.isnan(a.history[i, want:, 0]))
        stops.append(want)
    assert min(stops) < 100  # the rule fired in this configuration (else the test shows nothing)


@pytest.mark.slow
def test_the_diagnostics_are_the_gradients_before_clipping():
    """Episode 1's logged gradient norms equal those of jax.grad of the loss computed on its own;
    a vanilla REINFORCE run's critic gradient is exactly 0 (its loss weight is 0); |mu| stays
    within the bound."""
    _, prog, _ = sweep.run(CFG, RUNS, devices=2, host=QUIET, max_chunks=1)
    init = sweep.init_states(CFG, RUNS, 2)[0]
    col = {k: train.OUTPUTS.index(k) for k in ("grad_norm_actor", "grad_norm_critic", "critic_rmse", "mu_abs_max")}
    for i, r in enumerate(RUNS):
        s = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[i]), init)
        traj = pg.collect(CFG, s.params["actor"], s.key, s.episode)
        grads, (_, diag) = jax.grad(lambda p: pg.loss_fn(CFG, p, s.hyper.w_baseline, traj), has_aux=True)(s.params)
        h = prog.history[i, 0]
        assert h[col["grad_norm_actor"]] == pytest.approx(float(optax.tree.norm(grads["actor"])), rel=1e-3)
        assert h[col["grad_norm_critic"]] == pytest.approx(float(optax.tree.norm(grads["critic"])), rel=1e-3, abs=1e-12)
        if r["algo"] == "baseline":
            assert h[col["critic_rmse"]] == pytest.approx(float(diag[0]), rel=1e-3)
        else:  # the REINFORCE program has no critic (schedule.Packed): no critic error to log
            assert np.isnan(h[col["critic_rmse"]])
        assert (h[col["grad_norm_critic"]] == 0.0) == (r["algo"] == "reinforce")
        assert np.all(prog.history[i, :10, col["mu_abs_max"]] <= CFG.net.mean_bound)


PLAIN = sweep.HostConfig(progress=False, repack=False)


@pytest.mark.slow
def test_per_algorithm_programs_change_no_result():
    """Repacking with one program per algorithm (REINFORCE without the critic) gives every run the
    same returns, outputs and parameters, bit for bit, as one plain program of the same per-device
    batch size (here 1 run per device) that computes the critic for every run."""
    cfg = run.TrainConfig(**{**CFG.__dict__, "episodes": 30, "stop": stopping.StopRule(10, 100, 5.0, "absolute")})
    mixed = grid.grid(["baseline", "reinforce"], [1e-3, 1e-4], 1)
    st, prog, _ = sweep.run(cfg, mixed, devices=2, host=QUIET)
    crit = train.OUTPUTS.index("critic_rmse")
    for algo in ("baseline", "reinforce"):
        runs = [r for r in mixed if r["algo"] == algo]
        ref_st, ref, _ = sweep.run(cfg, runs, devices=2, host=PLAIN)
        for j, r in enumerate(runs):
            i = mixed.index(r)
            keep = [k for k in range(len(train.OUTPUTS)) if not (algo == "reinforce" and k == crit)]
            np.testing.assert_array_equal(prog.history[i][:, keep], ref.history[j][:, keep])
            np.testing.assert_array_equal(prog.evals[i], ref.evals[j])
            for x, y in zip(jax.tree.leaves(_params(st, i)), jax.tree.leaves(_params(ref_st, j))):
                np.testing.assert_array_equal(x, y)
            if algo == "reinforce":
                assert np.all(np.isnan(prog.history[i][:, crit])) and np.all(np.isfinite(ref.history[j][:, crit]))


@pytest.mark.slow
def test_repacking_trains_only_running_runs_and_agrees_with_the_plain_program():
    """Runs that stop early leave the batch: later chunks train only the runs still running in
    smaller bucketed programs. Every run agrees with the plain program (all runs, all chunks) to
    float32 rounding, stops at the same episode, and stopped runs stay frozen."""
    cfg = run.TrainConfig(**{**CFG.__dict__, "episodes": 60})
    runs = grid.grid(["baseline", "reinforce"], [1e-3, 1e-4], 2)
    st, a, sa = sweep.run(cfg, runs, devices=2, host=QUIET)
    _, b, sb = sweep.run(cfg, runs, devices=2, host=PLAIN)
    stops = [s["stop_episode"] for s in sa]
    assert stops == [s["stop_episode"] for s in sb] and min(stops) < max(stops), stops  # some stop early
    np.testing.assert_allclose(a.history[:, :, 0], b.history[:, :, 0], rtol=2e-5, atol=1e-4)
    assert np.array_equal(np.isnan(a.history[:, :, 0]), np.isnan(b.history[:, :, 0]))


def test_buckets_are_few_and_hold_the_runs():
    for n in range(1, 70):
        for part, size in schedule.calls(list(range(n)), 2, 16):
            assert len(part) <= size <= 2 * 16 and size % 2 == 0 and 2 * size <= 3 * len(part) + 2 * 2
    sizes = {schedule.bucket(n, 2, 16) for n in range(1, 33)}
    assert sizes == {2, 4, 6, 8, 12, 16, 24, 32}


@pytest.mark.slow
def test_one_evaluation_program_serves_every_set_of_running_runs():
    """The repacking scheduler evaluates in batches of one size whatever runs still train (one
    compiled evaluation program per training), and a run's evaluation is the same bit for bit
    whichever runs share its batch."""

    cfg = run.TrainConfig(**{**CFG.__dict__, "eval_every": 10, "eval_runs": 2})
    runs = grid.grid(["baseline", "reinforce"], [1e-3, 1e-4, 1e-5], 2)  # 12 runs: 6 per device
    packed = schedule.Packed(cfg, runs, 2, 16)
    state = schedule.init_host_state(cfg, runs, 2)
    state, _ = packed.chunk(state)
    program = schedule.eval_program(cfg, 2).jitted  # the evaluation of the actors alone (stop_return discounted)
    before = program._cache_size()
    results = []
    for active in ([True] * 12, [True, False, False, True] + [False] * 8, [False, False, False, True] + [False] * 8):
        _, ev = packed.evaluate(state, np.array(active), False)
        results.append(ev)
        assert np.isnan(ev[~np.array(active)]).all() and np.isfinite(ev[np.array(active)]).all()
    assert program._cache_size() - before <= 1  # the first call compiles it (unless cached), the others reuse it
    np.testing.assert_array_equal(results[1][[0, 3]], results[0][[0, 3]])
    np.testing.assert_array_equal(results[2][3], results[0][3])
