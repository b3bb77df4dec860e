"""The training output directory: the one module that reads or writes its files.

| file | written by | content |
|---|---|---|
| config.json | Writer.start (write_config) | the run description: TrainConfig, the runs (run.Run.to_dict), devices, checkpoint_every, jax version, the multi-process layout |
| state.npz | Writer (checkpoints, interrupt, end): save_state | complete training state + history + next chunk (--resume); load_state checks it leaf by leaf |
| metrics.csv | Writer.chunk (append), Writer.start on resume (rewrite) | run, algo, lr, seed, episode and train.OUTPUTS: one row per trained episode |
| returns.npy, history.npz | Writer.finish (write_outputs) | per-episode outputs (runs, episodes), NaN after a run stopped; history.npz also `eval_episode` and the periodic evaluations `eval_*` |
| runs.json | Writer.finish | one summary per run (`summaries`) |
| params.npz | Writer.finish | every run's final actor and critic parameters (load_params) |
| returns.png, eval.png | Writer.finish | the Fig. 3 analogue; the periodic evaluation's steady RMSE |
| summary.csv | write_summary_csv | the settings table (settings_table), ranked |
| programs.json | write_programs | a grid over static values: each program's values and sub-directory |
| process-I/ | part_dir | process I's own run directory in a multi-process sweep (the same files) |
| process-I/done.json | mark_done / pending | the part has finished |

The training loop (aerojax.sweep.loop) knows no file: it reports to recorders, and `Writer` is the
recorder of a run directory. Everything else (the command lines, evaluation, export, the
experiments) reads a directory through these functions: `read_description` for the run
description, `read_layout` for the multi-process layout.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import pathlib
import time

import jax
import numpy as np

from aerojax import checkpoint, configio, metrics, networks, plots, train

CSV_COLUMNS = ("run", "algo", "lr", "seed", "episode") + train.OUTPUTS


def write_config(out: pathlib.Path, cfg: train.TrainConfig, runs: list[dict], devices: int,
                 checkpoint_every: int, padded: int | None = None, processes: dict | None = None) -> None:
    """config.json: everything needed to resume or reproduce the training; `padded`: the run
    axis's size when it is not train.padded_size(runs, devices) (a process's part of a
    multi-process sweep, aerojax.distributed); `processes`: the multi-process layout."""
    doc = {"train": configio.to_dict(cfg), "runs": [r.to_dict() for r in train.run.as_runs(runs)], "devices": devices,
           "checkpoint_every": checkpoint_every, "jax": jax.__version__}
    if padded is not None:
        doc["padded"] = padded
    if processes is not None:
        doc["processes"] = processes
    (out / "config.json").write_text(json.dumps(doc, indent=2))


def read_config(out: pathlib.Path) -> tuple[train.TrainConfig, list[dict], int, int]:
    """(cfg, runs, devices, checkpoint_every) from out/config.json; ValueError/KeyError/TypeError
    on an unreadable file."""
    doc = json.loads((pathlib.Path(out) / "config.json").read_text())
    return configio.from_dict(train.TrainConfig, doc["train"]), doc["runs"], doc["devices"], doc["checkpoint_every"]


def has_config(out) -> bool:
    """Whether `out` holds a training's config.json (a run directory, started or finished)."""
    return (pathlib.Path(out) / "config.json").is_file()


def has_state(out) -> bool:
    """Whether `out` holds a checkpoint (state.npz) to resume from."""
    return (pathlib.Path(out) / "state.npz").is_file()


def is_finished(out) -> bool:
    """Whether `out` holds a finished training's outputs (config.json and runs.json)."""
    return has_config(out) and (pathlib.Path(out) / "runs.json").is_file()


