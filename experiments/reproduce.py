"""Reproduce the paper's experiments (section 4) end to end: `make reproduce`.

1. Training, the paper's protocol read literally: REINFORCE and REINFORCE-with-baseline x kappa in
   {1e-3, 1e-4, 1e-5} x 5 seeds, up to 20,000 episodes, Wasserstein early stopping with the
   paper's window 400, patience 400, delta 500 (experiments/runs/paper).
2. Training, full horizon: the same 30 runs for all 20,000 episodes (patience = the budget, so
   the rule never fires; experiments/runs/full). Because a run is identical up to the episode where
   it stops, applying the stopping rule to these returns afterwards gives the exact stop episode
   for any delta; the paper's curves span up to ~15,000+ episodes, which delta = 500 never allows
   with our return scale (see REPORT.md).
3. Evaluation (Fig. 4) and robustness (Fig. 5): 100 simulations from random initial conditions,
   FL alone vs FL + the compensator trained by REINFORCE-with-baseline at 1e-4, every seed of both
   trainings, without and with the injected disturbance.
4. experiments/results/results.json, the figures, and experiments/REPORT.md (rendered from the
   JSON by experiments/report.py).

`--reuse` skips a training whose output directory is complete (development only).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

from aerojax import cli, curves, evaluate, metrics, plots, stopping

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
RUNS = HERE / "runs"
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import report  # noqa: E402  (experiments/report.py, beside this script)
SEEDS = 5
DELTAS = (1.0, 2.0, 5.0, 10.0, 20.0, 500.0)
TRAININGS = {
    "paper": ["--seeds", str(SEEDS)],
    "full": ["--seeds", str(SEEDS), "--patience", "20000"],
}


def train(name: str, reuse: bool) -> float:
    out = RUNS / name
    wall = out / "wall_s.txt"
    if reuse and (out / "runs.json").is_file() and wall.is_file():
        print(f"[reproduce] reusing {out} (trained in {float(wall.read_text()):.0f} s)", flush=True)
        return float(wall.read_text())
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "aerojax.sweep", *TRAININGS[name], "--out", str(out)]
    print(f"[reproduce] {' '.join(cmd[1:])}", flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)
    elapsed = time.perf_counter() - t0
    wall.write_text(f"{elapsed:.1f}\n")
    return elapsed


def setting_table(returns, runs, width=100):
    """Per (algo, lr): per-seed stop/convergence statistics and their mean and 95 % interval."""

    out = []
    for algo in ("baseline", "reinforce"):
        for lr in (1e-3, 1e-4, 1e-5):
            idx = [i for i, r in enumerate(runs) if r["algo"] == algo and r["lr"] == lr]
            ret = returns[idx]
            finals = []
            for r in ret:
                v = r[np.isfinite(r)]
                finals.append(float(v[-100:].mean()))
            conv = [curves.convergence_episode(r) for r in ret]
            row = {"algo": algo, "lr": lr, "seeds": len(idx), "final_return": finals,
                   "final_return_ci": list(metrics.mean_ci95(np.array(finals))),
                   "episodes": [int(np.isfinite(r).sum()) for r in ret],
                   "convergence_episode": conv,
                   "smoothed": _band(ret, width)}
            valid = [c for c in conv if c is not None]
            row["convergence_ci"] = list(metrics.mean_ci95(np.array(valid))) if valid else None
            # smoothed return at a few episodes (None where the run had stopped before)
            row["return_at"] = {str(n): [float(curves.smooth(r, width)[n - 1]) if np.isfinite(r[n - 1]) else None
                                         for r in ret] for n in (800, 2500, 7500, 15000, 20000) if n <= ret.shape[1]}
            # where the rule would have stopped each run; only defined for runs trained to the end
            row["stop_episode_by_delta"] = {
                str(d): [stopping.stop_episode(r, stopping.StopRule(400, 400, d)) if np.all(np.isfinite(r)) else None
                         for r in ret] for d in DELTAS}
            out.append(row)
    return out


def _band(ret, width, every=50):
    """Mean/min/max over seeds of the smoothed return, every `every` episodes (for plots)."""

    s = np.stack([curves.smooth(r, width) for r in ret])
    keep = np.arange(every - 1, s.shape[1], every)
    ok = np.isfinite(s[:, keep]).any(axis=0)
    keep = keep[ok]
    sub = s[:, keep]
    with np.errstate(all="ignore"):
        return {"episode": (keep + 1).tolist(), "mean": np.nanmean(sub, 0).round(3).tolist(),
                "min": np.nanmin(sub, 0).round(3).tolist(), "max": np.nanmax(sub, 0).round(3).tolist()}


def evaluate_seeds(train_dir, runs, disturbance: bool, figure: pathlib.Path | None):
    """FL vs FL + compensator for every baseline lr 1e-4 seed; figure for seed 0."""

    cfg = evaluate.EvalConfig(runs=100, seed=0, disturbance=disturbance)
    per_seed = []
    for i, r in enumerate(runs):
        if r["algo"] != "baseline" or r["lr"] != 1e-4:
            continue
        fn, params, _ = evaluate.load_policy(train_dir, i)
        res = evaluate.evaluate(cfg, {"fl": (evaluate.zero_compensator, None), "fl_rl": (fn, params)})
        doc = evaluate.metrics_json(res, cfg)
        per_seed.append({"seed": r["seed"], "run": i,
                         **{name: {m: doc[name][m] for m in metrics.METRIC_NAMES} | {"ci95": doc[name]["ci95"]}
                            for name in ("fl", "fl_rl")}})
        if figure is not None and r["seed"] == 0:
            title = "seed 0, " + ("with injected disturbance" if disturbance else "random initial conditions")
            plots.response(res, figure, title=f"100 runs, {title}")
    across = {m: list(metrics.mean_ci95(np.array([s["fl_rl"][m] for s in per_seed]))) for m in metrics.METRIC_NAMES}
    return {"per_seed": per_seed, "fl_rl_across_seeds": across, "fl": per_seed[0]["fl"]}


def collapse_check(train_dir, seed: int = 0) -> dict:
    """The final deterministic policy of REINFORCE-with-baseline, lr 1e-3, `seed`: how close to its
    bound is d_hat, and what steady error does it leave (10 simulations)."""

    runs = json.loads((train_dir / "runs.json").read_text())
    i = next(k for k, r in enumerate(runs) if r["algo"] == "baseline" and r["lr"] == 1e-3 and r["seed"] == seed)
    fn, params, _ = evaluate.load_policy(train_dir, i)
    res = evaluate.evaluate(evaluate.EvalConfig(runs=10), {"fl": (evaluate.zero_compensator, None), "fl_rl": (fn, params)})
    return {"seed": seed, "run": i, "mean_abs_d_hat": float(np.abs(res["fl_rl"]["d_hat"][:, 100:]).mean()),
            "rmse_steady": float(res["fl_rl"]["rmse_steady"].mean()), "fl_rmse_steady": float(res["fl"]["rmse_steady"].mean())}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reuse", action="store_true", help="reuse complete training outputs in experiments/runs")
    args = p.parse_args(argv)
    timing = {f"train_{n}_s": train(n, args.reuse) for n in TRAININGS}

    cli.setup_jax(devices=1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    doc = {"date": time.strftime("%Y-%m-%d"), "seeds": SEEDS, "deltas": list(DELTAS), "trainings": {}}
    t0 = time.perf_counter()
    for name in TRAININGS:
        d = RUNS / name
        runs = json.loads((d / "runs.json").read_text())
        cfg = json.loads((d / "config.json").read_text())
        returns = np.load(d / "returns.npy")
        plots.returns_figure(returns, runs, RESULTS / f"fig3_{name}.png")
        doc["trainings"][name] = {
            "config": cfg["train"], "devices": cfg["devices"],
            "settings": setting_table(returns, runs),
            "evaluation": evaluate_seeds(d, runs, False, RESULTS / f"fig4_{name}.png"),
            "robustness": evaluate_seeds(d, runs, True, RESULTS / f"fig5_{name}.png"),
        }
    doc["collapse_check"] = collapse_check(RUNS / "full")
    timing["analysis_s"] = time.perf_counter() - t0
    timing["total_s"] = timing["train_paper_s"] + timing["train_full_s"] + timing["analysis_s"]
    doc["timing"] = timing
    doc["machine"] = f"{os.cpu_count()} cores"
    (RESULTS / "results.json").write_text(json.dumps(doc, indent=1))
    report.write(doc)
    print(f"[reproduce] wrote {RESULTS}/results.json, figures and {HERE}/REPORT.md "
          f"in {timing['total_s'] / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
