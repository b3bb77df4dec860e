"""Stability evidence for (16)-(18) (aerojax.stability) on known answers and an independent reference."""

import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import baselines, compensators, env, evaluate, plant, stability
from aerojax import disturbance as dist_mod

RUNS = 3
FL = {"fl": (compensators.zero_compensator, None)}


def _exact(params):
    """The controller's model set to the true plant: f_hat = f, b_hat = b."""
    return params.replace(controller=params.controller.replace(nominal=params.plant))


def _simulate(params, dists=None, mean_fn=compensators.zero_compensator, policy=None, tune=None):
    cfg = evaluate.EvalConfig(runs=RUNS)
    x0s, _, _ = evaluate.draw_conditions(cfg)
    out = evaluate.simulate(params, x0s, dists, policy, mean_fn, cfg.steady_after, None, None, tune)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.slow
def test_an_exact_model_without_disturbance_leaves_no_lumped_disturbance():
    """d = (f - f_hat) + (b - b_hat) V + d_ext = 0 exactly, so for FL alone d_tilde = 0 and
    epsilon = 0; the bound epsilon / lam = 0 is then violated (ratio NaN, unbounded; inside_bound
    0): what drives eta is the zero-order hold, which (5) leaves out. The oracle `tune` gives the
    same through evaluate."""
    params = evaluate.env_params(evaluate.EvalConfig())
    out = _simulate(_exact(params))
    assert np.all(out["d_lumped"] == 0.0) and np.all(out["d_tilde"] == 0.0)
    assert np.all(out["epsilon"] == 0.0) and np.all(out["d_tilde_rms_steady"] == 0.0)
    assert np.all(np.isnan(out["corr_d_hat_d"]))  # d_hat = 0 and d = 0: constant, undefined
    assert np.all(out["eta_max_steady"] > 0.0) and np.all(np.isnan(out["eta_bound_ratio"]))
    assert np.all(out["inside_bound"] == 0.0)
    assert np.all(out["eta_max_steady"] < 0.05)  # the hold alone: measured 0.026 rad/s at 10 Hz
    tuned = evaluate.evaluate(evaluate.EvalConfig(runs=RUNS), {"fl_oracle": (compensators.zero_compensator, None,
                                                                            baselines.OracleFL())}, params)
    assert np.all(tuned["fl_oracle"]["d_lumped"] == 0.0) and np.all(tuned["fl_oracle"]["epsilon"] == 0.0)


@pytest.mark.slow
def test_a_constant_injected_disturbance_is_the_whole_lumped_disturbance():
    """Exact model plus d_ext = 0.5 (A_d = 0.5, w_d = 0): d = 0.5 everywhere (float32 sin/cos),
    d_tilde = d for FL alone, epsilon = 0.5. A constant d_tilde is the case where (18) is tight:
    (5) alone settles eta at epsilon / lam exactly, so the zero-order hold's own eta (the test
    above) shows: at the paper's 10 Hz the ratio exceeds 1 (measured 1.158), and the excess is
    first order in the control period (1.017 at 100 Hz, same plant grid)."""
    params = _exact(evaluate.env_params(evaluate.EvalConfig()))
    dists = dist_mod.Disturbance(A_d=jnp.full(RUNS, 0.5), w_d=jnp.zeros(RUNS))
    out = _simulate(params, dists)
    np.testing.assert_allclose(out["d_lumped"], 0.5, atol=1e-6)
    np.testing.assert_array_equal(out["d_tilde"], out["d_lumped"])
    np.testing.assert_allclose(out["epsilon"], 0.5, atol=1e-6)
    assert np.all(np.isnan(out["corr_d_hat_d"]))  # d constant
    hold = _simulate(params)["eta_max_steady"]  # the hold alone, without the disturbance
    np.testing.assert_allclose(out["eta_max_steady"], 0.5 / 3.0 + hold, rtol=2e-3)  # superposed, nearly
    fast = _simulate(params.replace(timing=env.EpisodeSpec(control_dt=0.01, substeps=1)), dists)
    excess, excess_fast = out["eta_bound_ratio"] - 1.0, fast["eta_bound_ratio"] - 1.0
    assert np.all(excess > 0.1) and np.all((excess_fast > 0.0) & (excess_fast < 0.03))
    assert np.all((excess / excess_fast > 5.0) & (excess / excess_fast < 15.0))  # ~10x for a 10x shorter period


