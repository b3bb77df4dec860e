"""One process of a multi-process sweep (aerojax.distributed), callable without argparse:

    p = processes.plan(cfg, runs, "runs/big", pc, host=host)   # no JAX: which runs are this process's
    # ... the caller sets up JAX with p.local CPU devices ...
    summaries = processes.train_part(p, pc, host=host)          # meet the others, train this part
    merged = processes.gather(p, pc)                            # wait for everyone; process 0 merges

Each process trains its part of the grid into out/process-I; process 0 writes the sweep's
config.json and, when every part has finished, the merged outputs (`merge`, also on its own for
a finished sweep). Bad input raises ValueError with one line `NAME: got VALUE; expected WHAT`
(`resume` or `merge` for the directory), a failed rendezvous distributed.DistributedError.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from typing import Callable

from aerojax import checkpoint, configio, distributed, rundir, run, session, sweep


@dataclasses.dataclass(frozen=True)
class Plan:
    """What one process of a sweep trains: the configuration and every run, the sweep's output
    directory, this machine's devices per process (`local`), the run indices of every process
    (`parts`), the padded size of each part (None: its own), the checkpoint interval, whether it
    resumes, and the directory as the caller wrote it (for messages)."""

    cfg: run.TrainConfig
    runs: list
    out: pathlib.Path
    local: int
    parts: list
    size: int | None
    every: int
    resume: bool
    given: str


def plan(cfg: run.TrainConfig | None, runs: list[dict] | None, out, pc: distributed.ProcessConfig, *,
         resume: bool = False, overwrite: bool = False, host: sweep.HostConfig = sweep.HostConfig()) -> Plan:
    """The part of process pc.process_id of pc.num_processes (pc resolved, distributed.resolve).
    resume: the layout, configuration and runs saved in `out` (cfg and runs not used). New: the
    runs balanced over the processes (host.repack) or in blocks, host.devices (default: the cores)
    devices per process. A new sweep into a directory that holds a run raises ValueError unless
    `overwrite`: process 0 then removes the old run's files before the processes meet (the others
    write nothing before that)."""
    given, out, n_proc = str(out), pathlib.Path(out), pc.num_processes
    if resume:
        cfg, runs, _, every = session.resume_description(given)
        layout = rundir.read_layout(out)
        if layout is None or layout["num_processes"] != n_proc:
            raise ValueError(f"resume: got {given!r}; expected a sweep saved by {n_proc} processes "
                             f"(it has {1 if layout is None else layout['num_processes']})")
        local = layout["local_devices"]
    else:
        every, local = host.checkpoint_every, host.devices or (os.cpu_count() or 1)
        if not overwrite or pc.process_id == 0:
            rundir.fresh.check(out, overwrite)
    block, block_size = distributed.assignment(len(runs), local, n_proc)
    parts = layout["parts"] if resume else distributed.balanced(runs, n_proc) if host.repack else block
    return Plan(cfg, runs, out, local, parts, block_size if parts == block else None, every, resume, given)


def train_part(p: Plan, pc: distributed.ProcessConfig, *, host: sweep.HostConfig = sweep.HostConfig(),
               label: str = "sweep", log: Callable[[str], None] = session.print_to_stderr,
               callbacks: tuple = ()) -> list[dict] | None:
    """Meet the other processes (they must agree on the plan), then train this process's part
    into out/process-I; returns its summaries (run indices p.parts[I]), None when it had finished
    before. Raises KeyboardInterrupt after saving when interrupted."""
    me, n_proc, cfg, runs, out = pc.process_id, pc.num_processes, p.cfg, p.runs, p.out
    doc = {"train": configio.to_dict(cfg), "runs": runs, "local_devices": p.local, "num_processes": n_proc,
           "resume": p.resume, "parts": p.parts}
    distributed.meet(pc, json.loads(json.dumps(doc)))
    mine = [runs[i] for i in p.parts[me]]
    part = rundir.part_dir(out, me)
    layout = {"num_processes": n_proc, "local_devices": p.local, "parts": p.parts}
    host = dataclasses.replace(host, devices=p.local, checkpoint_every=p.every, group=host.group or sweep.DEFAULT_GROUP)
    if not p.resume:
        part.mkdir(parents=True, exist_ok=True)
        (part / rundir.DONE).unlink(missing_ok=True)
        if me == 0:
            rundir.write_config(out, cfg, runs, n_proc * p.local, p.every, processes=layout)
    done = (part / rundir.DONE).is_file()
    log(f"[{label}] process {me} of {n_proc}: runs {p.parts[me][0]}..{p.parts[me][-1]} of {len(runs)} on {p.local} "
        f"CPU device(s) ({n_proc * p.local} in all), up to {cfg.episodes} episodes -> {part}"
        + (" (finished before)" if done else ""))
    if done:
        return None
    try:  # a part killed before its first checkpoint starts again
        _, _, summaries = sweep.run(cfg, mine, p.local, part, resume=rundir.has_state(part), host=host,
                                    label=f"{label} {me}", pad_to=p.size, processes=n_proc,
                                    layout={**layout, "process_id": me}, callbacks=callbacks)
    except checkpoint.CheckpointError as err:
        given = p.given if p.resume else None
        raise ValueError(f"resume: got {given!r}; expected a valid checkpoint ({err})") from None
    rundir.mark_done(part)
    return summaries


def gather(p: Plan, pc: distributed.ProcessConfig, *, label: str = "sweep",
           log: Callable[[str], None] = session.print_to_stderr) -> list[dict] | None:
    """Wait until every process has finished its part; process 0 then merges the outputs (`merge`)
    and returns the summaries of all runs, the others None."""
    if pc.num_processes > 1:
        log(f"[{label}] process {pc.process_id} finished its runs; waiting for the others")
    distributed.finish()
    if pc.process_id != 0:
        return None
    left = rundir.pending(p.out, pc.num_processes)
    if left:  # cannot happen after the barrier unless a part's files were removed
        raise ValueError(f"resume: got {str(p.out)!r}; expected every part finished "
                         f"(process(es) {', '.join(map(str, left))} not)")
    return _merged(p.out)


def _merged(out: pathlib.Path) -> list[dict]:
    summaries = distributed.merge(out)
    session.write_settings(out, rundir.read_config(out)[0], summaries)
    return summaries


def merge(out) -> list[dict]:
    """Merge the parts of the finished multi-process sweep in `out` into its outputs (and
    summary.csv); returns the summaries. ValueError `merge: got 'DIR'; expected ...` when `out`
    is not such a sweep or a part has not finished."""
    given, d = str(out), pathlib.Path(out)
    layout = rundir.read_layout(d)
    if layout is None:
        raise ValueError(f"merge: got {given!r}; expected the output directory of a multi-process sweep")
    left = rundir.pending(d, layout["num_processes"])
    if left:
        raise ValueError(f"merge: got {given!r}; expected a finished sweep (process(es) {', '.join(map(str, left))} "
                         "have not finished: --resume them)")
    return _merged(d)
