"""REPORT.md section 3: the late collapse of REINFORCE-with-baseline at lr 1e-3 (diagnosis per seed,
the counts with exact intervals, the 20-seed study of the critic's input, the remedies)."""

from __future__ import annotations

import math

import numpy as np

from experiments.report.text import LRS, RERUN, counts_ci, eps
from experiments.stats.collapse import COLLAPSE_DEFINITION
from experiments.stats.exact import fisher_exact, fisher_flags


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
    p_lr = {lr: fisher_flags(con[f"baseline {lr:g}"], con[f"reinforce {lr:g}"]) for lr in LRS}
    lines = ["## 3. The late collapse of REINFORCE-with-baseline at lr 1e-3", "",
             f"*Collapse*: {COLLAPSE_DEFINITION}. In the full-horizon training {n} of {len(dg)} seeds of "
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
              f"{fisher_flags(fl_b, fl_r):.2f}, so 5 seeds are consistent with this reading but do not show a difference.", ""]
    lines += _seeds20(c.get("seeds20"))
    lines += _remedies(doc)
    return lines


def _fisher_floor(n: int) -> str:
    """What n seeds per setting can show at all: the smallest Fisher p of 0 of n against k of n."""
    need = next((k for k in range(1, n + 1) if fisher_exact(k, n, 0, n) < 0.05), None)
    return (f"With {n} seeds per setting, a count differs from 0 of {n} at the 5 % level only from "
            f"{need} of {n} (p = {fisher_exact(need, n, 0, n):.3f}); 3 of {n} against 0 of {n} gives "
            f"p = {fisher_exact(min(3, n), n, 0, n):.3f}." if need else "")


def _seeds20(s20) -> list[str]:
    """The 20-seed study of V(s) against V(s, t) (doc["collapse"]["seeds20"]), or what is missing."""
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
                     + " | " + (f"{np.median(fin):.4f}" if fin else "") + " |")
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
    """The remedies table: collapsed seeds, episodes to a 90 % cut, final cut, the verdict at lr 1e-3."""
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
            p = fisher_flags(s["collapsed"], spec[1e-3]["collapsed"])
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
                     f"{eps(s['cut90_episode'])}; {s['cut90_rmst']:.0f} | {s['final_cut_median']:.3f} | {verdict} |")
    lines.append("")
    return lines
