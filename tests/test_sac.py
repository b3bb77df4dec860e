"""The off-policy learner (aerojax/sac.py, aerojax/replay.py): known answers for its parts, what it
learns in a few episodes, bit-identical resume with its buffer, and the user's path (evaluate,
export) on a SAC run."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import env, evaluate, export, grid, losses, networks, replay, run, stopping, sweep, train

from aerojax.learners import sac

QUIET = sweep.HostConfig(progress=False)
SHORT = env.EpisodeSpec(duration=10.0)  # 100 control steps
CFG = run.TrainConfig(episodes=4, chunk=2, eval_every=2, eval_runs=2, ref_every=1, spec=SHORT,
                        stop=stopping.StopRule(window=2, patience=2),
                        sac=run.SacConfig(sac_buffer=300, sac_warmup=50, sac_batch=32))


def _h(cfg=CFG, **kw):
    return run.resolve(cfg, run.Hyper(kappa=jnp.float32(3e-4), w_baseline=jnp.float32(0.0), **kw))


def _add(buf, i):
    """Transition i: every field holds the number i."""
    return replay.add(buf, jnp.full(4, i), i, i, jnp.full(4, i), i, i)


def test_the_buffer_is_a_ring_that_overwrites_the_oldest():
    buf = replay.init(3)
    for i in range(2):
        buf = _add(buf, float(i + 1))
    assert int(buf.ptr) == 2 and int(buf.size) == 2
    idx = np.asarray(replay.indices(buf, jax.random.PRNGKey(0), 1000))
    assert set(idx.tolist()) == {0, 1}  # only filled slots are drawn, both of them
    for i in range(2, 5):
        buf = _add(buf, float(i + 1))
    # transitions 1..5 into 3 slots: slot 0 got 1 then 4, slot 1 got 2 then 5, slot 2 got 3
    np.testing.assert_array_equal(np.asarray(buf.action), [4.0, 5.0, 3.0])
    np.testing.assert_array_equal(np.asarray(buf.next_obs)[:, 0], [4.0, 5.0, 3.0])
    assert int(buf.ptr) == 2 and int(buf.size) == 3
    b = replay.sample(buf, jax.random.PRNGKey(1), 600)
    counts = np.bincount(np.asarray(b.action).astype(int), minlength=6)
    assert counts[1] == counts[2] == 0 and all(150 < c < 250 for c in counts[3:])  # uniform over the 3 kept
    np.testing.assert_array_equal(np.asarray(b.obs)[:, 2], np.asarray(b.action))  # rows stay whole


def test_an_empty_buffer_samples_slot_zero():
    assert set(np.asarray(replay.indices(replay.init(5), jax.random.PRNGKey(0), 50)).tolist()) == {0}


def _learner(seed=0):
    """A fresh SAC run's learner with 64 random transitions in its buffer."""
    st = train.init_state(CFG, jnp.uint32(seed), run.Hyper(kappa=jnp.float32(3e-4), w_baseline=jnp.float32(0.0)),
                          learner="sac")
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed + 7))
    n, c = 64, CFG.sac.sac_buffer
    obs, nxt = jax.random.normal(k1, (n, 4)) * 0.3, jax.random.normal(k2, (n, 4)) * 0.3
    pad = lambda x: jnp.zeros((c,) + x.shape[1:], jnp.float32).at[:n].set(x)  # noqa: E731
    tau = jnp.arange(n, dtype=jnp.float32) / 100
    buf = st.buffer.replace(obs=pad(obs), action=pad(0.5 * obs[:, 0]), reward=pad(-jnp.abs(obs[:, 1])),
                            next_obs=pad(nxt), tau=pad(tau), tau_next=pad(tau + 0.01), ptr=jnp.int32(n),
                            size=jnp.int32(n))
    return _h(), st.learner.replace(buffer=buf)


_update = jax.jit(lambda lr, key: sac.sac_update(CFG, _h(), lr, key))


