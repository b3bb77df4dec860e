"""`make bench`: every throughput, scaling and memory benchmark in one run (issue 11).

Runs, one after the other on an otherwise idle machine, each in a fresh process:
1. throughput grid (throughput.py): the sweep's scheduler at 1, 2, 6, 30, 120, 240 and 1,000 runs
   on 2 devices, 1 and 30 runs on 1 device, and the old single program at 30, 120 and 240 runs;
2. peers: the plain NumPy loop (baseline_numpy.py) and the PyTorch loop (baseline_torch.py), each
   as 2 processes at once with one thread each ("counted for 2 cores": their episodes/s added);
3. group calibration (aerojax.calibrate.measure): episodes/s per group size on this machine;
4. repack.py: half the runs stopped at a quarter of the budget vs none (30 runs, 1,000 episodes);
5. memory.py: peak RSS of a real 1,002-run sweep with the 20,000-episode history;
6. the paper's full protocol: `python -m aerojax.sweep --seeds 5 --preset paper --patience 20000
   --eval-every 0` (30 runs x 20,000 episodes, no early stop), wall time including compilation;
7. precision.py (bfloat16 products) and breakdown.py (where an episode's time goes);
8. sweep_time.py: the default `python -m aerojax.sweep` with a cold and a warm compilation cache,
   where its time goes and its efficiency against the 30-run steady throughput (issue 24);
9. sac.py and sac_sb3.py: SAC's episodes to a 90 / 95 % cut against REINFORCE-with-baseline, its
   throughput, and Stable-Baselines3's SAC on one thread for the same 20 episodes (issue 26).
Writes benchmarks/results/bench.json (everything), results/scaling.png, and the generated part of
benchmarks/README.md (between the `bench:start` / `bench:end` markers). About 45 minutes.
`--quick` runs a reduced set (for checking this script, not for figures).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _run(args: list[str], env: dict | None = None) -> dict:
    """Run a command of this project in a fresh process; its last stdout line is JSON."""
    e = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=e, cwd=ROOT)
    if res.returncode != 0:
        raise RuntimeError(f"{args} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _concurrent(args: list[str], n: int) -> list[dict]:
    """n copies of a one-thread command at once (for 'counted for n cores')."""
    e = dict(os.environ, PYTHONPATH=str(ROOT), **ONE_THREAD)
    procs = [subprocess.Popen([sys.executable, *args, "--seed", str(i)], stdout=subprocess.PIPE, text=True, env=e,
                              cwd=ROOT) for i in range(n)]
    return [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]


def machine() -> str:
    try:
        model = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        model = "unknown CPU"
    return f"{model}, {os.cpu_count()} cores"


def grid(quick: bool) -> list[dict]:
    plan = [(r, 2, False) for r in ((1, 30) if quick else (1, 2, 6, 30, 120, 240, 1000))]
    plan += [] if quick else [(1, 1, False), (30, 1, False), (30, 2, True), (120, 2, True), (240, 2, True)]
    points = []
    for runs, devices, plain in plan:
        calls, chunk = (3, 10) if runs >= 1000 else (5, 20)
        p = _run([str(HERE / "throughput.py"), "--runs", str(runs), "--devices", str(devices), "--chunk", str(chunk),
                  "--calls", str(calls), "--json"] + (["--plain"] if plain else []))
        print(f"  {runs:5d} runs, {devices} device(s), {p['scheduler']:6s}: {p['episodes_per_s']:6.0f} episodes/s "
              f"(min {p['episodes_per_s_min']:.0f}, max {p['episodes_per_s_max']:.0f}); first call {p['compile_s']:.1f} s, "
              f"peak RSS {p['peak_rss_mb']:.0f} MB", flush=True)
        points.append(p)
    return points


def peers(quick: bool) -> dict:
    eps = "3" if quick else "10"
    numpy = _concurrent([str(HERE / "baseline_numpy.py"), "--episodes", eps, "--json"], 2)
    torch = _run([str(HERE / "baseline_torch.py"), "--episodes", eps, "--processes", "2", "--json"])
    out = {"numpy_per_process": [p["episodes_per_s"] for p in numpy],
           "numpy_total": sum(p["episodes_per_s"] for p in numpy),
           "torch_per_process": [p["episodes_per_s"] for p in torch["per_process"]],
           "torch_total": torch["episodes_per_s_total"], "torch": torch["per_process"][0].get("torch")}
    print(f"  NumPy loop, 2 processes: {out['numpy_total']:.1f} episodes/s; PyTorch loop, 2 processes: "
          f"{out['torch_total']:.1f} episodes/s", flush=True)
    return out


CALIBRATE = """
import json, os
os.environ.setdefault("JAX_NUM_CPU_DEVICES", "2")
from aerojax import calibrate, train
t = calibrate.measure(train.TrainConfig(), 2)
print(json.dumps({"seconds_per_run_episode": {str(k): v for k, v in t.items()}, "best": calibrate.best(t)}))
"""


def protocol(quick: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ["-m", "aerojax.sweep", "--seeds", "5", "--preset", "paper", "--patience", "20000", "--eval-every", "0",
               "--no-progress", "--out", str(pathlib.Path(tmp) / "sweep")]
        if quick:
            cmd += ["--episodes", "200", "--chunk", "100"]
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, *cmd], capture_output=True, text=True, cwd=ROOT,
                             env=dict(os.environ, PYTHONPATH=str(ROOT), AEROJAX_CACHE=""))
        wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"protocol failed:\n{res.stderr[-3000:]}")
    episodes = 30 * (200 if quick else 20000)
    print(f"  full protocol: {wall / 60:.2f} min ({episodes / wall:.0f} episodes/s overall)", flush=True)
    return {"command": "python -m aerojax.sweep " + " ".join(cmd[2:-2]), "seconds": wall, "episodes": episodes,
            "episodes_per_s": episodes / wall, "target_s": 420}


def plot(points: list[dict], path: pathlib.Path) -> None:
    from matplotlib.figure import Figure  # no pyplot: drawing chooses no backend

    fig = Figure(figsize=(6.4, 4))
    ax = fig.subplots()
    for label, sel in (("sweep scheduler, 2 devices", lambda p: p["devices"] == 2 and p["scheduler"] == "packed"),
                       ("sweep scheduler, 1 device", lambda p: p["devices"] == 1),
                       ("one program over all runs, 2 devices", lambda p: p["scheduler"] == "plain")):
        ps = sorted((p for p in points if sel(p)), key=lambda p: p["runs"])
        if ps:
            ax.plot([p["runs"] for p in ps], [p["episodes_per_s"] for p in ps], "o-", label=label)
    ax.axhline(1500, color="0.5", ls="--", lw=1, label="target at 30 runs (1,500)")
    ax.axhline(2200, color="0.3", ls=":", lw=1, label="compute roof of the Intel Xeon machine (about 2,200)")
    ax.set_xscale("log")
    ax.set_xlabel("runs in the sweep")
    ax.set_ylabel("episodes/s (all runs)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _pt(points, runs, devices=2, scheduler="packed"):
    return next((p for p in points if p["runs"] == runs and p["devices"] == devices and p["scheduler"] == scheduler),
                None)


def markdown(doc: dict) -> str:
    pts, pe = doc["grid"], doc["peers"]
    best30 = _pt(pts, 30)["episodes_per_s"]
    lines = [f"Generated by `make bench` (benchmarks/run_all.py) on {doc['date']}, {doc['machine']}, jax {doc['jax']}; "
             f"{doc['minutes']:.0f} minutes. Raw figures: `results/bench.json`; plot `results/scaling.png`. "
             "The machine is a shared VM: figures move by 10-20 % between sittings.", "",
             "| target (issue 11) | measured | met? |", "|---|---|---|"]

    def row(name, value, ok):
        lines.append(f"| {name} | {value} | {'yes' if ok else 'no'} |")

    row("1. >= 1,500 episodes/s, 30 runs, 2 devices", f"{best30:,.0f}", best30 >= 1500)
    speed = best30 / pe["torch_total"]
    row("1. >= 45x the PyTorch loop (2 processes = 2 cores)",
        f"{speed:.0f}x ({pe['torch_total']:.1f} episodes/s; NumPy loop {pe['numpy_total']:.1f}, {best30 / pe['numpy_total']:.0f}x)",
        speed >= 45)
    for r in (120, 240, 1000):
        p = _pt(pts, r)
        if p:
            frac = p["episodes_per_s"] / best30
            row(f"2. {r} runs >= 90 % of 30 runs", f"{p['episodes_per_s']:,.0f} ({100 * frac:.0f} %)", frac >= 0.9)
    m = doc["memory"]
    row("2. peak memory <= 2 GiB, 1,000 runs", f"{m['peak_rss_mib']:,.0f} MiB ({m['runs']} runs, 20,000-episode history)",
        m["met"])
    rp = doc["repack"]
    row("3. half the runs stopped at a quarter: <= 60 % of the time", f"{100 * rp['half_stopped_over_full']:.0f} %",
        rp["half_stopped_over_full"] <= 0.6)
    row("4. REINFORCE runs skip the critic", "own program (tested bit for bit)", True)
    pr = doc["protocol"]
    row("5. full protocol <= 7 min", f"{pr['seconds'] / 60:.1f} min ({pr['episodes_per_s']:,.0f} episodes/s overall)",
        pr["seconds"] <= pr["target_s"])
    st = doc.get("sweep_time")
    if st:
        for kind in ("cold", "warm"):
            r = st[kind]
            row(f"issue 24. `python -m aerojax.sweep`, {kind} compilation cache: efficiency >= 0.8",
                f"{r['efficiency']:.2f} ({r['wall_s']:.0f} s, {r['episodes_trained']:,} episodes; compilation "
                f"{r['compile_s']:.0f} s, chunks {r['chunks_s']:.0f} s, host {r['host_s']:.0f} s)", r["efficiency"] >= 0.8)
        row("issue 24. warm compilation cache: compilation < 5 s", f"{st['warm']['compile_s']:.1f} s",
            st["warm"]["compile_s"] < 5)
    sc, peer = doc.get("sac"), doc.get("sac_peer")
    if sc:
        sr = next(r for r in sc["sac_benchmark"] if r["algo"] == "sac")
        for cut, most in ((90, 20), (95, 40)):
            med = sr[f"median_to_{cut}"]
            row(f"issue 26. SAC: median episodes to a {cut} % cut <= {most} ({sc['seeds']} seeds)",
                f"{med} (per seed {sr[f'episodes_to_{cut}']})", med is not None and med <= most)
        if peer and peer["episodes"] == 20:  # (--quick times fewer episodes of the peer: no verdict)
            one = sc["throughput"]["one_run_20_episodes_s"]
            row("issue 26. one SAC run of 20 episodes <= 1/10 of Stable-Baselines3's SAC on one thread",
                f"{one:.1f} s vs {peer['wall_s']:.0f} s ({peer['wall_s'] / one:.0f}x)", one <= peer["wall_s"] / 10)
    pc = doc["precision"]
    lines.append(f"| 6. bfloat16 products with float32 accumulation | update products {pc['update_mlp_speedup']:.2f}x "
                 f"the speed of float32 at the trainer's shapes (2048^3: "
                 f"{pc['gemm_2048_gflops_bfloat16'] / pc['gemm_2048_gflops_float32']:.1f}x) | reported; "
                 f"{'kept as an option' if pc['update_mlp_speedup'] > 1.05 else 'not kept (no gain at these shapes)'} |")
    lines += ["", "Throughput grid (`throughput.py`, episodes/s, median of 5 calls after warm-up; first call includes "
              "compilation):", "", "| runs | devices | scheduler | episodes/s | min-max | first call (s) | peak RSS (MB) |",
              "|---|---|---|---|---|---|---|"]
    for p in pts:
        lines.append(f"| {p['runs']} | {p['devices']} | {p['scheduler']} | {p['episodes_per_s']:,.0f} | "
                     f"{p['episodes_per_s_min']:,.0f}-{p['episodes_per_s_max']:,.0f} | {p['compile_s']:.1f} | "
                     f"{p['peak_rss_mb']:,.0f} |")
    cal = doc["calibrate"]["seconds_per_run_episode"]
    lines += ["", "Group calibration (`aerojax.calibrate.measure`, baseline program, 2 devices): " +
              ", ".join(f"{g}: {1 / v:,.0f}" for g, v in cal.items()) +
              f" episodes/s; best {doc['calibrate']['best']} runs per device.", "",
              f"Repacking (`repack.py`, {rp['runs']} runs x {rp['episodes']:,} episodes): plain program {rp['episodes_per_s']['plain']:,.0f}, "
              f"packed {rp['episodes_per_s']['packed']:,.0f} episodes/s; half stopped at a quarter: "
              f"{100 * rp['half_stopped_over_full']:.0f} % of the packed time without stops "
              f"({100 * rp['plain_half_stopped_over_full']:.0f} % with the plain program, which computes stopped runs).",
              "", "Where an episode's time goes (`breakdown.py`, 8 runs on one core, ms per run-episode):", "",
              "| part | ms |", "|---|---|"]
    for k, v in doc["breakdown"]["ms_per_run_episode"].items():
        lines.append(f"| {k} | {v:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out", default=str(HERE / "results"))
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    import jax

    doc = {"date": time.strftime("%Y-%m-%d"), "machine": machine(), "jax": jax.__version__}
    print("throughput grid", flush=True)
    doc["grid"] = grid(args.quick)
    print("peers", flush=True)
    doc["peers"] = peers(args.quick)
    print("group calibration", flush=True)
    doc["calibrate"] = _run(["-c", CALIBRATE])
    print(f"  best group {doc['calibrate']['best']}", flush=True)
    print("repacking", flush=True)
    doc["repack"] = _run([str(HERE / "repack.py"), "--runs", "30", "--episodes", "200" if args.quick else "1000",
                          "--repeats", "1" if args.quick else "2"])
    print(f"  half stopped: {doc['repack']['half_stopped_over_full']:.2f} of the time", flush=True)
    print("memory", flush=True)
    doc["memory"] = _run([str(HERE / "memory.py")] + (["--seeds", "20", "--seconds", "40"] if args.quick else []))
    print(f"  peak RSS {doc['memory']['peak_rss_mib']:.0f} MiB", flush=True)
    print("full protocol", flush=True)
    doc["protocol"] = protocol(args.quick)
    print("precision, breakdown", flush=True)
    doc["precision"] = _run([str(HERE / "precision.py")])
    doc["breakdown"] = _run([str(HERE / "breakdown.py")])
    if not args.quick:
        print("sweep time", flush=True)
        doc["sweep_time"] = _run([str(HERE / "sweep_time.py")])
    print("SAC against REINFORCE-with-baseline, and the Stable-Baselines3 peer (issue 26)", flush=True)
    doc["sac"] = _run([str(HERE / "sac.py")] + (["--quick"] if args.quick else []))
    doc["sac_peer"] = _run([str(HERE / "sac_sb3.py"), "--json", "--episodes", "3" if args.quick else "20"], ONE_THREAD)
    doc["minutes"] = (time.perf_counter() - t0) / 60
    (out / "bench.json").write_text(json.dumps(doc, indent=1))
    plot(doc["grid"], out / "scaling.png")
    text = markdown(doc)
    if not args.quick:
        readme = HERE / "README.md"
        body = readme.read_text()
        new = re.sub(r"(<!-- bench:start -->\n).*?(\n<!-- bench:end -->)", lambda m: m.group(1) + text + m.group(2),
                     body, flags=re.S)
        readme.write_text(new)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
