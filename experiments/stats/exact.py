"""Exact tests for small counts (5, 20 or 40 seeds per setting), in pure Python (math.comb): the
Clopper-Pearson interval of a binomial proportion; the two-sided Fisher exact test of two counts
on different seeds; for two arms on the same seeds, the exact McNemar test of paired 0/1 outcomes
(collapsed or not), the exact sign test and the exact paired permutation test of paired
differences. With n pairs none of the paired tests can give a two-sided p below 2 / 2^n
(smallest_sign_p): 0.0625 for 5 seeds, so with 5 seeds the report says "all 5 seeds agree in sign"
and never "significant"."""

from __future__ import annotations

import math

import numpy as np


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


def _two_sided_half(k: int, n: int) -> float:
    """Two-sided exact p of k successes in n trials against p = 1/2: twice the smaller tail,
    at most 1 (the binomial at 1/2 is symmetric, so this is also the sum of the outcomes no more
    likely than k); 1 for n = 0."""
    if n == 0:
        return 1.0
    m = min(k, n - k)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(m + 1)) / 2.0 ** n)


def sign_test(diffs) -> dict:
    """Exact two-sided sign test that paired differences (a[i] - b[i], one per seed) are as likely
    positive as negative: zeros are dropped; {positive, negative, zero, p}. With n nonzero pairs
    its smallest p is 2 / 2^n (all n of one sign): 0.0625 for 5 pairs, so 5 seeds can never reach
    p < 0.05, whatever the differences."""
    d = [float(x) for x in diffs]
    pos, neg = sum(x > 0 for x in d), sum(x < 0 for x in d)
    return {"positive": pos, "negative": neg, "zero": len(d) - pos - neg, "p": _two_sided_half(pos, pos + neg)}


def smallest_sign_p(n: int) -> float:
    """The smallest two-sided p the exact sign test (or the exact McNemar test, or the exact
    paired permutation test) can give with n pairs: 2 / 2^n (1 for n = 0)."""
    return min(1.0, 2.0 / 2.0 ** n) if n > 0 else 1.0


def mcnemar(b: int, c: int) -> float:
    """Two-sided exact McNemar p for paired 0/1 outcomes (the same seeds in both arms): b pairs
    with the outcome in the first arm only, c in the second only; conditional on b + c the count b
    is Binomial(b + c, 1/2) under no difference (the concordant pairs carry no information).
    E.g. b = 4, c = 0: p = 2 / 16 = 0.125."""
    for name, x in (("b", b), ("c", c)):
        if isinstance(x, bool) or int(x) != x or x < 0:
            raise ValueError(f"{name}: got {x!r}; expected a count of discordant pairs (an integer >= 0)")
    return _two_sided_half(int(b), int(b) + int(c))


def mcnemar_flags(flags_a, flags_b) -> dict:
    """The exact McNemar test of two lists of flags paired by position (flags_a[i], flags_b[i] of
    the same seed): {pairs, both, a_only, b_only, neither, p}. ValueError unless they are as long."""
    a, b = [bool(x) for x in flags_a], [bool(x) for x in flags_b]
    if len(a) != len(b):
        raise ValueError(f"flags_b: got {len(b)} flags; expected one per seed of flags_a ({len(a)}), paired")
    a_only = sum(x and not y for x, y in zip(a, b))
    b_only = sum(y and not x for x, y in zip(a, b))
    both = sum(x and y for x, y in zip(a, b))
    return {"pairs": len(a), "both": both, "a_only": a_only, "b_only": b_only,
            "neither": len(a) - both - a_only - b_only, "p": mcnemar(a_only, b_only)}


def permutation_paired(diffs, max_pairs: int = 16) -> float:
    """Exact two-sided paired permutation (sign-flip) test of the mean of paired differences: the
    fraction of the 2^n sign assignments whose |sum| is at least the observed |sum| (relative
    tolerance 1e-9). Pairs with a zero difference are kept (they flip to themselves). ValueError
    for more than max_pairs pairs (2^n assignments)."""
    d = [float(x) for x in diffs]
    n = len(d)
    if n > max_pairs:
        raise ValueError(f"diffs: got {n} pairs; expected at most {max_pairs} (the test enumerates 2^n sign flips)")
    if n == 0:
        return 1.0
    x = np.asarray(d, np.float64)
    signs = 1.0 - 2.0 * ((np.arange(2 ** n)[:, None] >> np.arange(n)) & 1)  # every sign assignment
    sums = np.abs(signs @ x)
    tol = 1e-9 * max(1.0, float(np.abs(x).sum()))
    return float(np.mean(sums >= abs(float(x.sum())) - tol))


def counts_consistent(median: float, lo: float, hi: float, n: int) -> tuple[int, int] | None:
    """The counts k of ones among n 0/1 values (e.g. runs that settled) whose median (numpy's: the
    mean of the two middle values for even n), minimum and maximum are the given ones: (smallest k,
    largest k), or None when no k gives them. A stored median [min, max] of a 0/1 value fixes the
    count only when min = max (k = 0 or k = n); otherwise it only bounds it."""
    _count(0, n)
    ks = []
    for k in range(n + 1):
        v = np.concatenate([np.zeros(n - k), np.ones(k)])
        if (float(np.median(v)), float(v.min()), float(v.max())) == (float(median), float(lo), float(hi)):
            ks.append(k)
    return (ks[0], ks[-1]) if ks else None


def clopper_pearson_counts(k_lo: int, k_hi: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """An interval for a proportion whose count is only known to lie in [k_lo, k_hi] of n: from the
    Clopper-Pearson lower end at k_lo to the upper end at k_hi. It contains the exact interval of
    every count in the range (both ends rise with k), so its coverage is at least `level`."""
    return clopper_pearson(k_lo, n, level)[0], clopper_pearson(k_hi, n, level)[1]
