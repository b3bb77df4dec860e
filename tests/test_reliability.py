"""Bad input, divergence, interruption and determinism (the reliability issue)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from test_train import CFG  # 40 episodes in chunks of 10: the one-run programs here are test_train's too
from trainings import PG_FLAGS, once

from aerojax import api, cli, grid, run, sweep, train
from aerojax.sweep import interrupt

QUIET = sweep.HostConfig(progress=False)

PY = [sys.executable, "-m"]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
SMALL = [*PG_FLAGS, "--no-progress"]  # the small training of tests/trainings.py, one run


def _cli(module, args, capsys):
    main = {"train": cli.train_main, "sweep": cli.sweep_main, "evaluate": cli.evaluate_main}[module]
    with pytest.raises(SystemExit) as exc:
        main(args)
    err = capsys.readouterr().err.strip().splitlines()
    return exc.value.code, err


@pytest.mark.parametrize("args,field", [
    (["--lr", "0"], "--lr"), (["--lr", "-1e-4"], "--lr"), (["--lr", "nan"], "--lr"), (["--lr", "abc"], "--lr"),
    (["--episodes", "0"], "--episodes"), (["--seeds", "-2"], "--seeds"), (["--algo", "ppo"], "--algo"),
    (["--gamma", "1.5"], "--gamma"), (["--gae-beta", "-0.1"], "--gae-beta"),
    (["--window", "0"], "--window"), (["--delta", "-1"], "--delta"), (["--hidden", "64", "x"], "--hidden"),
    (["--devices", str((os.cpu_count() or 1) + 1)], "--devices"),  # one more than this machine has
    (["--chunk", "0"], "--chunk"), (["--chunk", "30"], "--eval-every"),
    (["--stop-return", "eval", "--eval-every", "0"], "--eval-every"),
    (["--stop-return", "eval", "--window", "450"], "--window"), (["--stop-return", "best"], "--stop-return"),
])
def test_bad_training_flags_exit_2_with_one_line(args, field, capsys, tmp_path):
    code, err = _cli("train", [*args, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err) == 1 and field in err[0], err
    assert "expected" in err[0] or "choose from" in err[0], err  # says what is allowed


def test_sweep_validates_too(capsys, tmp_path):
    code, err = _cli("sweep", ["--lrs", "1e-3", "0", "--out", str(tmp_path)], capsys)
    assert code == 2 and len(err) == 1 and "--lrs" in err[0]


def test_unwritable_output_directory(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, err = _cli("train", ["--out", str(blocker / "sub"), *SMALL], capsys)
    assert code == 2 and len(err) == 1 and "--out" in err[0] and "writable" in err[0]


@pytest.mark.slow
def test_resume_errors(capsys, tmp_path, pg_run):
    code, err = _cli("train", ["--resume", str(tmp_path / "missing")], capsys)
    assert code == 2 and len(err) == 1 and "--resume" in err[0]
    corrupt = tmp_path / "corrupt"
    shutil.copytree(pg_run, corrupt)
    (corrupt / "state.npz").write_bytes(b"not a zip file")
    code, err = _cli("train", ["--resume", str(corrupt)], capsys)
    assert code == 2 and len(err) == 1 and "corrupt" in err[0]
    other = tmp_path / "other"  # a state written by a configuration with another number of runs
    shutil.copytree(pg_run, other)
    cfg = json.loads((other / "config.json").read_text())
    cfg["runs"] = cfg["runs"][:1]
    (other / "config.json").write_text(json.dumps(cfg))
    code, err = _cli("train", ["--resume", str(other)], capsys)
    assert code == 2 and len(err) == 1 and "another configuration" in err[0], err


@pytest.mark.slow
def test_resume_of_an_incomplete_or_altered_directory_is_one_line(capsys, tmp_path, pg_run):
    nostate = tmp_path / "nostate"  # a valid config.json without its state.npz
    shutil.copytree(pg_run, nostate)
    (nostate / "state.npz").unlink()
    code, err = _cli("train", ["--resume", str(nostate)], capsys)
    assert code == 2 and len(err) == 1 and "state.npz: no such checkpoint file" in err[0], err
    for name, change, says in (("unknown", lambda d: d["train"].update(gama=0.9), "unknown fields ['gama']"),
                               ("missing", lambda d: d.pop("runs"), "config.json")):
        d = tmp_path / name
        shutil.copytree(pg_run, d)
        doc = json.loads((d / "config.json").read_text())
        change(doc)
        (d / "config.json").write_text(json.dumps(doc))
        code, err = _cli("train", ["--resume", str(d)], capsys)
        assert code == 2 and len(err) == 1 and "--resume" in err[0] and says in err[0], err


@pytest.mark.slow
def test_resuming_a_finished_run_trains_nothing_and_changes_no_result(capsys, tmp_path, pg_run):
    d = tmp_path / "again"
    shutil.copytree(pg_run, d)
    before = (np.load(d / "returns.npy"), json.loads((d / "runs.json").read_text()), (d / "metrics.csv").read_text())
    api.train(None, None, d, resume=True, progress=False)
    np.testing.assert_array_equal(np.load(d / "returns.npy"), before[0])
    assert json.loads((d / "runs.json").read_text()) == before[1] and (d / "metrics.csv").read_text() == before[2]


def test_launch_rejects_a_bad_process_count_in_one_line(capsys):
    from aerojax import launch

    for n in ("0", "-3"):
        assert launch.main(["--processes", n, "--", "--seeds", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--processes" in err[0], err


@pytest.mark.slow
def test_evaluate_errors(capsys, tmp_path, pg_run):
    code, err = _cli("evaluate", ["--runs", "0", "--out", str(tmp_path)], capsys)
    assert code == 2 and len(err) == 1 and "--runs" in err[0]
    code, err = _cli("evaluate", ["--checkpoint", str(tmp_path / "none"), "--out", str(tmp_path)], capsys)
    assert code == 2 and len(err) == 1 and "--checkpoint" in err[0]
    code, err = _cli("evaluate", ["--checkpoint", str(pg_run), "--run", "7", "--out", str(tmp_path)], capsys)
    assert code == 2 and len(err) == 1 and "out of range" in err[0]


@pytest.mark.slow
def test_errors_come_before_any_compilation_and_without_traceback(tmp_path):
    t0 = time.perf_counter()
    res = subprocess.run([*PY, "aerojax.train", "--lr", "fast", "--out", str(tmp_path)], capture_output=True,
                         text=True, env=ENV)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0 and "--lr" in res.stderr
    assert time.perf_counter() - t0 < 30  # generous: an import of jax, no compilation


@pytest.mark.slow
def test_a_diverging_run_is_frozen_and_leaves_the_others_bit_identical():
    bad = [{"algo": "baseline", "lr": 1e-3, "seed": 0}, {"algo": "baseline", "lr": 1e4, "seed": 1},
           {"algo": "reinforce", "lr": 1e-4, "seed": 2}]
    good = [bad[0], {"algo": "baseline", "lr": 1e-4, "seed": 1}, bad[2]]
    # bit for bit in one plain program (all runs in every chunk); repacking (the default) moves the
    # others into a smaller batch once the bad run stops, which changes them by float32 rounding only
    plain = sweep.HostConfig(progress=False, repack=False)
    st_b, prog_b, summ_b = sweep.run(CFG, bad, devices=1, host=plain)
    st_g, prog_g, summ_g = sweep.run(CFG, good, devices=1, host=plain)
    _, prog_p, summ_p = sweep.run(CFG, bad, devices=1, host=QUIET)
    assert [s["stop_episode"] for s in summ_p] == [s["stop_episode"] for s in summ_b]
    np.testing.assert_allclose(prog_p.history[:, :, 0], prog_b.history[:, :, 0], rtol=2e-5, atol=1e-4)
    assert summ_b[1]["non_finite"] and summ_b[1]["stop_reason"] == "diverged"
    stop = summ_b[1]["stop_episode"]
    assert np.all(np.isnan(prog_b.history[1, stop:, 0]))
    finite = all(np.all(np.isfinite(np.asarray(x)[1])) for x in jax.tree.leaves(st_b.params))
    assert finite  # frozen with its last finite parameters
    for i in (0, 2):
        assert not summ_b[i]["non_finite"]
        np.testing.assert_array_equal(prog_b.history[i], prog_g.history[i])
        for x, y in zip(jax.tree.leaves(st_b.params), jax.tree.leaves(st_g.params)):
            np.testing.assert_array_equal(np.asarray(x)[i], np.asarray(y)[i])


@pytest.mark.slow
def test_a_pitch_beyond_its_bound_counts_as_divergence():
    cfg = run.TrainConfig(**{**CFG.__dict__, "alpha_limit": 0.3})  # alpha(0) >= pi/6 > 0.3
    _, prog, summ = sweep.run(cfg, grid.grid(["baseline"], [1e-4], 2), devices=2, host=QUIET)
    assert all(s["stop_reason"] == "diverged" and s["stop_episode"] == 1 for s in summ)


TRAIN = ["--lr", "1e-4", "3e-4", "--episodes", "400", "--window", "100", "--patience", "100", "--delta", "0.1",
         "--eval-every", "50", "--chunk", "10", "--checkpoint-every", "10", "--no-progress"]
# the default eval reading: the 3e-4 run stops at episode 300 on its evaluations, the other trains 400


def _train_proc(out, extra=(), env=None):
    return subprocess.Popen([*PY, "aerojax.train", *TRAIN, "--out", str(out), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV if env is None else env)


def _outputs(d):
    with np.load(d / "params.npz") as p:
        params = {k: p[k] for k in p.files}
    with np.load(d / "history.npz") as h:
        evals = {k: h[k] for k in h.files if k.startswith(("eval_", "fl_eval_"))}
    return (np.load(d / "returns.npy"), params, json.loads((d / "runs.json").read_text()),
            (d / "metrics.csv").read_text(), evals, (d / "eval.csv").read_text())


def _reference(out):
    proc = _train_proc(out)
    assert proc.wait() == 0, proc.communicate()
    return out


@pytest.fixture(scope="session")
def reference_run():
    """TRAIN uninterrupted in a process of its own, once per test run (tests/trainings.py; read only)."""
    return once("reliability-reference", _reference)


@pytest.mark.slow
def test_same_configuration_same_results_in_another_process(reference_run, tmp_path):
    proc = _train_proc(tmp_path)
    assert proc.wait() == 0
    a, b = _outputs(reference_run), _outputs(tmp_path)
    np.testing.assert_array_equal(a[0], b[0])
    for k in a[1]:
        np.testing.assert_array_equal(a[1][k], b[1][k])


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_interrupted_and_resumed_equals_uninterrupted(sig, reference_run, tmp_path):
    """Killed (SIGKILL) or interrupted (SIGINT, SIGTERM) right after chunk 15 of 40 by the training
    itself ($AEROJAX_TEST_SIGNAL: no polling, so no race with a fast or a loaded machine), then
    resumed: every output equals the uninterrupted run's."""
    proc = _train_proc(tmp_path, env={**ENV, interrupt.TEST_SIGNAL_ENV: f"15:{signal.Signals(sig).name}"})
    code = proc.wait(timeout=900)
    _, err = proc.communicate()
    if sig in (signal.SIGINT, signal.SIGTERM):  # saved, conventional status 128 + signal (130, 143)
        assert code == 128 + sig and "Traceback" not in err and "--resume" in err, err
    else:
        assert code == -signal.SIGKILL
    with np.load(tmp_path / "state.npz") as z:
        assert int(z["['next_chunk']"]) == 15  # stopped where it was told, in the middle of the 40 chunks
    res = subprocess.run([*PY, "aerojax.train", "--resume", str(tmp_path), "--no-progress"], capture_output=True,
                         text=True, env=ENV, timeout=900)
    assert res.returncode == 0, res.stderr
    ref, got = _outputs(reference_run), _outputs(tmp_path)
    np.testing.assert_array_equal(ref[0], got[0])
    for k in ref[1]:
        np.testing.assert_array_equal(ref[1][k], got[1][k])
    assert ref[2] == got[2]
    assert ref[3] == got[3]  # metrics.csv: rows written after the last checkpoint are not doubled
    assert set(ref[4]) == {"eval_episode", *train.EVAL_OUTPUTS, *("fl_" + k for k in train.EVAL_OUTPUTS)}
    for k in ref[4]:
        np.testing.assert_array_equal(ref[4][k], got[4][k])
    assert ref[5] == got[5]  # eval.csv: the one an uninterrupted training writes


