"""Configuration files that describe runs (issue 36): --config and --print-config carry the runs
(algorithms, learning rates, seeds, grids) and the host settings beside the training
configuration, a run directory's config.json trains that run again bit for bit, each algorithm
starts from its own defaults (run.ALGO_DEFAULTS), config.json records its provenance, and a
budget of more than an hour is said once."""

import io
import json

import numpy as np
import pytest

from aerojax import cli, configio, progress, provenance, run, rundir, sweep, train

SHORT = ["--episodes", "4", "--chunk", "2", "--eval-every", "2", "--window", "2", "--patience", "2",
         "--duration", "6", "--no-progress"]
SAC = ["--algo", "sac", "--episodes", "4", "--chunk", "2", "--eval-every", "2", "--eval-runs", "2", "--window", "2",
       "--patience", "2", "--duration", "10", "--sac-buffer", "300", "--sac-warmup", "50", "--sac-batch", "32",
       "--no-progress"]
"""tests/test_sac.py's configuration, as flags (its programs are compiled once)."""


def _printed(capsys, main, argv) -> tuple[dict, str]:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--print-config"])
    cap = capsys.readouterr()
    assert exc.value.code == 0, cap.err
    return json.loads(cap.out), cap.err


def _error(capsys, main, argv) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: "), err
    return err


def test_sac_alone_starts_from_the_sac_preset_and_says_what_it_supplied(capsys):
    doc, err = _printed(capsys, cli.train_main, ["--algo", "sac"])
    assert configio.from_dict(run.TrainConfig, doc["train"]) == run.preset("sac")
    assert (doc["algos"], doc["lrs"]) == (["sac"], [run.ALGO_DEFAULTS["sac"][1]])
    assert err.count("\n") == 1 and "sac preset (--algo sac)" in err
    assert all(f"{k} {v}" in err for k, v in (("episodes", 40), ("chunk", 5), ("eval_every", 5), ("lr", "0.0003")))
    # a flag overrides, and the line no longer names it
    doc, err = _printed(capsys, cli.train_main, ["--algo", "sac", "--episodes", "12", "--lr", "1e-3"])
    assert (doc["train"]["episodes"], doc["train"]["eval_every"], doc["lrs"]) == (12, 5, [1e-3])
    assert "episodes" not in err and "lr 0.0003" not in err and "eval_every 5" in err
    # the policy-gradient algorithms keep TrainConfig's defaults, without a line
    doc, err = _printed(capsys, cli.sweep_main, [])
    assert configio.from_dict(run.TrainConfig, doc["train"]) == run.TrainConfig() and err == ""
    assert (doc["algos"], doc["lrs"], doc["seeds"]) == (["baseline", "reinforce"], list(sweep.PAPER_LRS), 3)
    # an explicit preset says so too
    assert "paper preset (--preset paper)" in _printed(capsys, cli.train_main, ["--preset", "paper"])[1]


@pytest.mark.parametrize("main, other", [(cli.train_main, cli.sweep_main), (cli.sweep_main, cli.train_main)])
def test_print_config_is_a_configuration_file_either_command_reads(tmp_path, capsys, main, other):
    argv = ["--algo", "baseline", "reinforce", "--lrs", "1e-3", "2e-4", "--seeds", "2", "--seed", "5",
            "--grid", "gamma=0.9,0.99", "hidden=16x16,32x32", "--episodes", "30", "--checkpoint-every", "40"]
    doc, _ = _printed(capsys, main, argv)
    assert doc["grid"] == ["gamma=0.9,0.99", "hidden=16x16,32x32"] and doc["host"]["checkpoint_every"] == 40
    assert (doc["algos"], doc["lrs"], doc["seeds"], doc["seed"]) == (["baseline", "reinforce"], [1e-3, 2e-4], 2, 5)
    f = tmp_path / "printed.json"
    f.write_text(json.dumps(doc))
    assert _printed(capsys, main, ["--config", str(f)])[0] == doc
    assert _printed(capsys, other, ["--config", str(f)])[0] == doc
    # flags override the file's runs one by one
    changed, _ = _printed(capsys, other, ["--config", str(f), "--seeds", "3", "--lr", "1e-5"])
    assert {**doc, "seeds": 3, "lrs": [1e-5]} == changed


def test_a_toml_file_a_person_writes_describes_runs_and_host(tmp_path, capsys):
    f = tmp_path / "exp.toml"
    f.write_text('episodes = 40\nalgos = ["baseline", "reinforce"]\nlr = 1e-3\nseeds = 2\n'
                 'grid = ["gamma=0.9,0.99"]\n[host]\ncheckpoint_every = 20\n[stop]\nwindow = 20\n')
    doc, _ = _printed(capsys, cli.train_main, ["--config", str(f)])
    assert (doc["train"]["episodes"], doc["train"]["stop"]["window"], doc["host"]["checkpoint_every"]) == (40, 20, 20)
    assert (doc["algos"], doc["lrs"], doc["seeds"], doc["grid"]) == (["baseline", "reinforce"], [1e-3], 2,
                                                                      ["gamma=0.9,0.99"])
    # the library's own reader takes the same file's training fields (api.config(file=...))
    assert configio.read_file(run.TrainConfig, f).episodes == 40


