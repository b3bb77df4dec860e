"""Where the time of `python -m aerojax.sweep` goes, cold and warm, and the sweep's efficiency.

    python benchmarks/sweep_time.py [--algos A ...] [--lrs X ...] [--seeds N] [--seed N] [--preset NAME]
                                    [--episodes N] [--chunk N] [--eval-every N] [--window N] [--patience N]
                                    [--devices N]

In one sitting, each part in a fresh process: (1) the steady 30-run throughput of the sweep's own
scheduler (benchmarks/throughput.py --runs 30 --devices 2), the reference; (2) the default sweep
(what `python -m aerojax.sweep` trains: baseline and reinforce x lr 1e-3, 1e-4, 1e-5 x 3 seeds,
TrainConfig's defaults; or with the flags above, which mean what the sweep's flags of the same
name mean; no other sweep flag is accepted) with an empty persistent compilation cache (cold);
(3) the same sweep again with the cache the cold run filled (warm). Each sweep runs in a child
process of this script (`--child`) through aerojax.api.train, with a timing callback
(aerojax.callbacks.Callback.timing; nothing is patched): every XLA compilation and cache load
(the trace and compile events), each chunk of the repacking scheduler (compilation excluded),
each periodic evaluation, FL alone's evaluation, the initial state, and the host work between
them (progress, history, checkpoints, run-directory files, the callbacks); and, per chunk, the
runs still training, the batch sizes called and the padding. The rest of the wall time
(`outside_loop_s`: the run directory's checks and lock, the group size, the first and last files
outside the training loop) is reported apart. compile_s counts a persistent-cache load once (its
event lies inside the XLA compilation event).

Sweep efficiency = episodes the runs trained / (wall time x the 30-run steady throughput of (1)).
Then (4) the README's first experiment (`python -m aerojax.train --lr 1e-4 --episodes 600 --chunk 50
--eval-every 50`, the command itself in a fresh process: what a user waits for) with an empty and
with a filled compilation cache, against its 600 episodes at the steady one-run throughput
(throughput.py --runs 1). Prints the breakdown, then one JSON line last. About 10 minutes.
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

XLA_COMPILE = "/jax/core/compile/backend_compile_duration"
"""The jax.monitoring event of one XLA compilation or persistent-cache load (counted as `compilations`)."""
CACHE_LOAD = "/jax/compilation_cache/cache_retrieval_time_sec"
"""The load of a persistent-cache hit: inside an XLA_COMPILE event (jax's compile_or_get_cached runs
within it), so it is listed in compile_events_s but not added to compile_s a second time."""
EXECUTED = {"chunk": "chunks", "evaluation": "evaluations", "fl_alone": "fl_alone", "initial_state": "initial_state"}
"""Timing.name of an executed program call -> the breakdown's key (KEY_s)."""


def sweep_parser() -> argparse.ArgumentParser:
    """The sweep flags this benchmark accepts (the same names and defaults as python -m aerojax.sweep)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--algos", nargs="+", default=["baseline", "reinforce"])
    p.add_argument("--lrs", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default=None)
    p.add_argument("--devices", type=int, default=None)
    for flag, field in (("--episodes", "episodes"), ("--chunk", "chunk"), ("--eval-every", "eval_every"),
                        ("--window", "stop__window"), ("--patience", "stop__patience")):
        p.add_argument(flag, dest=field, type=int, default=None)
    return p


FIELDS = ("episodes", "chunk", "eval_every", "stop__window", "stop__patience")


class Breakdown:
    """A timing callback (built in `child`, where aerojax is imported): what each phase cost."""

    def __init__(self):
        self.compile_s = collections.Counter()  # per jax.monitoring event (trace and compile phases)
        self.compilations = 0
        self.parts = collections.Counter()  # executed program calls, compilation excluded
        self.host = collections.Counter()  # host work by what came before it: start, chunk, finish
        self.chunks: list[tuple] = []  # (seconds, detail) per executed chunk

    def timing(self, event) -> None:
        if event.phase in ("trace", "compile"):
            self.compile_s[event.name] += event.seconds
            self.compilations += event.name == XLA_COMPILE
        elif event.phase == "execute":
            self.parts[EXECUTED[event.name]] += event.seconds
            if event.name == "chunk":  # its detail read at the end (see chunk_rows)
                self.chunks.append((event.seconds, event.detail))
        elif event.phase == "host":
            self.host[event.name] += event.seconds

    def chunk_rows(self) -> list[dict]:
        """Per executed chunk: the runs training before it, its program calls (runs, batch size),
        its seconds and the run-episodes it trained. Read once the training is over: the loop
        (aerojax.sweep.loop) adds "episodes" to the detail after the chunk's event is sent."""
        return [{"active": int(d["active"]), "calls": [tuple(c) for c in d["calls"]], "s": s,
                 "episodes": int(d["episodes"])} for s, d in self.chunks]


def child(sweep_args: list[str]) -> dict:
    """Run the sweep in this process through aerojax.api.train with a timing callback; the
    breakdown as a dict."""
    a = sweep_parser().parse_args(sweep_args)
    from aerojax import api

    api.setup()
    import jax

    class Timed(Breakdown, api.Callback):
        """Breakdown as an aerojax callback."""

    timed = Timed()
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
    cfg = api.config(a.preset, **{k: getattr(a, k) for k in FIELDS if getattr(a, k) is not None})
    runs = api.runs(a.algos, a.lrs, a.seeds, seed0=a.seed)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        done = api.train(cfg, runs, out, devices=a.devices, progress=False, callbacks=[timed], label="sweep")
        wall = time.perf_counter() - t0
    summaries = done.summaries
    trained = int(sum(r["episodes"] for r in summaries))
    comp = float(sum(v for k, v in timed.compile_s.items() if k != CACHE_LOAD))
    host = float(sum(timed.host.values()))
    chunks = timed.chunk_rows()
    padded = sum(size - n for c in chunks for n, size in c["calls"])
    slots = sum(size for c in chunks for _, size in c["calls"])
    by_active = {}
    for c in chunks:  # chunks, their seconds (compilation excluded) and episodes, by the runs still training
        b = by_active.setdefault(c["active"], [0, 0.0, 0])
        b[0], b[1], b[2] = b[0] + 1, b[1] + c["s"], b[2] + c["episodes"]
    return {"wall_s": wall, "compile_s": comp, "compilations": timed.compilations,
            "compile_events_s": {k: float(v) for k, v in timed.compile_s.items()},
            "programs": {k: dict(v) for k, v in sorted(programs.items(), key=lambda kv: -sum(
                x for n, x in kv[1].items() if not n.endswith("_n")))},
            **{f"{k}_s": float(timed.parts.get(k, 0.0)) for k in EXECUTED.values()},
            "host_s": host, "host_by_kind_s": {k: float(v) for k, v in timed.host.items()},
            "outside_loop_s": wall - comp - float(sum(timed.parts.values())) - host,
            "episodes_trained": trained, "chunks": len(chunks),
            "padding_fraction": padded / max(slots, 1),
            "chunks_by_active_runs": {k: {"chunks": v[0], "s": v[1], "episodes": v[2],
                                          "episodes_per_s": v[2] / v[1] if v[1] else None}
                                      for k, v in sorted(by_active.items())},
            "stop_episodes": [r.get("stop_episode") for r in summaries]}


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
    sweep_parser().parse_args(sweep_args)  # a flag it does not accept ends here, before anything runs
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
