"""The late collapse of REINFORCE-with-baseline at lr 1e-3 (issue 10, section 3): diagnosis.

`python experiments/collapse.py DIR [--algo baseline --lr 1e-3]` reads a training directory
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
`diagnose` returns the same as a list of dicts (experiments/reproduce.py puts it in REPORT.md).

Counts of collapsed seeds are small (5 or 20 seeds per setting), so they come with exact
intervals and tests (pure Python, math.comb): `clopper_pearson` (the exact binomial interval of a
proportion), `fisher_exact` (two-sided p of Fisher's exact test comparing two counts) and
`collapse_counts` (both, for the seeds of several variants).
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import cli, curves, networks, returns, rollout, run, rundir, train

PHASE = 1000


def collapsed(eval_rmse: np.ndarray) -> bool:
    """The last finite evaluation's steady RMSE is above the first's (before training)."""
    v = eval_rmse[np.isfinite(eval_rmse)]
    return bool(v[-1] > v[0])


def _binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p)."""
    if k < 0:
        return 0.0
    if k >= n:
        return 1.0
    return min(1.0, sum(math.comb(n, i) * p ** i * (1.0 - p) ** (n - i) for i in range(k + 1)))


def _count(k, n) -> tuple[int, int]:
    """(k, n) as ints; ValueError unless they are integers with 0 <= k <= n and n >= 1."""
    try:
        ok = int(k) == k and int(n) == n and 0 <= k <= n and n >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"k, n: got {k!r}, {n!r}; expected integers 0 <= k <= n, n >= 1")
    return int(k), int(n)


def _bisect(f, lo: float = 0.0, hi: float = 1.0, iters: int = 200) -> float:
    """The root of f on [lo, hi] by bisection, for f(lo) > 0 > f(hi) (decreasing)."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval at `level` of a binomial proportion, k successes of n: lo
    solves P(X >= k | lo) = (1 - level) / 2 (lo = 0 for k = 0), hi solves P(X <= k | hi) =
    (1 - level) / 2 (hi = 1 for k = n). Its coverage is at least `level` for every true p. E.g.
    0 of 5: [0, 0.522]; 3 of 5: [0.147, 0.947]."""
    k, n = _count(k, n)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: got {level!r}; expected a probability in (0, 1)")
    a = (1.0 - level) / 2
    lo = 0.0 if k == 0 else _bisect(lambda p: a - (1.0 - _binom_cdf(k - 1, n, p)))
    hi = 1.0 if k == n else _bisect(lambda p: _binom_cdf(k, n, p) - a)
    return lo, hi


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided p of Fisher's exact test that k1 of n1 and k2 of n2 come from the same proportion:
    conditional on the margins, the number of successes in the first group is hypergeometric; p
    is the total probability of the tables no more likely than the observed one (relative
    tolerance 1e-7, as R's fisher.test). E.g. 3 of 5 against 0 of 5: p = 42 / 252 = 0.167."""
    (k1, n1), (k2, n2) = _count(k1, n1), _count(k2, n2)
    total, succ = n1 + n2, k1 + k2
    denom = math.comb(total, n1)
    lo, hi = max(0, succ - n2), min(succ, n1)
    prob = {x: math.comb(succ, x) * math.comb(total - succ, n1 - x) / denom for x in range(lo, hi + 1)}
    p_obs = prob[k1]
    return min(1.0, sum(q for q in prob.values() if q <= p_obs * (1.0 + 1e-7)))


COLLAPSE_DEFINITION = ("a seed has collapsed when its last deterministic evaluation leaves a larger steady RMSE "
                       "than its first (the evaluation before training: FL with d_hat ~ 0)")
"""The definition of `collapsed`, in words for the report."""


def collapse_counts(flags: dict[str, list[bool]], level: float = 0.95) -> dict:
    """Per variant (name -> one `collapsed` flag per seed): seeds, collapsed, the fraction and its
    exact interval [lo, hi] (clopper_pearson); with exactly two variants also `fisher_p`, the
    two-sided Fisher exact p of their counts (None otherwise)."""
    out = {"definition": COLLAPSE_DEFINITION, "level": level, "variants": {}}
    for name, fl in flags.items():
        n, k = len(fl), int(sum(bool(x) for x in fl))
        out["variants"][name] = {"seeds": n, "collapsed": k, "fraction": k / n if n else None,
                                 "ci": list(clopper_pearson(k, n, level)) if n else None}
    vs = list(out["variants"].values())
    out["fisher_p"] = (fisher_exact(vs[0]["collapsed"], vs[0]["seeds"], vs[1]["collapsed"], vs[1]["seeds"])
                       if len(vs) == 2 and all(v["seeds"] for v in vs) else None)
    return out


def onset(eval_rmse: np.ndarray, eval_episode: np.ndarray) -> int | None:
    """Episode of the first evaluation after the best one whose steady RMSE exceeds the first
    evaluation's (FL's level); None when there is none."""
    best = int(np.nanargmin(eval_rmse))
    later = np.nonzero(eval_rmse[best:] > eval_rmse[0])[0]
    return int(eval_episode[best + later[0]]) if later.size else None


def final_episode_stats(cfg: run.TrainConfig, params: dict, key: jax.Array, episode: int) -> dict:
    """Advantage spread, saturation and raw output of one training episode of the final policy."""
    traj = train.collect(cfg, params["actor"], key, jnp.asarray(episode))
    mu, _ = networks.actor_apply(cfg.net, params["actor"], traj.obs)
    tau = rollout.control_times(cfg.spec) / cfg.spec.duration  # as train.loss_fn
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("train_dir", type=pathlib.Path)
    p.add_argument("--algo", default="baseline")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--json", action="store_true", help="print the dicts as JSON")
    args = p.parse_args(argv)
    cli.setup_jax(devices=1)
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
