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