def read_description(out: pathlib.Path) -> tuple[train.TrainConfig, list[train.Run]]:
    """The run description written into out/config.json: (the static TrainConfig, the runs as
    run.Run); ValueError/KeyError/TypeError on an unreadable file."""
    cfg, runs, _, _ = read_config(out)
    return cfg, [train.Run.from_dict(r) for r in runs]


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
    tmp = part / (DONE + ".tmp")
    tmp.write_text(json.dumps({"finished": time.strftime("%Y-%m-%dT%H:%M:%S")}))
    tmp.replace(part / DONE)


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
    doc = {"programs": programs, "runs": [r.to_dict() for r in train.run.as_runs(runs)]}
    (top / STATIC_FILE).write_text(json.dumps(doc, indent=1))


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


def state_template(cfg: train.TrainConfig, runs: list[dict], devices: int, padded: int | None = None) -> dict:
    """Shapes and dtypes of what `save_state` writes, from tracing alone (no compilation)."""
    seeds, hyper, _ = train.run_specs(runs, padded or train.padded_size(len(runs), devices), cfg)
    state = jax.eval_shape(jax.vmap(functools.partial(train.init_state, cfg)), seeds, hyper)
    return {"state": state,
            "history": jax.ShapeDtypeStruct((len(runs), cfg.episodes, len(train.OUTPUTS)), np.float32),
            "evals": jax.ShapeDtypeStruct((len(runs), train.n_evals(cfg), len(train.EVAL_OUTPUTS)), np.float32),
            "next_chunk": jax.ShapeDtypeStruct((), np.asarray(0).dtype)}


def save_state(out: pathlib.Path, state: train.TrainState, history: np.ndarray, evals: np.ndarray,
               next_chunk: int) -> None:
    """The complete training state, for --resume (atomic: see checkpoint.save_tree)."""
    checkpoint.save_tree(out / "state.npz", {"state": state, "history": history, "evals": evals,
                                             "next_chunk": np.asarray(next_chunk)})


def load_state(out: pathlib.Path, cfg: train.TrainConfig, runs: list[dict],
               devices: int) -> tuple[train.TrainState, np.ndarray, np.ndarray, int]:
    """(state as numpy arrays, history, evaluations, next chunk) from out/state.npz, checked leaf
    by leaf against the configuration (checkpoint.CheckpointError otherwise)."""
    data = checkpoint.load_tree(pathlib.Path(out) / "state.npz",
                                state_template(cfg, runs, devices, read_padded(out)))
    return data["state"], data["history"], data["evals"], int(data["next_chunk"])


def summaries(runs: list[dict], state: train.TrainState, history: np.ndarray,
              evals: np.ndarray | None = None) -> list[dict]:
    """runs.json: per run its settings, episodes done, stop episode and reason, the mean return
    and steady RMSE of its last 100 trained episodes (None if it trained none), the last periodic
    evaluation's steady RMSE (None without evaluations), `non_finite`."""
    runs = train.run.as_runs(runs)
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
            "non_finite": bool(reason[i] == train.DIVERGED),
        })
    return out


