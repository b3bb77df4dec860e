"""The training output directory: the one module that reads or writes its files.

| file | written by | content |
|---|---|---|
| config.json | Writer.start (write_config) | the run description: TrainConfig, the runs (run.Run.to_dict), devices, checkpoint_every, jax version, the multi-process layout, the provenance (aerojax.provenance) |
| state.npz | Writer (checkpoints, interrupt, end): save_state | complete training state + history + next chunk (--resume); load_state checks it leaf by leaf |
| metrics.csv | Writer.chunk (append), Writer.start on resume (rewrite) | run, algo, lr, seed, episode and train.OUTPUTS: one row per trained episode |
| eval.csv | Writer.start and Writer.chunk after every periodic evaluation (rewritten) | run, algo, lr, seed, episode, train.EVAL_OUTPUTS and FL alone's steady RMSE: one row per evaluation of a run (tables.EVAL_COLUMNS) |
| returns.npy, history.npz | Writer.finish (write_outputs) | per-episode outputs (runs, episodes), NaN after a run stopped; history.npz also `eval_episode`, the periodic evaluations `eval_*` (runs, evaluations) and FL alone's `fl_eval_*` (runs,) |
| runs.json | Writer.finish | one summary per run (`summaries`) |
| params.npz | Writer.finish | every run's final actor and critic parameters (load_params) |
| returns.png, eval.png | Writer.finish and checkpoints (at most every HostConfig.figures_every s) | the Fig. 3 analogue; the periodic evaluation's steady RMSE, FL alone as a reference line |
| summary.csv | write_summary_csv | the settings table (settings_table), ranked |
| programs.json | write_programs | a grid over static values: each program's values and sub-directory |
| process-I/ | part_dir | process I's own run directory in a multi-process sweep (the same files) |
| process-I/done.json | mark_done / pending | the part has finished |
| .lock | lock.held (sweep.run) | the OS lock of the one writer (its process id) |

A new training into a directory that holds a run is refused unless asked to overwrite it, which
removes the old run's files first (rundir.fresh: session.train, the command lines' --overwrite).

The training loop (aerojax.sweep.loop) knows no file: it reports to recorders, and `Writer` is the
recorder of a run directory. Everything else (the command lines, evaluation, export, the
experiments) reads a directory through these functions: `read_description` for the run
description, `read_layout` for the multi-process layout. The CSV tables are in
aerojax.rundir.tables (re-exported here).
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
import time

import jax
import numpy as np

from aerojax import atomic, callbacks, checkpoint, configio, plots, provenance, run, train
from aerojax.rundir import lock  # noqa: F401 (rundir.lock.held: one writer per run directory)
from aerojax.rundir import fresh  # noqa: F401 (rundir.fresh.check: no silent overwrite; unique default directories)
from aerojax.rundir.tables import append_metrics_csv, rewrite_metrics_csv, write_eval_csv


def write_config(out: pathlib.Path, cfg: run.TrainConfig, runs: list[dict], devices: int,
                 checkpoint_every: int, padded: int | None = None, processes: dict | None = None) -> None:
    """config.json: everything needed to resume or reproduce the training (`--config DIR`), and
    where it came from (aerojax.provenance: the command line, aerojax's version and commit, jax
    and jaxlib, the devices); `padded`: the run
    axis's size when it is not train.padded_size(runs, devices) (a process's part of a
    multi-process sweep, aerojax.distributed); `processes`: the multi-process layout."""
    doc = {"train": configio.to_dict(cfg), "runs": [r.to_dict() for r in run.as_runs(runs)], "devices": devices,
           "checkpoint_every": checkpoint_every, "jax": jax.__version__, "provenance": provenance.record()}
    if padded is not None:
        doc["padded"] = padded
    if processes is not None:
        doc["processes"] = processes
    atomic.write_text(out / "config.json", json.dumps(doc, indent=2))


def read_config(out: pathlib.Path) -> tuple[run.TrainConfig, list[dict], int, int]:
    """(cfg, runs, devices, checkpoint_every) from out/config.json; ValueError/KeyError/TypeError
    on an unreadable file."""
    doc = json.loads((pathlib.Path(out) / "config.json").read_text())
    return configio.from_dict(run.TrainConfig, doc["train"]), doc["runs"], doc["devices"], doc["checkpoint_every"]


def has_config(out) -> bool:
    """Whether `out` holds a training's config.json (a run directory, started or finished)."""
    return (pathlib.Path(out) / "config.json").is_file()


def has_state(out) -> bool:
    """Whether `out` holds a checkpoint (state.npz) to resume from."""
    return (pathlib.Path(out) / "state.npz").is_file()


def is_finished(out) -> bool:
    """Whether `out` holds a finished training's outputs (config.json and runs.json)."""
    return has_config(out) and (pathlib.Path(out) / "runs.json").is_file()


