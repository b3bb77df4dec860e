"""Figures that behave in notebooks: importing aerojax (or the studies of experiments/) leaves
matplotlib's backend alone, and every figure function returns its matplotlib Figure."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

from aerojax import plots, run

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODULES = ("aerojax", "aerojax.plots", "aerojax.api", "aerojax.evaluate", "aerojax.rundir", "aerojax.online",
           "aerojax.identify.figure", "experiments.analysis", "experiments.sensitivity")
"""The package, the modules that draw, and the studies that draw figures of their own."""

PROBE = """
import importlib, json, sys
import matplotlib
chosen = sys.argv[1]
if chosen:
    matplotlib.use(chosen)  # what a notebook's `%matplotlib ...` does before anything else
before = matplotlib.get_backend() if chosen else None
for name in sys.argv[2:]:
    importlib.import_module(name)
rc = matplotlib.rcParams._get_backend_or_none() if hasattr(matplotlib.rcParams, "_get_backend_or_none") else "?"
print(json.dumps({"before": before, "after": matplotlib.get_backend() if chosen else None, "rc": rc,
                  "pyplot": "matplotlib.pyplot" in sys.modules}))
"""


def _probe(chosen: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env["PYTHONPATH"] = str(ROOT)
    res = subprocess.run([sys.executable, "-c", PROBE, chosen, *MODULES], capture_output=True, text=True,
                         timeout=300, cwd=ROOT, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_importing_aerojax_keeps_the_backend_a_notebook_chose():
    """TkAgg stands for a notebook's interactive backend (matplotlib_inline is not installed here):
    only its name is set, nothing is drawn, so no display is needed."""
    out = _probe("TkAgg")
    assert out["before"].lower() == out["after"].lower() == "tkagg", out
    assert out["rc"] in (out["before"], "?") and not out["pyplot"], out


@pytest.mark.slow
def test_importing_aerojax_forces_no_backend():
    """With MPLBACKEND unset and nothing chosen, matplotlib's backend stays unresolved (it picks
    the default the first time a window is needed) and pyplot is never imported."""
    out = _probe("")
    assert out["rc"] is None or out["rc"] == "?", out
    assert not out["pyplot"], out


def _results(dext: float) -> dict:
    t = np.linspace(0, 2, 21)
    d = {"time": t, "time_control": t[:-1]}
    for k, tt in (("alpha_d", t), ("alpha", t), ("error", t), ("voltage", t[:-1]), ("d_hat", t[:-1]), ("d_ext", t)):
        d[f"mean/{k}"], d[f"std/{k}"] = np.sin(tt), 0.1 * np.ones_like(tt) * (dext if k == "d_ext" else 1)
    return d


def _every_figure(path) -> dict[str, Figure]:
    """Every figure function of aerojax.plots, each writing `path(name)` (or nothing: None)."""
    runs = [run.Run("baseline", 1e-3, 0), run.Run("baseline", 1e-3, 1), run.Run("reinforce", 1e-4, 0)]
    ep = np.arange(0, 101, 50)
    rmse = np.abs(np.random.default_rng(0).normal(0.05, 0.01, (3, ep.size)))
    rows = [{"episode": e, "deterministic_steady_rmse": 0.05 / (e + 1), "acting_steady_rmse": 0.06 / (e + 1)}
            for e in range(3)]
    return {"response": plots.response({"fl": _results(0), "fl_rl": _results(1)}, path("response"), title="t"),
            "eval": plots.eval_figure(ep, rmse, runs, path("eval"), fl=np.array([0.05, 0.06, 0.05])),
            "eval_empty": plots.eval_figure(ep, np.full((3, ep.size), np.nan), runs, path("eval_empty")),
            "returns": plots.returns_figure(-100 + np.zeros((3, 40)), runs, path("returns")),
            "online": plots.online_figure(rows, 0.05, path("online"))}


def test_every_figure_function_returns_its_figure_and_writes_it_when_given_a_path(tmp_path):
    figs = _every_figure(lambda name: tmp_path / f"{name}.png")
    for name, fig in figs.items():
        assert isinstance(fig, Figure), name
        assert (tmp_path / f"{name}.png").stat().st_size > 5_000, name
    assert isinstance(figs["response"].axes[0].get_title(), str) and len(figs["response"].axes) == 4
    # without a path, nothing is written: the Figure is the result, to restyle and save elsewhere
    bare = _every_figure(lambda name: None)
    assert all(isinstance(f, Figure) for f in bare.values()) and len(list(tmp_path.iterdir())) == len(figs)
    bare["eval"].axes[0].set_title("restyled")
    bare["eval"].savefig(tmp_path / "restyled.svg")
    assert "restyled" in (tmp_path / "restyled.svg").read_text()
