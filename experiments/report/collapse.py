"""REPORT.md section 3: the late collapse of REINFORCE-with-baseline at lr 1e-3 (diagnosis per seed,
the counts with exact intervals, the 20-seed study of the critic's input, the confirmatory test on
fresh seeds, the remedies). Two arms on the same seeds are compared by the exact McNemar test of
their paired outcomes (stats.exact), the confirmatory test on the seeds no exploratory run used."""

from __future__ import annotations

import math

import numpy as np

from experiments import collapse as measure
from experiments import studies
from experiments.report.text import LRS, RERUN, counts_ci, eps, setting_row
from experiments.stats.collapse import COLLAPSE_DEFINITION, paired_counts
from experiments.stats.exact import mcnemar_flags, smallest_sign_p


def exploratory_seeds(doc) -> set[int]:
    """The seeds of the exploratory runs in results.json: every seed of the paper study's trainings
    and of the remedies study (on them the collapse was found and V(s, t) chosen as its remedy);
    seeds 0 .. doc["seeds"] - 1 (launch's numbering) where the rows do not list their seeds."""
    seeds = set()
    rows = [r for t in doc["trainings"].values() for r in t["settings"]] + list(doc["study"])
    for r in rows:
        seeds.update(int(x) for x in r.get("seeds", range(doc["seeds"])))
    return seeds


def paired_flags(a: dict, b: dict) -> dict:
    """The exact McNemar test (stats.exact.mcnemar_flags) of two rows' `collapsed` flags paired by
    their `seeds` (in stored order when a row lists none)."""
    sa, sb = a.get("seeds", range(len(a["collapsed"]))), b.get("seeds", range(len(b["collapsed"])))
    fb = dict(zip(sb, b["collapsed"]))
    common = [x for x in sa if x in fb]
    fa = dict(zip(sa, a["collapsed"]))
    return mcnemar_flags([fa[x] for x in common], [fb[x] for x in common])


def mcnemar_text(m: dict, a: str, b: str) -> str:
    """'exact McNemar p = 0.125: 4 seeds collapse with A only, 0 with B only, of 5 shared'."""
    def seeds(k):
        return f"{k} seed{'' if k == 1 else 's'}"

    return (f"exact McNemar p = {m['p']:.3g}: {seeds(m['a_only'])} collapse{'s' if m['a_only'] == 1 else ''} with {a} "
            f"only, {m['b_only']} with {b} only, of {m['pairs']} shared")


def _slope_pct(col, which) -> str:
    """d mu / d raw relative to its value at zero, 1 - tanh(x)^2, at the largest/smallest raw / bound."""
    xs = [d["final_policy"]["median_raw_over_bound"] for d in col]
    x = max(xs) if which == "max" else min(xs)
    return f"{100 * (1 - math.tanh(x) ** 2):.0f}"


def _phase_label(name: str, p: dict) -> str:
    """A diagnosis window's label: its name, episodes and learning rate (% of kappa) where known."""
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


