"""Trainings the test files share (issue 37): run directories trained once per test run and read
by every test that only evaluates, exports, continues or alters one (a copy), or checks an error.

The suite is compile-bound and a training's whole TrainConfig is a compile-time constant, so a
training costs mostly its compilation: a test that needs a run directory, not a training of its
own, takes a shared one, and a test that trains its own uses the shapes below where its point
allows, so its programs come from the compilation cache.

`once(name, make)` runs make(out) with out = $AEROJAX_TEST_CACHE_ROOT/trainings/NAME the first
time any process of the test run asks for NAME (an empty directory); under pytest-xdist the first worker makes it
while holding a lock (aerojax.rundir.lock) and the other waits for it, then both read it. What
make returns (paths, measured values: anything picklable) is every caller's result. A test never
writes into a shared directory: it copies it first (shutil.copytree to its tmp_path).
"""

import dataclasses
import os
import pathlib
import pickle
import shutil
import time

import pytest

from aerojax import api, grid, run, rundir, sweep

PG = {"episodes": 20, "chunk": 10, "stop__window": 10, "stop__patience": 10, "stop_return": "discounted"}
"""The small policy-gradient training (api.config's fields): two chunks, evaluated at episodes 0
and 20 (or, with eval_every 0, not at all). pg_run trains it with two REINFORCE-with-baseline
runs, one per device; any two such runs (2 seeds, 2 learning rates) share its programs, and so do
one run's trainings among themselves."""
PG_FLAGS = ["--episodes", "20", "--chunk", "10", "--window", "10", "--patience", "10", "--stop-return", "discounted"]
"""PG as training flags (the same TrainConfig, hence the same programs; one run unless --seeds)."""


def once(name: str, make):
    """make(out)'s result, made once per test run into the shared directory out (see above)."""
    root = pathlib.Path(os.environ["AEROJAX_TEST_CACHE_ROOT"]) / "trainings"
    out, result = root / name, root / f"{name}.pickle"
    while True:
        try:
            with rundir.lock.held(root / f"{name}.lock"):
                if not result.exists():
                    shutil.rmtree(out, ignore_errors=True)  # what a failed attempt left
                    out.mkdir(parents=True)
                    result.write_bytes(pickle.dumps(make(out)))
                return pickle.loads(result.read_bytes())
        except rundir.lock.LockedError:  # another worker is making it
            time.sleep(0.5)


def _pg(out):
    api.train(api.config(**PG), api.runs(["baseline"], [1e-4], 2), out, progress=False)
    return out


def _sac(out):
    cfg = dataclasses.replace(run.preset("sac"), episodes=5)
    sweep.run(cfg, grid.grid(["sac"], [3e-4], 1), devices=2, out_dir=out, host=sweep.HostConfig(progress=False))
    return out


@pytest.fixture(scope="session")
def pg_run():
    """A finished PG training: REINFORCE-with-baseline at lr 1e-4, seeds 0 and 1 (read only)."""
    return once("pg", _pg)


@pytest.fixture(scope="session")
def sac_run():
    """A finished SAC training: the sac preset for 5 episodes, one run at lr 3e-4 (read only)."""
    return once("sac", _sac)
