"""The runs of a sweep and the vocabulary of its grid, without argparse.

    runs = grid.grid(["baseline"], [1e-3, 1e-4], seeds=3)                   # algorithm x lr x seed
    values = grid.parse_grid(["gamma=0.99,0.999", "hidden=64x64,32x32"])   # text -> values per name
    settings, fixed, programs = grid.expand(values)
    runs = grid.grid(["baseline"], [1e-3], 3, settings=settings)           # the traced values: one program
    cfgs = [grid.with_static(grid.with_static(cfg, fixed), p) for p in programs]  # one program each

A grid's names are run.HYPER (scalars a program traces: every value in the same program) and
run.STATIC (compile-time constants: one program per combination, each in its own sub-directory
`program_dir(values)`, aerojax.programs). Every value is checked against its TrainConfig field's
domain. Bad text raises ValueError with one line `grid: got 'ITEM'; expected WHAT` (or
`sample: ...`); the command line prints it as its --grid or --sample flag.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from aerojax import fields, run

GRID_NAMES = (*run.HYPER, *run.STATIC)
"""Every name a --grid may vary: the traced ones first, then the static ones."""

_BAD = object()


def _grid_field(name: str) -> dataclasses.Field:
    path = {**run.HYPER_PATHS, **run.STATIC}[name]
    return dict(fields.documented(run.TrainConfig))[path]


def _hyper_domain(name: str) -> fields.Domain | None:
    return _grid_field(name).metadata.get("domain")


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
    kind = float if name in run.HYPER else dom.kind if dom is not None else type(f.default[0] if tup else f.default)
    try:
        parts = [kind(t) for t in (text.split("x") if tup else [text])]
    except ValueError:
        return _BAD
    if dom is not None and not all(dom.contains(x) for x in parts):
        return _BAD
    return tuple(parts) if tup else parts[0]


def parse_grid(items: list[str]) -> dict[str, list]:
    """NAME=V1,V2,... items: the values per name (run.HYPER: traced, one program; run.STATIC: one
    program per value), each checked against its field's domain; ValueError `grid: ...`."""
    out = {}
    for item in items:
        name, _, text = item.partition("=")
        if name not in GRID_NAMES or not text:
            raise ValueError(f"grid: got {item!r}; expected NAME=V1,V2,... with NAME one of {', '.join(GRID_NAMES)}")
        vals = [_grid_value(name, t) for t in text.split(",")]
        if any(v is _BAD for v in vals):
            dom, f = _hyper_domain(name), _grid_field(name)
            what = ("true or false" if isinstance(f.default, bool) else dom.describe() if dom else "a number") \
                + (" or none" if f.default is None else "")
            raise ValueError(f"grid: got {item!r}; expected {name} values that are each {what}"
                             + (" (widths written 64x64x64)" if name == "hidden" else ""))
        out[name] = vals
    return out


def parse_sample(items: list[str]) -> tuple[int, dict[str, tuple[float, float, bool]]]:
    """N NAME=lo:hi[:log] ... items: the number of settings and each name's range (lo, hi, log);
    ValueError `sample: ...`."""
    try:
        n = int(items[0])
    except (ValueError, IndexError):
        n = 0
    if n < 1 or len(items) < 2:
        raise ValueError(f"sample: got {' '.join(items)!r}; expected N NAME=lo:hi[:log] ..., "
                         "N a positive number of settings")
    ranges = {}
    for item in items[1:]:
        name, _, text = item.partition("=")
        parts = text.split(":")
        if name not in run.HYPER or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
            raise ValueError(f"sample: got {item!r}; expected NAME=lo:hi or NAME=lo:hi:log with NAME one of "
                             f"{', '.join(run.HYPER)}")
        dom = _hyper_domain(name)
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"sample: got {item!r}; expected lo and hi numbers") from None
        log = len(parts) == 3
        if not lo < hi or (dom is not None and not (dom.contains(lo) and dom.contains(hi))) or (log and lo <= 0):
            raise ValueError(f"sample: got {item!r}; expected lo < hi, both {dom.describe() if dom else 'numbers'}"
                             + (" and > 0 (log)" if log else ""))
        ranges[name] = (lo, hi, log)
    return n, ranges


def grid(algos, lrs, seeds: int, seed0: int = 0, settings: list[dict] | None = None) -> list[dict]:
    """One dict {algo, lr, [hyperparameters,] seed} per run, algorithm-major, then learning rate,
    then setting (each a dict of run.HYPER values, from a grid or a sample), then seed."""
    return [{"algo": a, "lr": float(lr), **st, "seed": seed0 + s}
            for a in algos for lr in lrs for st in (settings or [{}]) for s in range(seeds)]


def factorial(values: dict[str, list], cast=float) -> list[dict]:
    """Every combination of the values (full factorial), the first name varying slowest; each value
    passed through `cast` (None: as it is)."""
    out = [{}]
    for name, vs in values.items():
        out = [{**o, name: v if cast is None else cast(v)} for o in out for v in vs]
    return out


def sample(n: int, ranges: dict[str, tuple[float, float, bool]], seed: int) -> list[dict]:
    """n settings drawn uniformly (log-uniformly where the flag is set) within each (lo, hi),
    from numpy's default generator seeded with `seed`."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        st = {}
        for name, (lo, hi, log) in ranges.items():
            u = rng.uniform()
            st[name] = float(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))) if log else float(lo + u * (hi - lo))
        out.append(st)
    return out


def expand(values: dict[str, list]) -> tuple[list[dict], dict, list[dict]]:
    """A parsed grid as (the traced settings: the factorial of its HYPER names, for `grid`; the
    static names with one value, which are as their flags; the programs: the factorial of the
    static names with several values, [{}] when there are none)."""
    static = {k: v for k, v in values.items() if k in run.STATIC}
    return (factorial({k: v for k, v in values.items() if k in run.HYPER}),
            {k: v[0] for k, v in static.items() if len(v) == 1},
            factorial({k: v for k, v in static.items() if len(v) > 1}, cast=None))


def with_static(cfg: run.TrainConfig, values: dict) -> run.TrainConfig:
    """cfg with the STATIC values set by name (a width list as a tuple); ValueError outside a domain."""
    for name, v in values.items():
        cfg = fields.replace(cfg, run.STATIC[name], tuple(v) if isinstance(v, list) else v)
    return cfg


def file_text(v):
    """A grid value as written in files: a width list as 64x64x64, anything else as it is."""
    return "x".join(map(str, v)) if isinstance(v, (tuple, list)) else v


def value_text(v) -> str:
    """A grid value in a directory name or a table: a float as %g, a width list as 64x64x64."""
    return f"{v:g}" if isinstance(v, float) else str(file_text(v))


def program_dir(values: dict) -> str:
    """The sub-directory of the program with these static values: hidden-64x64_plant-aero2 (a plant
    file's path with its slashes as underscores: one directory, inside the grid's)."""
    return "_".join(f"{k}-{value_text(v)}".replace("/", "_") for k, v in values.items())
