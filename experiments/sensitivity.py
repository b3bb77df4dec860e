"""How sensitive is REINFORCE-with-baseline to gamma, GAE beta and the learning rate? `make sensitivity`
(`python -m experiments.sensitivity [--reuse]`, then `python -m experiments.report`).

One program (experiments/studies.py SENSITIVITY, trained by experiments/launch.py; issue 14)
trains REINFORCE-with-baseline on the grid gamma {0.99, 0.995, 0.999} x beta {0.9, 0.95, 0.98} x
lr {1e-3, 1e-4, 1e-5} x 5 seeds (135 runs, the paper's values are gamma 0.999, beta 0.98) with
aerojax's default protocol: the 20,000-episode budget of the linear decay and the default
early-stopping rule on the deterministic evaluations (every 200 episodes). Seed s shares its
initial networks and first episode across settings.

What a setting is judged by: the last deterministic evaluation of each run (the mean policy,
Eq. (14), from the fixed initial conditions; what the run would deploy), its steady RMSE (rad) and
its undiscounted return (comparable across gammas, unlike the discounted G_0). Effects are
ratios of steady RMSE, on a log scale: per factor level the geometric mean over the other two
factors and the seeds; against the paper's (gamma, beta) at the same lr the paired ratio over the
5 seeds (seed s against seed s: the geometric mean of the per-seed ratios) with its 95 % percentile
bootstrap interval (experiments.stats.intervals.ratio_ci) and the exact sign test of the per-seed
ratios against 1 (experiments.stats.exact.sign_test; with 5 seeds its smallest two-sided p is
0.0625, so the report says "all 5 seeds agree" and never "significant"). Per setting, `rmse_ci`
and `eval_return_sum_ci` are [mean, lo, hi] with the percentile bootstrap interval over the 5
seeds (experiments.stats.intervals.mean_ci: 10,000 resamples, seed 0; it never leaves the range
of the per-seed values, so no RMSE interval goes below 0 and no return interval above 0). With 5
seeds a percentile bootstrap interval is narrower than its nominal 95 % (the resampled means take
at most 126 distinct values and the interval has no small-sample correction): read it as
descriptive.

The intervals are computed from the per-seed values the file stores (`runs`: every run's final
RMSE and undiscounted return) by `with_intervals`, which both the analysis and
`python -m experiments.sensitivity --from-results` call: the latter recomputes the intervals of an
existing results/sensitivity.json in place (no training, no figure), e.g. one written before the
bootstrap.

Outputs: experiments/runs/sensitivity (the training), experiments/results/sensitivity.json and
sensitivity.png, which REPORT.md's section 7 is rendered from (experiments/report/sensitivity.py).
Not part of `make reproduce`; `--reuse` keeps a finished training of exactly this configuration;
`--from-results` only recomputes the intervals of the existing sensitivity.json (see above);
`--set PATH=VALUE ...` changes TrainConfig fields (`host.NAME=VALUE`: HostConfig fields), e.g. for
a short test.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure  # no pyplot: drawing chooses no backend

from aerojax import api, rundir
from experiments import launch, paths, studies
from experiments.stats.exact import sign_test
from experiments.stats.intervals import mean_ci, ratio_ci

GAMMAS, BETAS, LRS, SEEDS = studies.GAMMAS, studies.BETAS, studies.SENSITIVITY_LRS, studies.SENSITIVITY_SEEDS
PAPER = {"gamma": 0.999, "gae_beta": 0.98}
INTERVALS = {"method": "percentile bootstrap", "over": "the seeds of a setting (5)", "n_boot": 10_000, "seed": 0,
             "level": 0.95, "function": "experiments.stats.intervals.mean_ci (aerojax.metrics.bootstrap_ci)",
             "paired": "vs_paper: experiments.stats.intervals.ratio_ci, paired by seed",
             "test": "vs_paper_signs: exact two-sided sign test of the per-seed ratios against 1 "
                     "(experiments.stats.exact.sign_test)"}
"""How the intervals of sensitivity.json are computed (written into it as `intervals`)."""


def _last(x: np.ndarray) -> float:
    """The last finite entry of x (NaN when none is finite)."""
    ok = np.isfinite(x)
    return float(x[ok][-1]) if ok.any() else float("nan")


def analyse(out: pathlib.Path) -> dict:
    """The per-run readings, the per-setting table, the factor effects and the paired comparisons."""
    cfg, runs, _, _ = rundir.read_config(out)
    h = rundir.read_history(out)
    summ = rundir.read_summaries(out)
    per_run = []
    for i, r in enumerate(runs):
        per_run.append({"lr": r["lr"], "gamma": r["gamma"], "gae_beta": r["gae_beta"], "seed": r["seed"],
                        "rmse": _last(h["eval_steady_rmse"][i]), "eval_return_sum": _last(h["eval_return_sum"][i]),
                        "first_rmse": float(h["eval_steady_rmse"][i][0]),
                        "episodes": summ[i]["episodes"], "reason": summ[i]["stop_reason"]})

    def pick(**kw):
        return [p for p in per_run if all(p[k] == v for k, v in kw.items())]

    settings = []
    for lr in LRS:
        for g in GAMMAS:
            for b in BETAS:
                ps = sorted(pick(lr=lr, gamma=g, gae_beta=b), key=lambda p: p["seed"])
                rmse = np.array([p["rmse"] for p in ps])
                row = {"lr": lr, "gamma": g, "gae_beta": b, "rmse": rmse.tolist(),
                       "rmse_geo": float(np.exp(np.mean(np.log(rmse)))),
                       "seeds": [p["seed"] for p in ps],
                       "episodes": [p["episodes"] for p in ps], "reasons": [p["reason"] for p in ps]}
                settings.append(row)
    effects = {}
    for name, levels in (("gamma", GAMMAS), ("gae_beta", BETAS), ("lr", LRS)):
        effects[name] = [{"level": v, "rmse_geo": float(np.exp(np.mean(np.log([p["rmse"] for p in pick(**{name: v})]))))}
                         for v in levels]
    fl = float(np.median([p["first_rmse"] for p in per_run]))  # the untrained policy is FL plus d_hat ~ 0
    return with_intervals({"grid": {"gamma": GAMMAS, "gae_beta": BETAS, "lr": LRS, "seeds": SEEDS, "paper": PAPER},
                           "runs": per_run, "settings": settings, "effects": effects, "fl_rmse": fl,
                           "earliest_stop": cfg.stop.window + cfg.stop.patience, "budget": cfg.episodes})


def _per_seed(runs: list[dict], row: dict, key: str) -> dict[int, float]:
    """{seed: value `key`} of the runs of row's setting (lr, gamma, gae_beta)."""
    return {int(p["seed"]): float(p[key]) for p in runs
            if (p["lr"], p["gamma"], p["gae_beta"]) == (row["lr"], row["gamma"], row["gae_beta"])}


