import json

import numpy as np

from aerojax import cli, evaluate, sweep, train


def test_train_then_evaluate_the_checkpoint(tmp_path):
    out = tmp_path / "tr"
    rc = cli.train_main(["--lr", "1e-3", "1e-4", "--episodes", "20", "--window", "10", "--patience", "10", "--chunk", "10", "--out", str(out), "--no-progress"])
    assert rc == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["devices"] == 2 and cfg["train"]["gamma"] == 0.999 and cfg["train"]["stop"]["delta"] == 500.0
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
