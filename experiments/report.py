"""Render experiments/REPORT.md from experiments/results/results.json (never edited by hand).

`python experiments/report.py` re-renders REPORT.md from the committed JSON; tests/test_report.py
checks that the committed REPORT.md is exactly what this renders. Verdicts are computed here from
the numbers with the criteria stated in the report.
"""

from __future__ import annotations

import json
import pathlib

HERE = pathlib.Path(__file__).resolve().parent
LRS = (1e-3, 1e-4, 1e-5)
NAMES = {"baseline": "REINFORCE-with-baseline", "reinforce": "REINFORCE"}
SHORT = {"baseline": "baseline", "reinforce": "REINFORCE"}
FIGURES = ("fig3_paper", "fig3_full", "eval_full", "collapse_study", "fig4_paper", "fig4_full", "fig5_paper",
           "fig5_full", "sensitivity")


def _row(doc, training, algo, lr):
    return next(r for r in doc["trainings"][training]["settings"] if r["algo"] == algo and r["lr"] == lr)


def _ci(c, fmt="{:.1f}"):
    m, _, lo, hi = c
    return f"{fmt.format(m)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def _eps(xs, budget=None):
    return ", ".join("never" if x is None else f"{x}" for x in xs)


def _range(xs, budget):
    v = [budget if x is None else x for x in xs]
    never = sum(x is None for x in xs)
    txt = f"{min(v)}-{max(v)}" if min(v) != max(v) else f"{v[0]}"
    return txt + (f" ({never} never)" if never else "")


def _verdict(oks):
    return "reproduced" if all(oks) else ("partly" if any(oks) else "not reproduced")


# ------------------------------------------------------------------ claims

def claims(doc) -> list[tuple[str, str, str]]:
    """(claim, verdict, evidence) for the paper's claims, computed from the results."""
    out, budget = [], doc["budget"]
    # 1: higher final return and faster convergence at all three learning rates (full horizon)
    oks, ev = [], []
    for lr in LRS:
        b, r = _row(doc, "full", "baseline", lr), _row(doc, "full", "reinforce", lr)
        higher = b["final_return_ci"][2] > r["final_return_ci"][3]
        lower = b["final_return_ci"][3] < r["final_return_ci"][2]
        faster_t = b["conv_train_rmst"] < r["conv_train_rmst"]
        faster_e = b["conv_eval_rmst"] < r["conv_eval_rmst"]
        oks.append(higher and faster_t and faster_e)
        rel = "higher" if higher else ("lower" if lower else "overlapping")
        ev.append(f"lr {lr:g}: final return {b['final_return_ci'][0]:.1f} vs {r['final_return_ci'][0]:.1f} "
                  f"(baseline {rel}, 95 % intervals); mean episodes to convergence, censored at {budget}, "
                  f"training curve {b['conv_train_rmst']:.0f} vs {r['conv_train_rmst']:.0f}, evaluations "
                  f"{b['conv_eval_rmst']:.0f} vs {r['conv_eval_rmst']:.0f}; final cut of FL's steady error "
                  f"{b['final_eval_cut_ci'][0]:.2f} vs {r['final_eval_cut_ci'][0]:.2f}")
    out.append(("1. REINFORCE-with-baseline reaches a higher final return and converges faster than REINFORCE "
                "at all three learning rates", _verdict(oks), "; ".join(ev)))
    # 2: baseline at 1e-4 stable in about 2,500 episodes
    b = _row(doc, "full", "baseline", 1e-4)
    col = next(s for s in doc["study"] if s["variant"] == "spec (slope 1)" and s["lr"] == 1e-4)
    ok = all(c is not None and c <= 5000 for c in b["conv_eval"]) and col["n_collapsed"] == 0
    out.append(("2. At lr 1e-4 the baseline variant is stable in about 2,500 episodes", "reproduced" if ok else
                "not reproduced",
                f"evaluation convergence per seed: {_eps(b['conv_eval'])} episodes, no seed collapses "
                f"({col['n_collapsed']} of {len(col['collapsed'])}); the exploring training return converges "
                f"later ({_eps(b['conv_train'])}): it keeps creeping up as sigma shrinks, which is not the "
                f"compensator improving"))
    # 3: REINFORCE at 1e-5 has not converged after 15,000 episodes
    r = _row(doc, "full", "reinforce", 1e-5)
    late = [c is None or c > 15000 for c in r["conv_eval"]]
    late_t = [c is None or c > 15000 for c in r["conv_train"]]
    still = r["still_improving_15000"]
    out.append(("3. REINFORCE at lr 1e-5 has not converged after 15,000 episodes", _verdict(late),
                f"evaluation convergence per seed: {_eps(r['conv_eval'])} ({sum(late)} of {len(late)} after 15,000); "
                f"training curve {_eps(r['conv_train'])} ({sum(late_t)} after 15,000); still improving after "
                f"15,000 (last 1,000 episodes > 5 % better than episodes 14,001-15,000): {sum(bool(s) for s in still)} "
                f"of {len(still)}; final cut of FL's error only {r['final_eval_cut_ci'][0]:.2f}"))
    # 4 and 5: evaluation with and without disturbance
    for key, claim in (("evaluation", "4. FL + compensator tracks better than FL alone, with similar control effort"),
                       ("robustness", "5. The compensator keeps its benefit under the injected disturbance "
                                      "without retraining")):
        parts, verdicts = [], []
        for t in ("paper", "full"):
            seeds = doc[key][t]["per_seed"]
            better = [s["fl_rl"]["rmse_steady"] < s["fl"]["rmse_steady"] for s in seeds]
            effort = [abs(s["fl_rl"]["rms_voltage"] / s["fl"]["rms_voltage"] - 1) <= 0.1 for s in seeds]
            ratio = [s["fl_rl"]["rmse_steady"] / s["fl"]["rmse_steady"] for s in seeds]
            verdicts.append(_verdict([a and (key == "robustness" or e) for a, e in zip(better, effort)]))
            dv = _mean([s["fl_rl"]["rms_voltage"] / s["fl"]["rms_voltage"] - 1 for s in seeds]) * 100
            parts.append(f"{TITLES[t]}: steady RMS error FL + RL / FL = {min(ratio):.2f} to {max(ratio):.2f} "
                         f"({sum(better)}/{len(seeds)} seeds better), RMS voltage {dv:+.1f} %")
        out.append((claim, verdicts[0] if verdicts[0] == verdicts[1] else "partly", "; ".join(parts)))
    # 6: robustness to parameter variations (abstract)
    pr = doc["param_robustness"]
    adv = [row["fl"]["rmse_steady"] / row["fl_rl_rmse_steady"][0] for row in pr]
    better = [row["fl_rl_rmse_steady"][2] < row["fl"]["rmse_steady"] for row in pr]
    desc = "; ".join(f"S = {row['param_spread']:.1f}{' + d(t)' if row['disturbance'] else ''}: "
                     f"{row['fl']['rmse_steady']:.4f} vs {row['fl_rl_rmse_steady'][0]:.4f} rad ({a:.1f}x)"
                     for row, a in zip(pr, adv))
    out.append(("6. Strong robustness to parameter variations (abstract)", "partly" if all(better) and adv[-2] < 0.5 * adv[0]
                else _verdict(better), f"steady RMS error FL vs FL + RL (5 seeds x 100 runs), true plant within "
                f"+-S of Table 1: {desc}. Better at every S, but the advantage shrinks from {adv[0]:.0f}x to "
                f"{min(adv):.1f}x"))
    return out


