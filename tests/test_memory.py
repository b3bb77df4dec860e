"""Memory for the learner and the hybrid (aerojax/memory.py): the integrator the trainer carries is
the PI's (checked against an independent NumPy integration of the recorded episode), a zero learned
term on top of FL + PI is FL + PI, and runs with `integral_input` or `base fl_int`, REINFORCE-with-
baseline and SAC, resume bit for bit and agree between evaluate --checkpoint, the export file
and deploy.simulate."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import api, baselines, compensators, deploy, env, evaluate, export, memory, networks, run, stopping, sweep, train
from aerojax.learners import pg

QUIET = sweep.HostConfig(progress=False)
SPEC = env.EpisodeSpec(duration=20.0)  # 200 control steps; the steady window is t >= 10 s
BASE = run.TrainConfig(episodes=4, chunk=2, eval_every=2, eval_runs=2, ref_every=1, spec=SPEC, plant="aero2",
                       v_max=12.0,
                       stop=stopping.StopRule(window=2, patience=2),
                       sac=run.SacConfig(sac_buffer=300, sac_warmup=50, sac_batch=32))
KINDS = {"integral": {"net": networks.NetConfig(integral_input=True, integral_scale=0.5)},
         "hybrid": {"base": "fl_int"},
         "both": {"net": networks.NetConfig(integral_input=True), "base": "fl_int"}}


def _cfg(kind: str) -> run.TrainConfig:
    return dataclasses.replace(BASE, **KINDS[kind])


def _numpy_integral(obs: np.ndarray, voltage: np.ndarray, pi: baselines.IntegralAction) -> np.ndarray:
    """I_k before step k: I_0 = 0, I_{k+1} = I_k + dt eta_k unless the voltage sits at the limit and
    eta would push it further (float64, written from the PI's description)."""
    out, c = [], 0.0
    for o, v in zip(obs.astype(np.float64), voltage.astype(np.float64)):
        out.append(c)
        eta = (o[1] - o[3]) + float(pi.lam) * (o[0] - o[2])
        if not (abs(v) >= float(pi.v_max) * (1 - 1e-6) and np.sign(v) * eta < 0):
            c += pi.dt * eta
    return np.array(out)


def test_without_memory_the_networks_and_programs_are_the_papers():
    cfg = run.TrainConfig()
    assert memory.of(cfg) is None and networks.n_inputs(cfg.net) == 4
    assert networks.input_scale(cfg.net) == cfg.net.obs_scale
    assert networks.n_inputs(_cfg("integral").net) == 5
    assert networks.input_scale(_cfg("integral").net) == (1.0, 1.0, 1.0, 1.0, 0.5)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["integral", "both"])
def test_the_training_rollout_carries_the_pis_integrator_and_learns_on_the_learned_term(kind):
    cfg = _cfg(kind)
    h = run.resolve(cfg, run.Hyper(kappa=jnp.float32(1e-3), w_baseline=jnp.float32(1.0)))
    params = train.init_params(cfg, jax.random.PRNGKey(3))
    traj = jax.jit(lambda a: pg.collect(cfg, a, jax.random.PRNGKey(4), jnp.int32(0), h))(params["actor"])
    mem = memory.of(cfg)
    obs, volts = np.asarray(traj.obs), np.asarray(traj.voltage)
    assert np.any(np.abs(volts) >= 12.0 * (1 - 1e-6))  # the anti-windup is exercised
    inputs, action, hidden = pg.taken(traj)
    np.testing.assert_allclose(np.asarray(inputs)[:, 4], _numpy_integral(obs, volts, mem.integrator),
                               rtol=1e-4, atol=1e-5)
    base = np.asarray(jax.vmap(lambda o, c: memory.base_term(mem, o, c))(traj.obs, jnp.asarray(inputs)[:, 4]))
    if kind == "integral":
        assert np.all(base == 0.0)
    else:  # d_hat = PI + u: the Gaussian (13) is over u alone
        assert np.max(np.abs(base)) > 1.0
    np.testing.assert_allclose(np.asarray(action) + base, np.asarray(traj.d_hat), rtol=1e-5, atol=1e-5)
    # the integral is an input of both networks: the loss has a gradient on its weights
    g = jax.grad(lambda p: pg.loss_fn(cfg, p, h.w_baseline, traj, h)[0])(params)
    assert float(jnp.abs(g["actor"]["layer_0"]["kernel"][4]).sum()) > 0
    assert float(jnp.abs(g["critic"]["layer_0"]["kernel"][4]).sum()) > 0


