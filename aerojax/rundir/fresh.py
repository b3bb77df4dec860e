"""No silent overwrite: what an output directory already holds, removing an old run's files on
request, and unique default output directories with a `latest` pointer.

    what = fresh.holds(out)              # None, or "a finished training (runs.json)", ...
    fresh.check(out, overwrite, "--out") # ValueError naming --resume / --overwrite, or clears the old run
    out = fresh.unique("runs/train")     # runs/train/20261215-050102 (a counter when taken); runs/train/latest -> it

Only the files aerojax writes are removed (TRAIN_FILES, EVAL_FILES, and the run and evaluation
directories nested in a run directory: process-I/, a grid's program directories, an evaluation
written inside a run directory); a file of the user's stays, and so does the directory.
"""

from __future__ import annotations

import datetime
import os
import pathlib

from aerojax.rundir import lock

TRAIN_FILES = ("config.json", "state.npz", "metrics.csv", "eval.csv", "returns.npy", "history.npz", "runs.json",
               "params.npz", "returns.png", "eval.png", "summary.csv", "programs.json", "done.json")
"""The files a training writes into its run directory (aerojax.rundir's table)."""

EVAL_FILES = ("metrics.json", "trajectories.npz", "response.png")
"""The files an evaluation writes into its output directory (aerojax.evaluate.write_outputs)."""

LATEST = "latest"
"""The pointer (a symbolic link) to the newest default output directory beside it."""


def holds(out, files: tuple[str, ...] = TRAIN_FILES) -> str | None:
    """What of an earlier run `out` holds (one phrase for a message), None when nothing: a grid of
    programs, a finished or interrupted training, a training that never saved a checkpoint, an
    evaluation (with files=EVAL_FILES), or some of the files."""
    d = pathlib.Path(out)
    have = [f for f in files if (d / f).is_file()]
    if not have and files is TRAIN_FILES:
        have = [p.name + "/" for p in _nested(d)]
    if not have:
        return None
    if "programs.json" in have:
        return "a grid of programs (programs.json)"
    if "config.json" in have:
        if "runs.json" in have:
            return "a finished training (runs.json)"
        if "state.npz" in have:
            return "an interrupted training (state.npz)"
        return "a started training (config.json)"
    if "metrics.json" in have:
        return "an evaluation (metrics.json)"
    return "files of an earlier run (" + ", ".join(have[:4]) + ("" if len(have) <= 4 else ", ...") + ")"


def check(out, overwrite: bool, flag: str = "out", files: tuple[str, ...] = TRAIN_FILES,
          resumable: bool = True) -> int:
    """A new run into `out`: ValueError `FLAG: got 'DIR'; expected a directory without a run (it
    holds ...; continue it with --resume DIR or replace it with --overwrite)` when it holds one and
    not `overwrite`; with `overwrite` the old run's files are removed (clear). Returns the number
    of files removed."""
    what = holds(out, files)
    if what is None:
        return 0
    if not overwrite:
        unfinished = "interrupted" in what or "started" in what or "grid" in what
        hint = f"continue it with --resume {out}, " if resumable and files is TRAIN_FILES and unfinished else ""
        raise ValueError(f"{flag}: got {str(out)!r}; expected a directory without a run (it holds {what}; "
                         f"{hint}replace it with --overwrite, or choose another directory)")
    return clear(out, files)


def clear(out, files: tuple[str, ...] = TRAIN_FILES) -> int:
    """Remove the old run's files from `out`: `files`, and (for a run directory) every nested run
    or evaluation directory's files, each such directory removed when it is left empty. Returns
    the number of files removed."""
    d = pathlib.Path(out)
    removed = 0
    for f in files:
        if (d / f).is_file() or (d / f).is_symlink():
            (d / f).unlink()
            removed += 1
    if files is TRAIN_FILES:
        for sub in _nested(d):
            lock.probe(sub)  # LockedError when a process still writes it (a part of a running sweep)
            removed += clear(sub, TRAIN_FILES) + clear(sub, EVAL_FILES)
            (sub / lock.LOCK).unlink(missing_ok=True)
            try:
                sub.rmdir()
            except OSError:  # a file of the user's: the directory stays
                pass
    return removed


def _nested(d: pathlib.Path) -> list[pathlib.Path]:
    """The sub-directories of `d` that hold a run or an evaluation (process-I/, a grid's programs,
    an evaluation written inside the run directory); none when `d` is not a directory."""
    if not d.is_dir():
        return []
    subs = []
    for p in sorted(d.iterdir()):
        if p.is_dir() and not p.is_symlink() and any((p / f).is_file() for f in (*TRAIN_FILES, *EVAL_FILES)):
            subs.append(p)
    return subs


def unique(parent, now: datetime.datetime | None = None) -> pathlib.Path:
    """A new directory parent/YYYYmmdd-HHMMSS (…-2, -3, … when taken), created here so two runs
    started in the same second get different ones, and parent/latest pointed at it (a relative
    symbolic link, replaced atomically; skipped where the file system has none)."""
    parent = pathlib.Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    stamp = (now or datetime.datetime.now()).strftime("%Y%m%d-%H%M%S")
    for k in range(1, 10_000):
        d = parent / (stamp if k == 1 else f"{stamp}-{k}")
        try:
            d.mkdir()
        except FileExistsError:
            continue
        point_latest(parent, d.name)
        return d
    raise ValueError(f"out: got {str(parent)!r}; expected a directory with room for a new run")


def point_latest(parent: pathlib.Path, name: str) -> None:
    """parent/latest -> name (atomically: a new link renamed over the old one)."""
    tmp = parent / f".{LATEST}-{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        os.symlink(name, tmp, target_is_directory=True)
        os.replace(tmp, parent / LATEST)
    except OSError:
        tmp.unlink(missing_ok=True)
