"""`python -m aerojax.train` and `python -m aerojax.sweep` (with --grid, --sample, --merge and
several processes): their flags, their printing, and calls of the library that does the work:
aerojax.session (one training), aerojax.grid (the runs of a grid), aerojax.programs (a grid over
compile-time values), aerojax.processes (one process of a multi-process sweep)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys

from aerojax import api, atomic, configio, distributed, fields, grid, plantfile, processes, rundir, run, session, sweep
from aerojax.cli import runfile
from aerojax.cli.printing import print_settings, print_summaries
from aerojax.cli.flags import (Parser, UsageError, add_config_flags, config_from_args, die, explicit_dests, flag_error,
                               grouped, value_type, with_default, writable_dir)
from aerojax.api import setup
from aerojax.sweep import interrupt
from aerojax.rundir import tables

ALGO_HELP = ("baseline = REINFORCE-with-baseline, reinforce = vanilla REINFORCE, sac = soft actor-critic "
             "(aerojax/learners/sac.py; alone, it starts from the sac preset and lr 3e-4)")


@dataclasses.dataclass(frozen=True)
class RunDefaults:
    """A command's run flags: their names (train --algo/--lr, sweep --algos/--lrs; each takes the
    other's name too) and defaults."""

    algo_flag: str = "--algo"
    lr_flag: str = "--lr"
    algos: tuple = ("baseline",)
    lrs: tuple = (1e-4,)
    seeds: int = 1
    lr_note: str = "paper: 1e-3 1e-4 1e-5"


TRAIN_RUNS = RunDefaults()
SWEEP_RUNS = RunDefaults("--algos", "--lrs", ("baseline", "reinforce"), sweep.PAPER_LRS, 3,
                         "paper: 1e-3 1e-4 1e-5")


def training_parser(prog: str, description: str, default_out: str, runs: RunDefaults = TRAIN_RUNS) -> Parser:
    # default_out: the parent of the unique default output directories (rundir.fresh.unique)
    """Flags shared by train and sweep: output, resume, the runs (algorithms, learning rates,
    seeds, a grid or a sample), every TrainConfig field and every HostConfig field."""
    p = grouped(Parser(prog=prog, description=description, usage="%(prog)s [FLAG ...]"))
    p.run_defaults = runs
    out, tr = p.sections["output"], p.sections["training"]
    out.add_argument("--out", default=None, metavar="DIR",
                     help=f"output directory; one that holds a run is refused unless --resume or --overwrite "
                          f"(default: a new {default_out}/DATE-TIME, {default_out}/latest pointing at the newest)")
    out.add_argument("--overwrite", action="store_true",
                     help="replace the run already in --out: its files are removed first (no stale table or "
                          "figure survives; files of yours stay)")
    out.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the training saved in DIR with its saved configuration (a training flag "
                        "that changes it is refused; --no-progress and --tensorboard apply; to change it, start a "
                        "new run with --config DIR)")
    tr.add_argument("--config", default=None, metavar="FILE",
                   help="start from the configuration in FILE, then apply the other flags: a run directory "
                        "(its config.json: that run again, its runs and grid included), the JSON --print-config "
                        "prints, or a TOML file with the same keys (aerojax/cli/runfile.py)")
    out.add_argument("--print-config", action="store_true",
                   help="print the resolved configuration, runs and host settings as JSON (usable with --config) "
                        "and exit")
    other = {"--algo": "--algos", "--algos": "--algo", "--lr": "--lrs", "--lrs": "--lr"}
    tr.add_argument(runs.algo_flag, other[runs.algo_flag], dest="algos", choices=sorted(run.ALGOS), nargs="+",
                    default=list(runs.algos),
                    help=with_default(f"{ALGO_HELP} (default {' '.join(runs.algos)}; paper: baseline reinforce)"))
    tr.add_argument(runs.lr_flag, other[runs.lr_flag], dest="lrs", type=value_type(fields.POSITIVE), nargs="+",
                    default=list(runs.lrs), metavar="X",
                    help=with_default(f"initial learning rate(s) kappa (default {grid.value_text(list(runs.lrs))}, "
                                      f"{run.ALGO_DEFAULTS['sac'][1]:g} with --algo sac; {runs.lr_note})"))
    tr.add_argument("--seeds", type=value_type(fields.POSITIVE_INT), default=runs.seeds, metavar="N",
                    help=with_default("seeds per setting", runs.seeds))
    tr.add_argument("--seed", type=value_type(fields.NONNEG_INT), default=0, metavar="N", help=with_default("first seed", 0))
    tr.add_argument("--grid", nargs="+", default=None, metavar="NAME=V1,V2",
                   help=f"also vary these values, full factorial: {', '.join(run.HYPER)} in the same program "
                        f"(delta is the stopping threshold); {', '.join(run.STATIC)} (widths written 64x64x64) "
                        "stay constants: one program and sub-directory per combination, one after the other")
    tr.add_argument("--sample", nargs="+", default=None, metavar="N NAME=lo:hi[:log]",
                   help="also vary these hyperparameters over N settings drawn at random (seeded by --seed), "
                        "uniformly or log-uniformly within each range")
    tr.add_argument("--preset", choices=sorted(run.PRESETS), default=None,
                   help="start from a named set of training values, then apply the other flags: paper = the "
                        "stopping rule read literally (window 400, patience 400, absolute delta 500 on each "
                        "episode's G_0); sac = SAC's budget (what --algo sac starts from)")
    add_config_flags(p, run.TrainConfig, "train")
    add_config_flags(p, sweep.HostConfig, "host")
    add_config_flags(p, distributed.ProcessConfig, "proc")
    return p


