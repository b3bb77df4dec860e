"""Export (aerojax.export) and the JAX-free controller (aerojax.deploy): the NumPy controller is
the JAX one, in open and closed loop; bad files get one line."""

import functools
import json
import re
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import api, cli, deploy, env, evaluate, export, networks, plant, rollout
from aerojax import run as run_mod

CFG = run_mod.TrainConfig()


@functools.lru_cache(maxsize=None)
def _actor(scale=0.6):
    """The test actor, drawn in NumPy (a jitted draw through the Flax init compiled 4.6 s, in each
    test process): the layout of networks.init_params(key, CFG.net)["actor"], kernels of standard
    deviation sqrt(2 / fan-in) (the hidden layers' orthogonal init has it) and every leaf moved by
    `scale` N(0, 1) / size^(1/4), so the compensator is well away from zero (the initial actor's
    output layer has gain 0.01); jax arrays, so no test can alter another's."""
    rng = np.random.default_rng(2)
    widths = (networks.n_inputs(CFG.net), *CFG.net.hidden, 1)
    actor = {}
    for i, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:])):
        kernel = rng.normal(size=(n_in, n_out)) * np.sqrt(2.0 / n_in)
        actor[f"layer_{i}"] = {"kernel": kernel, "bias": np.zeros(n_out)}
    actor["log_std"] = np.asarray(CFG.net.log_std_init)
    moved = jax.tree.map(lambda x: x + scale * rng.normal(size=x.shape) / np.sqrt(max(x.size, 1) ** 0.5), actor)
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), moved)


def _policy_file(tmp_path, actor, cfg=CFG, v_max=None, name="p.npz"):
    meta, arrays = export.document(cfg, actor, {"test": True}, v_max)
    return export.write(tmp_path / name, meta, arrays)


@pytest.mark.slow
@pytest.mark.parametrize("v_max", [None, 18.0])
def test_numpy_controller_equals_the_jax_controller_over_an_episode(tmp_path, v_max):
    actor = _actor()
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, actor, v_max=v_max)))
    params = env.paper_params(v_max=v_max)
    traj = jax.jit(lambda s: rollout.episode(params, s, lambda obs, xi: networks.d_hat_deploy(CFG.net, actor, obs),
                                             jnp.zeros(600)))(env.init_state(params, jnp.array([0.9, 0.05])))
    obs, volts = np.asarray(traj.obs), np.asarray(traj.voltage)
    w2 = ctrl.omega ** 2  # alpha_d'' = -omega^2 alpha_d for the sinusoidal reference
    mine = np.array([ctrl.law(o[0], o[1], o[2], o[3], -w2 * float(o[2])) for o in obs])
    np.testing.assert_allclose(mine, volts, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ctrl.policy.d_hat(obs), traj.d_hat, rtol=1e-5, atol=1e-6)
    # the controller's own reference (float64) is aerojax's (float32, with t in float32: 4e-6 s
    # resolution at 60 s) to float32 rounding, so step() on time alone agrees too, to the 1e-4 V
    # that a few 1e-6 rad of reference make through lam^2 / b_hat = 75
    t = np.asarray(rollout.control_times(params.timing))
    np.testing.assert_allclose(np.stack(ctrl.desired(t)[:2], 1), obs[:, 2:], atol=5e-6)
    stepped = np.array([ctrl.step(o[0], o[1], k * 0.1) for k, o in enumerate(obs)])
    np.testing.assert_allclose(stepped, volts, atol=1e-3)
    assert np.max(np.abs(traj.d_hat)) > 0.5  # the compensator is doing something
    if v_max is not None:
        assert np.max(np.abs(mine)) == pytest.approx(v_max)


@pytest.mark.slow
def test_the_numpy_mean_is_the_one_forward_pass_for_any_bound_slope_and_scaling(tmp_path):
    """deploy's NumPy mirror of the actor = networks.actor_forward (the forward pass of training,
    the rollout trace and export), with a non-default bound, slope and input scaling."""
    cfg = run_mod.TrainConfig(net=networks.NetConfig(mean_bound=4.0, mean_slope=3.0, obs_scale=(1.0, 2.0, 0.5, 3.0)))
    actor = _actor()
    obs = 2.0 * np.asarray(jax.random.normal(jax.random.PRNGKey(5), (200, 4)))
    pol = deploy.load(_policy_file(tmp_path, actor, cfg))
    mu = np.asarray(networks.actor_forward(cfg.net, actor, jnp.asarray(obs, jnp.float32))[0])
    np.testing.assert_allclose(pol.d_hat(obs), mu, rtol=1e-5, atol=1e-6)
    assert np.max(np.abs(mu)) > 2.0 and np.max(np.abs(mu)) <= 4.0  # the bound acts


