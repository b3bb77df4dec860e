"""REPORT.md's table of the paper's claims: each claim's criterion, its verdict (computed from the
numbers by that criterion, stats.verdicts) and our numbers, then the definitions the criteria use."""

from __future__ import annotations

import numpy as np

from experiments.report.text import LRS, RERUN, TITLES, bound_note, counts_ci, eps, med_range, mean_of, setting_row
from experiments.stats.collapse import COLLAPSE_DEFINITION
from experiments.stats.exact import sign_test, smallest_sign_p
from experiments.stats.intervals import boot, paired, paired_order
from experiments.stats.verdicts import near, verdict

EFFORT = 0.10
"""Claim 4's 'similar control effort': |RMS voltage of FL + RL / FL's - 1| <= 10 % (our reading)."""
STABLE_BY = 5000
"""Claim 2's 'stable in about 2,500 episodes': the evaluations converge by 5,000 episodes."""
LATE_BY = 15000
"""Claim 3's 'has not converged after 15,000 episodes'."""
GATES = (0.15, 0.25, 0.35)
"""The learning-rate gates claim 3 is judged at: a plateau counts only if it starts while the lr is
still above this fraction of kappa (the criterion's own gate is doc["plateau"]["min_lr_fraction"],
25 %; the other two show whether the verdict depends on it)."""

CRITERIA = {
    1: "At each lr, over the 5 shared seeds (seed s of both algorithms starts from the same networks and sees the "
       "same conditions): *higher* = the paired 95 % bootstrap interval of the mean per-seed difference in final "
       "return (baseline minus REINFORCE) lies above 0; *faster* = the paired 95 % bootstrap interval of the mean "
       "per-seed difference in episodes to evaluation convergence (plateau criterion; a seed that does not converge "
       "counts at the 20,000-episode budget) lies below 0. Reproduced at an lr when both hold; the claim when they "
       "hold at all three. These are descriptive orderings, not tests: beside each, how many of the 5 seeds agree in "
       "sign and the exact two-sided sign test's p, which cannot go below 0.0625 with 5 seeds (all 5 agree), so no "
       "ordering here is called significant.",
    2: f"Every seed's evaluations converge (plateau criterion) by episode {STABLE_BY:,} (twice the paper's 2,500) "
       "and none of the 5 seeds collapses.",
    3: "Per seed: the evaluations have not converged (plateau criterion) by episode 15,000. With the learning-rate "
       "condition of the criterion (lr still above 25 % of kappa, i.e. before episode 15,000 of the linear decay over "
       "20,000) a plateau can only start before 15,000, so this means no plateau at all. Reproduced if every seed, "
       "partly if some. The verdict is the one at the 25 % gate; it is also computed at gates of 15 % and 35 % "
       "(plateaus starting before episodes 17,000 and 13,000) and flagged as *sensitive to the gate* when the three "
       "verdicts differ.",
    4: f"Per seed (each seed's compensator on the same 100 initial conditions as FL): *better* = its mean steady RMSE "
       f"below FL's; *similar effort* = its mean RMS voltage within +-{100 * EFFORT:.0f} % of FL's (our reading of "
       "'similar'). Per protocol: reproduced if every seed meets both, partly if some; the claim: reproduced if both "
       "protocols are, otherwise partly unless neither is.",
    5: "Per seed, under the injected disturbance (FL and FL + RL on the same 100 initial conditions and "
       "disturbances): the mean steady RMSE of FL + RL below FL's. Effort is not part of this claim. Per protocol "
       "and for the claim as in claim 4.",
    6: "*Better* at a spread S: the 95 % bootstrap interval over the 5 seeds of FL + RL's steady RMSE (each seed's "
       "mean over the same 100 perturbed plants) lies below FL's (FL does not depend on the seed: one value). "
       "*Strong*: the advantage FL / FL + RL at the largest spread (S = 0.3) is at least half that at S = 0. "
       "Reproduced: better at every S and strong; partly: better at every S but not strong, or better at some S.",
}



