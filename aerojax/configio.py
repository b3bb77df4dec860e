"""Frozen-dataclass configurations to and from JSON-able dictionaries."""

from __future__ import annotations

import dataclasses
import typing


def to_dict(cfg) -> dict:
    """Nested dataclasses -> nested dicts (tuples become lists)."""
    return dataclasses.asdict(cfg)


def from_dict(cls, data: dict):
    """Rebuild `cls` from `to_dict` output; unknown keys raise ValueError, missing keys take defaults."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        v, t = data[f.name], hints[f.name]
        if dataclasses.is_dataclass(t):
            v = from_dict(t, v)
        elif isinstance(v, list):
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)


def jsonable(v):
    """A config value (or nested dataclass) as JSON-able data."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    return list(v) if isinstance(v, tuple) else v
