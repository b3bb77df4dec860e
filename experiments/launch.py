"""The one launcher of the experiments: a study's trainings, described as data (`Training`), each
trained through aerojax.api in this process into experiments/runs/NAME.

    trainings = [Training("full", preset="paper", fields={"stop.patience": 20000, "eval_every": 100})]
    wall_s = train_all(trainings, paths.RUNS, reuse=True)     # {name: seconds the training took}

A training is a name (its directory under the runs directory and its key in the report's timing
table), a preset (run.PRESETS) or none, the TrainConfig fields it sets by dotted path, and its
runs: every algorithm x learning rate x setting of the grid (run.HYPER names, one program) x seed.
With `reuse`, a training whose directory is complete (finished, with its wall_s.txt) and was
trained with exactly the configuration and runs asked for is not trained again; its time is the
one wall_s.txt recorded when it ran. Two trainings with the same configuration and runs are
trained once: the second name is a symbolic link to the first's directory.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time
from typing import Callable, Mapping

import jax

from aerojax import api, fields

PAPER_LRS = (1e-3, 1e-4, 1e-5)
"""The paper's learning rates kappa (section 4)."""


@dataclasses.dataclass(frozen=True)
class Training:
    """One training of a study: `name` (its directory under the runs directory), `preset` (a
    named TrainConfig, run.PRESETS, or None for the defaults), `fields` (TrainConfig fields by
    dotted path, e.g. {"stop.patience": 20000}), and its runs: `algos` x `lrs` (initial learning
    rates kappa) x the settings of `grid` (run.HYPER name -> values, full factorial, in one
    program) x `seeds` seeds (seed0, seed0 + 1, ...; seed0 0 unless a study needs fresh seeds)."""

    name: str
    preset: str | None = None
    fields: Mapping[str, object] = dataclasses.field(default_factory=dict)
    algos: tuple[str, ...] = ("baseline", "reinforce")
    lrs: tuple[float, ...] = PAPER_LRS
    seeds: int = 5
    grid: Mapping[str, tuple] | None = None
    seed0: int = 0


def config(t: Training) -> api.TrainConfig:
    """The TrainConfig of training t: its preset, then its fields."""
    return api.config(t.preset, **{path.replace(".", "__"): v for path, v in t.fields.items()})


def runs(t: Training) -> list[api.Run]:
    """The runs of training t (algorithm-major, then lr, then grid setting, then seed)."""
    return api.runs(t.algos, t.lrs, t.seeds, grid=None if t.grid is None else {k: list(v) for k, v in t.grid.items()},
                    seed0=t.seed0)


def describe(t: Training) -> dict:
    """Training t as JSON-able data (for a results file: what was trained)."""
    return dataclasses.asdict(t)


def parse_fields(items: list[str]) -> tuple[dict, dict]:
    """PATH=VALUE items as (TrainConfig fields by dotted path, HostConfig fields by name, for items
    written host.NAME=VALUE). VALUE is JSON (20, 0.5, true, "deg") or else the text itself; an
    integer for a float field becomes a float. ValueError `set: got 'ITEM'; expected ...` for an
    item that names no field."""
    known = {"train": dict(fields.documented(api.TrainConfig)), "host": dict(fields.documented(api.HostConfig))}
    out = {"train": {}, "host": {}}
    for item in items:
        path, sep, text = item.partition("=")
        which, key = ("host", path.removeprefix("host.")) if path.startswith("host.") else ("train", path)
        if not sep or key not in known[which]:
            raise ValueError(f"set: got {item!r}; expected PATH=VALUE with PATH a field of TrainConfig (a dotted "
                             "path) or host.NAME with NAME a field of HostConfig")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        f = known[which][key]
        domain = f.metadata.get("domain")
        if (isinstance(f.default, float) or (domain is not None and domain.kind is float)) \
                and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out[which][key] = value
    return out["train"], out["host"]


def complete(out: pathlib.Path, cfg: api.TrainConfig, runs_: list[api.Run]) -> bool:
    """`out` holds a finished training (with its wall_s.txt) of exactly `cfg` and `runs_`."""
    try:
        d = api.read(out)
    except ValueError:  # no readable config.json
        return False
    return d.finished and (out / "wall_s.txt").is_file() and d.cfg == cfg and d.runs == [r.to_dict() for r in runs_]


def _print(line: str) -> None:
    print(f"[launch] {line}", flush=True)


def train(t: Training, out: pathlib.Path, reuse: bool = False, host: api.HostConfig | None = None,
          log: Callable[[str], None] = _print) -> float:
    """Train t into `out` (a run there is replaced), or, with `reuse`, keep it when complete with
    the same configuration; the training's wall time (s), also written to out/wall_s.txt.
    host: how the host loop runs (default api.HostConfig(); its devices default to this
    process's JAX devices, at most one per run)."""
    cfg, runs_ = config(t), runs(t)
    wall = out / "wall_s.txt"
    if reuse and complete(out, cfg, runs_):
        log(f"reusing {out} (trained in {float(wall.read_text()):.0f} s)")
        return float(wall.read_text())
    host = host or api.HostConfig()
    if host.devices is None:
        host = dataclasses.replace(host, devices=min(len(jax.devices()), len(runs_)))
    if out.is_symlink():  # it was the same training as another one; no longer
        out.unlink()
    log(f"training {t.name}: {len(runs_)} runs -> {out}")
    t0 = time.perf_counter()
    api.train(cfg, runs_, out, overwrite=True, host=host, label=t.name)
    elapsed = time.perf_counter() - t0
    wall.write_text(f"{elapsed:.1f}\n")
    return elapsed


def _link(out: pathlib.Path, target: pathlib.Path, name: str, same: str) -> None:
    """out as a symbolic link to target's directory (training `name` is the same as `same`)."""
    if out.is_symlink():
        if out.resolve() == target.resolve():
            return
        out.unlink()
    elif out.exists():
        raise ValueError(f"{name}: got the directory {out}; expected none: the training is the same as {same}'s "
                         "and is linked to it (remove the directory)")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.symlink_to(os.path.relpath(target, out.parent), target_is_directory=True)


def train_all(trainings: list[Training], runs_dir: pathlib.Path, reuse: bool = False,
              host: api.HostConfig | None = None, log: Callable[[str], None] = _print) -> dict[str, float]:
    """Train every training into runs_dir/NAME (train), in order, each distinct (configuration,
    runs) once: a training identical to an earlier one is linked to it (and has no time of its
    own). Every configuration is built before the first training starts (a bad field raises
    ValueError at once). Returns {name: wall time (s)} of the trainings trained or reused."""
    names = [t.name for t in trainings]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"name: got {', '.join(dup)} more than once; expected one training per directory")
    described = [(t, config(t), [r.to_dict() for r in runs(t)]) for t in trainings]
    wall, first = {}, []
    for t, cfg, rs in described:
        same = next((u for u, c, r in first if c == cfg and r == rs), None)
        if same is not None:
            _link(runs_dir / t.name, runs_dir / same.name, t.name, same.name)
            log(f"{t.name} is the same training as {same.name}: linked to {runs_dir / same.name}")
            continue
        wall[t.name] = train(t, runs_dir / t.name, reuse, host, log)
        first.append((t, cfg, rs))
    return wall
