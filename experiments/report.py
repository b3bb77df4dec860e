"""Render experiments/REPORT.md from experiments/results/results.json (never edited by hand).

`python experiments/report.py` re-renders REPORT.md from the committed JSON; tests/test_report.py
checks that the committed REPORT.md is exactly what this renders. Verdicts are computed here from
the numbers with the criteria stated in the report (each claim's criterion is printed before its
verdict).

Statistics. Every interval says what it varies over (seeds, plants, initial conditions). Intervals
over seeds are computed here, from the per-seed values results.json holds, as 95 % percentile
bootstrap intervals of the mean (aerojax.metrics.bootstrap_ci; 10,000 resamples, seed 0), and two
settings that share seeds (seed s of both starts from the same networks and sees the same
conditions) are compared by the paired interval of their per-seed differences
(aerojax.metrics.paired_diff_ci), never by two overlapping intervals. Bounded or bimodal per-seed
quantities (the cut, <= 1, with collapsed seeds far below) are shown as median and range. A
quantity that does not vary over what an interval would vary over is said to be constant instead
of getting an interval. Counts of collapsed seeds get exact Clopper-Pearson intervals and two
counts Fisher's exact test (experiments/collapse.py). Intervals over evaluation runs come from the
analysis (aerojax.metrics.summarise); in a results.json without the `intervals` key (written
before the analysis used the bootstrap) they are Student-t ones and the report says so. Keys the
analysis adds (plateau convergence, matched collapse windows, the 20-seed collapse study, per-seed
robustness values) are optional: without them the report says what is missing.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))
import collapse  # noqa: E402  (experiments/collapse.py: exact binomial intervals, Fisher's test)
import sensitivity  # noqa: E402  (experiments/sensitivity.py: the paired ratio of section 7)
from aerojax import metrics  # noqa: E402

try:  # the control study's sections (experiments/report_control.py), when that module exists
    import report_control  # noqa: E402
except ImportError:
    report_control = None

LRS = (1e-3, 1e-4, 1e-5)
NAMES = {"baseline": "REINFORCE-with-baseline", "reinforce": "REINFORCE"}
SHORT = {"baseline": "baseline", "reinforce": "REINFORCE"}
FIGURES = ("fig3_paper", "fig3_full", "eval_full", "collapse_study", "fig4_paper", "fig4_full", "fig5_paper",
           "fig5_full", "sensitivity")
EFFORT = 0.10
"""Claim 4's 'similar control effort': |RMS voltage of FL + RL / FL's - 1| <= 10 % (our reading)."""
STABLE_BY = 5000
"""Claim 2's 'stable in about 2,500 episodes': the evaluations converge by 5,000 episodes."""
HAIR = 0.05
"""A verdict hinges on a threshold 'by a hair' when the deciding value lies within 5 % of it."""
RERUN = "rerun the analysis: `make reproduce`"


def _row(doc, training, algo, lr):
    return next(r for r in doc["trainings"][training]["settings"] if r["algo"] == algo and r["lr"] == lr)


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
    """reproduced / partly / not reproduced from per-part outcomes; an outcome None (not judged:
    the results.json lacks what it needs) makes it 'not judged yet' unless the known parts already
    decide 'partly'."""
    oks = list(oks)
    if oks and all(o is True for o in oks):
        return "reproduced"
    if oks and all(o is False for o in oks):
        return "not reproduced"
    if None in oks and not (True in oks and False in oks):
        return "not judged yet" + (" (at most partly)" if False in oks else "")
    return "partly"


# ------------------------------------------------------------------ statistics (pure)

