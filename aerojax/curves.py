"""Learning-curve statistics on numpy arrays (no JAX): smoothing and a convergence episode."""

from __future__ import annotations

import numpy as np


def smooth(x: np.ndarray, width: int = 100) -> np.ndarray:
    """Trailing moving average over `width` episodes, NaN-aware (NaN where the run had stopped)."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    n = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - width, 0)
    cnt = n[idx] - n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[idx] - c[lo]) / cnt
    out[~ok] = np.nan
    return out


def convergence_episode(returns: np.ndarray, fraction: float = 0.9, width: int = 100,
                        final: int = 500) -> int | None:
    """First episode at which the smoothed return has covered `fraction` of the way from its
    start (mean of the first `width` returns) to its final level (mean of the smoothed curve over
    the last `final` trained episodes). None when the run did not improve."""
    r = np.asarray(returns, dtype=np.float64)
    r = r[np.isfinite(r)]
    if r.size < 2 * width:
        return None
    s = smooth(r, width)
    start, end = r[:width].mean(), s[-final:].mean()
    if end <= start:
        return None
    hit = np.nonzero(s >= start + fraction * (end - start))[0]
    return int(hit[0]) + 1 if hit.size else None
