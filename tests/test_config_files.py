"""Runs started from configuration files (--config, --print-config) and --resume that refuses to
change the saved run."""

import json

import numpy as np
import pytest

from aerojax import api, cli, configio, run, rundir, train

SHORT = ["--episodes", "4", "--chunk", "2", "--eval-every", "2", "--window", "2", "--patience", "2",
         "--duration", "6", "--no-progress"]
SHORT_FIELDS = {"episodes": 4, "chunk": 2, "eval_every": 2, "stop__window": 2, "stop__patience": 2,
                "spec__duration": 6.0}
"""SHORT as api.config's fields (without --no-progress: api.train's progress=False)."""


def _error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.train_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ")
    return err


@pytest.mark.slow
def test_a_run_started_from_another_runs_config_with_one_override_is_that_run_by_flags(tmp_path, capsys):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    api.train(api.config(**SHORT_FIELDS, gamma=0.9, ref_spread=0.1), api.runs(), a, progress=False)
    assert cli.train_main(["--config", str(a / "config.json"), "--gamma", "0.95", "--out", str(b), "--no-progress"]) == 0
    assert cli.train_main([*SHORT, "--gamma", "0.95", "--ref-spread", "0.1", "--out", str(c)]) == 0
    cfg_b, cfg_c = rundir.read_config(b)[0], rundir.read_config(c)[0]
    assert cfg_b == cfg_c and cfg_b.gamma == 0.95 and cfg_b.ref_spread == 0.1 and cfg_b.episodes == 4
    hb, hc = rundir.read_history(b), rundir.read_history(c)
    for k in train.OUTPUTS + train.EVAL_OUTPUTS:
        np.testing.assert_array_equal(hb[k], hc[k], err_msg=k)
    # --print-config prints what the run would use, and it reads back with --config (a directory too)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli.train_main(["--config", str(a), "--gamma", "0.95", "--print-config"])
    assert exc.value.code == 0
    printed = capsys.readouterr().out
    assert configio.from_dict(run.TrainConfig, json.loads(printed)["train"]) == cfg_c
    (tmp_path / "printed.json").write_text(printed)
    assert configio.read_file(run.TrainConfig, tmp_path / "printed.json") == cfg_c

    # --resume continues the saved run: a flag that changes it is refused, naming it; the same value is fine
    err = _error(capsys, ["--resume", str(a), "--episodes", "40", "--gamma", "0.5", "--lr", "1e-3"])
    assert "--episodes 40 (saved 4)" in err and "--gamma 0.5 (saved 0.9)" in err and "--lr (other runs" in err
    assert f"--config {a}" in err
    assert "--config" in _error(capsys, ["--resume", str(a), "--config", str(b)])
    # flags equal to the saved ones are accepted (a multi-process sweep resumes with its own command line)
    assert cli.train_main(["--resume", str(a), "--gamma", "0.9", "--lr", "1e-4", "--no-progress"]) == 0


def test_a_toml_file_a_person_writes(tmp_path, capsys):
    f = tmp_path / "exp.toml"
    f.write_text('episodes = 600\ngamma = 0.99\n[stop]\nwindow = 200\npatience = 400\n[net]\nhidden = [32, 32]\n')
    with pytest.raises(SystemExit):
        cli.train_main(["--config", str(f), "--patience", "600", "--print-config"])
    cfg = configio.from_dict(run.TrainConfig, json.loads(capsys.readouterr().out)["train"])
    assert (cfg.episodes, cfg.gamma, cfg.stop.window, cfg.stop.patience, cfg.net.hidden) == (600, 0.99, 200, 600, (32, 32))
    assert cfg.gae_beta == run.TrainConfig().gae_beta  # what the file leaves out keeps its default


def test_bad_configuration_files_get_one_line(tmp_path, capsys):
    missing = tmp_path / "none.json"
    assert "expected a readable JSON or TOML configuration file" in _error(capsys, ["--config", str(missing)])
    (tmp_path / "broken.json").write_text("{episodes: 4")
    assert "expected a valid JSON file" in _error(capsys, ["--config", str(tmp_path / "broken.json")])
    (tmp_path / "broken.toml").write_text("episodes = = 4")
    assert "expected a valid TOML file" in _error(capsys, ["--config", str(tmp_path / "broken.toml")])
    (tmp_path / "unknown.json").write_text('{"gama": 0.9}')
    assert "unknown fields ['gama']" in _error(capsys, ["--config", str(tmp_path / "unknown.json")])
    (tmp_path / "nested.toml").write_text("[stop]\nwindoww = 3\n")
    assert "StopRule: unknown fields ['windoww']" in _error(capsys, ["--config", str(tmp_path / "nested.toml")])
    (tmp_path / "domain.toml").write_text("gamma = 1.5\n")
    err = _error(capsys, ["--config", str(tmp_path / "domain.toml")])
    assert err.startswith("error: --config: got ") and "gamma: got 1.5; expected a finite float in [0, 1]" in err
    (tmp_path / "list.json").write_text("[1, 2]")
    assert "a table of TrainConfig fields" in _error(capsys, ["--config", str(tmp_path / "list.json")])
    (tmp_path / "ok.toml").write_text("episodes = 10\n")
    assert "not both" in _error(capsys, ["--config", str(tmp_path / "ok.toml"), "--preset", "paper"])
