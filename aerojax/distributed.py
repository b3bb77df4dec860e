"""Sweeps over several processes and hosts with JAX's multi-process runtime (issue 13).

`python -m aerojax.sweep --coordinator HOST:PORT --num-processes N --process-id I ...` (flags, or
the environment variables of ENV when the flags are absent) starts process I of N. Every process
calls `jax.distributed.initialize` before any other JAX work, and the mesh of every program is
jax.devices(): every process's CPU devices (L per process, N L in all), laid out as a single
process with N L devices lays out its own. The run axis is padded to a multiple of N L, device g
holds the contiguous block of B = ceil(runs / (N L)) runs g B ... (g + 1) B, and process I owns
devices I L ... (I + 1) L - 1, hence the runs I L B ... (I + 1) L B (`assignment`): each process
keeps the state of its own runs, gives its rows to every call and reads back its rows. That is the
layout under `--no-repack` (one program over all runs); with repacking (the default) each
algorithm's runs are shared out evenly instead (`balanced`), so that every process gets the same
mix of expensive and cheap runs (an algorithm-major block would give one process all the
REINFORCE-with-baseline runs). The
programs hold no collective (runs are independent), so each process executes its part of a call
without waiting for the others: a slow process delays only itself, and each process's host loop
ends when its own runs have stopped.

Before any work the coordinator is probed (an unreachable one, or processes that never come,
give the one-line error and exit 2 after `coordinator_timeout` seconds instead of JAX's abort),
and every process publishes a fingerprint of its configuration, grid, devices per process and
resume state through the runtime's key-value store and checks everyone else's (mismatched grids:
the one-line error, exit 2). At the end every process waits for the others (`finish`, the
runtime's shutdown barrier) and process 0 merges.

Output: DIR/config.json (the whole grid; `processes` records the layout), DIR/process-I/ (process
I's own run directory: its checkpoints written atomically, as any sweep's, and done.json once it
has finished) and the merged outputs in DIR itself (returns.npy, history.npz, runs.json,
params.npz, state.npz, metrics.csv, figures; `merge`, or `python -m aerojax.sweep --merge DIR`).
With one program over each device's block (`--no-repack`) every device computes exactly what it
computes in one process with N L devices, so the merged outputs are bit for bit that process's.
With repacking (the default) each process repacks its own runs, so once runs stop a device's
batch can differ from the single process's and results agree to float32 rounding (as repacking
itself does against one program). A killed process takes the others down after the runtime's
heartbeat timeout; `--resume DIR` with the same flags continues every unfinished part from its
last checkpoint (finished parts only wait). The output directory must be on a filesystem every
process sees.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import socket
import sys
import threading
import time

import jax
import numpy as np
from jax._src import distributed as jax_distributed  # the runtime's key-value store (no public API)

from aerojax import run, rundir, train
from aerojax.fields import NONNEG_INT, POSITIVE, POSITIVE_INT, param, validated
from aerojax.rundir import tables

ENV = {"coordinator": ("AEROJAX_COORDINATOR",), "num_processes": ("AEROJAX_NUM_PROCESSES", "SLURM_NTASKS"),
       "process_id": ("AEROJAX_PROCESS_ID", "SLURM_PROCID")}
"""Environment variables read when a flag is absent, first found wins (Slurm's task count and rank
for the process count and id; the coordinator address is always the user's, see README)."""


class DistributedError(Exception):
    """A multi-process set-up that cannot work: `field`, `value`, what is `allowed` (the CLI's
    one-line error)."""

    def __init__(self, field: str, value, allowed: str):
        super().__init__(f"{field}: got {value!r}; expected {allowed}")
        self.field, self.value, self.allowed = field, value, allowed


@validated
@dataclasses.dataclass(frozen=True)
class ProcessConfig:
    """Where this process stands in a multi-process sweep (None coordinator: one process)."""

    coordinator: str | None = param(None, "HOST:PORT of process 0, which serves JAX's coordination service "
                                          "when several processes train (default $AEROJAX_COORDINATOR, none: one process)",
                                    metavar="HOST:PORT")
    num_processes: int | None = param(None, "how many processes train the sweep together (default "
                                            "$AEROJAX_NUM_PROCESSES or $SLURM_NTASKS, else 1)", POSITIVE_INT)
    process_id: int | None = param(None, "this process's index, 0 .. N-1 (default $AEROJAX_PROCESS_ID or "
                                         "$SLURM_PROCID, else 0)", NONNEG_INT)
    coordinator_timeout: float = param(60.0, "seconds to wait for the coordinator and every process to meet "
                                             "before the one-line error (default 60)", POSITIVE)

    @property
    def active(self) -> bool:
        """More than one process."""
        return (self.num_processes or 1) > 1


def resolve(pc: ProcessConfig, environ=os.environ) -> ProcessConfig:
    """Fill the absent fields from the environment (ENV) and check them; DistributedError on a
    bad value (process id out of range, a malformed address, a non-integer variable)."""
    values = {}
    for name, keys in ENV.items():
        v = getattr(pc, name)
        src = f"--{name.replace('_', '-')}"
        if v is None:
            for k in keys:
                if environ.get(k, "") != "":
                    v, src = environ[k], f"${k}"
                    break
        if v is not None and name != "coordinator":
            try:
                v = int(v)
            except ValueError:
                raise DistributedError(src, v, "an integer") from None
        values[name] = v
    n, i = values["num_processes"] or 1, values["process_id"] or 0
    if n < 1:
        raise DistributedError("--num-processes", n, "an int >= 1")
    if not 0 <= i < n:
        raise DistributedError("--process-id", i, f"an index in 0 .. {n - 1} (--num-processes {n})")
    if n > 1:
        addr = values["coordinator"]
        if not addr:
            raise DistributedError("--coordinator", addr, "HOST:PORT of process 0 with --num-processes > 1")
        host, _, port = addr.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise DistributedError("--coordinator", addr, "HOST:PORT, a host name or address and a port number")
    return dataclasses.replace(pc, num_processes=n, process_id=i, coordinator=values["coordinator"])


def assignment(n_runs: int, local_devices: int, processes: int) -> tuple[list[list[int]], int]:
    """(the run indices of every process, each process's padded run axis L B): the blocks of the
    padded run axis that a single process with processes x local_devices devices would place on
    each process's devices (the layout of one program over all runs, `--no-repack`).
    DistributedError when a process would get no run."""
    devices = processes * local_devices
    per_device = -(-n_runs // devices)
    size = local_devices * per_device
    parts = [list(range(p * size, min((p + 1) * size, n_runs))) for p in range(processes)]
    if not parts[-1]:
        most = -(-n_runs // size) if size else 0
        raise DistributedError("--num-processes", processes, f"at most {most} for {n_runs} runs on "
                                                             f"{local_devices} device(s) per process")
    return parts, size


def balanced(runs: list[dict], processes: int) -> list[list[int]]:
    """The layout for repacking (the default): each algorithm's runs (in grid order) split into
    `processes` contiguous near-equal shares, as the repacking scheduler of one process splits them
    over its devices (the larger shares of successive algorithms going to different processes),
    so every process trains the same mix of the expensive REINFORCE-with-baseline
    runs and the cheap REINFORCE ones. DistributedError when a process would get no run."""
    parts, turn = [[] for _ in range(processes)], 0
    runs = run.as_runs(runs)
    for algo in dict.fromkeys(r.algo for r in runs):
        members = [i for i, r in enumerate(runs) if r.algo == algo]
        for j, share in enumerate(np.array_split(np.array(members, int), processes)):
            parts[(j + turn) % processes] += share.tolist()
        turn += len(members) % processes  # the next algorithm's larger shares go to the others
    if any(not part for part in parts):
        raise DistributedError("--num-processes", processes, f"at most {len(runs)}, the number of runs")
    return [sorted(part) for part in parts]


def fingerprint(doc: dict) -> str:
    """sha256 of a JSON document (sorted keys): what every process must agree on."""
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _probe(pc: ProcessConfig, deadline: float) -> None:
    """Process 0: the address can be served from here; the others: something listens there
    (retried until the deadline, process 0 may start later)."""
    host, _, port = pc.coordinator.rpartition(":")
    if pc.process_id == 0:
        try:
            with socket.create_server((host.strip("[]"), int(port))):
                pass
        except OSError as exc:
            raise DistributedError("--coordinator", pc.coordinator,
                                   f"an address of this host with a free port for process 0 ({exc.strerror})") from None
        return
    while True:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise DistributedError("--coordinator", pc.coordinator,
                                       f"a reachable process 0 (nothing answered within {pc.coordinator_timeout:g} s)") from None
            time.sleep(0.2)


def _watchdog(pc: ProcessConfig, what: str) -> threading.Timer:
    """A timer that ends the process with the one-line error when the runtime has not answered in
    time (JAX's own timeout aborts the process with a stack trace)."""
    def fire():
        print(f"error: --coordinator: got {pc.coordinator!r}; expected {what} within "
              f"{pc.coordinator_timeout:g} s (--coordinator-timeout)", file=sys.stderr, flush=True)
        os._exit(2)

    t = threading.Timer(pc.coordinator_timeout, fire)
    t.daemon = True
    t.start()
    return t


SHUTDOWN_TIMEOUT = 30 * 24 * 3600
"""Seconds a finished process waits at the end for the others (the runtime's shutdown barrier)."""


def meet(pc: ProcessConfig, doc: dict) -> None:
    """Initialise JAX's multi-process runtime and check that every process has the same `doc`
    (fingerprint). Must run before any other JAX work; exits the process with the one-line error
    (status 2) when the processes do not meet in time; raises DistributedError on mismatched
    documents. The runtime stays up for the training (`finish` ends it)."""
    _probe(pc, time.monotonic() + pc.coordinator_timeout)
    timer = _watchdog(pc, f"all {pc.num_processes} processes to start")
    jax.distributed.initialize(pc.coordinator, num_processes=pc.num_processes, process_id=pc.process_id,
                               initialization_timeout=int(pc.coordinator_timeout) + 60,
                               heartbeat_timeout_seconds=max(10, int(pc.coordinator_timeout)),
                               shutdown_timeout_seconds=SHUTDOWN_TIMEOUT)
    client = jax_distributed.global_state.client
    mine = fingerprint(doc)
    client.key_value_set(f"aerojax/fingerprint/{pc.process_id}", mine)
    theirs = {p: client.blocking_key_value_get(f"aerojax/fingerprint/{p}", int(pc.coordinator_timeout * 1000))
              for p in range(pc.num_processes)}
    bad = sorted(p for p, f in theirs.items() if f != mine)
    if not bad:
        # the CPU backend starts by exchanging every process's devices: all must take part now,
        # also a process with nothing left to train (a resumed, finished part)
        jax.devices()
    timer.cancel()
    if bad:
        raise DistributedError("--process-id", pc.process_id,
                               f"the same grid, configuration, devices per process and resume state as "
                               f"process(es) {', '.join(map(str, bad))} (they differ: start every process with the "
                               f"same flags)")


def finish() -> None:
    """Wait until every process has finished its part (the runtime's shutdown barrier), then end
    the runtime."""
    jax.distributed.shutdown()


def merge(out: pathlib.Path) -> list[dict]:
    """Write the merged outputs of a finished multi-process sweep into `out` from its parts:
    state.npz, metrics.csv, eval.csv, returns.npy, history.npz, runs.json, params.npz and the figures, as
    one process over the whole grid writes them (the runs in grid order). Returns the run
    summaries."""
    out = pathlib.Path(out)
    cfg, runs, devices, every = rundir.read_config(out)
    layout = rundir.read_layout(out)
    parts = []
    for p in range(layout["num_processes"]):
        d = rundir.part_dir(out, p)
        pcfg, pruns, pdev, _ = rundir.read_config(d)
        parts.append(rundir.load_state(d, pcfg, pruns, pdev))
    index = layout["parts"]
    order = np.argsort(np.concatenate([np.asarray(ix, int) for ix in index]), kind="stable")
    history = np.concatenate([h for _, h, _, _ in parts])[order]
    evals = np.concatenate([e for _, _, e, _ in parts])[order]
    state = _merged_state([s for s, _, _, _ in parts], index, train.padded_size(len(runs), devices))
    next_chunk = max(n for _, _, _, n in parts)
    rundir.save_state(out, state, history, evals, next_chunk)
    tables.rewrite_metrics_csv(out, runs, history, min(next_chunk * cfg.chunk, cfg.episodes), cfg.chunk)
    return rundir.write_outputs(out, runs, state, history, evals, train.eval_episodes(cfg), _merged_fl(out, layout, order))


def _merged_fl(out: pathlib.Path, layout: dict, order: np.ndarray) -> np.ndarray | None:
    """FL alone's evaluations (runs, len(EVAL_OUTPUTS)) from the parts' history.npz, in grid order
    (None when a part has none: a training without periodic evaluations)."""
    hs = [rundir.read_history(rundir.part_dir(out, p)) for p in range(layout["num_processes"])]
    if not all(k in h for h in hs for k in rundir.fl_keys()):
        return None
    return np.concatenate([np.stack([h[k] for k in rundir.fl_keys()], axis=1) for h in hs])[order]


def _merged_state(states, index: list[list[int]], padded: int):
    """The parts' states in grid order on a run axis of `padded`. Blocks in order (`assignment`)
    are concatenated, pads included, exactly as one process holds them; otherwise (`balanced`)
    each run's row goes to its index and the pads are frozen copies of the last run's."""
    flat = [i for ix in index for i in ix]
    if flat == list(range(len(flat))):
        return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:padded], *states)
    n = len(flat)
    rows = np.concatenate([np.arange(len(ix)) + sum(len(s.reason) for s in states[:p]) for p, ix in enumerate(index)])
    take = np.concatenate([rows[np.argsort(flat, kind="stable")], np.full(padded - n, rows[np.argmax(flat)])])
    merged = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[take], *states)
    return merged.replace(reason=np.where(np.arange(padded) < n, merged.reason, train.BUDGET).astype(np.int32))
