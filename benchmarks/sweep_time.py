"""Where the time of `python -m aerojax.sweep` goes, cold and warm, and the sweep's efficiency.

    python benchmarks/sweep_time.py [sweep flags...]

In one sitting, each part in a fresh process: (1) the steady 30-run throughput of the sweep's own
scheduler (benchmarks/throughput.py --runs 30 --devices 2), the reference; (2) the default sweep
(`python -m aerojax.sweep`, or the sweep flags given) with an empty persistent compilation cache
(cold); (3) the same sweep again with the cache the cold run filled (warm). Each sweep runs in a
child process of this script (`--child`) that times, around the real code path (nothing is
changed in what it trains): every XLA compilation and cache load (jax.monitoring events), each
chunk call of the repacking scheduler (schedule.Packed.chunk, compilation excluded), each
periodic evaluation, FL alone's evaluation, the initial state, and the host work between them
(the rest of the wall time: progress, history, checkpoints, run-directory files); and, per chunk,
the runs still training, the batch sizes called and the padding.

Sweep efficiency = episodes the runs trained / (wall time x the 30-run steady throughput of (1)).
Then (4) the README's first experiment (`python -m aerojax.train --lr 1e-4 --episodes 600 --chunk 50
--eval-every 50`) with an empty and with a filled compilation cache, against its 600 episodes at
the steady one-run throughput (throughput.py --runs 1). Prints the breakdown, then one JSON line
last. About 10 minutes.
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent

COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration", "/jax/compilation_cache/cache_retrieval_time_sec")
"""jax.monitoring duration events counted as compilation time (tracing, lowering, XLA compilation,
and the load of a persistent cache hit, which replaces XLA's compilation)."""


def child(sweep_args: list[str]) -> dict:
    """Run the sweep in this process with timers around its parts; the breakdown as a dict."""
    from aerojax import cli

    api.setup()
    import jax
    import numpy as np

    from aerojax import schedule, train
    from aerojax import sweep as sweep_mod

    compile_s = collections.Counter()
    n_compiles = [0]

    def listener(event, duration, **kw):
        if event in COMPILE_EVENTS:
            compile_s[event] += duration
            n_compiles[0] += event == "/jax/core/compile/backend_compile_duration"

    jax.monitoring.register_event_duration_secs_listener(listener)
    programs = collections.defaultdict(lambda: collections.Counter())

    class Compiles(logging.Handler):
        """jax_log_compiles' lines: seconds per program name and phase."""

        def emit(self, record):
            m = re.match(r"Finished (tracing|XLA compilation of) (\S+) .*?in ([0-9.e-]+) sec", record.getMessage())
            if m:
                phase = "trace" if m.group(1) == "tracing" else "xla"
                programs[m.group(2)][phase] += float(m.group(3))
                programs[m.group(2)][f"{phase}_n"] += 1

    jax.config.update("jax_log_compiles", True)
    handler = Compiles(logging.WARNING)
    logging.getLogger("jax").addHandler(handler)
    logging.getLogger("jax").propagate = False
    parts = collections.Counter()
    chunks = []
    calls_log: list = []

    def timed(name, fn):
        def wrapper(*a, **k):
            c0 = sum(compile_s.values())
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                dt = time.perf_counter() - t0
                parts[name] += dt - (sum(compile_s.values()) - c0)
        return wrapper

    orig_calls = schedule.calls

    def logging_calls(indices, devices, group):
        out = orig_calls(indices, devices, group)
        calls_log.extend((len(p), size) for p, size in out)
        return out

    orig_chunk = schedule.Packed.chunk

    def chunk(self, state):
        calls_log.clear()
        active = int((np.asarray(state.reason) == train.RUNNING).sum())
        before = parts["chunks"]
        res = timed("chunks", orig_chunk)(self, state)
        chunks.append({"active": active, "calls": list(calls_log), "s": parts["chunks"] - before,
                       "episodes": int(np.isfinite(np.asarray(res[1])[:, :, 0]).sum())})
        return res

    schedule.calls = logging_calls
    schedule.Packed.chunk = chunk
    schedule.Packed.evaluate = timed("evaluations", schedule.Packed.evaluate)
    sweep_mod.fl_alone = timed("fl_alone", sweep_mod.fl_alone)
    schedule.init_host_state = timed("initial_state", schedule.init_host_state)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        rc = cli.sweep_main([*sweep_args, "--out", out, "--no-progress"])
        wall = time.perf_counter() - t0
        runs = json.loads((pathlib.Path(out) / "runs.json").read_text())
    assert rc == 0, rc
    trained = int(sum(r["episodes"] for r in runs))
    comp = float(sum(compile_s.values()))
    padded = sum(size - n for c in chunks for n, size in c["calls"])
    slots = sum(size for c in chunks for _, size in c["calls"])
    by_active = {}
    for c in chunks:  # chunks, their seconds (compilation excluded) and episodes, by the runs still training
        a = by_active.setdefault(c["active"], [0, 0.0, 0])
        a[0], a[1], a[2] = a[0] + 1, a[1] + c["s"], a[2] + c["episodes"]
    return {"wall_s": wall, "compile_s": comp, "compilations": n_compiles[0],
            "compile_events_s": {k: float(v) for k, v in compile_s.items()},
            "programs": {k: dict(v) for k, v in sorted(programs.items(), key=lambda kv: -sum(
                x for n, x in kv[1].items() if not n.endswith("_n")))},
            **{f"{k}_s": float(v) for k, v in parts.items()},
            "host_s": wall - comp - float(sum(parts.values())),
            "episodes_trained": trained, "chunks": len(chunks),
            "padding_fraction": padded / max(slots, 1),
            "chunks_by_active_runs": {k: {"chunks": v[0], "s": v[1], "episodes": v[2],
                                          "episodes_per_s": v[2] / v[1] if v[1] else None}
                                      for k, v in sorted(by_active.items())},
            "stop_episodes": [r.get("stop_episode") for r in runs]}


FIRST = ["-m", "aerojax.train", "--lr", "1e-4", "--episodes", "600"]
"""The README's first experiment (its --chunk and --eval-every as the README gives them)."""
FIRST_README = [*FIRST, "--chunk", "50", "--eval-every", "50"]


def first_experiment(env: dict) -> dict:
    """Wall time of the README's first experiment with an empty and with a filled compilation cache,
    against 600 episodes at the steady one-run throughput (throughput.py --runs 1)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as runs:
        e = {**env, "AEROJAX_CACHE": cache}
        for kind in ("cold", "warm"):
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, *FIRST_README, "--out", f"{runs}/{kind}", "--no-progress"],
                                 capture_output=True, text=True, env=e, cwd=ROOT)
            out[f"{kind}_s"] = time.perf_counter() - t0
            if res.returncode != 0:
                raise SystemExit(f"the first experiment failed:\n{res.stderr[-3000:]}")
        one = _python([str(HERE / "throughput.py"), "--runs", "1", "--devices", "2", "--json"], e)
    out["steady_episodes_per_s"] = one["episodes_per_s"]
    out["ideal_s"] = 600 / one["episodes_per_s"]
    out["command"] = "python " + " ".join(FIRST_README)
    return out


def _python(args: list[str], env: dict) -> dict:
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args, sweep_args = p.parse_known_args(argv)
    if args.child:
        print(json.dumps(child(sweep_args)))
        return 0
    sys.path.insert(0, str(HERE))
    from run_all import machine  # noqa: PLC0415

    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "AEROJAX_CACHE": cache, "PYTHONPATH": str(ROOT)}
        steady = _python([str(HERE / "throughput.py"), "--runs", "30", "--devices", "2", "--json"], env)
        cold = _python([__file__, "--child", *sweep_args], env)
        warm = _python([__file__, "--child", *sweep_args], env)
    first = first_experiment(env)
    rate = steady["episodes_per_s"]
    doc = {"machine": machine(), "date": time.strftime("%Y-%m-%d"), "sweep_args": sweep_args,
           "steady_30_runs_episodes_per_s": rate, "cold": cold, "warm": warm}
    for name, r in (("cold", cold), ("warm", warm)):
        r["efficiency"] = r["episodes_trained"] / (r["wall_s"] * rate)
        print(f"{name}: {r['wall_s']:.1f} s wall, {r['episodes_trained']:,} episodes, efficiency {r['efficiency']:.2f}; "
              f"compilation {r['compile_s']:.1f} s ({r['compilations']} XLA compilations), chunks "
              f"{r.get('chunks_s', 0):.1f} s, evaluations {r.get('evaluations_s', 0):.1f} s, FL alone "
              f"{r.get('fl_alone_s', 0):.1f} s, initial state {r.get('initial_state_s', 0):.1f} s, host "
              f"{r['host_s']:.1f} s; padding {r['padding_fraction']:.1%} of the called batch slots", flush=True)
    for name, r in (("cold", cold), ("warm", warm)):
        r["efficiency_bound_chunks"] = r["episodes_trained"] / (r["chunks_s"] * rate)
    print(f"steady 30-run throughput: {rate:.0f} episodes/s ({doc['machine']}); the chunks' execution alone "
          f"(no compilation, evaluation or host work) bounds the efficiency at {cold['efficiency_bound_chunks']:.2f}")
    print("episodes/s of the chunks by the runs still training (cold run): " + ", ".join(
        f"{k}: {v['episodes_per_s']:.0f}" for k, v in cold["chunks_by_active_runs"].items() if v["episodes_per_s"]))
    top = list(cold["programs"].items())[:8]
    print("costliest programs to build (cold): " + "; ".join(
        f"{k} {v.get('trace', 0):.1f} s tracing x{v.get('trace_n', 0)}, {v.get('xla', 0):.1f} s XLA x{v.get('xla_n', 0)}"
        for k, v in top))
    doc["first_experiment"] = first
    print(f"first experiment ({' '.join(FIRST)}): {first['cold_s']:.1f} s with an empty compilation cache, "
          f"{first['warm_s']:.1f} s warm; at the steady one-run throughput ({first['steady_episodes_per_s']:.0f} "
          f"episodes/s) its 600 episodes take {first['ideal_s']:.1f} s: {first['cold_s'] / first['ideal_s']:.1f}x cold, "
          f"{first['warm_s'] / first['ideal_s']:.1f}x warm")
    same = cold["stop_episodes"] == warm["stop_episodes"]
    doc["same_stop_episodes"] = same
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
