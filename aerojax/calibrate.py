"""The fastest number of runs per device in one program call on this machine (`--group`),
measured once and cached.

Why: a batch of runs whose weights and activations no longer fit in the cores' caches trains
slower per run (benchmarks/README.md: one program over 240 runs loses 12 % per run-episode), so a
sweep trains an algorithm's runs in calls of at most `group` runs per device (schedule.calls). The
best size is a property of the machine (cache sizes, cores), not of the sweep.

Measurement (`measure`): for every candidate size g of CANDIDATES, the chunk program of
REINFORCE-with-baseline runs (the costlier of the two programs) with g runs per device and a chunk
of CHUNK episodes is compiled, run twice to warm up, then timed three times; the candidate with
the smallest best time per run-episode wins. About a minute, once: `group_size` caches the table
in a JSON file (default ~/.cache/aerojax/group.json, or $AEROJAX_GROUP_CACHE) keyed by the
machine (processor, cores, jax version), the device count and the episode's shapes (network
widths, steps), and reads it back afterwards. Only sweeps large enough for the choice to matter
(more than min(CANDIDATES) runs of one algorithm per device) ask for it; `--group N` overrides it.
Neither the group nor its measurement changes any result beyond the float32 rounding of a
different per-device batch size.
"""

from __future__ import annotations

import json
import os
import pathlib
import time
from typing import Callable

import jax
import numpy as np

from aerojax import atomic, grid, provenance, run, schedule, stopping

CANDIDATES = (8, 12, 16, 24, 32)
"""Per-device batch sizes tried (the bucket ladder's, schedule.LADDER); smaller calls were never
faster here (benchmarks/README.md)."""
CHUNK = 4
"""Episodes per timed call of the measurement."""


def cache_path() -> pathlib.Path:
    """$AEROJAX_GROUP_CACHE, or ~/.cache/aerojax/group.json."""
    env = os.environ.get("AEROJAX_GROUP_CACHE")
    return pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "aerojax" / "group.json"


def machine_key(cfg: run.TrainConfig, devices: int) -> str:
    """What the best group depends on: processor, cores, jax version, devices, episode shapes."""
    return (f"{provenance.cpu_model()} | cores {os.cpu_count()} | jax {jax.__version__} | devices {devices} | "
            f"hidden {'x'.join(map(str, cfg.net.hidden))} | steps {cfg.spec.steps}x{cfg.spec.substeps}")


def needed(runs: list, devices: int) -> bool:
    """Whether the group can matter: some algorithm has more than min(CANDIDATES) runs per device
    (runs: run.Run or their dicts)."""
    per_algo = [sum(r.algo == a for r in run.as_runs(runs)) for a in run.ALGOS]
    return max(per_algo) > devices * min(CANDIDATES)


def measure(cfg: run.TrainConfig, devices: int, candidates=CANDIDATES,
            log: Callable[[str], None] = lambda s: None) -> dict[int, float]:
    """Best seconds per run-episode of the baseline chunk program at each per-device batch size."""
    probe = run.TrainConfig(chunk=CHUNK, eval_every=0, stop_return="discounted", net=cfg.net, spec=cfg.spec,
                              stop=stopping.StopRule(1, 10 ** 6, 0.0, "absolute"))
    out = {}
    for g in candidates:
        runs = grid.grid(["baseline"], [1e-4], g * devices)
        program, _ = schedule.chunk_program(probe, devices, critic=True)
        state = schedule.shard(schedule.init_host_state(probe, runs, devices), probe, devices)
        times = []
        for i in range(5):
            t0 = time.perf_counter()
            state, o = program(state, run.numbers(probe))
            jax.block_until_ready(o)
            if i >= 2:
                times.append(time.perf_counter() - t0)
        out[g] = float(np.min(times)) / (g * devices * CHUNK)
        log(f"group {g:3d} runs per device: {1.0 / out[g]:7.0f} episodes/s")
    return out


def best(table: dict[int, float]) -> int:
    """The candidate with the least time per run-episode."""
    return min(table, key=lambda g: table[g])


def group_size(cfg: run.TrainConfig, devices: int, path: pathlib.Path | None = None,
               measure_fn: Callable[..., dict[int, float]] = measure,
               log: Callable[[str], None] = lambda s: None) -> int:
    """The cached best group for this machine, measured (and written to `path`) when missing. An
    unreadable cache file is measured anew and rewritten."""
    path = cache_path() if path is None else path
    key = machine_key(cfg, devices)
    doc: object = {}
    try:
        doc = json.loads(path.read_text())
        return int(doc[key]["group"])
    except (FileNotFoundError, KeyError):  # never measured (for this machine and shape)
        pass
    except (OSError, ValueError, TypeError) as exc:
        log(f"group cache {path} unreadable ({type(exc).__name__}); measuring again")
        doc = {}
    doc = doc if isinstance(doc, dict) else {}
    log(f"measuring the fastest number of runs per program call on this machine (once; cached in {path})")
    table = measure_fn(cfg, devices, log=log)
    g = best(table)
    doc[key] = {"group": g, "seconds_per_run_episode": {str(k): v for k, v in table.items()},
                "date": time.strftime("%Y-%m-%d")}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_text(path, json.dumps(doc, indent=1))
    except OSError as exc:
        log(f"group cache {path} not written ({exc}); using group {g} for this run")
    return g
