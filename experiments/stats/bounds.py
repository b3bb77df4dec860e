"""The bounds of the quantities the results files hold, and the check that no stored number (a
value, a median, a range or an interval's end) leaves them: an RMSE, a time, a voltage, a count of
episodes is >= 0, a fraction lies in [0, 1], a return (a sum of rewards -|eta| ln(1 + t) <= 0) is
<= 0, a cut (1 - RMSE / FL's) is <= 1, a correlation lies in [-1, 1], a ratio of two RMSEs is >= 0.

A quantity is known by its key in the JSON (the last key above the number, with the conventions
of experiments/results/*.json: `NAME_ci` is [estimate, lo, hi] of NAME, `ci95` maps each metric
to its [lo, hi], `ci` beside a `fraction` is that fraction's exact interval, `NAME_median_range`
is [median, min, max] of NAME); a difference (`rl_minus_pi`, `robust_minus_nominal`, a paired
difference) has no bound and is not checked. `crossings(doc)` lists every number outside its
quantity's bound; `intervals(doc)` lists the intervals themselves (for a report of what changed).
"""

from __future__ import annotations

import math
import re
from typing import Iterator

INF = math.inf

NONNEG = (0.0, INF)
UNIT = (0.0, 1.0)
NONPOS = (-INF, 0.0)

RULES: tuple[tuple[str, tuple[float, float]], ...] = (
    # differences and signed quantities first: no bound (matched before the names they contain)
    (r"(minus|diff|delta|log_|slope|untrained|^best$|_raw|^level$)", (-INF, INF)),
    (r"(_std$|^std$)", NONNEG),  # a standard deviation (of returns too)
    (r"(episode|rmst|^stops?$|^conv_|^plateau_eval)", NONNEG),  # episodes (a cut90_episode too)
    (r"(^|_)corr(_|$)", (-1.0, 1.0)),
    (r"(^p$|^p_|fisher_p|mcnemar_p|sign_p|permutation_p|p_value)", UNIT),  # a test's p
    (r"(fraction|^settled(_\d+)?$|^inside_bound$|clipped|^ci$|^prevalence$)", UNIT),
    (r"cut", (-INF, 1.0)),
    (r"((^|_)return(_|$)|return_sum)", NONPOS),
    (r"(rmse|rms_|_rms|iae|voltage|max_abs|abs_mu|mu_abs|overshoot|eta_max|epsilon|d_tilde|bound_ratio|time|"
     r"entry|^vs_paper$|_over_|ratio|grad_norm|^runs$|^seeds$|^collapsed$|^n_collapsed$|^budget$|^discordant$)",
     NONNEG),
)
"""(regular expression on a quantity's key, (lower, upper) bound), the first match deciding."""


def bound(name: str) -> tuple[float, float] | None:
    """The (lower, upper) bound of the quantity stored under key `name` (None: not a known
    quantity, not checked; (-inf, inf): known to be unbounded, e.g. a difference)."""
    for pattern, b in RULES:
        if re.search(pattern, name):
            return b
    return None


def quantity(key: str) -> str:
    """The quantity a key names: `NAME_ci` and `NAME_median_range` name NAME."""
    for suffix in ("_ci", "_median_range"):
        if key.endswith(suffix) and len(key) > len(suffix):
            return key[: -len(suffix)]
    return key


def _numbers(x, path: str) -> Iterator[tuple[str, float]]:
    """Every finite number in x (a number, or lists of numbers), with its path."""
    if isinstance(x, bool) or x is None:
        return
    if isinstance(x, (int, float)):
        if math.isfinite(x):
            yield path, float(x)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")


def _walk(x, path: str, name: str | None) -> Iterator[tuple[str, str, float]]:
    """(path, quantity, value) of every finite number under a known quantity's key."""
    if isinstance(x, dict):
        for k, v in x.items():
            p = f"{path}.{k}" if path else str(k)
            if k in ("ci95", "median", "range", "std", "per_run", "constant") and isinstance(v, dict):
                # metrics.summarise's sub-dictionaries: metric -> statistic
                for m, w in v.items():
                    if k in ("std", "constant"):
                        continue
                    q = quantity(str(m))
                    yield from ((pp, q, val) for pp, val in _numbers(w, f"{p}.{m}"))
                continue
            q = quantity(str(k))
            if str(k).endswith("_ci") and isinstance(v, list) and len(v) == 4:
                v = [v[0], v[2], v[3]]  # the old Student-t [mean, std, lo, hi]: the std is not the quantity
            yield from _walk(v, p, q if bound(q) is not None else (None if isinstance(v, (dict, list)) else q))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _walk(v, f"{path}[{i}]", name)
    elif name is not None:
        yield from ((path, name, v) for path, v in _numbers(x, path))


def crossings(doc, tol: float = 1e-12) -> list[tuple[str, float, tuple[float, float]]]:
    """(path, value, bound) of every number in doc outside its quantity's bound (by more than tol)."""
    out = []
    for path, name, v in _walk(doc, "", None):
        b = bound(name)
        if b is not None and not (b[0] - tol <= v <= b[1] + tol):
            out.append((path, v, b))
    return out


def intervals(doc, path: str = "") -> list[tuple[str, str, float, float]]:
    """(path, quantity, lo, hi) of every interval in doc: `NAME_ci` lists ([est, lo, hi], or the old
    Student-t [mean, std, lo, hi]), `ci95` entries ([lo, hi]), `ci` beside a `fraction` ([lo, hi])
    and `vs_paper` ([ratio, lo, hi])."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            p = f"{path}.{k}" if path else str(k)
            if isinstance(v, list) and len(v) in (3, 4) and all(isinstance(x, (int, float)) for x in v) \
                    and (str(k).endswith("_ci") or k == "vs_paper"):
                out.append((p, quantity(str(k)), float(v[-2]), float(v[-1])))
            elif k == "ci" and isinstance(v, list) and len(v) == 2 and "fraction" in doc:
                out.append((p, "fraction", float(v[0]), float(v[1])))
            elif k == "ci95" and isinstance(v, dict):
                out += [(f"{p}.{m}", m, float(w[0]), float(w[1])) for m, w in v.items()
                        if isinstance(w, list) and len(w) == 2]
            else:
                out += intervals(v, p)
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += intervals(v, f"{path}[{i}]")
    return out


def crossing_intervals(doc, tol: float = 1e-12) -> list[tuple[str, str, float, float, tuple[float, float]]]:
    """The intervals(doc) with an end outside their quantity's bound: (path, quantity, lo, hi, bound)."""
    out = []
    for p, q, lo, hi in intervals(doc):
        b = bound(q)
        if b is not None and not (b[0] - tol <= lo and hi <= b[1] + tol):
            out.append((p, q, lo, hi, b))
    return out
