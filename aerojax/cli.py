"""Command-line plumbing shared by the entry points: argument parsing with up-front validation,
and the JAX set-up (CPU device count, compilation cache) that only entry points may do.

Every bad value ends the program before any compilation with exit status 2 and one line on
stderr: `error: --FLAG: got VALUE; expected WHAT`.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys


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
        die(f"{message} (see --help)")


def _number(kind, name: str, lo=None, hi=None, lo_open=False):
    """An argparse type that parses `kind` and checks lo <= x <= hi (lo < x when lo_open)."""

    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"got {text!r}; expected a {kind.__name__}") from None
        bad = isinstance(x, float) and not math.isfinite(x)
        bad = bad or (lo is not None and (x <= lo if lo_open else x < lo)) or (hi is not None and x > hi)
        if bad:
            lo_txt = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
            hi_txt = "" if hi is None else f"<= {hi}"
            allowed = " and ".join(t for t in (lo_txt, hi_txt) if t) or "a finite number"
            raise argparse.ArgumentTypeError(f"got {text!r}; expected a finite {kind.__name__} {allowed}")
        return x

    parse.__name__ = name
    return parse


positive_int = _number(int, "positive int", lo=1)
nonneg_int = _number(int, "non-negative int", lo=0)
positive_float = _number(float, "positive float", lo=0.0, lo_open=True)
unit_float = _number(float, "float in [0, 1]", lo=0.0, hi=1.0)
finite_float = _number(float, "finite float")


def writable_dir(path: str | os.PathLike, field: str = "--out") -> pathlib.Path:
    """Create `path` if needed and check that a file can be written there."""
    p = pathlib.Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(field, str(path), f"a writable directory ({exc.strerror})") from None
    return p


def setup_jax(devices: int | None = None, cache_dir: str | None = None) -> None:
    """Entry-point-only JAX set-up: expose `devices` CPU devices (default: the number of cores)
    and turn on the persistent compilation cache in `cache_dir` (default
    $AEROJAX_CACHE or ~/.cache/aerojax/jax; "" disables it). Must run before any JAX work."""
    import jax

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


def parse_evaluate(argv: list[str] | None) -> argparse.Namespace:
    """Flags of `python -m aerojax.evaluate`."""
    p = Parser(prog="python -m aerojax.evaluate", description=__doc__)
    p.add_argument("--out", default="runs/evaluate", help="output directory (default runs/evaluate)")
    p.add_argument("--runs", type=positive_int, default=100, help="number of simulations (default 100)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the initial conditions (default 0)")
    p.add_argument("--alpha0", type=finite_float, default=None, help="pin alpha(0) (rad) for every run")
    p.add_argument("--omega0", type=finite_float, default=None, help="pin alpha_dot(0) (rad/s) for every run")
    p.add_argument("--disturbance", action="store_true", help="inject a random d(t) per run")
    p.add_argument("--checkpoint", default=None, help="training output directory: add the learned controller")
    p.add_argument("--run", type=nonneg_int, default=None,
                   help="which run of the checkpoint (default: best final return)")
    args = p.parse_args(argv)
    try:
        writable_dir(args.out)
    except UsageError as err:
        die(err)
    return args


def add_training_flags(p: argparse.ArgumentParser, default_out: str) -> None:
    """Flags shared by train and sweep; defaults are the paper's values."""
    p.add_argument("--out", default=default_out, help=f"output directory (default {default_out})")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the training saved in DIR with its saved configuration (other flags ignored)")
    p.add_argument("--episodes", type=positive_int, default=20_000,
                   help="episode budget = horizon of the linear learning-rate decay (paper: 20000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="first seed (default 0)")
    p.add_argument("--gamma", type=unit_float, default=0.999, help="discount factor (paper: 0.999)")
    p.add_argument("--gae-beta", type=unit_float, default=0.98, help="GAE smoothing beta (paper: 0.98)")
    p.add_argument("--lam", type=positive_float, default=3.0, help="controller gain lambda, 1/s (paper: 3)")
    p.add_argument("--max-grad-norm", type=positive_float, default=0.5, help="global-norm clipping (paper: 0.5)")
    p.add_argument("--window", type=positive_int, default=400, help="early-stopping window, episodes (paper: 400)")
    p.add_argument("--patience", type=positive_int, default=400, help="early-stopping patience, episodes (paper: 400)")
    p.add_argument("--delta", type=_number(float, "float >= 0", lo=0.0), default=500.0,
                   help="minimum Wasserstein improvement, units of return (paper: 500)")
    p.add_argument("--ref-every", type=positive_int, default=400,
                   help="episodes between reference re-draws (paper: 400)")
    p.add_argument("--ref-spread", type=_number(float, "float in [0, 1)", lo=0.0, hi=0.99), default=0.2,
                   help="reference amplitude/frequency drawn within +-spread of nominal (default 0.2)")
    p.add_argument("--reward-time-unit", type=positive_float, default=1.0,
                   help="r = -|eta| ln(1 + t / unit), unit in s (paper: t in seconds)")
    p.add_argument("--value-scale", type=positive_float, default=100.0, help="critic output scale (default 100)")
    p.add_argument("--chunk", type=positive_int, default=100, help="episodes per jitted call (default 100)")
    p.add_argument("--devices", type=positive_int, default=None,
                   help="CPU devices to shard runs over (default: number of cores)")
    p.add_argument("--checkpoint-every", type=nonneg_int, default=1000,
                   help="save the full training state every N episodes (0: only at the end; default 1000)")
    p.add_argument("--no-progress", action="store_true", help="no progress line")


def training_config(args: argparse.Namespace):
    """TrainConfig from validated flags."""
    from aerojax import networks, stopping, train

    return train.TrainConfig(
        episodes=args.episodes, chunk=min(args.chunk, args.episodes), gamma=args.gamma, gae_beta=args.gae_beta,
        lam=args.lam, max_grad_norm=args.max_grad_norm,
        stop=stopping.StopRule(window=args.window, patience=args.patience, delta=args.delta),
        ref_every=args.ref_every, ref_spread=args.ref_spread, reward_time_unit=args.reward_time_unit,
        net=networks.NetConfig(value_scale=args.value_scale))


def check_training(args: argparse.Namespace) -> None:
    """Cross-field checks that argparse cannot do; raises UsageError."""
    cores = os.cpu_count() or 1
    if args.devices is not None and args.devices > cores:
        raise UsageError("--devices", args.devices, f"at most {cores} (the CPU cores of this machine)")
    if args.window > args.episodes:
        raise UsageError("--window", args.window, f"at most --episodes ({args.episodes})")
    if args.patience > args.episodes:
        raise UsageError("--patience", args.patience, f"at most --episodes ({args.episodes})")
    if args.resume is None:
        writable_dir(args.out)


def run_training(args: argparse.Namespace, runs: list[dict] | None, label: str) -> int:
    """Shared body of `aerojax.train` and `aerojax.sweep` after parsing."""
    from aerojax import checkpoint, sweep

    try:
        check_training(args)
        if args.resume is not None:
            out = pathlib.Path(args.resume)
            if not (out / "config.json").is_file():
                raise UsageError("--resume", args.resume, "a training output directory with config.json")
            try:
                cfg, runs, devices, every = sweep.read_config(out)
            except (ValueError, KeyError, TypeError) as exc:
                raise UsageError("--resume", args.resume, f"a readable config.json ({exc})") from None
            if devices > (os.cpu_count() or 1):
                raise UsageError("--resume", args.resume, f"a run saved with at most {os.cpu_count()} devices")
            writable_dir(out, "--resume")
            setup_jax(devices=max(devices, os.cpu_count() or 1))
            try:  # the whole checkpoint is read and checked now, before any compilation
                checkpoint.load_tree(out / "state.npz", sweep.state_template(cfg, runs, devices))
            except checkpoint.CheckpointError as err:
                raise UsageError("--resume", args.resume, f"a valid checkpoint ({err})") from None
        else:
            out, cfg, every = pathlib.Path(args.out), training_config(args), args.checkpoint_every
            devices = args.devices or min(os.cpu_count() or 1, len(runs))
    except UsageError as err:
        die(err)
    if args.resume is None:
        setup_jax(devices=max(devices, os.cpu_count() or 1))
    print(f"[{label}] {len(runs)} runs on {devices} CPU device(s), up to {cfg.episodes} episodes -> {out}",
          file=sys.stderr)
    try:
        _, _, summaries = sweep.run(cfg, runs, devices, out, resume=args.resume is not None,
                                    checkpoint_every=every, progress=not args.no_progress, label=label)
    except checkpoint.CheckpointError as err:
        die(UsageError("--resume", args.resume, f"a valid checkpoint ({err})"))
    except KeyboardInterrupt:
        print(f"[{label}] interrupted: state saved; continue with --resume {out}", file=sys.stderr)
        return 130
    for s in summaries:
        fr = "n/a" if s["final_mean_return"] is None else f"{s['final_mean_return']:.1f}"
        print(f"run {s['index']:3d} {s['algo']:9s} lr {s['lr']:.0e} seed {s['seed']:3d}: "
              f"{s['stop_reason']} at {s['episodes']} episodes, final mean return {fr}")
    print(f"wrote {out}/config.json, returns.npy, runs.json, params.npz, state.npz, returns.png")
    return 0
