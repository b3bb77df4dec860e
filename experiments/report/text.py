"""What every section of REPORT.md writes alike: the names of the algorithms and protocols, the
learning rates, and how a number, an interval, a range of episodes or a count is written."""

from __future__ import annotations

import numpy as np

from experiments.stats.exact import clopper_pearson
from experiments.stats.verdicts import HAIR, constant

LRS = (1e-3, 1e-4, 1e-5)
NAMES = {"baseline": "REINFORCE-with-baseline", "reinforce": "REINFORCE"}
SHORT = {"baseline": "baseline", "reinforce": "REINFORCE"}
TITLES = {"paper": "paper protocol (--preset paper)", "full": "full horizon (20,000 episodes, no stopping)"}
RERUN = "rerun the analysis: `make reproduce`"


def setting_row(doc, training, algo, lr):
    """The row of (algo, lr) in doc["trainings"][training]["settings"]."""
    return next(r for r in doc["trainings"][training]["settings"] if r["algo"] == algo and r["lr"] == lr)


def mean_of(xs):
    """The mean of the entries that are not None (None when there are none)."""
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def eps(xs, budget=None):
    """Episodes per seed, 'never' for None."""
    return ", ".join("never" if x is None else f"{x}" for x in xs)


def stop_range(xs, budget):
    """'lo-hi' of stop episodes (None: the budget), with how many never stopped."""
    v = [budget if x is None else x for x in xs]
    never = sum(x is None for x in xs)
    txt = f"{min(v)}-{max(v)}" if min(v) != max(v) else f"{v[0]}"
    return txt + (f" ({never} never)" if never else "")


def counts_ci(flags) -> str:
    """'k/n [lo, hi]': collapsed seeds of n with the exact 95 % Clopper-Pearson interval of the fraction."""
    k, n = int(sum(bool(x) for x in flags)), len(flags)
    lo, hi = clopper_pearson(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def ci3(c, fmt="{:.1f}"):
    """'est [lo, hi]' of an (est, lo, hi) triple."""
    return f"{fmt.format(c[0])} [{fmt.format(c[1])}, {fmt.format(c[2])}]"


def med_range(xs, fmt="{:.2f}"):
    """'median (min to max)' of the entries that are not None."""
    v = sorted(x for x in xs if x is not None)
    med = float(np.median(v))
    return f"{fmt.format(med)} ({fmt.format(v[0])} to {fmt.format(v[-1])})"


def bound_note(d, lo, hi) -> str:
    """' (by a hair: ...)' when the interval's bound nearest 0 lies within HAIR of its width from 0."""
    width = hi - lo
    if width <= 0:
        return ""
    b = lo if abs(lo) < abs(hi) else hi
    if abs(b) <= HAIR * width:
        return f" (by a hair: its bound {b:+.3g} is within {HAIR:.0%} of the interval's width from 0)"
    return ""


def shown(est, lo, hi, fmt="{:.4f}", flag=None) -> str:
    """'est [lo, hi]'; 'est (constant)' for a value that does not vary; 'est (+-< half a digit)' for
    an interval narrower than the last digit shown (so '[x, x]' never looks like an interval)."""
    if constant(est, lo, hi, flag):
        return f"{fmt.format(est)} (constant)"
    if fmt.format(lo) == fmt.format(hi):
        half = 0.5 * 10 ** -int(fmt.split(".")[1].rstrip("f}"))
        return f"{fmt.format(est)} (interval within +-{half:g})"
    return f"{fmt.format(est)} [{fmt.format(lo)}, {fmt.format(hi)}]"
