"""The front door of aerojax: what the command lines, experiments/, benchmarks/ and the tests call.

    from aerojax import api
    api.setup()                                              # CPU devices, compilation cache: first
    cfg = api.TrainConfig(episodes=100, chunk=50, eval_every=50, stop_return="discounted")
    runs = api.runs(["baseline"], lrs=[1e-3, 1e-4], seeds=2, grid={"gamma": [0.99, 0.999]})
    done = api.train(cfg, runs, out="runs/nb")               # one program, every run in parallel
    d = api.read("runs/nb")                                  # d.cfg, d.runs, d.summaries, d.settings
    hist = d.history()                                       # columns: pandas.DataFrame(hist)
    res, env = api.evaluate_checkpoint("runs/nb", runs=20)   # FL and FL + RL, the run's environment
    api.export_policy("runs/nb", "runs/nb/policy.npz")       # for aerojax.deploy

`train` is the one way to start a training: one program (the default), one program per
combination of compile-time values (`static`, grid.expand), or this process's part of a
multi-process sweep (`processes`, a distributed.ProcessConfig); a run directory given with
`resume` continues in the layout it was saved with. It validates the configuration once, here at
the boundary (run.validate, for every program), before any file is written or anything compiles.
`callbacks` (aerojax.callbacks.Callback) hear of every chunk, evaluation, checkpoint and timing.

Every function raises ValueError with one line `NAME: got VALUE; expected WHAT` on bad input. The
names below are the front door's namespace (each has its home module, named in its docstring).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Callable

import jax
import numpy as np

from aerojax import callbacks as callbacks_mod
from aerojax import configio, distributed, evaluate, export, programs, rundir, run, session, sweep
from aerojax import processes as processes_mod
from aerojax import train as train_mod
from aerojax import grid as grid_mod
from aerojax.rundir import tables

TrainConfig, Run, preset = run.TrainConfig, run.Run, run.preset
EvalConfig, HostConfig, ProcessConfig = evaluate.EvalConfig, sweep.HostConfig, distributed.ProcessConfig
Callback, Timing = callbacks_mod.Callback, callbacks_mod.Timing
__all__ = ["Callback", "EvalConfig", "HostConfig", "ProcessConfig", "Run", "Timing", "TrainConfig", "Trained",
           "RunDirectory", "config", "evaluate_checkpoint", "evaluations", "export_policy", "history", "preset",
           "read", "runs", "setup", "train"]


def setup(devices: int | None = None, cache_dir: str | None = None) -> None:
    """The JAX set-up of a program that uses aerojax, before any JAX work: `devices` CPU devices
    (default: the number of cores) and the persistent compilation cache in `cache_dir` (default
    $AEROJAX_CACHE or ~/.cache/aerojax/jax; "" disables it), keeping programs of 0.5 s of
    compilation or more. In a process where JAX already runs (a notebook, a test) the device count
    stays what it is, and a process whose cache is already `cache_dir` keeps its cache settings."""
    n = devices or os.cpu_count() or 1
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX already running in this process: keep its devices
        pass
    if cache_dir is None:
        cache_dir = os.environ.get("AEROJAX_CACHE", str(pathlib.Path.home() / ".cache" / "aerojax" / "jax"))
    if cache_dir and jax.config.jax_compilation_cache_dir != cache_dir:  # a process already on it keeps its settings
        jax.config.update("jax_compilation_cache_dir", cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def config(preset_name: str | None = None, file=None, **fields) -> TrainConfig:
    """A training configuration: the defaults, a named preset (run.PRESETS) or a file (a run
    directory's config.json, the directory, or TOML with the same keys), then `fields` by their
    dotted paths with "__" for the dots (stop__patience=20000, spec__duration=20.0) or by name
    (eval_every=100). The chunk is at most the budget."""
    if preset_name is not None and file is not None:
        raise ValueError(f"preset: got {preset_name!r}; expected either a preset or a file, not both")
    base = run.preset(preset_name) if preset_name is not None else (
        configio.read_file(TrainConfig, file) if file is not None else TrainConfig())
    doc = configio.to_dict(base)
    for key, value in fields.items():
        *parents, leaf = key.split("__")
        node = doc
        for name in parents:
            if not isinstance(node.get(name), dict):
                raise ValueError(f"{key}: got {value!r}; expected a field of TrainConfig (a dotted path)")
            node = node[name]
        if leaf not in node:
            raise ValueError(f"{key}: got {value!r}; expected a field of TrainConfig (a dotted path)")
        node[leaf] = list(value) if isinstance(value, tuple) else value
    cfg = configio.from_dict(TrainConfig, doc)
    return cfg if cfg.chunk <= cfg.episodes else dataclasses.replace(cfg, chunk=cfg.episodes)


def runs(algos=("baseline",), lrs=(1e-4,), seeds: int = 1, grid: dict | None = None, seed0: int = 0,
         settings: list[dict] | None = None) -> list[Run]:
    """The runs of a training: every algorithm x learning rate x setting of the factorial `grid`
    (traced names of run.HYPER -> values) or of `settings` (a list of such dicts, e.g.
    grid.sample's) x seed, as run.Run."""
    for name in grid or {}:
        if name not in run.HYPER:
            raise ValueError(f"grid: got {name!r}; expected one of {', '.join(run.HYPER)}")
    if grid and settings is not None:
        raise ValueError("grid: got a grid and settings; expected one of them")
    settings = grid_mod.factorial(grid) if grid else settings
    return [Run.from_dict(d) for d in grid_mod.grid(list(algos), list(lrs), seeds, seed0, settings)]


@dataclasses.dataclass
class Trained:
    """What `train` did: the run directory (or None), the summaries of the runs trained here
    (runs.json's records; a multi-process sweep's process: its part's, run indices `indices`;
    None when the part had finished before), the settings ranked (summary.csv's rows: every
    program's together for a grid over compile-time values) and, for process 0 of a
    multi-process sweep, the summaries of every run once merged."""

    out: pathlib.Path | None
    summaries: list[dict] | None
    rows: list[dict]
    indices: list[int] | None = None
    merged: list[dict] | None = None
    programs: dict[str, list[dict]] = dataclasses.field(default_factory=dict)


def train(cfg: TrainConfig | None, runs: list | None, out=None, *, static: list[dict] | None = None,
          processes: ProcessConfig | None = None, resume: bool = False, overwrite: bool = False,
          host: HostConfig | None = None, devices: int | None = None, progress: bool | None = None,
          callbacks: tuple = (), log: Callable[[str], None] | None = None, label: str = "train",
          under=None, max_chunks: int | None = None) -> Trained:
    """Train `runs` with `cfg` until every run has stopped; returns Trained.

    out: the run directory (None: nothing is written, unless `under`: a new directory
    under/DATE-TIME with under/latest pointing at it, made once the configuration is checked).
    static: combinations of compile-time values (grid.expand's third result) with more than one:
    one program and sub-directory each, one after the other (aerojax.programs). processes: this
    process of a multi-process sweep (resolved, active; aerojax.processes: JAX's devices are set
    up here). resume: continue the training saved in `out` (cfg, runs and static are read from
    it: pass None). host: how the host loop runs (devices, checkpoints, group, ...; `devices` and
    `progress` override its fields). A directory that holds a run is refused unless `overwrite`
    (its files are removed first). log: the progress messages (default: stderr with a directory,
    nowhere without). max_chunks: stop after so many chunks (tests, benchmarks; one program
    without a directory). Raises ValueError (before any file is written or anything compiles),
    atomic.WriteError (a full disk), KeyboardInterrupt after saving (Ctrl-C, SIGTERM, SIGHUP;
    what to do next goes to `log`)."""
    host = host or HostConfig()
    host = dataclasses.replace(host, **{k: v for k, v in (("devices", devices), ("progress", progress))
                                        if v is not None})
    log = log or (session.print_to_stderr if out is not None or under is not None else (lambda line: None))
    if resume:
        try:
            return _resume(out, processes, host, callbacks, log, label)
        except KeyboardInterrupt:
            log(_interrupted(label, out, processes, rundir.is_programs_dir(out)))
            raise
    combos = static if static and len(static) > 1 else None
    fixed = static[0] if static and len(static) == 1 else {}
    cfg = grid_mod.with_static(cfg if cfg.chunk <= cfg.episodes else dataclasses.replace(cfg, chunk=cfg.episodes),
                               fixed)
    cfgs = [grid_mod.with_static(cfg, st) for st in combos] if combos else [cfg]
    for c in cfgs:  # the boundary: every program's configuration, once, before anything else
        run.validate(c)
        run.validate_runs(c, runs)
    if out is None and under is not None:
        out = rundir.fresh.unique(pathlib.Path(under))
        log(f"[{label}] output directory {out} ({under}/latest points at the newest)")
    if out is None:
        n = host.devices or min(_device_count(), len(runs))
        host = dataclasses.replace(host, devices=n)
        summaries = sweep.run(cfg, runs, n, None, host=host, label=label, max_chunks=max_chunks,
                              callbacks=callbacks)[2]
        return Trained(None, summaries, tables.settings_table(summaries, cfg))
    try:
        if processes is not None and processes.active:
            return _process(cfg, runs, out, processes, False, overwrite, host, callbacks, log, label)
        if combos:
            return _programs(cfg, runs, combos, out, False, overwrite, host, callbacks, log, label)
        summaries = session.train(cfg, runs, out, overwrite=overwrite, host=host, label=label, log=log,
                                  callbacks=callbacks)
    except KeyboardInterrupt:
        log(_interrupted(label, out, processes, bool(combos)))
        raise
    return Trained(pathlib.Path(out), summaries, tables.settings_table(summaries, cfg))


def _interrupted(label: str, out, pc: ProcessConfig | None, grid_: bool) -> str:
    """What to do after an interruption (the state is saved)."""
    if grid_:
        return f"[{label}] interrupted: continue the whole grid with --resume {out}"
    if pc is not None and pc.active:
        return (f"[{label}] process {pc.process_id} interrupted: state saved; continue every process with "
                f"--resume {out}")
    return f"[{label}] interrupted: state saved; continue with --resume {out}"


def _device_count() -> int:
    return len(jax.devices())


def _resume(out, pc, host, callbacks, log, label) -> Trained:
    """Continue the training in `out` in the layout it was saved with."""
    if out is None:
        raise ValueError("resume: got None; expected a training output directory")
    if rundir.is_programs_dir(out):
        return _programs(None, None, None, out, True, False, host, callbacks, log, label)
    if pc is not None and pc.active:
        return _process(None, None, out, pc, True, False, host, callbacks, log, label)
    summaries = session.train(None, None, out, resume=True, host=host, label=label, log=log, callbacks=callbacks)
    return Trained(pathlib.Path(out), summaries, tables.settings_table(summaries, rundir.read_config(out)[0]))


def _programs(cfg, runs_, combos, top, resume, overwrite, host, callbacks, log, label) -> Trained:
    rows = programs.run_programs(cfg, runs_, combos, top, resume=resume, overwrite=overwrite, host=host, label=label,
                                 log=log, callbacks=callbacks)
    top = pathlib.Path(top)
    done = {d: rundir.read_summaries(top / d) for d in map(grid_mod.program_dir, rundir.read_programs(top)[0])}
    return Trained(top, [s for v in done.values() for s in v], rows, programs=done)


def _process(cfg, runs_, out, pc, resume, overwrite, host, callbacks, log, label) -> Trained:
    plan = processes_mod.plan(cfg, runs_, out, pc, resume=resume, overwrite=overwrite, host=host)
    setup(devices=plan.local)
    part = processes_mod.train_part(plan, pc, host=host, label=label, log=log, callbacks=callbacks)
    merged = processes_mod.gather(plan, pc, label=label, log=log)
    rows = tables.settings_table(merged, plan.cfg) if merged is not None else []
    return Trained(pathlib.Path(out), part, rows, plan.parts[pc.process_id], merged)


@dataclasses.dataclass(frozen=True)
class RunDirectory:
    """A training's run directory as data: its configuration, runs, devices and checkpoint
    interval (config.json), whether it finished, and its tables on demand."""

    path: pathlib.Path
    cfg: TrainConfig
    runs: list[dict]
    devices: int
    checkpoint_every: int

    @property
    def finished(self) -> bool:
        """Every output of a finished training is there."""
        return rundir.is_finished(self.path)

    @property
    def summaries(self) -> list[dict]:
        """runs.json: one record per run (stop episode and reason, last returns and evaluations)."""
        return rundir.read_summaries(self.path)

    @property
    def settings(self) -> list[dict]:
        """summary.csv's rows: one per setting, ranked (from runs.json)."""
        return tables.settings_table(self.summaries, self.cfg)

    def history(self) -> dict[str, np.ndarray]:
        """Every trained episode of every run as columns (metrics.csv)."""
        return history(self.path)

    def evaluations(self) -> dict[str, np.ndarray]:
        """The periodic evaluations as columns (history.npz)."""
        return evaluations(self.path)


def read(out) -> RunDirectory:
    """The run directory `out` (a training's; ValueError `resume: got 'DIR'; expected ...` when it
    has no readable config.json). No JAX."""
    cfg, runs_, devices, every = session.resume_description(out)
    return RunDirectory(pathlib.Path(out), cfg, runs_, devices, every)


def history(out) -> dict[str, np.ndarray]:
    """Every trained episode of every run as columns of equal length (metrics.csv: run, algo, lr,
    seed, episode and train.OUTPUTS), ready for pandas.DataFrame(history(out))."""
    return tables.read_metrics_csv(pathlib.Path(out))


def evaluations(out) -> dict[str, np.ndarray]:
    """The periodic deterministic evaluations as columns: run, episode and train_mod.EVAL_OUTPUTS."""
    h = rundir.read_history(pathlib.Path(out))
    ep = h["eval_episode"]
    n = h[train_mod.EVAL_OUTPUTS[0]].shape[0]
    cols = {"run": np.repeat(np.arange(n), len(ep)), "episode": np.tile(ep, n)}
    cols.update({k: h[k].reshape(-1) for k in train_mod.EVAL_OUTPUTS})
    ok = np.isfinite(cols[train_mod.EVAL_OUTPUTS[0]])
    return {k: v[ok] for k, v in cols.items()}


def evaluate_checkpoint(out, index: int | None = None, controllers=("fl", "fl_rl"), cfg: EvalConfig | None = None,
                        **overrides) -> tuple[dict, dict]:
    """Evaluate run `index` (default: the best REINFORCE-with-baseline run) of a run directory and
    the classical `controllers` on the same conditions, in the environment the run was trained
    in; `overrides` (EvalConfig fields, e.g. runs=20, disturbance=True, plant="aero2",
    lam=3.0) change the conditions, an environment field among them overriding the run's.
    Returns (results per controller as evaluate.evaluate gives them, where each environment value
    came from)."""
    base = EvalConfig() if cfg is None else cfg
    ecfg = dataclasses.replace(base, **overrides) if overrides else base
    explicit = {p for p in evaluate.ENV_PATHS if p.split(".")[0] in overrides}
    ev = evaluate.run_evaluation(ecfg, controllers, out, index, explicit)
    return ev.results, ev.environment


def export_policy(out, path, index: int | None = None, v_max: float | None = None) -> pathlib.Path:
    """Write run `index` of a run directory as a policy file for aerojax.deploy; returns its path."""
    return export.from_checkpoint(out, os.fspath(path), index, v_max)[0]