def _signs(a, b, more: str, less: str) -> str:
    """How many paired seeds agree in sign, with the exact two-sided sign test (stats.exact.sign_test)
    of a - b: e.g. 'baseline higher in all 5 seeds, sign test p = 0.062'. `more` names a > b
    ('baseline higher'), `less` the opposite word ('lower'); ties (a = b) are counted apart."""
    t = sign_test([x - y for x, y in zip(a, b)])
    n = t["positive"] + t["negative"] + t["zero"]
    ties = f", {t['zero']} tied" if t["zero"] else ""
    if t["positive"] == t["negative"]:
        return f"{t['positive']} of {n} seeds each way{ties}, sign test p = {t['p']:.3g}"
    k, word = (t["positive"], more) if t["positive"] > t["negative"] else (t["negative"], f"{more.split()[0]} {less}")
    agree = f"in all {n} seeds" if k == n else f"in {k} of {n} seeds{ties}"
    return f"{word} {agree}, sign test p = {t['p']:.3g}"


def late_at_gate(row, gate: float, stored_gate: float, budget: int, by: int) -> list[bool | None]:
    """Per seed of a settings row: True when its evaluations have not converged (plateau criterion)
    by episode `by` at the learning-rate gate `gate` (a plateau counts only if it starts while the
    lr, 1 - episode / budget of kappa, is above `gate`), False when they have, None when the
    results cannot tell. From the gate-free plateau starts (`plateau_start_eval`) when the analysis
    wrote them; else from `plateau_eval`, computed at `stored_gate`: a start found there is the
    start at every gate (the gate only accepts or rejects it); a seed without one at the stored gate
    has none at a higher gate, and at a lower gate can only have one starting at or after
    budget (1 - stored_gate), which decides `by` unless that episode is <= by."""
    def ok(e):
        return e is not None and 1.0 - e / budget > gate

    if "plateau_start_eval" in row:
        return [not (ok(e) and e <= by) for e in row["plateau_start_eval"]]
    out = []
    for e in row["plateau_eval"]:
        if e is not None:
            out.append(not (ok(e) and e <= by))
        elif gate >= stored_gate or budget * (1.0 - stored_gate) > by:
            out.append(True)
        else:
            out.append(None)
    return out


def _late_count(late) -> str:
    """'k of n' seeds not converged (with how many the results cannot tell)."""
    k = sum(x is True for x in late)
    unknown = sum(x is None for x in late)
    return f"{k} of {len(late)}" + (f" ({unknown} undecided)" if unknown else "")


def _conv(row, budget):
    """(per-seed plateau episodes or None when the results.json lacks them, censored times)."""
    pe = row.get("plateau_eval")
    if pe is None:
        return None, None
    return pe, [budget if x is None else x for x in pe]