@pytest.mark.slow
def test_the_lumped_disturbance_matches_finite_differences_of_the_simulation():
    """Independent reference on the paper's default mismatch, FL alone: d = alpha'' - f_hat(alpha)
    - b_hat V with alpha'' the central difference of the simulated alpha_dot (100 Hz), at the fine
    samples strictly inside a control period (the held V jumps at the control instants, where
    alpha'' does too). Tolerance 1e-3 rad/s^2, 0.1 % of max |d| ~ 1.1 rad/s^2: the central
    difference's own error is O(dt^2 d''(t)) ~ 1e-5 and the float32 rounding of the states divided
    by 2 dt adds 1e-5 to 1e-4 (measured: at most 1.1e-4 rad/s^2); the rest is margin."""
    params = evaluate.env_params(evaluate.EvalConfig())
    out = _simulate(params)
    dt = float(params.timing.plant_dt)
    sub = params.timing.substeps
    nominal = params.controller.nominal
    i = np.arange(1, out["time"].size - 1)
    i = i[i % sub != 0]  # centred samples: i - 1 and i + 1 in the same control period
    for r in range(RUNS):
        acc = (out["alpha_dot"][r, i + 1] - out["alpha_dot"][r, i - 1]) / (2 * dt)
        v = out["voltage"][r, i // sub]
        ref = acc - np.asarray(plant.drift(nominal, out["alpha"][r, i])) - float(plant.input_gain(nominal)) * v
        np.testing.assert_allclose(out["d_lumped"][r, i], ref, atol=1e-3)
        assert np.abs(ref).max() > 0.5  # the reference is not trivially small


@pytest.mark.slow
def test_fl_alone_stays_inside_the_lyapunov_bound_on_the_default_plant():
    """(18): sup |eta| <= epsilon / lam over the steady window, for FL alone (d_hat = 0)."""
    out = _simulate(evaluate.env_params(evaluate.EvalConfig()))
    assert np.all(out["eta_bound_ratio"] <= 1.0), out["eta_bound_ratio"]
    assert np.all(out["inside_bound"] == 1.0)
    assert np.all(out["epsilon"] > 0.5) and np.all(np.isnan(out["corr_d_hat_d"]))
    steady = out["time"] >= 10.0
    np.testing.assert_allclose(out["d_tilde_rms_steady"], np.sqrt(np.mean(out["d_tilde"][:, steady] ** 2, axis=1)),
                               rtol=1e-5)


@pytest.mark.slow
def test_an_estimating_compensator_correlates_with_the_disturbance():
    """The ESO's d_hat tracks d: a correlation near 1 and a smaller d_tilde than FL alone."""
    params = evaluate.env_params(evaluate.EvalConfig())
    controllers, _ = compensators.build(["fl", "fl_eso"], params)
    res = evaluate.evaluate(evaluate.EvalConfig(runs=RUNS), controllers, params)
    assert np.all(res["fl_eso"]["corr_d_hat_d"] > 0.9)
    assert np.all(res["fl_eso"]["d_tilde_rms_steady"] < res["fl"]["d_tilde_rms_steady"])
    eso = res["fl_eso"]
    held = np.concatenate([np.repeat(eso["d_hat"], params.timing.substeps, axis=1), eso["d_hat"][:, -1:]], axis=1)
    np.testing.assert_allclose(eso["d_tilde"], eso["d_lumped"] - held, atol=1e-6)


def test_pearson_and_the_hold():
    x = jnp.arange(10.0)
    mask = jnp.ones(10, bool)
    assert float(stability.pearson(x, 2 * x + 1, mask)) == pytest.approx(1.0, abs=1e-6)
    assert float(stability.pearson(x, -x, mask)) == pytest.approx(-1.0, abs=1e-6)
    assert np.isnan(float(stability.pearson(jnp.zeros(10), x, mask)))
    np.testing.assert_array_equal(stability.held(jnp.array([1.0, 2.0]), 3), [1, 1, 1, 2, 2, 2, 2])
