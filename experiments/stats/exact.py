"""Exact tests for small counts (5, 20 or 40 seeds per setting), from scipy.stats: the
Clopper-Pearson interval of a binomial proportion (binomtest(...).proportion_ci(method="exact"));
the two-sided Fisher exact test of two counts on different seeds (fisher_exact); for two arms on
the same seeds, the exact McNemar test of paired 0/1 outcomes (collapsed or not) and the exact sign
test of paired differences (both binomtest at 1/2 on the discordant or nonzero pairs); and, in
numpy, the exact paired permutation test (every sign flip; permutation_paired says why not
scipy's). With n pairs none of the paired tests can give a two-sided p below 2 / 2^n
(smallest_sign_p): 0.0625 for 5 seeds, so with 5 seeds the report says "all 5 seeds agree in sign"
and never "significant". What scipy has no counterpart of stays here too: the input checks, the p
of no pair (1), the counts a stored median [min, max] of a 0/1 value allows and the interval of a
range of counts."""

from __future__ import annotations

import numpy as np
from scipy import stats


def _count(k, n) -> tuple[int, int]:
    """(k, n) as ints; ValueError unless they are integers with 0 <= k <= n and n >= 1."""
    try:
        ok = int(k) == k and int(n) == n and 0 <= k <= n and n >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"k, n: got {k!r}, {n!r}; expected integers 0 <= k <= n, n >= 1")
    return int(k), int(n)


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval at `level` of a binomial proportion, k successes of n
    (scipy.stats.binomtest(k, n).proportion_ci(level, method="exact")): lo solves
    P(X >= k | lo) = (1 - level) / 2 (lo = 0 for k = 0), hi solves P(X <= k | hi) =
    (1 - level) / 2 (hi = 1 for k = n), each to about 1e-12 (scipy's root finder). Its coverage is
    at least `level` for every true p. E.g. 0 of 5: [0, 0.522]; 3 of 5: [0.147, 0.947]."""
    k, n = _count(k, n)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: got {level!r}; expected a probability in (0, 1)")
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    return float(ci.low), float(ci.high)


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided p of Fisher's exact test that k1 of n1 and k2 of n2 come from the same proportion
    (scipy.stats.fisher_exact of the 2 x 2 table): conditional on the margins, the number of
    successes in the first group is hypergeometric; p is the total probability of the tables no
    more likely than the observed one (relative tolerance 1e-7, as R's fisher.test). E.g. 3 of 5
    against 0 of 5: p = 42 / 252 = 0.167."""
    (k1, n1), (k2, n2) = _count(k1, n1), _count(k2, n2)
    return float(stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="two-sided").pvalue)


def fisher_flags(flags_a, flags_b) -> float:
    """Two-sided Fisher exact p of two lists of flags (one per seed: collapsed or not)."""
    return fisher_exact(int(sum(map(bool, flags_a))), len(flags_a), int(sum(map(bool, flags_b))), len(flags_b))


def _two_sided_half(k: int, n: int) -> float:
    """Two-sided exact p of k successes in n trials against p = 1/2 (scipy.stats.binomtest): the
    sum of the outcomes no more likely than k, i.e. twice the smaller tail (the binomial at 1/2 is
    symmetric), at most 1; 1 for n = 0 (no trial: nothing against the null; binomtest needs n >= 1)."""
    return 1.0 if n == 0 else float(stats.binomtest(k, n, 0.5).pvalue)


def sign_test(diffs) -> dict:
    """Exact two-sided sign test that paired differences (a[i] - b[i], one per seed) are as likely
    positive as negative: zeros are dropped, and the positives are binomial(nonzero, 1/2)
    (scipy.stats.binomtest); {positive, negative, zero, p}. With n nonzero pairs its smallest p is
    2 / 2^n (all n of one sign): 0.0625 for 5 pairs, so 5 seeds can never reach p < 0.05, whatever
    the differences."""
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
    is Binomial(b + c, 1/2) under no difference (the concordant pairs carry no information), so p
    is scipy.stats.binomtest(b, b + c, 1/2)'s (1 when b + c = 0). E.g. b = 4, c = 0: p = 2 / 16 =
    0.125."""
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
    fraction of the 2^n sign assignments whose |sum| is at least the observed |sum| (tolerance
    1e-9 sum |d|, at least 1e-9). Pairs with a zero difference are kept (they flip to themselves).
    ValueError for more than max_pairs pairs (2^n assignments).

    Kept rather than scipy.stats.permutation_test (permutation_type="samples", n_resamples=inf),
    which gives the same p except at ties within rounding: its tie tolerance is relative to the
    observed statistic, so differences whose mean is 0 up to rounding (decimals that cancel, e.g.
    0.1 + 0.2 - 0.3) get p < 1 there instead of 1; it also refuses a single pair (p = 1 here)."""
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
