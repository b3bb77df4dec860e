import json
import struct

import numpy as np
from tensorboardX.proto import event_pb2

from aerojax import cli, evaluate, rundir, sweep, train


def _tensorboard_scalars(logdir) -> dict[str, dict[int, float]]:
    """tag -> {step: value} from the TFRecord event files in logdir (length, crc, Event, crc)."""
    out: dict[str, dict[int, float]] = {}
    for f in sorted(logdir.glob("events.out.tfevents.*")):
        data, i = f.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            ev = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            for v in ev.summary.value:
                out.setdefault(v.tag, {})[ev.step] = v.simple_value
    return out


def test_train_then_evaluate_the_checkpoint(tmp_path):
    out = tmp_path / "tr"
    tb = tmp_path / "tb"
    rc = cli.train_main(["--lr", "1e-3", "1e-4", "--episodes", "20", "--window", "10", "--patience", "10",
                         "--stop-return", "discounted", "--chunk", "10", "--out", str(out), "--no-progress", "--tensorboard", str(tb)])
    assert rc == 0
    # metrics.csv and the TensorBoard scalars hold exactly the per-episode history
    hist = np.load(out / "history.npz")
    csv = rundir.read_metrics_csv(out)
    assert len(csv["episode"]) == 2 * 20
    scalars = _tensorboard_scalars(tb)
    assert len(scalars) == 2 * len(train.OUTPUTS)
    for i in range(2):
        rows = csv["run"] == i
        np.testing.assert_array_equal(csv["episode"][rows], np.arange(1, 21))
        tag = f"run{i:03d}_baseline_lr{[1e-3, 1e-4][i]:g}_seed0"
        for name in train.OUTPUTS:
            np.testing.assert_array_equal(csv[name][rows], hist[name][i])
            tb_run = scalars[f"{name}/{tag}"]
            np.testing.assert_array_equal([tb_run[e] for e in range(1, 21)], hist[name][i])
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
    runs = sweep.grid(["baseline", "reinforce"], sweep.PAPER_LRS, 3)
    assert len(runs) == 18
    assert {(r["algo"], r["lr"]) for r in runs} == {(a, lr) for a in ("baseline", "reinforce") for lr in (1e-3, 1e-4, 1e-5)}


def test_a_budget_shorter_than_the_stopping_window_just_runs(tmp_path, capsys):
    out = tmp_path / "short"
    assert cli.train_main(["--episodes", "30", "--chunk", "10", "--out", str(out), "--no-progress"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "early stopping" in line]
    assert len(err) == 1 and "cannot fire" in err[0] and "4000" in err[0], err
    runs = json.loads((out / "runs.json").read_text())
    assert runs[0]["stop_reason"] == "budget" and runs[0]["episodes"] == 30


def test_the_paper_preset_is_the_literal_rule_and_flags_still_override():
    p = cli.training_parser("x", "x", "runs/x")
    cfg = cli.training_config(cli.parse_training(p, ["--preset", "paper"]))
    assert cfg == train.preset("paper")
    assert (cfg.stop.window, cfg.stop.patience, cfg.stop.delta, cfg.stop.delta_mode) == (400, 400, 500.0, "absolute")
    assert cfg.stop_return == "discounted" and train.TrainConfig().stop_return == "eval"
    p = cli.training_parser("x", "x", "runs/x")
    cfg = cli.training_config(cli.parse_training(p, ["--preset", "paper", "--delta", "7", "--episodes", "900"]))
    assert cfg.stop.delta == 7.0 and cfg.stop.window == 400 and cfg.episodes == 900
