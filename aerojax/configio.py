"""Frozen-dataclass configurations to and from JSON-able dictionaries and files.

A configuration file (`read_file`, the command lines' `--config FILE`) is either
- JSON: a run directory's config.json (its "train" section is used; the directory itself may be
  given) or that section alone, as `--print-config` prints it; or
- TOML (a file ending in .toml, what a person writes): the same keys, the nested configurations
  as tables, for example

      episodes = 600
      gamma = 0.99
      [stop]
      window = 200
      [net]
      hidden = [32, 32]

Keys left out take their defaults (TOML has no null: leave `v_max` out for no limit).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import tomllib
import typing


def to_dict(cfg) -> dict:
    """Nested dataclasses -> nested dicts (tuples become lists)."""
    return dataclasses.asdict(cfg)


def from_dict(cls, data: dict):
    """Rebuild `cls` from `to_dict` output (a field `X | None` of a dataclass X from its table or
    null); unknown keys raise ValueError, missing keys take defaults."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(data, dict):
        raise ValueError(f"{cls.__name__}: a table of fields, got {data!r}")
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
        elif isinstance(v, dict) and (dc := _optional_dataclass(t)) is not None:  # X | None, given: an X
            v = from_dict(dc, v)
        elif isinstance(v, list):
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)


def _optional_dataclass(t):
    """X of the hint `X | None` where X is a dataclass (a plantfile.Record), else None."""
    args = [a for a in typing.get_args(t) if a is not type(None)]
    return args[0] if len(args) == 1 and dataclasses.is_dataclass(args[0]) else None


def jsonable(v):
    """A config value (or nested dataclass) as JSON-able data."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    return list(v) if isinstance(v, tuple) else v


def read_file(cls, path):
    """A `cls` configuration from a JSON or TOML file (module docstring); ValueError with one line
    `config: got 'PATH'; expected WHAT` for a missing, unreadable or malformed file, an unknown
    key or a value outside its field's domain."""
    given, p = str(path), pathlib.Path(path)
    if p.is_dir():
        p = p / "config.json"

    def bad(what: str) -> ValueError:
        return ValueError(f"config: got {given!r}; expected {what}")

    try:
        text = p.read_text()
    except OSError as exc:
        raise bad(f"a readable JSON or TOML configuration file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text) if p.suffix == ".toml" else json.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise bad(f"a valid {'TOML' if p.suffix == '.toml' else 'JSON'} file ({exc})") from None
    if isinstance(data, dict) and isinstance(data.get("train"), dict):
        data = data["train"]  # a run directory's config.json
    if not isinstance(data, dict):
        raise bad(f"a table of {cls.__name__} fields")
    try:
        return from_dict(cls, data)
    except (ValueError, TypeError) as exc:
        raise bad(f"{cls.__name__} fields with valid values ({exc})") from None