@pytest.mark.slow
def test_numpy_closed_loop_reproduces_the_evaluation(tmp_path):
    actor = _actor()
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, actor)))
    x0 = np.array([[0.7, -0.05]], np.float32)
    out = evaluate.simulate(env.paper_params(), jnp.asarray(x0), None, actor, evaluate.learned_mean_fn(CFG.net))
    tp = plant.true_plant()
    sim = deploy.simulate(ctrl, tuple(x0[0].astype(float)), {k: float(getattr(tp, k)) for k in
                                                              ("I_p", "M_b", "D_m", "K_v", "D_t", "g")})
    a_d = np.asarray(ctrl.desired(sim["time"])[0], np.float64)
    err = sim["states"][:, 0] - a_d
    steady = sim["time"] >= 10.0
    rmse = np.sqrt(np.mean(err[steady] ** 2))
    assert rmse == pytest.approx(float(out["rmse_steady"][0]), rel=2e-3)
    fl = deploy.Controller(ctrl.policy, compensate=False)  # and the compensator matters
    sim_fl = deploy.simulate(fl, tuple(x0[0].astype(float)), {k: float(getattr(tp, k)) for k in
                                                              ("I_p", "M_b", "D_m", "K_v", "D_t", "g")})
    assert np.sqrt(np.mean((sim_fl["states"][:, 0] - a_d)[steady] ** 2)) != pytest.approx(rmse, rel=0.05)


def test_bad_files_get_one_line(tmp_path):
    good = _policy_file(tmp_path, _actor())
    with pytest.raises(deploy.PolicyError, match="no such file"):
        deploy.load(tmp_path / "missing.npz")
    broken = tmp_path / "broken.npz"
    broken.write_bytes(good.read_bytes()[:200])
    with pytest.raises(deploy.PolicyError, match="not a readable policy file"):
        deploy.load(broken)
    data = dict(np.load(good))
    meta = json.loads(str(data.pop("meta")))
    for change, message in (({"version": 99}, "version 99; this aerojax reads versions 1, 2"),
                            ({"format": "other"}, "format 'other'")):
        np.savez(tmp_path / "v.npz", meta=np.array(json.dumps({**meta, **change})), **data)
        with pytest.raises(deploy.PolicyError, match=message) as exc:
            deploy.load(tmp_path / "v.npz")
        assert "\n" not in str(exc.value)
    np.savez(tmp_path / "s.npz", meta=np.array(json.dumps(meta)), **{**data, "layer1/kernel": np.zeros((3, 3), np.float32)})
    with pytest.raises(deploy.PolicyError, match="layer 1 has shape"):
        deploy.load(tmp_path / "s.npz")


def test_deploy_does_not_import_jax(tmp_path):
    path = _policy_file(tmp_path, _actor())
    code = ("import sys; from aerojax import deploy; c = deploy.Controller(deploy.load(sys.argv[1])); "
            "v = c.step(0.5, 0.0, 1.0); bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'flax')]; "
            "assert not bad, bad; print(v)")
    res = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert np.isfinite(float(res.stdout))


@pytest.mark.slow
def test_export_cli_from_a_training(tmp_path, capsys):
    run = tmp_path / "run"
    cfg = api.config(episodes=2, chunk=2, eval_every=0, stop_return="discounted", stop__window=1, stop__patience=1,
                     v_max=20.0)
    api.train(cfg, api.runs(seeds=2), run, progress=False)
    assert cli.export_main(["--checkpoint", str(run), "--run", "1", "--out", str(tmp_path / "pol.npz")]) == 0
    pol = deploy.load(tmp_path / "pol.npz")
    assert pol.meta["v_max"] == 20.0 and pol.meta["source"]["index"] == 1 and pol.meta["lam"] == 3.0
    saved = np.load(run / "params.npz")
    kernel = [k for k in saved.files if "actor" in k and "layer_0" in k and "kernel" in k][0]
    np.testing.assert_array_equal(pol.layers[0][0], saved[kernel][1])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli.export_main(["--checkpoint", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and err.startswith("error: --checkpoint:")


TRUE = {k: float(getattr(plant.true_plant(), k)) for k in ("I_p", "M_b", "D_m", "K_v", "D_t", "g")}


class VirtualClock:
    def __init__(self):
        self.t = 100.0
        self.jumps = {}

    def __call__(self):
        return self.t

    def sleep(self, s):
        self.t += s
        self.t += self.jumps.pop(round(self.t, 6), 0.0)


class Recording(deploy.SimulatedPlant):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.writes, self.disabled = [], False

    def write(self, volts):
        self.writes.append(volts)
        super().write(volts)

    def disable(self):
        super().disable()
        self.disabled = True


def test_real_time_loop_in_virtual_time_is_the_closed_loop(tmp_path):
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, _actor())))
    clock = VirtualClock()
    res = deploy.run_loop(ctrl, deploy.SimulatedPlant(TRUE, (0.7, -0.05), clock=clock), 60.0, clock=clock,
                          sleep=clock.sleep)
    ref = deploy.simulate(deploy.Controller(ctrl.policy), (0.7, -0.05), TRUE)
    assert res["stopped"] == "done" and res["periods"] == 600 and res["deadline_misses"] == 0
    np.testing.assert_allclose(res["log"][:, 1], ref["states"][:-1:10, 0], atol=1e-9)
    np.testing.assert_allclose(res["log"][:, 4], ref["voltage"], atol=1e-6)
    assert res["jitter_ms"]["max"] < 1e-6