def boot(values) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean of per-seed (or per-run) values and its 95 % percentile bootstrap
    interval (metrics.bootstrap_ci; None and NaN entries are dropped)."""
    return metrics.bootstrap_ci(np.array([np.nan if v is None else v for v in values], np.float64))


def paired(a_row: dict, b_row: dict, key: str) -> tuple[list, list]:
    """The per-seed values `key` of two settings, paired by seed: by their `seeds` lists when both
    rows have them, else in stored order (the analysis writes the seeds of a setting in order)."""
    a, b = a_row[key], b_row[key]
    if "seeds" in a_row and "seeds" in b_row:
        bs = dict(zip(b_row["seeds"], b))
        common = [s for s in a_row["seeds"] if s in bs]
        return [dict(zip(a_row["seeds"], a))[s] for s in common], [bs[s] for s in common]
    if len(a) != len(b):
        raise ValueError(f"{key}: {len(a)} and {len(b)} seeds; expected the same seeds in both settings")
    return list(a), list(b)


def paired_order(a, b, level: float = 0.95) -> tuple[str, tuple[float, float, float]]:
    """Compare a and b over paired seeds (a[i], b[i] from the same seed): ('higher' | 'lower' |
    'not distinguishable', (mean of a - b, lo, hi)) where [lo, hi] is the paired 95 % percentile
    bootstrap interval of the mean difference (metrics.paired_diff_ci): 'higher' when it lies
    above 0, 'lower' when below, otherwise not distinguishable."""
    d, lo, hi = metrics.paired_diff_ci(np.asarray(a, np.float64), np.asarray(b, np.float64), level)
    word = "higher" if lo > 0 else ("lower" if hi < 0 else "not distinguishable")
    return word, (d, lo, hi)


def near(value: float, threshold: float, rel: float = HAIR) -> bool:
    """Whether `value` lies within rel x |threshold| of `threshold` (a verdict hinging on it by a hair)."""
    return abs(value - threshold) <= rel * abs(threshold)


def constant(est: float, lo: float, hi: float, flag: bool | None = None) -> bool:
    """A summary that does not vary: flagged so by metrics.summarise (`constant`), or an interval
    of zero width up to float32 rounding (hi - lo <= 1e-6 |est|)."""
    return bool(flag) or (hi - lo) <= 1e-6 * abs(est)


def counts_ci(flags) -> str:
    """'k/n [lo, hi]': collapsed seeds of n with the exact 95 % Clopper-Pearson interval of the fraction."""
    k, n = int(sum(bool(x) for x in flags)), len(flags)
    lo, hi = collapse.clopper_pearson(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def fisher(flags_a, flags_b) -> float:
    """Two-sided Fisher exact p of two lists of collapse flags."""
    return collapse.fisher_exact(int(sum(map(bool, flags_a))), len(flags_a), int(sum(map(bool, flags_b))), len(flags_b))


def _ci3(c, fmt="{:.1f}"):
    """'est [lo, hi]' of an (est, lo, hi) triple."""
    return f"{fmt.format(c[0])} [{fmt.format(c[1])}, {fmt.format(c[2])}]"


def _med_range(xs, fmt="{:.2f}"):
    v = sorted(x for x in xs if x is not None)
    med = float(np.median(v))
    return f"{fmt.format(med)} ({fmt.format(v[0])} to {fmt.format(v[-1])})"


def _bound_note(d, lo, hi) -> str:
    """' (by a hair: ...)' when the interval's bound nearest 0 lies within HAIR of its width from 0."""
    width = hi - lo
    if width <= 0:
        return ""
    b = lo if abs(lo) < abs(hi) else hi
    if abs(b) <= HAIR * width:
        return f" (by a hair: its bound {b:+.3g} is within {HAIR:.0%} of the interval's width from 0)"
    return ""


# ------------------------------------------------------------------ claims

