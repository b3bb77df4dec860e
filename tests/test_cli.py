import json
import struct

import numpy as np
import pytest
from tensorboardX.proto import event_pb2

import aerojax
from aerojax import __main__ as aerojax_main
from aerojax import cli, deploy, grid, launch, run, sweep, train
from aerojax.identify import __main__ as identify_main
from aerojax.cli.training import parse_training, training_config, training_parser
from aerojax.rundir import tables


def _events(logdir):
    """Every Event of the TFRecord event files in logdir (length, crc, Event, crc), in order."""
    for f in sorted(logdir.glob("events.out.tfevents.*")):
        data, i = f.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            yield event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4


def _tensorboard_scalars(logdir) -> dict[str, dict[int, float]]:
    """tag -> {step: value} of the scalars in logdir's event files."""
    out: dict[str, dict[int, float]] = {}
    for ev in _events(logdir):
        for v in ev.summary.value:
            if not v.metadata.plugin_data.plugin_name:
                out.setdefault(v.tag, {})[ev.step] = v.simple_value
    return out


def _hparams(logdir) -> dict:
    """The hparams plugin's session start record of a run's log directory: name -> value."""
    from tensorboardX.proto import plugin_hparams_pb2
    for ev in _events(logdir):
        for v in ev.summary.value:
            if v.metadata.plugin_data.plugin_name == "hparams" and v.tag == "_hparams_/session_start_info":
                data = plugin_hparams_pb2.HParamsPluginData.FromString(v.metadata.plugin_data.content)
                return {k: (x.string_value or x.number_value) for k, x in data.session_start_info.hparams.items()}
    return {}


@pytest.mark.slow
def test_train_then_evaluate_the_checkpoint(tmp_path):
    out = tmp_path / "tr"
    tb = tmp_path / "tb"
    rc = cli.train_main(["--lr", "1e-3", "1e-4", "--episodes", "20", "--window", "10", "--patience", "10",
                         "--stop-return", "discounted", "--chunk", "10", "--out", str(out), "--no-progress", "--tensorboard", str(tb)])
    assert rc == 0
    # metrics.csv, eval.csv and the TensorBoard scalars (one log directory per run, the same tags in
    # each) hold exactly the history; the hparams table has each run's settings
    hist = np.load(out / "history.npz")
    csv, ev_csv = tables.read_metrics_csv(out), tables.read_eval_csv(out)
    assert len(csv["episode"]) == 2 * 20
    assert sorted(p.name for p in tb.iterdir()) == ["run000_baseline_lr0.001_seed0", "run001_baseline_lr0.0001_seed0"]
    steps = list(hist["eval_episode"])
    assert steps == [0, 20] and len(ev_csv["episode"]) == 2 * len(steps)
    for i in range(2):
        rows = csv["run"] == i
        np.testing.assert_array_equal(csv["episode"][rows], np.arange(1, 21))
        run_dir = tb / f"run{i:03d}_baseline_lr{[1e-3, 1e-4][i]:g}_seed0"
        scalars = _tensorboard_scalars(run_dir)
        assert len(scalars) == len(train.OUTPUTS) + len(train.EVAL_OUTPUTS) + 1
        for name in train.OUTPUTS:
            np.testing.assert_array_equal(csv[name][rows], hist[name][i])
            np.testing.assert_array_equal([scalars[f"train/{name}"][e] for e in range(1, 21)], hist[name][i])
        erows = ev_csv["run"] == i
        np.testing.assert_array_equal(ev_csv["episode"][erows], steps)
        for name in train.EVAL_OUTPUTS:
            np.testing.assert_array_equal(ev_csv[name][erows], hist[name][i])
            tag = "eval/" + name.removeprefix("eval_")
            np.testing.assert_array_equal([scalars[tag][e] for e in steps], hist[name][i])
        fl = hist["fl_eval_steady_rmse"][i]
        np.testing.assert_array_equal(ev_csv["fl_eval_steady_rmse"][erows], [fl] * len(steps))
        np.testing.assert_array_equal([scalars["eval/fl_steady_rmse"][e] for e in steps], [fl] * len(steps))
        assert _hparams(run_dir) == {"algo": "baseline", "lr": [1e-3, 1e-4][i], "seed": 0}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["devices"] == 2 and cfg["train"]["gamma"] == 0.999 and cfg["train"]["stop"]["delta"] == 0.01
    runs = json.loads((out / "runs.json").read_text())
    assert [(r["algo"], r["lr"], r["seed"]) for r in runs] == [("baseline", 1e-3, 0), ("baseline", 1e-4, 0)]
    assert all(r["stop_reason"] in ("budget", "early_stop") and r["stop_episode"] == 20 and not r["non_finite"] for r in runs)
    ret = np.load(out / "returns.npy")
    assert ret.shape == (2, 20) and np.all(np.isfinite(ret))
    assert (out / "returns.png").stat().st_size > 10_000

    ev = tmp_path / "ev"
    assert cli.evaluate_main(["--checkpoint", str(out), "--run", "1", "--runs", "3", "--out", str(ev)]) == 0
    doc = json.loads((ev / "metrics.json").read_text())
    assert set(doc["fl_rl"]["per_run"]) == set(doc["fl"]["per_run"])
    assert doc["config"]["checkpoint_run"]["index"] == 1
    tr = np.load(ev / "trajectories.npz")
    np.testing.assert_array_equal(tr["fl/alpha"][:, 0], tr["fl_rl/alpha"][:, 0])  # same initial conditions
    assert np.any(tr["fl_rl/d_hat"] != 0) and np.all(tr["fl/d_hat"] == 0)


