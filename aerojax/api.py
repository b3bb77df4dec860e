"""The Python API in a few calls, for notebooks and experiments (the command lines are thin
wrappers over the same library):

    from aerojax import api
    cfg = api.TrainConfig(episodes=100, chunk=50, eval_every=50, stop_return="discounted")
    runs = api.runs(["baseline"], lrs=[1e-3, 1e-4], seeds=2, grid={"gamma": [0.99, 0.999]})
    summaries = api.train(cfg, runs, out="runs/nb")          # one program, every run in parallel
    hist = api.history("runs/nb")                            # columns: pandas.DataFrame(hist)
    res, env = api.evaluate_checkpoint("runs/nb", runs=20)   # FL and FL + RL, the run's environment
    api.export_policy("runs/nb", "runs/nb/policy.npz")       # for aerojax.deploy

Every function validates what it is given (run.validate, the config's field domains) and raises
ValueError with one line that names the field, its value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import jax
import numpy as np

from aerojax import evaluate, export, rundir, run, session, sweep
from aerojax.train import EVAL_OUTPUTS
from aerojax import grid as grid_mod
from aerojax.evaluate import EvalConfig  # noqa: F401 (re-exported)
from aerojax.run import Run, TrainConfig  # noqa: F401 (re-exported)
from aerojax.rundir import tables


def runs(algos=("baseline",), lrs=(1e-4,), seeds: int = 1, grid: dict | None = None, seed0: int = 0) -> list[Run]:
    """The runs of a training: every algorithm x learning rate x setting of the factorial `grid`
    (traced names of run.HYPER -> values) x seed, as run.Run."""
    for name in grid or {}:
        if name not in run.HYPER:
            raise ValueError(f"grid: got {name!r}; expected one of {', '.join(run.HYPER)}")
    settings = grid_mod.factorial(grid) if grid else None
    return [Run.from_dict(d) for d in grid_mod.grid(list(algos), list(lrs), seeds, seed0, settings)]


def train(cfg: TrainConfig, runs_: list[Run], out=None, *, devices: int | None = None,
          progress: bool = True, log=None, overwrite: bool = False) -> list[dict]:
    """Train `runs_` under `cfg` as one sharded program until every run has stopped; with `out`
    the run directory is written there (session.train: validation, the group size, summary.csv),
    without it nothing is written. Returns the run summaries (runs.json records). devices: how
    many of JAX's devices to shard over (default: all, at most one per run); log: where the
    progress messages go (default: nowhere; the progress line is `progress`); overwrite: replace
    a run already in `out` (its files are removed first; without it such a directory is refused)."""
    cfg = cfg if cfg.chunk <= cfg.episodes else dataclasses.replace(cfg, chunk=cfg.episodes)
    n = devices or min(len(jax.devices()), len(runs_))
    host = sweep.HostConfig(progress=progress, devices=n)
    if out is None:
        run.validate(cfg)
        return sweep.run(cfg, runs_, n, None, host=host)[2]
    return session.train(cfg, runs_, out, host=host, log=log or (lambda line: None), overwrite=overwrite)


def history(out) -> dict[str, np.ndarray]:
    """Every trained episode of every run as columns of equal length (metrics.csv: run, algo, lr,
    seed, episode and train.OUTPUTS), ready for pandas.DataFrame(history(out))."""
    return tables.read_metrics_csv(pathlib.Path(out))


def evaluations(out) -> dict[str, np.ndarray]:
    """The periodic deterministic evaluations as columns: run, episode and train.EVAL_OUTPUTS."""
    h = rundir.read_history(pathlib.Path(out))
    ep = h["eval_episode"]
    n = h[EVAL_OUTPUTS[0]].shape[0]
    cols = {"run": np.repeat(np.arange(n), len(ep)), "episode": np.tile(ep, n)}
    cols.update({k: h[k].reshape(-1) for k in EVAL_OUTPUTS})
    ok = np.isfinite(cols[EVAL_OUTPUTS[0]])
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
