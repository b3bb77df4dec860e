"""The zero-order hold's residual r and (18) with it (aerojax.stability): an independent NumPy
computation of r, the loop equation eta' + lam eta = d_tilde + r by finite differences, the bound
sup |eta| <= (epsilon + sup |r|) / lam on Table 1, its first order in the control period, and the
a-priori bound."""

import math

import numpy as np
import pytest

from aerojax import baselines, compensators, env, evaluate, networks, plant, stability
from aerojax import disturbance as dist_mod
from aerojax import reference as ref_mod

RUNS = 2


def _simulate(params, mean_fn=compensators.zero_compensator, policy=None):
    cfg = evaluate.EvalConfig(runs=RUNS)
    x0s, _, _ = evaluate.draw_conditions(cfg)
    out = evaluate.simulate(params, x0s, None, policy, mean_fn, cfg.steady_after)
    return {k: np.asarray(v) for k, v in out.items()}


def _exact(params):
    return params.replace(controller=params.controller.replace(nominal=params.plant))


@pytest.fixture(scope="module")
def table1():
    """FL, FL + PI and FL + ESO on Table 1 (the paper's set-up), as evaluate runs them."""
    cfg = evaluate.EvalConfig(runs=RUNS)
    params = evaluate.env_params(cfg)
    controllers, _ = compensators.build(["fl", "fl_int", "fl_eso"], params)
    return params, evaluate.evaluate(cfg, controllers, params)


