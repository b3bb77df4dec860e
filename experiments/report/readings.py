"""REPORT.md section 1: the readings of the reward and the return, and which stopping rule reacts
to learning."""

from __future__ import annotations

from experiments.report.text import LRS, SHORT, stop_range


def section(doc) -> list[str]:
    """Section 1: return ranges and literal-rule stops per reading, then every candidate rule's stops."""
    rd, budget = doc["readings"], doc["budget"]
    lines = ["## 1. Readings of the reward and the return", "",
             "The paper does not say at which rate the reward (15) is collected or which return the stopping "
             "rule sees. Both are parameters (`--reward-rate control|substeps`, `--stop-return "
             "discounted|undiscounted|eval`). Return ranges: *untrained* = the range over the 30 runs of the mean "
             "of their first 100 episodes (FL + exploration with sigma = 1); *best* = the best run's mean over "
             "its last 100 episodes (full-horizon trainings, exploration on). Stop episodes of the literal rule "
             "(window 400, patience 400, absolute delta 500), applied afterwards to the full-horizon returns "
             "(exact: a run is identical up to its stop), range over the 5 seeds.", "",
             "| reward rate | return | untrained | best learned | " + " | ".join(
                 f"{SHORT[a]} {lr:g}" for a in ("baseline", "reinforce") for lr in LRS) + " |",
             "|---|---|---|---|" + "---|" * 6]
    for rg, st in zip(rd["ranges"], rd["delta500"]):
        cells = [stop_range(st["stops"][f"{a} {lr:g}"], budget) for a in ("baseline", "reinforce") for lr in LRS]
        lines.append(f"| {rg['reward_rate']} | {rg['return']} | {rg['untrained'][0]:.0f} to {rg['untrained'][1]:.0f} | "
                     f"{rg['best']:.1f} | " + " | ".join(cells) + " |")
    at800 = []
    for rg, st in zip(rd["ranges"], rd["delta500"]):
        v = [budget if x is None else x for xs in st["stops"].values() for x in xs]
        at800.append(f"{rg['reward_rate']}/{rg['return']}: {sum(x == 800 for x in v)} of {len(v)} runs at 800, "
                     f"the latest at {max(v)}")
    lines += ["", "Summed over the substeps the reward is about 10 times larger, and the returns with it, but a "
              "400-episode window still almost never moves by 500: the literal rule stops runs at episode 800, the "
              "earliest it can (window + patience), whatever they have learned (" + "; ".join(at800) + ").", "",
              "### Which rule reacts to learning", "",
              "Every candidate rule applied afterwards to the same full-horizon trainings: stop episodes (range over "
              "5 seeds; 'never' = trains the whole budget) and the median cut of FL's steady error (deterministic "
              "evaluation) at the stop. A rule that reacts to learning stops slow learners later than fast ones "
              "and stops near the final cut.", "",
              "| rule (window, patience in episodes) | " + " | ".join(
                  f"{SHORT[a]} {lr:g}" for a in ("baseline", "reinforce") for lr in LRS) + " |",
              "|---|" + "---|" * 6]
    for rule in rd["rules"]:
        cells = []
        for a in ("baseline", "reinforce"):
            for lr in LRS:
                rows = rule["settings"][f"{a} {lr:g}"]
                cuts = sorted(r["cut_at_stop"] for r in rows)
                cells.append(f"{stop_range([r['stop'] for r in rows], budget)} (cut {cuts[len(cuts) // 2]:.2f})")
        lines.append(f"| {rule['name']} | " + " | ".join(cells) + " |")
    finals = {f"{a} {lr:g}": sorted(r["final_cut"] for r in rd["rules"][0]["settings"][f"{a} {lr:g}"])
              for a in ("baseline", "reinforce") for lr in LRS}
    lines += ["| (cut after all 20,000 episodes) | " + " | ".join(
        f"{v[len(v) // 2]:.2f}" for v in finals.values()) + " |", "",
        "Rules on the training returns (absolute, relative or spread thresholds, discounted or not) all fire early "
        "and at scattered episodes: the reference is re-drawn every 400 episodes (the window), and the window "
        "means of a converged run scatter by more than exploration noise explains, so window-to-window changes are "
        "reference draws, not learning. The periodic deterministic evaluation (mean policy, 8 fixed initial "
        "conditions, nominal reference) changes only when the policy does. **Default** (`make sweep`, "
        "`python -m aerojax.sweep`, `aerojax.train`): the rule on the evaluation's G_0 every 200 episodes, window "
        "2,000, patience 2,000, relative delta 0.01 (a window must beat the best one by 1 % of its level in W1); "
        "its row in the table: " + _default_summary(rd, budget) + ". Shorter windows on the evaluations stop runs "
        "during the noisy early phase. The literal rule stays available as `--preset paper`.", ""]
    return lines


def _default_summary(rd, budget) -> str:
    """The default rule's mean stop episode per setting (a run that never stops counts at the budget)."""
    rule = next(r for r in rd["rules"] if "(default)" in r["name"])
    parts = []
    for a in ("baseline", "reinforce"):
        for lr in LRS:
            rows = rule["settings"][f"{a} {lr:g}"]
            stops = [budget if r["stop"] is None else r["stop"] for r in rows]
            parts.append(f"{SHORT[a]} {lr:g} stops at {sum(stops) / len(stops):.0f} episodes on average")
    return "; ".join(parts)
