"""Robust training: each training episode's true plant drawn within +-param_spread of the preset,
traced so a grid sweeps it in one program."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import env, grid, plant, run, sweep, train
from aerojax import episodes
from aerojax.learners import pg

CFG = run.TrainConfig(episodes=20, chunk=10, eval_every=0, stop_return="discounted",
                        spec=env.EpisodeSpec(duration=6.0))
QUIET = sweep.HostConfig(progress=False)


def _plant_of_episode(cfg, h, n):
    """The true plant episode n trains on, recovered from collect's own draw."""
    k_ref, k_x0, _ = episodes.episode_keys(jax.random.PRNGKey(0), jnp.int32(n), cfg.ref_every)
    return plant.perturbed_plant(jax.random.fold_in(k_x0, 2), h, plant.true_plant())


@pytest.mark.slow
def test_each_episode_draws_its_plant_and_the_zero_spread_is_the_plain_program():
    init = sweep.init_states(CFG, [{"algo": "baseline", "lr": 1e-3, "seed": 0}], 1)[0]
    actor = jax.tree.map(lambda x: jnp.asarray(x)[0], init.params["actor"])
    key = jax.random.PRNGKey(0)
    plain = pg.collect(CFG, actor, key, jnp.int32(3))
    robust_cfg = run.TrainConfig(**{**CFG.__dict__, "param_spread": 0.3})
    robust = [pg.collect(robust_cfg, actor, key, jnp.int32(n)) for n in (3, 4)]
    assert not np.array_equal(plain.obs, robust[0].obs)  # another plant, same initial state and noise
    np.testing.assert_array_equal(plain.obs[0], robust[0].obs[0])
    assert not np.array_equal(robust[0].obs[1:], robust[1].obs[1:])
    p3, p4 = _plant_of_episode(robust_cfg, 0.3, 3), _plant_of_episode(robust_cfg, 0.3, 4)
    ratio = np.array([float(p3.I_p) / 2.15e-2, float(p3.K_v) / 5e-3])
    assert np.all(np.abs(ratio - 1) <= 0.3) and float(p3.I_p) != float(p4.I_p)
    # traced (a grid value) at 0: the preset's plant in every episode, the same numbers to float32 rounding
    traced = run.Hyper(kappa=1e-3, w_baseline=1.0, param_spread=jnp.float32(0.0))
    zero = pg.collect(CFG, actor, key, jnp.int32(3), traced)
    np.testing.assert_allclose(zero.obs, plain.obs, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_a_grid_over_the_spread_trains_in_one_program():
    runs = grid.grid(["baseline"], [1e-3], 1, settings=[{"param_spread": 0.0}, {"param_spread": 0.2}])
    _, prog, summ = sweep.run(CFG, runs, devices=2, host=QUIET)
    assert [s["param_spread"] for s in summ] == [0.0, 0.2]
    h = prog.history[:, :, train.OUTPUTS.index("return")]
    assert np.all(np.isfinite(h)) and not np.array_equal(h[0], h[1])
    _, alone, _ = sweep.run(CFG, grid.grid(["baseline"], [1e-3], 1), devices=2, host=QUIET)
    np.testing.assert_allclose(h[0], alone.history[0, :, 0], rtol=1e-4)  # spread 0 in the grid = the plain run


def test_disturbance_training_draws_each_episodes_signal_from_the_evaluation_family():
    import dataclasses

    from aerojax import disturbance as dist_mod
    from aerojax import evaluate
    cfg = dataclasses.replace(CFG, disturbance=True)
    h = run.resolve(cfg, run.Hyper(kappa=1e-3, w_baseline=1.0))
    starts = [episodes.episode_start(cfg, h, jax.random.PRNGKey(0), jnp.int32(n)) for n in range(40)]
    dists = [s[1].disturbance for s in starts]
    rng = dist_mod.DisturbanceRange()
    a = np.array([float(d.A_d) for d in dists])
    w = np.array([float(d.w_d) for d in dists])
    assert np.all((a >= rng.A_d_min) & (a <= rng.A_d_max)) and np.all((w >= rng.w_d_min) & (w <= rng.w_d_max))
    assert len(set(a.tolist())) == 40  # one signal per episode
    # never an evaluation's signal: evaluate --disturbance draws its own from the evaluation seed
    ev = evaluate.draw_conditions(evaluate.EvalConfig(runs=100, disturbance=True))[1]
    assert not set(a.tolist()) & set(np.asarray(ev.A_d).tolist())
    # the episode is the plain one with that disturbance added: same start, other trajectory
    plain = episodes.episode_start(CFG, run.resolve(CFG, run.Hyper(kappa=1e-3, w_baseline=1.0)),
                                   jax.random.PRNGKey(0), jnp.int32(3))
    assert plain[1].disturbance is None
    np.testing.assert_array_equal(plain[1].alpha, starts[3][1].alpha)
    np.testing.assert_array_equal(plain[2], starts[3][2])
