"""The flags of every command line, derived from the config dataclasses; one-line errors (the JAX
set-up is aerojax.api.setup).

One source for every default: a flag's default, help text and valid domain are those of its
config field (aerojax.fields.param). Nested fields are flattened by their own name
(`stop.window` is `--window`). Every bad value ends the program before any compilation with exit
status 2 and one line on stderr: `error: --FLAG: got VALUE; expected WHAT`.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import pathlib
import re
import sys
import uuid


import aerojax
from aerojax import distributed, evaluate, fields, run, sweep


class UsageError(Exception):
    """A bad flag or config value: `field`, the offending `value` and what is `allowed`."""

    def __init__(self, field: str, value, allowed: str):
        super().__init__(f"{field}: got {value!r}; expected {allowed}")
        self.field, self.value, self.allowed = field, value, allowed


def die(err: UsageError | str | OSError, status: int = 2) -> None:
    """Print one line to stderr and exit with `status` (2: a usage error; 1: the machine failed, a
    full disk)."""
    print(f"error: {err}", file=sys.stderr)
    raise SystemExit(status)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (status 2) instead of usage dumps, and `--version` (the
    aerojax version, as `pip show aerojax` and a policy file's "aerojax" say it)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument("--version", action="version", version=f"aerojax {aerojax.__version__}")

    def error(self, message: str) -> None:  # noqa: D102
        # a flag with another name (train's --lr is also --lrs) as its first: argparse writes both
        message = re.sub(r"^(--[\w-]+)(?:/--[\w-]+)+:", r"\1:", message.removeprefix("argument "))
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


_DEFAULT_NOTE = re.compile(r"\s*\((?=default|paper:)(?:default:?\s*(?P<d>(?:[^;()]|\([^()]*\))*))?"
                           r"(?:;\s*)?(?:paper:\s*(?P<p>[^()]*))?\)$")


def value_text(v) -> str:
    """A default as a flag is written: 64 64 64, 3, 0.999, none."""
    if v is None:
        return "none"
    if isinstance(v, (tuple, list)):
        return " ".join(value_text(x) for x in v)
    return f"{v:g}" if isinstance(v, float) else str(v)


def with_default(help: str, default=None, show: bool = True) -> str:
    """A help text with its default written one way, at the end: `(default: X; paper: Y)` where
    the paper's value differs, `(default: X, as the paper)` where it is the paper's, `(default: X)`
    where the paper is silent. The text may end with `(default TEXT)`, `(paper: Y)` or `(default
    TEXT; paper: Y)` (TEXT replaces the value where the default needs words); `show`: write the
    value when the text gives none (not for on/off switches)."""
    m = _DEFAULT_NOTE.search(help)
    base, d, paper = (help[:m.start()], m.group("d"), m.group("p")) if m else (help, None, None)
    d = d.strip() if d else (value_text(default) if show else None)
    if d is None:
        return base
    if paper is None:
        return f"{base} (default: {d})"
    paper = paper.strip()
    if paper == d or paper.startswith(d + ","):
        return f"{base} (default: {paper}, as the paper)"
    return f"{base} (default: {d}; paper: {paper})"


GROUPS = {
    "training": "the runs and how long they train",
    "algorithm": "the learning rule and the reward",
    "network": "actor and critic",
    "stopping": "Wasserstein early stopping",
    "episode": "the simulated episode, plant, controller and sensors",
    "sac": "soft actor-critic (--algo sac; aerojax/learners/sac.py)",
    "evaluation": "the periodic deterministic evaluation",
    "output": "files, checkpoints, progress",
    "multi-process": "devices, program packing, several processes",
}
"""The help's sections, in order (train and sweep)."""

_GROUP_OF = {"episodes": "training", "chunk": "multi-process", "gamma": "algorithm", "gae_beta": "algorithm",
             "max_grad_norm": "algorithm", "reward_rate": "algorithm", "reward_time_unit": "algorithm",
             "reward_eta_unit": "algorithm", "param_spread": "episode",
             "stop_return": "stopping", "eval_every": "evaluation", "eval_runs": "evaluation",
             "steady_after": "evaluation", "checkpoint_every": "output", "progress": "output",
             "tensorboard": "output"}


