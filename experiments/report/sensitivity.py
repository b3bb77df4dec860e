"""REPORT.md section 7: sensitivity to gamma, GAE beta and the learning rate (doc["sensitivity"],
written by experiments/sensitivity.py)."""

from __future__ import annotations

import math

from experiments.report.text import stop_range
from experiments.stats.exact import sign_test, smallest_sign_p
from experiments.stats.intervals import boot, paired, ratio_ci


def section(doc) -> list[str]:
    """Section 7 from doc["sensitivity"] (experiments/sensitivity.py, `make sensitivity`)."""
    sv = doc.get("sensitivity")
    if sv is None:
        return []
    g = sv["grid"]
    n_runs = len(sv["runs"])
    n_seeds = g["seeds"]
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
             "the same lr, with its paired 95 % bootstrap interval over the seeds, and how many seeds are below / "
             f"above the paper's. FL alone: {sv['fl_rmse']:.4f} rad.", "",
             f"Criterion of the flags (stated before the table): a setting is *lower* (*higher*) than the paper's at "
             f"the same lr when every one of its {n_seeds} seeds ends with a lower (higher) steady RMSE than the same "
             f"seed with the paper's gamma and beta: all {n_seeds} seeds agree in sign. The test behind the word: the "
             f"exact two-sided sign test of the per-seed ratios against 1, whose smallest p with {n_seeds} seeds is "
             f"{smallest_sign_p(n_seeds):.4f} (all {n_seeds} agree)" + (
                 f", above 0.05: no comparison of {n_seeds} seeds can be significant at the 5 % level, and none is "
                 "called so." if smallest_sign_p(n_seeds) >= 0.05 else "; *significant*: its p < 0.05."), "",
             "![sensitivity](results/sensitivity.png)", "",
             "| lr | gamma | beta | steady RMSE (rad), geometric mean over seeds | mean [95 % bootstrap CI over seeds] | "
             "vs paper [95 % paired bootstrap CI over seeds] | seeds below / above the paper's (sign test p) | "
             "undiscounted eval return [95 % bootstrap CI over seeds] | episodes |", "|---|---|---|---|---|---|---|---|---|"]
    for r in _sens_settings(sv):
        vp, sg = r.get("vs_paper"), r.get("vs_paper_signs")
        vs = "(paper)" if vp is None else f"{vp[0]:.2f} [{vp[1]:.2f}, {vp[2]:.2f}]"
        signs = "" if sg is None else (f"{sg['negative']} / {sg['positive']} (p = {sg['p']:.3g})"
                                       + {"lower": " **lower**", "higher": " **higher**"}.get(_flag(sg), ""))
        m, lo, hi = boot(r["rmse"])
        rm, rlo, rhi = boot(r["eval_return_sum"])
        lines.append(f"| {r['lr']:g} | {r['gamma']} | {r['gae_beta']} | {r['rmse_geo']:.4f} | {m:.4f} [{lo:.4f}, "
                     f"{hi:.4f}] | {vs} | {signs} | {rm:.1f} [{rlo:.1f}, {rhi:.1f}] | {stop_range(r['episodes'], 20000)} |")
    lines += ["", "Intervals: 95 % percentile bootstrap over the 5 seeds (10,000 resamples, seed 0; paired by seed for "
              "*vs paper*), computed from the per-seed values sensitivity.json stores (experiments/sensitivity.py "
              "with_intervals). A percentile bootstrap interval never leaves the range of the per-seed values, so no "
              "RMSE interval reaches below 0 and no return interval above 0. With 5 seeds it is narrower than its "
              "nominal 95 % (the resampled means take at most 126 distinct values, and there is no small-sample "
              "correction), and a paired one can exclude 1 with 4 of 5 seeds on one side: the flags follow the sign "
              "criterion above, not the intervals.", "",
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
            a, b = paired(_with_seeds(r, sv), _with_seeds(paper, sv), "rmse")
            r["vs_paper"] = ratio_ci(a, b)
            r["vs_paper_signs"] = sign_test([math.log(x / y) for x, y in zip(a, b)])
        if "eval_return_sum" not in r:  # a sensitivity.json older than with_intervals: from its runs
            r["eval_return_sum"] = _with_seeds(r, sv)["eval_return_sum"]
        out.append(r)
    return out


def _with_seeds(r: dict, sv: dict) -> dict:
    """Setting r with `seeds`, `rmse` and `eval_return_sum` per seed (in seed order) from sv["runs"]
    when r lacks them (a sensitivity.json older than with_intervals)."""
    if "seeds" in r and "eval_return_sum" in r:
        return r
    ps = sorted((p for p in sv["runs"] if (p["lr"], p["gamma"], p["gae_beta"]) == (r["lr"], r["gamma"], r["gae_beta"])),
                key=lambda p: p["seed"])
    return {**r, "seeds": [p["seed"] for p in ps], "rmse": [p["rmse"] for p in ps],
            "eval_return_sum": [p["eval_return_sum"] for p in ps]}


def _flag(sg: dict | None) -> str | None:
    """'lower' / 'higher' when every seed's ratio to the paper's lies below / above 1 (all seeds
    agree in sign; sign_test's counts), else None."""
    if not sg:
        return None
    n = sg["positive"] + sg["negative"] + sg["zero"]
    return "lower" if sg["negative"] == n else ("higher" if sg["positive"] == n else None)


def _sensitivity_verdict(sv) -> str:
    """Which of the paper's fixed choices matter, from the paired intervals."""
    settings = _sens_settings(sv)
    better = [r for r in settings if _flag(r.get("vs_paper_signs")) == "lower"]
    worse = [r for r in settings if _flag(r.get("vs_paper_signs")) == "higher"]
    n_seeds = sv["grid"]["seeds"]
    chance = 2 * 0.5 ** n_seeds  # all seeds on one side when the setting makes no difference

    def names(rs):
        return ", ".join(f"gamma {r['gamma']} / beta {r['gae_beta']} at lr {r['lr']:g} "
                         f"({r['vs_paper'][0]:.2f}x)" for r in rs) or "none"

    eff = {k: max(e["rmse_geo"] for e in v) / min(e["rmse_geo"] for e in v) for k, v in sv["effects"].items()}
    order = sorted(eff, key=eff.get, reverse=True)
    n_cmp = sum("vs_paper" in r for r in sv["settings"])
    early = ", ".join(f"lr {lr:g}: {sum(r['episodes'] == sv['earliest_stop'] for r in sv['runs'] if r['lr'] == lr)} "
                      f"of {sum(r['lr'] == lr for r in sv['runs'])}" for lr in sv["grid"]["lr"])
    return ("Which choices matter: the largest main effect (ratio of the worst to the best level's geometric "
            "mean) is " + ", then ".join(f"{k} ({eff[k]:.1f}x)" for k in order) + ". Settings lower than the "
            f"paper's at the same lr in all {n_seeds} seeds (the criterion above; none significant, as no "
            f"{n_seeds}-seed comparison can be): {names(better)}. Higher in all {n_seeds} seeds: {names(worse)}. "
            f"These are {n_cmp} comparisons; a setting that makes no difference (each seed's sign a fair coin) has "
            f"all {n_seeds} seeds on one side with probability {chance:.4f}, so about {chance * n_cmp:.1f} of them "
            "could be flagged by chance; what "
            "carries weight is a direction that holds across the grid. The learning rate's effect is that of "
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
