"""How a claim's verdict is decided from per-part outcomes, and the tests its wording uses: a
deciding value near its threshold (by a hair), a summary that does not vary (constant)."""

from __future__ import annotations

HAIR = 0.05
"""A verdict hinges on a threshold 'by a hair' when the deciding value lies within 5 % of it."""


def verdict(oks) -> str:
    """reproduced / partly / not reproduced from per-part outcomes; an outcome None (not judged:
    the results.json lacks what it needs) makes it 'not judged yet' unless the known parts already
    decide 'partly'."""
    oks = list(oks)
    if oks and all(o is True for o in oks):
        return "reproduced"
    if oks and all(o is False for o in oks):
        return "not reproduced"
    if None in oks and not (True in oks and False in oks):
        return "not judged yet" + (" (at most partly)" if False in oks else "")
    return "partly"


def near(value: float, threshold: float, rel: float = HAIR) -> bool:
    """Whether `value` lies within rel x |threshold| of `threshold` (a verdict hinging on it by a hair)."""
    return abs(value - threshold) <= rel * abs(threshold)


def constant(est: float, lo: float, hi: float, flag: bool | None = None) -> bool:
    """A summary that does not vary: flagged so by metrics.summarise (`constant`), or an interval
    of zero width up to float32 rounding (hi - lo <= 1e-6 |est|)."""
    return bool(flag) or (hi - lo) <= 1e-6 * abs(est)