def _numpy_residual(params, time, alpha, alpha_dot):
    """r on the fine grid in float64 from the trajectory (right-continuous: at t_k the new period's
    0), and its one-sided value at each t_k from the period ending there."""
    ref, lam, sub = params.reference, float(params.controller.lam), params.timing.substeps
    t = time.astype(np.float64)
    a, w = float(ref.amplitude), float(ref.omega)
    ad, ad_dot, ad_ddot = a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)
    m = plant.model(params.controller.nominal)
    f_hat = -float(m.omega0_sq) * np.sin(alpha.astype(np.float64))
    e, e_dot = alpha - ad, alpha_dot - ad_dot
    q = f_hat - ad_ddot + lam * e_dot + lam * (e_dot + lam * e)
    k = np.arange(t.size) // sub
    k = np.minimum(k, (t.size - 1) // sub - 1)  # the last sample belongs to the last period
    r = q - q[k * sub]
    left = q[sub::sub] - q[:-1:sub]  # r just before each t_{k+1}
    return r, left


@pytest.mark.slow
def test_the_residual_matches_numpy_and_the_loop_equation(table1):
    """Independent references for r, FL + ESO on Table 1 (d_tilde and r both nonzero): (i) the
    metric sup |r| equals the float64 NumPy r of the same trajectory over the steady window, one-sided
    values included; (ii) eta' + lam eta - d_tilde = r at every fine sample strictly inside a control
    period, eta' by the central difference of eta (100 Hz). Tolerances: (i) the float32 rounding of
    q (~1e-6 rad/s^2); (ii) 2e-3 rad/s^2 (1 % of sup |r| ~ 0.22): the central difference's error
    O(dt^2 eta''') and the float32 states over 2 dt (measured: at most 5e-4)."""
    params, res = table1
    out = res["fl_eso"]
    time, sub, lam = out["time"], params.timing.substeps, float(params.controller.lam)
    sim = _simulate(params, baselines.ESO_COMPENSATOR, baselines.eso_for(params))
    for i in range(RUNS):
        alpha, alpha_dot = sim["alpha"][i], sim["alpha_dot"][i]
        r, left = _numpy_residual(params, time, alpha, alpha_dot)
        steady = time >= 10.0
        sup = max(np.abs(r[steady]).max(), np.abs(left[time[sub::sub] >= 10.0]).max())
        assert sim["hold_residual_sup"][i] == pytest.approx(sup, rel=1e-4)
        assert sim["hold_residual_sup"][i] == pytest.approx(out["hold_residual_sup"][i], rel=1e-6)  # evaluate's
        ad = ref_mod.desired(params.reference, time)
        eta = (alpha_dot - np.asarray(ad[1])) + lam * (alpha - np.asarray(ad[0]))
        j = np.arange(1, time.size - 1)
        j = j[j % sub != 0]
        eta_dot = (eta[j + 1] - eta[j - 1]) / (2 * float(params.timing.plant_dt))
        np.testing.assert_allclose(eta_dot + lam * eta[j] - sim["d_tilde"][i, j], r[j], atol=2e-3)
        assert np.abs(r[j]).max() > 0.1  # not trivially small


@pytest.mark.slow
def test_the_bound_with_the_hold_holds_on_table_1(table1):
    """(18) with the hold: sup |eta| lam <= epsilon + sup |r| for FL, FL + PI and FL + ESO on
    Table 1, where the PI's and the ESO's eta exceed epsilon / lam alone (ratio > 1: the hold's
    share); FL alone is inside both, and inside the a-priori bound D_bar / lam."""
    params, res = table1
    fl = stability.a_priori_bound(params.plant, params.controller.nominal, 3.0, baselines.V_BOUND)
    assert np.all(res["fl"]["eta_max_steady"] <= fl.eta_bound)
    for name in ("fl", "fl_int", "fl_eso"):
        r = res[name]
        assert np.all(r["eta_bound_ratio_hold"] <= 1.0), (name, r["eta_bound_ratio_hold"])
        np.testing.assert_allclose(r["eta_bound_ratio_hold"],
                                   r["eta_max_steady"] * 3.0 / (r["epsilon"] + r["hold_residual_sup"]), rtol=1e-6)
    assert np.all(res["fl"]["eta_bound_ratio"] <= 1.0)
    assert np.all(res["fl_int"]["eta_bound_ratio"] > 1.0) and np.all(res["fl_eso"]["eta_bound_ratio"] > 1.0)


@pytest.mark.slow
def test_the_hold_alone_explains_eta_and_shrinks_first_order():
    """Exact model, no disturbance: d_tilde = 0 (epsilon = 0), so (18) alone bounds nothing
    (eta_bound_ratio NaN) while eta_max_steady lam <= sup |r|; and sup |r| halves with the control
    period (0.1, 0.05, 0.025 s; the same 10 substeps, 20 s episodes, steady from 10 s), as does eta."""
    base = _exact(evaluate.env_params(evaluate.EvalConfig()))
    sups, etas = [], []
    for dt in (0.1, 0.05, 0.025):
        out = _simulate(base.replace(timing=env.EpisodeSpec(duration=20.0, control_dt=dt, substeps=10)))
        assert np.all(out["epsilon"] == 0.0) and np.all(np.isnan(out["eta_bound_ratio"]))
        assert np.all(out["eta_max_steady"] * 3.0 <= out["hold_residual_sup"])
        assert np.all(out["eta_bound_ratio_hold"] <= 1.0) and np.all(out["eta_bound_ratio_hold"] > 0.0)
        sups.append(out["hold_residual_sup"].max())
        etas.append(out["eta_max_steady"].max())
    for s in (sups, etas):
        assert 1.8 < s[0] / s[1] < 2.2 and 1.8 < s[1] / s[2] < 2.2, s


def test_the_a_priori_bound():
    """D_bar is the sliding-mode rule's k (with the same ranges), computed by hand here; for FL alone
    the bound is informative (below the eta of not tracking, A sqrt(omega^2 + lam^2), checked by brute
    force over a period; FL's measured sup |eta| lies inside it: the test above); for the learned
    compensator (|d_hat| <= mean_bound) it is vacuous and weaker than FL's own."""
    params = evaluate.env_params(evaluate.EvalConfig())
    d_ext = 1.5 * dist_mod.DisturbanceRange().A_d_max
    with_d = stability.a_priori_bound(params.plant, params.controller.nominal, 3.0, baselines.V_BOUND, 0.0, d_ext)
    assert with_d.d_bar == pytest.approx(float(baselines.smc_design().k), rel=1e-9)
    w, wh = 1.075 * 9.81 * 7.95e-3 / 2.15e-2, 1.0 * 9.81 * 5e-3 / 1e-2
    b, bh = 2 * 5e-3 * 0.158 / 2.15e-2, 2 * 3e-3 * 0.2 / 1e-2
    fl = stability.a_priori_bound(params.plant, params.controller.nominal, 3.0, baselines.V_BOUND)
    assert fl.d_bar == pytest.approx(abs(w - wh) * math.sin(math.pi / 3) + abs(b - bh) * 40.0, rel=1e-9)
    t = np.linspace(0.0, 10.0, 100001)
    ad, ad_dot, _ = ref_mod.desired(params.reference, t)
    assert fl.eta_idle == pytest.approx(np.abs(np.asarray(ad_dot) + 3.0 * np.asarray(ad)).max(), rel=1e-6)
    assert not fl.vacuous and not fl.weaker_than_fl and fl.eta_bound == pytest.approx(fl.d_bar / 3.0)
    learned = stability.a_priori_bound(params.plant, params.controller.nominal, 3.0, baselines.V_BOUND,
                                       networks.NetConfig().mean_bound)
    assert learned.vacuous and learned.weaker_than_fl
    assert learned.epsilon_a == pytest.approx(fl.d_bar + networks.NetConfig().mean_bound)
