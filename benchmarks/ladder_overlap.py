"""Issue 37, part 4: could a sweep compile fewer chunk programs, or hide their compilation?

    python benchmarks/ladder_overlap.py [--per-device 3] [--chunk 500] [--repeats 2] [--json]

Two measurements, on the default training configuration (60 s episodes) with `--chunk` episodes
per call, two devices:

1. **A coarser ladder** (fewer batch sizes, more padding). The repacking scheduler trains n runs
   per device in a batch of the ladder's next size (schedule.bucket); a coarser ladder would train
   `--per-device` runs (3, a rung of today's ladder) in the next power of two (4) with the rest
   padded. Measured: whether the real runs' states and outputs are the same bits in both batches
   (the default sweep must stay bit for bit), and the warm seconds of one call of each.
2. **Compiling the next size while the current one trains.** The host dispatches a chunk (it runs
   asynchronously on the devices' threads) and compiles another batch size's chunk program in the
   meantime; against the same chunk and the same compilation one after the other. With both cores
   busy training, an overlap gains only what the devices leave idle.

Prints the figures, then one JSON line with --json. About two minutes (AMD EPYC, 2 cores).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np


def _state(cfg, n_real: int, size: int):
    """A host state of `size` runs, the first n_real real (seeds 0..n_real-1), the rest padding as
    the scheduler pads (frozen: reason BUDGET)."""
    from aerojax import grid, schedule, train

    runs = grid.grid(["baseline"], [1e-4], n_real)
    host = schedule.init_host_state(cfg, runs, 2, pad_to=size)
    pad = np.arange(size) >= n_real
    return host.replace(reason=np.where(pad, train.BUDGET, host.reason).astype(np.int32))


def _call(program, cfg, host, nums):
    from aerojax import schedule

    s = schedule.shard(jax.tree.map(np.copy, host), cfg, 2)
    t0 = time.perf_counter()
    new, outs = program(s, nums)
    jax.block_until_ready(outs)
    return time.perf_counter() - t0, new, outs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--per-device", type=int, default=3, help="real runs per device (default 3)")
    p.add_argument("--chunk", type=int, default=500, help="episodes per call (default 500: a call about as long as a compilation)")
    p.add_argument("--repeats", type=int, default=2, help="timed calls of each, after a warm-up (default 2)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    jax.config.update("jax_num_cpu_devices", 2)
    from aerojax import provenance, run, schedule

    cfg = run.TrainConfig(chunk=args.chunk)
    nums = run.numbers(cfg)
    n = 2 * args.per_device
    coarse = 2 * 2 ** int(np.ceil(np.log2(args.per_device)))
    program, _ = schedule.chunk_program(cfg, 2)
    exact, padded = _state(cfg, n, n), _state(cfg, n, coarse)
    rows = {}
    for name, host in (("exact", exact), ("padded", padded)):
        _call(program, cfg, host, nums)  # compile and warm up (PERF-NOTES: the first calls are slower)
        _call(program, cfg, host, nums)
        times, last = [], None
        for _ in range(args.repeats):
            t, new, outs = _call(program, cfg, host, nums)
            times.append(t)
            last = (jax.tree.map(lambda x: np.asarray(x)[:n], new), np.asarray(outs)[:n])
        rows[name] = {"batch": int(host.reason.shape[0]), "median_s": float(np.median(times)), "result": last}
    same_outputs = bool(np.array_equal(rows["exact"]["result"][1], rows["padded"]["result"][1], equal_nan=True))
    same_state = all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(rows["exact"]["result"][0]),
                                                          jax.tree.leaves(rows["padded"]["result"][0])))
    diff = np.nanmax(np.abs(rows["exact"]["result"][1] - rows["padded"]["result"][1]))

    # 2. overlap: a chunk of the exact batch against the compilation of another size's program
    nums_shaped = jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype), nums)

    def shaped(size):  # a batch size this process has not compiled (two and three more runs per device)
        return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding),
                            schedule.shard(_state(cfg, n, size), cfg, 2))

    other_a, other_b = shaped(n + 4), shaped(n + 6)

    def compile_other(struct):
        t0 = time.perf_counter()
        program.lower(struct, nums_shaped).compile()
        return time.perf_counter() - t0

    t_chunk, _, _ = _call(program, cfg, exact, nums)
    t_compile = compile_other(other_a)
    seq = t_chunk + t_compile
    s = schedule.shard(jax.tree.map(np.copy, exact), cfg, 2)
    t0 = time.perf_counter()
    new, outs = program(s, nums)  # dispatched: runs on the devices' threads
    t_compile_during = compile_other(other_b)
    jax.block_until_ready(outs)
    overlapped = time.perf_counter() - t0
    result = {
        "machine": provenance.cpu_model(), "chunk": args.chunk, "runs": n,
        "ladder": {"batch_exact": rows["exact"]["batch"], "batch_coarse": rows["padded"]["batch"],
                   "exact_s": rows["exact"]["median_s"], "padded_s": rows["padded"]["median_s"],
                   "same_bits": same_outputs and same_state, "largest_output_difference": float(diff)},
        "overlap": {"chunk_s": t_chunk, "compile_s": t_compile, "sequential_s": seq,
                    "overlapped_s": overlapped, "compile_during_chunk_s": t_compile_during},
    }
    lad, ov = result["ladder"], result["overlap"]
    print(f"{result['machine']}, {n} runs on 2 devices, chunks of {args.chunk} episodes of 60 s")
    print(f"ladder: batch {lad['batch_exact']} {lad['exact_s']:.2f} s per call, padded to {lad['batch_coarse']} "
          f"{lad['padded_s']:.2f} s ({lad['padded_s'] / lad['exact_s'] - 1:+.0%}); the real runs' results the same "
          f"bits: {lad['same_bits']} (largest difference of an output {lad['largest_output_difference']:.3g})")
    print(f"overlap: chunk {ov['chunk_s']:.2f} s + compile {ov['compile_s']:.2f} s = {ov['sequential_s']:.2f} s one "
          f"after the other; {ov['overlapped_s']:.2f} s with the compilation during the chunk "
          f"(compile {ov['compile_during_chunk_s']:.2f} s then): saves {ov['sequential_s'] - ov['overlapped_s']:.2f} s")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
