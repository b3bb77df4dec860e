"""Configuration fields that carry their own help text and valid domain.

A config dataclass declares each field once, with its default, a help text (units, the paper's
value) and the domain of valid values:

    gamma: float = param(0.999, "discount factor gamma, Eq. (6) (paper: 0.999)", UNIT)

`aerojax.cli` derives the command-line flags from these fields (one source for every default) and
checks values against the domain, so a bad value gives the one-line
`error: --FLAG: got VALUE; expected WHAT`. The library checks them too: a config class decorated
with `validated` runs `check` when it is built, so `TrainConfig(gamma=1.5)` raises ValueError
`gamma: got 1.5; expected a finite float in [0, 1]`. Nothing here imports JAX.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import operator


@dataclasses.dataclass(frozen=True)
class Domain:
    """Valid values of a field: `kind` (int, float or str), bounds lo/hi (None: unbounded), open
    or closed, floats finite; or, for strings, one of `choices` or (with `suffix`) any path that
    ends in it (a file: `--plant plant.json`)."""

    kind: type = float
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    suffix: str | None = None

    def contains(self, x) -> bool:
        """Whether x is a valid value."""
        if self.choices is not None:
            return x in self.choices or (self.suffix is not None and isinstance(x, str)
                                         and len(x) > len(self.suffix) and x.lower().endswith(self.suffix))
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
            return "one of " + ", ".join(self.choices) + (f", or a file PATH{self.suffix}" if self.suffix else "")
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


def one_of(*choices: str, suffix: str | None = None) -> Domain:
    """A string field with a fixed set of values (or, with `suffix`, a path ending in it)."""
    return Domain(str, choices=tuple(choices), suffix=suffix)


def param(default, help: str, domain: Domain | None = None, flag: str | None = None, **kw):
    """A dataclass field with a default, a help text and a domain (checked by the CLI, and by
    `check` when the class is `validated`).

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


def _number(x):
    """x with a numpy scalar (np.int64, np.float32, np.bool_) replaced by the Python number of the
    same value; anything else unchanged. Duck-typed: this module imports neither numpy nor JAX."""
    if type(x).__module__ != "numpy":
        return x
    if isinstance(x, numbers.Integral):  # numpy registers its integer scalars, not np.bool_
        return operator.index(x)
    if isinstance(x, numbers.Real):
        return float(x)
    if type(x).__name__ in ("bool", "bool_"):
        return bool(x)
    return x  # arrays stay arrays: not a number


def _normalised(f: dataclasses.Field, x):
    """x as stored: numpy scalars as Python numbers, a list of a tuple field as a tuple."""
    if isinstance(f.default, tuple) and isinstance(x, (tuple, list)):
        return tuple(_number(v) for v in x)
    return _number(x)


def _problem(f: dataclasses.Field, x) -> str | None:
    """'got VALUE; expected WHAT' when x is not a valid value of field f, else None."""
    meta = f.metadata
    domain = meta.get("domain")
    x = _normalised(f, x)
    if x is None and f.default is None:
        return None
    if isinstance(f.default, bool):
        return None if isinstance(x, bool) else f"got {x!r}; expected a bool"
    if domain is None:
        return None
    if isinstance(f.default, tuple):
        n = meta.get("nargs")
        shape = f"a tuple of {n} values" if isinstance(n, int) else "a non-empty tuple"
        if not isinstance(x, tuple) or not x or (isinstance(n, int) and len(x) != n):
            return f"got {x!r}; expected {shape}, each {domain.describe()}"
        bad = [v for v in x if not _contains(domain, v)]
        return f"got {bad[0]!r}; expected {domain.describe()}" if bad else None
    return None if _contains(domain, x) else f"got {x!r}; expected {domain.describe()}"


def _contains(domain: Domain, x) -> bool:
    if domain.choices is not None and not isinstance(x, str):
        return False
    return domain.contains(x)


def check(obj) -> None:
    """Check every field of the config dataclass instance `obj` declared with `param`: a field
    with a domain against it (a tuple field: a non-empty tuple, of `nargs` values where nargs is a
    number, each in the domain), a bool field is a bool, None where the default is None. numpy
    scalars count by value. Nested config dataclasses are not descended into: they were checked
    when they were built. Raises ValueError with the one-line `NAME: got VALUE; expected WHAT`."""
    for f in dataclasses.fields(obj):
        if "domain" not in f.metadata:
            continue
        problem = _problem(f, getattr(obj, f.name))
        if problem is not None:
            raise ValueError(f"{f.name}: {problem}")


def validated(cls):
    """Class decorator, above `@dataclasses.dataclass(frozen=True)`: construction (and so
    dataclasses.replace) stores numpy scalars as Python numbers and lists of tuple fields as
    tuples, then runs check(), so a bad value raises ValueError `NAME: got VALUE; expected WHAT`.
    Checks across fields (run.validate) are not run here: a config built in steps may be
    inconsistent in between."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError("fields.validated goes above @dataclasses.dataclass")
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        init(self, *args, **kwargs)
        for f in dataclasses.fields(self):
            if "domain" in f.metadata:
                x = getattr(self, f.name)
                y = _normalised(f, x)
                if y is not x:
                    object.__setattr__(self, f.name, y)  # frozen: as the generated __init__ does
        check(self)

    cls.__init__ = __init__
    return cls
