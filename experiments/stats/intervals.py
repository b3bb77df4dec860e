"""Intervals over seeds (or runs): the 95 % percentile bootstrap interval of a mean
(aerojax.metrics.bootstrap_ci: 10,000 resamples, seed 0) and the paired interval of the mean
difference of two settings on the same seeds (aerojax.metrics.paired_diff_ci), never two
overlapping unpaired intervals; median and range for bounded or bimodal quantities."""

from __future__ import annotations

import numpy as np

from aerojax import metrics


def mean_ci(values) -> list[float]:
    """[mean, lo, hi]: the mean of `values` (seeds, runs, plants: whatever the caller passes) and
    its 95 % percentile bootstrap interval (NaNs dropped); it never leaves the values' range."""
    return list(metrics.bootstrap_ci(np.asarray(values, np.float64)))


def boot(values) -> tuple[float, float, float]:
    """(mean, lo, hi) as mean_ci, with None entries (a value the results lack) dropped like NaNs."""
    return metrics.bootstrap_ci(np.array([np.nan if v is None else v for v in values], np.float64))


def median_range(values) -> list[float]:
    """[median, min, max] of `values` (over seeds)."""
    v = np.asarray(values, np.float64)
    return [float(np.median(v)), float(np.min(v)), float(np.max(v))]


def finite_median_range(values) -> list[float]:
    """[median, min, max] of the finite entries of `values` (over what the caller says); NaNs
    when none is finite."""
    x = np.asarray(values, np.float64)
    x = x[np.isfinite(x)]
    return [float(np.median(x)), float(x.min()), float(x.max())] if x.size else [float("nan")] * 3


def paired(a_row: dict, b_row: dict, key: str) -> tuple[list, list]:
    """The per-seed values `key` of two settings, paired by seed: by their `seeds` lists when both
    rows have them, else in stored order (the analysis writes the seeds of a setting in order).
    ValueError when rows without `seeds` hold different numbers of values."""
    a, b = a_row[key], b_row[key]
    if "seeds" in a_row and "seeds" in b_row:
        bs = dict(zip(b_row["seeds"], b))
        common = [s for s in a_row["seeds"] if s in bs]
        return [dict(zip(a_row["seeds"], a))[s] for s in common], [bs[s] for s in common]
    if len(a) != len(b):
        raise ValueError(f"{key}: {len(a)} and {len(b)} seeds; expected the same seeds in both settings")
    return list(a), list(b)


def paired_order(a, b, level: float = 0.95) -> tuple[str, tuple[float, float, float]]:
    """Compare a and b over paired seeds (a[i], b[i] from the same seed): ('higher' | 'lower' |
    'not distinguishable', (mean of a - b, lo, hi)) where [lo, hi] is the paired 95 % percentile
    bootstrap interval of the mean difference (metrics.paired_diff_ci): 'higher' when it lies
    above 0, 'lower' when below, otherwise not distinguishable."""
    d, lo, hi = metrics.paired_diff_ci(np.asarray(a, np.float64), np.asarray(b, np.float64), level)
    word = "higher" if lo > 0 else ("lower" if hi < 0 else "not distinguishable")
    return word, (d, lo, hi)


def paired_diff(a, b) -> list[float]:
    """[mean of a - b, lo, hi] over pairs (a[i], b[i] on the same seed or plant): the paired 95 %
    percentile bootstrap interval (metrics.paired_diff_ci)."""
    return [float(x) for x in metrics.paired_diff_ci(np.asarray(a, np.float64), np.asarray(b, np.float64))]


def ratio_ci(rmse, paper_rmse) -> list[float]:
    """[geometric mean ratio, lo, hi] of rmse / paper_rmse over paired seeds (the same order): the
    exponentiated paired 95 % percentile bootstrap interval of the mean log ratio."""
    m, lo, hi = metrics.paired_diff_ci(np.log(np.asarray(rmse, np.float64)), np.log(np.asarray(paper_rmse, np.float64)))
    return [float(np.exp(m)), float(np.exp(lo)), float(np.exp(hi))]
