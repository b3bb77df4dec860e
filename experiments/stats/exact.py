"""Exact tests for small counts (5 or 20 seeds per setting), in pure Python (math.comb): the
Clopper-Pearson interval of a binomial proportion and the two-sided Fisher exact test of two
counts."""

from __future__ import annotations

import math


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


def fisher_flags(flags_a, flags_b) -> float:
    """Two-sided Fisher exact p of two lists of flags (one per seed: collapsed or not)."""
    return fisher_exact(int(sum(map(bool, flags_a))), len(flags_a), int(sum(map(bool, flags_b))), len(flags_b))
