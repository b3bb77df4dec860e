"""The Gymnasium wrapper: the env checker, the same closed loop as the rollout, the end flags, the
registration (plain id after import aerojax, Gymnasium's module:id form, rl-zoo's --gym-packages)."""

import subprocess
import sys
import warnings

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aerojax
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


def _fresh(code: str, timeout: float = 180) -> str:
    """Run `code` in a fresh interpreter with every warning an error; returns its stdout."""
    res = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_import_aerojax_registers_the_id_cheaply():
    spec = gym.spec(aerojax.GYM_ENV_ID)  # this process imported aerojax, nobody called register()
    assert spec.id == "aerojax/AeroPitch-v0" and spec.entry_point == "aerojax.gym_env:AeroPitchEnv"
    assert spec.max_episode_steps == aerojax.GYM_MAX_EPISODE_STEPS == env.EpisodeSpec().steps
    # the registration stores the import path only: import aerojax imports neither JAX nor gym_env
    _fresh("import sys, aerojax, gymnasium; assert aerojax.GYM_ENV_ID in gymnasium.registry; "
           "heavy = [m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'flax') or m == 'aerojax.gym_env']; "
           "assert not heavy, heavy", timeout=60)


def test_registering_again_is_a_no_op_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        before = gym.registry[aerojax.GYM_ENV_ID]
        assert aerojax.register_gym() == gym_env.register() == aerojax.GYM_ENV_ID
        assert gym_env.register() == aerojax.register_gym() == aerojax.GYM_ENV_ID
        assert gym.registry[aerojax.GYM_ENV_ID] is before
        assert gym_env.register("aerojax/AeroPitchTwice-v0") == gym_env.register("aerojax/AeroPitchTwice-v0")
    # what the check spares: Gymnasium itself warns when an id is registered again differently
    with pytest.warns(UserWarning, match="Overriding environment aerojax/AeroPitchTwice-v0"):
        gym_env.register("aerojax/AeroPitchTwice-v0", max_episode_steps=10)
    assert gym.spec("aerojax/AeroPitchTwice-v0").max_episode_steps == 10


@pytest.mark.slow
def test_gymnasium_make_of_the_plain_id_after_import_aerojax():
    out = _fresh("import aerojax, gymnasium, numpy as np\n"
                 "e = gymnasium.make('aerojax/AeroPitch-v0')\n"
                 "obs, _ = e.reset(seed=0); assert e.observation_space.contains(obs)\n"
                 "obs, r, term, trunc, info = e.step(np.array([0.5], np.float32))\n"
                 "assert e.observation_space.contains(obs) and r <= 0 and not term and not trunc\n"
                 "print(type(e.unwrapped).__name__, e.spec.max_episode_steps)")
    assert out.split() == ["AeroPitchEnv", "600"]


@pytest.mark.slow
def test_gymnasium_make_of_the_module_id_form_without_importing_aerojax():
    out = _fresh("import sys, gymnasium\n"
                 "assert 'aerojax' not in sys.modules\n"
                 "e = gymnasium.make('aerojax.gym_env:aerojax/AeroPitch-v0')\n"
                 "obs, _ = e.reset(seed=0); assert e.observation_space.contains(obs)\n"
                 "print(type(e.unwrapped).__name__, e.spec.id)")
    assert out.split() == ["AeroPitchEnv", "aerojax/AeroPitch-v0"]


@pytest.mark.slow
@pytest.mark.parametrize("package", ["aerojax", "aerojax.gym_env"])
def test_rl_zoo_gym_packages_mechanism(package):
    """What rl-zoo's train.py does with --gym-packages PACKAGE --env ID (rl_zoo3 itself needs torch):
    import each package, check the id is in gymnasium.envs.registry, then gymnasium.make it."""
    out = _fresh("import importlib, sys, gymnasium as gym\n"
                 f"importlib.import_module({package!r})\n"
                 "env_id = 'aerojax/AeroPitch-v0'\n"
                 "assert env_id in set(gym.envs.registry.keys()), sorted(gym.envs.registry)[-5:]\n"
                 "e = gym.make(env_id); print(type(e.unwrapped).__name__)")
    assert out.strip() == "AeroPitchEnv"


def test_import_aerojax_without_gymnasium():
    """gymnasium hidden (sys.modules["gymnasium"] = None: import gymnasium raises ImportError):
    import aerojax and the library still work, nothing is registered, register_gym says what to install."""
    out = _fresh("import sys; sys.modules['gymnasium'] = None\n"
                 "import aerojax\n"
                 "from aerojax import env\n"
                 "assert env.paper_params().timing.steps == 600\n"
                 "try:\n"
                 "    aerojax.register_gym()\n"
                 "except ModuleNotFoundError as e:\n"
                 "    print(e)\n"
                 "try:\n"
                 "    import aerojax.gym_env\n"
                 "except ImportError as e:\n"
                 "    print('gym_env needs', e.name)\n", timeout=120)
    assert out.splitlines() == ["gymnasium is not installed: pip install -e '.[gym]'", "gym_env needs gymnasium"]
