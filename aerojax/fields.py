"""Configuration fields that carry their own help text and valid domain.

A config dataclass declares each field once, with its default, a help text (units, the paper's
value) and the domain of valid values:

    gamma: float = param(0.999, "discount factor gamma, Eq. (6) (paper: 0.999)", UNIT)

`aerojax.cli` derives the command-line flags from these fields (one source for every default) and
checks values against the domain, so a bad value gives the one-line
`error: --FLAG: got VALUE; expected WHAT`. Nothing here imports JAX.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Domain:
    """Valid values of a field: `kind` (int, float or str), bounds lo/hi (None: unbounded), open
    or closed, floats finite; or, for strings, one of `choices`."""

    kind: type = float
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None

    def contains(self, x) -> bool:
        """Whether x is a valid value."""
        if self.choices is not None:
            return x in self.choices
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            return False
        if self.kind is int and not isinstance(x, int):
            return False
        if isinstance(x, float) and not math.isfinite(x):
            return False
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        return not (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi))

    def describe(self) -> str:
        """What is allowed, in words: 'a finite float in [0, 1]', 'an int >= 1', 'one of a, b'..."""
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        noun = "an int" if self.kind is int else "a finite float"
        if self.lo is not None and self.hi is not None:
            return f"{noun} in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{noun} {'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{noun} {'<' if self.hi_open else '<='} {self.hi:g}"
        return noun


POSITIVE_INT = Domain(int, lo=1)
NONNEG_INT = Domain(int, lo=0)
POSITIVE = Domain(float, lo=0.0, lo_open=True)
NONNEG = Domain(float, lo=0.0)
UNIT = Domain(float, lo=0.0, hi=1.0)
FRACTION = Domain(float, lo=0.0, hi=1.0, hi_open=True)
FINITE = Domain(float)


def one_of(*choices: str) -> Domain:
    """A string field with a fixed set of values."""
    return Domain(str, choices=tuple(choices))


def param(default, help: str, domain: Domain | None = None, flag: str | None = None, **kw):
    """A dataclass field with a default, a help text and a domain (checked by the CLI).

    `flag` overrides the derived flag name (`--` + name with '-' for '_'); extra keywords go to
    the metadata (`nargs` for tuple fields)."""
    meta = {"help": help, "domain": domain, "flag": flag, **kw}
    if isinstance(default, (list, dict, set)):
        raise TypeError("param defaults must be immutable")
    return dataclasses.field(default=default, metadata=meta)


def documented(cls) -> list[tuple[str, dataclasses.Field]]:
    """(dotted path, field) of every field of `cls` with a help text; fields whose default is
    itself a config dataclass are flattened (`stop.window`)."""
    out = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(f.default) and not isinstance(f.default, type):
            out += [(f"{f.name}.{p}", g) for p, g in documented(type(f.default))]
        elif "help" in f.metadata:
            out.append((f.name, f))
    return out


def get(cfg, path: str):
    """The value at a dotted field path of a (nested) config dataclass: get(cfg, "stop.delta")."""
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def replace(cfg, path: str, value):
    """cfg with the field at a dotted path replaced (the nested dataclasses rebuilt)."""
    head, _, rest = path.partition(".")
    return dataclasses.replace(cfg, **{head: replace(getattr(cfg, head), rest, value) if rest else value})
