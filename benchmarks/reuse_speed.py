"""Whether an exported chunk program (aerojax/reuse.py) executes as fast as the traced one.

    python benchmarks/reuse_speed.py [--runs 4 30] [--rounds 8] [--chunk 20]

In one process, for each algorithm and each number of runs: the jitted chunk program
(schedule.chunk_program) and the same program exported and called through reuse.Reused are built
on the same batched state, warmed up (three calls each: the first executions of a compiled
program are slower), then called alternately `--rounds` times each (the order swapped every
round, so drift of the machine falls on both). Prints the median call time of each, their ratio,
and whether the two states are still equal bit for bit; one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time

import numpy as np


def measure(runs_list: list[int], rounds: int, chunk: int) -> list[dict]:
    from aerojax import api, grid, run

    api.setup(devices=2, cache_dir="")
    import jax

    from aerojax import reuse, schedule, stopping

    cfg = run.TrainConfig(chunk=chunk, eval_every=0, stop_return="discounted",
                            stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"))
    rows = []
    for runs in runs_list:
        for algo in ("baseline", "reinforce"):
            critic = algo == "baseline"
            host = schedule.init_host_state(cfg, grid.grid([algo], [1e-4], runs), 2)
            jitted = schedule.chunk_program(cfg, 2, critic=critic)[0]
            with tempfile.TemporaryDirectory() as tmp:
                programs = {"traced": jitted,
                            "exported": reuse.Reused(jitted, ("chunk", cfg, critic, 2), pathlib.Path(tmp))}
                mesh = schedule.make_mesh(2)
                states = {k: schedule.place(host, mesh) for k in programs}
                times = {k: [] for k in programs}
                for r in range(3 + rounds):
                    order = list(programs) if r % 2 == 0 else list(programs)[::-1]
                    for k in order:
                        t0 = time.perf_counter()
                        states[k], out = programs[k](states[k], run.numbers(cfg))
                        jax.block_until_ready(out)
                        if r >= 3:
                            times[k].append(time.perf_counter() - t0)
            same = all(np.array_equal(np.asarray(a), np.asarray(b))
                       for a, b in zip(jax.tree.leaves(states["traced"]), jax.tree.leaves(states["exported"])))
            med = {k: float(np.median(v)) for k, v in times.items()}
            row = {"algo": algo, "runs": runs, "chunk": chunk, "traced_call_s": med["traced"],
                   "exported_call_s": med["exported"], "exported_over_traced": med["exported"] / med["traced"],
                   "traced_episodes_per_s": runs * chunk / med["traced"],
                   "exported_episodes_per_s": runs * chunk / med["exported"], "bit_identical": same}
            print(f"  {algo:9s} {runs:3d} runs: traced {row['traced_episodes_per_s']:6.0f} episodes/s, exported "
                  f"{row['exported_episodes_per_s']:6.0f} ({row['exported_over_traced']:.3f}x the call time); "
                  f"bit-identical {same}", flush=True)
            rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, nargs="+", default=[4, 30], help="numbers of runs (default: 4 30)")
    p.add_argument("--rounds", type=int, default=8, help="timed calls of each program (default: 8)")
    p.add_argument("--chunk", type=int, default=20, help="episodes per call (default: 20)")
    a = p.parse_args(argv)
    rows = measure(a.runs, a.rounds, a.chunk)
    print(json.dumps({"reuse_speed": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
