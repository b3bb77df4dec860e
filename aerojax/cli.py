"""The command lines of aerojax: flags derived from the config dataclasses, up-front validation,
the JAX set-up that only entry points may do, and the three entry points' bodies.

`python -m aerojax.train`, `python -m aerojax.sweep` and `python -m aerojax.evaluate` are the
`__main__` modules of those packages, each one line that calls `train_main`, `sweep_main` or
`evaluate_main` here. Library modules never import this one.

One source for every default: a flag's default, help text and valid domain are those of its
config field (aerojax.fields.param): `TrainConfig` and its nested `StopRule`/`NetConfig`/
`EpisodeSpec`, `sweep.HostConfig`, `evaluate.EvalConfig`. Nested fields are flattened by their own
name (`stop.window` is `--window`). Every bad value ends the program before any compilation with
exit status 2 and one line on stderr: `error: --FLAG: got VALUE; expected WHAT`.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import pathlib
import sys
import uuid

import jax

from aerojax import (calibrate, checkpoint, compensators, configio, distributed, env, evaluate, export, fields,
                     rundir, sweep, train)

ALGO_HELP = "baseline = REINFORCE-with-baseline, reinforce = vanilla REINFORCE"


class UsageError(Exception):
    """A bad flag or config value: `field`, the offending `value` and what is `allowed`."""

    def __init__(self, field: str, value, allowed: str):
        super().__init__(f"{field}: got {value!r}; expected {allowed}")
        self.field, self.value, self.allowed = field, value, allowed


def die(err: UsageError | str) -> None:
    """Print one line to stderr and exit with status 2."""
    print(f"error: {err}", file=sys.stderr)
    raise SystemExit(2)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (status 2) instead of usage dumps."""

    def error(self, message: str) -> None:  # noqa: D102
        message = message.removeprefix("argument ")
        die(message if ": got " in message else f"{message} (see --help)")


def value_type(domain: fields.Domain | None, kind: type = str):
    """An argparse type: parses `domain.kind` and checks the domain, with the one-line message."""
    kind = domain.kind if domain is not None else kind

    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            x = None
        if x is None or (domain is not None and not domain.contains(x)):
            raise argparse.ArgumentTypeError(f"got {text!r}; expected {domain.describe() if domain else kind.__name__}")
        return x

    parse.__name__ = domain.describe() if domain else kind.__name__
    return parse


def _flag(path: str, f: dataclasses.Field) -> str:
    return f.metadata.get("flag") or "--" + path.rsplit(".", 1)[-1].replace("_", "-")


def add_config_flags(p: argparse.ArgumentParser, cls, dest: str) -> None:
    """One flag per documented field of config class `cls` (fields.documented), stored as
    `dest`__path; defaults, help texts and domains come from the fields."""
    for path, f in fields.documented(cls):
        name, meta, default = _flag(path, f), f.metadata, f.default
        key = f"{dest}__{path.replace('.', '__')}"
        if isinstance(default, bool):
            if default:
                p.add_argument("--no-" + name[2:], dest=key, action="store_false", default=True,
                               help=f"do not {meta['help'][0].lower()}{meta['help'][1:]}")
            else:
                p.add_argument(name, dest=key, action="store_true", default=False, help=meta["help"])
            continue
        kw = {"nargs": meta["nargs"]} if "nargs" in meta else {}
        dom = meta.get("domain")
        kw["metavar"] = meta.get("metavar") or (
            "{" + ",".join(dom.choices) + "}" if dom is not None and dom.choices else name[2:].replace("-", "_").upper())
        kind = type(default[0] if isinstance(default, tuple) else default) if default is not None else str
        p.add_argument(name, dest=key, type=value_type(dom, kind), default=default,
                       help=f"{meta['help']}" + ("" if default is None or "default" in meta["help"]
                                                  or "paper" in meta["help"] else f" (default {default})"), **kw)


def config_from_args(cls, args: argparse.Namespace, dest: str):
    """Rebuild a `cls` instance from the flags of `add_config_flags(p, cls, dest)`."""
    def build(c, prefix: str):
        kw = {}
        for f in dataclasses.fields(c):
            key = f"{prefix}__{f.name}"
            if dataclasses.is_dataclass(f.default) and not isinstance(f.default, type):
                kw[f.name] = build(type(f.default), key)
            elif hasattr(args, key):
                v = getattr(args, key)
                kw[f.name] = tuple(v) if isinstance(v, list) else v
        return c(**kw)

    return build(cls, dest)


