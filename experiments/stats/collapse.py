"""The late collapse as a statistic: a seed has collapsed when its last deterministic evaluation
leaves a larger steady RMSE (rad) than its first (before training: FL with d_hat ~ 0); its onset;
the counts of collapsed seeds with their exact intervals, Fisher's test of two counts on different
seeds and the exact McNemar test of two arms on the same seeds (stats.exact)."""

from __future__ import annotations

import numpy as np

from experiments.stats import exact

COLLAPSE_DEFINITION = ("a seed has collapsed when its last deterministic evaluation leaves a larger steady RMSE "
                       "than its first (the evaluation before training: FL with d_hat ~ 0)")
"""The definition of `collapsed`, in words for the report."""


def collapsed(eval_rmse: np.ndarray) -> bool:
    """The last finite evaluation's steady RMSE is above the first's (before training)."""
    v = eval_rmse[np.isfinite(eval_rmse)]
    return bool(v[-1] > v[0])


def onset(eval_rmse: np.ndarray, eval_episode: np.ndarray) -> int | None:
    """Episode of the first evaluation after the best one whose steady RMSE exceeds the first
    evaluation's (FL's level); None when there is none."""
    best = int(np.nanargmin(eval_rmse))
    later = np.nonzero(eval_rmse[best:] > eval_rmse[0])[0]
    return int(eval_episode[best + later[0]]) if later.size else None


def collapse_counts(flags: dict[str, list[bool]], level: float = 0.95) -> dict:
    """Per variant (name -> one `collapsed` flag per seed): seeds, collapsed, the fraction and its
    exact interval [lo, hi] (exact.clopper_pearson); with exactly two variants also `fisher_p`,
    the two-sided Fisher exact p of their counts (None otherwise)."""
    out = {"definition": COLLAPSE_DEFINITION, "level": level, "variants": {}}
    for name, fl in flags.items():
        n, k = len(fl), int(sum(bool(x) for x in fl))
        out["variants"][name] = {"seeds": n, "collapsed": k, "fraction": k / n if n else None,
                                 "ci": list(exact.clopper_pearson(k, n, level)) if n else None}
    vs = list(out["variants"].values())
    out["fisher_p"] = (exact.fisher_exact(vs[0]["collapsed"], vs[0]["seeds"], vs[1]["collapsed"], vs[1]["seeds"])
                       if len(vs) == 2 and all(v["seeds"] for v in vs) else None)
    return out


def paired_counts(per_seed: dict[str, dict[int, bool]], exclude=(), level: float = 0.95) -> dict:
    """Two arms on the same seeds (name -> {seed: collapsed}), compared on the seeds both have and
    none of `exclude` (e.g. the seeds of exploratory runs): per arm the seeds, the collapsed count,
    the fraction and its exact interval (exact.clopper_pearson); the exact McNemar test of the
    paired outcomes (`mcnemar`: pairs, both, a_only, b_only, neither, p; a is the first arm) and,
    for comparison only, Fisher's exact p of the two counts as if the seeds were unrelated
    (`fisher_p`). `seeds`: the seeds compared; `excluded`: the shared seeds left out; `unpaired`:
    the seeds only one arm has. ValueError unless there are exactly two arms."""
    if len(per_seed) != 2:
        raise ValueError(f"per_seed: got {len(per_seed)} arms; expected two (a paired comparison)")
    (na, a), (nb, b) = per_seed.items()
    a = {int(s): bool(v) for s, v in a.items()}
    b = {int(s): bool(v) for s, v in b.items()}
    drop = {int(s) for s in exclude}
    shared = sorted(set(a) & set(b))
    seeds = [s for s in shared if s not in drop]
    out = {"definition": COLLAPSE_DEFINITION, "level": level, "arms": [na, nb], "seeds": seeds,
           "excluded": [s for s in shared if s in drop], "unpaired": sorted(set(a) ^ set(b)), "variants": {}}
    for name, flags in ((na, a), (nb, b)):
        k, n = sum(flags[s] for s in seeds), len(seeds)
        out["variants"][name] = {"seeds": n, "collapsed": k, "fraction": k / n if n else None,
                                 "ci": list(exact.clopper_pearson(k, n, level)) if n else None}
    out["mcnemar"] = exact.mcnemar_flags([a[s] for s in seeds], [b[s] for s in seeds])
    ka, kb = out["variants"][na]["collapsed"], out["variants"][nb]["collapsed"]
    out["fisher_p"] = exact.fisher_exact(ka, len(seeds), kb, len(seeds)) if seeds else None
    return out