class Writer:
    """The recorder of a run directory (aerojax.sweep.run calls it; the loop knows no file):
    config.json at the start (metrics.csv emptied, or on resume rewritten to the checkpoint's
    episodes), metrics.csv after every chunk, the complete state and the figures so far every
    `checkpoint_every` episodes (rounded up to whole chunks; 0: only at the end), the state when
    interrupted, and at the end
    the state and every output file (write_outputs; `summaries` holds runs.json's records)."""

    def __init__(self, out: pathlib.Path, cfg: train.TrainConfig, runs: list[dict], devices: int,
                 checkpoint_every: int, padded: int | None = None, processes: dict | None = None):
        self.out, self.cfg, self.runs = pathlib.Path(out), cfg, runs
        self.devices, self.every, self.padded, self.processes = devices, checkpoint_every, padded, processes
        self.ckpt_chunks = max(1, math.ceil(checkpoint_every / cfg.chunk)) if checkpoint_every else 0
        self.summaries: list[dict] = []

    def start(self, state, prog, resume: bool = False) -> None:
        """A fresh training: config.json, no metrics.csv; a resumed one: metrics.csv as the
        uninterrupted training would have written it up to the checkpoint."""
        if resume:
            rewrite_metrics_csv(self.out, self.runs, prog.history,
                                min(prog.next_chunk * self.cfg.chunk, self.cfg.episodes), self.cfg.chunk)
            return
        self.out.mkdir(parents=True, exist_ok=True)
        write_config(self.out, self.cfg, self.runs, self.devices, self.every, self.padded, self.processes)
        (self.out / "metrics.csv").unlink(missing_ok=True)

    def chunk(self, e0: int, outs: np.ndarray, state, prog) -> None:
        """metrics.csv rows of the chunk; a checkpoint when one is due and some run still trains."""
        append_metrics_csv(self.out, self.runs, e0, outs)
        running = int((np.asarray(state.reason)[: len(self.runs)] == train.RUNNING).sum())
        if self.ckpt_chunks and prog.next_chunk % self.ckpt_chunks == 0 and running:
            save_state(self.out, state, prog.history, prog.evals, prog.next_chunk)
            write_figures(self.out, self.runs, prog.history, prog.evals, train.eval_episodes(self.cfg))

    def interrupted(self, state, prog) -> None:
        """Save the state (the training continues with --resume)."""
        save_state(self.out, state, prog.history, prog.evals, prog.next_chunk)

    def finish(self, state, prog) -> None:
        """The state and every output file."""
        save_state(self.out, state, prog.history, prog.evals, prog.next_chunk)
        self.summaries = write_outputs(self.out, self.runs, state, prog.history, prog.evals,
                                       train.eval_episodes(self.cfg))


def _last_eval(evals: np.ndarray | None, i: int) -> float | None:
    if evals is None:
        return None
    v = evals[i, :, train.EVAL_OUTPUTS.index("eval_steady_rmse")]
    v = v[np.isfinite(v)]
    return float(v[-1]) if v.size else None


def write_outputs(out: pathlib.Path, runs: list[dict], state: train.TrainState, history: np.ndarray,
                  evals: np.ndarray, eval_episodes: tuple[int, ...], figure: bool = True) -> list[dict]:
    """returns.npy, history.npz (the per-episode outputs, and `eval_episode` with the periodic
    evaluations), runs.json, params.npz and (optionally) returns.png and eval.png; returns the
    run summaries."""
    np.save(out / "returns.npy", history[:, :, 0])
    ev = {k: evals[:, :, i] for i, k in enumerate(train.EVAL_OUTPUTS)}
    ev["eval_episode"] = np.asarray(eval_episodes, np.int64)
    np.savez(out / "history.npz", **{k: history[:, :, i] for i, k in enumerate(train.OUTPUTS)}, **ev)
    summ = summaries(runs, state, history, evals)
    (out / "runs.json").write_text(json.dumps(summ, indent=2))
    params = jax.tree.map(lambda x: np.asarray(x)[: len(runs)], state.params)
    checkpoint.save_tree(out / "params.npz", params)
    if figure:
        write_figures(out, runs, history, evals, eval_episodes)
    return summ


def write_figures(out: pathlib.Path, runs: list, history: np.ndarray, evals: np.ndarray,
                  eval_episodes: tuple[int, ...]) -> None:
    """returns.png and (with periodic evaluations) eval.png from the history so far: at the end
    and at every checkpoint, so a long training can be watched while it runs."""
    runs = train.run.as_runs(runs)
    plots.returns_figure(history[:, :, 0], runs, out / "returns.png")
    if evals.shape[1]:
        plots.eval_figure(np.asarray(eval_episodes, np.int64), evals[:, :, train.EVAL_OUTPUTS.index("eval_steady_rmse")],
                          runs, out / "eval.png")


