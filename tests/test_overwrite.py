"""No silent overwrite (issue 25 item 3): a directory that holds a run is refused unless --resume or
--overwrite, --overwrite removes the old run's files first (no stale figure survives, the user's
files stay), default output directories are new each time with a `latest` pointer; an evaluation
interrupted by SIGTERM writes nothing, or everything."""

import datetime
import json
import os
import pathlib
import shutil
import signal

import pytest
from trainings import PG_FLAGS

from aerojax import cli, distributed, evaluate, launch, processes, programs, rundir, run, sweep
from aerojax.rundir import fresh

ONE = sweep.HostConfig(devices=1)
SMALL = [*PG_FLAGS, "--no-progress"]  # the shared trainings' configuration (tests/trainings.py)


def _touch(d: pathlib.Path, *names: str) -> None:
    d.mkdir(parents=True, exist_ok=True)
    for n in names:
        (d / n).write_text("old")


def _main(main, args, capsys):
    """(exit status, stderr lines) of an in-process command line."""
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("names,what", [
    (("config.json", "state.npz", "runs.json"), "a finished training"),
    (("config.json", "state.npz", "metrics.csv"), "an interrupted training"),
    (("config.json",), "a started training"),
    (("programs.json",), "a grid of programs"),
    (("eval.png",), "files of an earlier run (eval.png)"),
])
def test_holds_names_what_the_directory_holds(tmp_path, names, what):
    _touch(tmp_path / "d", *names)
    assert fresh.holds(tmp_path / "d").startswith(what)
    assert fresh.holds(tmp_path / "empty") is None and fresh.holds(tmp_path / "d", fresh.EVAL_FILES) is None
    _touch(tmp_path / "e", "metrics.json")
    assert fresh.holds(tmp_path / "e", fresh.EVAL_FILES) == "an evaluation (metrics.json)"
    _touch(tmp_path / "top" / "process-1", "config.json")  # only a nested run: the top holds it too
    assert fresh.holds(tmp_path / "top") == "files of an earlier run (process-1/)"


def test_check_refuses_with_what_to_do_and_removes_nothing(tmp_path):
    _touch(tmp_path / "i", "config.json", "state.npz")
    with pytest.raises(ValueError) as exc:
        fresh.check(tmp_path / "i", False)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"out: got {str(tmp_path / 'i')!r}; expected a directory without a run")
    assert f"--resume {tmp_path / 'i'}" in msg and "--overwrite" in msg
    _touch(tmp_path / "f", "config.json", "runs.json")
    with pytest.raises(ValueError, match="finished training") as exc:
        fresh.check(tmp_path / "f", False)
    assert "--resume" not in str(exc.value)  # nothing to continue
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["config.json", "runs.json"]
    assert fresh.check(tmp_path / "new", False) == 0


def test_clear_removes_the_runs_files_and_keeps_the_users(tmp_path):
    top = tmp_path / "run"
    _touch(top, "config.json", "state.npz", "metrics.csv", "runs.json", "eval.png", "returns.png", "notes.txt")
    _touch(top / "process-0", "config.json", "state.npz", "done.json")
    _touch(top / "evaluate", "metrics.json", "trajectories.npz", "response.png")
    _touch(top / "evaluate-mine", "metrics.json", "my-plot.png")
    _touch(top / "data", "measured.csv")
    assert fresh.check(top, True) == 6 + 3 + 3 + 1
    assert sorted(p.name for p in top.iterdir()) == ["data", "evaluate-mine", "notes.txt"]
    assert [p.name for p in (top / "evaluate-mine").iterdir()] == ["my-plot.png"]
    assert fresh.holds(top) is None


def test_clear_refuses_a_part_another_process_writes(tmp_path):
    top = tmp_path / "sweep"
    _touch(top, "config.json")
    _touch(top / "process-1", "config.json", "state.npz")
    with rundir.lock.held(top / "process-1"):  # a second open file description: as another process
        with pytest.raises(rundir.lock.LockedError, match=f"process {os.getpid()} holds it"):
            fresh.clear(top)
    assert (top / "process-1" / "state.npz").is_file()