@pytest.mark.slow
def test_a_zero_learned_term_on_fl_plus_pi_is_fl_plus_pi_and_on_fl_is_fl():
    params = env.build(BASE)  # the AERO 2 preset at +-12 V: feasible; the anti-windup acts in the transient
    x0s = jnp.asarray([[0.9, 0.05], [0.6, -0.1]], jnp.float32)
    for kind, reference in (("hybrid", (baselines.INTEGRAL_COMPENSATOR, baselines.integral_for(params))),
                            ("integral", (evaluate.learned_mean_fn(BASE.net), networks.zero_output(
                                networks.init_params(jax.random.PRNGKey(0), BASE.net)["actor"])))):
        cfg = _cfg(kind)
        zero = networks.zero_output(networks.init_params(jax.random.PRNGKey(1), cfg.net)["actor"])
        mine = evaluate.simulate(params, x0s, None, (zero, memory.of(cfg)), evaluate.learned_memory_fn(cfg.net))
        ref = evaluate.simulate(params, x0s, None, reference[1], reference[0])
        np.testing.assert_allclose(np.asarray(mine["voltage"]), np.asarray(ref["voltage"]), rtol=1e-6, atol=1e-5)
        assert float(np.max(np.abs(np.asarray(mine["voltage"])))) == pytest.approx(12.0)


def _deploy_agrees(out, cfg: run.TrainConfig, tmp_path) -> None:
    """evaluate --checkpoint of run 0, its export and deploy.simulate of the file: the same voltages
    and steady RMSE to 1e-3 relative from the evaluation's first initial condition."""
    res, _ = api.evaluate_checkpoint(out, 0, ("fl_rl",), runs=2)
    path = api.export_policy(out, tmp_path / "policy.npz", 0)
    pol = deploy.load(path)
    assert pol.memory["base"] == cfg.base and pol.memory["integral_input"] == cfg.net.integral_input
    true = {k: v for k, v in pol.meta["trained_on"].items() if k != "preset"}
    x0 = np.asarray(evaluate.draw_conditions(evaluate.EvalConfig(runs=2))[0][0], np.float64)
    sim = deploy.simulate(deploy.Controller(pol), tuple(x0), true, duration=cfg.spec.duration)
    v_jax, v_np = np.asarray(res["fl_rl"]["voltage"][0]), sim["voltage"]
    assert np.max(np.abs(v_jax - v_np)) <= 1e-3 * np.max(np.abs(v_jax))
    err = sim["states"][:, 0] - deploy.Controller(pol).desired(sim["time"])[0]
    rmse = np.sqrt(np.mean(err[sim["time"] >= 10.0] ** 2))
    assert rmse == pytest.approx(float(res["fl_rl"]["rmse_steady"][0]), rel=1e-3)
    assert np.max(np.abs(res["fl_rl"]["d_hat"][0])) > 0.05  # the compensator acts


@pytest.mark.slow
@pytest.mark.parametrize("algo,kind", [("baseline", "both"), ("baseline", "hybrid"), ("sac", "integral"),
                                       ("sac", "hybrid")])
def test_memory_runs_resume_bit_for_bit_and_deploy_as_they_evaluate(algo, kind, tmp_path):
    cfg, runs = _cfg(kind), api.runs((algo,), (1e-3,), 2)
    whole = api.train(cfg, runs, tmp_path / "whole", host=QUIET)
    api.train(cfg, runs, tmp_path / "r", host=QUIET, max_chunks=1)  # stopped after chunk 1, saved
    resumed = api.train(None, None, tmp_path / "r", resume=True, host=QUIET)
    a, b = api.read(tmp_path / "whole"), api.read(tmp_path / "r")
    for key, col in a.history().items():
        np.testing.assert_array_equal(col, b.history()[key])
    assert whole.summaries == resumed.summaries
    _deploy_agrees(tmp_path / "r", cfg, tmp_path)