def test_the_guard_saves_on_sigterm_and_sighup_and_restores_the_handlers():
    pass

    before = {sig: signal.getsignal(sig) for sig in interrupt.SIGNALS}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        with interrupt.InterruptGuard("t") as guard:
            os.kill(os.getpid(), sig)
            time.sleep(0.01)
            assert guard.requested and guard.signum == sig
            with pytest.raises(KeyboardInterrupt):  # a second signal aborts
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)
        assert interrupt.exit_status(interrupt.Interrupted(sig)) == 128 + sig
    assert {sig: signal.getsignal(sig) for sig in interrupt.SIGNALS} == before
    assert interrupt.exit_status(KeyboardInterrupt()) == 130


def test_the_test_signal_hook_is_parsed_and_checked():
    assert interrupt.SelfSignal.from_env(None) is None and interrupt.SelfSignal.from_env("") is None
    hook = interrupt.SelfSignal.from_env("15:SIGTERM")
    assert (hook.at, hook.signum) == (15, signal.SIGTERM)
    for bad in ("0:SIGTERM", "x:SIGTERM", "3:SIGNOPE", "3", ":SIGKILL"):
        with pytest.raises(ValueError, match="AEROJAX_TEST_SIGNAL"):
            interrupt.SelfSignal.from_env(bad)


@pytest.mark.slow
def test_one_writer_per_run_directory(tmp_path, capsys):
    """A second training into a directory another process is writing refuses in one line naming
    that process; the lock dies with its holder (kill -9 leaves nothing to clean)."""
    from aerojax import cli, rundir

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from aerojax import rundir\n"
                               f"with rundir.lock.held({str(tmp_path)!r}):\n print('locked', flush=True); time.sleep(600)"],
                              stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(SystemExit) as exc:
            cli.train_main(["--episodes", "10", "--chunk", "10", "--out", str(tmp_path), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2 and len(err) == 1 and f"process {holder.pid} holds it" in err[0], err
        assert not (tmp_path / "config.json").exists()
    finally:
        holder.kill()
        holder.wait()
    with rundir.lock.held(tmp_path):  # free again
        pass
