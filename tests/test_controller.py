import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import controller as ctl
from aerojax import env, plant, rollout
from aerojax import reference as ref_mod


def test_control_law_gives_eq5_at_the_sampling_instant():
    """With the exact model, eta' = -lam eta - d_hat at the instant V_m is computed (closed loop, Eq. (5))."""
    p = plant.true_plant()
    c = ctl.Controller(nominal=p, lam=3.0)
    ref = ref_mod.Reference()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = jnp.asarray(rng.uniform(-1, 1, 2), jnp.float32)
        t = float(rng.uniform(0, 60))
        d_hat = float(rng.normal())
        des = ref_mod.desired(ref, t)
        v = ctl.voltage(c, x, des, d_hat)
        alpha_ddot = plant.vector_field(p, x, v, 0.0)[1]
        e, e_dot = ctl.tracking_error(x, des[0], des[1])
        eta = ctl.combined_error(3.0, e, e_dot)
        eta_dot = alpha_ddot - des[2] + 3.0 * e_dot
        assert float(eta_dot) == pytest.approx(float(-3.0 * eta - d_hat), abs=1e-4)


def _fl_episode(params, spec, x0=(0.8, 0.0), d_hat_fn=lambda obs, xi: 0.0):
    p = params.replace(timing=spec)
    return rollout.episode(p, env.init_state(p, jnp.asarray(x0)), d_hat_fn, jnp.zeros(spec.steps))


@pytest.mark.slow
def test_fl_with_exact_model_follows_eq5_up_to_the_hold_error():
    """eta(t) -> eta(0) exp(-lam t); the deviation is the zero-order-hold error, first order in
    the control period."""
    exact = env.paper_params().replace(
        controller=ctl.Controller(nominal=plant.true_plant(), lam=3.0))
    devs = []
    for control_dt in (0.1, 0.05, 0.025):
        spec = env.EpisodeSpec(duration=3.0, control_dt=control_dt, substeps=10)
        tr = _fl_episode(exact, spec)
        t_next = np.asarray(rollout.control_times(spec)) + control_dt
        eta0 = 3.0 * 0.8 - 0.0 - float(ref_mod.desired(exact.reference, 0.0)[1])
        devs.append(np.max(np.abs(np.asarray(tr.eta_next) - eta0 * np.exp(-3.0 * t_next))))
    ratios = devs[0] / devs[1], devs[1] / devs[2]
    assert all(1.6 < r < 2.5 for r in ratios), (devs, ratios)


def _steady_rms(e, spec):
    start = int(round(10.0 / spec.control_dt))
    return float(np.sqrt(np.mean(np.asarray(e)[start:] ** 2)))


@pytest.mark.slow
def test_fl_with_exact_model_tracks_up_to_the_hold_error():
    """The steady tracking error that remains with an exact model is the zero-order-hold error:
    a few mrad at 10 Hz, halving with the control period."""
    exact = env.paper_params().replace(
        controller=ctl.Controller(nominal=plant.true_plant(), lam=3.0))
    errs = []
    for control_dt in (0.1, 0.05, 0.025):
        spec = env.EpisodeSpec(control_dt=control_dt, substeps=10)
        errs.append(_steady_rms(_fl_episode(exact, spec).error, spec))
    assert errs[0] < 0.01, errs
    assert 1.6 < errs[0] / errs[1] < 2.5 and 1.6 < errs[1] / errs[2] < 2.5, errs


def test_fl_with_paper_mismatch_leaves_a_steady_error():
    spec = env.EpisodeSpec()
    e = np.asarray(_fl_episode(env.paper_params(), spec).error)
    rmse_steady = np.sqrt(np.mean(e[100:] ** 2))
    assert rmse_steady > 0.03, rmse_steady


@pytest.mark.slow
def test_the_ideal_compensator_closes_the_mismatch_gap():
    """d_hat solving f + b V(d_hat) = f_hat + b_hat V(d_hat) + d_hat exactly (computed from the
    true model) removes FL's steady error: the gap the learning has to close is a d_hat."""
    scn = env.paper_params()
    p, n, lam = scn.plant, scn.controller.nominal, scn.controller.lam
    ratio = plant.input_gain(n) / plant.input_gain(p)

    def ideal(obs, xi):
        e, e_dot = obs[0] - obs[2], obs[1] - obs[3]
        v_cmd = -scn.reference.omega ** 2 * obs[2] - lam * e_dot - lam * (e_dot + lam * e)
        return v_cmd * (1 - ratio) - plant.drift(n, obs[0]) + ratio * plant.drift(p, obs[0])

    spec = env.EpisodeSpec()
    exact = scn.replace(controller=ctl.Controller(nominal=p, lam=lam))
    e_fl = _steady_rms(_fl_episode(scn, spec).error, spec)
    e_id = _steady_rms(_fl_episode(scn, spec, d_hat_fn=ideal).error, spec)
    e_exact = _steady_rms(_fl_episode(exact, spec).error, spec)
    # as good as knowing the plant (the hold error remains), an order of magnitude below FL alone
    assert e_id < 1.2 * e_exact and e_id < 0.15 * e_fl, (e_id, e_exact, e_fl)