SUMMARY_COLUMNS = ("rank", "algo", "lr", *train.HYPER, "seeds", "final_mean_return", "return_ci95_lo",
                   "return_ci95_hi", "final_eval_steady_rmse", "eval_ci95_lo", "eval_ci95_hi", "eval_rank")


def settings_table(summaries: list[dict], cfg: train.TrainConfig) -> list[dict]:
    """One row per setting (algo, lr and the HYPER values; seeds pooled): the mean over seeds of
    the final mean return and of the last deterministic evaluation's steady RMSE with Student-t
    95 % intervals over seeds; ranked by the return (rank) and by the evaluation (eval_rank)."""
    groups: dict[tuple, list[dict]] = {}
    for s in summaries:
        h = train.Run.from_dict(s).hyper(cfg)
        groups.setdefault((s["algo"], s["lr"], *(h[k] for k in train.HYPER)), []).append(s)
    rows = []
    for key, ss in groups.items():
        row = {"algo": key[0], "lr": key[1], **dict(zip(train.HYPER, key[2:])), "seeds": len(ss)}
        for name, lo, hi in (("final_mean_return", "return_ci95_lo", "return_ci95_hi"),
                             ("final_eval_steady_rmse", "eval_ci95_lo", "eval_ci95_hi")):
            v = np.array([s[name] for s in ss if s[name] is not None], np.float64)
            m, _, a, b = metrics.mean_ci95(v) if v.size else (np.nan,) * 4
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


def value_text(v):
    """A grid value as written in files: a width list as 64x64x64, anything else as it is."""
    return "x".join(map(str, v)) if isinstance(v, (tuple, list)) else v


def write_summary_csv(out: pathlib.Path, rows: list[dict], extra: tuple[str, ...] = ()) -> None:
    """summary.csv: the settings table (settings_table), best final mean return first; `extra`
    columns first (a grid's static values, value_text)."""
    with open(pathlib.Path(out) / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow((*extra, *SUMMARY_COLUMNS))
        w.writerows([[value_text(row[c]) for c in (*extra, *SUMMARY_COLUMNS)] for row in rows])


def _csv_rows(runs: list, e0: int, outs: np.ndarray):
    for i, r in enumerate(train.run.as_runs(runs)):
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
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for e0 in range(0, episodes, chunk):
            w.writerows(_csv_rows(runs, e0, history[:, e0:min(e0 + chunk, episodes)]))
    tmp.replace(path)


def read_history(out: pathlib.Path) -> dict[str, np.ndarray]:
    """history.npz: the per-episode outputs (runs, episodes) by name of train.OUTPUTS, `eval_episode`
    and the periodic evaluations (runs, evaluations) by name of train.EVAL_OUTPUTS."""
    with np.load(pathlib.Path(out) / "history.npz") as f:
        return dict(f)


def read_metrics_csv(out: pathlib.Path) -> dict[str, np.ndarray]:
    """metrics.csv as columns (numpy arrays)."""
    with open(pathlib.Path(out) / "metrics.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    cols = list(zip(*rows[1:])) if len(rows) > 1 else [()] * len(rows[0])
    conv = {"run": int, "seed": int, "episode": int, "algo": str}
    return {name: np.asarray([conv.get(name, float)(v) for v in col]) for name, col in zip(rows[0], cols)}


def load_params(out: pathlib.Path, cfg: train.TrainConfig, n_runs: int) -> dict:
    """params.npz: every run's final {'actor', 'critic'} parameters, leading axis n_runs."""
    one = jax.eval_shape(lambda key: networks.init_params(key, cfg.net), jax.random.PRNGKey(0))
    template = jax.tree.map(lambda x: jax.ShapeDtypeStruct((n_runs,) + x.shape, x.dtype), one)
    return checkpoint.load_tree(pathlib.Path(out) / "params.npz", template)


def read_summaries(out: pathlib.Path) -> list[dict]:
    """runs.json."""
    return json.loads((pathlib.Path(out) / "runs.json").read_text())
