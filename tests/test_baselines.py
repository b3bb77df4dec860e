"""The smooth sliding-mode baseline: its design rule, its steady state on a constant disturbance
with the exact model, and the evaluation protocol."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import baselines, cli, controller, env, plant, rollout
from aerojax import disturbance as dist_mod
from aerojax import reference as ref_mod


def test_design_rule_by_hand():
    p = baselines.smc_design()
    w_true, w_nom = 1.075 * 9.81 * 7.95e-3 / 2.15e-2, 1.0 * 9.81 * 5e-3 / 1e-2
    b_true, b_nom = 2 * 5e-3 * 0.158 / 2.15e-2, 2 * 3e-3 * 0.2 / 1e-2
    k = abs(w_true - w_nom) * math.sin(math.pi / 3) + abs(b_true - b_nom) * 40.0 + 1.5 * 0.5
    assert float(p.k) == pytest.approx(k, rel=1e-6) and float(p.phi) == pytest.approx(k / 7.0, rel=1e-6)
    assert (3.0 + float(p.k) / float(p.phi)) * 0.1 == pytest.approx(1.0)


def _eta_final(compensator, params_c, d):
    """FL with the exact model (controller = plant) under a constant disturbance d, holding alpha_d = 0
    (a set point: with the zero-order hold a moving reference adds an error of its own): eta after 30 s."""
    exact = env.paper_params(controller=controller.Controller(plant.true_plant(), 3.0),
                             timing=env.EpisodeSpec(duration=30.0))
    state0 = env.init_state(exact, jnp.array([0.3, 0.0]), reference=ref_mod.Reference(amplitude=0.0),
                            disturbance=dist_mod.Disturbance(A_d=d, w_d=0.0))
    traj = jax.jit(lambda s: rollout.episode(exact, s, lambda obs, xi: compensator(params_c, obs),
                                             jnp.zeros(300)))(state0)
    return float(traj.eta_next[-1]), np.asarray(traj.eta_next)


@pytest.mark.slow
@pytest.mark.parametrize("d", [0.4, -0.9])
def test_constant_disturbance_with_the_exact_model(d):
    """FL leaves eta = d / lam; inside the boundary layer the sliding term leaves d / (lam + k / phi)."""
    p = baselines.smc_design()
    fl, _ = _eta_final(lambda q, obs: 0.0 * obs[0], None, d)
    assert fl == pytest.approx(d / 3.0, rel=1e-3)
    smc, trace = _eta_final(baselines.smc_compensator, p, d)
    assert smc == pytest.approx(d / (3.0 + float(p.k) / float(p.phi)), rel=1e-3)
    assert np.max(np.abs(trace[-100:] - smc)) < 1e-4  # settled, no chattering
    # outside the layer the term saturates at k: a disturbance larger than k is not rejected
    big, _ = _eta_final(baselines.smc_compensator, p, 2.0 * float(p.k))
    assert big == pytest.approx((2.0 * float(p.k) - float(p.k)) / 3.0, rel=1e-3)


@pytest.mark.slow
def test_evaluate_cli_compares_the_controllers(tmp_path, capsys):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "4", "--controller", "fl", "fl_smc"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc) >= {"fl", "fl_smc"} and doc["config"]["fl_smc"]["k"] > 0
    assert doc["fl_smc"]["rmse_steady"] < 0.5 * doc["fl"]["rmse_steady"]
    with pytest.raises(SystemExit) as exc:
        cli.evaluate_main(["--out", str(out), "--controller", "fl_rl"])
    assert exc.value.code == 2 and "--checkpoint" in capsys.readouterr().err


def _eso_run(d, x0=(0.3, 0.0), exact=True):
    ctrl_model = plant.true_plant() if exact else plant.nominal_plant()
    params = env.paper_params(controller=controller.Controller(ctrl_model, 3.0), timing=env.EpisodeSpec(duration=30.0))
    eso = baselines.eso_design(nominal=ctrl_model)
    state0 = env.init_state(params, jnp.array(x0), reference=ref_mod.Reference(amplitude=0.0),
                            disturbance=dist_mod.Disturbance(A_d=d, w_d=0.0))
    c0 = baselines.eso_init(eso, env.observe(state0))
    traj = jax.jit(lambda s: rollout.episode(
        params, s, lambda obs, xi, c: baselines.eso_d_hat(eso, obs, c), jnp.zeros(300),
        observer=(c0, lambda c, obs, v: baselines.eso_update(eso, c, obs, v))))(state0)
    return traj


@pytest.mark.slow
@pytest.mark.parametrize("d", [0.4, -0.9])
def test_eso_converges_on_a_constant_disturbance_with_the_exact_model(d):
    traj = _eso_run(d)
    d_hat = np.asarray(traj.d_hat)
    assert d_hat[0] == 0.0 and d_hat[-1] == pytest.approx(d, rel=1e-4)
    assert abs(float(traj.eta_next[-1])) < 1e-4  # the estimate cancels d: eta -> 0, where FL leaves d / lam
    # the estimation error decays like the double observer pole 1 - omega_o dt = 0.5 per period
    err = np.abs(d_hat - d)
    assert err[40] < 1e-3 * abs(d) and err[10] > err[20] > err[40]


def test_observer_path_leaves_the_stateless_rollout_unchanged():
    """The same compensator written as a stateful observer (a state that is never used) gives the
    stateless rollout's trajectory bit for bit."""
    params = env.paper_params()
    state0 = env.init_state(params, jnp.array([0.6, 0.0]))
    f = lambda obs: 0.5 * jnp.tanh(obs[0] - obs[2])  # noqa: E731
    plain = jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi: f(obs), jnp.zeros(600)))(state0)
    obs_path = jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi, c: f(obs), jnp.zeros(600),
                                                 observer=(jnp.zeros(2), lambda c, obs, v: c + v)))(state0)
    for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(obs_path), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_evaluate_cli_runs_the_observer(tmp_path):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "3", "--controller", "fl", "fl_eso", "--disturbance"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["fl_eso"]["omega_o"] == 5.0
    assert doc["fl_eso"]["rmse_steady"] < 0.5 * doc["fl"]["rmse_steady"]
