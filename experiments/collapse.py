"""The late collapse of REINFORCE-with-baseline at lr 1e-3 (issue 10, section 3): diagnosis.

`python -m experiments.collapse DIR [--algo baseline --lr 1e-3]` reads a training directory
trained with periodic evaluations (`--eval-every`) and prints, per seed of that setting:
- whether it collapsed: its last deterministic evaluation leaves a larger steady RMSE than the
  evaluation before training (FL with d_hat ~ 0), i.e. the compensator ends worse than none;
- the best evaluation and, for a collapsed seed, the onset: the first evaluation after the best
  one whose steady RMSE exceeds FL's;
- the per-episode diagnostics of the training history in two phases, the 1,000 episodes before
  the onset (before the best evaluation's episode + 1,000 for a seed that did not collapse) and the
  last 1,000: log sigma, mean and largest |mu| (rad/s^2; the mean's bound is 10), the critic's RMS
  error against G_t, the actor's and critic's gradient norms before clipping and the fraction of
  episodes clipped (norm above max_grad_norm);
- windows matched in episode: for every seed, the same diagnostics over the 1,000 episodes before
  each *other* collapsed seed's onset (`matched`), so a seed that converges is compared with a
  collapsing one at the same episodes, i.e. at the same learning rate (the lr decays linearly to 0
  over the budget: the last 1,000 episodes of a converging seed run at lr < 5 % of kappa and are not
  comparable with a window before an onset);
- from the final parameters, one training episode (exploration on, nominal conditions of that
  episode): the spread (std) of the raw GAE advantages before normalisation, the fraction of steps
  whose mean sits in the saturated part of the bound (|mu| > 0.99 bound: d mu / d raw < 0.02), and
  the median |raw pre-tanh output| in units of the bound.
`diagnose` returns the same as a list of dicts (experiments/analysis.py puts it in results.json,
REPORT.md section 3). What a collapse is, its onset and the exact statistics of the counts of
collapsed seeds are in experiments/stats/collapse.py and experiments/stats/exact.py.

The confirmatory collapse test on fresh seeds (issue 34): `python -m experiments.collapse --fresh
[--reuse]` trains experiments/studies.py COLLAPSE_FRESH, REINFORCE-with-baseline at lr 1e-3 for
20,000 episodes with the critic V(s) and V(s, t), both arms on the same seeds seed0, seed0 + 1,
... (launch.Training numbers seeds from 0, so these trainings go through `train_fresh`, not
launch.train_all), disjoint from the seeds of every other study (`other_seeds`, computed from the
studies' definitions); then `analyse_fresh` writes experiments/results/collapse_fresh.json: per
arm and seed the collapse and its onset, and the paired comparison on the fresh seeds only
(stats.collapse.paired_counts: the exact McNemar test), which REPORT.md section 3 renders
(`python -m experiments.report`). `--analyse-only` analyses finished trainings without training.
Cost: seeds x 2 arms x 20,000 episodes (40 seeds: 1,600,000 episodes).
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import time

from aerojax import api, curves, networks, returns, rollout, run, rundir, train
from aerojax.learners import pg
from experiments import launch, paths, studies
from experiments.stats.collapse import collapsed, onset, paired_counts

PHASE = 1000


def final_episode_stats(cfg: run.TrainConfig, params: dict, key: jax.Array, episode: int) -> dict:
    """Advantage spread, saturation and raw output of one training episode of the final policy."""
    traj = pg.collect(cfg, params["actor"], key, jnp.asarray(episode))
    mu, _ = networks.actor_apply(cfg.net, params["actor"], traj.obs)
    tau = rollout.control_times(cfg.spec) / cfg.spec.duration  # as pg.loss_fn
    values = networks.critic_apply(cfg.net, params["critic"], traj.obs, tau)
    adv = returns.gae(traj.reward, values, cfg.gamma, cfg.gae_beta)
    g = returns.discounted_returns(traj.reward, cfg.gamma)
    b = cfg.net.mean_bound
    ratio = np.clip(np.abs(np.asarray(mu, np.float64)) / b, 0.0, 1.0 - 1e-12)
    raw = np.arctanh(ratio) / cfg.net.mean_slope  # |raw| / bound
    return {"adv_std": float(jnp.std(adv)), "return_std": float(jnp.std(g)),
            "saturated_fraction": float(np.mean(ratio > 0.99)), "median_raw_over_bound": float(np.median(raw)),
            "mean_abs_mu": float(np.mean(np.abs(np.asarray(mu))))}


def _phase(h: dict, lo: int, hi: int, clip: float) -> dict:
    sl = slice(max(lo, 0), max(hi, 1))
    ok = np.isfinite(h["return"][sl])
    pick = {k: h[k][sl][ok] for k in ("log_std", "mu_abs_mean", "mu_abs_max", "critic_rmse",
                                     "grad_norm_actor", "grad_norm_critic")}
    out = {k: float(np.mean(v)) for k, v in pick.items()}
    out["clipped_actor"] = float(np.mean(pick["grad_norm_actor"] > clip))
    return out


def diagnose(train_dir: pathlib.Path, algo: str = "baseline", lr: float = 1e-3) -> list[dict]:
    """One dict per seed of (algo, lr): see the module docstring."""
    cfg, runs, _, _ = rundir.read_config(train_dir)
    hist = rundir.read_history(train_dir)
    params = rundir.load_params(train_dir, cfg, len(runs))
    eval_episode = hist["eval_episode"]
    idx = [i for i, r in enumerate(runs) if r["algo"] == algo and r["lr"] == lr]
    onsets = {runs[i]["seed"]: onset(hist["eval_steady_rmse"][i], eval_episode) for i in idx
              if collapsed(hist["eval_steady_rmse"][i])}
    out = []
    for i in idx:
        r = runs[i]
        h = {k: hist[k][i] for k in train.OUTPUTS}
        ev = hist["eval_steady_rmse"][i]
        best = int(np.nanargmin(ev))
        col = collapsed(ev)
        on = onsets.get(r["seed"]) if col else None
        done = int(np.isfinite(h["return"]).sum())
        pre_end = on if on is not None else min(int(eval_episode[best]) + PHASE, done)
        p_i = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[i]), params)
        key = jax.random.split(jax.random.PRNGKey(r["seed"]))[1]
        matched = [{"onset_seed": s, "episodes": [max(e - PHASE, 0) + 1, e],
                    "lr_fraction": _lr_fraction(e, cfg.episodes), **_phase(h, e - PHASE, e, cfg.max_grad_norm)}
                   for s, e in sorted(onsets.items(), key=lambda x: (x[1] is None, x[1] or 0))
                   if s != r["seed"] and e is not None and e <= done]
        out.append({"seed": r["seed"], "run": i, "collapsed": col, "onset_episode": on,
                    "fl_eval_rmse": float(ev[0]), "best_eval_rmse": float(ev[best]),
                    "best_eval_episode": int(eval_episode[best]),
                    "final_eval_rmse": float(ev[np.isfinite(ev)][-1]),
                    "before": _phase(h, pre_end - PHASE, pre_end, cfg.max_grad_norm)
                    | {"episodes": [max(pre_end - PHASE, 0) + 1, pre_end],
                       "lr_fraction": _lr_fraction(pre_end, cfg.episodes)},
                    "last": _phase(h, done - PHASE, done, cfg.max_grad_norm)
                    | {"episodes": [max(done - PHASE, 0) + 1, done], "lr_fraction": _lr_fraction(done, cfg.episodes)},
                    "matched": matched,
                    "final_policy": final_episode_stats(cfg, p_i, key, done)})
    return out


def _lr_fraction(episode: int, budget: int) -> float:
    """The learning rate over its initial value at the end of a window ending at `episode`
    (linear decay to 0 over the budget: 1 - episode / budget)."""
    return float(curves.linear_lr_fraction(episode, budget))


def seed_records(d: pathlib.Path, algo: str = "baseline", lr: float = 1e-3) -> dict | None:
    """The collapse of every seed of (algo, lr) in the training directory d: {dir, critic_time,
    budget, eval_every, per_seed: [{seed, collapsed, onset_episode, fl_eval_rmse,
    final_eval_rmse}]}; None when d holds no finished training."""
    d = pathlib.Path(d)
    if not rundir.is_finished(d):
        return None
    cfg, runs, _, _ = rundir.read_config(d)
    h = rundir.read_history(d)
    ev = h["eval_steady_rmse"]
    per = []
    for i, r in enumerate(runs):
        if r["algo"] != algo or r["lr"] != lr:
            continue
        c = collapsed(ev[i])
        per.append({"seed": r["seed"], "collapsed": c, "onset_episode": onset(ev[i], h["eval_episode"]) if c else None,
                    "fl_eval_rmse": float(ev[i][0]), "final_eval_rmse": float(ev[i][np.isfinite(ev[i])][-1])})
    return {"dir": str(d), "critic_time": bool(cfg.net.critic_time), "budget": cfg.episodes,
            "eval_every": cfg.eval_every, "per_seed": per}


def study_seeds(t: launch.Training) -> set[int]:
    """The seeds training t runs: t.seed0 .. t.seed0 + t.seeds - 1."""
    return set(range(t.seed0, t.seed0 + t.seeds))


def other_seeds() -> set[int]:
    """Every seed of every other study's trainings (studies.PAPER, CONTROL and SENSITIVITY,
    computed from their definitions): the seeds the fresh study must not use."""
    return set().union(*(study_seeds(t) for t in [*studies.PAPER, *studies.CONTROL, studies.SENSITIVITY]))


def fresh_seeds(study: dict = studies.COLLAPSE_FRESH) -> dict[str, set[int]]:
    """Per arm of the fresh study, its seeds."""
    return {name: study_seeds(t) for name, t in study.items()}


def train_fresh(study: dict = studies.COLLAPSE_FRESH, runs_dir: pathlib.Path = paths.RUNS, reuse: bool = False,
                host: api.HostConfig | None = None) -> dict[str, float]:
    """Train both arms of the fresh study into runs_dir/NAME (launch.train_all; with `reuse` an arm
    whose directory holds exactly that configuration and those runs is kept); {name: wall time
    (s)}. ValueError, before anything is trained, when the study's seeds meet another study's or
    its arms do not share their seeds."""
    check_fresh(study)
    return launch.train_all(list(study.values()), runs_dir, reuse, host)


def check_fresh(study: dict = studies.COLLAPSE_FRESH) -> None:
    """ValueError unless the arms share their seeds and none of them is another study's."""
    seeds = fresh_seeds(study)
    first = next(iter(seeds.values()))
    if any(s != first for s in seeds.values()):
        raise ValueError("arms: got different seeds per arm; expected the same seeds in both (a paired test)")
    clash = sorted(first & other_seeds())
    if clash:
        raise ValueError(f"seed0: got seeds {clash[0]}-{clash[-1]} that other studies use; expected fresh seeds")


