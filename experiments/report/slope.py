"""REPORT.md section 6: how the mean is bounded, slope x learning rate."""

from __future__ import annotations

from experiments.report.collapse import paired_flags
from experiments.report.text import counts_ci


def section(doc) -> list[str]:
    """Section 6: episodes to a 90 % cut, final cut and collapses per slope and lr, and the default it implies."""
    rows = [s for s in doc["study"] if s["variant"] in ("spec (slope 1)", "slope 3", "slope 10")]
    lines = ["## 6. How the mean is bounded: slope x learning rate", "",
             "mu = 10 tanh(slope raw / 10): slope 1 (our specification reading, unit slope at zero), 3 and 10 "
             "(= 10 tanh(raw)); REINFORCE-with-baseline, 5 seeds, 20,000 episodes, deterministic evaluation every "
             "100 episodes.", "", "| slope | lr | episodes to a 90 % cut (mean over seeds, censored) | final cut (median "
             "over seeds) | collapsed [95 % exact CI over seeds] |", "|---|---|---|---|---|"]
    for s in rows:
        lines.append(f"| {s['variant'].replace('spec (slope 1)', '1').replace('slope ', '')} | {s['lr']:g} | "
                     f"{s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {counts_ci(s['collapsed'])} |")
    by = {(s["variant"], s["lr"]): s for s in rows}
    one = "spec (slope 1)"
    best_final = all(by[(one, lr)]["final_cut_median"] >= max(by[(v, lr)]["final_cut_median"] for v in ("slope 3", "slope 10"))
                     for lr in (1e-4, 1e-5))
    fewest = by[(one, 1e-3)]["n_collapsed"] <= min(by[(v, 1e-3)]["n_collapsed"] for v in ("slope 3", "slope 10"))
    ps = [paired_flags(by[(one, 1e-3)], by[(v, 1e-3)])["p"] for v in ("slope 3", "slope 10")]
    lines += ["", "A steeper slope reaches a 90 % cut sooner (lr 1e-5: "
              f"{by[(one, 1e-5)]['cut90_rmst']:.0f} episodes at slope 1, {by[('slope 3', 1e-5)]['cut90_rmst']:.0f} at 3, "
              f"{by[('slope 10', 1e-5)]['cut90_rmst']:.0f} at 10), which is why it wins short trainings, but ends "
              f"{'lower' if best_final else 'no higher'} over the full budget (median final cut at lr 1e-4: "
              f"{by[(one, 1e-4)]['final_cut_median']:.3f}, {by[('slope 3', 1e-4)]['final_cut_median']:.3f}, "
              f"{by[('slope 10', 1e-4)]['final_cut_median']:.3f}) and does not prevent the collapse at lr 1e-3 "
              f"({by[(one, 1e-3)]['n_collapsed']}, {by[('slope 3', 1e-3)]['n_collapsed']}, "
              f"{by[('slope 10', 1e-3)]['n_collapsed']} of 5; exact McNemar p of slope 1 against 3 and 10 on the same "
              f"5 seeds: {ps[0]:.2f}, {ps[1]:.2f}). "
              + ("**Default: slope 1**, the best median final cut with the paper's budget and no more collapses; "
                 "`--mean-slope 10` for budgets of a few hundred episodes." if best_final and fewest else
                 "The evidence does not single out slope 1; see the table."), ""]
    return lines