def test_a_file_that_cannot_describe_runs_gets_one_line(tmp_path, capsys):
    cases = {"both.json": ({"runs": [{"algo": "baseline", "lr": 1e-4, "seed": 0}], "seeds": 2}, "either the runs"),
             "host.json": ({"host": {"devicez": 2}}, "unknown: devicez"),
             "extra.json": ({"train": {}, "lrz": [1e-3]}, "unknown: lrz"),
             "runs.json": ({"runs": [{"algo": "baseline"}]}, "runs as a list of tables")}
    for name, (doc, what) in cases.items():
        (tmp_path / name).write_text(json.dumps(doc))
        err = _error(capsys, cli.train_main, ["--config", str(tmp_path / name)])
        assert err.startswith("error: --config: got ") and what in err, err
    # listed runs that are no factorial take no run flag (which value would --seeds change?)
    (tmp_path / "odd.json").write_text(json.dumps({"runs": [{"algo": "baseline", "lr": 1e-4, "seed": 0},
                                                            {"algo": "reinforce", "lr": 1e-3, "seed": 3}]}))
    assert "no run flags" in _error(capsys, cli.train_main, ["--config", str(tmp_path / "odd.json"), "--seeds", "2"])


def _same_run(a, b) -> None:
    assert rundir.read_config(a) == rundir.read_config(b)
    ha, hb = rundir.read_history(a), rundir.read_history(b)
    for k in train.OUTPUTS + train.EVAL_OUTPUTS:
        np.testing.assert_array_equal(ha[k], hb[k], err_msg=k)
    with np.load(a / "params.npz") as pa, np.load(b / "params.npz") as pb:
        assert sorted(pa.files) == sorted(pb.files)
        for k in pa.files:
            np.testing.assert_array_equal(pa[k], pb[k], err_msg=k)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["reinforce and baseline", "sac", "grid"])
def test_a_run_directorys_config_trains_that_run_again_bit_for_bit(tmp_path, capsys, case):
    main, argv, subs = {
        "reinforce and baseline": (cli.sweep_main, [*SHORT, "--algos", "baseline", "reinforce", "--lrs", "1e-3",
                                                    "--seeds", "2"], [""]),
        "sac": (cli.train_main, SAC, [""]),
        "grid": (cli.sweep_main, [*SHORT, "--algos", "baseline", "--lrs", "1e-3", "--seeds", "1", "--grid",
                                  "gamma=0.9,0.95", "hidden=8x8,16x16"], ["hidden-8x8", "hidden-16x16"]),
    }[case]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main([*argv, "--out", str(a)]) == 0
    assert cli.train_main(["--config", str(a), "--out", str(b), "--no-progress"]) == 0  # train reads a sweep's too
    for sub in subs:
        _same_run(a / sub, b / sub)
    if case == "grid":
        assert rundir.read_programs(a) == rundir.read_programs(b)
    doc = json.loads((b / subs[0] / "config.json").read_text())["provenance"]
    assert doc["aerojax"] == cli.flags.aerojax.__version__ and doc["command"]


def test_config_json_records_where_the_run_came_from(tmp_path):
    rundir.write_config(tmp_path, run.TrainConfig(), [{"algo": "baseline", "lr": 1e-4, "seed": 0}], 1, 0)
    doc = json.loads((tmp_path / "config.json").read_text())["provenance"]
    assert set(doc) == {"command", "aerojax", "git", "python", "jax", "jaxlib", "devices", "cpu"}
    assert doc["jax"] and doc["jaxlib"] and doc["devices"][0].startswith("cpu:") and len(doc["devices"]) == 2
    git = provenance.git_state()  # this checkout: a commit and whether the tree was dirty
    assert doc["git"] == git and (git is None or (len(git["commit"]) == 40 and isinstance(git["dirty"], bool)))
    assert provenance.git_state(tmp_path) is None  # no checkout there
    # the record is not configuration: the file still reads back as the run it describes
    assert rundir.read_config(tmp_path)[0] == run.TrainConfig()


def test_a_budget_longer_than_an_hour_is_said_once_with_its_estimate():
    t = [0.0]
    out = io.StringIO()
    bar = progress.Progress(20000, 2, stream=out, clock=lambda: t[0])
    t[0] = 30.0
    bar.update(10, 2, 20, 0.0)  # the first chunk: compilation, no rate yet
    for step in range(2, 6):
        t[0] = 30.0 + 10 * step
        bar.update(10 * step, 2, 20 * step, 0.0)
    warnings = [line for line in out.getvalue().splitlines() if "warning" in line]
    assert len(warnings) == 1, out.getvalue()
    # 1 run-episode/s measured after the first chunk: 50 s so far + (20000 - 20) x 2 left = 11h06m
    assert "1 episodes/s" in warnings[0] and "11h06m" in warnings[0] and "20000 episodes x 2 runs" in warnings[0]
    quiet = io.StringIO()
    short = progress.Progress(200, 2, stream=quiet, clock=lambda: t[0])
    for step in range(1, 5):
        t[0] += 10
        short.update(10 * step, 2, 20 * step, 0.0)
    assert "warning" not in quiet.getvalue()
