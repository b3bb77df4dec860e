"""Robustness to parameter variations (the paper's abstract): FL vs FL + RL on perturbed plants.

`python -m experiments.robustness DIR [--algo baseline --lr 1e-4]` evaluates, for every seed of
that setting in the training directory DIR, FL alone and FL + the learned compensator on 100 runs
whose true I_p, M_b, D_m, K_v, D_t are drawn within +-S of Table 1 (`evaluate --param-spread S`),
S in {0, 0.1, 0.2, 0.3}, and with the injected disturbance at S = 0.2. Prints, per S, the steady
RMSE and RMS voltage: FL (the mean over the 100 runs; FL does not depend on the seed, so it has no
interval over seeds) and FL + RL (the mean over seeds of each seed's 100-run mean, with the 95 %
percentile bootstrap interval over the seeds, experiments.stats.intervals.mean_ci; the per-seed values
are kept in `fl_rl_per_seed`). Every seed sees the same 100 perturbed plants (seeded), so FL and
FL + RL are paired over the plants.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from aerojax import api, compensators, evaluate, rundir
from experiments.stats.intervals import mean_ci

SPREADS = (0.0, 0.1, 0.2, 0.3)


def table(train_dir: pathlib.Path, algo: str, lr: float, runs: int = 100) -> list[dict]:
    """One row per (S, disturbance): FL and FL + RL steady RMSE and RMS voltage."""
    _, specs, _, _ = rundir.read_config(train_dir)
    seeds = [i for i, r in enumerate(specs) if r["algo"] == algo and r["lr"] == lr]
    rows = []
    for spread, dist in [(s, False) for s in SPREADS] + [(0.2, True)]:
        cfg = evaluate.EvalConfig(runs=runs, param_spread=spread, disturbance=dist)
        fl, rl = None, []
        for i in seeds:
            fn, params, _ = evaluate.load_policy(train_dir, i)
            res = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None), "fl_rl": (fn, params)})
            fl = {m: float(res["fl"][m].mean()) for m in ("rmse_steady", "rms_voltage")}
            rl.append({m: float(res["fl_rl"][m].mean()) for m in ("rmse_steady", "rms_voltage")})
        row = {"param_spread": spread, "disturbance": dist, "seeds": len(seeds), "runs": runs, "fl": fl,
               "seed_ids": [specs[i]["seed"] for i in seeds],
               "fl_rl_per_seed": {m: [r[m] for r in rl] for m in ("rmse_steady", "rms_voltage")},
               "interval": "percentile bootstrap over seeds"}
        for m in ("rmse_steady", "rms_voltage"):
            row[f"fl_rl_{m}"] = mean_ci([r[m] for r in rl])
        rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("train_dir", type=pathlib.Path)
    p.add_argument("--algo", default="baseline")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--json", type=pathlib.Path, default=None, help="also write the rows here")
    args = p.parse_args(argv)
    api.setup(devices=1)
    rows = table(args.train_dir, args.algo, args.lr)
    print("| S | disturbance | FL rmse_steady (rad) | FL+RL rmse_steady (rad) [95 % bootstrap CI over seeds] | FL rms V | "
          "FL+RL rms V [95 % bootstrap CI over seeds] |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        a, v = r["fl_rl_rmse_steady"], r["fl_rl_rms_voltage"]
        print(f"| {r['param_spread']:.1f} | {'yes' if r['disturbance'] else 'no'} | {r['fl']['rmse_steady']:.4f} | "
              f"{a[0]:.4f} [{a[1]:.4f}, {a[2]:.4f}] | {r['fl']['rms_voltage']:.2f} | {v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}] |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