TITLES = {"paper": "paper protocol (--preset paper)", "full": "full horizon (20,000 episodes, no stopping)"}


# ------------------------------------------------------------------ sections

def _readings(doc) -> list[str]:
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
        cells = [_range(st["stops"][f"{a} {lr:g}"], budget) for a in ("baseline", "reinforce") for lr in LRS]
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
                cells.append(f"{_range([r['stop'] for r in rows], budget)} (cut {cuts[len(cuts) // 2]:.2f})")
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
    rule = next(r for r in rd["rules"] if "(default)" in r["name"])
    parts = []
    for a in ("baseline", "reinforce"):
        for lr in LRS:
            rows = rule["settings"][f"{a} {lr:g}"]
            stops = [budget if r["stop"] is None else r["stop"] for r in rows]
            parts.append(f"{SHORT[a]} {lr:g} stops at {sum(stops) / len(stops):.0f} episodes on average")
    return "; ".join(parts)


def _training(doc, t) -> list[str]:
    conv = t == "full"
    lines = [f"### Training: {TITLES[t]}", "", f"![Fig. 3 analogue](results/fig3_{t}.png)", "",
             "| algorithm | lr | episodes (per seed) | final return [95 % CI] | final cut of FL's error [95 % CI] |"
             + (" convergence, training curve (per seed; mean, censored) | convergence, evaluations |" if conv else ""),
             "|---|---|---|---|---|" + ("---|---|" if conv else "")]
    for row in doc["trainings"][t]["settings"]:
        eps = sorted(set(row["episodes"]))
        line = (f"| {NAMES[row['algo']]} | {row['lr']:g} | {', '.join(map(str, eps))} | {_ci(row['final_return_ci'])} | "
                f"{_ci(row['final_eval_cut_ci'], '{:.2f}')} |")
        if conv:
            line += (f" {_eps(row['conv_train'])}; {row['conv_train_rmst']:.0f} | "
                     f"{_eps(row['conv_eval'])}; {row['conv_eval_rmst']:.0f} |")
        lines.append(line)
    lines.append("")
    return lines


def _slope_pct(col, which) -> str:
    """d mu / d raw relative to its value at zero, 1 - tanh(x)^2, at the largest/smallest raw / bound."""
    import math
    xs = [d["final_policy"]["median_raw_over_bound"] for d in col]
    x = max(xs) if which == "max" else min(xs)
    return f"{100 * (1 - math.tanh(x) ** 2):.0f}"