RUN_FLAGS = ("algos", "lrs", "seeds", "seed", "grid", "sample")
"""The dests of the flags that define the runs (not TrainConfig fields): with --resume they must
describe the saved runs."""


def _run_flag(p: argparse.ArgumentParser, dest: str) -> str:
    """The run flag of `dest` as this command names it (train --lr, sweep --lrs)."""
    return {"algos": p.run_defaults.algo_flag, "lrs": p.run_defaults.lr_flag}.get(dest, "--" + dest)


def parse_training(p: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """Parse a training parser's flags. With --preset NAME, --config FILE or an algorithm with
    defaults of its own (run.ALGO_DEFAULTS: --algo sac) the flags default to the preset's or the
    file's values, so explicit flags still override them; a line on stderr says what a preset
    supplied. `args.listed`: the runs and programs a file lists where no run flag replaces them
    (else None: the run flags generate them, `runs_of`). With --print-config the resolved
    configuration is printed and the program exits. With --resume, a training flag that differs
    from the saved configuration (or any flag that defines other runs) ends the program with one
    line naming them."""
    known, _ = p.parse_known_args(argv)
    given = explicit_dests(p, argv)
    base, doc, note = None, None, None
    if known.preset is not None and known.config is not None:
        die(UsageError("--config", known.config, "either --config or --preset, not both (a configuration file "
                                                  "sets every field)"))
    sac_only = set(known.algos) <= set(run.ALGO_DEFAULTS) and len({run.ALGO_DEFAULTS[a] for a in known.algos}) == 1
    name = known.preset or (run.ALGO_DEFAULTS[known.algos[0]][0] if sac_only and known.config is None else None)
    if name is not None:
        base = run.preset(name)
        lr = {"lrs": [run.ALGO_DEFAULTS[known.algos[0]][1]]} if sac_only and "lrs" not in given else {}
        p.set_defaults(**lr)
        why = f"--preset {name}" if known.preset else f"{p.run_defaults.algo_flag} {' '.join(known.algos)}"
        note = runfile.preset_note(name, base, given, {"lr": lr["lrs"][0]} if lr else {}, why)
    if known.config is not None:
        doc = runfile.read(known.config)
        base = doc.cfg
        p.set_defaults(**runfile.flag_defaults(doc, {k: k for k in RUN_FLAGS}))
    if base is not None:  # a plant file's values as the configuration recorded them
        p.set_defaults(**{"train__" + path.replace(".", "__"): fields.get(base, path)
                          for path, _f in fields.documented(run.TrainConfig)}, train__plant_file=base.plant_file)
    args = p.parse_args(argv)
    args.listed = None
    if doc is not None and doc.runs is not None:
        if not set(RUN_FLAGS) & given:
            args.listed = (doc.runs, doc.programs)
        elif doc.generators is None:
            die(UsageError("--config", known.config, "no run flags with a file whose runs are no full factorial "
                                                     "of algorithms, learning rates, grid values and seeds"))
    if note and not args.resume:
        print(note, file=sys.stderr)
    if base is not None and base.plant_file is not None:  # --plant given: the file as it is now
        if "train__plant" in given:
            args.train__plant_file = None
        elif note_ := plantfile.changed(base.plant_file):
            print(f"[config] {note_}", file=sys.stderr)
    if args.resume is not None and args.overwrite:
        die(UsageError("--overwrite", "", f"either --resume (continue the run in {args.resume}) or --overwrite "
                       "(replace the run in --out), not both"))
    if args.resume is not None:
        _refuse_changes(p, argv, args.resume)
    if args.print_config:
        runs_, fixed, combos = runs_of(args)
        listed = args.listed is not None
        gens = None if listed else {k: getattr(args, k) for k in RUN_FLAGS}
        cfg = grid.with_static(training_config(args), fixed)
        print(json.dumps(runfile.document(cfg, gens, runs_, combos if listed else None,
                                          config_from_args(sweep.HostConfig, args, "host")), indent=2))
        raise SystemExit(0)
    return args


def runs_of(args: argparse.Namespace) -> tuple[list[dict], dict, list[dict] | None]:
    """(the runs, the compile-time values with one value, the programs: the compile-time
    combinations when several, else None) the parsed flags or the file's list describe; a bad
    --grid or --sample ends the program with one line."""
    if args.listed is not None:
        runs_, programs = args.listed
        if not programs:
            return runs_, {}, None
        return runs_, programs[0] if len(programs) == 1 else {}, programs if len(programs) > 1 else None
    if args.grid and args.sample:
        die(UsageError("--sample", " ".join(args.sample), "either --grid or --sample, not both"))
    settings, fixed, combos = None, {}, [{}]
    try:
        if args.grid:
            settings, fixed, combos = grid.expand(grid.parse_grid(args.grid))
        elif args.sample:
            settings = grid.sample(*grid.parse_sample(args.sample), args.seed)
    except ValueError as err:
        die(flag_error(err))
    return grid.grid(args.algos, args.lrs, args.seeds, args.seed, settings), fixed, combos if len(combos) > 1 else None


def _refuse_changes(p: argparse.ArgumentParser, argv: list[str] | None, resume: str) -> None:
    """--resume continues the saved training as it was: --config and --preset, flags that describe
    other runs than the saved ones, and TrainConfig flags whose value differs from the saved one
    end the program with one line naming them (flags equal to the saved values are accepted: a
    multi-process sweep is resumed with its own command line)."""
    given = explicit_dests(p, argv)
    changed = [f"--{d}" for d in ("config", "preset") if d in given]
    saved, saved_runs = None, None
    try:
        if rundir.is_programs_dir(resume):
            saved_runs = rundir.read_programs(resume)[1]
        elif rundir.has_config(resume):
            saved, saved_runs = rundir.read_config(pathlib.Path(resume))[:2]
    except (OSError, ValueError, KeyError, TypeError):
        return  # the resume itself reports the unreadable file
    ns = p.parse_args(argv)
    ns.listed = None
    run_flags = [_run_flag(p, d) for d in RUN_FLAGS if d in given]
    if run_flags:
        try:
            same = saved_runs is not None and runs_of(ns)[0] == saved_runs
        except (ValueError, SystemExit):
            same = False
        if not same:
            changed.append(" ".join(run_flags) + " (other runs than the saved ones)")
    for path, f in fields.documented(run.TrainConfig):
        dest = "train__" + path.replace(".", "__")
        if dest not in given:
            continue
        value = getattr(ns, dest)
        value = tuple(value) if isinstance(value, list) else value
        if saved is None or value != fields.get(saved, path):
            flag = f.metadata.get("flag") or "--" + path.rsplit(".", 1)[-1].replace("_", "-")
            changed.append(f"{flag} {grid.value_text(value)}"
                           + ("" if saved is None else f" (saved {grid.value_text(fields.get(saved, path))})"))
    if changed:
        die(UsageError("--resume", resume, "no training flags that change the saved run (given: " + ", ".join(changed)
                       + f"); start a new run from its configuration with --config {resume}"))


def training_config(args: argparse.Namespace) -> run.TrainConfig:
    """TrainConfig from validated flags (the chunk is at most the budget); a --plant file that
    cannot be read ends the program with its one line."""
    try:
        cfg = config_from_args(run.TrainConfig, args, "train")
    except ValueError as err:
        die(flag_error(err))
    return dataclasses.replace(cfg, chunk=min(cfg.chunk, cfg.episodes))


def check_training(host: sweep.HostConfig, outs=(), lock: bool = True, overwrite: bool = False) -> None:
    """The checks argparse cannot do, each ending the program with its one-line error: the
    devices of this machine, writable output directories that no other training is writing and
    that hold no run (unless `overwrite`: rundir.fresh). `lock`: probe the directories' locks
    (not for a process of a multi-process sweep: its processes check the top directory at once,
    and each part is locked by the process that trains it). The configuration itself is checked
    once, by aerojax.api.train."""
    cores = os.cpu_count() or 1
    try:
        if host.devices is not None and host.devices > cores:
            raise UsageError("--devices", host.devices, f"at most {cores} (the CPU cores of this machine)")
        for out in outs:
            writable_dir(out)
            if lock:
                rundir.lock.probe(out)
            if not overwrite:
                rundir.fresh.check(out, False, "--out")
        if host.tensorboard is not None:
            writable_dir(host.tensorboard, "--tensorboard")
    except (UsageError, ValueError) as err:
        die(err)


def library_error(err: Exception) -> str:
    """The library's one-line error with flags for field names (those in the text too when it is a
    check across a configuration's fields)."""
    name = str(err).partition(": got ")[0]
    fields_ = {path.rsplit(".", 1)[-1] for path, _ in fields.documented(run.TrainConfig)}
    return flag_error(err, names_in_text=name in fields_)


def _resume_checks(path: str, lock: bool = True) -> None:
    """The description saved in --resume DIR, checked against this machine and writable."""
    try:
        if not rundir.is_programs_dir(path):
            devices = session.resume_description(path)[2]
            if devices > (os.cpu_count() or 1):
                raise UsageError("--resume", str(path), f"a run saved with at most {os.cpu_count()} devices")
        writable_dir(path, "--resume")
        if lock:
            rundir.lock.probe(path, "--resume")
    except (UsageError, ValueError) as err:
        die(flag_error(err))


def _print_program(out: pathlib.Path, summaries: list[dict]) -> None:
    """What a finished training of one program prints: its runs, its settings, its files."""
    cfg = rundir.read_config(out)[0]
    print_summaries(summaries)
    rows = tables.settings_table(summaries, cfg)
    if len(rows) >= 2:
        print_settings(rows)
    print(f"wrote {out}/config.json, metrics.csv{', eval.csv' if cfg.eval_every else ''}, returns.npy, history.npz, "
          f"runs.json, params.npz, state.npz, returns.png{', eval.png' if cfg.eval_every else ''}")


def _merged(out: pathlib.Path, summaries: list[dict]) -> int:
    rows = tables.settings_table(summaries, rundir.read_config(out)[0])
    if len(rows) >= 2:
        print_settings(rows)
    print(f"wrote {out}/ the merged outputs: state.npz, metrics.csv, eval.csv, returns.npy, history.npz, runs.json, "
          f"params.npz, returns.png, eval.png")
    return 0


def run_training(args: argparse.Namespace, runs: list[dict] | None, label: str, static: dict | None = None,
                 combos: list[dict] | None = None) -> int:
    """Shared body of `aerojax.train` and `aerojax.sweep` after parsing, for every layout
    (aerojax.api.train chooses it): `static` the grid's compile-time values with one value (as
    their flags), `combos` those with several (one program each), several processes
    (--num-processes), or --resume DIR of any of them."""
    host = config_from_args(sweep.HostConfig, args, "host")
    try:
        pc = distributed.resolve(config_from_args(distributed.ProcessConfig, args, "proc"))
        if pc.active and combos:
            raise UsageError("--grid", " ".join(args.grid or []), f"no static values ({', '.join(run.STATIC)}) "
                             "with several processes: run one sweep per value")
        if pc.active and args.resume is None and args.out is None:
            raise UsageError("--out", "", "an output directory every process of the multi-process sweep names "
                             "alike (--out DIR; aerojax.launch chooses one)")
    except (UsageError, distributed.DistributedError) as err:
        die(err)
    resume = args.resume is not None
    out = args.resume if resume else args.out
    cfg = None if resume else grid.with_static(training_config(args), static or {})
    if resume:
        _resume_checks(out, lock=not pc.active)
    else:
        tops = [] if out is None else [pathlib.Path(out)]
        subs = [pathlib.Path(out) / grid.program_dir(st) for st in combos] if combos and out is not None else []
        check_training(host, subs + tops, lock=not pc.active, overwrite=args.overwrite)
    if not pc.active:
        setup(devices=os.cpu_count() or 1)
    try:
        done = api.train(cfg, runs, out, static=None if resume else combos, processes=pc if pc.active else None,
                         resume=resume, overwrite=args.overwrite, host=host, label=label,
                         under=None if out is not None else pathlib.Path("runs") / label)
    except distributed.DistributedError as err:
        die(str(err))
    except ValueError as err:
        die(library_error(err))
    except atomic.WriteError as err:  # a full disk: the last checkpoint is intact
        die(err, status=1)
    except KeyboardInterrupt as exc:
        return interrupt.exit_status(exc)
    if pc.active:
        if done.summaries is not None:
            print_summaries(done.summaries, done.indices)
        return 0 if done.merged is None else _merged(done.out, done.merged)
    for name, summaries in done.programs.items():
        _print_program(done.out / name, summaries)
    if done.programs:
        print_settings(done.rows, tuple(k for k in done.rows[0] if k in run.STATIC))
    else:
        _print_program(done.out, done.summaries)
    return 0


def merge_main(out: str) -> int:
    """`python -m aerojax.sweep --merge DIR`: merge a finished multi-process sweep."""
    setup(devices=1, cache_dir="")
    try:
        summaries = processes.merge(out)
    except ValueError as err:
        die(flag_error(err))
    return _merged(pathlib.Path(out), summaries)


def _main(argv: list[str] | None, prog: str, description: str, label: str, defaults: RunDefaults,
          merge: bool = False) -> int:
    """train and sweep: the same flags, with the defaults of the command; sweep also merges."""
    p = training_parser(prog, description, f"runs/{label}", defaults)
    if merge:
        p.sections["multi-process"].add_argument(
            "--merge", default=None, metavar="DIR",
            help="merge the parts of a finished multi-process sweep in DIR into its outputs, and do nothing else")
    args = parse_training(p, argv)
    if merge and args.merge is not None:
        return merge_main(args.merge)
    if args.resume is not None:
        return run_training(args, None, label)
    runs, fixed, combos = runs_of(args)
    return run_training(args, runs, label, fixed, combos)


def train_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.train --algo baseline --lr 1e-4 --seeds 1 --episodes 600 --out DIR`."""
    return _main(argv, "python -m aerojax.train", "Train runs in parallel (one run by default).", "train", TRAIN_RUNS)


def sweep_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.sweep`: the paper's protocol (both algorithms x 3 learning rates x seeds)."""
    return _main(argv, "python -m aerojax.sweep", "The paper's learning-rate sweep as one program.", "sweep",
                 SWEEP_RUNS, merge=True)
