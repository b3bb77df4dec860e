"""Reproduce the paper's experiments (section 4) and the studies around them: `make reproduce`.

Trainings (each one `python -m aerojax.sweep` into experiments/runs/NAME, 5 seeds):
- paper: the paper's protocol read literally (`--preset paper`: window 400, patience 400, absolute
  delta 500 on each training episode's G_0), both algorithms x lr {1e-3, 1e-4, 1e-5};
- full: the same 30 runs for all 20,000 episodes (patience = the budget, the rule never fires),
  evaluated deterministically every 100 episodes. A run is identical up to the episode where it
  stops, so applying any stopping rule afterwards to these returns or evaluations gives the exact
  stop episode of that rule (including aerojax's default rule on the evaluations);
- full_substeps: as full with the reward summed over the 10 RK4 substeps (--reward-rate substeps);
- the collapse and slope studies, REINFORCE-with-baseline for 20,000 episodes without stopping:
  slope3 and slope10 (mu = 10 tanh(slope raw / 10), lr {1e-3, 1e-4, 1e-5}), critic_time (the
  critic sees t / duration) and value_scale (critic output scale 1000), lr {1e-3, 1e-4}; the
  specification (slope 1) is `full`;
- for the controller comparison of issue 12 (experiments/controllers.py), REINFORCE-with-baseline at
  lr 1e-4 for 20,000 episodes on the AERO 2 preset (aero2, `--plant aero2`) and on Table 1's plant
  with the +-24 V limit (sat24, `--v-max 24`).
Then the control study's trainings (experiments/control_study.py: robust training, readings of the
reward's scale, other control periods, the collapse on 20 seeds) into experiments/runs/control/.
Then the analysis (experiments/analysis.py): the readings table, the claims judged with censored
convergence on training returns and on the evaluations, the collapse diagnosis and remedies, the
slope x lr study, Fig. 4/5 analogues, the robustness table and the controller comparison; experiments/results/results.json, the
figures, and experiments/REPORT.md (rendered from the JSON by experiments/report.py); the control
study's measurements go into results.json's "control" (and results/control.json).

`--reuse` skips a training whose output directory is complete and was trained with exactly the
configuration asked for (its config.json); the report then states the time the training took when
it ran.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
RUNS = HERE / "runs"
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import analysis  # noqa: E402  (experiments/analysis.py, beside this script)
import control_study  # noqa: E402
import controllers  # noqa: E402
import report  # noqa: E402

SEEDS = 5
FULL = ["--preset", "paper", "--patience", "20000", "--eval-every", "100"]
STUDY = ["--algos", "baseline", "--patience", "20000", "--eval-every", "100"]  # default rule, never fires
TRAININGS = {
    "paper": ["--preset", "paper"],
    "full": FULL,
    "full_substeps": [*FULL, "--reward-rate", "substeps"],
    "slope10": [*STUDY, "--lrs", "1e-3", "1e-4", "1e-5", "--mean-slope", "10"],
    "critic_time": [*STUDY, "--lrs", "1e-3", "1e-4", "--critic-time"],
    "value_scale": [*STUDY, "--lrs", "1e-3", "1e-4", "--value-scale", "1000"],
    "slope3": [*STUDY, "--lrs", "1e-3", "1e-4", "1e-5", "--mean-slope", "3"],
    "aero2": [*STUDY, "--lrs", "1e-4", "--plant", "aero2"],
    "sat24": [*STUDY, "--lrs", "1e-4", "--v-max", "24"],
}


def wanted_config(args: list[str]) -> dict:
    """The config.json `train` section and runs a sweep with these flags writes (no training)."""
    from aerojax import cli, configio, grid, sweep


    p = cli.training_parser("reproduce", "", "x")
    p.add_argument("--algos", nargs="+", default=["baseline", "reinforce"])
    p.add_argument("--lrs", type=float, nargs="+", default=list(sweep.PAPER_LRS))
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--grid", nargs="+", default=None)
    ns = cli.parse_training(p, args)
    settings = grid.expand(grid.parse_grid(ns.grid))[0] if ns.grid else None
    return {"train": json.loads(json.dumps(configio.to_dict(cli.training_config(ns)))),
            "runs": [r.to_dict() if hasattr(r, "to_dict") else r
                     for r in grid.grid(ns.algos, ns.lrs, ns.seeds, ns.seed, settings)]}


def complete(out: pathlib.Path, args: list[str]) -> bool:
    """out holds a finished training with exactly the configuration of `args`."""
    from aerojax import configio, rundir, run

    if not (rundir.is_finished(out) and (out / "wall_s.txt").is_file()):
        return False

    cfg, runs, _, _ = rundir.read_config(out)
    want = wanted_config(args)
    return cfg == configio.from_dict(run.TrainConfig, want["train"]) and runs == want["runs"]


def train(name: str, reuse: bool) -> float:
    """One of TRAININGS (SEEDS seeds) into RUNS/name; its wall time (s)."""
    return train_args(name, ["--seeds", str(SEEDS), *TRAININGS[name]], reuse)


def train_args(name: str, args: list[str], reuse: bool) -> float:
    """`python -m aerojax.sweep ARGS --out RUNS/name` (reused when complete with the same
    configuration and `reuse`); its wall time (s), also written to wall_s.txt."""
    out = RUNS / name
    wall = out / "wall_s.txt"
    if reuse and complete(out, args):
        print(f"[reproduce] reusing {out} (trained in {float(wall.read_text()):.0f} s)", flush=True)
        return float(wall.read_text())
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "aerojax.sweep", *args, "--out", str(out), "--overwrite"]  # a stale run is replaced
    print(f"[reproduce] {' '.join(cmd[1:])}", flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)
    elapsed = time.perf_counter() - t0
    wall.write_text(f"{elapsed:.1f}\n")
    return elapsed


def machine() -> str:
    """The CPU this ran on, as every figure must say: model, AMX or not, cores."""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
        model = next(line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name"))
        amx = " with AMX" if "amx_tile" in text else ""
    except (OSError, StopIteration):
        model, amx = "unknown CPU", ""
    return f"{model}{amx}, {os.cpu_count()} cores"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reuse", action="store_true", help="reuse complete training outputs in experiments/runs")
    args = p.parse_args(argv)
    timing = {name: train(name, args.reuse) for name in TRAININGS}
    timing.update({f"control/{name}": train_args(f"control/{name}", a, args.reuse)
                   for name, a in control_study.TRAININGS.items()})
    from aerojax import cli

    cli.setup_jax(devices=1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    doc = analysis.analyse(RUNS, RESULTS, SEEDS)
    analysis_s = time.perf_counter() - t0
    doc["control"] = control_study.analyse(RUNS, controllers.CONDITIONS)
    (RESULTS / "control.json").write_text(json.dumps(doc["control"], indent=1))
    analysis_s = time.perf_counter() - t0
    doc["timing"] = {"train_s": timing, "analysis_s": analysis_s, "total_s": sum(timing.values()) + analysis_s}
    doc["machine"] = machine()
    doc["date"] = time.strftime("%Y-%m-%d")
    (RESULTS / "results.json").write_text(json.dumps(doc, indent=1))
    report.write(report.with_sensitivity(doc))  # section 7 stays: `make sensitivity` is not rerun here
    print(f"[reproduce] wrote {RESULTS}/results.json, figures and {HERE}/REPORT.md "
          f"in {doc['timing']['total_s'] / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
