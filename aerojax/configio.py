"""Frozen-dataclass configurations to and from JSON-able dictionaries and files.

A configuration file (`read_file`, the command lines' `--config FILE`) is either
- JSON: a run directory's config.json (its "train" section is used; the directory itself may be
  given), what `--print-config` prints, or the "train" section alone; or
- TOML (a file ending in .toml, what a person writes): the same keys, the nested configurations
  as tables, for example

      episodes = 600
      gamma = 0.99
      algos = ["baseline"]       # the runs (aerojax/cli/runfile.py), ignored by read_file
      lrs = [1e-4, 1e-3]
      [stop]
      window = 200
      [net]
      hidden = [32, 32]

Keys left out take their defaults (TOML has no null: leave `v_max` out for no limit). Beside the
training configuration's fields a file may hold the keys of RUN_KEYS, which describe the runs and
the host (the command lines read them; `read_file` leaves them to them).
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


RUN_KEYS = ("runs", "programs", "algo", "algos", "lr", "lrs", "seeds", "seed", "grid", "sample", "host",
            "devices", "checkpoint_every", "provenance", "jax", "padded", "processes")
"""The keys of a configuration file beside the training configuration: the runs, listed (`runs`,
`programs`, as config.json and programs.json hold them) or as the flags generate them; the host
settings (`host`, and config.json's `devices` and `checkpoint_every`); what a run directory records
of itself (`provenance`, `jax`, `padded`, `processes`)."""


def _bad(given: str, what: str) -> ValueError:
    return ValueError(f"config: got {given!r}; expected {what}")


def read_document(path) -> dict:
    """The table a JSON or TOML configuration file holds (a directory: its config.json);
    ValueError `config: got 'PATH'; expected WHAT` for a missing, unreadable or malformed file."""
    given, p = str(path), pathlib.Path(path)
    if p.is_dir():
        p = p / "config.json"
    try:
        text = p.read_text()
    except OSError as exc:
        raise _bad(given, f"a readable JSON or TOML configuration file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text) if p.suffix == ".toml" else json.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise _bad(given, f"a valid {'TOML' if p.suffix == '.toml' else 'JSON'} file ({exc})") from None
    if not isinstance(data, dict):
        raise _bad(given, "a table of TrainConfig fields (and the keys of the runs and host)")
    return data


def train_section(data: dict) -> dict:
    """The training configuration's fields of a document: its "train" table (config.json, what
    --print-config prints), else the document without RUN_KEYS (a TOML file a person writes)."""
    if isinstance(data.get("train"), dict):
        return data["train"]
    return {k: v for k, v in data.items() if k not in RUN_KEYS}


def from_document(cls, data: dict, given: str):
    """`cls` from a document's training fields; ValueError `config: got 'PATH'; expected WHAT` for
    an unknown key or a value outside its field's domain."""
    try:
        return from_dict(cls, train_section(data))
    except (ValueError, TypeError) as exc:
        raise _bad(given, f"{cls.__name__} fields with valid values ({exc})") from None


def read_file(cls, path):
    """A `cls` configuration from a JSON or TOML file (module docstring); ValueError with one line
    `config: got 'PATH'; expected WHAT` for a missing, unreadable or malformed file, an unknown
    key or a value outside its field's domain."""
    return from_document(cls, read_document(path), str(path))
