"""Voltage saturation (--v-max): the plant sees the commanded voltage of (4) clipped to +-v_max."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import cli, compensators, env, evaluate, metrics, plant, rollout, run, train


def _fl_episode(params, x0=(0.9, 0.0)):
    state0 = env.init_state(params, jnp.array(x0))
    return jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi: 0.0 * xi, jnp.zeros(params.timing.steps)))(state0)


@pytest.mark.slow
def test_the_limit_bounds_the_voltage_and_only_binds_where_the_law_asks_for_more():
    free = _fl_episode(env.paper_params())
    assert float(jnp.max(jnp.abs(free.voltage))) > 24.0  # FL with the paper's model asks for ~41 V at first
    sat = _fl_episode(env.paper_params(v_max=24.0))
    assert float(jnp.max(jnp.abs(sat.voltage))) == pytest.approx(24.0)
    # identical up to the first period where the law exceeds the limit, clipped there
    first = int(np.argmax(np.abs(np.asarray(free.voltage)) > 24.0))
    np.testing.assert_array_equal(sat.voltage[:first], free.voltage[:first])
    assert float(sat.voltage[first]) == pytest.approx(24.0 * np.sign(float(free.voltage[first])))
    # a limit the law never reaches changes nothing, bit for bit
    big = _fl_episode(env.paper_params(v_max=1000.0))
    np.testing.assert_array_equal(big.obs, free.obs)


def test_one_saturated_step_by_hand():
    """From a state where (4) asks for more than the limit the plant integrates the clipped voltage."""
    params = env.paper_params(v_max=5.0)
    state = env.init_state(params, jnp.array([1.0, 0.0]))
    _, new, _, _, info = env.step(jax.random.PRNGKey(0), state, 0.0, params)
    _, _, _, _, free = env.step(jax.random.PRNGKey(0), state, 0.0, env.paper_params())
    assert abs(float(free["voltage"])) > 5.0 and bool(info["saturated"]) and not bool(free["saturated"])
    assert float(info["voltage"]) == pytest.approx(5.0 * np.sign(float(free["voltage"])))
    x, _ = plant.hold_step(plant.true_plant(), (jnp.float32(1.0), jnp.float32(0.0)), jnp.float32(0.0),
                           jnp.float32(info["voltage"]), lambda t: 0.0, 0.01, 10)
    np.testing.assert_allclose([new.alpha, new.alpha_dot], x, rtol=1e-6)


def test_saturation_fraction_metric():
    t = np.linspace(0.0, 60.0, 6001)
    v = np.concatenate([np.full(150, 18.0), np.full(150, -18.0), np.linspace(-17, 17, 300)])
    m = metrics.episode_metrics(t, 0 * t, v, v_max=18.0)
    assert float(m["saturation_fraction"]) == pytest.approx(0.5)
    assert float(metrics.episode_metrics(t, 0 * t, v)["saturation_fraction"]) == 0.0


def test_training_config_carries_the_limit():
    cfg = run.TrainConfig(v_max=18.0)
    assert train.env_params(cfg).v_max == 18.0 and train.env_params(run.TrainConfig()).v_max is None


@pytest.mark.slow
def test_evaluate_cli_reports_the_time_in_saturation(tmp_path):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "3", "--v-max", "18"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["fl"]["max_abs_voltage"] <= 18.0 + 1e-4 and 0.0 < doc["fl"]["saturation_fraction"] < 1.0
    free = evaluate.evaluate(evaluate.EvalConfig(runs=3), {"fl": (compensators.zero_compensator, None)})["fl"]
    assert np.all(free["saturation_fraction"] == 0.0) and np.all(free["max_abs_voltage"] > 18.0)


def test_a_non_positive_limit_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.evaluate_main(["--v-max", "0"])
    assert exc.value.code == 2 and "--v-max" in capsys.readouterr().err