def writable_dir(path: str | os.PathLike, field: str = "--out") -> pathlib.Path:
    """Create `path` if needed and check that a file can be written there (the probe's name is
    unique: the processes of one multi-process sweep check the same directory at once)."""
    p = pathlib.Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / f".write-test-{uuid.uuid4().hex}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(field, str(path), f"a writable directory ({exc.strerror})") from None
    return p


def setup_jax(devices: int | None = None, cache_dir: str | None = None) -> None:
    """Entry-point-only JAX set-up: expose `devices` CPU devices (default: the number of cores)
    and turn on the persistent compilation cache in `cache_dir` (default
    $AEROJAX_CACHE or ~/.cache/aerojax/jax; "" disables it). Must run before any JAX work."""
    n = devices or os.cpu_count() or 1
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX already running in this process (a notebook, a test): keep its devices
        pass
    if cache_dir is None:
        cache_dir = os.environ.get("AEROJAX_CACHE", str(pathlib.Path.home() / ".cache" / "aerojax" / "jax"))
    if cache_dir:
        jax.config.update("jax_compilation_cache_dir", cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# ---------------------------------------------------------------- training (train and sweep)

def training_parser(prog: str, description: str, default_out: str) -> Parser:
    """Flags shared by train and sweep: output, resume, first seed, every TrainConfig field and
    every HostConfig field."""
    p = Parser(prog=prog, description=description)
    p.add_argument("--out", default=default_out, help=f"output directory (default {default_out})")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the training saved in DIR with its saved configuration (training flags are "
                        "ignored; --no-progress and --tensorboard apply)")
    p.add_argument("--seed", type=value_type(fields.NONNEG_INT), default=0, help="first seed (default 0)")
    p.add_argument("--preset", choices=sorted(train.PRESETS), default=None,
                   help="start from a named set of training values, then apply the other flags: paper = the "
                        "stopping rule read literally (window 400, patience 400, absolute delta 500 on each "
                        "episode's G_0)")
    add_config_flags(p, train.TrainConfig, "train")
    add_config_flags(p, sweep.HostConfig, "host")
    add_config_flags(p, distributed.ProcessConfig, "proc")
    return p


def parse_training(p: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """Parse a training parser's flags; with --preset NAME the TrainConfig flags default to the
    preset's values, so explicit flags still override them."""
    known, _ = p.parse_known_args(argv)
    if known.preset is not None:
        cfg = train.preset(known.preset)
        values = {}
        for path, _f in fields.documented(train.TrainConfig):
            values["train__" + path.replace(".", "__")] = fields.get(cfg, path)
        p.set_defaults(**values)
    return p.parse_args(argv)


def training_config(args: argparse.Namespace) -> train.TrainConfig:
    """TrainConfig from validated flags (the chunk is at most the budget)."""
    cfg = config_from_args(train.TrainConfig, args, "train")
    return dataclasses.replace(cfg, chunk=min(cfg.chunk, cfg.episodes))


def check_training(args: argparse.Namespace, host: sweep.HostConfig) -> None:
    """Cross-field checks that argparse cannot do; raises UsageError."""
    cores = os.cpu_count() or 1
    if host.devices is not None and host.devices > cores:
        raise UsageError("--devices", host.devices, f"at most {cores} (the CPU cores of this machine)")
    if args.resume is None:
        writable_dir(args.out)
    if host.tensorboard is not None:
        writable_dir(host.tensorboard, "--tensorboard")
    cfg = training_config(args)
    if args.resume is None and cfg.eval_every % cfg.chunk and cfg.eval_every < cfg.episodes:
        raise UsageError("--eval-every", cfg.eval_every, f"a multiple of --chunk ({cfg.chunk}), or 0")
    if args.resume is None and cfg.stop_return == "eval":
        if not cfg.eval_every:
            raise UsageError("--eval-every", 0, "a positive number of episodes with --stop-return eval")
        for flag, n in (("--window", cfg.stop.window), ("--patience", cfg.stop.patience)):
            if n % cfg.eval_every:
                raise UsageError(flag, n, f"a multiple of --eval-every ({cfg.eval_every}) with --stop-return eval")


def _resume_setup(args: argparse.Namespace, check_state: bool = True):
    out = pathlib.Path(args.resume)
    if not (out / "config.json").is_file():
        raise UsageError("--resume", args.resume, "a training output directory with config.json")
    try:
        cfg, runs, devices, every = rundir.read_config(out)
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError("--resume", args.resume, f"a readable config.json ({exc})") from None
    if devices > (os.cpu_count() or 1):
        raise UsageError("--resume", args.resume, f"a run saved with at most {os.cpu_count()} devices")
    writable_dir(out, "--resume")
    if not check_state:  # a multi-process sweep: each part's checkpoint is checked by its process
        return out, cfg, runs, devices, every
    setup_jax(devices=max(devices, os.cpu_count() or 1))
    try:  # the whole checkpoint is read and checked now, before any compilation
        checkpoint.load_tree(out / "state.npz", rundir.state_template(cfg, runs, devices, rundir.read_padded(out)))
    except checkpoint.CheckpointError as err:
        raise UsageError("--resume", args.resume, f"a valid checkpoint ({err})") from None
    return out, cfg, runs, devices, every


def run_training(args: argparse.Namespace, runs: list[dict], label: str) -> int:
    """Shared body of `aerojax.train` and `aerojax.sweep` after parsing."""
    host = config_from_args(sweep.HostConfig, args, "host")
    try:
        pc = distributed.resolve(config_from_args(distributed.ProcessConfig, args, "proc"))
    except distributed.DistributedError as err:
        die(str(err))
    if pc.active:
        return run_process(args, runs, label, host, pc)
    try:
        check_training(args, host)
        if args.resume is not None:
            out, cfg, runs, devices, every = _resume_setup(args)
        else:
            out, cfg, every = pathlib.Path(args.out), training_config(args), host.checkpoint_every
            devices = host.devices or min(os.cpu_count() or 1, len(runs))
            setup_jax(devices=max(devices, os.cpu_count() or 1))
    except UsageError as err:
        die(err)
    host = dataclasses.replace(host, devices=devices, checkpoint_every=every)
    if host.group is None and calibrate.needed(runs, devices):
        host = dataclasses.replace(host, group=calibrate.group_size(
            cfg, devices, log=lambda s: print(f"[{label}] {s}", file=sys.stderr)))
        print(f"[{label}] at most {host.group} runs per device in one program call (measured for this machine, "
              f"{calibrate.cache_path()}; --group N overrides)", file=sys.stderr)
    print(f"[{label}] {len(runs)} runs on {devices} CPU device(s), up to {cfg.episodes} episodes -> {out}",
          file=sys.stderr)
    if not cfg.stop.can_fire(cfg.episodes):
        print(f"[{label}] early stopping cannot fire: the budget of {cfg.episodes} episodes is shorter than "
              f"window + patience = {cfg.stop.window + cfg.stop.patience}; every run trains the whole budget",
              file=sys.stderr)
    try:
        _, _, summaries = sweep.run(cfg, runs, devices, out, resume=args.resume is not None, host=host,
                                    label=label)
    except checkpoint.CheckpointError as err:
        die(UsageError("--resume", args.resume, f"a valid checkpoint ({err})"))
    except KeyboardInterrupt:
        print(f"[{label}] interrupted: state saved; continue with --resume {out}", file=sys.stderr)
        return 130
    _print_summaries(summaries)
    _settings(out, cfg, summaries)
    print(f"wrote {out}/config.json, metrics.csv, returns.npy, history.npz, runs.json, params.npz, state.npz, "
          f"returns.png{', eval.png' if cfg.eval_every else ''}")
    return 0


def _settings(out: pathlib.Path, cfg: train.TrainConfig, summaries: list[dict]) -> None:
    """summary.csv, and the settings table printed when the grid has more than one setting."""
    rows = rundir.settings_table(summaries, cfg)
    rundir.write_summary_csv(out, rows)
    if len(rows) >= 2:
        _print_settings(rows)


def _print_settings(rows: list[dict], static: tuple[str, ...] = ()) -> None:
    varied = [*static, *(k for k in train.HYPER if len({r[k] for r in rows}) > 1)]

    def cell(v):
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        return f"{v:17.6g}" if number else f"{_value_text(v):>17s}"

    print("rank  eval  algo       lr     " + "".join(f"{k:>17s}" for k in varied)
          + "  seeds  final mean return [95 % CI]        eval steady RMSE (rad) [95 % CI]")
    for r in rows:
        print(f"{r['rank']:4d}  {r['eval_rank']:4d}  {r['algo']:9s}  {r['lr']:.0e}"
              + "".join(cell(r[k]) for k in varied)
              + f"  {r['seeds']:5d}  {r['final_mean_return']:9.2f} [{r['return_ci95_lo']:9.2f}, {r['return_ci95_hi']:9.2f}]"
              + f"   {r['final_eval_steady_rmse']:.4f} [{r['eval_ci95_lo']:.4f}, {r['eval_ci95_hi']:.4f}]")


def _grid_field(name: str) -> dataclasses.Field:
    path = {**train.HYPER_PATHS, **train.STATIC}[name]
    return dict(fields.documented(train.TrainConfig))[path]


def _hyper_domain(name: str) -> fields.Domain:
    return _grid_field(name).metadata.get("domain")


GRID_NAMES = (*train.HYPER, *train.STATIC)


_BAD = object()


def _grid_value(name: str, text: str):
    """One value of a --grid list: a float for HYPER names; for STATIC the field's type (a width
    list written 64x64x64, a flag true or false, none for a field whose default is None); _BAD
    when it does not parse or is outside the field's domain."""
    f = _grid_field(name)
    dom = f.metadata.get("domain")
    if isinstance(f.default, bool):
        return {"true": True, "false": False}.get(text.lower(), _BAD)
    if f.default is None and text.lower() == "none":
        return None
    tup = isinstance(f.default, tuple)
    kind = float if name in train.HYPER else dom.kind if dom is not None else type(f.default[0] if tup else f.default)
    try:
        parts = [kind(t) for t in (text.split("x") if tup else [text])]
    except ValueError:
        return _BAD
    if dom is not None and not all(dom.contains(x) for x in parts):
        return _BAD
    return tuple(parts) if tup else parts[0]


def parse_grid(items: list[str]) -> dict[str, list]:
    """--grid NAME=V1,V2,...: values per name (train.HYPER: traced, one program; train.STATIC: one
    program per value), each checked against its field's domain."""
    out = {}
    for item in items:
        name, _, text = item.partition("=")
        if name not in GRID_NAMES or not text:
            raise UsageError("--grid", item, f"NAME=V1,V2,... with NAME one of {', '.join(GRID_NAMES)}")
        vals = [_grid_value(name, t) for t in text.split(",")]
        if any(v is _BAD for v in vals):
            dom = _hyper_domain(name)
            f = _grid_field(name)
            what = ("true or false" if isinstance(f.default, bool) else dom.describe() if dom else "a number") \
                + (" or none" if f.default is None else "")
            raise UsageError("--grid", item, f"{name} values that are each {what}"
                                             + (" (widths written 64x64x64)" if name == "hidden" else ""))
        out[name] = vals
    return out


def parse_sample(items: list[str]) -> tuple[int, dict[str, tuple[float, float, bool]]]:
    """--sample N NAME=lo:hi[:log] ...: the number of settings and each name's range."""
    try:
        n = int(items[0])
    except (ValueError, IndexError):
        n = 0
    if n < 1 or len(items) < 2:
        raise UsageError("--sample", " ".join(items), "N NAME=lo:hi[:log] ..., N a positive number of settings")
    ranges = {}
    for item in items[1:]:
        name, _, text = item.partition("=")
        parts = text.split(":")
        if name not in train.HYPER or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
            raise UsageError("--sample", item, f"NAME=lo:hi or NAME=lo:hi:log with NAME one of {', '.join(train.HYPER)}")
        dom = _hyper_domain(name)
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise UsageError("--sample", item, "lo and hi numbers") from None
        log = len(parts) == 3
        if not lo < hi or (dom is not None and not (dom.contains(lo) and dom.contains(hi))) or (log and lo <= 0):
            raise UsageError("--sample", item, f"lo < hi, both {dom.describe() if dom else 'numbers'}"
                                               + (" and > 0 (log)" if log else ""))
        ranges[name] = (lo, hi, log)
    return n, ranges


def _print_summaries(summaries: list[dict], index=None) -> None:
    for s in summaries:
        fr = "n/a" if s["final_mean_return"] is None else f"{s['final_mean_return']:.1f}"
        i = s["index"] if index is None else index[s["index"]]
        print(f"run {i:3d} {s['algo']:9s} lr {s['lr']:.0e} seed {s['seed']:3d}: "
              f"{s['stop_reason']} at {s['episodes']} episodes, final mean return {fr}")


def run_process(args: argparse.Namespace, runs: list[dict], label: str, host: sweep.HostConfig,
                pc: distributed.ProcessConfig) -> int:
    """One process of a multi-process sweep (aerojax.distributed): meet the others, train this
    process's part of the grid, wait for everyone, and (process 0) merge the outputs."""
    me, n_proc = pc.process_id, pc.num_processes
    try:
        if args.resume is not None:
            out, cfg, runs, _, every = _resume_setup(args, check_state=False)
            layout = json.loads((out / "config.json").read_text()).get("processes")
            if layout is None or layout["num_processes"] != n_proc:
                raise UsageError("--resume", args.resume, f"a sweep saved by {n_proc} processes "
                                 f"(it has {1 if layout is None else layout['num_processes']})")
            local = layout["local_devices"]
        else:
            check_training(args, host)
            out, cfg, every = pathlib.Path(args.out), training_config(args), host.checkpoint_every
            local = host.devices or (os.cpu_count() or 1)
        block, block_size = distributed.assignment(len(runs), local, n_proc)
        if args.resume is not None:  # the layout the sweep was started with
            parts = layout["parts"]
        else:
            parts = distributed.balanced(runs, n_proc) if host.repack else block
        size = block_size if parts == block else None
    except UsageError as err:
        die(err)
    except distributed.DistributedError as err:
        die(str(err))
    setup_jax(devices=local)
    doc = {"train": configio.to_dict(cfg), "runs": runs, "local_devices": local, "num_processes": n_proc,
           "resume": args.resume is not None, "parts": parts}
    try:
        distributed.meet(pc, json.loads(json.dumps(doc)))
    except distributed.DistributedError as err:
        die(str(err))
    mine = [runs[i] for i in parts[me]]
    part = distributed.part_dir(out, me)
    layout = {"num_processes": n_proc, "local_devices": local, "parts": parts}
    host = dataclasses.replace(host, devices=local, checkpoint_every=every, group=host.group or sweep.DEFAULT_GROUP)
    if args.resume is None:
        part.mkdir(parents=True, exist_ok=True)
        (part / distributed.DONE).unlink(missing_ok=True)
        if me == 0:
            rundir.write_config(out, cfg, runs, n_proc * local, every, processes=layout)
    done = (part / distributed.DONE).is_file()
    print(f"[{label}] process {me} of {n_proc}: runs {parts[me][0]}..{parts[me][-1]} of {len(runs)} on {local} "
          f"CPU device(s) ({n_proc * local} in all), up to {cfg.episodes} episodes -> {part}"
          + (" (finished before)" if done else ""), file=sys.stderr)
    if not done:
        try:  # a part killed before its first checkpoint starts again
            _, _, summaries = sweep.run(cfg, mine, local, part, resume=(part / "state.npz").is_file(), host=host,
                                        label=f"{label} {me}", pad_to=size, processes=n_proc,
                                        layout={**layout, "process_id": me})
        except checkpoint.CheckpointError as err:
            die(UsageError("--resume", args.resume, f"a valid checkpoint ({err})"))
        except KeyboardInterrupt:
            print(f"[{label}] process {me} interrupted: state saved; continue every process with --resume {out}",
                  file=sys.stderr)
            return 130
        distributed.mark_done(part)
        _print_summaries(summaries, parts[me])
    if n_proc > 1:
        print(f"[{label}] process {me} finished its runs; waiting for the others", file=sys.stderr)
    distributed.finish()
    if me != 0:
        return 0
    left = distributed.pending(out, n_proc)
    if left:  # cannot happen after the barrier unless a part's files were removed
        die(UsageError("--resume", str(out), f"every part finished (process(es) {', '.join(map(str, left))} not)"))
    return _merge(out, label)


def _merge(out: pathlib.Path, label: str) -> int:
    summaries = distributed.merge(out)
    _settings(out, rundir.read_config(out)[0], summaries)
    print(f"wrote {out}/ the merged outputs: state.npz, metrics.csv, returns.npy, history.npz, runs.json, params.npz, "
          f"returns.png, eval.png")
    return 0


def merge_main(out: str) -> int:
    """`python -m aerojax.sweep --merge DIR`: merge a finished multi-process sweep."""
    d = pathlib.Path(out)
    try:
        layout = json.loads((d / "config.json").read_text()).get("processes")
    except (OSError, ValueError):
        layout = None
    if layout is None:
        die(UsageError("--merge", out, "the output directory of a multi-process sweep"))
    left = distributed.pending(d, layout["num_processes"])
    if left:
        die(UsageError("--merge", out, f"a finished sweep (process(es) {', '.join(map(str, left))} have not "
                                      f"finished: --resume them)"))
    setup_jax(devices=1, cache_dir="")
    return _merge(d, "sweep")


def train_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.train --algo baseline --lr 1e-4 --seeds 1 --episodes 600 --out DIR`."""
    p = training_parser("python -m aerojax.train", "Train runs of one algorithm in parallel.", "runs/train")
    p.add_argument("--algo", choices=sorted(train.ALGOS), default="baseline", help=f"{ALGO_HELP} (default baseline)")
    p.add_argument("--lr", type=value_type(fields.POSITIVE), nargs="+", default=[1e-4],
                   help="initial learning rate(s) kappa (default 1e-4)")
    p.add_argument("--seeds", type=value_type(fields.POSITIVE_INT), default=1, help="seeds per learning rate (default 1)")
    args = parse_training(p, argv)
    return run_training(args, sweep.grid([args.algo], args.lr, args.seeds, args.seed), "train")


def sweep_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.sweep`: the paper's protocol (both algorithms x 3 learning rates x seeds)."""
    p = training_parser("python -m aerojax.sweep", "The paper's learning-rate sweep as one program.", "runs/sweep")
    p.add_argument("--algos", choices=sorted(train.ALGOS), nargs="+", default=["baseline", "reinforce"],
                   help=f"{ALGO_HELP} (default both)")
    p.add_argument("--lrs", type=value_type(fields.POSITIVE), nargs="+", default=list(sweep.PAPER_LRS),
                   help="initial learning rates (default 1e-3 1e-4 1e-5)")
    p.add_argument("--seeds", type=value_type(fields.POSITIVE_INT), default=3, help="seeds per setting (default 3)")
    p.add_argument("--merge", default=None, metavar="DIR",
                   help="merge the parts of a finished multi-process sweep in DIR into its outputs, and do nothing else")
    p.add_argument("--grid", nargs="+", default=None, metavar="NAME=V1,V2",
                   help=f"also vary these values, full factorial: {', '.join(train.HYPER)} in the same program "
                        f"(delta is the stopping threshold); {', '.join(train.STATIC)} (widths written 64x64x64) "
                        "stay constants: one program and sub-directory per combination, one after the other")
    p.add_argument("--sample", nargs="+", default=None, metavar="N NAME=lo:hi[:log]",
                   help="also vary these hyperparameters over N settings drawn at random (seeded by --seed), "
                        "uniformly or log-uniformly within each range")
    args = parse_training(p, argv)
    if args.merge is not None:
        return merge_main(args.merge)
    if args.resume is not None and (pathlib.Path(args.resume) / STATIC_FILE).is_file():
        return run_programs(args, None, [])
    try:
        settings, programs = None, []
        if args.grid and args.sample:
            raise UsageError("--sample", " ".join(args.sample), "either --grid or --sample, not both")
        if args.grid:
            values = parse_grid(args.grid)
            settings = sweep.factorial({k: v for k, v in values.items() if k in train.HYPER})
            static = {k: v for k, v in values.items() if k in train.STATIC}
            # a static name with one value is as its flag; the others make one program per combination
            args = _static_args(args, {k: v[0] for k, v in static.items() if len(v) == 1}, None, False)
            programs = sweep.factorial({k: v for k, v in static.items() if len(v) > 1}, cast=None)
        elif args.sample:
            n, ranges = parse_sample(args.sample)
            settings = sweep.sample(n, ranges, args.seed)
    except UsageError as err:
        die(err)
    runs = sweep.grid(args.algos, args.lrs, args.seeds, args.seed, settings)
    if len(programs) > 1:
        return run_programs(args, runs, programs)
    return run_training(args, runs, "sweep")


STATIC_FILE = "programs.json"
"""In the output directory of a grid over train.STATIC: the sub-directory and values of each program."""


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(rundir.value_text(v))


def _program_dir(values: dict) -> str:
    return "_".join(f"{k}-{_value_text(v)}" for k, v in values.items())


def _static_args(args: argparse.Namespace, values: dict, top: pathlib.Path | None,
                 resume: bool) -> argparse.Namespace:
    """args with the static values as their flags would set them, into top's sub-directory (top
    None: the same output directory)."""
    ns = argparse.Namespace(**vars(args))
    for name, v in values.items():
        setattr(ns, "train__" + train.STATIC[name].replace(".", "__"), tuple(v) if isinstance(v, list) else v)
    if top is not None:
        sub = str(top / _program_dir(values))
        ns.out, ns.resume = sub, (sub if resume else None)
    return ns


def run_programs(args: argparse.Namespace, runs: list[dict] | None, programs: list[dict]) -> int:
    """A grid over train.STATIC: one sweep (one program, its own sub-directory) per combination of
    the static values, one after the other; then the settings of all of them ranked together in
    the top directory's summary.csv. --resume on the top directory continues each in turn."""
    resume = args.resume is not None
    top = pathlib.Path(args.resume if resume else args.out)
    try:
        if distributed.resolve(config_from_args(distributed.ProcessConfig, args, "proc")).active:
            raise UsageError("--grid", " ".join(args.grid or []), f"no static values ({', '.join(train.STATIC)}) "
                             "with several processes: run one sweep per value")
        if resume:
            doc = json.loads((top / STATIC_FILE).read_text())
            programs, runs = doc["programs"], doc["runs"]
        else:
            host = config_from_args(sweep.HostConfig, args, "host")
            for st in programs:  # every program's flags are checked before the first compilation
                check_training(_static_args(args, st, top, False), host)
            writable_dir(top)
            (top / STATIC_FILE).write_text(json.dumps({"programs": programs, "runs": runs}, indent=1))
    except (UsageError, distributed.DistributedError) as err:
        die(err)
    except (OSError, ValueError, KeyError) as err:
        die(UsageError("--resume", args.resume, f"a readable {STATIC_FILE} ({err})"))
    print(f"[sweep] the grid changes compile-time values ({', '.join(programs[0])}): {len(programs)} programs, "
          f"compiled and trained one after the other, {len(runs)} runs each -> "
          f"{', '.join(_program_dir(s) for s in programs)} in {top}", file=sys.stderr)
    rows = []
    for k, st in enumerate(programs):
        ns = _static_args(args, st, top, resume and (top / _program_dir(st) / "config.json").is_file())
        print(f"[sweep] program {k + 1} of {len(programs)}: {_program_dir(st)}", file=sys.stderr)
        code = run_training(ns, runs, "sweep")
        if code:
            if code == 130:
                print(f"[sweep] interrupted: continue the whole grid with --resume {top}", file=sys.stderr)
            return code
        d = pathlib.Path(ns.out)
        rows += [{**st, **r} for r in rundir.settings_table(rundir.read_summaries(d), rundir.read_config(d)[0])]
    rows = rundir.rank_rows(rows)
    rundir.write_summary_csv(top, rows, extra=tuple(programs[0]))
    print(f"[sweep] all {len(programs)} programs: every setting ranked together in {top}/summary.csv", file=sys.stderr)
    _print_settings(rows, tuple(programs[0]))
    return 0


# ---------------------------------------------------------------- evaluation

def explicit_dests(p: argparse.ArgumentParser, argv: list[str] | None) -> set[str]:
    """The dests of the flags given explicitly on the command line (parsed again with every default
    replaced by a sentinel)."""
    sentinel = object()
    q = copy.deepcopy(p)
    for action in q._actions:
        action.default = sentinel
    ns = q.parse_args(argv)
    return {k for k, v in vars(ns).items() if v is not sentinel}


def evaluate_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.evaluate [--checkpoint DIR [--run I]] [--runs N] [--disturbance] ...`."""
    p = Parser(prog="python -m aerojax.evaluate", description=evaluate.__doc__.split("\n\n")[0])
    p.add_argument("--out", default="runs/evaluate", help="output directory (default runs/evaluate)")
    p.add_argument("--checkpoint", default=None, help="training output directory: add the learned controller, "
                                                     "in the environment the run was trained in (plant, lambda, "
                                                     "voltage limit, sensors, timing) unless a flag overrides it")
    p.add_argument("--run", type=value_type(fields.NONNEG_INT), default=None,
                   help="which run of the checkpoint (default: the baseline run with the best final return)")
    p.add_argument("--controller", nargs="+", choices=compensators.NAMES, default=None,
                   help="controllers to evaluate on the same conditions: fl (feedback linearisation alone), "
                        "fl_rl (plus the learned compensator of --checkpoint), fl_smc (plus the smooth "
                        "sliding-mode term), fl_eso (plus the extended state observer's estimate), both of "
                        "aerojax/baselines.py and designed by their rules for the episode's plant, lambda and "
                        "control period (default: fl, and fl_rl with --checkpoint)")
    add_config_flags(p, evaluate.EvalConfig, "eval")
    args = p.parse_args(argv)
    given = explicit_dests(p, argv)
    names = args.controller or (["fl"] + (["fl_rl"] if args.checkpoint is not None else []))
    try:
        writable_dir(args.out)
        if "fl_rl" in names and args.checkpoint is None:
            raise UsageError("--controller", "fl_rl", "fl_rl together with --checkpoint DIR")
    except UsageError as err:
        die(err)
    cfg = config_from_args(evaluate.EvalConfig, args, "eval")
    setup_jax(devices=1)
    policy, extra = None, {}
    if args.checkpoint is not None:
        try:
            policy = evaluate.checkpoint_policy(args.checkpoint, args.run)
        except (checkpoint.CheckpointError, ValueError, KeyError, TypeError) as err:
            die(UsageError("--checkpoint", args.checkpoint, f"a training output directory ({err})"))
        extra.update({"checkpoint": str(args.checkpoint), "checkpoint_run": policy.info})
    explicit = {pth for pth in evaluate.ENV_PATHS if "eval__" + pth.replace(".", "__") in given}
    env_cfg, source = evaluate.environment(cfg, None if policy is None else policy.config, explicit)
    params = env.build(env_cfg)
    controllers, designs = compensators.build(
        names, params, None if policy is None else (policy.mean_fn, policy.params))
    extra.update(designs)
    extra["environment"] = {k: {"value": configio.jsonable(v["value"]), "from": v["from"]} for k, v in source.items()}
    print("environment: " + ", ".join(_source_text(k, v) for k, v in source.items()
                                       if not k.startswith("sensor.") or env_cfg.sensor.enabled), file=sys.stderr)
    results = evaluate.evaluate(cfg, controllers, params)
    doc = evaluate.write_outputs(args.out, results, cfg, extra)
    for name in controllers:
        m = doc[name]
        print(f"{name:6s} rmse {m['rmse']:.4f} rad  rmse_steady {m['rmse_steady']:.4f} rad  "
              f"iae {m['iae']:.3f} rad s  max|e|_steady {m['max_abs_error_steady']:.4f} rad  "
              f"rms V {m['rms_voltage']:.2f} V  max|V| {m['max_abs_voltage']:.2f} V"
              + (f"  saturated {100 * m['saturation_fraction']:.1f} % of the time" if params.v_max else ""))
    print(f"wrote {args.out}/metrics.json, trajectories.npz, response.png")
    return 0


def _source_text(path: str, v: dict) -> str:
    flag = "--" + path.rsplit(".", 1)[-1].replace("_", "-")
    where = {"flag": flag, "checkpoint": "checkpoint", "default": "default"}[v["from"]]
    return f"{path.rsplit('.', 1)[-1]} {rundir.value_text(v['value'])} ({where})"


# ---------------------------------------------------------------- export

def export_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.export --checkpoint DIR [--run I] --out FILE [--v-max V]`."""
    p = Parser(prog="python -m aerojax.export", description=export.__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="training output directory")
    p.add_argument("--run", type=value_type(fields.NONNEG_INT), default=None,
                   help="which run (default: the baseline run with the best final return)")
    p.add_argument("--out", required=True, help="policy file to write (.npz)")
    p.add_argument("--v-max", type=value_type(fields.POSITIVE), default=None,
                   help="voltage limit the deployed controller applies, V (default: the training's, none if it had none)")
    args = p.parse_args(argv)
    try:
        writable_dir(str(pathlib.Path(args.out).parent or "."), "--out")
    except UsageError as err:
        die(err)
    setup_jax(devices=1, cache_dir="")
    try:
        policy = evaluate.checkpoint_policy(args.checkpoint, args.run)
        actor, info, cfg = policy.params, policy.info, policy.config  # the run's own values of a --grid
        runs = [r.to_dict() for r in rundir.read_description(pathlib.Path(args.checkpoint))[1]]
    except (checkpoint.CheckpointError, ValueError, KeyError, TypeError) as err:
        die(UsageError("--checkpoint", args.checkpoint, f"a training output directory ({err})"))
    source = {"checkpoint": str(args.checkpoint), **{k: info[k] for k in ("index", "algo", "lr", "seed", "episodes",
                                                                           "final_mean_return") if k in info},
              **{k: runs[info["index"]][k] for k in train.HYPER if k in runs[info["index"]]}}  # a --grid's values
    meta, arrays = export.document(cfg, actor, source, args.v_max)
    path = export.write(args.out, meta, arrays)
    print(f"wrote {path}: run {info.get('index')} ({info.get('algo')}, lr {info.get('lr')}, seed {info.get('seed')}), "
          f"v_max {meta['v_max']}")
    return 0