@pytest.mark.slow
def test_the_target_critics_move_by_polyak_averaging():
    h, lr = _learner()
    new, _ = _update(lr, jax.random.PRNGKey(3))
    tau = CFG.sac.sac_tau
    for t_new, t_old, c_new in zip(jax.tree.leaves(new.target), jax.tree.leaves(lr.target),
                                   jax.tree.leaves(new.params["critic"])):
        np.testing.assert_allclose(t_new, (1 - tau) * np.asarray(t_old) + tau * np.asarray(c_new), rtol=1e-6, atol=1e-7)
    assert not np.allclose(jax.tree.leaves(new.params["critic"])[0], jax.tree.leaves(lr.params["critic"])[0])


@pytest.mark.slow
def test_the_td_target_takes_the_smaller_twin():
    h, lr = _learner()
    b = replay.sample(lr.buffer, jax.random.PRNGKey(0), 16)
    last = f"layer_{len(CFG.net.hidden)}"

    def shifted(which, by):
        t = lr.target
        bias = t[last]["bias"].at[which].add(by / CFG.sac.sac_q_scale)  # Q_which + by everywhere
        return {**t, last: {**t[last], "bias": bias}}

    key = jax.random.PRNGKey(5)
    a_next, logp, _ = sac._sample(CFG, h, lr.params["actor"], b.next_obs, key)
    q = np.asarray(sac.q_apply(CFG, lr.target, b.next_obs, a_next, b.tau_next, h))
    alpha = 0.3
    for which in (0, 1):  # raise one critic by 50: the target follows the other, unchanged
        y = sac.td_target(CFG, h, lr.params["actor"], shifted(which, 50.0), alpha, b, key)
        other = q[1 - which]
        expect = np.asarray(b.reward) + CFG.sac.sac_gamma * (np.minimum(other, q[which] + 50.0) - alpha * np.asarray(logp))
        np.testing.assert_allclose(y, expect, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(y, np.asarray(b.reward) + CFG.sac.sac_gamma * (other - alpha * np.asarray(logp)),
                                   rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_the_temperature_gradient_drives_the_entropy_to_its_target():
    # a Gaussian of log sigma l has E[ln pi] = -l - 1/2 ln(2 pi e): the gradient -mean(ln pi + target)
    key = jax.random.PRNGKey(0)
    xi = jax.random.normal(key, (200_000,))
    for log_std, target in ((0.0, -1.0), (-3.0, -1.0), (-2.0, -0.5)):
        a = 0.7 + math.exp(log_std) * xi
        g = float(sac.alpha_grad(losses.gaussian_log_prob(a, 0.7, log_std), target))
        entropy = log_std + 0.5 * math.log(2 * math.pi * math.e)
        assert g == pytest.approx(entropy - target, abs=0.01)
        # the same as differentiating L_alpha itself
        logp = losses.gaussian_log_prob(a, 0.7, log_std)
        g_auto = jax.grad(lambda la: -jnp.mean(la * jax.lax.stop_gradient(logp + target)))(0.2)
        assert float(g_auto) == pytest.approx(g, rel=1e-5)
    h, lr = _learner()  # sigma = 1: entropy 1.42 > -1, so one Adam step lowers log alpha by the learning rate
    new, _ = _update(lr, jax.random.PRNGKey(3))
    assert float(new.log_alpha) == pytest.approx(float(lr.log_alpha) - 3e-4, rel=1e-3)


@pytest.mark.slow
def test_no_update_before_the_warm_up_and_one_per_step_after():
    h, lr = _learner()
    early = lr.replace(buffer=lr.buffer.replace(size=jnp.int32(CFG.sac.sac_warmup - 1)))
    same, diag = sac.updates(CFG, h, early, jax.random.PRNGKey(0))
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(same), jax.tree.leaves(early)))
    assert np.all(np.isnan(diag))
    moved, diag = sac.updates(CFG, h, lr, jax.random.PRNGKey(0))
    assert np.all(np.isfinite(diag))
    one, _ = _update(lr, jax.random.split(jax.random.PRNGKey(0), 1)[0])
    for a, b in zip(jax.tree.leaves(moved), jax.tree.leaves(one)):  # one update, that key (programs differ: rounding)
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_a_sac_state_keeps_the_papers_actor():
    st = train.init_state(CFG, jnp.uint32(0), run.Hyper(kappa=jnp.float32(3e-4), w_baseline=jnp.float32(0.0)),
                          learner="sac")
    pg = networks.init_params(jax.random.split(jax.random.PRNGKey(0))[0], CFG.net)
    assert jax.tree.structure(st.params["actor"]) == jax.tree.structure(pg["actor"])
    assert all(a.shape[0] == 2 for a in jax.tree.leaves(st.params["critic"]))  # twin critics
    nbytes = sum(x.nbytes for x in jax.tree.leaves(st.buffer))
    assert nbytes == CFG.sac.sac_buffer * replay.FLOATS_PER_TRANSITION * 4 + 8


