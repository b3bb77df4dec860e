"""Throughput against sweep size with the repacking scheduler (issue 11, target 2).

`python benchmarks/groups.py [--runs 30 120 240] [--groups 8 16] [--plain]` measures, in one
process and one sitting, the steady-state episodes/s of one chunk of the whole sweep: with
`schedule.Packed` (each algorithm's runs in calls of at most `group` runs per device) for every group
size, and with `--plain` also the old single program over all runs. Half the runs are
REINFORCE-with-baseline, half REINFORCE; chunk 20 episodes; compile and two warm-up calls, then
the median of 3 timed calls. Peak RSS of the process at the end. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, nargs="+", default=[30, 120, 240])
    p.add_argument("--groups", type=int, nargs="+", default=[8, 16])
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--chunk", type=int, default=20)
    p.add_argument("--plain", action="store_true")
    args = p.parse_args(argv)
    os.environ.setdefault("JAX_NUM_CPU_DEVICES", str(args.devices))
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    import jax

    from aerojax import grid, run, schedule, stopping

    # a rule that never fires in the benchmark, with a short window (its sort is per episode)
    cfg = run.TrainConfig(chunk=args.chunk, eval_every=0, stop_return="discounted",
                            stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"))

    def timed(step, state, n_runs):
        for _ in range(3):  # compile + warm-up
            state, out = step(state)
            jax.block_until_ready(out)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            state, out = step(state)
            jax.block_until_ready(out)
            times.append(time.perf_counter() - t0)
        return n_runs * args.chunk / float(np.median(times))

    points = []
    for r in args.runs:
        half = r // 2
        runs = grid.grid(["baseline"], [1e-4], half) + grid.grid(["reinforce"], [1e-4], r - half, seed0=half)
        for g in args.groups:
            eps = timed(schedule.Packed(cfg, runs, args.devices, g).chunk, schedule.init_host_state(cfg, runs, args.devices), r)
            points.append({"runs": r, "group": g, "scheduler": "packed", "episodes_per_s": eps})
            print(f"runs {r:4d} packed group {g:3d}: {eps:7.0f} episodes/s", file=sys.stderr, flush=True)
        if args.plain:
            program, _ = schedule.chunk_program(cfg, args.devices)
            eps = timed(lambda st: program(st, run.numbers(cfg)), schedule.shard(schedule.init_host_state(cfg, runs, args.devices), cfg, args.devices), r)
            points.append({"runs": r, "group": None, "scheduler": "plain", "episodes_per_s": eps})
            print(f"runs {r:4d} plain          : {eps:7.0f} episodes/s", file=sys.stderr, flush=True)
    print(json.dumps({"devices": args.devices, "chunk": args.chunk, "points": points,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
