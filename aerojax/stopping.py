"""Wasserstein early stopping (paper section 4), as a pure per-episode update usable inside jit.

The paper: "early stopping was implemented based on the Wasserstein distance between return
distributions over sliding windows of 400 episodes, with a patience of 400 episodes and a minimum
improvement threshold delta_mean = 500". aerojax reads this as follows (window W, patience P,
threshold delta; n = number of episodes done so far, R_i the return of episode i):

1. The current window is the empirical distribution of the last W returns, C_n = {R_{n-W..n-1}}.
2. When n = W, C_W becomes the reference ("best") window B and n_best = W.
3. For every later episode (n > W) the current window improves on B when
       mean(C_n) > mean(B)   and   W1(C_n, B) >= threshold,
   where W1 is the 1-Wasserstein distance of the two empirical distributions (for equal sizes
   mean |sort(C_n) - sort(B)|). Then B <- C_n and n_best <- n. The threshold is, by `delta_mode`:
   "absolute" delta (units of return, the paper's reading); "relative" delta |mean(B)| (a fraction
   of the best window's level); "spread" delta std(B) (in units of the best window's spread).
   The last two are scale-free: they port to another reward or return definition unchanged.
4. Otherwise, when n - n_best >= P, the run stops at episode n.

So a run stops once its return distribution has not moved upwards by at least delta (in W1) for
P consecutive episodes; the earliest possible stop is at n = W + P. Improvement is one-sided: a
window that moves by delta *downwards* is not an improvement. W1 >= |difference of means|, so
delta bounds from below how far the whole distribution, not only its mean, must have moved.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from aerojax.fields import NONNEG, POSITIVE_INT, one_of, param, validated

MODES = ("absolute", "relative", "spread")
"""The units of delta (StopRule.delta_mode) in the order of their codes, the integer a compiled
program takes for the mode (run.numbers)."""


@validated
@dataclasses.dataclass(frozen=True)
class StopRule:
    """Window W (episodes), patience P (episodes), threshold delta (in the unit of delta_mode).
    The defaults are aerojax's (REPORT.md, "The stopping rule"); `PAPER` is the paper's reading."""

    window: int = param(2000, "early-stopping window W, episodes (default 2000; paper: 400)", POSITIVE_INT)
    patience: int = param(2000, "early-stopping patience P, episodes (default 2000; paper: 400)", POSITIVE_INT)
    delta: float = param(0.01, "minimum Wasserstein improvement delta, in the unit of --delta-mode "
                               "(default 0.01; paper: 500 units of return)", NONNEG)
    delta_mode: str = param("relative", "what delta is measured in: absolute (units of return), relative (a "
                                        "fraction of |mean| of the best window) or spread (its std) (default "
                                        "relative; paper: absolute)", one_of(*MODES))

    def can_fire(self, episodes: int) -> bool:
        """Whether the rule can stop a run within a budget of `episodes` (earliest stop: W + P)."""
        return self.window + self.patience <= episodes


@struct.dataclass
class StopState:
    """ring: last W returns (slot i % W holds episode i); window: the same returns sorted (+inf in
    the slots not yet filled), kept sorted by one removal and one insertion per episode (O(W)
    vector work instead of a sort); best: sorted reference window; n: episodes seen; n_best: n at
    the last improvement; stopped; stop_episode (-1 while running)."""

    ring: jax.Array
    window: jax.Array
    best: jax.Array
    n: jax.Array
    n_best: jax.Array
    stopped: jax.Array
    stop_episode: jax.Array


PAPER = StopRule(window=400, patience=400, delta=500.0, delta_mode="absolute")
"""The paper's rule read literally: window 400, patience 400, delta_mean = 500 units of return."""


def init(rule: StopRule) -> StopState:
    """Empty state for one run."""
    z = jnp.zeros((rule.window,), jnp.float32)
    i = jnp.zeros((), jnp.int32)
    return StopState(ring=z, window=jnp.full((rule.window,), jnp.inf, jnp.float32), best=z, n=i, n_best=i,
                     stopped=jnp.zeros((), bool), stop_episode=i - 1)