def analyse_fresh(study: dict = studies.COLLAPSE_FRESH, runs_dir: pathlib.Path = paths.RUNS,
                  exclude: set[int] | None = None, algo: str = "baseline", lr: float = 1e-3) -> dict:
    """The fresh-seed collapse test from the arms' training directories: per arm its seed_records
    (None: not trained; its directory is then listed in `missing`), and `paired`, the paired
    comparison (stats.collapse.paired_counts: the counts with exact intervals and the exact
    McNemar test) on the seeds both arms have, leaving out `exclude` (default: other_seeds(), the
    seeds of every other study; any such seed found in the arms is listed in paired["excluded"]).
    `paired` is None until both arms are there."""
    exclude = other_seeds() if exclude is None else set(exclude)
    arms, missing = {}, []
    for name, t in study.items():
        rec = seed_records(runs_dir / t.name, algo, lr)
        if rec is None:
            missing.append(str(runs_dir / t.name))
        arms[name] = rec
    paired = None
    if all(a is not None for a in arms.values()):
        paired = paired_counts({name: {p["seed"]: p["collapsed"] for p in a["per_seed"]} for name, a in arms.items()},
                               exclude)
    first = next(iter(study.values()))
    return {"study": {name: t.name for name, t in study.items()}, "seed0": first.seed0,
            "planned_seeds": first.seeds, "algo": algo, "lr": lr, "exploratory_seeds": sorted(exclude),
            "arms": arms, "paired": paired, "missing": missing,
            "test": "exact two-sided McNemar test of the paired outcomes (stats.exact.mcnemar), level 0.05"}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("train_dir", type=pathlib.Path, nargs="?", help="a training directory to diagnose")
    p.add_argument("--algo", default="baseline")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--json", action="store_true", help="print the dicts as JSON")
    p.add_argument("--fresh", action="store_true",
                   help="train and analyse the fresh-seed collapse study (studies.COLLAPSE_FRESH) into "
                        "results/collapse_fresh.json")
    p.add_argument("--reuse", action="store_true", help="with --fresh: keep an arm trained with the same configuration")
    p.add_argument("--analyse-only", action="store_true", help="with --fresh: analyse what is trained, train nothing")
    args = p.parse_args(argv)
    if args.fresh:
        check_fresh()
        if not args.analyse_only:
            api.setup()
            train_fresh(reuse=args.reuse)
        doc = analyse_fresh()
        paths.RESULTS.mkdir(parents=True, exist_ok=True)
        (paths.RESULTS / "collapse_fresh.json").write_text(json.dumps(doc, indent=1))
        print(f"[collapse] wrote {paths.RESULTS}/collapse_fresh.json; render REPORT.md: python -m experiments.report",
              flush=True)
        return 0
    if args.train_dir is None:
        p.error("train_dir: got none; expected a training directory (or --fresh)")
    api.setup(devices=1)
    rows = diagnose(args.train_dir, args.algo, args.lr)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    for d in rows:
        print(f"seed {d['seed']}: {'COLLAPSED at ' + str(d['onset_episode']) if d['collapsed'] else 'no collapse'}; "
              f"eval steady RMSE FL {d['fl_eval_rmse']:.4f}, best {d['best_eval_rmse']:.4f} "
              f"(episode {d['best_eval_episode']}), final {d['final_eval_rmse']:.4f}")
        for phase in ("before", "last"):
            ph = d[phase]
            print(f"   {phase:6s} log_std {ph['log_std']:+.2f}  |mu| mean {ph['mu_abs_mean']:.2f} max {ph['mu_abs_max']:.2f}"
                  f"  critic rmse {ph['critic_rmse']:.2f}  |g_actor| {ph['grad_norm_actor']:.2f}"
                  f" (clipped {ph['clipped_actor']:.0%})  |g_critic| {ph['grad_norm_critic']:.3f}")
        for ph in d["matched"]:
            print(f"   at seed {ph['onset_seed']}'s onset (episodes {ph['episodes'][0]}-{ph['episodes'][1]}, lr "
                  f"{ph['lr_fraction']:.0%} of kappa): critic rmse {ph['critic_rmse']:.2f}  log_std {ph['log_std']:+.2f}"
                  f"  |mu| mean {ph['mu_abs_mean']:.2f}")
        fp = d["final_policy"]
        print(f"   final policy: std of GAE advantages {fp['adv_std']:.3f} (of G_t {fp['return_std']:.1f}), "
              f"saturated {fp['saturated_fraction']:.0%}, median |raw|/bound {fp['median_raw_over_bound']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
