"""Steady-state training throughput of aerojax's real training chunk.

One point (`--runs R --devices D --json`): builds exactly the program `sweep.run` uses
(`sweep.chunk_program`: rollout + losses + update + optimiser + early stopping for every run,
vmapped, sharded over D CPU devices), times compilation and the first call separately, warms up,
then takes the median (with min and max) of at least 5 calls; prints one JSON line last with
episodes_per_s, runs, devices, compile_s, first_call_s, peak_rss_mb.

No flags: the whole grid, runs in {1, 2, 6, 30, 60, 120} x devices in {1, 2}, each point in a
fresh process, plus the plain NumPy baseline (benchmarks/baseline_numpy.py) in the same run, and
a second cold start of the 30-run point to check the persistent compilation cache; writes
benchmarks/results/throughput.json and benchmarks/results/scaling.png.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
GRID_RUNS = (1, 2, 6, 30, 60, 120)
GRID_DEVICES = (1, 2)


def point(runs: int, devices: int, chunk: int, calls: int, cache_dir: str) -> dict:
    """Measure one (runs, devices) point in this process."""
    from aerojax import cli

    cli.setup_jax(devices=max(devices, 2), cache_dir=cache_dir)
    import jax
    import numpy as np

    from aerojax import sweep, train

    cfg = train.TrainConfig(chunk=chunk)
    grid = sweep.grid(["baseline", "reinforce"], [1e-4], (runs + 1) // 2)[:runs]
    if runs == 1:
        grid = sweep.grid(["baseline"], [1e-4], 1)
    program, _ = sweep.chunk_program(cfg, devices)
    state, padded = sweep.init_states(cfg, grid, devices)
    t0 = time.perf_counter()
    compiled = program.lower(state).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, out = compiled(state)
    jax.block_until_ready(out)
    first_call_s = time.perf_counter() - t0
    for _ in range(2):  # warm-up: the first executions of a compiled program are slower
        state, out = compiled(state)
    jax.block_until_ready(out)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        state, out = compiled(state)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    assert bool(np.all(np.asarray(state.reason)[:runs] == train.RUNNING)), "a run stopped during the benchmark"
    eps = runs * chunk
    med = float(np.median(times))
    del compiled
    return {
        "runs": runs, "devices": devices, "chunk": chunk, "padded_runs": padded,
        "episodes_per_s": eps / med, "episodes_per_s_min": eps / max(times), "episodes_per_s_max": eps / min(times),
        "call_s_median": med, "calls": calls, "compile_s": compile_s, "first_call_s": first_call_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "jax": jax.__version__,
    }


def _subprocess(args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(HERE.parent))
    res = subprocess.run([sys.executable, str(HERE / "throughput.py"), *args], capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise RuntimeError(f"benchmark point {args} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def grid(chunk: int, calls: int, baseline_episodes: int, out: pathlib.Path) -> dict:
    """The whole grid, each point in a fresh process; the NumPy baseline; the cache check."""
    sys.path.insert(0, str(HERE))
    import baseline_numpy

    points = []
    with tempfile.TemporaryDirectory() as cold_cache:
        for d in GRID_DEVICES:
            for r in GRID_RUNS:
                p = _subprocess(["--runs", str(r), "--devices", str(d), "--chunk", str(chunk), "--calls", str(calls),
                                 "--cache-dir", ""])
                print(f"runs {r:4d} devices {d}: {p['episodes_per_s']:7.0f} episodes/s "
                      f"(min {p['episodes_per_s_min']:.0f}, max {p['episodes_per_s_max']:.0f}), compile {p['compile_s']:.1f} s, "
                      f"first call {p['first_call_s']:.1f} s, peak RSS {p['peak_rss_mb']:.0f} MB", flush=True)
                points.append(p)
        cache = [_subprocess(["--runs", "30", "--devices", "2", "--chunk", str(chunk), "--calls", "5",
                              "--cache-dir", cold_cache]) for _ in range(2)]
        cache_files = sum(1 for _ in pathlib.Path(cold_cache).rglob("*") if _.is_file())
    print(f"compilation cache: cold start compile {cache[0]['compile_s']:.1f} s, warm start {cache[1]['compile_s']:.1f} s "
          f"({cache_files} cache files)", flush=True)
    base = baseline_numpy.run(baseline_episodes)
    best30 = next(p for p in points if p["runs"] == 30 and p["devices"] == 2)
    print(f"plain NumPy baseline: {base['episodes_per_s']:.1f} episodes/s; 30 runs on 2 devices: "
          f"{best30['episodes_per_s']:.0f} episodes/s = {best30['episodes_per_s'] / base['episodes_per_s']:.0f}x", flush=True)
    doc = {"date": time.strftime("%Y-%m-%d"), "machine": _machine(), "points": points,
           "compilation_cache": {"cold_compile_s": cache[0]["compile_s"], "warm_compile_s": cache[1]["compile_s"],
                                 "cold_first_call_s": cache[0]["first_call_s"], "warm_first_call_s": cache[1]["first_call_s"],
                                 "files": cache_files},
           "numpy_baseline": base, "speedup_30_runs_2_devices": best30["episodes_per_s"] / base["episodes_per_s"]}
    out.mkdir(parents=True, exist_ok=True)
    (out / "throughput.json").write_text(json.dumps(doc, indent=2))
    _plot(points, out / "scaling.png")
    return doc


def _machine() -> str:
    try:
        model = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except (OSError, StopIteration):
        model = "unknown CPU"
    return f"{model}, {os.cpu_count()} cores"


def _plot(points, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for d in GRID_DEVICES:
        ps = [p for p in points if p["devices"] == d]
        ax.plot([p["runs"] for p in ps], [p["episodes_per_s"] for p in ps], "o-", label=f"{d} CPU device(s)")
    ax.axhline(1800, color="0.5", ls="--", lw=1, label="compute roof (about 1,800)")
    ax.set_xscale("log")
    ax.set_xlabel("runs in parallel")
    ax.set_ylabel("episodes/s (all runs)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, help="measure one point: runs in parallel")
    p.add_argument("--devices", type=int, default=2, help="CPU devices for that point (default 2)")
    p.add_argument("--chunk", type=int, default=20, help="episodes per jitted call (default 20)")
    p.add_argument("--calls", type=int, default=5, help="timed calls after warm-up (default 5)")
    p.add_argument("--cache-dir", default="", help="persistent compilation cache ('' = off, the default)")
    p.add_argument("--json", action="store_true", help="print the point as one JSON line (last line)")
    p.add_argument("--baseline-episodes", type=int, default=20, help="episodes of the NumPy baseline (grid)")
    p.add_argument("--out", default=str(HERE / "results"), help="grid output directory")
    args = p.parse_args(argv)
    if args.runs is None:
        grid(args.chunk, args.calls, args.baseline_episodes, pathlib.Path(args.out))
        return 0
    res = point(args.runs, args.devices, args.chunk, args.calls, args.cache_dir)
    if not args.json:
        print(f"{res['episodes_per_s']:.0f} episodes/s ({res['runs']} runs, {res['devices']} devices)")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