def _collapse(doc) -> list[str]:
    c = doc["collapse"]
    dg = c["diagnosis"]
    n = sum(d["collapsed"] for d in dg)
    lines = ["## 3. The late collapse of REINFORCE-with-baseline at lr 1e-3", "",
             f"In the full-horizon training {n} of {len(dg)} seeds of REINFORCE-with-baseline at lr 1e-3 collapse "
             "(their last evaluation leaves a larger steady error than FL alone). Which settings collapse: " +
             "; ".join(f"{k}: {sum(v)}/{len(v)}" for k, v in c["contrast"].items()) + ".", "",
             "Per seed (`python experiments/collapse.py experiments/runs/full`): the evaluations' steady RMSE, "
             "then the per-episode diagnostics averaged over the 1,000 episodes before the onset (for a seed that "
             "does not collapse: before its best evaluation + 1,000) and over the last 1,000, and one training "
             "episode of the final policy.", "",
             "| seed | collapse onset | eval steady RMSE FL / best / final (rad) | phase | log sigma | mean, max abs mu "
             "(rad/s^2) | critic RMS error | actor, critic gradient norm | final policy: std of GAE advantages, "
             "median abs raw / bound |", "|---|---|---|---|---|---|---|---|---|"]
    for d in dg:
        fp = d["final_policy"]
        for k, ph in enumerate(("before", "last")):
            p = d[ph]
            head = (f"| {d['seed']} | {d['onset_episode'] if d['collapsed'] else 'none'} | "
                    f"{d['fl_eval_rmse']:.4f} / {d['best_eval_rmse']:.4f} / {d['final_eval_rmse']:.4f} |") if k == 0 \
                else "| | | |"
            tail = f" {fp['adv_std']:.1f}, {fp['median_raw_over_bound']:.2f} |" if k == 0 else " |"
            lines.append(f"{head} {ph} | {p['log_std']:+.2f} | {p['mu_abs_mean']:.2f}, {p['mu_abs_max']:.2f} | "
                         f"{p['critic_rmse']:.1f} | {p['grad_norm_actor']:.0f}, {p['grad_norm_critic']:.3f} |{tail}")
    col = [d for d in dg if d["collapsed"]]
    ok = [d for d in dg if not d["collapsed"]]
    lines += ["", "**Mechanism.** "
              f"(i) It is not a collapse of exploration: log sigma stays at {min(d['last']['log_std'] for d in dg):+.2f} "
              "or above. (ii) It is not a saturated tanh trap either: the collapsed mean sits at "
              f"{min(d['last']['mu_abs_mean'] for d in col):.1f}-{max(d['last']['mu_abs_mean'] for d in col):.1f} rad/s^2, "
              f"raw output {min(d['final_policy']['median_raw_over_bound'] for d in col):.1f}-"
              f"{max(d['final_policy']['median_raw_over_bound'] for d in col):.1f} bounds, where the slope of the bound "
              f"is still {_slope_pct(col, 'max')}-{_slope_pct(col, 'min')} % of its value at zero. "
              f"(iii) The actor's gradient is clipped in every episode of every run (smallest norm before clipping "
              f"{c['min_grad_norm_actor']:.1f} against the clip {c['max_grad_norm']}), so each update is a "
              "fixed-length step whatever the advantages say: a floor on the advantage normalisation, or any "
              "rescaling of the weights, cannot change a single update (their direction is unchanged). "
              "(iv) The critic is the weak link: before the onset its RMS error is "
              f"{min(d['before']['critic_rmse'] for d in col):.0f}-{max(d['before']['critic_rmse'] for d in col):.0f} "
              f"in collapsing seeds against {min(d['last']['critic_rmse'] for d in ok):.0f}-"
              f"{max(d['last']['critic_rmse'] for d in ok):.0f} in the seeds that converge; after it, "
              f"{min(d['last']['critic_rmse'] for d in col):.0f}-{max(d['last']['critic_rmse'] for d in col):.0f}, "
              "the size of the returns themselves. With lr 1e-3 one bad step raises |mu| and the return drops by "
              "hundreds; V(s) cannot follow, because in that regime the return-to-go depends on the time left "
              "(r = -|eta| ln(1 + t)) and the critic sees no time. The GAE advantages (beta = 0.98) then carry the "
              "critic's error rather than the action's effect; the normalised, clipped steps follow them further, "
              "and the policy settles on a large constant d_hat. Vanilla REINFORCE, whose weights are the "
              "unbiased G_t, does not collapse.", "",
              "### Remedies (options; the paper's specification stays the default)", "",
              "REINFORCE-with-baseline, 5 seeds, 20,000 episodes without stopping. `critic_time`: the critic sees "
              "t / duration as a fifth input (`--critic-time`); `value_scale 1000`: the critic's output scale 1000 "
              "instead of 100 (`--value-scale 1000`), so it follows large returns 10x faster; `slope S`: "
              "mu = 10 tanh(S raw / 10) (`--mean-slope S`, section 6). Collapsed seeds, the mean episode to a 90 % "
              "cut of FL's steady error (censored at 20,000), and the median final cut.", "",
              "![collapse study](results/collapse_study.png)", "",
              "| variant | lr | collapsed | episodes to a 90 % cut (per seed; mean) | final cut (median) | "
              "prevents the collapse without hurting lr 1e-4? |", "|---|---|---|---|---|---|"]
    spec = {s["lr"]: s for s in doc["study"] if s["variant"] == "spec (slope 1)"}
    for s in doc["study"]:
        verdict = ""
        if s["lr"] == 1e-3 and s["variant"] != "spec (slope 1)":
            at4 = next(x for x in doc["study"] if x["variant"] == s["variant"] and x["lr"] == 1e-4)
            prevents = s["n_collapsed"] == 0
            hurts = at4["n_collapsed"] > 0 or at4["final_cut_median"] < spec[1e-4]["final_cut_median"] - 0.01 \
                or at4["cut90_rmst"] > 1.5 * spec[1e-4]["cut90_rmst"]
            verdict = ("**yes**" if prevents and not hurts else
                       ("prevents it, but hurts lr 1e-4" if prevents else "no"))
        lines.append(f"| {s['variant']} | {s['lr']:g} | {s['n_collapsed']}/{len(s['collapsed'])} | "
                     f"{_eps(s['cut90_episode'])}; {s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {verdict} |")
    lines.append("")
    return lines