def test_a_grid_over_lam_with_the_hybrid_is_refused_in_one_line(tmp_path):
    runs = api.runs(("baseline",), (1e-3,), 1, grid={"lam": (2.0, 3.0)})
    with pytest.raises(ValueError, match=r"^lam: got a grid over lam with base fl_int; expected lam fixed"):
        api.train(_cfg("hybrid"), runs, tmp_path / "x", host=QUIET)
    assert not (tmp_path / "x").exists()


def test_policy_files_of_version_1_still_load(tmp_path):
    actor = networks.init_params(jax.random.PRNGKey(2), BASE.net)["actor"]
    meta, arrays = export.document(BASE, actor, {"test": True})
    assert meta["version"] == deploy.FORMAT_VERSION == 2 and meta["memory"] is None
    old = {k: v for k, v in meta.items() if k != "memory"}
    old["version"] = 1
    path = export.write(tmp_path / "old.npz", old, arrays)
    pol = deploy.load(path)
    assert pol.memory is None
    s = np.array([0.5, 0.1, 0.4, 0.2])
    assert float(pol.d_hat(s)) == pytest.approx(float(networks.d_hat_deploy(BASE.net, actor, jnp.asarray(s,
                                                                                                     jnp.float32))),
                                                rel=1e-5, abs=1e-6)
    broken = dict(meta, memory={"base": "fl_int"})
    with pytest.raises(deploy.PolicyError, match="memory has no 'integral_input'"):
        deploy.load(export.write(tmp_path / "broken.npz", json.loads(json.dumps(broken)), arrays))


@pytest.mark.slow
def test_the_integrator_holds_at_the_limit_it_runs_under_not_the_trainings(tmp_path):
    """A hybrid trained at +-24 V and run at +-12 V (an evaluation under another limit, export
    --v-max): with its training's limit its integrator winds up; at the limit it is clipped to
    (memory.at_limit, applied by compensators.build and deploy.Controller) it is FL + PI at +-12 V."""
    cfg24 = dataclasses.replace(_cfg("hybrid"), v_max=24.0)
    params12 = env.build(BASE)
    pi12, mem24 = baselines.integral_for(params12), memory.of(cfg24)
    assert float(mem24.integrator.k_p) == float(pi12.k_p) and float(mem24.integrator.v_max) == 24.0
    zero = networks.zero_output(networks.init_params(jax.random.PRNGKey(1), cfg24.net)["actor"])
    fn = evaluate.learned_memory_fn(cfg24.net)
    x0s = jnp.asarray([[0.9, 0.05], [0.6, -0.1]], jnp.float32)
    ref = np.asarray(evaluate.simulate(params12, x0s, None, pi12, baselines.INTEGRAL_COMPENSATOR)["voltage"])
    built, _ = compensators.build(("fl_rl",), params12, (fn, (zero, mem24)))
    assert float(built["fl_rl"][1][1].integrator.v_max) == 12.0
    held = np.asarray(evaluate.simulate(params12, x0s, None, built["fl_rl"][1], fn)["voltage"])
    np.testing.assert_allclose(held, ref, rtol=1e-6, atol=1e-5)
    wound = np.asarray(evaluate.simulate(params12, x0s, None, (zero, mem24), fn)["voltage"])
    assert np.max(np.abs(wound - ref)) > 1.0  # the training's limit: it integrates on at the clip
    meta, arrays = export.document(cfg24, zero, {"test": True}, v_max=12.0)
    pol = deploy.load(export.write(tmp_path / "p.npz", meta, arrays))
    true = {k: v for k, v in pol.meta["trained_on"].items() if k != "preset"}
    sim = deploy.simulate(deploy.Controller(pol), tuple(np.asarray(x0s[0], np.float64)), true,
                          duration=BASE.spec.duration)
    np.testing.assert_allclose(sim["voltage"], ref[0], rtol=1e-3, atol=1e-3 * 12.0)