def group_of(path: str, cls) -> str:
    """The help section of a config field: by its nested config (stop., net., spec., sensor., sac.), by
    name, else the episode's (TrainConfig) or the several processes' (host and process config)."""
    head = path.split(".", 1)[0]
    nested = {"stop": "stopping", "net": "network", "spec": "episode", "sensor": "episode", "sac": "sac"}
    if head in nested and "." in path:
        return nested[head]
    return _GROUP_OF.get(path, "episode" if cls is run.TrainConfig else "multi-process")


def grouped(p: argparse.ArgumentParser, groups: dict[str, str] = GROUPS) -> argparse.ArgumentParser:
    """Give parser `p` its help sections (argument groups, in the order of `groups`), `p.sections`."""
    p.sections = {name: p.add_argument_group(name, text) for name, text in groups.items()}
    return p


def _flag(path: str, f: dataclasses.Field) -> str:
    return f.metadata.get("flag") or "--" + path.rsplit(".", 1)[-1].replace("_", "-")


def add_config_flags(p: argparse.ArgumentParser, cls, dest: str) -> None:
    """One flag per documented field of config class `cls` (fields.documented), stored as
    `dest`__path; defaults, help texts and domains come from the fields, the default written one
    way (with_default). A parser with sections (`grouped`) gets each flag in its section
    (group_of)."""
    for path, f in fields.documented(cls):
        name, meta, default = _flag(path, f), f.metadata, f.default
        key = f"{dest}__{path.replace('.', '__')}"
        sections = getattr(p, "sections", None)
        g = sections[group_of(path, cls)] if sections else p
        if isinstance(default, bool):
            text = with_default(meta["help"], show=False)
            if default:
                g.add_argument("--no-" + name[2:], dest=key, action="store_false", default=True,
                               help=f"do not {text[0].lower()}{text[1:]}")
            else:
                g.add_argument(name, dest=key, action="store_true", default=False, help=text)
            continue
        kw = {"nargs": meta["nargs"]} if "nargs" in meta else {}
        dom = meta.get("domain")
        kind = type(default[0] if isinstance(default, tuple) else default) if default is not None else str
        kw["metavar"] = meta.get("metavar") or (
            "{" + ",".join(dom.choices) + "}" if dom is not None and dom.choices
            else {int: "N", float: "X"}.get(dom.kind if dom is not None else kind, name[2:].replace("-", "_").upper()))
        g.add_argument(name, dest=key, type=value_type(dom, kind), default=default,
                       help=with_default(meta["help"], default, show=default is not None), **kw)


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


def explicit_dests(p: argparse.ArgumentParser, argv: list[str] | None) -> set[str]:
    """The dests of the flags given explicitly on the command line (parsed again with every default
    replaced by a sentinel)."""
    sentinel = object()
    q = copy.deepcopy(p)
    for action in q._actions:
        action.default = sentinel
    ns = q.parse_args(argv)
    return {k for k, v in vars(ns).items() if v is not sentinel}


def _flags() -> dict[str, str]:
    return {path.rsplit(".", 1)[-1]: _flag(path, f) for cls in (run.TrainConfig, sweep.HostConfig,
                                                                distributed.ProcessConfig, evaluate.EvalConfig)
            for path, f in fields.documented(cls)}


def flag_error(err: Exception, names_in_text: bool = False) -> str:
    """A library's one-line `NAME: got VALUE; expected WHAT` with NAME as its flag (`eval_every`
    -> `--eval-every`); names_in_text: the field names in WHAT too (the checks across fields)."""
    name, sep, rest = str(err).partition(": got ")
    if not sep or not re.fullmatch(r"[a-z_]+", name):
        return str(err)
    flags = _flags()
    if names_in_text:
        got, sep2, what = rest.partition("; expected ")
        what = re.sub(r"\b[a-z]+(?:_[a-z]+)+\b|\b[a-z]+(?= \()", lambda m: flags.get(m.group(0), m.group(0)), what)
        rest = got + sep2 + what
    return f"{flags.get(name, '--' + name.replace('_', '-'))}: got {rest}"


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
