"""What repacking saves (issue 11, targets 3 and 4): wall time of whole sweeps, same sitting.

`python benchmarks/repack.py [--runs 30 --episodes 1000 --repeats 2]` times, in one process, the
same sweep (half REINFORCE-with-baseline, half REINFORCE, chunk 100, no periodic evaluation) four
ways, alternating the order over repeats:
- plain: one program over all runs every chunk (`HostConfig(repack=False)`, the old scheduler);
- packed: one program per algorithm, REINFORCE without the critic (`schedule.Packed`), no stops;
- plain, half stopped: half of the runs (every other run of each algorithm) stop after a quarter
  of the budget; the plain program still computes them;
- packed, half stopped: the same stops; stopped runs leave the batch.
The stops are imposed on the host state between chunks (the rule's own stops happen in the same
place), so every variant trains the same runs for the same episodes. Compilation is excluded: each
program is compiled and run once before the timed sweeps. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=30)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args(argv)
    os.environ.setdefault("JAX_NUM_CPU_DEVICES", str(args.devices))
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    import jax

    from aerojax import grid, run, schedule, stopping, sweep, train

    chunk = 100
    cfg = run.TrainConfig(episodes=args.episodes, chunk=chunk, eval_every=0, stop_return="discounted",
                            stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"))  # never fires; short window
    half = args.runs // 2
    runs = grid.grid(["baseline"], [1e-4], half) + grid.grid(["reinforce"], [1e-4], args.runs - half, seed0=half)
    n_chunks = args.episodes // chunk
    stopped = np.arange(args.runs) % 2 == 0  # every other run of each algorithm

    def sweep_time(packed: bool, stop_half: bool) -> float:
        state = schedule.init_host_state(cfg, runs, args.devices)
        if packed:
            sched = schedule.Packed(cfg, runs, args.devices, sweep.DEFAULT_GROUP)
            step = sched.chunk
        else:
            program, _ = schedule.chunk_program(cfg, args.devices)
            state = schedule.shard(state, cfg, args.devices)
            step = lambda st: program(st, run.numbers(cfg))  # noqa: E731
        t0 = time.perf_counter()
        for c in range(n_chunks):
            if stop_half and c == n_chunks // 4:
                st = jax.tree.map(np.asarray, state)
                reason = np.array(st.reason)
                reason[: args.runs][stopped] = train.EARLY_STOP
                state = st.replace(reason=reason)
                if not packed:
                    state = schedule.shard(state, cfg, args.devices)
            state, outs = step(state)
            jax.block_until_ready(outs)
        return time.perf_counter() - t0

    variants = [("plain", False, False), ("packed", True, False), ("plain_half_stopped", False, True),
                ("packed_half_stopped", True, True)]
    for _, packed, stop_half in variants:  # compile every program (all bucket sizes) once
        sweep_time(packed, stop_half)
    times = {name: [] for name, _, _ in variants}
    for k in range(args.repeats):
        order = variants if k % 2 == 0 else variants[::-1]
        for name, packed, stop_half in order:
            times[name].append(sweep_time(packed, stop_half))
            print(f"{name:22s} {times[name][-1]:6.1f} s", file=sys.stderr, flush=True)
    med = {k: float(np.median(v)) for k, v in times.items()}
    doc = {"runs": args.runs, "episodes": args.episodes, "devices": args.devices, "seconds": times, "median_s": med,
           "episodes_per_s": {"plain": args.runs * args.episodes / med["plain"],
                              "packed": args.runs * args.episodes / med["packed"]},
           "half_stopped_over_full": med["packed_half_stopped"] / med["packed"],
           "half_stopped_over_plain_full": med["packed_half_stopped"] / med["plain"],
           "plain_half_stopped_over_full": med["plain_half_stopped"] / med["plain"]}
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
