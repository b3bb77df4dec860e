"""What a training tells the code around it as it goes: one typed interface, `Callback`.

A callback receives, in this order for every chunk of episodes: the timing of the chunk's
execution, each periodic evaluation that fell due, the chunk's outputs, and each checkpoint written
(after the run directory's writer saved it); and around the training its start, an interruption
(Ctrl-C, SIGTERM, SIGHUP: the state is saved) and its end. Every method is optional: a subclass
overrides those it needs. The progress line and TensorBoard (aerojax.sweep.Reporter), the run
directory's writer (aerojax.rundir.Writer) and a user's own recorders are callbacks alike;
`aerojax.sweep.run` calls them in that order, the user's after the writer's (their chunk sees the
run directory's files of that chunk).

    class Best(callbacks.Callback):
        def evaluation(self, episode, evals, prog):
            print(episode, np.nanmin(evals[:, 2]))      # the best steady RMSE so far, rad
    api.train(cfg, runs, "runs/x", callbacks=[Best()])

Arguments: `state` the batched training state (every leaf with a leading run axis, numpy or on the
devices), `prog` the host-side record (aerojax.sweep.Progressed: history (runs, episodes,
len(train.OUTPUTS)), evals (runs, n_evals, len(train.EVAL_OUTPUTS)), next_chunk, fl), `outs` the
chunk's per-episode outputs (runs, episodes of the chunk, len(train.OUTPUTS)), NaN where a run did
not train. Timing events (`Timing`) say where the wall time went: tracing and compilation (every
jax.monitoring compile event while the training runs), the execution of each program call
(compilation during it excluded) and the host work between calls (the callbacks' own included).
"""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import time
from typing import Iterator, Mapping

import jax
import numpy as np

PHASES = ("trace", "compile", "execute", "host")
"""Timing.phase: tracing a program (Python to jaxpr), compiling it (lowering, XLA, or loading it
from the persistent cache), executing program calls, host work (files, progress, callbacks)."""
COMPILE_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
                  "/jax/core/compile/jaxpr_to_mlir_module_duration": "compile",
                  "/jax/core/compile/backend_compile_duration": "compile"}
"""jax.monitoring duration events and the phase each is counted in; none nests in another (a load
from the persistent cache, /jax/compilation_cache/cache_retrieval_time_sec, happens inside XLA's
backend_compile_duration and is not counted again)."""


@dataclasses.dataclass(frozen=True)
class Timing:
    """One timed piece of a training. phase: one of PHASES; name: for execute "initial_state",
    "fl_alone" (FL alone's evaluation), "evaluation" or "chunk", for host "start", "chunk" (the
    work after chunk `chunk`: history, callbacks, files) or "finish", for trace and compile the
    jax.monitoring event; seconds: wall time, s (execute: with the compilation inside it
    subtracted); chunk: the chunk's index where there is one; detail: for an executed chunk
    {"active": runs training before it, "episodes": run-episodes it trained, "calls": ((runs,
    batch size), ...) of the repacking scheduler's program calls}."""

    phase: str
    name: str
    seconds: float
    chunk: int | None = None
    detail: Mapping = dataclasses.field(default_factory=dict)


class Callback:
    """The recorder interface; every method is a no-op here."""

    def start(self, state, prog, resume: bool) -> None:
        """Before the first chunk (after the untrained policy's evaluation of a fresh training)."""

    def chunk(self, e0: int, outs: np.ndarray, state, prog) -> None:
        """After the chunk of episodes e0 .. e0 + outs.shape[1] (and its evaluation, when one was due)."""

    def evaluation(self, episode: int, evals: np.ndarray, prog) -> None:
        """The periodic evaluation after `episode` episodes: evals (runs, len(train.EVAL_OUTPUTS)),
        NaN for the runs that had stopped before."""

    def checkpoint(self, episode: int, path: pathlib.Path) -> None:
        """The complete state after `episode` episodes was saved to `path` (state.npz)."""

    def timing(self, event: Timing) -> None:
        """One timed piece of the training (Timing)."""

    def interrupted(self, state, prog) -> None:
        """The training was asked to stop (Ctrl-C, SIGTERM, SIGHUP) after the last chunk."""

    def finish(self, state, prog) -> None:
        """After the last chunk (or the interruption): every file of the run directory written."""


class Callbacks(Callback):
    """Several callbacks as one: each method calls every callback's in order."""

    def __init__(self, callbacks):
        self.callbacks = list(callbacks)

    def _all(self, name, *args):
        for cb in self.callbacks:
            getattr(cb, name)(*args)

    def start(self, state, prog, resume):  # noqa: D102
        self._all("start", state, prog, resume)

    def chunk(self, e0, outs, state, prog):  # noqa: D102
        self._all("chunk", e0, outs, state, prog)

    def evaluation(self, episode, evals, prog):  # noqa: D102
        self._all("evaluation", episode, evals, prog)

    def checkpoint(self, episode, path):  # noqa: D102
        self._all("checkpoint", episode, path)

    def timing(self, event):  # noqa: D102
        self._all("timing", event)

    def interrupted(self, state, prog):  # noqa: D102
        self._all("interrupted", state, prog)

    def finish(self, state, prog):  # noqa: D102
        self._all("finish", state, prog)


class Clock:
    """The timing of one training for `sink` (a Callback): `compiling()` forwards jax.monitoring's
    compile events while it is open; `execute(name)` times a program call with the compilation
    inside it subtracted, after reporting the host work since the last call (named after what
    came before it: "start", or "chunk" with the index of the last chunk); `host(name)` reports
    the host work since the last timed piece."""

    def __init__(self, sink: Callback, clock=time.perf_counter):
        self.sink, self.clock = sink, clock
        self.compiled = 0.0
        self.mark, self.compiled_at_mark = clock(), 0.0
        self.after: tuple[str, int | None] = ("start", None)

    def _listener(self, event: str, duration: float, **_kw) -> None:
        phase = COMPILE_EVENTS.get(event)
        if phase is not None:
            self.compiled += duration
            self.sink.timing(Timing(phase, event, float(duration)))

    @contextlib.contextmanager
    def compiling(self) -> Iterator[None]:
        """Listen to jax.monitoring's compile events (the listener is removed on exit)."""
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        try:
            yield
        finally:
            jax.monitoring.unregister_event_duration_listener(self._listener)

    @contextlib.contextmanager
    def execute(self, name: str, chunk: int | None = None) -> Iterator[dict]:
        """Time the block as execution (compilation inside it subtracted); the dict it yields
        becomes the event's detail (filled in by the block)."""
        self.host(*self.after)
        detail: dict = {}
        c0, t0 = self.compiled, self.clock()
        try:
            yield detail
        finally:
            t1 = self.clock()
            self.sink.timing(Timing("execute", name, max(0.0, t1 - t0 - (self.compiled - c0)), chunk, detail))
            self.mark, self.compiled_at_mark = t1, self.compiled
            if name == "chunk":
                self.after = ("chunk", chunk)

    def host(self, name: str, chunk: int | None = None) -> None:
        """Report the host work since the last timed piece (compilation in it subtracted)."""
        now = self.clock()
        spent = now - self.mark - (self.compiled - self.compiled_at_mark)
        self.mark, self.compiled_at_mark = now, self.compiled
        if spent > 0:
            self.sink.timing(Timing("host", name, spent, chunk))