def with_intervals(doc: dict) -> dict:
    """doc (a sensitivity.json's dict) with every interval recomputed from the per-seed values in
    doc["runs"]: per setting `rmse` and `eval_return_sum` (per seed, in the order of `seeds`),
    `rmse_ci` and `eval_return_sum_ci` ([mean, lo, hi], the percentile bootstrap over the seeds,
    mean_ci), and for every setting but the paper's at its lr `vs_paper` (the paired ratio to the
    paper's setting over the seeds both have, ratio_ci) with `vs_paper_signs` (the exact sign test
    of the per-seed ratios against 1: {positive: seeds above the paper's, negative, zero, p});
    `intervals` says how. Nothing else changes. ValueError when a setting has no runs."""
    doc = dict(doc)
    paper = {r["lr"]: r for r in doc["settings"]
             if (r["gamma"], r["gae_beta"]) == (doc["grid"]["paper"]["gamma"], doc["grid"]["paper"]["gae_beta"])}
    out = []
    for row in doc["settings"]:
        row = {k: v for k, v in row.items() if k not in ("vs_paper", "vs_paper_signs")}
        rmse, ret = _per_seed(doc["runs"], row, "rmse"), _per_seed(doc["runs"], row, "eval_return_sum")
        if not rmse:
            raise ValueError(f"settings: got no runs of lr {row['lr']:g}, gamma {row['gamma']}, beta {row['gae_beta']} "
                             "in runs; expected the per-seed values the intervals are computed from")
        seeds = sorted(rmse)
        row.update({"seeds": seeds, "rmse": [rmse[s] for s in seeds], "eval_return_sum": [ret[s] for s in seeds],
                    "rmse_ci": mean_ci([rmse[s] for s in seeds]),
                    "eval_return_sum_ci": mean_ci([ret[s] for s in seeds])})
        ref = paper.get(row["lr"])
        if ref is not None and (row["gamma"], row["gae_beta"]) != (ref["gamma"], ref["gae_beta"]):
            base = _per_seed(doc["runs"], ref, "rmse")
            both = [s for s in seeds if s in base]
            row["vs_paper"] = ratio_ci([rmse[s] for s in both], [base[s] for s in both])
            row["vs_paper_signs"] = sign_test([np.log(rmse[s] / base[s]) for s in both])
        out.append(row)
    doc["settings"] = out
    doc["intervals"] = INTERVALS
    return doc