def _slope(doc) -> list[str]:
    rows = [s for s in doc["study"] if s["variant"] in ("spec (slope 1)", "slope 3", "slope 10")]
    lines = ["## 6. How the mean is bounded: slope x learning rate", "",
             "mu = 10 tanh(slope raw / 10): slope 1 (our specification reading, unit slope at zero), 3 and 10 "
             "(= 10 tanh(raw)); REINFORCE-with-baseline, 5 seeds, 20,000 episodes, deterministic evaluation every "
             "100 episodes.", "", "| slope | lr | episodes to a 90 % cut (mean, censored) | final cut (median) | "
             "collapsed |", "|---|---|---|---|---|"]
    for s in rows:
        lines.append(f"| {s['variant'].replace('spec (slope 1)', '1').replace('slope ', '')} | {s['lr']:g} | "
                     f"{s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {s['n_collapsed']}/{len(s['collapsed'])} |")
    by = {(s["variant"], s["lr"]): s for s in rows}
    one = "spec (slope 1)"
    best_final = all(by[(one, lr)]["final_cut_median"] >= max(by[(v, lr)]["final_cut_median"] for v in ("slope 3", "slope 10"))
                     for lr in (1e-4, 1e-5))
    fewest = by[(one, 1e-3)]["n_collapsed"] <= min(by[(v, 1e-3)]["n_collapsed"] for v in ("slope 3", "slope 10"))
    lines += ["", "A steeper slope reaches a 90 % cut sooner (lr 1e-5: "
              f"{by[(one, 1e-5)]['cut90_rmst']:.0f} episodes at slope 1, {by[('slope 3', 1e-5)]['cut90_rmst']:.0f} at 3, "
              f"{by[('slope 10', 1e-5)]['cut90_rmst']:.0f} at 10), which is why it wins short trainings, but ends "
              f"{'lower' if best_final else 'no higher'} over the full budget (final cut at lr 1e-4: "
              f"{by[(one, 1e-4)]['final_cut_median']:.3f}, {by[('slope 3', 1e-4)]['final_cut_median']:.3f}, "
              f"{by[('slope 10', 1e-4)]['final_cut_median']:.3f}) and does not prevent the collapse at lr 1e-3 "
              f"({by[(one, 1e-3)]['n_collapsed']}, {by[('slope 3', 1e-3)]['n_collapsed']}, "
              f"{by[('slope 10', 1e-3)]['n_collapsed']} of 5). "
              + ("**Default: slope 1**, the best final cut with the paper's budget and no more collapses; "
                 "`--mean-slope 10` for budgets of a few hundred episodes." if best_final and fewest else
                 "The evidence does not single out slope 1; see the table."), ""]
    return lines


def _eval_section(doc, t, key) -> list[str]:
    ev = doc[key][t]
    fig = "fig4" if key == "evaluation" else "fig5"
    what = "random initial conditions" if key == "evaluation" else "random initial conditions and injected disturbance"
    lines = [f"#### {TITLES[t]}, {what}", "", f"![{fig}](results/{fig}_{t}.png)", "",
             "| metric | FL alone (100 runs, mean [95 % CI]) | FL + RL, seed 0 (100 runs) | "
             "FL + RL across seeds (mean [95 % CI] of seed means) |", "|---|---|---|---|"]
    s0 = next(s for s in ev["per_seed"] if s["seed"] == 0)
    for m in ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage"):
        fl = (s0["fl"][m], 0, *s0["fl"]["ci95"][m])
        rl = (s0["fl_rl"][m], 0, *s0["fl_rl"]["ci95"][m])
        lines.append(f"| {m} | {_ci(fl, '{:.4f}')} | {_ci(rl, '{:.4f}')} | {_ci(ev['fl_rl_across_seeds'][m], '{:.4f}')} |")
    lines.append("")
    return lines


def _param_robustness(doc) -> list[str]:
    lines = ["## 4. Robustness to parameter variations", "",
             "`python -m aerojax.evaluate --param-spread S` (and `experiments/robustness.py`): per evaluation run "
             "the true plant's I_p, M_b, D_m, K_v, D_t are drawn uniformly within +-S of Table 1 (seeded); the "
             "controller keeps the nominal model and the compensator trained on Table 1 (full horizon, "
             "REINFORCE-with-baseline, lr 1e-4). FL: mean over the 100 runs (FL does not depend on the seed); "
             "FL + RL: mean over 5 seeds of the 100-run means, 95 % interval over seeds.", "",
             "| S | disturbance | FL steady RMSE (rad) | FL + RL steady RMSE (rad) [95 % CI] | FL RMS voltage (V) | "
             "FL + RL RMS voltage (V) [95 % CI] |", "|---|---|---|---|---|---|"]
    for r in doc["param_robustness"]:
        a, v = r["fl_rl_rmse_steady"], r["fl_rl_rms_voltage"]
        lines.append(f"| {r['param_spread']:.1f} | {'yes' if r['disturbance'] else 'no'} | {r['fl']['rmse_steady']:.4f} | "
                     f"{a[0]:.4f} [{a[1]:.4f}, {a[2]:.4f}] | {r['fl']['rms_voltage']:.2f} | {v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}] |")
    lines += ["", "The compensator learned Table 1's particular mismatch between the true plant and the nominal "
              "model, not a robust correction: its advantage over FL shrinks quickly as the true plant moves away "
              "from the one it was trained on.", ""]
    return lines


