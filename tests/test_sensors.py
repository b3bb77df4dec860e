"""The sensor model (aerojax/sensors.py): the encoder quantises, the rate is measured with noise or
estimated by a filtered difference, and the controller, the observers and the actor see the readings."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import cli, compensators, controller as ctl, env, evaluate, rollout, sensors, train
from aerojax import reference as ref_mod
from aerojax import run

Q = 2 * math.pi / sensors.AERO2_PITCH_COUNTS


def _episode(model, x0=(0.9, 0.0), key=jax.random.PRNGKey(3)):
    """FL episode with the sensor model; returns the trajectory and the true states at t_k."""
    params = env.paper_params(sensor=model)
    state0 = env.init_state(params, jnp.array(x0), sensor_key=key)
    traj = jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi: 0.0 * xi, jnp.zeros(params.timing.steps),
                                             record_substeps=True))(state0)
    true = np.concatenate([np.array(x0)[None], np.asarray(traj.substates[:-1, -1])])  # state at t_k
    return traj, true


def test_quantisation_is_to_encoder_counts():
    model = sensors.SensorModel(enabled=True)
    a = jnp.linspace(-2.0, 2.0, 10001)
    m = np.asarray(sensors.quantise(model, a), np.float64)
    counts = m / Q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-3)  # integer counts (float32 rounding)
    assert np.max(np.abs(m - np.asarray(a))) <= Q / 2 + 1e-6
    assert len(np.unique(np.round(counts))) == pytest.approx(4.0 / Q, abs=2)
    np.testing.assert_array_equal(sensors.quantise(sensors.SensorModel(counts_per_rev=0), a), a)


def test_the_loop_sees_the_quantised_pitch_and_the_noisy_rate():
    model = sensors.SensorModel(enabled=True, rate_noise=0.05)
    traj, true = _episode(model)
    obs = np.asarray(traj.obs, np.float64)
    assert np.max(np.abs(obs[:, 0] - true[:, 0])) <= Q / 2 + 1e-6
    np.testing.assert_allclose(obs[:, 0] / Q, np.round(obs[:, 0] / Q), atol=1e-2)
    n = obs[:, 1] - true[:, 1]  # 600 draws of N(0, 0.05^2)
    assert abs(n.mean()) < 3 * 0.05 / math.sqrt(len(n)) + 1e-4 and n.std() == pytest.approx(0.05, rel=0.12)
    assert abs(np.corrcoef(n[1:], n[:-1])[0, 1]) < 0.15  # independent from step to step


def test_filtered_difference_follows_its_recursion_and_estimates_the_rate():
    tau, dt = 0.1, 0.1
    model = sensors.SensorModel(enabled=True, rate="difference", rate_tau=tau)
    traj, true = _episode(model)
    obs = np.asarray(traj.obs, np.float64)
    a = math.exp(-dt / tau)
    expect = np.zeros(len(obs))
    for k in range(1, len(obs)):
        expect[k] = a * expect[k - 1] + (1 - a) * (obs[k, 0] - obs[k - 1, 0]) / dt
    np.testing.assert_allclose(obs[:, 1], expect, atol=2e-4)
    assert obs[0, 1] == 0.0
    steady = slice(100, None)  # after 10 s the estimate tracks the true rate, with the filter's lag
    assert np.corrcoef(obs[steady, 1], true[steady, 1])[0, 1] > 0.95
    raw = sensors.SensorModel(enabled=True, rate="difference", rate_tau=0.0, counts_per_rev=0)
    traj, _ = _episode(raw)
    o = np.asarray(traj.obs, np.float64)
    np.testing.assert_allclose(o[1:, 1], np.diff(o[:, 0]) / dt, rtol=1e-4, atol=1e-5)


def test_the_controller_acts_on_the_reading_not_the_true_state():
    model = sensors.SensorModel(enabled=True, rate_noise=0.5, alpha_noise=0.01)
    params = env.paper_params(sensor=model)
    state = env.init_state(params, jnp.array([0.8, 0.1]), sensor_key=jax.random.PRNGKey(5))
    assert float(state.measured.alpha) != pytest.approx(0.8, abs=1e-4)
    _, new, _, _, info = env.step(jax.random.PRNGKey(0), state, 0.0, params)
    des = ref_mod.desired(state.reference, state.t)
    ctrl = params.controller
    expect = ctl.voltage(ctrl, (state.measured.alpha, state.measured.rate), des, 0.0)
    free = ctl.voltage(ctrl, (state.alpha, state.alpha_dot), des, 0.0)
    assert float(info["voltage"]) == pytest.approx(float(expect), rel=1e-5)
    assert abs(float(expect) - float(free)) > 1e-2
    # the next observation is the next reading, and the true state moves on unmeasured
    obs = env.observe(new)
    assert float(obs[0]) == float(new.measured.alpha) and float(obs[1]) == float(new.measured.rate)


@pytest.mark.slow
def test_noise_is_a_function_of_the_episode_key_and_step_only():
    model = sensors.SensorModel(enabled=True, rate_noise=0.1)
    a, _ = _episode(model, key=jax.random.PRNGKey(1))
    b, _ = _episode(model, key=jax.random.PRNGKey(1))
    c, _ = _episode(model, key=jax.random.PRNGKey(2))
    np.testing.assert_array_equal(a.obs, b.obs)
    assert np.max(np.abs(np.asarray(a.obs[:, 1] - c.obs[:, 1]))) > 0.05
    # the reading at step k does not depend on where the episode was started from
    params = env.paper_params(sensor=model)
    s5 = env.init_state(params, jnp.array([0.7, 0.0]), k=5, sensor_key=jax.random.PRNGKey(1))
    n5 = float(s5.measured.rate) - 0.0
    ref = float(jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(1), 5), (2,))[1]) * 0.1
    assert n5 == pytest.approx(ref, rel=1e-5)


def test_off_by_default_and_the_configs_carry_it():
    assert train.env_params(run.TrainConfig()).sensor is None
    on = sensors.SensorModel(enabled=True, rate="difference")
    assert train.env_params(run.TrainConfig(sensor=on)).sensor == on
    assert evaluate.env_params(evaluate.EvalConfig(sensor=on)).sensor == on
    assert evaluate.sensor_keys(evaluate.EvalConfig()) is None


@pytest.mark.slow
def test_evaluate_and_train_clis_with_the_sensor(tmp_path, capsys):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "3", "--sensor", "--sensor-rate", "difference",
                              "--controller", "fl", "fl_eso"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["sensor"]["enabled"] and doc["config"]["sensor"]["rate"] == "difference"
    clean = evaluate.evaluate(evaluate.EvalConfig(runs=3), {"fl": (compensators.zero_compensator, None)})["fl"]
    assert doc["fl"]["rmse_steady"] != pytest.approx(float(clean["rmse_steady"].mean()), rel=1e-6)
    tr = tmp_path / "tr"
    assert cli.train_main(["--out", str(tr), "--episodes", "4", "--chunk", "2", "--eval-every", "2", "--no-progress",
                           "--sensor", "--rate-noise", "0.05"]) == 0
    assert json.loads((tr / "config.json").read_text())["train"]["sensor"]["rate_noise"] == 0.05
    with pytest.raises(SystemExit) as exc:
        cli.evaluate_main(["--sensor", "--rate-noise", "-1"])
    assert exc.value.code == 2 and "--rate-noise" in capsys.readouterr().err
