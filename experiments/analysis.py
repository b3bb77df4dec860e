"""The analysis behind REPORT.md: from the training directories of the paper study
(experiments/studies.py PAPER, with the control study's 20-seed collapse trainings) to the JSON
that experiments/report/ renders. Every number is computed here from the runs; nothing is
typed in.

Definitions used throughout (also stated in REPORT.md):
- evaluation convergence (the claims): curves.plateau_episode on the periodic deterministic
  evaluations' steady RMSE (every 100 episodes, the evaluation at episode 0 included): the first
  evaluation from which every later one stays within PLATEAU_BAND x FL's steady RMSE (the run's
  first evaluation, d_hat ~ 0) of the run's final level (the mean of its last PLATEAU_FINAL
  evaluations), provided the learning rate is then still above PLATEAU_MIN_LR of kappa (linear
  decay to 0 over the budget) and the final level is not worse than FL's by more than the band.
  A band of 5 % of FL's RMSE is a band of +-0.05 on the cut: between settings the final cuts
  differ by 0.01 to 0.6, and a converged run's evaluations scatter by well under 0.05.
  A run that does not converge is censored at the budget (restricted mean). `plateau_start_eval`
  is the plateau's start without the learning-rate condition, so the report can apply other
  gates (claim 3 at 15, 25 and 35 %).
- for comparison only, the older criterion (curves.convergence_episode: 90 % of the way from the
  first full window to the run's own final level) on the 100-episode trailing mean of G_0 (final
  level = mean of its last 500 values) and on the evaluations' G_0 (trailing mean of 5, final level
  = mean of the last 10). It measures progress relative to the run's own final level, so it cannot
  tell a plateau from a run that stopped moving because the learning rate decayed to zero.
- cut: 1 - steady RMSE / FL's steady RMSE of the deterministic evaluation (FL's = the evaluation
  before training, d_hat ~ 0); the episode to a 90 % cut is the first evaluation with a cut >= 0.9
  (censored at the budget).
- collapse: the last evaluation's steady RMSE is above FL's (stats.collapse.collapsed): the
  compensator ends worse than none; counts of collapsed seeds come with exact Clopper-Pearson
  intervals; two counts on the same seeds are compared by the exact McNemar test (in the report),
  counts on different seeds by Fisher's exact test (stats.collapse.collapse_counts). The
  confirmatory test on fresh seeds is experiments/collapse.py's (`--fresh`, results/collapse_fresh.json).
- intervals: percentile bootstrap (aerojax.metrics.bootstrap_ci, 10,000 resamples, seed 0), over
  the seeds of a setting or over the evaluation runs (initial conditions, disturbances, plants) of
  one controller, as each key says; two settings that share seeds are compared by the paired
  interval of their per-seed differences (metrics.paired_diff_ci). No Student-t intervals. The
  statistics are experiments/stats/'s.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
from matplotlib.figure import Figure  # no pyplot: importing this module chooses no backend

from aerojax import compensators, curves, evaluate, metrics, plots, run, rundir, stopping, train
from experiments import collapse, controllers, robustness
from experiments.stats import intervals
from experiments.stats.collapse import collapse_counts, collapsed

LRS = (1e-3, 1e-4, 1e-5)
ALGOS = ("baseline", "reinforce")
BUDGET = 20000
EVAL_E = 100  # evaluation period of the full-horizon trainings
PLATEAU_BAND = 0.05  # plateau band: this fraction of FL's steady RMSE (= +-0.05 on the cut)
PLATEAU_FINAL = 10  # the final level: mean of the last 10 evaluations (the last 1,000 episodes)
PLATEAU_MIN_LR = 0.25  # a plateau must start while the lr is above 25 % of kappa (before 15,000 of 20,000)
INTERVALS = {"method": "percentile bootstrap", "function": "aerojax.metrics.bootstrap_ci", "n_boot": 10_000,
             "seed": 0, "level": 0.95, "paired": "aerojax.metrics.paired_diff_ci",
             "counts": "Clopper-Pearson (experiments.stats.exact.clopper_pearson), Fisher exact "
                       "(experiments.stats.exact.fisher_exact) for counts on different seeds, exact McNemar "
                       "(experiments.stats.exact.mcnemar) for two arms on the same seeds"}
"""How every interval in results.json is computed (experiments/report/ reads this key to know that the
intervals over runs are bootstrap ones; a results.json without it predates the change)."""
DEFAULT = stopping.StopRule()  # aerojax's default rule, applied to evaluations every 200 episodes
DEFAULT_EVAL_EVERY = run.TrainConfig().eval_every
CANDIDATES = [  # (name, what the rule sees, rule, evaluation period or None for training episodes)
    ("paper: absolute 500 on G_0", "return", stopping.PAPER, None),
    ("absolute 5 on G_0", "return", stopping.StopRule(400, 400, 5.0, "absolute"), None),
    ("relative 0.02 on G_0", "return", stopping.StopRule(400, 400, 0.02, "relative"), None),
    ("spread 0.5 on G_0", "return", stopping.StopRule(400, 400, 0.5, "spread"), None),
    ("relative 0.02 on the undiscounted sum", "return_sum", stopping.StopRule(400, 400, 0.02, "relative"), None),
    ("eval, W 400, P 400, relative 0.01", "eval_return", stopping.StopRule(400, 400, 0.01, "relative"), 100),
    ("eval, W 1000, P 1000, relative 0.01", "eval_return", stopping.StopRule(1000, 1000, 0.01, "relative"), 100),
    ("eval, W 2000, P 2000, relative 0.01 (default)", "eval_return", DEFAULT, DEFAULT_EVAL_EVERY),
    ("eval, W 2000, P 2000, spread 0.5", "eval_return", stopping.StopRule(2000, 2000, 0.5, "spread"), 200),
]


def load(d: pathlib.Path) -> dict:
    cfg, runs, _, _ = rundir.read_config(d)
    return {"dir": d, "cfg": cfg, "runs": runs, "h": rundir.read_history(d),
            "summ": rundir.read_summaries(d)}


def _idx(t, algo, lr):
    return [i for i, r in enumerate(t["runs"]) if r["algo"] == algo and r["lr"] == lr]


def cut(t, i) -> np.ndarray:
    """Cut of every evaluation of run i (1 - steady RMSE / the first evaluation's)."""
    ev = t["h"]["eval_steady_rmse"][i]
    return 1.0 - ev / ev[0]


def _stops(t, idx, which, rule, every) -> list[int | None]:
    """Exact stop episodes of `rule` on runs idx of a training trained to its budget (None: never):
    on the per-episode column `which`, or (every = an evaluation period) on the evaluations."""
    if every is None:
        return stopping.stop_episodes(t["h"][which][idx], rule)
    step = every // EVAL_E
    x = t["h"][which][idx][:, step::step]  # evaluations after every, 2 every, ... episodes
    es = stopping.stop_episodes(x, train.eval_rule(run.TrainConfig(stop=rule, eval_every=every, stop_return="eval")))
    return [None if e is None or e * every >= BUDGET else e * every for e in es]


def readings(full, sub) -> dict:
    """Return ranges and delta = 500 stops under each reading; the candidate rules on `full`."""
    ranges, d500 = [], []
    for rate, t in (("control", full), ("substeps", sub)):
        for which, name in (("return", "discounted"), ("return_sum", "undiscounted")):
            x = t["h"][which]
            first, last = x[:, :100].mean(1), x[:, -100:].mean(1)
            b = int(np.argmax(last))
            ranges.append({"reward_rate": rate, "return": name, "untrained": [float(first.min()), float(first.max())],
                           "best": float(last[b]), "best_run": t["runs"][b]})
            stops = {f"{a} {lr:g}": _stops(t, _idx(t, a, lr), which, stopping.PAPER, None) for a in ALGOS for lr in LRS}
            d500.append({"reward_rate": rate, "return": name, "stops": stops})
    rules = []
    for name, which, rule, every in CANDIDATES:
        per = {}
        for a in ALGOS:
            for lr in LRS:
                rows = []
                idx = _idx(full, a, lr)
                for i, s in zip(idx, _stops(full, idx, which, rule, every)):
                    ep = s if s is not None else BUDGET
                    c = cut(full, i)
                    rows.append({"stop": s, "cut_at_stop": float(c[ep // EVAL_E]), "final_cut": float(c[-1])})
                per[f"{a} {lr:g}"] = rows
        rules.append({"name": name, "sees": which, "rule": rule.__dict__, "eval_every": every, "settings": per})
    return {"ranges": ranges, "delta500": d500, "rules": rules}


def _conv_eval(t, i):
    """Evaluation convergence episode of run i by the older criterion (None: did not converge)."""
    e = curves.convergence_episode(t["h"]["eval_return"][i][1:], width=5, final=10)
    return None if e is None else e * EVAL_E


def plateau(t, i, min_lr_fraction: float = PLATEAU_MIN_LR) -> int | None:
    """Evaluation convergence episode of run i by the plateau criterion of the module docstring
    (curves.plateau_episode on the steady RMSE; None: did not converge); min_lr_fraction 0 gives the
    plateau's start whatever the learning rate then (`plateau_start_eval`: the report applies any
    learning-rate gate to it)."""
    ev = np.asarray(t["h"]["eval_steady_rmse"][i], np.float64)
    ep = t["h"]["eval_episode"]
    return curves.plateau_episode(ev, ep, curves.linear_lr_fraction(ep, t["cfg"].episodes),
                                  band=PLATEAU_BAND * float(ev[0]), min_lr_fraction=min_lr_fraction,
                                  higher_is_better=False, final=PLATEAU_FINAL)


def last_evals_scatter(t) -> dict:
    """The scatter the plateau band has to tolerate: per run that does not collapse, the standard
    deviation of the cut over its last PLATEAU_FINAL evaluations; their median and largest value."""
    sds = [float(np.nanstd(cut(t, i)[-PLATEAU_FINAL:], ddof=1)) for i in range(len(t["runs"]))
           if not collapsed(t["h"]["eval_steady_rmse"][i])]
    return {"median": float(np.median(sds)), "max": float(np.max(sds)), "runs": len(sds)}


def settings(t, with_conv: bool) -> list[dict]:
    out = []
    for a in ALGOS:
        for lr in LRS:
            idx = _idx(t, a, lr)
            ret = t["h"]["return"][idx]
            finals = [float(r[np.isfinite(r)][-100:].mean()) for r in ret]
            row = {"algo": a, "lr": lr, "seeds": [t["runs"][i]["seed"] for i in idx],
                   "episodes": [t["summ"][i]["episodes"] for i in idx],
                   "final_return": finals, "final_return_ci": intervals.mean_ci(finals),
                   "final_eval_cut": [float(cut(t, i)[np.isfinite(cut(t, i))][-1]) for i in idx]}
            row["final_eval_cut_median_range"] = intervals.median_range(row["final_eval_cut"])
            if with_conv:
                tt, ok = curves.convergence_times(ret, BUDGET)
                row["conv_train"] = [int(x) if k else None for x, k in zip(tt, ok)]
                row["conv_train_rmst"] = curves.restricted_mean_time(tt, BUDGET)
                ce = [_conv_eval(t, i) for i in idx]
                row["conv_eval"] = ce
                row["conv_eval_rmst"] = curves.restricted_mean_time([BUDGET if c is None else c for c in ce], BUDGET)
                pe = [plateau(t, i) for i in idx]
                row["plateau_eval"] = pe
                row["plateau_start_eval"] = [plateau(t, i, 0.0) for i in idx]
                row["plateau_eval_rmst"] = curves.restricted_mean_time([BUDGET if c is None else c for c in pe], BUDGET)
                row["still_improving_15000"] = [curves.still_improving(r, 15000) for r in ret]
                row["return_at"] = {str(n): [float(curves.smooth(r, 100)[n - 1]) for r in ret] for n in (2500, 15000, 20000)}
                row["smoothed"] = _band(ret)
            out.append(row)
    return out


def _band(ret, width=100, every=100):
    s = np.stack([curves.smooth(r, width) for r in ret])
    keep = np.arange(width - 1, s.shape[1], every)
    sub = s[:, keep]
    return {"episode": (keep + 1).tolist(), "mean": np.nanmean(sub, 0).round(2).tolist()}


def study(studies: dict[str, dict], lrs_of: dict[str, tuple]) -> list[dict]:
    """Per variant and lr (baseline): collapses, episodes to a 90 % cut (censored), final cut."""
    rows = []
    for name, t in studies.items():
        for lr in lrs_of[name]:
            idx = _idx(t, "baseline", lr)
            c90, fin, col = [], [], []
            for i in idx:
                c = cut(t, i)
                hit = np.nonzero(c >= 0.9)[0]
                c90.append(int(t["h"]["eval_episode"][hit[0]]) if hit.size else None)
                fin.append(float(c[-1]))
                col.append(collapsed(t["h"]["eval_steady_rmse"][i]))
            times = [BUDGET if x is None else x for x in c90]
            rows.append({"variant": name, "lr": lr, "seeds": [t["runs"][i]["seed"] for i in idx], "cut90_episode": c90,
                         "cut90_rmst": curves.restricted_mean_time(times, BUDGET), "final_cut": fin,
                         "final_cut_median": float(np.median(fin)), "collapsed": col, "n_collapsed": int(sum(col)),
                         "final_eval_rmse": [float(t["h"]["eval_steady_rmse"][i][-1]) for i in idx]})
    return rows


def study_figure(studies: dict[str, dict], path: pathlib.Path) -> None:
    """Deterministic-evaluation steady RMSE of every seed at lr 1e-3 and 1e-4, one panel per variant."""
    fig = Figure(figsize=(3.2 * len(studies), 5.5))
    axes = fig.subplots(2, len(studies), sharex=True, sharey=True)
    for j, (name, t) in enumerate(studies.items()):
        for k, lr in enumerate((1e-3, 1e-4)):
            ax = axes[k, j]
            for i in _idx(t, "baseline", lr):
                ax.semilogy(t["h"]["eval_episode"], t["h"]["eval_steady_rmse"][i], lw=0.8)
            ax.axhline(t["h"]["eval_steady_rmse"][0][0], color="k", ls="--", lw=0.8)
            ax.set_title(f"{name}, lr {lr:g}", fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("episode")
    for ax in axes[:, 0]:
        ax.set_ylabel("eval steady RMSE (rad)")
    fig.suptitle("REINFORCE-with-baseline, 5 seeds; dashed: FL alone", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def evaluate_seeds(t, disturbance: bool, figure: pathlib.Path | None) -> dict:
    """FL vs FL + compensator (100 runs) for every baseline lr 1e-4 seed; figure for seed 0."""
    cfg = evaluate.EvalConfig(runs=100, seed=0, disturbance=disturbance)
    per_seed = []
    for i in _idx(t, "baseline", 1e-4):
        fn, params, _ = evaluate.load_policy(t["dir"], i)
        res = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None), "fl_rl": (fn, params)})
        doc = evaluate.metrics_json(res, cfg)
        seed = t["runs"][i]["seed"]
        per_seed.append({"seed": seed, "run": i,
                         **{n: {m: doc[n][m] for m in metrics.METRIC_NAMES}
                            | {k: {m: doc[n][k][m] for m in metrics.METRIC_NAMES}
                               for k in ("ci95", "median", "range", "constant") if k in doc[n]}
                            for n in ("fl", "fl_rl")}})
        if figure is not None and seed == 0:
            what = "with injected disturbance" if disturbance else "random initial conditions"
            plots.response(res, figure, title=f"100 runs, seed 0, {what}")
    across = {m: intervals.mean_ci([s["fl_rl"][m] for s in per_seed]) for m in metrics.METRIC_NAMES}
    return {"varies_over": "per seed: the 100 runs (initial conditions, and disturbances when drawn); across "
                           "seeds: the seeds' 100-run means", "runs": cfg.runs,
            "per_seed": per_seed, "fl_rl_across_seeds": across, "fl": per_seed[0]["fl"]}


def collapse_seeds(dir_vs: pathlib.Path, dir_vst: pathlib.Path, algo: str = "baseline", lr: float = 1e-3) -> dict | None:
    """The collapse re-measured on many seeds with the critic V(s) (dir_vs) and V(s, t) (dir_vst,
    `--critic-time`): per variant the seeds of (algo, lr) that collapsed (stats.collapse.collapsed),
    their onsets (stats.collapse.onset), the count with its exact Clopper-Pearson 95 % interval
    and, with both variants present, the two-sided Fisher exact p (stats.collapse.collapse_counts).
    A directory without a finished training is listed in `missing`; None when neither is there."""
    flags, per = {}, {}
    missing = []
    for name, d in (("V(s)", pathlib.Path(dir_vs)), ("V(s, t)", pathlib.Path(dir_vst))):
        rec = collapse.seed_records(d, algo, lr)
        if rec is None:
            missing.append(str(d))
            continue
        flags[name] = [p["collapsed"] for p in rec["per_seed"]]
        per[name] = rec
    if not flags:
        return None
    out = collapse_counts(flags)
    for name, v in out["variants"].items():
        v.update(per[name])
    out.update({"algo": algo, "lr": lr, "missing": missing})
    return out


def analyse(runs_dir: pathlib.Path, results: pathlib.Path, seeds: int) -> dict:
    """Everything REPORT.md shows, as one JSON-able dict; writes the figures into `results`."""
    t = {name: load(runs_dir / name) for name in ("paper", "full", "full_substeps", "slope3", "slope10",
                                                 "critic_time", "value_scale")}
    full = t["full"]
    for name in ("paper", "full"):
        plots.returns_figure(t[name]["h"]["return"], run.as_runs(t[name]["runs"]), results / f"fig3_{name}.png")
    plots.eval_figure(full["h"]["eval_episode"], full["h"]["eval_steady_rmse"], run.as_runs(full["runs"]),
                      results / "eval_full.png")
    studies = {"spec (slope 1)": full, "critic_time": t["critic_time"], "value_scale 1000": t["value_scale"],
               "slope 3": t["slope3"], "slope 10": t["slope10"]}
    lrs_of = {"spec (slope 1)": LRS, "critic_time": (1e-3, 1e-4), "value_scale 1000": (1e-3, 1e-4),
              "slope 3": LRS, "slope 10": LRS}
    study_figure(studies, results / "collapse_study.png")
    control = runs_dir / "control"
    seeds20 = collapse_seeds(control / "collapse_vs", control / "collapse_vst")
    counts = {f"{a} {lr:g}": [collapsed(full["h"]["eval_steady_rmse"][i]) for i in _idx(full, a, lr)]
              for a in ALGOS for lr in LRS}
    doc = {"seeds": seeds, "budget": BUDGET, "intervals": INTERVALS,
           "plateau": {"band_fraction_of_fl": PLATEAU_BAND, "final_evaluations": PLATEAU_FINAL,
                       "min_lr_fraction": PLATEAU_MIN_LR, "metric": "eval_steady_rmse",
                       "last_evals_cut_std": last_evals_scatter(full)},
           "readings": readings(full, t["full_substeps"]),
           "trainings": {"paper": {"config": t["paper"]["cfg"].__class__.__name__,
                                   "settings": settings(t["paper"], False)},
                         "full": {"settings": settings(full, True)}},
           "collapse": {"diagnosis": collapse.diagnose(full["dir"], "baseline", 1e-3),
                        "contrast": counts,  # the report gives the counts exact intervals and McNemar p (shared seeds)
                        "min_grad_norm_actor": float(np.nanmin(full["h"]["grad_norm_actor"])),
                        "max_grad_norm": full["cfg"].max_grad_norm,
                        **({"seeds20": seeds20} if seeds20 is not None else {})},
           "study": study(studies, lrs_of),
           "evaluation": {n: evaluate_seeds(t[n], False, results / f"fig4_{n}.png") for n in ("paper", "full")},
           "robustness": {n: evaluate_seeds(t[n], True, results / f"fig5_{n}.png") for n in ("paper", "full")},
           "param_robustness": robustness.table(full["dir"], "baseline", 1e-4),
           "controllers": controllers.table(runs_dir)}
    return json.loads(json.dumps(doc))  # plain JSON types only
