"""A grid over compile-time values (run.STATIC: widths, episode length, the plant preset, ...):
one program and one sub-directory per combination of the static values, trained one after the
other, then every setting of all of them ranked together in the top directory's summary.csv.

    values = grid.parse_grid(["hidden=8,16x16", "gamma=0.99,0.999"])
    settings, fixed, combos = grid.expand(values)
    rows = programs.run_programs(grid.with_static(cfg, fixed), grid.grid(["baseline"], [1e-3], 2, settings=settings),
                                 combos, "runs/shapes")
    rows = programs.run_programs(None, None, None, "runs/shapes", resume=True)  # continue each in turn

The top directory holds programs.json (STATIC_FILE: every combination and the runs, so --resume
on it continues each program in turn) and one run directory per program, named
grid.program_dir(values) (hidden-8, hidden-16x16). Bad input raises ValueError with one line
`NAME: got VALUE; expected WHAT`.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Callable

from aerojax import grid, rundir, run, session, sweep
from aerojax.rundir import tables

TrainOne = Callable[[run.TrainConfig, list, pathlib.Path, bool], list]
"""train_one(cfg, runs, out_dir, resume) -> run summaries: one program's training (session.train)."""


def _saved_base(top: pathlib.Path, programs: list[dict], cfg: run.TrainConfig | None) -> run.TrainConfig:
    """The configuration the grid was started with: the saved one of its first program that has
    one (its static values are set per program anyway), else cfg, else the defaults."""
    for st in programs:
        if rundir.has_config(top / grid.program_dir(st)):
            return session.resume_description(top / grid.program_dir(st))[0]
    return cfg if cfg is not None else run.TrainConfig()


def run_programs(cfg: run.TrainConfig | None, runs: list[dict] | None, programs: list[dict] | None, top, *,
                 resume: bool = False, overwrite: bool = False, train_one: TrainOne | None = None,
                 host: sweep.HostConfig = sweep.HostConfig(), label: str = "sweep",
                 log: Callable[[str], None] = session.print_to_stderr, callbacks: tuple = ()) -> list[dict]:
    """Train `runs` once per combination of static values in `programs` (dicts name -> value,
    grid.expand), each with cfg and those values, into top/grid.program_dir(values); returns the
    rows of every setting of every program ranked together (the static values first), also
    written to top/summary.csv (every program's configuration is checked before, by
    aerojax.api.train). resume: continue the grid saved in `top` (cfg, runs and programs are read
    from it; pass None): each program with a config.json resumes, the others start. A new grid
    into a directory that holds a run raises ValueError unless `overwrite`, which removes the old
    run's files (every program's) first (rundir.fresh).

    train_one(cfg, runs, out_dir, resume) -> summaries trains one program (default session.train
    with host, label, log and callbacks). Raises ValueError, and KeyboardInterrupt from train_one."""
    given, top = str(top), pathlib.Path(top)
    if resume:
        try:
            programs, runs = rundir.read_programs(top)
        except (OSError, ValueError, KeyError) as err:
            raise ValueError(f"resume: got {given!r}; expected a readable {rundir.STATIC_FILE} ({err})") from None
        cfg = _saved_base(top, programs, cfg)
    cfgs = [grid.with_static(cfg, st) for st in programs]
    if not resume:
        removed = rundir.fresh.check(top, overwrite)
        if removed:
            log(f"[{label}] overwrite: removed {removed} file(s) of the earlier run in {top}")
        rundir.write_programs(top, programs, runs)
    if train_one is None:
        def train_one(c, r, out, again):  # TensorBoard: one sub-directory per program, as the run directories
            tb = None if host.tensorboard is None else str(pathlib.Path(host.tensorboard) / out.name)
            return session.train(None if again else c, None if again else r, out, resume=again,
                                 host=dataclasses.replace(host, tensorboard=tb), label=label, log=log,
                                 callbacks=callbacks)
    names = [grid.program_dir(st) for st in programs]
    log(f"[{label}] the grid changes compile-time values ({', '.join(programs[0])}): {len(programs)} programs, "
        f"compiled and trained one after the other, {len(runs)} runs each -> {', '.join(names)} in {top}")
    rows = []
    for k, (st, c, name) in enumerate(zip(programs, cfgs, names)):
        d = top / name
        log(f"[{label}] program {k + 1} of {len(programs)}: {name}")
        train_one(c, runs, d, resume and rundir.has_config(d))
        rows += [{**st, **r} for r in tables.settings_table(rundir.read_summaries(d), rundir.read_config(d)[0])]
    rows = tables.rank_rows(rows)
    tables.write_summary_csv(top, rows, extra=tuple(programs[0]))
    log(f"[{label}] all {len(programs)} programs: every setting ranked together in {top}/summary.csv")
    return rows
