"""Test configuration: two CPU devices (as on the target machine), caches private to this test
run, and an opt-in float64 fixture.

Caches: the persistent compilation cache and the group-size cache (aerojax/calibrate.py) live in
one temporary directory per test run, never the user's ~/.cache/aerojax (a test must not write
what real sweeps later read, and a user's cache must not make the tests pass). The directory is
exported as $AEROJAX_CACHE and $AEROJAX_GROUP_CACHE, so command-line subprocesses share it, and
the compilation cache is switched on here, before any test, so the suite's timing does not
depend on which test first calls an entry point (api.setup); the backend is started here too,
so the two devices do not depend on it either. It is removed at the end. With
pytest-xdist (`make test` runs two workers) the workers share the controller's directory.

float64 is switched on only inside tests that ask for the `x64` fixture (numerical-order tests);
the library itself never changes jax.config.
"""

import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)

# one directory per test run: made by the first process (pytest, or pytest-xdist's controller) and
# inherited by its workers through the environment, so they share the compiled programs
WORKER = os.environ.get("PYTEST_XDIST_WORKER")
CACHE_ROOT = os.environ.get("AEROJAX_TEST_CACHE_ROOT") if WORKER else None
CACHE_ROOT = CACHE_ROOT or tempfile.mkdtemp(prefix="aerojax-tests-")
os.environ["AEROJAX_TEST_CACHE_ROOT"] = CACHE_ROOT
os.environ["AEROJAX_CACHE"] = os.path.join(CACHE_ROOT, "jax")
os.environ["AEROJAX_GROUP_CACHE"] = os.path.join(CACHE_ROOT, "group.json")
jax.config.update("jax_compilation_cache_dir", os.environ["AEROJAX_CACHE"])
# every program, however small (api.setup keeps a user's cache to those of 0.5 s or more; an entry
# point called in-process finds this cache set and leaves it so): the two workers and the tests'
# many small jitted helpers share them; make test-fast took 51-54 s with this against 58-62 s with
# 0.5 (AMD EPYC)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
# the backend started now, with its two devices: an entry point called in-process later (evaluate's
# api.setup(devices=1)) cannot change the device count for the tests after it, whatever the order
jax.devices()

# the compile budget: compilations and compile seconds per test and file (tests/compile_budget.py);
# the trainings the test files share (tests/trainings.py)
pytest_plugins = ["compile_budget", "trainings"]


def pytest_sessionfinish(session, exitstatus):
    """Remove this run's caches (the process that made them: not an xdist worker)."""
    if not WORKER:
        shutil.rmtree(CACHE_ROOT, ignore_errors=True)


@pytest.fixture
def x64():
    """Run the test body with float64 enabled."""
    with jax.enable_x64(True):
        yield


def _fake_training(out, flags, critic_time=False, seed0=0, collapse_at=15):
    """A finished run directory (config.json, runs.json, history.npz) of REINFORCE-with-baseline at
    lr 1e-3, seeds seed0, seed0 + 1, ..., 2,000 episodes evaluated every 100, whose seeds collapse
    as flagged (evaluation steady RMSE 0.9 from evaluation `collapse_at` on, else 0.003)."""
    import dataclasses
    import json

    import numpy as np

    from aerojax import grid, run, rundir

    out.mkdir(parents=True)
    cfg = run.TrainConfig(episodes=2000, eval_every=100)
    cfg = dataclasses.replace(cfg, net=dataclasses.replace(cfg.net, critic_time=critic_time))
    runs = grid.grid(["baseline"], [1e-3], len(flags), seed0)
    rundir.write_config(out, cfg, runs, 1, 0)
    (out / "runs.json").write_text(json.dumps([{"episodes": 2000} for _ in runs]))
    ep = np.arange(0, 2001, 100)
    ev = np.tile(np.where(ep == 0, 0.06, 0.003), (len(flags), 1))
    for i, c in enumerate(flags):
        if c:
            ev[i, collapse_at:] = 0.9
    np.savez(out / "history.npz", eval_episode=ep, eval_steady_rmse=ev)


@pytest.fixture
def fake_training():
    """_fake_training: a finished run directory whose seeds collapse as flagged (collapse tests)."""
    return _fake_training
