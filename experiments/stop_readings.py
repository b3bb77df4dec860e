"""Where the early-stopping rule would stop each run of a full-horizon training, per reading.

`python -m experiments.stop_readings DIR` reads a training directory trained without early
stopping (for example `python -m aerojax.sweep --seeds 5 --patience 20000 --out DIR`) and, for
each reading of the rule (the return it sees: discounted G_0 or the undiscounted sum; the
threshold: absolute, relative or spread), prints per setting the range of stop episodes and the
median fraction of the run's total improvement (smoothed return, first full window to final level)
reached at the stop. Applying the rule afterwards is exact: a run is identical up to its stop.
Also prints the return range under both returns (first and last 100 episodes).
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

from aerojax import curves, rundir, stopping

READINGS = [("discounted", stopping.StopRule(400, 400, 500.0, "absolute")),
            ("undiscounted", stopping.StopRule(400, 400, 500.0, "absolute")),
            ("discounted", stopping.StopRule(400, 400, 5.0, "absolute")),
            ("discounted", stopping.StopRule(400, 400, 1.0, "absolute")),
            ("discounted", stopping.StopRule(400, 400, 0.02, "relative")),
            ("discounted", stopping.StopRule(400, 400, 0.005, "relative")),
            ("undiscounted", stopping.StopRule(400, 400, 0.02, "relative")),
            ("discounted", stopping.StopRule(400, 400, 0.5, "spread")),
            ("discounted", stopping.StopRule(400, 400, 0.1, "spread"))]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("train_dir", type=pathlib.Path)
    args = p.parse_args(argv)
    h = rundir.read_history(args.train_dir)
    _, runs, _, _ = rundir.read_config(args.train_dir)
    returns = {"discounted": h["return"], "undiscounted": h["return_sum"]}
    budget = h["return"].shape[1]
    for name, x in returns.items():
        first, last = x[:, :100].mean(1), x[:, -100:].mean(1)
        print(f"{name:12s} return: first 100 episodes {first.min():.0f} to {first.max():.0f}, "
              f"best last-100 mean {last.max():.1f}, worst {last.min():.1f}")
    for which, rule in READINGS:
        x = returns[which]
        sm = np.stack([curves.smooth(r, 100) for r in x])
        start, final = sm[:, 99], np.nanmean(sm[:, -500:], axis=1)
        eps = np.array([stopping.stop_episode(r, rule) or budget for r in x])
        frac = (sm[np.arange(len(x)), eps - 1] - start) / (final - start)
        groups: dict[tuple, list] = {}
        for r, e, f in zip(runs, eps, frac):
            groups.setdefault((r["algo"], r["lr"]), []).append((e, f))
        cells = [f"{a[:4]} {lr:.0e}: {min(e for e, _ in v)}-{max(e for e, _ in v)} ({np.median([f for _, f in v]):.2f})"
                 for (a, lr), v in groups.items()]
        print(f"{which:12s} {rule.delta_mode:8s} delta {rule.delta:<6g} " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
