"""One training into its run directory, as `python -m aerojax.train` and `python -m aerojax.sweep`
run it, callable without argparse (experiments, notebooks):

    summaries = session.train(cfg, grid.grid(["baseline"], [1e-3, 1e-4], 3), "runs/x")
    summaries = session.train(None, None, "runs/x", resume=True)  # continue with the saved configuration

`train` checks, resuming, the whole saved checkpoint before anything compiles (a new
configuration is checked once at the front door, aerojax.api.train: run.validate); measures the
group size when it matters (aerojax.calibrate); trains (sweep.run) and writes summary.csv beside the run directory's other outputs. Progress goes
to `log`, one line at a time. Bad input raises ValueError with one line `NAME: got VALUE;
expected WHAT` (NAME a TrainConfig field, or `resume` for the directory). The JAX set-up (CPU
devices, compilation cache) stays with the caller: it must come before any JAX work.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import sys
from typing import Callable

from aerojax import calibrate, checkpoint, plantfile, rundir, run, sweep
from aerojax.rundir import tables


def print_to_stderr(line: str) -> None:
    """The default log: one line on stderr."""
    print(line, file=sys.stderr)


def resume_description(out) -> tuple[run.TrainConfig, list[dict], int, int]:
    """(cfg, runs, devices, checkpoint_every) saved in the training output directory `out`
    (no JAX); ValueError `resume: got 'DIR'; expected ...` when it has no readable config.json."""
    given, out = str(out), pathlib.Path(out)
    if not rundir.has_config(out):
        raise ValueError(f"resume: got {given!r}; expected a training output directory with config.json")
    try:
        return rundir.read_config(out)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"resume: got {given!r}; expected a readable config.json ({exc})") from None


def load_checkpoint(out, cfg: run.TrainConfig, runs: list[dict], devices: int) -> tuple:
    """The whole saved state of `out` (state, history, evaluations, next chunk: rundir.load_state),
    read once and checked leaf by leaf against its description (shapes from tracing alone, no
    compilation) before anything compiles; ValueError `resume: got 'DIR'; expected a valid
    checkpoint (...)`."""
    try:
        return rundir.load_state(pathlib.Path(out), cfg, runs, devices)
    except checkpoint.CheckpointError as err:
        raise ValueError(f"resume: got {str(out)!r}; expected a valid checkpoint ({err})") from None


def devices_for(host: sweep.HostConfig, runs: list[dict]) -> int:
    """The devices a training of `runs` shards over: host.devices, or the cores, at most one per run."""
    return host.devices or min(os.cpu_count() or 1, len(runs))


def write_settings(out, cfg: run.TrainConfig, summaries: list[dict]) -> list[dict]:
    """summary.csv of the run directory `out` (one row per setting, ranked); returns the rows."""
    rows = tables.settings_table(summaries, cfg)
    tables.write_summary_csv(pathlib.Path(out), rows)
    return rows


def train(cfg: run.TrainConfig | None, runs: list[dict] | None, out, *, resume: bool = False,
          overwrite: bool = False, host: sweep.HostConfig = sweep.HostConfig(), label: str = "train",
          log: Callable[[str], None] = print_to_stderr, callbacks: tuple = ()) -> list[dict]:
    """Train `runs` with `cfg` into the run directory `out`; returns the run summaries (runs.json).

    resume: continue the training saved in `out` with its saved configuration, runs, devices and
    checkpoint interval (cfg and runs are not used; pass None), a plant file's values as config.json
    recorded them (a line to `log` when the file now differs: plantfile.changed). host.devices None: devices_for.
    callbacks: aerojax.callbacks.Callback, after the progress line and the run directory's writer.
    A new training into a directory that holds a run raises ValueError `out: got 'DIR'; expected
    a directory without a run (...)` unless `overwrite`, which removes the old run's files first
    (rundir.fresh.clear: no stale figure or table survives). Raises ValueError (a bad
    configuration or checkpoint, before any compilation; another process writing `out`) and,
    after saving, KeyboardInterrupt when interrupted by Ctrl-C, SIGTERM or SIGHUP.
    """
    given, out = str(out), pathlib.Path(out)
    start = None
    if resume:
        cfg, runs, devices, every = resume_description(given)
        start = load_checkpoint(given, cfg, runs, devices)  # read once: sweep.run continues from it
        if note := plantfile.changed(cfg.plant_file):  # the recorded plant is the one trained on
            log(f"[{label}] {note}")
        host = dataclasses.replace(host, devices=devices, checkpoint_every=every)
    else:
        host = dataclasses.replace(host, devices=devices_for(host, runs))
        rundir.lock.probe(out)  # a second writer: LockedError before anything is removed
        removed = rundir.fresh.check(out, overwrite)
        if removed:
            log(f"[{label}] overwrite: removed {removed} file(s) of the earlier run in {out}")
    devices = host.devices
    if host.group is None and calibrate.needed(runs, devices):
        host = dataclasses.replace(host, group=calibrate.group_size(cfg, devices, log=lambda s: log(f"[{label}] {s}")))
        log(f"[{label}] at most {host.group} runs per device in one program call (measured for this machine, "
            f"{calibrate.cache_path()}; --group N overrides)")
    log(f"[{label}] {len(runs)} runs on {devices} CPU device(s), up to {cfg.episodes} episodes -> {out}")
    if not cfg.stop.can_fire(cfg.episodes):
        log(f"[{label}] early stopping cannot fire: the budget of {cfg.episodes} episodes is shorter than "
            f"window + patience = {cfg.stop.window + cfg.stop.patience}; every run trains the whole budget")
    try:
        _, _, summaries = sweep.run(cfg, runs, devices, out, resume=resume, host=host, label=label, start=start,
                                    callbacks=callbacks)
    except checkpoint.CheckpointError as err:
        raise ValueError(f"resume: got {given if resume else None!r}; expected a valid checkpoint ({err})") from None
    write_settings(out, cfg, summaries)
    return summaries