def read_description(out: pathlib.Path) -> tuple[run.TrainConfig, list[run.Run]]:
    """The run description written into out/config.json: (the static TrainConfig, the runs as
    run.Run); ValueError/KeyError/TypeError on an unreadable file."""
    cfg, runs, _, _ = read_config(out)
    return cfg, [run.Run.from_dict(r) for r in runs]


def read_layout(out: pathlib.Path) -> dict | None:
    """config.json's multi-process layout (`processes`: num_processes, local_devices, parts), None
    for a single-process training or an unreadable file."""
    try:
        return json.loads((pathlib.Path(out) / "config.json").read_text()).get("processes")
    except (OSError, ValueError):
        return None


DONE = "done.json"
"""In a process's part of a multi-process sweep: written when the part has finished training."""


def part_dir(out: pathlib.Path, process: int) -> pathlib.Path:
    """Process `process`'s own run directory inside the sweep's."""
    return pathlib.Path(out) / f"process-{process}"


def mark_done(part: pathlib.Path) -> None:
    """The part has finished training (written after its final outputs)."""
    atomic.write_text(part / DONE, json.dumps({"finished": time.strftime("%Y-%m-%dT%H:%M:%S")}))


def pending(out: pathlib.Path, processes: int) -> list[int]:
    """The processes whose part has not finished."""
    return [p for p in range(processes) if not (part_dir(out, p) / DONE).is_file()]


STATIC_FILE = "programs.json"
"""In the output directory of a grid over run.STATIC: the sub-directory and values of each program."""


def write_programs(top, programs: list[dict], runs: list) -> None:
    """programs.json in the top directory `top` (created if needed): every program's static values
    and the runs (their config.json records)."""
    top = pathlib.Path(top)
    top.mkdir(parents=True, exist_ok=True)
    doc = {"programs": programs, "runs": [r.to_dict() for r in run.as_runs(runs)]}
    atomic.write_text(top / STATIC_FILE, json.dumps(doc, indent=1))


def read_programs(top) -> tuple[list[dict], list[dict]]:
    """(the static values of every program, the runs) from programs.json; OSError, ValueError or
    KeyError on a missing or unreadable file."""
    doc = json.loads((pathlib.Path(top) / STATIC_FILE).read_text())
    return doc["programs"], doc["runs"]


def is_programs_dir(top) -> bool:
    """Whether `top` is the output directory of a grid over static values."""
    return (pathlib.Path(top) / STATIC_FILE).is_file()


def read_padded(out: pathlib.Path) -> int | None:
    """config.json's `padded` (None when the run axis has its default size)."""
    return json.loads((pathlib.Path(out) / "config.json").read_text()).get("padded")


def state_template(cfg: run.TrainConfig, runs: list[dict], devices: int, padded: int | None = None) -> dict:
    """Shapes and dtypes of what `save_state` writes, from tracing alone (no compilation)."""
    seeds, hyper, _ = train.run_specs(runs, padded or train.padded_size(len(runs), devices), cfg)
    state = jax.eval_shape(jax.vmap(functools.partial(train.init_state, cfg, learner=run.learner(runs))),
                           seeds, hyper)
    return {"state": state,
            "history": jax.ShapeDtypeStruct((len(runs), cfg.episodes, len(train.OUTPUTS)), np.float32),
            "evals": jax.ShapeDtypeStruct((len(runs), train.n_evals(cfg), len(train.EVAL_OUTPUTS)), np.float32),
            "next_chunk": jax.ShapeDtypeStruct((), np.asarray(0).dtype)}


def save_state(out: pathlib.Path, state: object, history: np.ndarray, evals: np.ndarray,
               next_chunk: int) -> None:
    """The complete training state, for --resume (atomic: see checkpoint.save_tree)."""
    checkpoint.save_tree(out / "state.npz", {"state": state, "history": history, "evals": evals,
                                             "next_chunk": np.asarray(next_chunk)})


def load_state(out: pathlib.Path, cfg: run.TrainConfig, runs: list[dict],
               devices: int) -> tuple[object, np.ndarray, np.ndarray, int]:
    """(state as numpy arrays, history, evaluations, next chunk) from out/state.npz, checked leaf
    by leaf against the configuration (checkpoint.CheckpointError otherwise)."""
    data = checkpoint.load_tree(pathlib.Path(out) / "state.npz",
                                state_template(cfg, runs, devices, read_padded(out)))
    return data["state"], data["history"], data["evals"], int(data["next_chunk"])