def test_unique_directories_and_the_latest_pointer(tmp_path):
    now = datetime.datetime(2026, 12, 15, 5, 1, 2)
    dirs = [fresh.unique(tmp_path / "runs" / "train", now) for _ in range(3)]
    assert [d.name for d in dirs] == ["20261215-050102", "20261215-050102-2", "20261215-050102-3"]
    latest = tmp_path / "runs" / "train" / fresh.LATEST
    assert latest.is_symlink() and os.readlink(latest) == dirs[-1].name and latest.resolve() == dirs[-1].resolve()
    assert all(d.is_dir() and not any(d.iterdir()) for d in dirs)


@pytest.mark.slow
def test_a_second_training_is_refused_and_overwrite_leaves_no_stale_file(pg_run, tmp_path, capsys):
    out = tmp_path / "r"
    shutil.copytree(pg_run, out)  # SMALL with two seeds, evaluated: eval.png and eval.csv
    (out / "mine.txt").write_text("keep")

    def files():  # every file but the lock's, which records the last process that held it (rundir.lock):
        return {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != rundir.lock.LOCK}  # another worker
    before = files()
    capsys.readouterr()
    code, err = _main(cli.train_main, [*SMALL, "--episodes", "6", "--out", str(out)], capsys)
    assert code == 2 and len(err) == 1 and "--out" in err[0] and "--overwrite" in err[0], err
    assert files() == before  # untouched
    # replaced by a run without periodic evaluations: the old eval.png and eval.csv must not survive
    args = [*SMALL, "--eval-every", "0", "--overwrite"]  # one seed: runs.json says which training it holds
    code, err = _main(cli.train_main, [*args, "--out", str(out)], capsys)
    assert code == 0 and any("removed" in ln for ln in err), err
    assert not (out / "eval.png").exists() and not (out / "eval.csv").exists()
    assert (out / "mine.txt").read_text() == "keep"
    assert [s["episodes"] for s in json.loads((out / "runs.json").read_text())] == [20]
    code, err = _main(cli.train_main, ["--resume", str(out), "--overwrite"], capsys)
    assert code == 2 and len(err) == 1 and "--overwrite" in err[0] and "--resume" in err[0], err