def test_sweep_grid_is_the_paper_protocol():
    runs = grid.grid(["baseline", "reinforce"], sweep.PAPER_LRS, 3)
    assert len(runs) == 18
    assert {(r["algo"], r["lr"]) for r in runs} == {(a, lr) for a in ("baseline", "reinforce") for lr in (1e-3, 1e-4, 1e-5)}


@pytest.mark.slow
def test_a_budget_shorter_than_the_stopping_window_just_runs(tmp_path, capsys):
    out = tmp_path / "short"
    assert cli.train_main(["--episodes", "30", "--chunk", "10", "--out", str(out), "--no-progress"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "early stopping" in line]
    assert len(err) == 1 and "cannot fire" in err[0] and "4000" in err[0], err
    runs = json.loads((out / "runs.json").read_text())
    assert runs[0]["stop_reason"] == "budget" and runs[0]["episodes"] == 30


def test_the_paper_preset_is_the_literal_rule_and_flags_still_override():
    p = training_parser("x", "x", "runs/x")
    cfg = training_config(parse_training(p, ["--preset", "paper"]))
    assert cfg == run.preset("paper")
    assert (cfg.stop.window, cfg.stop.patience, cfg.stop.delta, cfg.stop.delta_mode) == (400, 400, 500.0, "absolute")
    assert cfg.stop_return == "discounted" and run.TrainConfig().stop_return == "eval"
    p = training_parser("x", "x", "runs/x")
    cfg = training_config(parse_training(p, ["--preset", "paper", "--delta", "7", "--episodes", "900"]))
    assert cfg.stop.delta == 7.0 and cfg.stop.window == 400 and cfg.episodes == 900


def test_evaluate_refuses_a_missing_checkpoint_before_making_anything(tmp_path, monkeypatch, capsys):
    """`evaluate --checkpoint /nonexistent` gets one line and leaves no runs/evaluate/<stamp> or latest."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.evaluate_main(["--checkpoint", str(tmp_path / "nonexistent")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --checkpoint: got ") and "training output directory" in err[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("main", [cli.train_main, cli.sweep_main, cli.evaluate_main, cli.export_main, cli.online_main,
                                  deploy.main, launch.main, identify_main.main, aerojax_main.main])
def test_every_command_line_says_its_version(main, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["--version"]))  # argparse exits; python -m aerojax returns its status
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"aerojax {aerojax.__version__}"


def test_setup_keeps_a_cache_the_process_already_has_and_sets_a_new_one(tmp_path):
    """api.setup on the cache this process already uses (the test run's, $AEROJAX_CACHE) leaves its
    settings; on another directory it sets that directory and keeps programs of 0.5 s or more."""
    import jax

    from aerojax import api

    before = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)
    try:
        api.setup()
        assert (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs) == before
        api.setup(cache_dir=str(tmp_path / "jax"))
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
        assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.5
    finally:
        jax.config.update("jax_compilation_cache_dir", before[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", before[1])
