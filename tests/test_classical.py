"""The classical answers to a steady model mismatch: FL + integral action (a PI on eta), oracle FL
(the true plant as the model) and FL with lambda retuned, each on a known answer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import baselines, compensators, controller, env, evaluate, plant, retune, rollout
from aerojax import disturbance as dist_mod
from aerojax import reference as ref_mod


def _set_point_run(compensator, d, exact=True, v_max=None, x0=(0.3, 0.0)):
    """alpha_d = 0 under a constant injected d (rad/s^2), 30 s; returns (trajectory, design)."""
    model = plant.true_plant() if exact else plant.nominal_plant()
    params = env.paper_params(controller=controller.Controller(model, 3.0), timing=env.EpisodeSpec(duration=30.0),
                              v_max=v_max)
    state0 = env.init_state(params, jnp.array(x0), reference=ref_mod.Reference(amplitude=0.0),
                            disturbance=dist_mod.Disturbance(A_d=d, w_d=0.0))
    if compensator is None:
        traj = jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi: 0.0, jnp.zeros(300)))(state0)
        return traj, None
    p = baselines.integral_for(params)
    c0 = baselines.integral_init(p, env.observe(state0))
    traj = jax.jit(lambda s: rollout.episode(
        params, s, lambda obs, xi, c: baselines.integral_d_hat(p, obs, c), jnp.zeros(300),
        observer=(c0, lambda c, obs, v: baselines.integral_update(p, c, obs, v))))(state0)
    return traj, p


@pytest.mark.slow
@pytest.mark.parametrize("d", [0.5, -0.9])
def test_integral_action_removes_a_constant_disturbance_at_a_set_point(d):
    """FL alone leaves eta = d / lam, so e = d / lam^2; the PI on eta drives e and eta to zero and
    its d_hat to d (exact model: d is the injected disturbance alone)."""
    fl, _ = _set_point_run(None, d)
    e_fl = float(fl.obs[-1, 0])
    assert e_fl == pytest.approx(d / 9.0, rel=1e-3)
    traj, p = _set_point_run(True, d)
    assert float(p.k_p) == 7.0 and float(p.k_i) == 25.0
    assert abs(float(traj.obs[-1, 0])) < 1e-5 and abs(float(traj.eta_next[-1])) < 1e-5
    assert float(traj.d_hat[-1]) == pytest.approx(d, rel=1e-4)


@pytest.mark.parametrize("lam, dt", [(3.0, 0.1), (3.0, 0.05), (3.0, 0.2), (1.0, 0.1), (12.0, 0.1)])
def test_the_eta_loop_with_the_hold_is_stable(lam, dt):
    """The sampled eta loop: eta_{k+1} = a eta_k + (1 - a) / lam (d - d_hat_k), a = exp(-lam dt),
    d_hat_k = k_p eta_k + k_i I_k, I_{k+1} = I_k + dt eta_k: spectral radius < 1."""
    p = baselines.integral_design(lam, dt)
    a, g = np.exp(-lam * dt), (1 - np.exp(-lam * dt)) / lam
    m = np.array([[a - g * float(p.k_p), -g * float(p.k_i)], [dt, 1.0]])
    assert max(abs(np.linalg.eigvals(m))) < 0.95


@pytest.mark.slow
def test_anti_windup_holds_the_integrator_at_the_limit():
    p = baselines.integral_design(v_max=24.0)
    obs = jnp.array([0.1, 0.0, 0.0, 0.0])  # eta = lam e = 0.3 > 0
    c = jnp.float32(2.0)
    assert float(baselines.integral_update(p, c, obs, jnp.float32(10.0))) == pytest.approx(2.0 + 0.1 * 0.3)
    assert float(baselines.integral_update(p, c, obs, jnp.float32(-24.0))) == 2.0  # would push V lower still
    assert float(baselines.integral_update(p, c, obs, jnp.float32(24.0))) == pytest.approx(2.03)  # unwinds
    # a disturbance 24 V cannot cancel (4 rad/s^2 against b 24 V = 1.8): the voltage sits at -24 V
    # from the start with eta > 0, so the integral k_i I = d_hat - k_p eta never moves from 0;
    # without the anti-windup it grows all the time
    traj, _ = _set_point_run(True, 4.0, v_max=24.0)
    obs, d_hat = np.asarray(traj.obs, np.float64), np.asarray(traj.d_hat, np.float64)
    eta = (obs[:, 1] - obs[:, 3]) + 3.0 * (obs[:, 0] - obs[:, 2])
    assert np.all(np.asarray(traj.voltage) == -24.0) and np.all(eta > 0)
    assert np.max(np.abs(d_hat - 7.0 * eta)) < 1e-4
    free = np.cumsum(0.1 * eta)[-2]  # what I would reach integrating freely
    assert 25.0 * free > 100.0


def _evaluate(names, **kw):
    cfg = evaluate.EvalConfig(runs=8, **kw)
    params = evaluate.env_params(cfg)
    controllers, designs = compensators.build(names, params)
    return evaluate.evaluate(cfg, controllers, params), designs


@pytest.mark.slow
def test_oracle_fl_is_fl_with_the_true_model_and_leaves_the_hold_error():
    """fl_oracle equals FL simulated in an environment whose model is the true plant, run by run
    (also on perturbed plants: the model follows each run's plant), and its steady error is the
    zero-order hold's (a few mrad), far below FL's."""
    res, _ = _evaluate(["fl", "fl_oracle"], param_spread=0.2)
    cfg = evaluate.EvalConfig(runs=8, param_spread=0.2)
    params = evaluate.env_params(cfg)
    x0s, _, plants = evaluate.draw_conditions(cfg, params.plant)
    for i in (0, 5):
        p_i = params.replace(plant=jax.tree.map(lambda x: x[i], plants))
        exact = p_i.replace(controller=p_i.controller.replace(nominal=p_i.plant))
        one = evaluate.simulate(exact, x0s[i:i + 1], None, None, compensators.zero_compensator)
        np.testing.assert_allclose(res["fl_oracle"]["rmse_steady"][i], np.asarray(one["rmse_steady"])[0], rtol=1e-5)
    assert np.all(res["fl_oracle"]["rmse_steady"] < 0.01) and np.all(res["fl_oracle"]["rmse_steady"] < res["fl"]["rmse_steady"])


@pytest.mark.slow
def test_lambda_retuning_takes_the_best_lambda_within_the_voltage_budget():
    params = evaluate.env_params(evaluate.EvalConfig())
    lam, table = retune.retuned_lam(params)
    assert 3.0 in table and table[3.0]["within_budget"]
    ok = {k: v for k, v in table.items() if v["within_budget"]}
    assert lam == min(ok, key=lambda k: ok[k]["steady_rmse"])
    assert table[lam]["rms_voltage"] <= 1.1 * table[3.0]["rms_voltage"]
    assert any(not v["within_budget"] and v["steady_rmse"] < table[lam]["steady_rmse"] for v in table.values())
    res, designs = _evaluate(["fl", "fl_lam"])
    assert designs["fl_lam"]["lam"] == lam
    if lam != 3.0:
        assert res["fl_lam"]["rmse_steady"].mean() < res["fl"]["rmse_steady"].mean()