def test_safety_stop_writes_zero_volts(tmp_path):
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, _actor())))
    clock = VirtualClock()
    io = Recording(TRUE, (1.6, 0.0), clock=clock)
    res = deploy.run_loop(ctrl, io, 5.0, pitch_limit=1.5, clock=clock, sleep=clock.sleep)
    assert res["stopped"] == "pitch limit" and res["periods"] == 0 and io.writes == [0.0, 0.0] and io.disabled

    class Failing(deploy.Controller):
        def step(self, *a):
            if len(io.writes) > 3:
                raise RuntimeError("sensor bus")
            return super().step(*a)

    io = Recording(TRUE, (0.5, 0.0), clock=clock)
    with pytest.raises(RuntimeError, match="sensor bus"):
        deploy.run_loop(Failing(ctrl.policy), io, 5.0, clock=clock, sleep=clock.sleep)
    assert io.writes[-1] == 0.0 and io.disabled and io.v == 0.0


@pytest.mark.slow
def test_deadline_misses_are_counted_and_skipped(tmp_path):
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, _actor())))
    clock = VirtualClock()
    clock.jumps = {round(100.0 + 1.0, 6): 0.35}  # the process stalls for 0.35 s at t = 1 s
    res = deploy.run_loop(ctrl, deploy.SimulatedPlant(TRUE, (0.5, 0.0), clock=clock), 3.0, clock=clock,
                          sleep=clock.sleep)
    assert res["deadline_misses"] == 3 and res["periods"] == 30 - 3 and res["stopped"] == "done"
    assert res["jitter_ms"]["max"] == pytest.approx(50.0, abs=1e-3)  # the first period after the stall


def test_deploy_cli_runs_in_real_time_and_rejects_a_bad_file(tmp_path, capsys):
    path = _policy_file(tmp_path, _actor())
    log = tmp_path / "log.csv"
    assert deploy.main(["--policy", str(path), "--sim", "--duration", "0.5", "--log", str(log)]) == 0
    out = capsys.readouterr().out
    m = re.search(r"(\d+) periods, stopped: done; deadline misses (\d+)", out)
    assert m and int(m.group(1)) + int(m.group(2)) == 5, out  # a stall of the machine skips periods, never adds
    assert log.read_text().splitlines()[0] == "t,alpha,alpha_dot,d_hat,voltage,lateness"
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    assert deploy.main(["--policy", str(tmp_path / "bad.npz"), "--sim"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --policy:")


def test_a_non_finite_reading_stops_the_loop_at_zero_volts(tmp_path):
    ctrl = deploy.Controller(deploy.load(_policy_file(tmp_path, _actor())))
    clock = VirtualClock()

    class Glitch(Recording):
        def read(self):
            alpha, rate = super().read()
            return (alpha, float("nan")) if len(self.writes) >= 4 else (alpha, rate)

    io = Glitch(TRUE, (0.5, 0.0), clock=clock)
    res = deploy.run_loop(ctrl, io, 5.0, clock=clock, sleep=clock.sleep)
    assert res["stopped"] == "non-finite reading" and res["periods"] == 4
    assert io.writes[-1] == 0.0 and io.disabled and np.isfinite(io.writes).all()


@pytest.mark.parametrize("duration", ["0", "-1", "nan", "inf"])
def test_the_deploy_cli_rejects_a_bad_duration_in_one_line(duration, tmp_path, capsys):
    path = _policy_file(tmp_path, _actor())
    assert deploy.main(["--policy", str(path), "--sim", "--duration", duration]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --duration"), err
