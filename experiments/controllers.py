"""The controller comparison: FL, FL + RL, FL + SMC and FL + ESO on the same conditions.

`python -m experiments.controllers RUNS_DIR` evaluates every controller on 100 runs (seed 0
initial conditions, `python -m aerojax.evaluate`) under each condition of CONDITIONS: the paper's
set-up, the injected disturbance, a +-20 % parameter spread, the AERO 2 amplifier's +-24 V and
recommended +-18 V, the sensor model (AERO 2 encoder with the rate measured with noise, or estimated
by a filtered difference), and the AERO 2 preset (Quanser's published values with its +-24 V), alone
and with the sensor model and the disturbance together ("the device").

FL + RL is the deterministic compensator of REINFORCE-with-baseline at lr 1e-4 after the full
20,000-episode horizon, trained on Table 1's plant (RUNS_DIR/full) for every condition, and for
the AERO 2 conditions also the one trained on the AERO 2 preset (RUNS_DIR/aero2, `--plant aero2`),
for +-24 V also the one trained with that limit (RUNS_DIR/sat24, `--v-max 24`); none saw the
sensors or the disturbance in training. FL, SMC and ESO: the mean
over the 100 runs with the 95 % bootstrap interval over runs (initial conditions); FL + RL: the
mean over the 5 seeds of each seed's 100-run mean with the 95 % bootstrap interval over seeds. FL +
PI, oracle FL and FL with lambda retuned: experiments/control_study.py (REPORT section 8). SMC and ESO are designed by their written
rules (aerojax/baselines.py) for each condition's plant and limit, never tuned on these results.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from aerojax import api, compensators, evaluate, rundir, sensors
from experiments import launch, paths, studies
from experiments.stats.intervals import mean_ci

SENSOR = sensors.SensorModel(enabled=True)
DIFFERENCE = sensors.SensorModel(enabled=True, rate="difference")
CONDITIONS = {
    "paper (Table 1)": {},
    "disturbance": {"disturbance": True},
    "parameter spread 0.2": {"param_spread": 0.2},
    "+-24 V": {"v_max": 24.0},
    "+-18 V": {"v_max": 18.0},
    "sensor, measured rate": {"sensor": SENSOR},
    "sensor, difference": {"sensor": DIFFERENCE},
    "aero2 (+-24 V)": {"plant": "aero2"},
    "aero2 + disturbance + sensor": {"plant": "aero2", "disturbance": True, "sensor": SENSOR},
}
METRICS = ("rmse_steady", "rms_voltage", "max_abs_voltage", "rms_voltage_increment", "saturation_fraction")
TRAINED_FOR = {"fl_rl_aero2": ("aero2", lambda cfg: cfg.plant == "aero2"),
               "fl_rl_sat24": ("sat24", lambda cfg: cfg.plant == "paper" and cfg.v_max == 24.0)}
"""Compensators trained for a condition (label -> (training directory, the conditions it is shown
in)): on the AERO 2 preset (`--plant aero2`) and on Table 1's plant with the +-24 V limit
(`--v-max 24`), REINFORCE-with-baseline at lr 1e-4, the full horizon."""


READS = ("full", *(d for d, _ in TRAINED_FOR.values()))
"""The trainings the table reads (experiments/studies.py PAPER names)."""


def _seeds(train_dir: pathlib.Path, algo: str = "baseline", lr: float = 1e-4) -> list[int]:
    _, specs, _, _ = rundir.read_config(train_dir)
    return [i for i, r in enumerate(specs) if r["algo"] == algo and r["lr"] == lr]


def row(runs_dir: pathlib.Path, name: str, runs: int = 100) -> dict:
    """One condition: per controller each metric's [mean, lo, hi] (95 % interval)."""
    cfg = evaluate.EvalConfig(runs=runs, **CONDITIONS[name])
    env_p = evaluate.env_params(cfg)  # the condition's environment (every compensator in the same one)
    classical, _ = compensators.build(["fl", "fl_smc", "fl_eso"], env_p)
    res = evaluate.evaluate(cfg, classical, env_p)
    # [mean, lo, hi] with the 95 % bootstrap interval over the 100 runs' initial conditions (classical
    # controllers) or over the seeds (FL + RL); it never leaves the values' range (an RMSE bound is never < 0)
    out = {c: {m: mean_ci(res[c][m]) for m in METRICS} for c in classical}
    learned = [("fl_rl", runs_dir / "full")] + [(label, runs_dir / d) for label, (d, when) in TRAINED_FOR.items()
                                                 if when(cfg)]
    for label, train_dir in learned:
        per_seed = []
        for i in _seeds(train_dir):
            fn, params, _ = evaluate.load_policy(train_dir, i)
            r = evaluate.evaluate(cfg, {label: (fn, params)}, env_p)[label]
            per_seed.append({m: float(r[m].mean()) for m in METRICS})
        out[label] = {m: mean_ci([s[m] for s in per_seed]) for m in METRICS}
        out[label]["seeds"] = len(per_seed)
    return {"condition": name, "config": {k: (v.__dict__ if isinstance(v, sensors.SensorModel) else v)
                                          for k, v in CONDITIONS[name].items()}, **out}


def table(runs_dir: pathlib.Path, runs: int = 100) -> list[dict]:
    """Every condition of CONDITIONS."""
    return [row(runs_dir, name, runs) for name in CONDITIONS]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs_dir", type=pathlib.Path, help="experiments/runs (with full/, aero2/ and sat24/)")
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--json", type=pathlib.Path, default=None, help="also write the rows here")
    p.add_argument("--train", action="store_true",
                   help="first train what the table reads (experiments/studies.py full, aero2, sat24; complete "
                        "trainings with the same configuration are kept)")
    p.add_argument("--merge", action="store_true",
                   help="write the rows into experiments/results/results.json as its \"controllers\" (section 5; "
                        "render with python -m experiments.report)")
    args = p.parse_args(argv)
    api.setup(devices=2 if args.train else 1)  # the evaluations run on one device either way
    if args.train:
        launch.train_all([t for t in studies.PAPER if t.name in READS], args.runs_dir, reuse=True)
    rows = table(args.runs_dir, args.runs)
    if args.merge:
        doc = json.loads((paths.RESULTS / "results.json").read_text())
        doc["controllers"] = rows
        (paths.RESULTS / "results.json").write_text(json.dumps(doc, indent=1))
    for r in rows:
        cells = [f"{c} {r[c]['rmse_steady'][0]:.4f}" for c in ("fl", "fl_rl", *TRAINED_FOR, "fl_smc", "fl_eso") if c in r]
        print(f"{r['condition']:32s} " + "  ".join(cells))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
