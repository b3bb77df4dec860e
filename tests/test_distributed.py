"""Multi-process sweeps (aerojax.distributed): two processes on 127.0.0.1 with one CPU device each
give, merged, exactly what one process with two devices gives; a killed sweep resumes; bad set-ups
get one line and exit 2 before any work."""

import filecmp
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from trainings import once

from aerojax import distributed, launch, rundir
from aerojax import grid as grid_mod
from aerojax.sweep import interrupt

PY = [sys.executable, "-m", "aerojax.sweep"]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
GRID = ["--algos", "baseline", "reinforce", "--lrs", "1e-4", "1e-3", "--seeds", "2", "--chunk", "25",
        "--eval-every", "50", "--window", "50", "--patience", "50", "--no-repack", "--no-progress",
        "--checkpoint-every", "25"]
# 200 episodes in 8 chunks; with the default eval reading three runs stop early at episode 100


def _start(out, i, port, extra=(), n=2, env=None):
    return subprocess.Popen([*PY, *GRID, *extra, "--out", str(out), "--devices", "1", "--coordinator",
                             f"127.0.0.1:{port}", "--num-processes", str(n), "--process-id", str(i),
                             "--coordinator-timeout", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV if env is None else env)


def _both(out, extra=(), resume=False):
    port = launch.free_port()
    ex = ["--resume", str(out)] if resume else list(extra)
    procs = [_start(out, i, port, ex) for i in range(2)]
    res = [p.communicate(timeout=400) for p in procs]
    for p, (o, e) in zip(procs, res):
        assert p.returncode == 0, e[-3000:]
    return res


def _same(a, b):
    for f in ("returns.npy",):
        np.testing.assert_array_equal(np.load(a / f), np.load(b / f))
    for f in ("history.npz", "params.npz", "state.npz"):
        x, y = np.load(a / f), np.load(b / f)
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            np.testing.assert_array_equal(x[k], y[k], err_msg=f"{f}:{k}")
    assert json.loads((a / "runs.json").read_text()) == json.loads((b / "runs.json").read_text())
    for f in ("metrics.csv", "eval.csv", "returns.png", "eval.png"):
        assert filecmp.cmp(a / f, b / f, shallow=False), f


def _single(out):
    res = subprocess.run([*PY, *GRID, "--episodes", "200", "--devices", "2", "--out", str(out)], capture_output=True,
                         text=True, env=ENV, timeout=400)
    assert res.returncode == 0, res.stderr[-3000:]
    return out


@pytest.fixture(scope="session")
def single():
    """GRID for 200 episodes in one process with two devices, once per test run (tests/trainings.py; read only)."""
    return once("distributed-single", _single)


@pytest.mark.slow
def test_two_processes_merge_to_the_single_process_result_bit_for_bit(single, tmp_path):
    out = tmp_path / "mp"
    _both(out, ["--episodes", "200"])
    _same(out, single)
    layout = json.loads((out / "config.json").read_text())["processes"]
    assert layout == {"num_processes": 2, "local_devices": 1, "parts": [[0, 1, 2, 3], [4, 5, 6, 7]]}
    assert all((out / f"process-{p}" / rundir.DONE).is_file() for p in range(2))
    # `sweep --merge DIR` on its own: the merged outputs again, from the parts alone
    merged = ("state.npz", "metrics.csv", "eval.csv", "returns.npy", "history.npz", "runs.json", "params.npz",
              "returns.png", "eval.png", "summary.csv")
    for f in merged:
        (out / f).unlink()
    res = subprocess.run([*PY, "--merge", str(out)], capture_output=True, text=True, env=ENV, timeout=400)
    assert res.returncode == 0, res.stderr[-3000:]
    _same(out, single)
    assert (out / "summary.csv").is_file()
    # an unfinished part, and a directory that is no multi-process sweep: one line each, nothing written
    (out / "process-1" / rundir.DONE).unlink()
    (out / "runs.json").unlink()
    for d, what in ((out, "process(es) 1 have not finished"), (single, "multi-process sweep")):
        res = subprocess.run([*PY, "--merge", str(d)], capture_output=True, text=True, env=ENV, timeout=400)
        err = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith(("W0000", "I0000"))]
        assert res.returncode == 2 and len(err) == 1 and "--merge" in err[0] and what in err[0], err
    assert not (out / "runs.json").exists()