def summaries(runs: list[dict], state: object, history: np.ndarray,
              evals: np.ndarray | None = None, fl: np.ndarray | None = None) -> list[dict]:
    """runs.json: per run its settings, episodes done, stop episode and reason, the mean return
    and steady RMSE of its last 100 trained episodes (None if it trained none), the last periodic
    evaluation's steady RMSE and FL alone's in the same evaluation (None without evaluations),
    `non_finite`."""
    runs = run.as_runs(runs)
    reason = np.asarray(state.reason)[: len(runs)]
    stop_ep = np.asarray(state.stop.stop_episode)[: len(runs)]
    done = np.asarray(state.stop.n)[: len(runs)]
    out = []
    for i, r in enumerate(runs):
        ret = history[i, :, 0]
        ok = np.isfinite(ret)
        last = ret[ok][-100:]
        out.append({
            "index": i, "algo": r.algo, "lr": r.lr, "seed": r.seed, **r.setting,
            "episodes": int(done[i]),
            "stop_episode": int(stop_ep[i]) if reason[i] != train.RUNNING else None,
            "stop_reason": train.REASONS[int(reason[i])],
            "final_mean_return": float(last.mean()) if last.size else None,
            "final_steady_rmse": float(np.nanmean(history[i, :, 1][ok][-100:])) if last.size else None,
            "final_eval_steady_rmse": _last_eval(evals, i),
            "fl_eval_steady_rmse": _fl_eval(fl, i),
            "non_finite": bool(reason[i] == train.DIVERGED),
        })
    return out


class Writer(callbacks.Callback):
    """The recorder of a run directory (aerojax.sweep.run calls it; the loop knows no file):
    config.json at the start (metrics.csv emptied, or on resume rewritten to the checkpoint's
    episodes), metrics.csv after every chunk, eval.csv after every periodic evaluation (and at the
    start: the untrained policy's), the complete state every `checkpoint_every` episodes (rounded
    up to whole chunks; 0: only at the end) and with it the figures so far, when `figures_every`
    seconds of `clock` have passed since they were last drawn (0: at every checkpoint; drawing
    both takes 0.3-0.6 s here, more than a chunk of a small training), the state when
    interrupted, and at the end the state and every output file, figures included (write_outputs;
    `summaries` holds runs.json's records). `saved(episode, path)` hears of every state saved
    (the training's callbacks' checkpoint)."""

    def __init__(self, out: pathlib.Path, cfg: run.TrainConfig, runs: list[dict], devices: int,
                 checkpoint_every: int, padded: int | None = None, processes: dict | None = None,
                 figures_every: float = 0.0, clock=time.monotonic, saved=None):
        self.out, self.cfg, self.runs = pathlib.Path(out), cfg, runs
        self.devices, self.every, self.padded, self.processes = devices, checkpoint_every, padded, processes
        self.ckpt_chunks = max(1, math.ceil(checkpoint_every / cfg.chunk)) if checkpoint_every else 0
        self.summaries: list[dict] = []
        self.eval_at = train.eval_episodes(cfg)
        self.figures_every, self.clock, self.drawn = figures_every, clock, None
        self.saved = saved

    def _save(self, state, prog) -> None:
        save_state(self.out, state, prog.history, prog.evals, prog.next_chunk)
        if self.saved is not None:
            self.saved(min(prog.next_chunk * self.cfg.chunk, self.cfg.episodes), self.out / "state.npz")

    def start(self, state, prog, resume: bool = False) -> None:
        """A fresh training: config.json, no metrics.csv; a resumed one: metrics.csv as the
        uninterrupted training would have written it up to the checkpoint."""
        if resume:
            rewrite_metrics_csv(self.out, self.runs, prog.history,
                                min(prog.next_chunk * self.cfg.chunk, self.cfg.episodes), self.cfg.chunk)
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            write_config(self.out, self.cfg, self.runs, self.devices, self.every, self.padded, self.processes)
            (self.out / "metrics.csv").unlink(missing_ok=True)
        (self.out / "eval.csv").unlink(missing_ok=True)
        if self.eval_at:
            write_eval_csv(self.out, self.runs, prog.evals, self.eval_at, prog.fl)

    def chunk(self, e0: int, outs: np.ndarray, state, prog) -> None:
        """metrics.csv rows of the chunk; a checkpoint when one is due and some run still trains."""
        append_metrics_csv(self.out, self.runs, e0, outs)
        if e0 + outs.shape[1] in self.eval_at:
            write_eval_csv(self.out, self.runs, prog.evals, self.eval_at, prog.fl)
        running = int((np.asarray(state.reason)[: len(self.runs)] == train.RUNNING).sum())
        if self.ckpt_chunks and prog.next_chunk % self.ckpt_chunks == 0 and running:
            self._save(state, prog)
            now = self.clock()
            if self.drawn is None or now - self.drawn >= self.figures_every:
                write_figures(self.out, self.runs, prog.history, prog.evals, self.eval_at, prog.fl)
                self.drawn = now

    def interrupted(self, state, prog) -> None:
        """Save the state (the training continues with --resume)."""
        self._save(state, prog)

    def finish(self, state, prog) -> None:
        """The state and every output file."""
        self._save(state, prog)
        self.summaries = write_outputs(self.out, self.runs, state, prog.history, prog.evals, self.eval_at, prog.fl)


