"""Steady-state training throughput of what `make sweep` runs, at every sweep size.

One point (`--runs R --devices D [--plain] --json`): half REINFORCE-with-baseline, half REINFORCE
runs (one run: baseline), trained by the sweep's own scheduler, `schedule.Packed` (each algorithm's
runs in its own program, REINFORCE without the critic, in calls of at most `--group` runs per
device; the same code path as `sweep.run`), or with `--plain` by the old single program over all
runs (`schedule.chunk_program`, the critic computed for every run). The first call (compilation
included) is timed separately, two more warm up, then the median (with min and max) of `--calls`
calls of a `--chunk`-episode chunk; prints one JSON line last with episodes_per_s, compile_s
(the first call), peak_rss_mb. The early-stopping rule never fires (a 10-episode window that
needs 10^6 episodes of patience) and there is no periodic evaluation: only training is timed.

`benchmarks/run_all.py` (make bench) runs the grid, each point in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import time

HERE = pathlib.Path(__file__).resolve().parent


MIXED = {"gamma": [0.99, 0.995, 0.999], "gae_beta": [0.9, 0.95, 0.98], "max_grad_norm": [0.25, 0.5]}
"""--mixed: the settings (full factorial, 18) the runs cycle through, so that every run's gamma,
beta and clip norm are traced values (issue 14)."""
MIXED_ALL = {"lam": [2.5, 3.0], "reward_time_unit": [1.0, 2.0], "delta": [0.01, 0.02], "ref_spread": [0.2, 0.1],
             "mean_bound": [10.0, 8.0], "mean_slope": [1.0, 2.0], "log_std_init": [0.0, -0.5],
             "value_scale": [100.0, 50.0], "actor_out_gain": [0.01, 0.02], "alpha_limit": [3.14159, 3.0],
             "steady_after": [10.0, 20.0]}
"""--mixed all: besides MIXED, run i takes value i % 2 of each of these, so every name of
run.HYPER is a traced value."""


def point(runs: int, devices: int, chunk: int, calls: int, group: int, plain: bool, mixed: str | None = None) -> dict:
    """Measure one (runs, devices) point in this process."""
    from aerojax import api, run, schedule
    from aerojax import grid as grid_mod

    api.setup(devices=max(devices, 2), cache_dir="")
    import jax
    import numpy as np

    from aerojax import stopping, train

    cfg = run.TrainConfig(chunk=chunk, eval_every=0, stop_return="discounted",
                            stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"))
    half = max(1, runs // 2) if runs > 1 else 1
    grid = grid_mod.grid(["baseline"], [1e-4], half) + grid_mod.grid(["reinforce"], [1e-4], runs - half, seed0=half)
    if mixed:
        settings = grid_mod.factorial(MIXED)
        grid = [{**r, **settings[i % len(settings)]} for i, r in enumerate(grid)]
        if mixed == "all":
            grid = [{**r, **{k: v[i % len(v)] for k, v in MIXED_ALL.items()}} for i, r in enumerate(grid)]
    state = schedule.init_host_state(cfg, grid, devices)
    if plain:
        program, _ = schedule.chunk_program(cfg, devices)
        step = lambda st: program(st, run.numbers(cfg))  # noqa: E731
        state = schedule.shard(state, cfg, devices)
    else:
        step = schedule.Packed(cfg, grid, devices, group).chunk
    t0 = time.perf_counter()
    state, out = step(state)
    jax.block_until_ready(out)
    first_call_s = time.perf_counter() - t0
    for _ in range(2):  # warm-up: the first executions of a compiled program are slower
        state, out = step(state)
        jax.block_until_ready(out)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        state, out = step(state)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    assert bool(np.all(np.asarray(state.reason)[:runs] == train.RUNNING)), "a run stopped during the benchmark"
    eps = runs * chunk
    med = float(np.median(times))
    return {
        "runs": runs, "devices": devices, "chunk": chunk, "scheduler": "plain" if plain else "packed", "mixed": mixed,
        "group": None if plain else group,
        "episodes_per_s": eps / med, "episodes_per_s_min": eps / max(times), "episodes_per_s_max": eps / min(times),
        "call_s_median": med, "calls": calls, "compile_s": first_call_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "jax": jax.__version__,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, required=True, help="runs in parallel")
    p.add_argument("--devices", type=int, default=2, help="CPU devices (default 2)")
    p.add_argument("--chunk", type=int, default=20, help="episodes per call (default 20)")
    p.add_argument("--calls", type=int, default=5, help="timed calls after warm-up (default 5)")
    p.add_argument("--group", type=int, default=16, help="most runs per device in one program call (default 16)")
    p.add_argument("--plain", action="store_true", help="the old single program over all runs")
    p.add_argument("--mixed", nargs="?", const="grid", choices=("grid", "all"), default=None,
                   help="every run with its own gamma, beta and clip norm (a hyperparameter grid in one program, "
                        "issue 14); --mixed all: every name of run.HYPER traced")
    p.add_argument("--json", action="store_true", help="print the point as one JSON line (last line)")
    args = p.parse_args(argv)
    res = point(args.runs, args.devices, args.chunk, args.calls, args.group, args.plain, args.mixed)
    if not args.json:
        print(f"{res['episodes_per_s']:.0f} episodes/s ({res['runs']} runs, {res['devices']} devices, {res['scheduler']}"
              f"{', mixed ' + res['mixed'] if res['mixed'] else ''})")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