def claims(doc) -> list[tuple[str, str, str, str]]:
    """(claim, criterion, verdict, evidence) for the paper's claims, computed from the results."""
    out, budget = [], doc["budget"]
    # 1: higher final return and faster convergence at all three learning rates (full horizon)
    oks, ev = [], []
    for lr in LRS:
        b, r = setting_row(doc, "full", "baseline", lr), setting_row(doc, "full", "reinforce", lr)
        word, (d, lo, hi) = paired_order(*paired(b, r, "final_return"))
        higher = word == "higher"
        pb, tb = _conv(b, budget)
        pr, tr = _conv(r, budget)
        txt = (f"lr {lr:g}: final return {mean_of(b['final_return']):.1f} vs {mean_of(r['final_return']):.1f}, paired "
               f"difference {d:+.1f} [{lo:+.1f}, {hi:+.1f}] ({'baseline ' + word if word != 'not distinguishable' else word}"
               f"; {_signs(*paired(b, r, 'final_return'), 'baseline higher', 'lower')}){bound_note(d, lo, hi)}")
        if tb is not None and tr is not None:
            if "seeds" in b and "seeds" in r:
                tb, tr = paired({"seeds": b["seeds"], "t": tb}, {"seeds": r["seeds"], "t": tr}, "t")
            fw, (dt, tlo, thi) = paired_order(tb, tr)
            faster = fw == "lower"
            txt += (f"; episodes to evaluation convergence (plateau, per seed) {eps(pb)} vs {eps(pr)}, restricted "
                    f"means {sum(tb) / len(tb):.0f} vs {sum(tr) / len(tr):.0f}, paired difference {dt:+.0f} "
                    f"[{tlo:+.0f}, {thi:+.0f}] ({'faster' if faster else ('slower' if fw == 'higher' else 'not distinguishable')}"
                    f"; {_signs(tr, tb, 'baseline faster', 'slower')}){bound_note(dt, tlo, thi)}")
        else:
            faster = None
            txt += f"; evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
        txt += (f"; for comparison only, the old 90 % criterion (restricted means): training curve "
                f"{b['conv_train_rmst']:.0f} vs {r['conv_train_rmst']:.0f}, evaluations {b['conv_eval_rmst']:.0f} vs "
                f"{r['conv_eval_rmst']:.0f}; final cut of FL's steady error, median {med_range(b['final_eval_cut'])} vs "
                f"{med_range(r['final_eval_cut'])}")
        oks.append(False if (not higher or faster is False) else (None if faster is None else True))
        ev.append(txt)
    out.append(("1. REINFORCE-with-baseline reaches a higher final return and converges faster than REINFORCE "
                "at all three learning rates", CRITERIA[1], verdict(oks), "; ".join(ev)))
    # 2: baseline at 1e-4 stable in about 2,500 episodes
    b = setting_row(doc, "full", "baseline", 1e-4)
    col = next(s for s in doc["study"] if s["variant"] == "spec (slope 1)" and s["lr"] == 1e-4)
    pb, _ = _conv(b, budget)
    no_col = col["n_collapsed"] == 0
    if pb is None:
        ok2 = False if not no_col else None
        conv_txt = f"evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
    else:
        ok2 = all(c is not None and c <= STABLE_BY for c in pb) and no_col
        conv_txt = f"evaluation convergence (plateau) per seed: {eps(pb)} episodes"
        latest = [c for c in pb if c is not None]
        if latest and near(max(latest), STABLE_BY, 0.1):
            conv_txt += f" (the latest, {max(latest)}, is close to the {STABLE_BY:,}-episode threshold)"
    out.append(("2. At lr 1e-4 the baseline variant is stable in about 2,500 episodes", CRITERIA[2],
                verdict([ok2]),
                f"{conv_txt}; collapsed seeds {counts_ci(col['collapsed'])} (exact 95 % interval of the fraction over the seeds); "
                f"for comparison only, the old 90 % criterion: evaluations {eps(b['conv_eval'])}, training curve "
                f"{eps(b['conv_train'])} (the exploring training return keeps creeping up as sigma shrinks, which is "
                "not the compensator improving)"))
    # 3: REINFORCE at 1e-5 has not converged after 15,000 episodes
    r = setting_row(doc, "full", "reinforce", 1e-5)
    pr, _ = _conv(r, budget)
    late_old = [c is None or c > LATE_BY for c in r["conv_eval"]]
    late_t = [c is None or c > LATE_BY for c in r["conv_train"]]
    still = r["still_improving_15000"]
    gate0 = {**PLATEAU, **doc.get("plateau", {})}["min_lr_fraction"]
    if pr is None:
        late = [None] * len(r["conv_eval"])
        conv_txt = f"evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
        v3 = verdict(late)
    else:
        late = [c is None or c > LATE_BY for c in pr]
        by_gate = {g: late_at_gate(r, g, gate0, budget, LATE_BY) for g in GATES}
        v_gate = {g: verdict(v) for g, v in by_gate.items()}
        main = v_gate.get(gate0, verdict(late))
        decided = {g: v for g, v in v_gate.items() if not v.startswith("not judged")}
        sensitive = len(set(decided.values())) > 1
        undecided = [g for g in GATES if g not in decided]
        v3 = main + (" (sensitive to the gate)" if sensitive else "") + (
            f" (undecided at the {', '.join(f'{100 * g:.0f} %' for g in undecided)} gate)" if undecided else "")
        conv_txt = (f"evaluation convergence (plateau, {100 * gate0:.0f} % gate) per seed: {eps(pr)} ({sum(late)} of "
                    f"{len(late)} not by 15,000); by learning-rate gate: " + "; ".join(
                        f"{100 * g:.0f} % (a plateau must start before episode {budget * (1 - g):,.0f}): "
                        f"{_late_count(v)} not converged by 15,000, '{v_gate[g]}'" for g, v in by_gate.items()))
        if sensitive:
            conv_txt += ("; **the verdict is sensitive to the gate**: the seeds' plateaus start at episodes "
                         f"{eps(pr)}, and the gates' limits are " + ", ".join(
                             f"{budget * (1 - g):,.0f} ({100 * g:.0f} %)" for g in GATES))
        if undecided:
            conv_txt += ("; at a gate below the analysis's own a seed without a plateau there could have one "
                         f"starting at episode {budget * (1 - gate0):,.0f} (the results hold no gate-free plateau "
                         f"starts; {RERUN})")
    out.append(("3. REINFORCE at lr 1e-5 has not converged after 15,000 episodes", CRITERIA[3], v3,
                f"{conv_txt}; for comparison only, the old 90 % criterion: evaluations {eps(r['conv_eval'])} "
                f"({sum(late_old)} after 15,000), training curve {eps(r['conv_train'])} ({sum(late_t)} after 15,000); "
                f"still improving after 15,000 (last 1,000 episodes > 5 % better than episodes 14,001-15,000): "
                f"{sum(bool(s) for s in still)} of {len(still)}; final cut of FL's error, median "
                f"{med_range(r['final_eval_cut'])}"))
    # 4 and 5: evaluation with and without disturbance
    for key, num, claim in (("evaluation", 4, "4. FL + compensator tracks better than FL alone, with similar control effort"),
                            ("robustness", 5, "5. The compensator keeps its benefit under the injected disturbance "
                                              "without retraining")):
        parts, verdicts, alt = [], [], {0.09: [], 0.11: []}
        for t in ("paper", "full"):
            seeds = doc[key][t]["per_seed"]
            better = [s["fl_rl"]["rmse_steady"] < s["fl"]["rmse_steady"] for s in seeds]
            dv = [s["fl_rl"]["rms_voltage"] / s["fl"]["rms_voltage"] - 1 for s in seeds]
            ratio = [s["fl_rl"]["rmse_steady"] / s["fl"]["rmse_steady"] for s in seeds]

            def judged(thr):
                return verdict([a and (key == "robustness" or abs(e) <= thr) for a, e in zip(better, dv)])

            verdicts.append(judged(EFFORT))
            for thr in alt:
                alt[thr].append(judged(thr))
            effort_ok = sum(abs(e) <= EFFORT for e in dv)
            txt = (f"{TITLES[t]}: steady RMS error FL + RL / FL = {min(ratio):.2f} to {max(ratio):.2f} "
                   f"({sum(better)}/{len(seeds)} seeds better), RMS voltage {100 * min(dv):+.2f} to {100 * max(dv):+.2f} % "
                   f"per seed")
            if key == "evaluation":
                txt += f" ({effort_ok}/{len(seeds)} within +-{100 * EFFORT:.0f} %)"
                closest = min(dv, key=lambda e: abs(abs(e) - EFFORT))
                if near(abs(closest), EFFORT):
                    txt += (f"; **hinges on the {100 * EFFORT:.0f} % threshold by a hair**: the seed nearest it is "
                            f"at {100 * closest:+.2f} %")
            parts.append(txt)
        overall = verdicts[0] if verdicts[0] == verdicts[1] else "partly"
        if key == "evaluation":
            flips = {thr: (v[0] if v[0] == v[1] else "partly") for thr, v in alt.items()}
            if any(f != overall for f in flips.values()):
                parts.append("the verdict moves with the effort threshold: " + ", ".join(
                    f"at {100 * thr:.0f} % it would be '{f}'" for thr, f in flips.items()) +
                    f" (at {100 * EFFORT:.0f} %: '{overall}'), so it is decided by where 'similar' is put")
        out.append((claim, CRITERIA[num], overall, "; ".join(parts)))
    # 6: robustness to parameter variations (abstract)
    pr = doc["param_robustness"]
    cis = []
    for row in pr:
        if "fl_rl_per_seed" in row:
            cis.append(boot(row["fl_rl_per_seed"]["rmse_steady"]))
        else:
            cis.append(tuple(row["fl_rl_rmse_steady"]))
    tinterval = any("fl_rl_per_seed" not in row for row in pr)
    adv = [row["fl"]["rmse_steady"] / c[0] for row, c in zip(pr, cis)]
    better = [c[2] < row["fl"]["rmse_steady"] for row, c in zip(pr, cis)]
    plain = [k for k, row in enumerate(pr) if not row["disturbance"]]
    k0 = min(plain, key=lambda k: pr[k]["param_spread"])
    k_max = max(plain, key=lambda k: pr[k]["param_spread"])
    keep = adv[k_max] / adv[k0]
    strong = keep >= 0.5
    desc = "; ".join(f"S = {row['param_spread']:.1f}{' + d(t)' if row['disturbance'] else ''}: "
                     f"{row['fl']['rmse_steady']:.4f} vs {c[0]:.4f} [{c[1]:.4f}, {c[2]:.4f}] rad ({a:.1f}x)"
                     for row, c, a in zip(pr, cis, adv))
    v6 = ("reproduced" if strong else "partly") if all(better) else ("partly" if any(better) else "not reproduced")
    note = (" (intervals: Student-t, this results.json predates the per-seed values; " + RERUN + ")") if tinterval else ""
    hair = (f"; **hinges on the half-advantage threshold by a hair** ({keep:.2f} of the S = 0 advantage)"
            if near(keep, 0.5) else "")
    out.append(("6. Strong robustness to parameter variations (abstract)", CRITERIA[6], v6,
                f"steady RMS error FL vs FL + RL [95 % interval over the 5 seeds]{note}, true plant within +-S of "
                f"Table 1: {desc}. Better at {sum(better)} of {len(better)} conditions; the advantage shrinks from "
                f"{adv[k0]:.0f}x at S = {pr[k0]['param_spread']:.1f} to {adv[k_max]:.1f}x at S = "
                f"{pr[k_max]['param_spread']:.1f}, {keep:.2f} of it{hair}"))
    return out