def _replace_sorted(s: jax.Array, old: jax.Array, new: jax.Array) -> jax.Array:
    """The sorted array s with one element equal to `old` removed and `new` inserted, sorted."""
    k = jnp.arange(s.shape[0])
    inf = jnp.full((1,), jnp.inf, s.dtype)
    gone = jnp.argmax(s == old)
    s = jnp.where(k < gone, s, jnp.concatenate([s[1:], inf]))
    pos = jnp.sum(s < new)
    return jnp.where(k < pos, s, jnp.where(k == pos, new, jnp.concatenate([inf, s[:-1]])))


def wasserstein1(sorted_a: jax.Array, sorted_b: jax.Array) -> jax.Array:
    """1-Wasserstein distance of two equal-size empirical distributions given sorted samples."""
    return jnp.mean(jnp.abs(sorted_a - sorted_b))


def threshold(rule: StopRule, best: jax.Array, delta=None, mode=None) -> jax.Array:
    """The W1 distance an improvement must reach, given the best window's returns (see the module);
    `delta` (a run's traced value) in place of rule.delta when given, and `mode` (MODES' code: an
    int, or traced) in place of rule.delta_mode: traced, every unit is computed and the mode's is
    selected, the same float32 operations as the constant mode's."""
    delta = rule.delta if delta is None else delta
    if mode is not None and not isinstance(mode, int):
        absolute = jnp.asarray(delta, jnp.float32)
        relative, spread = delta * jnp.abs(jnp.mean(best)), delta * jnp.std(best)
        return jnp.where(mode == MODES.index("relative"), relative,
                         jnp.where(mode == MODES.index("spread"), spread, absolute))
    unit = rule.delta_mode if mode is None else MODES[mode]
    if unit == "relative":
        return delta * jnp.abs(jnp.mean(best))
    if unit == "spread":
        return delta * jnp.std(best)
    return jnp.asarray(delta, jnp.float32)


def update(rule: StopRule, s: StopState, ret: jax.Array, delta=None, patience=None, mode=None) -> StopState:
    """Account for the return of one more episode; sets `stopped` when the rule fires. `delta`:
    the threshold in place of rule.delta (a run's traced value); `patience` and `mode` (the code of
    delta's unit, MODES) in place of rule.patience and rule.delta_mode (a program's data,
    run.RUNTIME: the window sizes the state, the patience and the mode not)."""
    patience = rule.patience if patience is None else patience
    slot = s.n % rule.window
    x = ret.astype(jnp.float32)
    leaving = jnp.where(s.n >= rule.window, s.ring[slot], jnp.inf)
    ring = s.ring.at[slot].set(x)
    cur = _replace_sorted(s.window, leaving, x)  # = sort(ring) once the ring is full
    n = s.n + 1
    first = n == rule.window
    improved = (n > rule.window) & (jnp.mean(cur) > jnp.mean(s.best)) & (wasserstein1(cur, s.best) >= threshold(rule, s.best, delta, mode))
    take = first | improved
    best = jnp.where(take, cur, s.best)
    n_best = jnp.where(take, n, s.n_best)
    fire = (n > rule.window) & ~take & (n - n_best >= patience) & ~s.stopped
    return StopState(ring=ring, window=cur, best=best, n=n, n_best=n_best, stopped=s.stopped | fire,
                     stop_episode=jnp.where(fire, n, s.stop_episode))


def stop_episode(returns, rule: StopRule) -> int | None:
    """Where the rule fires on a given return sequence (episodes done), or None.

    Because a run is identical up to its stop, applying this to the returns of a run trained
    without early stopping gives the episode at which the same run would have stopped."""
    s = _scan_rule(rule, jnp.asarray(np.asarray(returns), jnp.float32))
    return int(s.stop_episode) if bool(s.stopped) else None


def stop_episodes(returns, rule: StopRule) -> list[int | None]:
    """`stop_episode` of every row of returns (runs, episodes), in one vmapped program."""
    s = _scan_rules(rule, jnp.asarray(np.asarray(returns), jnp.float32))
    return [int(e) if f else None for e, f in zip(np.asarray(s.stop_episode), np.asarray(s.stopped))]


def _scan(rule: StopRule, returns: jax.Array) -> StopState:
    return jax.lax.scan(lambda s, r: (update(rule, s, r), None), init(rule), returns)[0]


_scan_rule = jax.jit(_scan, static_argnums=0)
_scan_rules = jax.jit(jax.vmap(_scan, in_axes=(None, 0)), static_argnums=0)
