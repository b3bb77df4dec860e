"""One run description, flowing one way (issue 21): a checkpoint is evaluated, exported and
deployed in the environment it was trained in; the classical designs follow the episode; the
README's Python example runs."""

import json
import re
import pathlib

import numpy as np
import pytest

from aerojax import api, baselines, cli, deploy, env, evaluate, run, stopping, train

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT = {"episodes": 4, "chunk": 2, "eval_every": 0, "stop_return": "discounted"}
"""A short training's api.config fields."""


def _steady_rmse(time, error, after=10.0):
    m = time >= after
    return float(np.sqrt(np.mean(error[m] ** 2)))


@pytest.mark.slow
def test_a_lambda_run_is_evaluated_as_its_exported_controller_is_deployed(tmp_path, capsys):
    out, ev, policy = tmp_path / "R", tmp_path / "E", tmp_path / "p.npz"
    api.train(api.config(lam=1.5, spec__duration=20.0, **SHORT), api.runs(), out, progress=False)
    x0 = ["--alpha0", "0.7853981634", "--omega0", "0"]
    assert cli.evaluate_main(["--checkpoint", str(out), "--runs", "1", *x0, "--out", str(ev)]) == 0
    err = capsys.readouterr().err
    assert "lam 1.5 (checkpoint)" in err and "duration 20.0 (checkpoint)" in err
    doc = json.loads((ev / "metrics.json").read_text())
    assert doc["config"]["environment"]["lam"] == {"value": 1.5, "from": "checkpoint"}
    api.export_policy(out, policy)
    p = deploy.load(policy)
    true = {k: v for k, v in p.meta["trained_on"].items() if k != "preset"}
    for name, compensate in (("fl_rl", True), ("fl", False)):
        ctrl = deploy.Controller(p, compensate=compensate)
        sim = deploy.simulate(ctrl, (0.7853981634, 0.0), true, duration=20.0)
        rmse = _steady_rmse(sim["time"], sim["states"][:, 0] - ctrl.desired(sim["time"])[0])
        assert doc[name]["rmse_steady"] == pytest.approx(rmse, rel=1e-3), name
    # lambda = 1.5 is not the paper's 3: FL alone tracks about three times worse with it
    assert doc["fl"]["rmse_steady"] > 2.0 * 0.0600
    # an explicit flag overrides the checkpoint and says so
    assert cli.evaluate_main(["--checkpoint", str(out), "--runs", "1", *x0, "--lam", "3", "--out", str(ev), "--overwrite"]) == 0
    assert "lam 3.0 (--lam)" in capsys.readouterr().err
    assert json.loads((ev / "metrics.json").read_text())["fl"]["rmse_steady"] < 0.5 * doc["fl"]["rmse_steady"]


@pytest.mark.slow
def test_an_aero2_run_is_evaluated_on_aero2_and_the_eso_follows_the_control_period(tmp_path, capsys):
    out, ev = tmp_path / "A", tmp_path / "E"
    api.train(api.config(plant="aero2", spec__duration=12.0, **SHORT), api.runs(), out, progress=False)
    assert cli.evaluate_main(["--checkpoint", str(out), "--runs", "2", "--out", str(ev),
                              "--controller", "fl", "fl_rl", "fl_eso", "--control-dt", "0.05"]) == 0
    err = capsys.readouterr().err
    assert "plant aero2 (checkpoint)" in err and "v_max None (checkpoint)" in err and "control_dt 0.05 (--control-dt)" in err
    doc = json.loads((ev / "metrics.json").read_text())
    assert doc["config"]["environment"]["plant"]["value"] == "aero2"
    assert doc["config"]["fl_eso"] == {"omega_o": 10.0, "dt": 0.05}  # omega_o = 0.5 / dt of the episode
    assert doc["fl"]["max_abs_voltage"] <= 24.0 + 1e-4  # the AERO 2's amplifier limit, from the preset
    assert cli.evaluate_main(["--checkpoint", str(out), "--runs", "2", "--out", str(ev), "--plant", "paper", "--overwrite"]) == 0
    assert "plant paper (--plant)" in capsys.readouterr().err