@pytest.mark.slow
def test_default_output_directories_are_new_each_time(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        code, err = _main(cli.train_main, [*SMALL, "--seeds", "2"], capsys)  # pg_run's programs
        assert code == 0 and any("output directory runs/train/" in ln for ln in err), err
    runs = sorted(p for p in (tmp_path / "runs" / "train").iterdir() if not p.is_symlink())
    assert len(runs) == 2 and all(rundir.is_finished(d) for d in runs)
    assert (tmp_path / "runs" / "train" / "latest").resolve() == runs[-1].resolve()
    ev = ["--runs", "2", "--duration", "2"]
    code, err = _main(cli.evaluate_main, [*ev, "--checkpoint", "runs/train/latest"], capsys)
    assert code == 0 and any("output directory runs/evaluate/" in ln for ln in err), err
    first = (tmp_path / "runs" / "evaluate" / "latest").resolve()
    assert (first / "metrics.json").is_file()
    code, err = _main(cli.evaluate_main, [*ev, "--out", str(first)], capsys)
    assert code == 2 and len(err) == 1 and "an evaluation" in err[0] and "--overwrite" in err[0], err
    code, err = _main(cli.evaluate_main, [*ev, "--out", str(first), "--overwrite"], capsys)
    assert code == 0 and "fl_rl" not in json.loads((first / "metrics.json").read_text())  # FL alone now


@pytest.mark.slow
@pytest.mark.parametrize("where", ["evaluating", "writing"])
def test_an_evaluation_interrupted_by_sigterm_writes_nothing_or_everything(tmp_path, capsys, monkeypatch, where):
    """The signal is sent by the evaluation itself at a point the test chooses (no timing)."""
    real_write = evaluate.write_outputs

    def interrupted_evaluation(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("the signal did not stop the evaluation")

    def write_then_signal(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)  # arrives while the files are written: they are completed
        return real_write(*a, **k)

    if where == "evaluating":
        monkeypatch.setattr(evaluate, "run_evaluation", interrupted_evaluation)
    else:
        monkeypatch.setattr(evaluate, "write_outputs", write_then_signal)
    out = tmp_path / "ev"
    code, err = _main(cli.evaluate_main, ["--runs", "2", "--duration", "2", "--out", str(out)], capsys)
    assert code == 128 + signal.SIGTERM, err
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are restored
    files = sorted(p.name for p in out.iterdir())
    assert files == ([] if where == "evaluating" else ["metrics.json", "response.png", "trajectories.npz"])
    if where == "evaluating":
        assert err[-1] == f"[evaluate] SIGTERM: stopped before writing anything to {out}"


def test_a_process_of_a_sweep_refuses_or_clears_before_the_processes_meet(tmp_path):
    cfg, runs = run.TrainConfig(episodes=4, chunk=2), [r.to_dict() for r in
                                                       run.as_runs([{"algo": "baseline", "lr": 1e-4, "seed": s}
                                                                    for s in range(2)])]
    out = tmp_path / "sweep"
    _touch(out, "config.json", "runs.json")
    _touch(out / "process-0", "config.json", "done.json")

    def pc(i):
        return distributed.ProcessConfig(coordinator="127.0.0.1:1", num_processes=2, process_id=i)

    for i in range(2):
        with pytest.raises(ValueError, match="finished training"):
            processes.plan(cfg, runs, out, pc(i), host=ONE)
    processes.plan(cfg, runs, out, pc(1), overwrite=True, host=ONE)  # only process 0 removes
    assert (out / "runs.json").is_file()
    processes.plan(cfg, runs, out, pc(0), overwrite=True, host=ONE)
    assert fresh.holds(out) is None


def test_a_grid_of_programs_refuses_or_clears_before_it_trains(tmp_path):
    top = tmp_path / "grid"
    _touch(top, "programs.json", "summary.csv")
    _touch(top / "hidden-8", "config.json", "runs.json", "eval.png")
    calls = []

    def train_one(c, r, d, again):
        calls.append((d.name, again, fresh.holds(top)))
        raise KeyboardInterrupt

    cfg, runs = run.TrainConfig(episodes=4, chunk=2), [{"algo": "baseline", "lr": 1e-4, "seed": 0}]
    combos = [{"hidden": (8,)}, {"hidden": (16,)}]
    with pytest.raises(ValueError, match="grid of programs"):
        programs.run_programs(cfg, runs, combos, top, train_one=train_one, log=lambda s: None)
    assert calls == []
    with pytest.raises(KeyboardInterrupt):
        programs.run_programs(cfg, runs, combos, top, overwrite=True, train_one=train_one, log=lambda s: None)
    assert calls == [("hidden-8", False, "a grid of programs (programs.json)")]  # only the new grid's file
    assert not (top / "hidden-8").exists() and not (top / "summary.csv").exists()


def test_launch_gives_every_process_the_same_new_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    started = []

    class Done:
        def __init__(self, cmd):
            started.append(cmd)

        def wait(self):
            return 0

    monkeypatch.setattr(launch.subprocess, "Popen", Done)
    assert launch.main(["--processes", "2", "--", "--seeds", "1"]) == 0
    outs = {c[c.index("--out") + 1] for c in started}
    assert len(started) == 2 and len(outs) == 1
    assert pathlib.Path(outs.pop()).resolve() == (tmp_path / "runs" / "sweep" / "latest").resolve()
    assert launch.main(["--processes", "2", "--", "--out", "x"]) == 0
    assert started[-1][started[-1].index("--out") + 1] == "x" and started[-1].count("--out") == 1
