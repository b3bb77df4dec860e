"""The run directory's tables (CSV): metrics.csv (one row per trained episode), eval.csv (one row
per periodic evaluation of a run) and summary.csv (one row per setting, ranked). Part of
aerojax.rundir, the one owner of the run directory's files (it re-exports these names)."""

from __future__ import annotations

import csv
import pathlib

import numpy as np

from aerojax import atomic, grid, metrics, run, train

CSV_COLUMNS = ("run", "algo", "lr", "seed", "episode") + train.OUTPUTS


SUMMARY_COLUMNS = ("rank", "algo", "lr", *run.HYPER, "seeds", "final_mean_return", "return_ci95_lo",
                   "return_ci95_hi", "final_eval_steady_rmse", "eval_ci95_lo", "eval_ci95_hi", "eval_rank")


def settings_table(summaries: list[dict], cfg: run.TrainConfig) -> list[dict]:
    """One row per setting (algo, lr and the HYPER values; seeds pooled): the mean over seeds of
    the final mean return and of the last deterministic evaluation's steady RMSE (rad), each with
    its 95 % percentile bootstrap interval over seeds (metrics.bootstrap_ci: what varies is the
    training seed; with one seed the interval is the value itself). It never leaves the range the
    seeds reached, so it respects the bounds (RMSE >= 0, return <= 0). Seeds without a value (None) are left out; a NaN
    in any seed makes the setting's value and interval NaN (ranked last). Ranked by the return
    (rank) and by the evaluation (eval_rank). Columns: SUMMARY_COLUMNS (*_ci95_lo/hi)."""
    groups: dict[tuple, list[dict]] = {}
    for s in summaries:
        h = run.Run.from_dict(s).hyper(cfg)
        groups.setdefault((s["algo"], s["lr"], *(h[k] for k in run.HYPER)), []).append(s)
    rows = []
    for key, ss in groups.items():
        row = {"algo": key[0], "lr": key[1], **dict(zip(run.HYPER, key[2:])), "seeds": len(ss)}
        for name, lo, hi in (("final_mean_return", "return_ci95_lo", "return_ci95_hi"),
                             ("final_eval_steady_rmse", "eval_ci95_lo", "eval_ci95_hi")):
            v = np.array([s[name] for s in ss if s[name] is not None], np.float64)
            m, a, b = metrics.bootstrap_ci(v) if v.size and not np.isnan(v).any() else (np.nan,) * 3
            row.update({name: float(m), lo: float(a), hi: float(b)})
        rows.append(row)
    return rank_rows(rows)


def rank_rows(rows: list[dict]) -> list[dict]:
    """The rows of settings_table (of one sweep, or of several: a grid over shapes) ranked by the
    final mean return (rank, best first) and by the evaluation's steady RMSE (eval_rank)."""
    order = sorted(range(len(rows)), key=lambda i: -np.nan_to_num(rows[i]["final_mean_return"], nan=-np.inf))
    for r, i in enumerate(order):
        rows[i]["rank"] = r + 1
    by_eval = sorted(range(len(rows)), key=lambda i: np.nan_to_num(rows[i]["final_eval_steady_rmse"], nan=np.inf))
    for r, i in enumerate(by_eval):
        rows[i]["eval_rank"] = r + 1
    return [rows[i] for i in order]


def write_summary_csv(out: pathlib.Path, rows: list[dict], extra: tuple[str, ...] = ()) -> None:
    """summary.csv: the settings table (settings_table), best final mean return first; `extra`
    columns first (a grid's static values, grid.file_text)."""
    with atomic.replacing(pathlib.Path(out) / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow((*extra, *SUMMARY_COLUMNS))
        w.writerows([[grid.file_text(row[c]) for c in (*extra, *SUMMARY_COLUMNS)] for row in rows])


def _csv_rows(runs: list, e0: int, outs: np.ndarray):
    for i, r in enumerate(run.as_runs(runs)):
        for j in range(outs.shape[1]):
            if np.isfinite(outs[i, j, 0]):
                yield [i, r.algo, repr(r.lr), r.seed, e0 + j + 1, *(repr(float(v)) for v in outs[i, j])]


def append_metrics_csv(out: pathlib.Path, runs: list[dict], e0: int, outs: np.ndarray) -> None:
    """Append the trained episodes of one chunk, outs (runs, chunk, len(OUTPUTS)) starting after
    episode e0, to metrics.csv (header written with the first rows); episodes count from 1."""
    path = out / "metrics.csv"
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(CSV_COLUMNS)
        w.writerows(_csv_rows(runs, e0, outs))


def rewrite_metrics_csv(out: pathlib.Path, runs: list[dict], history: np.ndarray, episodes: int,
                        chunk: int) -> None:
    """metrics.csv anew from the history of the first `episodes` episodes, in the order the chunks
    appended it (on --resume, so rows written after the last checkpoint by an interrupted process
    are not duplicated and the file is the one an uninterrupted training writes)."""
    path = out / "metrics.csv"
    with atomic.replacing(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for e0 in range(0, episodes, chunk):
            w.writerows(_csv_rows(runs, e0, history[:, e0:min(e0 + chunk, episodes)]))


def read_metrics_csv(out: pathlib.Path) -> dict[str, np.ndarray]:
    """metrics.csv as columns (numpy arrays)."""
    return _read_columns(pathlib.Path(out) / "metrics.csv")


EVAL_COLUMNS = ("run", "algo", "lr", "seed", "episode") + train.EVAL_OUTPUTS + ("fl_eval_steady_rmse",)
"""eval.csv: one row per periodic evaluation of a run (episode: the episodes trained before it, 0
for the untrained policy), the EVAL_OUTPUTS and the steady RMSE of feedback linearisation alone
(d_hat = 0) in the run's own evaluation environment, the level a collapse is judged against."""


def write_eval_csv(out: pathlib.Path, runs: list, evals: np.ndarray, eval_episodes, fl: np.ndarray | None) -> None:
    """eval.csv anew (atomic) from the evaluations so far, evals (runs, n_evals, len(EVAL_OUTPUTS)),
    NaN where not (yet) evaluated; `fl` (runs, len(EVAL_OUTPUTS)): FL alone, None if not computed.
    Rewritten after every evaluation, so an interrupted and resumed training leaves the file an
    uninterrupted one writes; rows by evaluation, then run."""
    path = pathlib.Path(out) / "eval.csv"
    k = train.EVAL_OUTPUTS.index("eval_steady_rmse")
    with atomic.replacing(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(EVAL_COLUMNS)
        for j, episode in enumerate(eval_episodes):
            for i, r in enumerate(run.as_runs(runs)):
                if np.isfinite(evals[i, j]).any():
                    ref = repr(float(fl[i, k])) if fl is not None else "nan"
                    w.writerow([i, r.algo, repr(r.lr), r.seed, episode, *(repr(float(v)) for v in evals[i, j]), ref])


def read_eval_csv(out: pathlib.Path) -> dict[str, np.ndarray]:
    """eval.csv as columns (numpy arrays)."""
    return _read_columns(pathlib.Path(out) / "eval.csv")


def _read_columns(path: pathlib.Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    cols = list(zip(*rows[1:])) if len(rows) > 1 else [()] * len(rows[0])
    conv = {"run": int, "seed": int, "episode": int, "algo": str}
    return {name: np.asarray([conv.get(name, float)(v) for v in col]) for name, col in zip(rows[0], cols)}