def _last_eval(evals: np.ndarray | None, i: int) -> float | None:
    if evals is None:
        return None
    v = evals[i, :, train.EVAL_OUTPUTS.index("eval_steady_rmse")]
    v = v[np.isfinite(v)]
    return float(v[-1]) if v.size else None


def _fl_eval(fl: np.ndarray | None, i: int) -> float | None:
    if fl is None or not np.isfinite(fl[i, train.EVAL_OUTPUTS.index("eval_steady_rmse")]):
        return None
    return float(fl[i, train.EVAL_OUTPUTS.index("eval_steady_rmse")])


def fl_keys() -> tuple[str, ...]:
    """history.npz's names of FL alone's evaluation (runs,): fl_eval_return, ..."""
    return tuple("fl_" + k for k in train.EVAL_OUTPUTS)


def write_outputs(out: pathlib.Path, runs: list[dict], state: object, history: np.ndarray,
                  evals: np.ndarray, eval_episodes: tuple[int, ...], fl: np.ndarray | None = None,
                  figure: bool = True) -> list[dict]:
    """returns.npy, history.npz (the per-episode outputs, and `eval_episode` with the periodic
    evaluations and FL alone's, `fl` (runs, len(EVAL_OUTPUTS))), runs.json, eval.csv (with
    evaluations), params.npz and (optionally) returns.png and eval.png; returns the run summaries."""
    atomic.save_npy(out / "returns.npy", history[:, :, 0])
    ev = {k: evals[:, :, i] for i, k in enumerate(train.EVAL_OUTPUTS)}
    ev["eval_episode"] = np.asarray(eval_episodes, np.int64)
    if fl is not None:
        ev.update({k: fl[:, i] for i, k in enumerate(fl_keys())})
    atomic.save_npz(out / "history.npz", **{k: history[:, :, i] for i, k in enumerate(train.OUTPUTS)}, **ev)
    summ = summaries(runs, state, history, evals, fl)
    if eval_episodes:
        write_eval_csv(out, runs, evals, eval_episodes, fl)
    atomic.write_text(out / "runs.json", json.dumps(summ, indent=2))
    params = jax.tree.map(lambda x: np.asarray(x)[: len(runs)], state.params)
    checkpoint.save_tree(out / "params.npz", params)
    if figure:
        write_figures(out, runs, history, evals, eval_episodes, fl)
    return summ


def write_figures(out: pathlib.Path, runs: list, history: np.ndarray, evals: np.ndarray,
                  eval_episodes: tuple[int, ...], fl: np.ndarray | None = None) -> None:
    """returns.png and (with periodic evaluations) eval.png, FL alone's steady RMSE `fl` (runs,
    len(EVAL_OUTPUTS)) as its reference, from the history so far: at the end and at every
    checkpoint, so a long training can be watched while it runs."""
    runs = run.as_runs(runs)
    plots.returns_figure(history[:, :, 0], runs, out / "returns.png")
    if evals.shape[1]:
        plots.eval_figure(np.asarray(eval_episodes, np.int64), evals[:, :, train.EVAL_OUTPUTS.index("eval_steady_rmse")],
                          runs, out / "eval.png",
                          fl=None if fl is None else fl[:, train.EVAL_OUTPUTS.index("eval_steady_rmse")])


def read_history(out: pathlib.Path) -> dict[str, np.ndarray]:
    """history.npz: the per-episode outputs (runs, episodes) by name of train.OUTPUTS, `eval_episode`
    and the periodic evaluations (runs, evaluations) by name of train.EVAL_OUTPUTS."""
    with np.load(pathlib.Path(out) / "history.npz") as f:
        return dict(f)


def load_params(out: pathlib.Path, cfg: run.TrainConfig, n_runs: int, learner: str = "pg") -> dict:
    """params.npz: every run's final {'actor', 'critic'} parameters, leading axis n_runs (a SAC
    training's critic: its twin critics, train.init_params)."""
    one = jax.eval_shape(lambda key: train.init_params(cfg, key, learner), jax.random.PRNGKey(0))
    template = jax.tree.map(lambda x: jax.ShapeDtypeStruct((n_runs,) + x.shape, x.dtype), one)
    return checkpoint.load_tree(pathlib.Path(out) / "params.npz", template)


def read_summaries(out: pathlib.Path) -> list[dict]:
    """runs.json."""
    return json.loads((pathlib.Path(out) / "runs.json").read_text())