def section(doc) -> list[str]:
    """Section 3: per-seed diagnosis, the counts with exact intervals, the mechanism, the 20-seed
    study, the remedies."""
    c = doc["collapse"]
    dg = c["diagnosis"]
    n = sum(d["collapsed"] for d in dg)
    con = c["contrast"]
    rows = {k: {"collapsed": v, **({"seeds": setting_row(doc, "full", *_algo_lr(k))["seeds"]}
                                   if "seeds" in setting_row(doc, "full", *_algo_lr(k)) else {})}
            for k, v in con.items()}
    p_lr = {lr: paired_flags(rows[f"baseline {lr:g}"], rows[f"reinforce {lr:g}"]) for lr in LRS}
    lines = ["## 3. The late collapse of REINFORCE-with-baseline at lr 1e-3", "",
             f"*Collapse*: {COLLAPSE_DEFINITION}. In the full-horizon training {n} of {len(dg)} seeds of "
             "REINFORCE-with-baseline at lr 1e-3 collapse. Which settings collapse (collapsed seeds of 5, with the exact "
             "95 % Clopper-Pearson interval of the fraction over seeds): " +
             "; ".join(f"{k}: {counts_ci(v)}" for k, v in con.items()) + ". Baseline against REINFORCE at the same lr, "
             "on the same seeds (seed s of both starts from the same networks), by the exact two-sided McNemar test of "
             "the paired outcomes at the 5 % level: " + "; ".join(
                 f"lr {lr:g}: {mcnemar_text(m, 'the baseline', 'REINFORCE')}" for lr, m in p_lr.items())
             + f". {_paired_floor(len(con['baseline 0.001']))}", "",
             "Per seed (`python -m experiments.collapse experiments/runs/full`): the evaluations' steady RMSE, "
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
              "(r = -|eta| ln(1 + t)) and the critic sees no time (tested below, on 20 seeds and on fresh ones). The GAE advantages (beta = 0.98) then carry the "
              "critic's error rather than the action's effect; the normalised, clipped steps follow them further, "
              f"and the policy settles on a large constant d_hat. Vanilla REINFORCE (weights: the unbiased G_t) at "
              f"lr 1e-3 collapsed in {counts_ci(fl_r)} seeds against {counts_ci(fl_b)}: "
              f"{mcnemar_text(p_lr[1e-3], 'the baseline', 'REINFORCE')}, so 5 seeds are consistent with this reading but "
              "do not show a difference.", ""]
    explored = exploratory_seeds(doc)
    lines += _seeds20(c.get("seeds20"), explored)
    lines += _fresh(doc, explored)
    lines += _remedies(doc)
    return lines


def _algo_lr(key: str) -> tuple[str, float]:
    """('baseline', 0.001) from a contrast key 'baseline 0.001'."""
    algo, lr = key.split()
    return algo, float(lr)


def _paired_floor(n: int) -> str:
    """What n shared seeds can show at all: the smallest two-sided exact McNemar p (all n pairs
    discordant the same way)."""
    p = smallest_sign_p(n)
    return (f"With {n} shared seeds the smallest p the exact McNemar test can give is {p:.4f} (all {n} seeds collapsing "
            f"with one arm only), " + ("so no comparison of two settings on these seeds can reach the 5 % level."
                                        if p >= 0.05 else f"below 0.05 from {_need(n)} discordant seeds on one side."))


def _need(n: int) -> int:
    """The fewest discordant pairs, all on one side, whose McNemar p is below 0.05."""
    return next(k for k in range(1, n + 1) if smallest_sign_p(k) < 0.05)