def figure(doc: dict, out: pathlib.Path, runs_dir: pathlib.Path) -> None:
    """Heat maps of the geometric-mean final steady RMSE (gamma x beta) per lr, and the evaluation
    curves at lr 1e-4 for the three gammas (beta 0.98)."""
    vals = np.array([s["rmse_geo"] for s in doc["settings"]])
    norm = LogNorm(vmin=vals.min(), vmax=max(vals.max(), doc["fl_rmse"]))
    fig = Figure(figsize=(19, 4.6), layout="constrained")
    axes = fig.subplots(1, 4, gridspec_kw={"width_ratios": [1, 1, 1, 1.5]})
    for ax, lr in zip(axes, LRS):
        m = np.array([[next(s["rmse_geo"] for s in doc["settings"] if (s["lr"], s["gamma"], s["gae_beta"]) == (lr, g, b))
                       for b in BETAS] for g in GAMMAS])
        im = ax.imshow(m, norm=norm, cmap="viridis_r", origin="lower")
        for i in range(len(GAMMAS)):
            for j in range(len(BETAS)):
                paper = (GAMMAS[i], BETAS[j]) == (PAPER["gamma"], PAPER["gae_beta"])
                ax.text(j, i, f"{m[i, j]:.4f}" + ("\n(paper)" if paper else ""), ha="center", va="center",
                        fontsize=8, color="white" if m[i, j] > np.sqrt(norm.vmin * norm.vmax) else "black")
        ax.set_xticks(range(len(BETAS)), [str(b) for b in BETAS])
        ax.set_yticks(range(len(GAMMAS)), [str(g) for g in GAMMAS])
        ax.set_xlabel("GAE beta")
        ax.set_ylabel("gamma")
        ax.set_title(f"lr {lr:g}")
    fig.colorbar(im, ax=axes[:3], shrink=0.9, pad=0.02, label="final steady RMSE (rad), geometric mean of 5 seeds")
    fig.suptitle("REINFORCE-with-baseline: the last deterministic evaluation's steady RMSE per (gamma, beta, lr)")
    _, runs, _, _ = rundir.read_config(runs_dir)
    h = rundir.read_history(runs_dir)
    ep = h["eval_episode"]
    ax = axes[3]
    for g, c in zip(GAMMAS, ("tab:blue", "tab:orange", "tab:green")):
        idx = [i for i, r in enumerate(runs) if r["lr"] == 1e-4 and r["gamma"] == g and r["gae_beta"] == 0.98]
        for k, i in enumerate(idx):
            ax.semilogy(ep, h["eval_steady_rmse"][i], color=c, lw=0.7, alpha=0.8, label=f"gamma {g}" if k == 0 else None)
    ax.axhline(doc["fl_rmse"], color="k", ls=":", lw=0.8, label="FL alone (first evaluation)")
    ax.set_xlabel("episode")
    ax.set_ylabel("evaluation steady RMSE (rad)")
    ax.set_title("lr 1e-4, beta 0.98, every seed (a curve ends at its stop)")
    ax.legend(fontsize=8)
    fig.savefig(out, dpi=110, bbox_inches="tight")


def training(values: dict) -> launch.Training:
    """studies.SENSITIVITY with the TrainConfig fields `values` (dotted path -> value) changed."""
    t = studies.SENSITIVITY
    return dataclasses.replace(t, fields={**t.fields, **values})


def main(argv=None) -> int:
    """Train (or reuse), analyse, write sensitivity.json and the figure. The training and the
    analysis share this process: the evaluations read here are the training's own, and nothing
    evaluated here depends on the CPU devices the training shards over."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reuse", action="store_true", help="reuse a finished training of the same configuration")
    p.add_argument("--out", default=str(paths.RUNS / "sensitivity"), help="the training's output directory")
    p.add_argument("--results", default=str(paths.RESULTS), help="where sensitivity.json and the figure go")
    p.add_argument("--from-results", action="store_true",
                   help="train nothing: recompute the intervals of the existing RESULTS/sensitivity.json from its "
                        "per-seed values (with_intervals) and write it back")
    p.add_argument("--set", nargs="+", default=[], metavar="PATH=VALUE",
                   help="change TrainConfig fields by dotted path (episodes=400 stop.window=200) or, as "
                        "host.NAME=VALUE, HostConfig fields (host.group=16 host.progress=false); a VALUE is JSON, "
                        "else a string")
    args = p.parse_args(argv)
    out, results = pathlib.Path(args.out), pathlib.Path(args.results)
    if args.from_results:
        path = results / "sensitivity.json"
        path.write_text(json.dumps(with_intervals(json.loads(path.read_text())), indent=1))
        print(f"[sensitivity] recomputed the intervals of {path} from its per-seed values; render REPORT.md: "
              "python -m experiments.report", flush=True)
        return 0
    values, host = launch.parse_fields(args.set)
    t = training(values)
    api.setup()
    wall = launch.train(t, out, args.reuse, dataclasses.replace(api.HostConfig(), **host))
    doc = analyse(out)
    doc.update({"train_s": wall, "date": time.strftime("%Y-%m-%d"), "training": launch.describe(t),
                "set": args.set})
    results.mkdir(parents=True, exist_ok=True)
    (results / "sensitivity.json").write_text(json.dumps(doc, indent=1))
    figure(doc, results / "sensitivity.png", out)
    print(f"[sensitivity] wrote {results}/sensitivity.json, sensitivity.png (training {wall / 60:.1f} min); "
          "render REPORT.md: python -m experiments.report", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
