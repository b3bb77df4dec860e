"""The Gymnasium wrapper: the env checker, the same closed loop as the rollout, the end flags."""

import warnings

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from aerojax import env, gym_env, rollout
from aerojax import disturbance as dist_mod


@pytest.mark.slow
def test_passes_the_gymnasium_env_checker():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning (an API deviation) fails the test
        check_env(gym_env.AeroPitchEnv(), skip_render_check=True)
        check_env(gym_env.AeroPitchEnv(env.paper_params(ref_spread=0.2, disturbance=dist_mod.DisturbanceRange())),
                  skip_render_check=True)


@pytest.mark.slow
def test_an_episode_is_the_rollout_bit_for_bit_and_ends_truncated():
    params = env.paper_params(ref_spread=0.2, disturbance=dist_mod.DisturbanceRange())
    e = gym_env.AeroPitchEnv(params)
    obs, info = e.reset(seed=7)
    state0 = e._state
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (600, 1)).astype(np.float32)  # some outside [-1, 1]: clipped
    rows, ends = [obs], []
    for k in range(600):
        obs, r, terminated, truncated, info = e.step(actions[k])
        rows.append(obs)
        ends.append((terminated, truncated))
        assert set(info) == {"voltage", "eta", "t", "d_hat"} and info["t"] == pytest.approx(0.1 * (k + 1))
    assert ends[-1] == (False, True) and all(end == (False, False) for end in ends[:-1])
    d_hat = np.float32(np.clip(actions[:, 0], -1, 1) * 10.0)
    traj = rollout.episode(params, state0, lambda o, xi: xi, jnp.asarray(d_hat))
    rows = np.stack(rows)
    np.testing.assert_array_equal(rows[:-1, :4], np.asarray(traj.obs))
    np.testing.assert_array_equal(rows[-1, :2], np.asarray(traj.final))
    np.testing.assert_allclose(rows[:, 4], 0.1 * np.arange(601), atol=1e-4)
    assert float(info["d_hat"]) == d_hat[-1]


@pytest.mark.slow
def test_the_rewards_voltages_and_eta_are_the_rollouts():
    params = env.paper_params()
    e = gym_env.AeroPitchEnv(params)
    e.reset(seed=3, options={"alpha0": 0.9, "alpha_dot0": 0.0})
    assert float(e._state.alpha) == np.float32(0.9)
    state0 = e._state
    out = [e.step(np.array([0.25], np.float32)) for _ in range(50)]
    p = params.replace(timing=env.EpisodeSpec(duration=5.0))
    traj = rollout.episode(p, state0, lambda o, xi: xi, jnp.full(50, 2.5, jnp.float32))
    np.testing.assert_array_equal([o[1] for o in out], np.asarray(traj.reward))
    np.testing.assert_array_equal([o[4]["voltage"] for o in out], np.asarray(traj.voltage))
    np.testing.assert_array_equal([o[4]["eta"] for o in out], np.asarray(traj.eta_next))


def test_divergence_terminates():
    e = gym_env.AeroPitchEnv(env.paper_params(alpha_limit=0.6))
    e.reset(seed=0, options={"alpha0": 0.59, "alpha_dot0": 5.0})
    _, _, terminated, truncated, _ = e.step(np.array([1.0], np.float32))
    assert terminated and not truncated


def test_reset_uses_its_seed():
    e = gym_env.AeroPitchEnv()
    a, _ = e.reset(seed=11)
    b, _ = e.reset(seed=11)
    c, _ = e.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.pi / 6 <= a[0] <= np.pi / 3


def test_register_makes_gymnasium_make_work():
    env_id = gym_env.register("aerojax/AeroPitchTest-v0")
    made = gym.make(env_id)
    obs, _ = made.reset(seed=0)
    assert made.observation_space.contains(obs)
    made.close()


@pytest.mark.slow
def test_render_rgb_array_through_make_and_the_time_limit():
    env_id = gym_env.register("aerojax/AeroPitchRender-v0")
    made = gym.make(env_id, render_mode="rgb_array")
    assert made.spec.max_episode_steps == 600
    made.reset(seed=0, options={"alpha0": 0.0, "alpha_dot0": 0.0})
    level = made.render()
    assert level.shape == (gym_env.RENDER_SIZE, gym_env.RENDER_SIZE, 3) and level.dtype == np.uint8
    for _ in range(5):
        made.step(np.array([0.0], np.float32))
    moved = made.render()
    assert np.any(moved != level)  # the arm, the reference and the voltage bar have moved
    made.close()
    with pytest.raises(ValueError, match="^render_mode: got 'human'"):
        gym_env.AeroPitchEnv(render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, render_mode="rgb_array").unwrapped)  # the render check included
