"""Learning-curve statistics on numpy arrays (no JAX): smoothing, convergence, censoring.

Conventions: `returns` is one run's per-episode returns, NaN after the run stopped. Episodes count
from 1. The smoothed curve exists only where a full window of trained episodes lies behind it:
episode `width` is its first value, so a statistic can never fire on a partial window.

Convergence criterion (used for the paper's claims 1-3, stated in REPORT.md): a run has converged
at the first episode at which its `width`-episode trailing mean has covered `fraction` (90 %) of
the way from its first full-window value to its final level (the mean of the smoothed curve over
its last `final` trained episodes). A run whose final level is not above its start never
converges. For comparisons across seeds, a run that did not converge within its budget is not
dropped: it is *censored* at the budget (`convergence_times`), and settings are compared by the
restricted mean time to convergence, mean(min(T, budget)) with censored runs counted at the budget
(a lower bound of their true time, so the comparison can only flatter the slower setting).

That criterion measures progress relative to a run's own final level, so it cannot tell a plateau
from a run that merely stopped moving because its learning rate decayed to zero: with the lr
decaying linearly from kappa to 0 over the budget B, a run that improves in proportion to the
cumulative lr, e - e^2 / (2B), never plateaus yet "converges" at ~0.68 B. The plateau criterion
(`plateau_episode`, on the periodic evaluations) does not have that defect: a run has converged at
the first evaluation from which every later evaluation stays within an absolute `band` (the
metric's units) of the run's final level, *and* at which the learning rate is still above
`min_lr_fraction` (25 %) of its initial value (linear decay: lr_fraction(e) = 1 - e / B,
`linear_lr_fraction`). A curve that only settles once the lr has (nearly) vanished has not
converged (None), nor has one whose final level is worse than its first evaluation by more than
the band (a collapse).
"""

from __future__ import annotations

import numpy as np


def smooth(x: np.ndarray, width: int = 100) -> np.ndarray:
    """Trailing moving average over `width` episodes; NaN until `width` trained episodes lie in
    the window (the first `width - 1` episodes) and wherever the window reaches past a stop."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    n = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - width, 0)
    cnt = n[idx] - n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[idx] - c[lo]) / cnt
    out[(cnt < width) | ~ok] = np.nan
    return out


def convergence_episode(returns: np.ndarray, fraction: float = 0.9, width: int = 100,
                        final: int = 500) -> int | None:
    """The convergence episode of the module's criterion, or None when the run did not improve
    or never reached the level."""
    r = np.asarray(returns, dtype=np.float64)
    r = r[np.isfinite(r)]
    if r.size < width + final:
        return None
    s = smooth(r, width)
    start, end = s[width - 1], np.mean(s[-final:])
    if end <= start:
        return None
    hit = np.nonzero(s >= start + fraction * (end - start))[0]
    return int(hit[0]) + 1 if hit.size else None


def convergence_times(runs_returns, budget: int, **kw) -> tuple[np.ndarray, np.ndarray]:
    """(T, converged) for each run (rows of `runs_returns`): T is the convergence episode, or the
    budget for a run that did not converge (censored, converged False)."""
    eps = [convergence_episode(r, **kw) for r in runs_returns]
    t = np.array([budget if e is None else min(e, budget) for e in eps], np.float64)
    return t, np.array([e is not None for e in eps])


def restricted_mean_time(times: np.ndarray, budget: int) -> float:
    """mean(min(T, budget)): the restricted mean time to convergence over runs (censored runs
    count at the budget)."""
    return float(np.mean(np.minimum(np.asarray(times, np.float64), budget)))


def still_improving(returns: np.ndarray, at: int, width: int = 1000, tol: float = 0.05) -> bool | None:
    """Whether a run is still improving after episode `at`: the mean return of its last `width`
    trained episodes exceeds that of episodes (at - width, at] by more than tol x |the latter|
    (a run that has converged by `at` improves by less). None if it did not train that long."""
    r = np.asarray(returns, dtype=np.float64)
    r = r[np.isfinite(r)]
    if r.size < at + width or at < width:
        return None
    before, last = r[at - width:at].mean(), r[-width:].mean()
    return bool(last - before > tol * abs(before))


def linear_lr_fraction(episodes, budget: int) -> np.ndarray:
    """The learning rate at each episode as a fraction of its initial value under the linear
    decay to 0 over `budget` episodes: 1 - episode / budget, clipped to [0, 1]."""
    if budget <= 0:
        raise ValueError(f"budget: got {budget!r}; expected a positive number of episodes")
    return np.clip(1.0 - np.asarray(episodes, dtype=np.float64) / budget, 0.0, 1.0)


def plateau_episode(values, episodes, lr_fraction, band: float, min_lr_fraction: float = 0.25,
                    higher_is_better: bool = True, final: int = 1) -> int | None:
    """The episode at which an evaluation curve has converged by the module's plateau criterion,
    or None. `values` (the metric's units, e.g. eval return or steady RMSE in rad) at `episodes`
    (episodes trained before each evaluation); `lr_fraction`: the lr at each of them over its
    initial value (linear_lr_fraction for the linear decay); `band`: the absolute tolerance around
    the final level, the mean of the last `final` evaluations. NaN evaluations are ignored.
    None when no evaluation starts a plateau, when the plateau starts with the lr at or below
    min_lr_fraction (it stopped moving because the lr vanished), or when the final level is worse
    than the first evaluation by more than `band` (higher_is_better tells which way is worse)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    e = np.asarray(episodes).ravel()
    f = np.asarray(lr_fraction, dtype=np.float64).ravel()
    if e.size != v.size or f.size != v.size:
        raise ValueError(f"episodes, lr_fraction: got {e.size}, {f.size} entries; expected one per value ({v.size})")
    if not band >= 0:
        raise ValueError(f"band: got {band!r}; expected an absolute tolerance >= 0")
    if not 0.0 <= min_lr_fraction <= 1.0:
        raise ValueError(f"min_lr_fraction: got {min_lr_fraction!r}; expected a fraction in [0, 1]")
    if final < 1:
        raise ValueError(f"final: got {final!r}; expected a positive number of evaluations")
    ok = ~np.isnan(v)
    v, e, f = v[ok], e[ok], f[ok]
    if v.size < final:
        return None
    level = float(np.mean(v[-final:]))
    worse = v[0] - level if higher_is_better else level - v[0]
    if worse > band:
        return None
    inside = np.abs(v - level) <= band
    stays = np.logical_and.accumulate(inside[::-1])[::-1]  # inside at this evaluation and every later one
    start = np.nonzero(stays)[0]
    if not start.size or not f[start[0]] > min_lr_fraction:
        return None
    return int(e[start[0]])