def _seeds20(s20, explored: set[int]) -> list[str]:
    """The 20-seed study of V(s) against V(s, t) (doc["collapse"]["seeds20"]), or what is missing; its
    test on the seeds no exploratory run used."""
    lines = ["### The collapse re-measured on 20 seeds: V(s) against V(s, t)", ""]
    cmd = ("experiments/studies.py CONTROL's control/collapse_vs and collapse_vst (`python -m aerojax.sweep --algos "
           "baseline --lrs 1e-3 --seeds 20 --patience 20000 --eval-every 100` [`--critic-time`])")
    if s20 is None:
        return lines + [f"Missing: this results.json has no 20-seed collapse study ({cmd}); the trainings were not "
                        "there when the analysis ran.", ""]
    v0 = next(iter(s20["variants"].values()))
    per = {name: {p["seed"]: p["collapsed"] for p in v.get("per_seed", []) if "seed" in p}
           for name, v in s20["variants"].items()}
    paired = (paired_counts(per, explored) if len(per) == 2 and all(per.values()) else None)
    fresh = paired["seeds"] if paired else []
    lines += [f"REINFORCE-with-baseline at lr {s20['lr']:g}, {v0.get('budget', 20000):,} episodes without stopping, "
              f"evaluated every {v0.get('eval_every', 100)} episodes ({cmd}), both critics on the same seeds. "
              f"*Collapse* (the definition of experiments/collapse.py): {s20['definition']}. Collapsed seeds with the "
              "exact 95 % Clopper-Pearson interval of the fraction over seeds, on all the seeds and on the seeds no "
              "exploratory run used" + (f" (seeds {_seed_range(fresh)}: seeds {_seed_range(sorted(explored))} are the "
                                        "paper study's, on which the collapse was found and V(s, t) chosen)"
                                        if paired else "") + ":", "",
              "| critic | seeds | collapsed | fraction [95 % exact CI over seeds] | fresh seeds only: collapsed of n "
              "[95 % exact CI] | onset episodes (median, range) | final eval steady RMSE, median (rad) |",
              "|---|---|---|---|---|---|---|"]
    for name, v in s20["variants"].items():
        ons = [p["onset_episode"] for p in v.get("per_seed", []) if p["onset_episode"] is not None]
        fin = [p["final_eval_rmse"] for p in v.get("per_seed", [])]
        fr = paired["variants"][name] if paired else None
        fr_txt = (f"{fr['collapsed']}/{fr['seeds']} [{fr['ci'][0]:.2f}, {fr['ci'][1]:.2f}]" if fr and fr["seeds"]
                  else "-")
        lines.append(f"| {name} | {v['seeds']} | {v['collapsed']} | {v['fraction']:.2f} [{v['ci'][0]:.2f}, "
                     f"{v['ci'][1]:.2f}] | {fr_txt} | " + (f"{int(np.median(ons))} ({min(ons)}-{max(ons)})" if ons else "none")
                     + " | " + (f"{np.median(fin):.4f}" if fin else "") + " |")
    lines.append("")
    if s20.get("missing"):
        lines += ["Missing (no finished training): " + ", ".join(s20["missing"]) + ".", ""]
    wrong = [name for name, v in s20["variants"].items()
             if v.get("critic_time") is not None and v["critic_time"] != (name == "V(s, t)")]
    if wrong:
        lines += ["**Check the trainings**: the critic of " + ", ".join(wrong) + " does not match its label "
                  "(config.json's critic_time).", ""]
    if paired is None:
        if s20.get("fisher_p") is not None:
            lines += [f"Without per-seed outcomes of both critics no paired test is possible; for comparison only, "
                      f"Fisher's exact p of the two counts is {s20['fisher_p']:.3f} ({RERUN}).", ""]
        return lines
    a, b = paired["arms"]
    m = paired["mcnemar"]
    every = paired_counts(per)  # exploratory seeds included: descriptive only
    lines += [f"Criterion, stated before the verdict: the critic's input matters to the collapse when the exact "
              f"two-sided McNemar test of the paired outcomes (seed s of both critics), on the seeds no exploratory run "
              f"used, gives p < 0.05; which critic collapses less is then told by the seeds that collapse with one "
              f"only. Here, on the {m['pairs']} fresh seeds, {mcnemar_text(m, a, b)}"
              + ("; p < 0.05: the critic's input matters, " + (f"{b} collapsing in fewer seeds" if m["a_only"] > m["b_only"]
                                                               else f"{a} collapsing in fewer seeds")
                 if m["p"] < 0.05 else "; p >= 0.05: the 20-seed study does not show at the 5 % level that the "
                                       "critic's input matters")
              + f". On all {every['mcnemar']['pairs']} seeds, the exploratory ones included (descriptive, not a test of "
              f"the hypothesis they suggested): McNemar p = {every['mcnemar']['p']:.3g}, Fisher p = "
              f"{every['fisher_p']:.3g}.", ""]
    return lines


def _seed_range(seeds) -> str:
    """'5-19' for consecutive seeds, else the list."""
    seeds = sorted(seeds)
    if not seeds:
        return "none"
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"
    return ", ".join(map(str, seeds))