CONTROLLERS = {"fl": "FL", "fl_rl": "FL + RL", "fl_rl_aero2": "FL + RL (trained on aero2)",
               "fl_rl_sat24": "FL + RL (trained at +-24 V)", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO"}


def _cell(c, m, fmt="{:.4f}"):
    v = c[m]
    return f"{fmt.format(v[0])} [{fmt.format(v[1])}, {fmt.format(v[2])}]"


def _controllers(doc) -> list[str]:
    rows = doc["controllers"]
    by = {r["condition"]: r for r in rows}
    lines = ["## 5. FL + RL against classical compensators, saturation, sensors and the AERO 2 preset", "",
             "`python experiments/controllers.py experiments/runs`: every controller on the same 100 runs per "
             "condition (`python -m aerojax.evaluate --controller fl fl_rl fl_smc fl_eso` with the condition's flags). "
             "FL + SMC: smooth sliding-mode term, k = the bound of the lumped disturbance on the simulated plant, "
             "phi from the 10 Hz hold; FL + ESO: linear extended state observer, bandwidth 0.5 / dt = 5 rad/s; both "
             "by the rules written in aerojax/baselines.py, not tuned on these numbers. FL + RL: the full-horizon "
             "REINFORCE-with-baseline compensator (lr 1e-4) trained on Table 1's plant without saturation, sensors "
             "or disturbance; for the AERO 2 rows also the one trained on the AERO 2 preset (`--plant aero2`), and "
             "for +-24 V the one trained with that limit (`--v-max 24`). Sensor: the AERO 2 pitch encoder (2880 "
             "counts/rev) and the rate measured with 0.02 rad/s noise, or estimated by a filtered difference "
             "(tau = 0.1 s) of the quantised pitch (aerojax/sensors.py). aero2: Quanser's published AERO 2 values "
             "(User Manual Table 2.2; K_v from Table 1) with its +-24 V, FL still designed with Table 1's "
             "controller model. Steady RMSE (rad, t >= 10 s): FL, SMC, ESO: mean over the 100 runs [95 % interval "
             "over runs]; FL + RL: mean over 5 seeds of the 100-run means [95 % interval over seeds].", "",
             "| condition | " + " | ".join(CONTROLLERS.values()) + " |", "|---" * (len(CONTROLLERS) + 1) + "|"]
    for r in rows:
        lines.append(f"| {r['condition']} | " + " | ".join(_cell(r[c], "rmse_steady") if c in r else "" for c in CONTROLLERS)
                     + " |")
    sat = [r for r in rows if any(r[c]["saturation_fraction"][0] > 0 for c in CONTROLLERS if c in r)
           or r["config"].get("plant") == "aero2"]
    lines += ["", "Time at the voltage limit (fraction of the control periods, mean over runs or seeds):", "",
              "| condition | " + " | ".join(CONTROLLERS.values()) + " |", "|---" * (len(CONTROLLERS) + 1) + "|"]
    for r in sat:
        lines.append(f"| {r['condition']} | " + " | ".join(f"{r[c]['saturation_fraction'][0]:.2f}" if c in r else ""
                                                          for c in CONTROLLERS) + " |")
    nom, v24 = by["paper (Table 1)"], by["+-24 V"]
    a2, dev = by["aero2 (+-24 V)"], by["aero2 + disturbance + sensor"]
    best = min(("fl_smc", "fl_eso"), key=lambda c: nom[c]["rmse_steady"][0])
    lines += ["", "What the numbers say:",
              f"- On the paper's set-up the learned compensator is the most accurate: {_cell(nom['fl_rl'], 'rmse_steady')} "
              f"rad against {CONTROLLERS[best]}'s {_cell(nom[best], 'rmse_steady')} and FL's "
              f"{nom['fl']['rmse_steady'][0]:.4f}. Under the injected disturbance, which it never saw, and under the "
              f"parameter spread it loses that lead: {by['disturbance']['fl_rl']['rmse_steady'][0]:.4f} and "
              f"{by['parameter spread 0.2']['fl_rl']['rmse_steady'][0]:.4f} rad against SMC's "
              f"{by['disturbance']['fl_smc']['rmse_steady'][0]:.4f} / {by['parameter spread 0.2']['fl_smc']['rmse_steady'][0]:.4f}"
              f" and ESO's {by['disturbance']['fl_eso']['rmse_steady'][0]:.4f} / "
              f"{by['parameter spread 0.2']['fl_eso']['rmse_steady'][0]:.4f}: the observers estimate whatever "
              "the disturbance is, the network learned one plant's mismatch.",
              f"- Saturation removes every compensator's benefit on Table 1's plant: holding pi/4 there takes 37.5 V, "
              f"so at +-24 V FL is at the limit {v24['fl']['saturation_fraction'][0]:.0%} of the time and no "
              f"compensator can do better than the amplifier allows (steady RMSE FL {v24['fl']['rmse_steady'][0]:.3f}, "
              f"FL + RL {v24['fl_rl']['rmse_steady'][0]:.3f}, trained at +-24 V "
              f"{v24['fl_rl_sat24']['rmse_steady'][0]:.3f}, SMC {v24['fl_smc']['rmse_steady'][0]:.3f}, ESO "
              f"{v24['fl_eso']['rmse_steady'][0]:.3f} rad). The paper's task on Table 1's plant is outside the AERO 2's "
              "amplifier range; training with the limit does not recover the benefit.",
              f"- The sensors cost FL + RL little when the rate is measured ({by['sensor, measured rate']['fl_rl']['rmse_steady'][0]:.4f} "
              f"rad) and more when it is a filtered 10 Hz difference ({by['sensor, difference']['fl_rl']['rmse_steady'][0]:.4f} rad, "
              f"still below FL's {by['sensor, difference']['fl']['rmse_steady'][0]:.4f}, and below SMC's "
              f"{by['sensor, difference']['fl_smc']['rmse_steady'][0]:.4f} and ESO's "
              f"{by['sensor, difference']['fl_eso']['rmse_steady'][0]:.4f}); the encoder's step is 2.2 mrad "
              "(0.63 mrad RMS).",
              f"- On the AERO 2 preset the amplifier is no longer the limit (FL's largest voltage "
              f"{a2['fl']['max_abs_voltage'][0]:.1f} V on average over the runs, never saturated; pi/4 takes 10.7 V there), but Table 1's "
              f"controller model is further from the device: FL's steady RMSE is {a2['fl']['rmse_steady'][0]:.3f} rad. The "
              f"compensator trained on Table 1 does not transfer ({a2['fl_rl']['rmse_steady'][0]:.3f}); one trained on the "
              f"preset reaches {_cell(a2['fl_rl_aero2'], 'rmse_steady')} against SMC's "
              f"{a2['fl_smc']['rmse_steady'][0]:.4f} and ESO's {a2['fl_eso']['rmse_steady'][0]:.4f}, and with the "
              f"disturbance and the sensors together {dev['fl_rl_aero2']['rmse_steady'][0]:.4f} against "
              f"{dev['fl_smc']['rmse_steady'][0]:.4f} and {dev['fl_eso']['rmse_steady'][0]:.4f}. A compensator has to be "
              "trained on the plant it will run on; the classical ones need no training, and what the disturbance "
              f"and the sensors add to their error is smaller (SMC {a2['fl_smc']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_smc']['rmse_steady'][0]:.4f}, ESO {a2['fl_eso']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_eso']['rmse_steady'][0]:.4f}, FL + RL {a2['fl_rl_aero2']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_rl_aero2']['rmse_steady'][0]:.4f} rad).", ""]
    return lines


def _sensitivity(doc) -> list[str]:
    """Section 7 from doc["sensitivity"] (experiments/sensitivity.py, `make sensitivity`)."""
    sv = doc.get("sensitivity")
    if sv is None:
        return []
    g = sv["grid"]
    n_runs = len(sv["runs"])
    stopped = sum(r["reason"] == "early_stop" for r in sv["runs"])
    lines = ["## 7. Sensitivity to gamma, GAE beta and the learning rate", "",
             f"`make sensitivity` (experiments/sensitivity.py, not part of `make reproduce`; run on {sv['date']}, "
             f"training {sv['train_s'] / 60:.1f} min): REINFORCE-with-baseline, gamma "
             f"{{{', '.join(map(str, g['gamma']))}}} x beta {{{', '.join(map(str, g['gae_beta']))}}} x lr "
             f"{{{', '.join(f'{x:g}' for x in g['lr'])}}} x {g['seeds']} seeds = {n_runs} runs in one program "
             "(`--grid`), aerojax's default protocol (20,000-episode budget, the default stopping rule on the "
             f"evaluations: {stopped} of {n_runs} runs stopped early). A run is judged by its last deterministic "
             "evaluation (what it would deploy): steady RMSE, geometric mean over seeds; *vs paper*: the paired "
             "ratio (same seeds) to the paper's gamma 0.999, beta 0.98 at the same lr, with its 95 % interval. "
             f"FL alone: {sv['fl_rmse']:.4f} rad.", "",
             "![sensitivity](results/sensitivity.png)", "",
             "| lr | gamma | beta | steady RMSE (rad), geometric mean | mean [95 % CI] | vs paper [95 % CI] | "
             "undiscounted eval return | episodes |", "|---|---|---|---|---|---|---|---|"]
    for r in sv["settings"]:
        vp = r.get("vs_paper")
        vs = "(paper)" if vp is None else f"{vp[0]:.2f} [{vp[1]:.2f}, {vp[2]:.2f}]" + (" *" if vp[2] < 1 or vp[1] > 1 else "")
        m, _, lo, hi = r["rmse_ci"]
        lines.append(f"| {r['lr']:g} | {r['gamma']} | {r['gae_beta']} | {r['rmse_geo']:.4f} | {m:.4f} [{lo:.4f}, "
                     f"{hi:.4f}] | {vs} | {r['eval_return_sum_ci'][0]:.1f} | {_range(r['episodes'], 20000)} |")
    lines += ["", "\\* the interval excludes 1: the setting differs from the paper's at that lr.", "",
              "Main effects (geometric mean of the final steady RMSE over the other two factors and the seeds): "
              + "; ".join(f"{name} " + ", ".join(f"{e['level']:g}: {e['rmse_geo']:.4f}" for e in effs)
                          for name, effs in sv["effects"].items()) + ".", ""]
    lines += [_sensitivity_verdict(sv), "",
              "A likely reason for gamma's effect (a reading, not tested here): the reward (15) weights the error by "
              "ln(1 + t), so with gamma 0.999 (an effective horizon of 1,000 steps, longer than the 600-step "
              "episode) the return of every step is dominated by the late, heavily weighted errors; with gamma 0.99 "
              "(100 steps, 10 s) it reflects the response to the compensator's recent actions, a lower-variance "
              "signal for a compensator that is a function of the current state.", ""]
    return lines


def _sensitivity_verdict(sv) -> str:
    """Which of the paper's fixed choices matter, from the paired intervals."""
    better = [r for r in sv["settings"] if r.get("vs_paper") and r["vs_paper"][2] < 1]
    worse = [r for r in sv["settings"] if r.get("vs_paper") and r["vs_paper"][1] > 1]

    def names(rs):
        return ", ".join(f"gamma {r['gamma']} / beta {r['gae_beta']} at lr {r['lr']:g} "
                         f"({r['vs_paper'][0]:.2f}x)" for r in rs) or "none"

    eff = {k: max(e["rmse_geo"] for e in v) / min(e["rmse_geo"] for e in v) for k, v in sv["effects"].items()}
    order = sorted(eff, key=eff.get, reverse=True)
    n_cmp = sum("vs_paper" in r for r in sv["settings"])
    early = ", ".join(f"lr {lr:g}: {sum(r['episodes'] == sv['earliest_stop'] for r in sv['runs'] if r['lr'] == lr)} "
                      f"of {sum(r['lr'] == lr for r in sv['runs'])}" for lr in sv["grid"]["lr"])
    return ("Which choices matter: the largest main effect (ratio of the worst to the best level's geometric "
            "mean) is " + ", then ".join(f"{k} ({eff[k]:.1f}x)" for k in order) + ". Settings significantly "
            f"better than the paper's at the same lr: {names(better)}. Significantly worse: {names(worse)}. "
            f"These are {n_cmp} comparisons at 5 % each, so about {0.05 * n_cmp:.0f} could be flagged by chance; "
            "what carries weight is a direction that holds across the grid. The learning rate's effect is that of "
            "the whole protocol, stopping included: runs stopped at the earliest episode the rule allows "
            f"(window + patience = {sv['earliest_stop']}): {early}; a run that stops there has had its learning "
            f"rate decayed by only {100 * sv['earliest_stop'] / sv['budget']:.0f} %. " + _paper_levels(sv) + " "
            + _collapses(sv))


def _collapses(sv) -> str:
    """Runs whose last evaluation is worse than FL alone (the late collapse of section 3), per gamma and lr."""
    bad = [r for r in sv["runs"] if not r["rmse"] <= sv["fl_rmse"]]
    if not bad:
        return "No run ends worse than FL alone."
    cells = sorted({(r["gamma"], r["lr"]) for r in bad})
    per = ", ".join(f"{sum((r['gamma'], r['lr']) == c for r in bad)} of "
                    f"{sum((r['gamma'], r['lr']) == c for r in sv['runs'])} at gamma {c[0]:g}, lr {c[1]:g}" for c in cells)
    return (f"Runs whose last evaluation is worse than FL alone (the collapse of section 3): {per}; none in the "
            "other cells of the grid.")


def _paper_levels(sv) -> str:
    """Where the paper's gamma and beta stand among the levels of the main effects."""
    out = []
    for name, label in (("gamma", "gamma"), ("gae_beta", "beta")):
        effs = sorted(sv["effects"][name], key=lambda e: e["rmse_geo"])
        v = sv["grid"]["paper"][name]
        k = next(i for i, e in enumerate(effs) if e["level"] == v)
        place = "worst" if k == len(effs) - 1 else ("best" if k == 0 else f"number {k + 1}")
        out.append(f"{label} {v:g} is the {place} of {len(effs)} levels ({effs[k]['rmse_geo'] / effs[0]['rmse_geo']:.1f}x "
                   f"the best, {label} {effs[0]['level']:g})")
    return "Of the paper's fixed choices, " + "; ".join(out) + "."


def with_sensitivity(doc: dict) -> dict:
    """doc with results/sensitivity.json (when `make sensitivity` has run) as doc["sensitivity"]."""
    sens = HERE / "results" / "sensitivity.json"
    return {**doc, "sensitivity": json.loads(sens.read_text())} if sens.is_file() else doc


def load() -> dict:
    """results.json with the sensitivity study: what REPORT.md is rendered from."""
    return with_sensitivity(json.loads((HERE / "results" / "results.json").read_text()))


def render(doc) -> str:
    t = doc["timing"]
    tr = ", ".join(f"{k} {v / 60:.1f}" for k, v in t["train_s"].items())
    lines = ["# aerojax: reproduction of the paper's experiments", "",
             "Generated by `make reproduce` (experiments/reproduce.py, analysis in experiments/analysis.py) from "
             "experiments/results/results.json; do not edit by hand. Paper: Lima and Bessa, *Learning-based control "
             "of a single-DOF Aero system* (`../shared/paper.tex`, section 4).", "",
             f"Run on {doc['date']}, {doc['machine']}: trainings (min) {tr}; evaluation and analysis "
             f"{t['analysis_s'] / 60:.1f} min; `make reproduce` took {t['total_s'] / 60:.1f} min in all.", "",
             "## The claims", "", "| claim | verdict | our numbers |", "|---|---|---|"]
    for c, v, e in claims(doc):
        lines.append(f"| {c} | **{v}** | {e} |")
    lines += ["", "Criteria. *Convergence*: the first episode at which a curve's trailing mean has covered 90 % of the "
              "way from its first full window to its final level (training curve: 100-episode mean of G_0, final "
              "level = mean of its last 500 values; evaluations: G_0 of the deterministic evaluation every 100 "
              "episodes, mean of 5, final level = mean of the last 10); a run that never gets there is censored at "
              "the budget and counts there (restricted mean), never dropped. *Faster* (claim 1): a smaller "
              "restricted mean on both curves; *higher*: separated 95 % intervals of the final return. *Stable in "
              "about 2,500 episodes* (claim 2): every seed's evaluations converge by 5,000 episodes and no seed "
              "collapses. *Not converged after 15,000* (claim 3): evaluation convergence after 15,000 episodes (or "
              "never). *Cut*: 1 - steady RMSE of the deterministic evaluation / FL's. *Collapse*: the last "
              "evaluation's steady RMSE is above FL's.", "",
              "Why the curves of the paper and ours differ: the paper shows one run per setting; with 5 seeds the "
              "spread between seeds is often as large as the gap between settings, so orderings are judged on "
              "intervals. The exploring training return mixes sigma with the compensator's quality (it keeps rising "
              "as sigma shrinks), so every claim is also judged on the deterministic evaluations.", ""]
    lines += _readings(doc)
    lines += ["## 2. Training curves (Fig. 3 analogues)", "",
              f"Both algorithms x lr {{1e-3, 1e-4, 1e-5}} x {doc['seeds']} seeds (seed s shares initial networks and "
              "initial conditions across settings). Curves: 100-episode moving average of G_0, mean over seeds, "
              "band from the worst to the best seed. Final return: mean G_0 of each seed's last 100 trained "
              "episodes (exploration on); final cut: of FL's steady error, the run's last deterministic "
              "evaluation.", ""]
    lines += _training(doc, "paper") + _training(doc, "full")
    lines += ["Deterministic evaluations of the full-horizon training (steady RMSE, median over seeds):", "",
              "![evaluations](results/eval_full.png)", ""]
    lines += _collapse(doc)
    lines += _param_robustness(doc)
    lines += _controllers(doc)
    lines += _slope(doc)
    lines += _sensitivity(doc)
    lines += ["## Evaluation (Fig. 4 analogue) and robustness to the injected disturbance (Fig. 5 analogue)", "",
              "100 simulations, alpha(0) ~ U(pi/6, pi/3), alpha_dot(0) ~ U(-0.1, 0.1) (seed 0), nominal reference; "
              "FL alone vs FL + the deterministic compensator (Eq. (14)) of REINFORCE-with-baseline at lr 1e-4. "
              "Disturbance: d(t) = A_d [sin + cos + 0.2 sin cos](w_d t) with A_d ~ U(0.1, 0.5) rad/s^2, "
              "w_d ~ U(0.5, 2.0) rad/s per run, no retraining. The state does not contain d(t), and training never "
              "saw it, so the compensator reacts to it only through the state's response.", ""]
    for key in ("evaluation", "robustness"):
        for name in ("paper", "full"):
            lines += _eval_section(doc, name, key)
    lines += ["## Choices the paper leaves open", "", "| what | aerojax's choice |", "|---|---|"] + CHOICES + [""]
    return "\n".join(lines) + "\n"


CHOICES = [
    "| activation, input scaling | tanh hidden layers; no input scaling (the state is O(1) rad and rad/s) |",
    "| initialisation | orthogonal, gain sqrt 2; actor output gain 0.01 (initial d_hat ~ 0); log sigma = 0 (paper) |",
    "| bounded mean | mu = 10 tanh(raw / 10) in [-10, 10] rad/s^2 (`--mean-slope`, section 6) |",
    "| critic | V(s), output scale 100; critic loss = Eq. (12) / 100^2 (`--critic-time`, `--value-scale`, section 3) |",
    "| optimisers | one Adam per network, each after its own global-norm clip at 0.5; lr kappa (1 - u / 20,000) |",
    "| loss reduction | Eq. (11) summed over the 600 steps; weights normalised over the episode |",
    "| REINFORCE | Eq. (11) with normalised G_t; the critic's loss weight is 0 |",
    "| reward | r_k = -abs(eta(t_{k+1})) ln(1 + t_{k+1}), t in seconds, once per 0.1 s (`--reward-rate`, section 1) |",
    "| end of episode | the 60 s limit is terminal: V(s_T) = 0, G_T = 0 |",
    "| early stopping | W1 rule of aerojax/stopping.py on the deterministic evaluation's G_0 every 200 episodes, "
    "window 2,000, patience 2,000, relative delta 0.01 (section 1); `--preset paper`: 400, 400, absolute 500 on "
    "each episode's G_0 |",
    "| reference randomisation | A and omega uniform within +-20 % of pi/4 and pi/5, redrawn every 400 episodes |",
    "| disturbance ranges | A_d ~ U(0.1, 0.5) rad/s^2, w_d ~ U(0.5, 2.0) rad/s |",
    "| input saturation | none by default (as the paper; FL asks for up to about 40 V); `--v-max V`, and the "
    "AERO 2's +-24 V with `--plant aero2` (section 5) |",
    "| plant | Table 1 by default; `--plant aero2`: Quanser's Table 2.2 values, K_v from Table 1 (Quanser does not "
    "publish it), FL keeps Table 1's controller model |",
    "| sensors | the true state by default; `--sensor`: 2880-count pitch encoder, rate measured with 0.02 rad/s noise "
    "or (`--sensor-rate difference`) a first-order filtered difference, tau = 0.1 s (section 5) |",
    "| evaluation | deterministic mean policy, initial conditions from seed 0, nominal reference |",
]


def write(doc) -> None:
    (HERE / "REPORT.md").write_text(render(doc))


if __name__ == "__main__":
    write(load())