@pytest.mark.slow
def test_repacked_two_process_sweep_merges_in_grid_order(single, tmp_path):
    """With repacking each algorithm's runs are shared out evenly (process 0: runs 0, 1, 4, 5);
    the merged outputs are in grid order and agree with one process to float32 rounding."""
    out = tmp_path / "rp"
    grid = [a for a in GRID if a != "--no-repack"]
    port = launch.free_port()
    procs = [subprocess.Popen([*PY, *grid, "--episodes", "200", "--out", str(out), "--devices", "1", "--coordinator",
                               f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV) for i in range(2)]
    for p in procs:
        _, e = p.communicate(timeout=400)
        assert p.returncode == 0, e[-3000:]
    assert json.loads((out / "config.json").read_text())["processes"]["parts"] == [[0, 1, 4, 5], [2, 3, 6, 7]]
    mine, ref = np.load(out / "returns.npy"), np.load(single / "returns.npy")
    # measured: 6.1e-7 relative at most over the 200 episodes (8.9e-7 over 400; float32 rounding, compounded)
    np.testing.assert_allclose(mine, ref, rtol=1e-5, atol=0)
    assert [r["seed"] for r in json.loads((out / "runs.json").read_text())] == [0, 1] * 4
    state = np.load(out / "state.npz")
    assert state[[k for k in state.files if k.endswith("reason")][0]].shape == (8,)


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_same_result(single, tmp_path):
    out = tmp_path / "killed"
    port = launch.free_port()
    # process 1 kills itself right after its checkpoint of chunk 3 of 8 ($AEROJAX_TEST_SIGNAL: no polling) ...
    kill = {**ENV, interrupt.TEST_SIGNAL_ENV: "3:SIGKILL"}
    procs = [_start(out, i, port, ["--episodes", "200"], env=kill if i == 1 else None) for i in range(2)]
    assert procs[1].wait(timeout=900) == -signal.SIGKILL, procs[1].communicate()[1][-2000:]
    procs[0].send_signal(signal.SIGKILL)  # ... and takes process 0 with it (it cannot go on without process 1)
    procs[0].wait(timeout=60)
    with np.load(out / "process-1" / "state.npz") as z:
        assert int(z["['next_chunk']"]) == 3
    assert not (out / "process-1" / rundir.DONE).exists()  # it really was killed before the end
    assert not (out / "runs.json").exists()
    _both(out, resume=True)
    _same(out, single)


@pytest.mark.slow
def test_bad_set_ups_are_one_line_errors_before_any_work(tmp_path):
    def run(args, timeout=120):
        res = subprocess.run([*PY, *args, "--out", str(tmp_path / "x")], capture_output=True, text=True, env=ENV,
                             timeout=timeout)
        lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith(("W0000", "I0000"))]
        return res.returncode, lines
    code, err = run(["--num-processes", "2", "--process-id", "2", "--coordinator", "127.0.0.1:1"])
    assert code == 2 and len(err) == 1 and "--process-id" in err[0] and "0 .. 1" in err[0]
    code, err = run(["--num-processes", "2", "--process-id", "1"])
    assert code == 2 and len(err) == 1 and "--coordinator" in err[0]
    t0 = time.monotonic()
    code, err = run(["--num-processes", "2", "--process-id", "1", "--coordinator", f"127.0.0.1:{launch.free_port()}",
                     "--coordinator-timeout", "2"])
    assert code == 2 and len(err) == 1 and "reachable" in err[0] and time.monotonic() - t0 < 60
    assert not (tmp_path / "x" / "config.json").exists()  # no work done (the checked directory may exist)
    # mismatched grids: both processes refuse, with one line each
    port = launch.free_port()
    procs = [_start(tmp_path / "mm", i, port, ["--episodes", "100", "--seeds", str(1 + i)]) for i in range(2)]
    for p in procs:
        _, e = p.communicate(timeout=120)
        lines = [ln for ln in e.strip().splitlines() if ln.startswith("error")]
        assert p.returncode == 2 and len(lines) == 1 and "same grid" in lines[0]
    assert not (tmp_path / "mm" / "process-0").exists()


def test_resolve_reads_flags_then_environment_and_checks_them():
    env = {"AEROJAX_COORDINATOR": "node1:1234", "SLURM_NTASKS": "4", "SLURM_PROCID": "3"}
    pc = distributed.resolve(distributed.ProcessConfig(), env)
    assert (pc.coordinator, pc.num_processes, pc.process_id, pc.active) == ("node1:1234", 4, 3, True)
    pc = distributed.resolve(distributed.ProcessConfig(num_processes=2, process_id=0, coordinator="h:9"), env)
    assert (pc.coordinator, pc.num_processes, pc.process_id) == ("h:9", 2, 0)
    assert not distributed.resolve(distributed.ProcessConfig(), {}).active
    for bad, field in [({"SLURM_NTASKS": "2", "SLURM_PROCID": "x"}, "$SLURM_PROCID"),
                       ({"AEROJAX_NUM_PROCESSES": "2", "AEROJAX_COORDINATOR": "nohostport"}, "--coordinator")]:
        with pytest.raises(distributed.DistributedError) as exc:
            distributed.resolve(distributed.ProcessConfig(), bad)
        assert exc.value.field == field


def test_assignment_is_the_single_process_layout_by_process():
    parts, size = distributed.assignment(30, 1, 2)
    assert size == 15 and parts == [list(range(15)), list(range(15, 30))]
    parts, size = distributed.assignment(9, 2, 2)  # 4 devices x 3 runs: 0-5 | 6-8 (+3 pads)
    assert size == 6 and parts == [[0, 1, 2, 3, 4, 5], [6, 7, 8]]
    with pytest.raises(distributed.DistributedError):
        distributed.assignment(2, 2, 2)  # process 1 would hold no run
    grid = grid_mod.grid(["baseline", "reinforce"], [1e-3, 1e-4, 1e-5], 5)  # 15 + 15 runs, algorithm-major
    parts = distributed.balanced(grid, 2)
    assert [sum(grid[i]["algo"] == "baseline" for i in p) for p in parts] == [8, 7]
    assert [sum(grid[i]["algo"] == "reinforce" for i in p) for p in parts] == [7, 8]
    assert distributed.balanced(grid_mod.grid(["baseline", "reinforce"], [1e-4], 1), 2) == [[0], [1]]
    with pytest.raises(distributed.DistributedError):
        distributed.balanced(grid_mod.grid(["baseline"], [1e-4], 1), 2)
    assert sorted(i for p in parts for i in p) == list(range(30))
    assert distributed.fingerprint({"a": 1, "b": 2}) == distributed.fingerprint({"b": 2, "a": 1})
    cmds = launch.commands(2, 1234, ["--seeds", "1"], cores=2)
    assert cmds[1][-6:] == ["--num-processes", "2", "--process-id", "1", "--devices", "1"]