PLATEAU = {"band_fraction_of_fl": 0.05, "final_evaluations": 10, "min_lr_fraction": 0.25}
"""The plateau criterion's parameters (experiments/analysis.py writes the ones it used as doc["plateau"])."""



def definitions(doc) -> str:
    """The definitions behind the criteria, with the plateau criterion's band and lr condition."""
    pl = {**PLATEAU, **doc.get("plateau", {})}
    fl = doc["evaluation"]["full"]["fl"]["rmse_steady"]
    band = pl["band_fraction_of_fl"]
    meds = sorted(m for m in (float(np.median(r["final_eval_cut"])) for r in doc["trainings"]["full"]["settings"])
                  if m > 0)  # settings whose median seed does not end worse than FL
    sc = pl.get("last_evals_cut_std")
    scatter = (f"the scatter of a run's own evaluations at its end is smaller (standard deviation of the cut over "
               f"its last {pl['final_evaluations']} evaluations: median {sc['median']:.3f}, largest {sc['max']:.3f} "
               "over the runs that do not collapse)" if sc else
               "the scatter of a run's evaluations at its end is not in this results.json (" + RERUN + ")")
    return (
        "Definitions. *Evaluation convergence* (claims 1-3; aerojax.curves.plateau_episode on the steady RMSE of the "
        "deterministic evaluation every 100 episodes, the one at episode 0 included): a run has converged at the first "
        f"evaluation from which every later evaluation stays within a band of {100 * band:.0f} % of FL's steady RMSE "
        f"(the run's first evaluation, d_hat ~ 0: {fl:.4f} rad, so +-{band * fl:.4f} rad) around the run's final "
        f"level (the mean of its last {pl['final_evaluations']} evaluations, the last 1,000 episodes), *provided* the "
        f"learning rate is then still above {100 * pl['min_lr_fraction']:.0f} % of kappa (it decays linearly to 0 "
        f"over the 20,000 episodes: before episode {20000 * (1 - pl['min_lr_fraction']):,.0f}) and the final level is "
        "not worse than FL's by more than the band (a collapse never converges). Why this band: the cut is "
        f"1 - RMSE / FL's, so a band of {100 * band:.0f} % of FL's RMSE is a band of +-{band:.2f} on the cut, small "
        f"against the differences the claims are about (the median final cuts of the settings whose median seed does "
        f"not collapse range from {meds[0]:.2f} to {meds[-1]:.2f}), while {scatter}. Why the "
        "learning-rate condition: a run whose lr has decayed to (nearly) zero stops moving whether or not it has "
        "converged, and a criterion relative to the run's own final level (the old one: 90 % of the way from its "
        "first full window to its final level) then reports convergence at about 0.68 of the budget for a run that "
        "never plateaus; its numbers are shown for comparison only. A run that does not converge is censored at the "
        "budget and counts there (restricted mean), never dropped. *Cut*: 1 - steady RMSE of the deterministic "
        "evaluation / FL's (at most 1; a collapsed seed's is far below 0, so cuts are summarised by median and "
        f"range). *Collapse*: {COLLAPSE_DEFINITION}. *Intervals*: 95 % percentile bootstrap of the mean "
        "(10,000 resamples) over what each header says (seeds, plants, initial conditions); two settings on the same "
        "seeds are compared by the paired bootstrap interval of their per-seed differences; fractions (collapsed "
        "seeds, runs that settled) get exact Clopper-Pearson intervals; two counts on the same seeds are compared by "
        "the exact McNemar test of the paired outcomes, two counts on different seeds by Fisher's exact test. With 5 "
        "seeds a percentile bootstrap interval is narrower than its nominal 95 % (the resampled means of 5 values "
        "take at most 126 distinct values): a paired interval over 5 seeds excludes 0 whenever all 5 differences "
        "share a sign (and can with one small exception), which is how it should be read. *Significant* is said only "
        "where a stated test gives p < 0.05 (two-sided). With 5 paired seeds no exact two-sided test can: the sign "
        f"test, the McNemar test and the paired permutation test all give at least {smallest_sign_p(5):.4f} "
        "(2 / 2^5, all 5 seeds agreeing), so 5-seed comparisons say how many seeds agree in sign instead.")


def section(doc) -> list[str]:
    """The claims table, the definitions and why the paper's curves and ours differ."""
    lines = ["## The claims", "", "Each claim's criterion is stated before its verdict; the definitions they use "
             "follow the table.", "", "| claim | criterion | verdict | our numbers |", "|---|---|---|---|"]
    for c, crit, v, e in claims(doc):
        lines.append(f"| {c} | {crit} | **{v}** | {e} |")
    return lines + ["", definitions(doc), "",
                    "Why the curves of the paper and ours differ: the paper shows one run per setting; with 5 seeds "
                    "the spread between seeds is often as large as the gap between settings, so orderings are judged "
                    "on paired intervals over the shared seeds. The exploring training return mixes sigma with the "
                    "compensator's quality (it keeps rising as sigma shrinks), so every claim is also judged on the "
                    "deterministic evaluations.", ""]