CRITERIA = {
    1: "At each lr, over the 5 shared seeds (seed s of both algorithms starts from the same networks and sees the "
       "same conditions): *higher* = the paired 95 % bootstrap interval of the mean per-seed difference in final "
       "return (baseline minus REINFORCE) lies above 0; *faster* = the paired 95 % bootstrap interval of the mean "
       "per-seed difference in episodes to evaluation convergence (plateau criterion; a seed that does not converge "
       "counts at the 20,000-episode budget) lies below 0. Reproduced at an lr when both hold; the claim when they "
       "hold at all three.",
    2: f"Every seed's evaluations converge (plateau criterion) by episode {STABLE_BY:,} (twice the paper's 2,500) "
       "and none of the 5 seeds collapses.",
    3: "Per seed: the evaluations have not converged (plateau criterion) by episode 15,000. With the learning-rate "
       "condition of the criterion (lr still above 25 % of kappa, i.e. before episode 15,000 of the linear decay over "
       "20,000) a plateau can only start before 15,000, so this means no plateau at all. Reproduced if every seed, "
       "partly if some.",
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
        b, r = _row(doc, "full", "baseline", lr), _row(doc, "full", "reinforce", lr)
        word, (d, lo, hi) = paired_order(*paired(b, r, "final_return"))
        higher = word == "higher"
        pb, tb = _conv(b, budget)
        pr, tr = _conv(r, budget)
        txt = (f"lr {lr:g}: final return {_mean(b['final_return']):.1f} vs {_mean(r['final_return']):.1f}, paired "
               f"difference {d:+.1f} [{lo:+.1f}, {hi:+.1f}] ({'baseline ' + word if word != 'not distinguishable' else word})"
               f"{_bound_note(d, lo, hi)}")
        if tb is not None and tr is not None:
            if "seeds" in b and "seeds" in r:
                tb, tr = paired({"seeds": b["seeds"], "t": tb}, {"seeds": r["seeds"], "t": tr}, "t")
            fw, (dt, tlo, thi) = paired_order(tb, tr)
            faster = fw == "lower"
            txt += (f"; episodes to evaluation convergence (plateau, per seed) {_eps(pb)} vs {_eps(pr)}, restricted "
                    f"means {sum(tb) / len(tb):.0f} vs {sum(tr) / len(tr):.0f}, paired difference {dt:+.0f} "
                    f"[{tlo:+.0f}, {thi:+.0f}] ({'faster' if faster else ('slower' if fw == 'higher' else 'not distinguishable')})"
                    f"{_bound_note(dt, tlo, thi)}")
        else:
            faster = None
            txt += f"; evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
        txt += (f"; for comparison only, the old 90 % criterion (restricted means): training curve "
                f"{b['conv_train_rmst']:.0f} vs {r['conv_train_rmst']:.0f}, evaluations {b['conv_eval_rmst']:.0f} vs "
                f"{r['conv_eval_rmst']:.0f}; final cut of FL's steady error, median {_med_range(b['final_eval_cut'])} vs "
                f"{_med_range(r['final_eval_cut'])}")
        oks.append(False if (not higher or faster is False) else (None if faster is None else True))
        ev.append(txt)
    out.append(("1. REINFORCE-with-baseline reaches a higher final return and converges faster than REINFORCE "
                "at all three learning rates", CRITERIA[1], _verdict(oks), "; ".join(ev)))
    # 2: baseline at 1e-4 stable in about 2,500 episodes
    b = _row(doc, "full", "baseline", 1e-4)
    col = next(s for s in doc["study"] if s["variant"] == "spec (slope 1)" and s["lr"] == 1e-4)
    pb, _ = _conv(b, budget)
    no_col = col["n_collapsed"] == 0
    if pb is None:
        ok2 = False if not no_col else None
        conv_txt = f"evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
    else:
        ok2 = all(c is not None and c <= STABLE_BY for c in pb) and no_col
        conv_txt = f"evaluation convergence (plateau) per seed: {_eps(pb)} episodes"
        latest = [c for c in pb if c is not None]
        if latest and near(max(latest), STABLE_BY, 0.1):
            conv_txt += f" (the latest, {max(latest)}, is close to the {STABLE_BY:,}-episode threshold)"
    out.append(("2. At lr 1e-4 the baseline variant is stable in about 2,500 episodes", CRITERIA[2],
                _verdict([ok2]),
                f"{conv_txt}; collapsed seeds {counts_ci(col['collapsed'])} (exact 95 % interval of the fraction over the seeds); "
                f"for comparison only, the old 90 % criterion: evaluations {_eps(b['conv_eval'])}, training curve "
                f"{_eps(b['conv_train'])} (the exploring training return keeps creeping up as sigma shrinks, which is "
                "not the compensator improving)"))
    # 3: REINFORCE at 1e-5 has not converged after 15,000 episodes
    r = _row(doc, "full", "reinforce", 1e-5)
    pr, _ = _conv(r, budget)
    late_old = [c is None or c > 15000 for c in r["conv_eval"]]
    late_t = [c is None or c > 15000 for c in r["conv_train"]]
    still = r["still_improving_15000"]
    if pr is None:
        late = [None] * len(r["conv_eval"])
        conv_txt = f"evaluation convergence by the plateau criterion: not in this results.json ({RERUN})"
    else:
        late = [c is None or c > 15000 for c in pr]
        conv_txt = f"evaluation convergence (plateau) per seed: {_eps(pr)} ({sum(late)} of {len(late)} not by 15,000)"
    out.append(("3. REINFORCE at lr 1e-5 has not converged after 15,000 episodes", CRITERIA[3], _verdict(late),
                f"{conv_txt}; for comparison only, the old 90 % criterion: evaluations {_eps(r['conv_eval'])} "
                f"({sum(late_old)} after 15,000), training curve {_eps(r['conv_train'])} ({sum(late_t)} after 15,000); "
                f"still improving after 15,000 (last 1,000 episodes > 5 % better than episodes 14,001-15,000): "
                f"{sum(bool(s) for s in still)} of {len(still)}; final cut of FL's error, median "
                f"{_med_range(r['final_eval_cut'])}"))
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
                return _verdict([a and (key == "robustness" or abs(e) <= thr) for a, e in zip(better, dv)])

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
    n = doc["seeds"]
    lines = [f"### Training: {TITLES[t]}", "", f"![Fig. 3 analogue](results/fig3_{t}.png)", "",
             f"| algorithm | lr | episodes (per seed) | final return: mean [95 % bootstrap CI over the {n} seeds] | "
             f"final cut of FL's error: median (range over the {n} seeds) |"
             + (" episodes to evaluation convergence, plateau criterion (per seed; restricted mean, censored at "
                "the budget) | for comparison only, the old 90 % criterion: training curve; evaluations (restricted "
                "means) |" if conv else ""),
             "|---|---|---|---|---|" + ("---|---|" if conv else "")]
    for row in doc["trainings"][t]["settings"]:
        eps = sorted(set(row["episodes"]))
        line = (f"| {NAMES[row['algo']]} | {row['lr']:g} | {', '.join(map(str, eps))} | {_ci3(boot(row['final_return']))} | "
                f"{_med_range(row['final_eval_cut'])} |")
        if conv:
            pe = row.get("plateau_eval")
            line += (f" {_eps(pe)}; {row['plateau_eval_rmst']:.0f} |" if pe is not None else
                     " not in this results.json |")
            line += f" {row['conv_train_rmst']:.0f}; {row['conv_eval_rmst']:.0f} |"
        lines.append(line)
    lines.append("")
    if conv and any("plateau_eval" not in row for row in doc["trainings"][t]["settings"]):
        lines += [f"The plateau convergence is not in this results.json (it was written before the criterion was "
                  f"added): {RERUN}. Per seed, the old criterion gave: " + "; ".join(
                      f"{SHORT[row['algo']]} {row['lr']:g} training curve {_eps(row['conv_train'])}, evaluations "
                      f"{_eps(row['conv_eval'])}" for row in doc["trainings"][t]["settings"]) + ".", ""]
    return lines


def _slope_pct(col, which) -> str:
    """d mu / d raw relative to its value at zero, 1 - tanh(x)^2, at the largest/smallest raw / bound."""
    xs = [d["final_policy"]["median_raw_over_bound"] for d in col]
    x = max(xs) if which == "max" else min(xs)
    return f"{100 * (1 - math.tanh(x) ** 2):.0f}"


def _phase_label(name: str, p: dict) -> str:
    ep = p.get("episodes")
    if ep is None:
        return name
    lr = p.get("lr_fraction")
    return f"{name} ({ep[0]}-{ep[1]}" + (f", lr {100 * lr:.0f} % of kappa)" if lr is not None else ")")


def _phases(d: dict) -> list[tuple[str, dict]]:
    """The diagnosis rows of one seed: the window before its own onset (collapsed seeds), the windows
    matched in episode to the other seeds' onsets (when the analysis wrote them), the last 1,000."""
    rows = []
    if d["collapsed"]:
        rows.append((_phase_label("before onset", d["before"]), d["before"]))
    elif "matched" not in d:
        rows.append((_phase_label("before best + 1,000", d["before"]), d["before"]))
    for m in d.get("matched", []):
        if not d["collapsed"]:
            rows.append((_phase_label(f"at seed {m['onset_seed']}'s onset", m), m))
    rows.append((_phase_label("last 1,000", d["last"]), d["last"]))
    return rows


def _matched_critic(dg) -> str:
    """(iv)'s comparison: the critic's RMS error before each collapsed seed's onset against the
    converging seeds' over the same episodes (windows matched in episode)."""
    col = [d for d in dg if d["collapsed"]]
    ok = [d for d in dg if not d["collapsed"]]
    if not ok:
        return "every seed collapses, so there is no converging seed to compare with"
    if any("matched" not in d for d in ok):
        return (f"{min(d['before']['critic_rmse'] for d in col):.0f}-{max(d['before']['critic_rmse'] for d in col):.0f} "
                "in the collapsing seeds; the converging seeds have no window matched in episode in this results.json "
                f"({RERUN}), and their last 1,000 episodes ({min(d['last']['critic_rmse'] for d in ok):.0f}-"
                f"{max(d['last']['critic_rmse'] for d in ok):.0f}), at a learning rate near zero, are not comparable")
    parts = []
    for d in sorted(col, key=lambda x: x["onset_episode"]):
        same = [m["critic_rmse"] for o in ok for m in o["matched"] if m["onset_seed"] == d["seed"]]
        ep = d["before"].get("episodes")
        where = f"episodes {ep[0]}-{ep[1]}" if ep else f"the 1,000 episodes before {d['onset_episode']}"
        parts.append(f"seed {d['seed']}: {d['before']['critic_rmse']:.0f} against "
                     + (f"{min(same):.0f}-{max(same):.0f}" if same else "none") + f" ({where})")
    return ("(collapsing seed against the converging seeds over the same episodes) " + "; ".join(parts) +
            f" ({len(col)} against {len(ok)} seeds: a description, not a test)")


def _collapse(doc) -> list[str]:
    c = doc["collapse"]
    dg = c["diagnosis"]
    n = sum(d["collapsed"] for d in dg)
    con = c["contrast"]
    p_lr = {lr: fisher(con[f"baseline {lr:g}"], con[f"reinforce {lr:g}"]) for lr in LRS}
    lines = ["## 3. The late collapse of REINFORCE-with-baseline at lr 1e-3", "",
             f"*Collapse*: {collapse.COLLAPSE_DEFINITION}. In the full-horizon training {n} of {len(dg)} seeds of "
             "REINFORCE-with-baseline at lr 1e-3 collapse. Which settings collapse (collapsed seeds of 5, with the exact "
             "95 % Clopper-Pearson interval of the fraction over seeds): " +
             "; ".join(f"{k}: {counts_ci(v)}" for k, v in con.items()) + ". Baseline against REINFORCE at the same lr "
             "(two-sided Fisher exact test over the seeds): " + ", ".join(f"lr {lr:g} p = {p:.3f}" for lr, p in p_lr.items())
             + f". {_fisher_floor(len(con['baseline 0.001']))}", "",
             "Per seed (`python experiments/collapse.py experiments/runs/full`): the evaluations' steady RMSE, "
             "then the per-episode diagnostics averaged over windows of 1,000 episodes: before the onset (collapsed "
             "seeds); for the seeds that converge, the same episodes as each collapsed seed's pre-onset window "
             "(matched in episode, so at the same learning rate); the last 1,000 (for a converging seed at a "
             "learning rate near zero, not comparable with a window before an onset); and one training episode of "
             "the final policy.", "",
             "| seed | collapse onset | eval steady RMSE FL / best / final (rad) | window (episodes, lr) | log sigma | "
             "mean, max abs mu (rad/s^2) | critic RMS error | actor, critic gradient norm | final policy: std of GAE "
             "advantages, median abs raw / bound |", "|---|---|---|---|---|---|---|---|---|"]
    for d in dg:
        fp = d["final_policy"]
        for k, (ph, p) in enumerate(_phases(d)):
            head = (f"| {d['seed']} | {d['onset_episode'] if d['collapsed'] else 'none'} | "
                    f"{d['fl_eval_rmse']:.4f} / {d['best_eval_rmse']:.4f} / {d['final_eval_rmse']:.4f} |") if k == 0 \
                else "| | | |"
            tail = f" {fp['adv_std']:.1f}, {fp['median_raw_over_bound']:.2f} |" if k == 0 else " |"
            lines.append(f"{head} {ph} | {p['log_std']:+.2f} | {p['mu_abs_mean']:.2f}, {p['mu_abs_max']:.2f} | "
                         f"{p['critic_rmse']:.1f} | {p['grad_norm_actor']:.0f}, {p['grad_norm_critic']:.3f} |{tail}")
    col = [d for d in dg if d["collapsed"]]
    fl_b, fl_r = con["baseline 0.001"], con["reinforce 0.001"]
    lines += ["", "**Mechanism** (a reading of the diagnostics, on 5 seeds). "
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
              f"(iv) The critic is the weak link: before the onset its RMS error is {_matched_critic(dg)}; after the "
              f"onset {min(d['last']['critic_rmse'] for d in col):.0f}-{max(d['last']['critic_rmse'] for d in col):.0f}, "
              "the size of the returns themselves. With lr 1e-3 one bad step raises |mu| and the return drops by "
              "hundreds; V(s) cannot follow, because in that regime the return-to-go depends on the time left "
              "(r = -|eta| ln(1 + t)) and the critic sees no time (tested on 20 seeds below). The GAE advantages (beta = 0.98) then carry the "
              "critic's error rather than the action's effect; the normalised, clipped steps follow them further, "
              f"and the policy settles on a large constant d_hat. Vanilla REINFORCE (weights: the unbiased G_t) at "
              f"lr 1e-3 collapsed in {counts_ci(fl_r)} seeds against {counts_ci(fl_b)}: Fisher p = "
              f"{fisher(fl_b, fl_r):.2f}, so 5 seeds are consistent with this reading but do not show a difference.", ""]
    lines += _seeds20(c.get("seeds20"))
    lines += _remedies(doc)
    return lines


def _fisher_floor(n: int) -> str:
    """What n seeds per setting can show at all: the smallest Fisher p of 0 of n against k of n."""
    need = next((k for k in range(1, n + 1) if collapse.fisher_exact(k, n, 0, n) < 0.05), None)
    return (f"With {n} seeds per setting, a count differs from 0 of {n} at the 5 % level only from "
            f"{need} of {n} (p = {collapse.fisher_exact(need, n, 0, n):.3f}); 3 of {n} against 0 of {n} gives "
            f"p = {collapse.fisher_exact(min(3, n), n, 0, n):.3f}." if need else "")


def _seeds20(s20) -> list[str]:
    lines = ["### The collapse re-measured on 20 seeds: V(s) against V(s, t)", ""]
    cmd = ("`python -m aerojax.sweep --algos baseline --lrs 1e-3 --seeds 20 --patience 20000 --eval-every 100` "
           "[`--critic-time`] into experiments/runs/control/collapse_vs and collapse_vst")
    if s20 is None:
        return lines + [f"Missing: this results.json has no 20-seed collapse study ({cmd}); the trainings were not "
                        "there when the analysis ran.", ""]
    v0 = next(iter(s20["variants"].values()))
    lines += [f"REINFORCE-with-baseline at lr {s20['lr']:g}, {v0.get('budget', 20000):,} episodes without stopping, "
              f"evaluated every {v0.get('eval_every', 100)} episodes ({cmd}). *Collapse* (the definition of "
              f"experiments/collapse.py): {s20['definition']}. Collapsed seeds with the exact 95 % Clopper-Pearson "
              "interval of the fraction over seeds:", "",
              "| critic | seeds | collapsed | fraction [95 % exact CI over seeds] | onset episodes (median, range) | "
              "final eval steady RMSE, median (rad) |", "|---|---|---|---|---|---|"]
    for name, v in s20["variants"].items():
        ons = [p["onset_episode"] for p in v.get("per_seed", []) if p["onset_episode"] is not None]
        fin = [p["final_eval_rmse"] for p in v.get("per_seed", [])]
        lines.append(f"| {name} | {v['seeds']} | {v['collapsed']} | {v['fraction']:.2f} [{v['ci'][0]:.2f}, "
                     f"{v['ci'][1]:.2f}] | " + (f"{int(np.median(ons))} ({min(ons)}-{max(ons)})" if ons else "none")
                     + f" | " + (f"{np.median(fin):.4f}" if fin else "") + " |")
    lines.append("")
    if s20.get("missing"):
        lines += ["Missing (no finished training): " + ", ".join(s20["missing"]) + ".", ""]
    wrong = [name for name, v in s20["variants"].items()
             if v.get("critic_time") is not None and v["critic_time"] != (name == "V(s, t)")]
    if wrong:
        lines += ["**Check the trainings**: the critic of " + ", ".join(wrong) + " does not match its label "
                  "(config.json's critic_time).", ""]
    p = s20.get("fisher_p")
    if p is not None:
        (a, va), (b, vb) = sorted(s20["variants"].items(), key=lambda x: x[1]["collapsed"] / x[1]["seeds"])
        if p < 0.05:
            what = (f"{a} collapses in fewer seeds ({va['collapsed']} of {va['seeds']} against {vb['collapsed']} of "
                    f"{vb['seeds']} with {b}): two-sided Fisher exact p = {p:.3f} < 0.05")
        else:
            what = (f"the counts ({va['collapsed']} of {va['seeds']} with {a}, {vb['collapsed']} of {vb['seeds']} with "
                    f"{b}) do not differ at the 5 % level: two-sided Fisher exact p = {p:.3f}")
        lines += [f"Criterion: the critic's input matters to the collapse when Fisher's exact test of the two counts "
                  f"gives p < 0.05. Here {what}.", ""]
    return lines


def _remedies(doc) -> list[str]:
    lines = ["### Remedies (options; the paper's specification stays the default)", "",
             "REINFORCE-with-baseline, 5 seeds, 20,000 episodes without stopping. `critic_time`: the critic sees "
             "t / duration as a fifth input (`--critic-time`); `value_scale 1000`: the critic's output scale 1000 "
             "instead of 100 (`--value-scale 1000`), so it follows large returns 10x faster; `slope S`: "
             "mu = 10 tanh(S raw / 10) (`--mean-slope S`, section 6). Collapsed seeds with the exact 95 % "
             "Clopper-Pearson interval of the fraction over the 5 seeds, the mean episode to a 90 % cut of FL's "
             "steady error (censored at 20,000), and the median final cut. Five seeds cannot show that a "
             "remedy prevents the collapse (see the Fisher floor above); the 20-seed study above is the test of "
             "`critic_time`.", "",
             "Criteria of the last column (variants at lr 1e-3): *prevents the collapse*: none of its 5 seeds "
             "collapses; *significantly*: Fisher's exact test of its count against the specification's at lr 1e-3 "
             "gives p < 0.05; *hurts lr 1e-4*: at lr 1e-4 a seed collapses, or the median final cut is more than 0.01 "
             "below the specification's, or the mean episodes to a 90 % cut exceed 1.5 times the specification's.",
             "", "![collapse study](results/collapse_study.png)", "",
             "| variant | lr | collapsed [95 % exact CI over seeds] | episodes to a 90 % cut (per seed; mean) | final cut (median) | "
             "prevents the collapse without hurting lr 1e-4? |", "|---|---|---|---|---|---|"]
    spec = {s["lr"]: s for s in doc["study"] if s["variant"] == "spec (slope 1)"}
    for s in doc["study"]:
        verdict = ""
        if s["lr"] == 1e-3 and s["variant"] != "spec (slope 1)":
            at4 = next(x for x in doc["study"] if x["variant"] == s["variant"] and x["lr"] == 1e-4)
            prevents = s["n_collapsed"] == 0
            p = fisher(s["collapsed"], spec[1e-3]["collapsed"])
            hurts = at4["n_collapsed"] > 0 or at4["final_cut_median"] < spec[1e-4]["final_cut_median"] - 0.01 \
                or at4["cut90_rmst"] > 1.5 * spec[1e-4]["cut90_rmst"]
            test = f"Fisher p = {p:.2f} against the specification's {spec[1e-3]['n_collapsed']}/{len(spec[1e-3]['collapsed'])}"
            if prevents and not hurts:
                verdict = ("**yes**, significantly" if p < 0.05 else "no collapse in 5 seeds and no harm at lr 1e-4, "
                           "but not significant") + f" ({test})"
            elif prevents:
                verdict = f"prevents it in 5 seeds, but hurts lr 1e-4 ({test})"
            else:
                verdict = f"no ({test})"
        lines.append(f"| {s['variant']} | {s['lr']:g} | {counts_ci(s['collapsed'])} | "
                     f"{_eps(s['cut90_episode'])}; {s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {verdict} |")
    lines.append("")
    return lines


def _slope(doc) -> list[str]:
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
    ps = [fisher(by[(one, 1e-3)]["collapsed"], by[(v, 1e-3)]["collapsed"]) for v in ("slope 3", "slope 10")]
    lines += ["", "A steeper slope reaches a 90 % cut sooner (lr 1e-5: "
              f"{by[(one, 1e-5)]['cut90_rmst']:.0f} episodes at slope 1, {by[('slope 3', 1e-5)]['cut90_rmst']:.0f} at 3, "
              f"{by[('slope 10', 1e-5)]['cut90_rmst']:.0f} at 10), which is why it wins short trainings, but ends "
              f"{'lower' if best_final else 'no higher'} over the full budget (median final cut at lr 1e-4: "
              f"{by[(one, 1e-4)]['final_cut_median']:.3f}, {by[('slope 3', 1e-4)]['final_cut_median']:.3f}, "
              f"{by[('slope 10', 1e-4)]['final_cut_median']:.3f}) and does not prevent the collapse at lr 1e-3 "
              f"({by[(one, 1e-3)]['n_collapsed']}, {by[('slope 3', 1e-3)]['n_collapsed']}, "
              f"{by[('slope 10', 1e-3)]['n_collapsed']} of 5; Fisher p of slope 1 against 3 and 10: "
              f"{ps[0]:.2f}, {ps[1]:.2f}). "
              + ("**Default: slope 1**, the best median final cut with the paper's budget and no more collapses; "
                 "`--mean-slope 10` for budgets of a few hundred episodes." if best_final and fewest else
                 "The evidence does not single out slope 1; see the table."), ""]
    return lines


def _over_runs(cell: dict, m: str, fmt="{:.4f}") -> str:
    """One controller's metric over the evaluation runs: mean [interval] or, when it does not vary
    over the runs, the value and 'constant'."""
    lo, hi = cell["ci95"][m]
    return _shown(cell[m], lo, hi, fmt, cell.get("constant", {}).get(m))


def _shown(est, lo, hi, fmt="{:.4f}", flag=None) -> str:
    """'est [lo, hi]'; 'est (constant)' for a value that does not vary; 'est (+-< half a digit)' for
    an interval narrower than the last digit shown (so '[x, x]' never looks like an interval)."""
    if constant(est, lo, hi, flag):
        return f"{fmt.format(est)} (constant)"
    if fmt.format(lo) == fmt.format(hi):
        half = 0.5 * 10 ** -int(fmt.split(".")[1].rstrip("f}"))
        return f"{fmt.format(est)} (interval within +-{half:g})"
    return f"{fmt.format(est)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _eval_section(doc, t, key) -> list[str]:
    ev = doc[key][t]
    fig = "fig4" if key == "evaluation" else "fig5"
    what = "random initial conditions" if key == "evaluation" else "random initial conditions and injected disturbance"
    over = "initial conditions" if key == "evaluation" else "initial conditions and disturbances"
    runs = ev.get("runs", 100)
    n = len(ev["per_seed"])
    method = "bootstrap" if "intervals" in doc else "Student-t"
    lines = [f"#### {TITLES[t]}, {what}", "", f"![{fig}](results/{fig}_{t}.png)", "",
             f"| metric | FL alone: mean over the {runs} {over} [95 % {method} CI over them] | FL + RL, seed 0: the same | "
             f"FL + RL across seeds: mean of the {n} seeds' {runs}-run means [95 % bootstrap CI over the seeds] |",
             "|---|---|---|---|"]
    s0 = next(s for s in ev["per_seed"] if s["seed"] == 0)
    consts = []
    for m in ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage"):
        across = boot([s["fl_rl"][m] for s in ev["per_seed"]])
        lines.append(f"| {m} | {_over_runs(s0['fl'], m)} | {_over_runs(s0['fl_rl'], m)} | {_ci3(across, '{:.4f}')} |")
        consts += [f"{name} {m}" for name, cell in (("FL", s0["fl"]), ("FL + RL", s0["fl_rl"]))
                   if constant(cell[m], *cell["ci95"][m], cell.get("constant", {}).get(m))]
    lines.append("")
    if consts:
        lines += [f"*Constant*: {', '.join(consts)} do not vary over the {runs} {over} (to float32 rounding), so they "
                  "get no interval" + (": the steady window starts at 10 s, by when the initial condition is "
                                       "forgotten." if key == "evaluation" else "."), ""]
    return lines


def _param_robustness(doc) -> list[str]:
    pr = doc["param_robustness"]
    per_seed = all("fl_rl_per_seed" in r for r in pr)
    method = "bootstrap" if per_seed else "Student-t"
    lines = ["## 4. Robustness to parameter variations", "",
             "`python -m aerojax.evaluate --param-spread S` (and `experiments/robustness.py`): per evaluation run "
             "the true plant's I_p, M_b, D_m, K_v, D_t are drawn uniformly within +-S of Table 1 (seeded: every seed "
             "sees the same 100 plants); the controller keeps the nominal model and the compensator trained on "
             "Table 1 (full horizon, REINFORCE-with-baseline, lr 1e-4). FL: mean over the 100 plants (FL does not "
             "depend on the seed: one value, no interval over seeds); FL + RL: mean over the 5 seeds of the 100-plant "
             f"means, 95 % {method} interval over the seeds.", "",
             f"| S | disturbance | FL steady RMSE (rad) | FL + RL steady RMSE (rad) [95 % {method} CI over seeds] | "
             f"FL RMS voltage (V) | FL + RL RMS voltage (V) [95 % {method} CI over seeds] |", "|---|---|---|---|---|---|"]
    for r in pr:
        if "fl_rl_per_seed" in r:
            a, v = boot(r["fl_rl_per_seed"]["rmse_steady"]), boot(r["fl_rl_per_seed"]["rms_voltage"])
        else:
            a, v = r["fl_rl_rmse_steady"], r["fl_rl_rms_voltage"]
        lines.append(f"| {r['param_spread']:.1f} | {'yes' if r['disturbance'] else 'no'} | {r['fl']['rmse_steady']:.4f} | "
                     f"{a[0]:.4f} [{a[1]:.4f}, {a[2]:.4f}] | {r['fl']['rms_voltage']:.2f} | {v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}] |")
    if not per_seed:
        lines += ["", f"This results.json has no per-seed values for this table, only Student-t intervals ({RERUN})."]
    lines += ["", "The compensator learned Table 1's particular mismatch between the true plant and the nominal "
              "model, not a robust correction: its advantage over FL shrinks quickly as the true plant moves away "
              "from the one it was trained on.", ""]
    return lines


CONTROLLERS = {"fl": "FL", "fl_rl": "FL + RL", "fl_rl_aero2": "FL + RL (trained on aero2)",
               "fl_rl_sat24": "FL + RL (trained at +-24 V)", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO"}


def _cell(c, m, fmt="{:.4f}"):
    """'mean [lo, hi]' of a controller's [mean, lo, hi], or 'mean (constant)' when the interval has no
    width (the metric does not vary over what the interval varies over)."""
    v = c[m]
    return _shown(v[0], v[1], v[2], fmt)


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
             "over the runs, i.e. the initial conditions, and the disturbances, plants and sensor noise where these are "
             "drawn]; FL + RL: mean over 5 seeds of the 100-run means [95 % interval over the seeds]; intervals "
             "by experiments/controllers.py, " + ("percentile bootstrap" if "intervals" in doc else
                                                  f"Student-t in this results.json, which predates the bootstrap "
                                                  f"({RERUN})") + ". *(constant)*: the value does not vary over the "
             "runs (the steady window starts at 10 s, by when the initial condition is forgotten), so it gets no "
             "interval.", "",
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
             "ratio (same seeds; the geometric mean of the per-seed ratios) to the paper's gamma 0.999, beta 0.98 at "
             "the same lr, with its paired 95 % bootstrap interval over the seeds. "
             f"FL alone: {sv['fl_rmse']:.4f} rad.", "",
             "![sensitivity](results/sensitivity.png)", "",
             "| lr | gamma | beta | steady RMSE (rad), geometric mean over seeds | mean [95 % bootstrap CI over seeds] | "
             "vs paper [95 % paired bootstrap CI over seeds] | "
             "undiscounted eval return | episodes |", "|---|---|---|---|---|---|---|---|"]
    for r in _sens_settings(sv):
        vp = r.get("vs_paper")
        vs = "(paper)" if vp is None else f"{vp[0]:.2f} [{vp[1]:.2f}, {vp[2]:.2f}]" + (" *" if vp[2] < 1 or vp[1] > 1 else "")
        m, lo, hi = boot(r["rmse"])
        lines.append(f"| {r['lr']:g} | {r['gamma']} | {r['gae_beta']} | {r['rmse_geo']:.4f} | {m:.4f} [{lo:.4f}, "
                     f"{hi:.4f}] | {vs} | {r['eval_return_sum_ci'][0]:.1f} | {_range(r['episodes'], 20000)} |")
    lines += ["", "\\* the interval excludes 1: the setting differs from the paper's at that lr. Intervals: 95 % "
              "percentile bootstrap over the 5 seeds (paired by seed for *vs paper*). With 5 seeds such an interval is "
              "narrower than its nominal 95 % (the resampled means take at most 126 distinct values, and there is no "
              "small-sample correction): read the flags as descriptive.", "",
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


def _sens_settings(sv) -> list[dict]:
    """sv["settings"] with `vs_paper` recomputed from the per-seed RMSEs (sensitivity.ratio_ci: the
    paired bootstrap interval), whatever interval the sensitivity.json was written with."""
    out = []
    for r in sv["settings"]:
        r = dict(r)
        if "vs_paper" in r:
            paper = next(p for p in sv["settings"] if p["lr"] == r["lr"] and p["gamma"] == sv["grid"]["paper"]["gamma"]
                         and p["gae_beta"] == sv["grid"]["paper"]["gae_beta"])
            a, b = paired(r, paper, "rmse")
            r["vs_paper"] = sensitivity.ratio_ci(a, b)
        out.append(r)
    return out


def _sensitivity_verdict(sv) -> str:
    """Which of the paper's fixed choices matter, from the paired intervals."""
    settings = _sens_settings(sv)
    better = [r for r in settings if r.get("vs_paper") and r["vs_paper"][2] < 1]
    worse = [r for r in settings if r.get("vs_paper") and r["vs_paper"][1] > 1]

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


PLATEAU = {"band_fraction_of_fl": 0.05, "final_evaluations": 10, "min_lr_fraction": 0.25}
"""The plateau criterion's parameters (experiments/analysis.py writes the ones it used as doc["plateau"])."""


def _definitions(doc) -> str:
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
        f"range). *Collapse*: {collapse.COLLAPSE_DEFINITION}. *Intervals*: 95 % percentile bootstrap of the mean "
        "(10,000 resamples) over what each header says (seeds, plants, initial conditions); two settings on the same "
        "seeds are compared by the paired bootstrap interval of their per-seed differences; counts of collapsed seeds "
        "by exact Clopper-Pearson intervals and Fisher's exact test. With 5 seeds a percentile bootstrap interval is "
        "narrower than its nominal 95 % (the resampled means of 5 values take at most 126 distinct values): a paired "
        "interval over 5 seeds excludes 0 whenever all 5 differences share a sign (and can with one small exception), "
        "which is how it should be read.")


def render(doc) -> str:
    t = doc["timing"]
    tr = ", ".join(f"{k} {v / 60:.1f}" for k, v in t["train_s"].items())
    lines = ["# aerojax: reproduction of the paper's experiments", "",
             "Generated by `make reproduce` (experiments/reproduce.py, analysis in experiments/analysis.py) from "
             "experiments/results/results.json; do not edit by hand. Paper: Lima and Bessa, *Learning-based control "
             "of a single-DOF Aero system* (`../shared/paper.tex`, section 4).", "",
             f"Run on {doc['date']}, {doc['machine']}: trainings (min) {tr}; evaluation and analysis "
             f"{t['analysis_s'] / 60:.1f} min; `make reproduce` took {t['total_s'] / 60:.1f} min in all.", "",
             "## The claims", "", "Each claim's criterion is stated before its verdict; the definitions they use "
             "follow the table.", "", "| claim | criterion | verdict | our numbers |", "|---|---|---|---|"]
    for c, crit, v, e in claims(doc):
        lines.append(f"| {c} | {crit} | **{v}** | {e} |")
    lines += ["", _definitions(doc), "",
              "Why the curves of the paper and ours differ: the paper shows one run per setting; with 5 seeds the "
              "spread between seeds is often as large as the gap between settings, so orderings are judged on "
              "paired intervals over the shared seeds. The exploring training return mixes sigma with the "
              "compensator's quality (it keeps rising as sigma shrinks), so every claim is also judged on the "
              "deterministic evaluations.", ""]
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
              "saw it, so the compensator reacts to it only through the state's response."
              + ("" if "intervals" in doc else " The intervals over the 100 runs in these tables are Student-t ones: "
                 f"this results.json predates the bootstrap ({RERUN})."), ""]
    for key in ("evaluation", "robustness"):
        for name in ("paper", "full"):
            lines += _eval_section(doc, name, key)
    if report_control is not None and hasattr(report_control, "sections"):
        lines += list(report_control.sections(doc))  # the control study (doc["control"]), when its module exists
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