def _fresh(doc, explored: set[int]) -> list[str]:
    """The confirmatory test on fresh seeds (doc["collapse_fresh"], results/collapse_fresh.json of
    `python -m experiments.collapse --fresh`), or how to run it and what it costs."""
    arms = list(studies.COLLAPSE_FRESH.values())
    n, budget = arms[0].seeds, 20000
    seeds = f"{arms[0].seed0}-{arms[0].seed0 + n - 1}"
    cf = doc.get("collapse_fresh")
    s20 = doc["collapse"].get("seeds20") or {}
    used = set(explored) | {p["seed"] for v in s20.get("variants", {}).values() for p in v.get("per_seed", []) if "seed" in p}
    episodes = n * len(arms) * budget
    lines = [f"### The confirmatory test: {n} fresh seeds", "",
             f"experiments/studies.py COLLAPSE_FRESH: the 20-seed study's two trainings (V(s) and V(s, t), "
             f"REINFORCE-with-baseline at lr 1e-3, {budget:,} episodes, evaluated every 100) on {n} seeds, {seeds}, "
             f"shared by both critics and disjoint from every seed of the other studies ({_seed_range(measure.other_seeds())}"
             "). Criterion, fixed before "
             "it runs: the critic's input matters to the collapse when the exact two-sided McNemar test of the paired "
             "outcomes on these seeds (leaving out any seed an earlier study used) gives p < 0.05; the direction is "
             "told by the seeds that collapse with one critic only.", ""]
    if not cf or not cf.get("paired"):
        pace = _pace(doc)
        lines += ["Not run yet" + (f" (missing: {', '.join(cf['missing'])})" if cf and cf.get("missing") else "")
                  + f". Command: `python -m experiments.collapse --fresh` (then `python -m experiments.report`). Cost: "
                  f"{n} seeds x {len(arms)} critics x {budget:,} episodes = {episodes:,} episodes" + pace + ".", ""]
        return lines
    per = {name: {p["seed"]: p["collapsed"] for p in a["per_seed"]} for name, a in cf["arms"].items()}
    paired = paired_counts(per, used | set(cf.get("exploratory_seeds", [])))
    m = paired["mcnemar"]
    a, b = paired["arms"]
    lines += ["| critic | fresh seeds | collapsed | fraction [95 % exact CI over seeds] | onset episodes (median, range) |",
              "|---|---|---|---|---|"]
    for name, v in paired["variants"].items():
        ons = [p["onset_episode"] for p in cf["arms"][name]["per_seed"]
               if p["seed"] in paired["seeds"] and p["onset_episode"] is not None]
        ci = f"{v['fraction']:.2f} [{v['ci'][0]:.2f}, {v['ci'][1]:.2f}]" if v["seeds"] else "-"
        lines.append(f"| {name} | {v['seeds']} | {v['collapsed']} | {ci} | "
                     + (f"{int(np.median(ons))} ({min(ons)}-{max(ons)})" if ons else "none") + " |")
    lines.append("")
    if paired["excluded"] or paired["unpaired"]:
        lines += [f"Left out of the test: seeds an earlier study used ({_seed_range(paired['excluded'])}) and seeds "
                  f"only one critic has ({_seed_range(paired['unpaired'])}).", ""]
    verdict = ("the critic's input matters: " + (f"{b} collapses in fewer seeds" if m["a_only"] > m["b_only"]
                                                 else f"{a} collapses in fewer seeds")) if m["p"] < 0.05 else \
        "the test does not show at the 5 % level that the critic's input matters"
    lines += [f"Verdict on the {m['pairs']} fresh seeds, {mcnemar_text(m, a, b)}; p {'<' if m['p'] < 0.05 else '>='} "
              f"0.05: {verdict}.", ""]
    return lines


def _pace(doc) -> str:
    """', about M min at the pace of the 20-seed study here (...)' from its recorded training time."""
    t = doc.get("timing", {}).get("train_s", {}).get("control/collapse_vs")
    s20 = doc["collapse"].get("seeds20")
    if not t or not s20:
        return ""
    v = s20["variants"].get("V(s)")
    if not v:
        return ""
    done = v["seeds"] * v.get("budget", 20000)
    total = sum(a.seeds for a in studies.COLLAPSE_FRESH.values()) * v.get("budget", 20000)
    return (f", about {t * total / done / 60:.0f} min of training at the pace control/collapse_vs had on "
            f"{doc.get('machine', 'the machine of the timing table')} ({v['seeds']} x {v.get('budget', 20000):,} "
            f"episodes in {t / 60:.1f} min)")