def test_every_consumer_builds_the_environment_from_the_description():
    cfg = run.TrainConfig(lam=1.5, plant="aero2", v_max=18.0, spec=env.EpisodeSpec(control_dt=0.05))
    p = env.build(cfg)
    assert (float(p.controller.lam), p.v_max, p.timing.control_dt) == (1.5, 18.0, 0.05)
    assert p == train.env_params(cfg) == evaluate.env_params(evaluate.EvalConfig(), cfg)
    smc, eso = baselines.smc_for(p), baselines.eso_for(p)
    assert (smc.lam, eso.dt, eso.omega_o) == (1.5, 0.05, 10.0)
    assert smc.phi == pytest.approx(smc.k / (1.0 / 0.05 - 1.5))
    # a run's grid values reach its static configuration, and the environment built from it
    one = run.config_of(cfg, run.Run.make("baseline", 1e-4, 0, lam=2.0))
    assert float(env.build(one).controller.lam) == 2.0 and hash(one)
    # an evaluation without a checkpoint: the paper's set-up plus what is set explicitly
    base, source = evaluate.environment(evaluate.EvalConfig(plant="aero2"))
    assert base.plant == "aero2" and source["plant"]["from"] == "flag" and source["lam"]["from"] == "default"


@pytest.mark.slow
def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- python-api -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README.md has a Python API example after <!-- python-api -->"
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block.group(1), "README.md", "exec"), scope)  # noqa: S102
    hist = scope["hist"]
    assert len(hist["episode"]) == 4 * 100 and set(np.unique(hist["run"])) == {0, 1, 2, 3}
    res, source = scope["res"], scope["source"]
    assert set(res) == {"fl", "fl_rl"} and len(res["fl"]["rmse_steady"]) == 20
    assert source["plant"]["from"] == "checkpoint"
    assert deploy.load(tmp_path / "runs" / "nb" / "policy.npz").meta["source"]["gamma"] in (0.99, 0.999)
    ev = scope["api"].evaluations("runs/nb")  # the periodic evaluations as columns: after 0, 50, 100 episodes
    assert sorted(set(ev["episode"])) == [0, 50, 100] and len(ev["run"]) == 4 * 3
    d, done = scope["d"], scope["done"]  # the run directory read back as data, and what train returned
    assert d.finished and d.cfg == scope["cfg"] and d.runs == [r.to_dict() for r in scope["runs"]]
    assert [s["stop_episode"] for s in d.summaries] == [s["stop_episode"] for s in done.summaries]
    assert len(d.settings) == len(done.rows) == 4 and str(done.out) == "runs/nb"


def test_the_run_description_round_trips_and_hyper_names_every_traced_scalar():
    """Hyper's fields are kappa, w_baseline, exactly run.HYPER and the programs' data run.RUNTIME;
    a Run survives its config.json record; resolve leaves no None and reads the constants from the
    configuration."""
    import dataclasses

    assert [f.name for f in dataclasses.fields(run.Hyper)] == ["kappa", "w_baseline", *run.HYPER,
                                                              *(k for k in run.RUNTIME if k not in run.HYPER)]
    r = run.Run.make("reinforce", 1e-3, 4, mean_bound=5.0, gamma=0.99)
    assert run.Run.from_dict(json.loads(json.dumps(r.to_dict()))) == r
    assert r.settings == (("gamma", 0.99), ("mean_bound", 5.0))  # in HYPER's order
    with pytest.raises(ValueError, match="^settings: got 'gama'"):
        run.Run.make("baseline", 1e-3, 0, gama=0.9)
    with pytest.raises(ValueError, match="^algo: got 'ppo'"):
        run.Run("ppo", 1e-3, 0)
    h = run.resolve(run.TrainConfig(gamma=0.95), run.Hyper(kappa=1e-3, w_baseline=1.0, lam=2.0))
    assert (h.gamma, h.lam, h.delta) == (0.95, 2.0, run.TrainConfig().stop.delta)
    assert all(getattr(h, k) is not None for k in run.HYPER + run.RUNTIME)
    # numbers, so a resolved Hyper is a program's argument (online learning passes one): a string
    # of the configuration is its code
    assert all(isinstance(getattr(h, k), (int, float)) for k in run.HYPER + run.RUNTIME)
    assert (h.delta_mode, h.stop_return) == (stopping.MODES.index("relative"), run.STOP_RETURNS.index("eval"))
    assert (h.episodes, h.patience, h.ref_every) == (20_000, 2000, 400)
