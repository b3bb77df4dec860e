"""TensorBoard event files of a training: one log directory per run, so TensorBoard's run selector
overlays the runs, and every run's settings in the hparams plugin's table.

    DIR/run000_baseline_lr0.001_seed0/events.out.tfevents.*
    DIR/run001_baseline_lr0.0001_seed0/...

Tags (the same in every run, so the charts overlay): `train/NAME` for each per-episode output of
train.OUTPUTS (step: the episode, from 1), `eval/return`, `eval/return_sum`, `eval/steady_rmse` for
the periodic deterministic evaluation (step: the episodes trained before it, 0 for the untrained
policy) and `eval/fl_steady_rmse`, feedback linearisation alone in the same evaluation (the same
value at every step: the reference line). The hparams plugin gets each run's algo, lr, seed and
grid settings (run.Run.setting) with the metrics eval/steady_rmse, eval/return and train/return:
its three records (experiment, session start, session end: tensorboardX.summary.hparams) go into
the run's own event file through tensorboardX's public API, SummaryWriter.file_writer (the run's
FileWriter, the attribute tensorboardX's own add_hparams writes through) and FileWriter.add_summary.
Not SummaryWriter.add_hparams: it opens a second log directory under the run (DIR/run.../<time>/),
which TensorBoard lists as one more run, and writes the metrics there as scalars of the values it
is given (no value is known when a training starts).
A grid over compile-time values writes DIR/<program>/run..., a multi-process sweep numbers the runs
as the whole grid does. tensorboardX (the optional `tensorboard` extra) is imported only when a
training asks for TensorBoard.
"""

from __future__ import annotations

import pathlib
from typing import Callable

import numpy as np

from aerojax import run as run_mod, train

METRICS = ("eval/steady_rmse", "eval/return", "train/return")
"""The hparams plugin's metrics: scalar tags every run writes."""


def summary_writer(logdir: str):
    """A tensorboardX SummaryWriter (the optional `tensorboard` extra: pip install -e '.[tensorboard]').
    Imported here, not at the top: it is optional, and a training without --tensorboard must not
    need it."""
    try:
        from tensorboardX import SummaryWriter  # lazy: optional dependency
    except ImportError as exc:
        raise RuntimeError("--tensorboard needs tensorboardX: pip install -e '.[tensorboard]'") from exc
    return SummaryWriter(logdir)


def hparams_summaries(hparams: dict, metrics: tuple[str, ...] = METRICS) -> tuple:
    """The hparams plugin's three Summary records (experiment, session start, session end) of a
    run with settings `hparams`, the metrics being the scalar tags `metrics` (their values are
    the scalars the run writes; the 0.0 here is only the required placeholder)."""
    from tensorboardX.summary import hparams as hp  # lazy: optional dependency
    return hp(hparams, {m: 0.0 for m in metrics})


def run_name(index: int, r: run_mod.Run) -> str:
    """A run's log directory: run<index>_<algo>_lr<lr>_seed<seed>, then its grid settings."""
    extra = "".join(f"_{k}{v:g}" if isinstance(v, float) else f"_{k}{v}" for k, v in r.settings)
    return f"run{index:03d}_{r.algo}_lr{r.lr:g}_seed{r.seed}{extra}"


def hparams_of(r: run_mod.Run) -> dict:
    """What the hparams table shows of a run: algo, lr, seed and its grid settings."""
    return {"algo": r.algo, "lr": float(r.lr), "seed": int(r.seed), **{k: v for k, v in r.setting.items()}}


class RunLogs:
    """One SummaryWriter per run in logdir/run_name(index, run); `index`: the runs' numbers in
    the whole grid (default 0, 1, ...)."""

    def __init__(self, logdir, runs: list, index: list[int] | None = None, factory: Callable | None = None):
        self.runs = run_mod.as_runs(runs)
        index = list(range(len(self.runs))) if index is None else list(index)
        make = factory or summary_writer
        self.writers = [make(str(pathlib.Path(logdir) / run_name(i, r))) for i, r in zip(index, self.runs)]

    def hparams(self) -> None:
        """The hparams plugin's records (experiment, session start and end) in every run's own
        event file (public API: SummaryWriter.file_writer.add_summary)."""
        for w, r in zip(self.writers, self.runs):
            for s in hparams_summaries(hparams_of(r), METRICS):
                w.file_writer.add_summary(s)

    def episodes(self, e0: int, outs: np.ndarray) -> None:
        """train/NAME of the trained episodes of a chunk, outs (runs, episodes, len(OUTPUTS))."""
        for w, o in zip(self.writers, outs):
            for j in np.nonzero(np.isfinite(o[:, 0]))[0]:
                for k, name in enumerate(train.OUTPUTS):
                    w.add_scalar(f"train/{name}", float(o[j, k]), e0 + int(j) + 1)

    def evaluation(self, episode: int, ev: np.ndarray, fl: np.ndarray | None) -> None:
        """eval/... of one periodic evaluation ev (runs, len(EVAL_OUTPUTS)) after `episode`
        episodes (runs not evaluated: NaN rows, skipped); fl: FL alone's (runs, len(EVAL_OUTPUTS))."""
        k = train.EVAL_OUTPUTS.index("eval_steady_rmse")
        for i, w in enumerate(self.writers):
            if np.isfinite(ev[i]).any():
                for name, v in zip(train.EVAL_OUTPUTS, ev[i]):
                    w.add_scalar("eval/" + name.removeprefix("eval_"), float(v), episode)
                if fl is not None:
                    w.add_scalar("eval/fl_steady_rmse", float(fl[i, k]), episode)

    def flush(self) -> None:  # noqa: D102
        for w in self.writers:
            w.flush()

    def close(self) -> None:  # noqa: D102
        for w in self.writers:
            w.close()
