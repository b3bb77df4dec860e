"""Many training runs as one sharded program, and the host loop around it.

Runs (algorithm x learning rate x seed) are stacked on a leading run axis; one jitted call
advances all of them by `cfg.chunk` episodes: `vmap` over the runs of a device, `shard_map` over
a 1-D mesh of CPU devices (the run axis is padded with frozen dummy runs to a multiple of the
device count). Seeds are shared across settings (seed s of REINFORCE at 1e-3 starts from the same
networks and sees the same initial conditions as seed s of the baseline at 1e-5): a paired
comparison.

The host loop (`run`) is three pieces, brax style: `loop` calls the jitted chunk (aerojax.schedule)
until every run has stopped, with the periodic evaluation (whose stopping decision is made in the
jitted program, train.eval_decide) when one is due; `InterruptGuard` (aerojax/sweep/interrupt.py) turns the first Ctrl-C, SIGTERM
or SIGHUP into "finish this chunk, save, stop" (a second one aborts); callbacks (aerojax.callbacks)
get every chunk, evaluation, checkpoint and timing event: the `Reporter` (progress line,
TensorBoard), with an output directory `rundir.Writer` (config.json, metrics.csv, checkpoints, the
final outputs), and the caller's own. The loop knows nothing of files. `python -m aerojax.sweep` is the paper's protocol
(aerojax/sweep/__main__.py).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
from typing import Callable

import jax
import numpy as np

from aerojax import callbacks as cb_mod
from aerojax import networks, rundir, run as run_mod, tblog, train
from aerojax.schedule import Packed, chunk_program, eval_program, init_host_state, local, shard
from aerojax.fields import NONNEG, NONNEG_INT, POSITIVE_INT, param, validated
from aerojax.progress import Progress
from aerojax.sweep.interrupt import TEST_SIGNAL_ENV, InterruptGuard, Interrupted, SelfSignal

PAPER_LRS = (1e-3, 1e-4, 1e-5)
DEFAULT_GROUP = 16
"""Runs per device in one program call when HostConfig.group is None and nothing was measured."""


@validated
@dataclasses.dataclass(frozen=True)
class HostConfig:
    """How the host loop runs a training; none of it changes the results."""

    devices: int | None = param(None, "CPU devices to shard runs over (default: the number of cores, at most "
                                      "the number of runs)", POSITIVE_INT)
    checkpoint_every: int = param(1000, "save the full training state every N episodes, rounded up to whole "
                                        "chunks, 0: only at the end (default 1000)", NONNEG_INT)
    figures_every: float = param(30.0, "redraw returns.png and eval.png at a checkpoint only when S seconds "
                                       "have passed since they were last drawn, 0: at every checkpoint; the end of "
                                       "a training always draws them (default 30)", NONNEG, metavar="S")
    progress: bool = param(True, "show the progress line")
    tensorboard: str | None = param(None, "also write TensorBoard event files into DIR, one log directory per run "
                                          "(every per-episode output, the periodic evaluations, FL alone's "
                                          "level, the hparams table)", metavar="DIR")
    repack: bool = param(True, "repack the runs still training into each algorithm's own program at every chunk "
                               "(stopped runs cost nothing, REINFORCE runs skip the critic); results agree with "
                               "one program over all runs to float32 rounding")
    reuse: bool = param(True, "reuse the chunk programs an earlier training exported on this machine (aerojax/reuse.py, "
                              "in the compilation cache's directory; $AEROJAX_REUSE=0 or 1 overrides)")
    group: int | None = param(None, "most runs per device in one program call; larger sweeps make several calls "
                                    "per chunk (default: the fastest size on this machine, measured once and "
                                    "cached by the entry points, aerojax/calibrate.py, else 16)",
                              POSITIVE_INT)


def init_states(cfg: run_mod.TrainConfig, runs: list[dict], devices: int) -> tuple[object, int]:
    """Initial batched state (padded runs frozen), sharded over the mesh; returns (state, padded size)."""
    state = init_host_state(cfg, runs, devices)
    return shard(state, cfg, devices), int(state.reason.shape[0])


@dataclasses.dataclass
class Progressed:
    """Host-side record of a sweep: per-episode outputs (runs, episodes, len(OUTPUTS)), NaN where
    a run did not train; the periodic evaluations (runs, n_evals, len(EVAL_OUTPUTS)), evaluation
    j after train.eval_episodes(cfg)[j] episodes, NaN where the run had stopped before; the index
    of the next chunk; `fl` (runs, len(EVAL_OUTPUTS)): the same evaluation of feedback
    linearisation alone (d_hat = 0) in each run's environment, the reference a collapse is judged
    against (None before it is computed or without periodic evaluations)."""

    history: np.ndarray
    evals: np.ndarray
    next_chunk: int = 0
    fl: np.ndarray | None = None

    @staticmethod
    def empty(cfg: run_mod.TrainConfig, n_runs: int) -> "Progressed":
        """Nothing trained yet."""
        return Progressed(history=np.full((n_runs, cfg.episodes, len(train.OUTPUTS)), np.nan, np.float32),
                          evals=np.full((n_runs, train.n_evals(cfg), len(train.EVAL_OUTPUTS)), np.nan, np.float32))


def active_runs(state: object, n_runs: int) -> int:
    """How many of the first n_runs runs are still training."""
    return int((np.asarray(state.reason)[:n_runs] == train.RUNNING).sum())


def _best_recent_mean(recent: np.ndarray) -> float:
    """Best over runs of the mean of the finite returns in `recent` (runs, episodes); NaN if none."""
    ok = np.isfinite(recent)
    cnt = ok.sum(axis=1)
    if not cnt.any():
        return float("nan")
    means = np.where(ok, recent, 0.0).sum(axis=1) / np.maximum(cnt, 1)
    return float(means[cnt > 0].max())


def _last_finite(x: np.ndarray, n: int) -> np.ndarray:
    """The last n finite values of x, NaN-padded in front to length n."""
    v = x[np.isfinite(x)][-n:]
    return np.concatenate([np.full(n - v.size, np.nan, x.dtype), v])


class Reporter(cb_mod.Callback):
    """The callback of per-chunk host work that writes no file of the run directory and decides
    nothing: the progress line and, with host.tensorboard, TensorBoard scalars (aerojax.tblog: one
    log directory per run, `index` the runs' numbers in the whole grid)."""

    def __init__(self, cfg: run_mod.TrainConfig, runs: list[dict], host: HostConfig, label: str,
                 writer_factory: Callable | None = None, index: list[int] | None = None):
        self.cfg, self.runs = cfg, runs
        self.bar = Progress(cfg.episodes, len(runs), label=label, enabled=host.progress)
        self.run_eps = 0
        self.eval_at = train.eval_episodes(cfg)
        self.tb = None
        if host.tensorboard is not None:
            self.tb = tblog.RunLogs(host.tensorboard, runs, index, writer_factory)

    def start(self, state, prog: Progressed, resume: bool = False) -> None:
        """Before the first chunk: the episodes already trained (on resume); says it compiles;
        TensorBoard's hparams and the untrained policy's evaluation (a fresh training)."""
        self.run_eps = int(np.isfinite(prog.history[:, :, 0]).sum())
        self.bar.compiling()
        if self.tb is not None and not resume:
            self.tb.hparams()
            if self.eval_at:
                self.tb.evaluation(0, prog.evals[:, 0], prog.fl)
            self.tb.flush()

    def chunk(self, e0: int, outs: np.ndarray, state, prog: Progressed) -> None:
        """The outputs (runs, episodes of the chunk, len(OUTPUTS)) of the chunk after episode e0."""
        e1 = e0 + outs.shape[1]
        self.run_eps += int(np.isfinite(outs[:, :, 0]).sum())
        self.bar.update(e1, active_runs(state, len(self.runs)), self.run_eps,
                        _best_recent_mean(prog.history[:, max(0, e1 - 100):e1, 0]), note=eval_note(prog))
        if self.tb is not None:
            self.tb.episodes(e0, outs)
            if e1 in self.eval_at:
                self.tb.evaluation(e1, prog.evals[:, self.eval_at.index(e1)], prog.fl)
            self.tb.flush()

    def finish(self, state, prog: Progressed) -> None:
        """The final progress line; closes the TensorBoard writers."""
        last = np.stack([_last_finite(h, 100) for h in prog.history[:, :, 0]])
        done = min(prog.next_chunk * self.cfg.chunk, self.cfg.episodes)
        self.bar.update(done, active_runs(state, len(self.runs)), self.run_eps, _best_recent_mean(last), final=True,
                        note=eval_note(prog))
        if self.tb is not None:
            self.tb.close()


def eval_note(prog: Progressed) -> str:
    """The last periodic evaluation in a few words: the best and the median steady RMSE over the
    runs evaluated, against FL alone's (d_hat = 0; the median over those runs), or without it the
    median at episode 0 (the untrained policy, d_hat ~ 0)."""
    k = train.EVAL_OUTPUTS.index("eval_steady_rmse")
    rmse = prog.evals[:, :, k] if prog.evals.size else None
    if rmse is None:
        return ""
    done = [j for j in range(rmse.shape[1]) if np.isfinite(rmse[:, j]).any()]
    if len(done) < 2:
        return ""
    ok = np.isfinite(rmse[:, done[-1]])
    last = rmse[ok, done[-1]]
    ref = (f"FL alone {np.nanmedian(prog.fl[ok, k]):.4f}" if prog.fl is not None
           else f"untrained {np.nanmedian(rmse[:, done[0]]):.4f}")
    return f"eval steady RMSE best {np.min(last):.4f} median {np.median(last):.4f} rad ({ref})"


def fl_alone(evaluator: Callable, put: Callable, host_state: object, n_runs: int) -> np.ndarray:
    """The periodic evaluation of feedback linearisation alone in every run's environment: the
    evaluation program already compiled, on a copy of the (host) state whose actor has a zero last
    layer (so mu_theta = 0 exactly, networks.zero_output); (n_runs, len(EVAL_OUTPUTS)). Costs one
    periodic evaluation; nothing of the state changes."""
    actor = networks.zero_output(host_state.params["actor"])
    copy = jax.tree.map(lambda x: np.array(x, copy=True), host_state.replace(params={**host_state.params, "actor": actor}))
    _, ev = evaluator(put(copy), np.arange(np.asarray(copy.reason).shape[0]) < n_runs, False)
    return np.asarray(ev)[:n_runs].astype(np.float32)


def _evaluation(cfg: run_mod.TrainConfig, evaluator, state, prog: Progressed, episodes: int,
                active: np.ndarray, n_runs: int, calls: cb_mod.Callback, clock: cb_mod.Clock, chunk: int | None = None):
    """The periodic evaluation after `episodes` episodes of the runs that were `active` (a run
    that stopped inside the chunk is evaluated with its final parameters), when one is due. The
    stopping decision is made in the jitted evaluation program (train.eval_decide) when
    episodes > 0; prog.evals records the evaluations, and `calls` hears of it (timed by `clock`)."""
    index = {e: j for j, e in enumerate(train.eval_episodes(cfg))}
    if not cfg.eval_every or episodes not in index:
        return state
    pad = np.zeros(np.asarray(state.reason).shape[0] - n_runs, bool)
    with clock.execute("evaluation", chunk):
        state, ev = evaluator(state, np.concatenate([active, pad]), episodes > 0)
        ev = np.asarray(ev)
    prog.evals[:, index[episodes]] = np.where(active[:, None], ev[:n_runs], np.nan)
    calls.evaluation(episodes, prog.evals[:, index[episodes]], prog)
    return state


def loop(cfg: run_mod.TrainConfig, n_runs: int, state, prog: Progressed, step: Callable, evaluator: Callable,
         calls: cb_mod.Callback, guard: "InterruptGuard", max_chunks: int | None = None,
         clock: cb_mod.Clock | None = None, last_calls: Callable[[], list] = list):
    """The training loop, file-blind: call the jitted chunk `step` until every run has stopped, the
    budget is spent, max_chunks chunks were done or `guard` asks to stop; after each chunk the
    periodic evaluation when due (stop decisions in the jitted programs), then the callbacks'
    chunk(e0, outputs, state, prog), each call timed by `clock` (the scheduler's program calls of
    the chunk, last_calls(), in the timing's detail). Returns the state."""
    clock = cb_mod.Clock(calls) if clock is None else clock
    n_chunks = math.ceil(cfg.episodes / cfg.chunk)
    done = 0
    while prog.next_chunk < n_chunks and not guard.requested and active_runs(state, n_runs):
        if max_chunks is not None and done >= max_chunks:
            break
        k = prog.next_chunk
        with clock.execute("chunk", k) as detail:
            detail["active"] = active_runs(state, n_runs)
            state, outs = step(state)
            e0 = k * cfg.chunk
            e1 = min(e0 + cfg.chunk, cfg.episodes)
            outs = np.asarray(outs)[:n_runs, : e1 - e0]
            detail["calls"] = tuple(last_calls())
            detail["episodes"] = int(np.isfinite(outs[:, :, 0]).sum())
        prog.history[:, e0:e1] = outs
        state = _evaluation(cfg, evaluator, state, prog, e1, np.isfinite(outs[:, 0, 0]), n_runs, calls, clock, k)
        prog.next_chunk += 1
        done += 1
        calls.chunk(e0, outs, state, prog)
    return state


def programs(cfg: run_mod.TrainConfig, devices: int, host: HostConfig, runs: list[dict],
             processes: int = 1) -> tuple[Callable, Callable, Callable, Callable]:
    """(step, evaluator, put, last_calls) of a training: the repacking scheduler (host.repack) or
    one program over every run; put places a host state where step expects it; last_calls() the
    (runs, batch size) of the scheduler's program calls in the last chunk (none without it)."""
    if host.repack:
        packed = Packed(cfg, runs, devices, host.group or DEFAULT_GROUP, processes, host.reuse)
        return packed.chunk, packed.evaluate, (lambda st: st), (lambda: packed.last_calls)
    nums = run_mod.numbers(cfg)  # the programs' data: budget, patience, reference cadence
    if processes == 1:
        program, _ = chunk_program(cfg, devices, learner=run_mod.learner(runs))

        def evaluator(st, active, decide):
            st, ev = eval_program(cfg, devices)(st, np.asarray(decide), nums)
            return st, np.asarray(ev)
        return (lambda st: program(st, nums)), evaluator, (lambda st: shard(st, cfg, devices)), list
    program, _ = chunk_program(cfg, devices * processes, learner=run_mod.learner(runs))  # state on the host: our rows

    def step(st):
        new, outs = program(shard(st, cfg, devices, processes), nums)
        return jax.tree.map(local, new), local(outs)

    def evaluator_p(st, active, decide):
        new, ev = eval_program(cfg, devices * processes)(shard(st, cfg, devices, processes), np.asarray(decide), nums)
        return jax.tree.map(local, new), local(ev)
    return step, evaluator_p, (lambda st: st), list


def run(cfg: run_mod.TrainConfig, runs: list, devices: int, out_dir=None, *, resume: bool = False,
        host: HostConfig = HostConfig(), label: str = "train",
        max_chunks: int | None = None, pad_to: int | None = None, processes: int = 1,
        layout: dict | None = None, start: tuple | None = None,
        callbacks: tuple = ()) -> tuple[object, Progressed, list[dict]]:
    """Train `runs` (run.Run, or their dicts) together until every run has stopped; write the run directory out_dir if given
    (through rundir.Writer, a callback: the loop itself knows no file). The engine below the
    front door: the configuration is the caller's to check (run.validate: aerojax.api.train does).

    resume: continue from out_dir's checkpoint, or from `start` = (state, history, evaluations,
    next chunk) when the caller has already read and checked it (rundir.load_state; it is then
    not read twice). host.checkpoint_every (episodes, rounded up to whole chunks; 0 disables) sets
    how often the complete state is saved. max_chunks stops the loop early (tests, benchmarks). In
    a multi-process sweep (aerojax.distributed) `runs` are this process's part, `devices` its own
    devices, `processes` how many take part (the programs span all their devices), pad_to this
    part's run axis and `layout` what config.json records of the layout. The run directory is
    locked while it trains (rundir.lock: a second writer gets LockedError, a ValueError naming the
    holder's process id). `callbacks` (aerojax.callbacks.Callback) hear of every chunk,
    evaluation, checkpoint and timing after the Reporter (progress line, TensorBoard) and the
    run directory's writer. Raises Interrupted (a KeyboardInterrupt) after
    saving when interrupted by Ctrl-C, SIGTERM or SIGHUP.
    """
    run_mod.learner(runs)  # one learner family per training (ValueError in one line)
    if out_dir is not None:  # one writer per run directory (rundir.lock)
        with rundir.lock.held(out_dir):
            return _run(cfg, runs, devices, pathlib.Path(out_dir), resume=resume, host=host, label=label,
                        max_chunks=max_chunks, pad_to=pad_to, processes=processes, layout=layout, start=start,
                        callbacks=callbacks)
    return _run(cfg, runs, devices, None, resume=resume, host=host, label=label, max_chunks=max_chunks,
                pad_to=pad_to, processes=processes, layout=layout, start=start, callbacks=callbacks)


def _run(cfg, runs, devices, out, *, resume, host, label, max_chunks, pad_to, processes, layout, start, callbacks):
    """The body of `run`; `out` the (locked) run directory or None."""
    runs = run_mod.as_runs(runs)
    index = layout["parts"][layout["process_id"]] if layout and "process_id" in layout else None
    calls = cb_mod.Callbacks([Reporter(cfg, runs, host, label, index=index)])
    writer = None if out is None else rundir.Writer(out, cfg, runs, devices, host.checkpoint_every, pad_to, layout,
                                                      figures_every=host.figures_every, saved=calls.checkpoint)
    calls.callbacks += [writer] if writer is not None else []
    calls.callbacks += list(callbacks)
    self_signal = SelfSignal.from_env(os.environ.get(TEST_SIGNAL_ENV))
    calls.callbacks += [self_signal] if self_signal is not None else []  # last: after the checkpoint of its chunk
    clock = cb_mod.Clock(calls)
    with clock.compiling():
        step, evaluator, put, last_calls = programs(cfg, devices, host, runs, processes)
        if resume:
            st, history, evals, next_chunk = start if start is not None else rundir.load_state(out, cfg, runs, devices)
            prog = Progressed(history=history, evals=evals, next_chunk=next_chunk)
        else:
            with clock.execute("initial_state"):
                st = init_host_state(cfg, runs, devices, pad_to)
            prog = Progressed.empty(cfg, len(runs))
        if cfg.eval_every:
            with clock.execute("fl_alone"):
                prog.fl = fl_alone(evaluator, put, st, len(runs))
        state = put(st)
        if not resume:  # the untrained policy: FL with d_hat ~ 0 (its event after start)
            state = _evaluation(cfg, evaluator, state, prog, 0, np.ones(len(runs), bool), len(runs),
                                cb_mod.Callback(), clock)
        calls.start(state, prog, resume)
        if not resume and cfg.eval_every:
            calls.evaluation(0, prog.evals[:, 0], prog)
        with InterruptGuard(label) as guard:
            state = loop(cfg, len(runs), state, prog, step, evaluator, calls, guard, max_chunks, clock, last_calls)
            if guard.requested:
                calls.interrupted(state, prog)
        calls.finish(state, prog)
        clock.host("finish")
    summaries = writer.summaries if writer is not None else rundir.summaries(runs, state, prog.history, prog.evals,
                                                                                    prog.fl)
    if guard.requested:
        raise Interrupted(guard.signum)
    return state, prog, summaries