def test_sac_and_policy_gradient_runs_do_not_mix():
    with pytest.raises(ValueError, match="training of their own"):
        run.learner(grid.grid(["sac", "baseline"], [1e-4], 1))
    assert run.learner(grid.grid(["sac"], [1e-4], 2)) == "sac"
    assert run.learner(grid.grid(["baseline", "reinforce"], [1e-4], 1)) == "pg"


@pytest.mark.slow
def test_sac_cuts_the_fl_error_within_ten_episodes():
    cfg = dataclasses.replace(run.preset("sac"), episodes=10)
    _, prog, summ = sweep.run(cfg, grid.grid(["sac"], [3e-4], 2), devices=2, host=QUIET)
    final = np.asarray([s["final_eval_steady_rmse"] for s in summ])
    fl = summ[0]["fl_eval_steady_rmse"]
    assert np.all(final < 0.3 * fl), (final, fl)  # measured: 85 % and 94 % cuts (0.0088, 0.0038 vs 0.0600)
    assert np.all(np.isfinite(prog.history[:, :, train.OUTPUTS.index("critic_rmse")]))


@pytest.mark.slow
def test_a_sac_run_resumes_bit_for_bit_and_evaluates_and_exports(tmp_path):
    runs = grid.grid(["sac"], [1e-3], 2)
    full, prog_full, _ = sweep.run(CFG, runs, devices=2, host=QUIET)
    sweep.run(CFG, runs, devices=2, out_dir=tmp_path / "r", host=QUIET, max_chunks=1)  # stopped after chunk 1
    resumed, prog_res, _ = sweep.run(CFG, runs, devices=2, out_dir=tmp_path / "r", host=QUIET, resume=True)
    for a, b in zip(jax.tree.leaves(full), jax.tree.leaves(resumed)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(prog_full.history, prog_res.history)
    assert int(np.asarray(resumed.buffer.size)[0]) == CFG.sac.sac_buffer  # 400 steps into 300 slots: wrapped
    policy = evaluate.checkpoint_policy(tmp_path / "r", 0)
    np.testing.assert_array_equal(policy.params["layer_0"]["kernel"], np.asarray(resumed.params["actor"]["layer_0"]["kernel"])[0])
    meta, arrays = export.document(policy.config, policy.params, {"test": True})
    assert arrays



def _episode_updates(every: int) -> int:
    """Adam's step count of the critics after one 100-step episode of a fresh SAC run."""
    cfg = dataclasses.replace(CFG, sac=dataclasses.replace(CFG.sac, sac_every=every))
    st = train.init_state(cfg, jnp.uint32(0), run.Hyper(kappa=jnp.float32(3e-4), w_baseline=jnp.float32(0.0)),
                          learner="sac")
    new, _ = jax.jit(lambda s: train.train_episode(cfg, s, learner="sac"))(st)
    assert int(new.buffer.size) == 100 and int(new.episode) == 1
    return int(new.opt_critic[0].count)


@pytest.mark.slow
def test_updates_start_at_the_warm_up_and_come_every_sac_every_steps():
    # warm-up 50: after step i (0-based) the buffer holds i + 1 transitions; a round needs >= 50
    assert _episode_updates(1) == 51  # steps 49..99
    assert _episode_updates(2) == 26  # after steps 49, 51, ..., 99 (sizes 50, 52, ..., 100)
    with pytest.raises(ValueError, match="sac_every: got 7; expected a divisor of the episode's 100"):
        run.validate(dataclasses.replace(CFG, sac=dataclasses.replace(CFG.sac, sac_every=7)))