def _remedies(doc) -> list[str]:
    """The remedies table: collapsed seeds, episodes to a 90 % cut, final cut, the verdict at lr 1e-3."""
    spec = {s["lr"]: s for s in doc["study"] if s["variant"] == "spec (slope 1)"}
    n5 = len(spec[1e-3]["collapsed"])
    lines = ["### Remedies (options; the paper's specification stays the default)", "",
             "REINFORCE-with-baseline, 5 seeds, 20,000 episodes without stopping. `critic_time`: the critic sees "
             "t / duration as a fifth input (`--critic-time`); `value_scale 1000`: the critic's output scale 1000 "
             "instead of 100 (`--value-scale 1000`), so it follows large returns 10x faster; `slope S`: "
             "mu = 10 tanh(S raw / 10) (`--mean-slope S`, section 6). Collapsed seeds with the exact 95 % "
             "Clopper-Pearson interval of the fraction over the 5 seeds, the mean episode to a 90 % cut of FL's "
             "steady error (censored at 20,000), and the median final cut. Five seeds cannot show that a "
             "remedy prevents the collapse (see the McNemar floor above); the fresh-seed study above is the test of "
             "`critic_time`.", "",
             "Criteria of the last column (variants at lr 1e-3): *prevents the collapse*: none of its 5 seeds "
             "collapses; *significantly*: the exact two-sided McNemar test of its outcomes against the "
             f"specification's at lr 1e-3, paired by seed (both run seeds "
             f"{_seed_range(spec[1e-3].get('seeds', range(n5)))}), gives p < 0.05" + (
                 f", which {n5} shared seeds can never give (the smallest p is {smallest_sign_p(n5):.4f}), so no remedy "
                 "is called significant here" if smallest_sign_p(n5) >= 0.05 else "") + "; "
             "*hurts lr 1e-4*: at lr 1e-4 a seed collapses, or the median final cut is more than 0.01 "
             "below the specification's, or the mean episodes to a 90 % cut exceed 1.5 times the specification's.",
             "", "![collapse study](results/collapse_study.png)", "",
             "| variant | lr | collapsed [95 % exact CI over seeds] | episodes to a 90 % cut (per seed; mean) | final cut (median) | "
             "prevents the collapse without hurting lr 1e-4? |", "|---|---|---|---|---|---|"]
    for s in doc["study"]:
        verdict = ""
        if s["lr"] == 1e-3 and s["variant"] != "spec (slope 1)":
            at4 = next(x for x in doc["study"] if x["variant"] == s["variant"] and x["lr"] == 1e-4)
            prevents = s["n_collapsed"] == 0
            m = paired_flags(spec[1e-3], s)
            p = m["p"]
            hurts = at4["n_collapsed"] > 0 or at4["final_cut_median"] < spec[1e-4]["final_cut_median"] - 0.01 \
                or at4["cut90_rmst"] > 1.5 * spec[1e-4]["cut90_rmst"]
            test = (f"against the specification's {spec[1e-3]['n_collapsed']}/{len(spec[1e-3]['collapsed'])}, "
                    + mcnemar_text(m, "the specification", "the variant"))
            if prevents and not hurts:
                verdict = ("**yes**, significantly" if p < 0.05 else "no collapse in 5 seeds and no harm at lr 1e-4, "
                           "not significant") + f" ({test})"
            elif prevents:
                verdict = f"prevents it in 5 seeds, but hurts lr 1e-4 ({test})"
            else:
                verdict = f"no ({test})"
        lines.append(f"| {s['variant']} | {s['lr']:g} | {counts_ci(s['collapsed'])} | "
                     f"{eps(s['cut90_episode'])}; {s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {verdict} |")
    lines.append("")
    return lines
