"""End to end in simulation (issue 35, item 6): from a device to a compensator, on a simulated
plant that differs from every preset, read through AERO 2-like sensors.

    python -m experiments.identified [--episodes N] [--seeds S] [--lr X] [--runs N] [--reuse] [--no-prior]
                                     # writes experiments/results/identified.json

The road, each step the library call behind the command a user types (docs/identify.md, "End to
end in simulation"; a study calls the library, not the command lines), into
experiments/runs/identified/ (gitignored):

1. `true.json`: the TRUE plant as a plant file (TRUE below; it differs from every preset and from
   Table 1's controller model; the AERO 2's +-24 V).
2. excite: `python -m aerojax.identify --excite --sim --plant true.json --sensor --fast`
   (FL with the AERO 2 preset as prior model tracking the multisine, 120 s at 10 Hz, in deploy's
   real-time loop on a virtual clock; the pitch read through the 2880 counts/rev encoder and the
   rate with 0.02 rad/s white noise) writes deploy's CSV log `excitation.csv`.
3. identify: `python -m aerojax.identify --log excitation.csv --out plant.json --figure fit.png`
   fits omega0_sq, b (and the friction c and offset V_0, which the simulator does not have: their
   truth is 0) and writes the plant file (I_p, M_b, D_t fixed from the aero2 preset, D_m and K_v
   derived; the simulation depends on omega0_sq and b alone).
4. train on the identified plant (`--plant plant.json`) and, identically (the same configuration
   but the plant: same seeds, same budget), on the true plant (`--plant true.json`):
   REINFORCE-with-baseline at LR, SEEDS seeds, EPISODES episodes without early stopping (patience
   = budget), evaluated every 500.
5. evaluate on the TRUE plant in JAX (`api.evaluate_checkpoint(DIR, index=i, plant="true.json")`,
   `python -m aerojax.evaluate --checkpoint DIR --run I --plant true.json`): FL with Table 1's
   nominal model (the compensator off, "fl") and each seed's FL + compensator; steady RMSE (rad,
   t >= 10 s) over RUNS initial conditions of the evaluation's seed 0.
6. export each seed of the identified training (`api.export_policy`, `python -m aerojax.export`)
   and run the exported file with NumPy alone (`deploy.simulate(deploy.Controller(policy), x0,
   TRUE, 60)`) on the TRUE plant from the first DEPLOY_RUNS of the same initial conditions; its
   steady RMSE against the JAX evaluation's, initial condition by initial condition; FL nominal
   too (`deploy.Controller(policy, compensate=False)`).

Criteria, stated before any number: the identification holds when every identified term is within
3 of its standard deviations of the truth (omega0_sq, b; c and V_0 against 0). The compensator of
the identified plant *beats FL nominal* when every seed's steady RMSE on the true plant is below
a quarter of FL's (a cut of at least 75 %), and *comes close* to the one trained on the true plant
when every seed's ratio (identified / true, the same seed) is at most 1.5; the paired 95 %
bootstrap intervals over seeds of the ratio (geometric mean) and of the difference are given.
The deployed NumPy controller agrees with the JAX evaluation when every deployed steady RMSE is
within 1e-3 relative of JAX's.

A third training, on the AERO 2 preset itself (the prior model of the excitation, no
identification; same seeds and budget), is evaluated on the true plant the same way: what
identifying buys (`--no-prior` leaves it out).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import pathlib
import time

import jax
import numpy as np

from aerojax import api, deploy, evaluate, plant, plantfile
from aerojax import identify as identify_mod
from aerojax.identify import excite, logs
from aerojax.identify import figure as figures
from experiments import launch, paths, reproduce
from experiments.stats.intervals import mean_ci, paired_diff, ratio_ci

TRUE = plant.aero2_plant().replace(K_v=4.2e-3, D_m=3.1e-3, I_p=0.0245)
"""The true plant: the AERO 2 preset (M_b = 1.07 kg, D_t = 0.168 m) with K_v = 4.2 mN/V (preset 5),
D_m = 3.1 mm (2.42) and I_p = 0.0245 kg m^2 (0.0232): omega0_sq = 1.3282 1/s^2 (aero2 1.0950,
Table 1's plant 3.8996, its controller model 4.905), b = 0.05760 rad/s^2/V (aero2 0.07241, Table 1
0.07349, controller 0.12). Holding pi/4 takes 16.3 V, inside the +-24 V."""
V_MAX = 24.0
BASE = "aero2"
"""The base preset of the identification: the excitation's prior model and the fixed I_p, M_b, D_t."""
LR = 1e-4
SEEDS = 5
EPISODES = 10_000
EVAL_EVERY = 500
RUNS = 100
DEPLOY_RUNS = 20
DURATION = 120.0
NOISE_SEED = 0
OUT = paths.RUNS / "identified"
RESULT = paths.RESULTS / "identified.json"
Z_MAX = 3.0
BEAT = 0.25
CLOSE = 1.5
DEPLOY_RTOL = 1e-3
CRITERION = (f"identified: every term within {Z_MAX:g} sigma of the truth (omega0_sq, b; c and V_0 against 0); "
             f"beats FL nominal: every seed's steady RMSE on the true plant below {BEAT:g} x FL's; close to the "
             f"true-plant compensator: every seed's ratio identified / true (same seed) at most {CLOSE:g}; deployed: "
             f"every NumPy steady RMSE within {DEPLOY_RTOL:g} relative of the JAX evaluation's")


def params_dict(p: plant.PlantParams) -> dict:
    """{I_p, M_b, D_m, K_v, D_t, g} (SI floats) of PlantParams: deploy.simulate's plant."""
    return {f: float(getattr(p, f)) for f in plantfile.FIELDS}


def lumped(p: plant.PlantParams) -> dict:
    """{omega0_sq, b} of PlantParams, floats."""
    m = plant.model(p)
    return {"omega0_sq": float(m.omega0_sq), "b": float(m.b)}


def write_true(path, params: plant.PlantParams = TRUE, v_max: float | None = V_MAX) -> str:
    """The true plant as a plant file at `path` (nothing identified: every field fixed); its path."""
    pf = plantfile.PlantFile(
        params=params, v_max=v_max,
        fixed={f: "the true plant of experiments/identified.py (chosen, not identified)" for f in plantfile.FIELDS},
        identified={}, rel_std={},
        source={"method": "the true simulated plant of the end-to-end check: the aero2 preset with K_v, D_m and I_p "
                          "changed (experiments/identified.py)"})
    return str(plantfile.save(path, pf))


def identify(out: pathlib.Path, true_path: str, duration: float = DURATION, noise_seed: int = NOISE_SEED,
             figure: bool = True, reuse: bool = False) -> tuple[str, dict, dict]:
    """Steps 2 and 3, the library calls of `python -m aerojax.identify --excite --sim --plant
    true.json --sensor --fast --seed S` and `--log excitation.csv --out plant.json [--figure
    fit.png]` (aerojax/identify/__main__.py): the excitation with the aero2 preset as prior model on
    the plant file `true_path` read through the sensors, on a virtual clock (out/excitation.csv),
    and its fit with the defaults (out/plant.json, out/fit.png). Returns (the identified plant
    file's path, the terms against the truth, wall times s). With `reuse` an existing
    out/plant.json is kept."""
    log_path, plant_path = out / "excitation.csv", out / "plant.json"
    wall = {}
    if not (reuse and plant_path.is_file() and log_path.is_file()):
        t0 = time.perf_counter()
        pf_true = plantfile.load(true_path)
        design = excite.Excitation(duration=duration, seed=noise_seed).check()
        res = excite.simulate(design, params_dict(pf_true.params), params_dict(plant.PRESETS[BASE].params()),
                              pf_true.v_max, sensor=True, seed=noise_seed, virtual=True)
        if res["stopped"] != "done":
            raise RuntimeError(f"the excitation stopped early ({res['stopped']})")
        logs.write(log_path, res)
        wall["excite_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        pf, result, log = identify_mod.identify(log_path, BASE)
        plantfile.save(plant_path, pf)
        wall["fit_s"] = time.perf_counter() - t0
        if figure:
            figures.fit_figure(log, result, out / "fit.png", f"{log.path}: {log.samples} samples, {log.duration:.1f} s")
    pf = plantfile.load(plant_path)
    return str(plant_path), terms(pf, plantfile.load(true_path).params), wall


def terms(pf: plantfile.PlantFile, true: plant.PlantParams) -> dict:
    """Each identified term of plant file `pf` against the truth (the lumped terms of `true`; c and
    V_0: 0, the simulator has neither): value, std, unit, truth, error, relative error, z = error /
    std (errors in sigmas)."""
    truth = {**lumped(true), "c": 0.0, "V_0": 0.0}
    out = {}
    for name, e in pf.identified.items():
        err = e["value"] - truth[name]
        out[name] = {"value": e["value"], "std": e["std"], "unit": e["unit"], "truth": truth[name], "error": err,
                     "rel_error": err / truth[name] if truth[name] else None, "z": err / e["std"]}
    return out


def train_config(plant_path: str, episodes: int) -> dict:
    """The TrainConfig fields (dotted paths) of both trainings: the plant, the budget without early
    stopping, an evaluation every EVAL_EVERY episodes (or once at the end of a shorter budget)."""
    chunk = math.gcd(100, episodes)
    every = max(chunk, (min(EVAL_EVERY, episodes) // chunk) * chunk)
    return {"plant": plant_path, "episodes": episodes, "chunk": chunk, "eval_every": every,
            "stop.patience": episodes}


def training(name: str, plant_path: str, episodes: int, seeds: int, lr: float) -> launch.Training:
    """One of the trainings (REINFORCE-with-baseline, seeds 0..seeds-1) as launch.Training."""
    return launch.Training(f"identified/{name}", fields=train_config(plant_path, episodes), algos=("baseline",),
                           lrs=(lr,), seeds=seeds)


def evaluate_on(run_dir, true_path: str, seeds: int, runs: int = RUNS) -> dict:
    """Every seed's FL + compensator of `run_dir` on the true plant (the plant file `true_path`) in
    JAX, RUNS initial conditions of the evaluation's seed 0: {"per_ic": (seeds, runs) steady RMSE,
    "per_seed": the seeds' means, "mean_ci"}."""
    per_ic = []
    for i in range(seeds):
        res, _ = api.evaluate_checkpoint(run_dir, index=i, controllers=("fl_rl",), runs=runs, plant=true_path)
        per_ic.append(np.asarray(res["fl_rl"]["rmse_steady"], np.float64))
    per_seed = [float(np.mean(r)) for r in per_ic]
    return {"per_ic": np.stack(per_ic), "per_seed": per_seed, "mean_ci": mean_ci(per_seed)}


def evaluate_fl(run_dir, true_path: str, runs: int = RUNS) -> np.ndarray:
    """FL with Table 1's nominal model (the compensator off) on the true plant: steady RMSE per
    initial condition (the same conditions as evaluate_on)."""
    res, _ = api.evaluate_checkpoint(run_dir, index=0, controllers=("fl",), runs=runs, plant=true_path)
    return np.asarray(res["fl"]["rmse_steady"], np.float64)


def initial_conditions(true_path: str, runs: int) -> np.ndarray:
    """The evaluation's initial states (runs, 2), float64 (evaluate.draw_conditions of seed 0)."""
    x0s = evaluate.draw_conditions(evaluate.EvalConfig(runs=runs, plant=true_path))[0]
    return np.asarray(x0s, np.float64)


def steady_rmse(ctrl: deploy.Controller, x0, true: dict, duration: float = 60.0, after: float = 10.0) -> float:
    """deploy.simulate of `ctrl` on the plant `true` from x0: the steady RMSE (rad) on the fine
    grid, t >= after, as aerojax.evaluate measures it."""
    sim = deploy.simulate(ctrl, tuple(float(v) for v in x0), true, duration)
    err = sim["states"][:, 0] - ctrl.desired(sim["time"])[0]
    return float(np.sqrt(np.mean(err[sim["time"] >= after] ** 2)))


def deployed(run_dir, out: pathlib.Path, true: dict, x0s: np.ndarray, seeds: int) -> dict:
    """Step 6: export every seed of `run_dir` to out/policy_seed{i}.npz and run it with NumPy on
    the plant `true` from each of x0s: {"per_ic": (seeds, len(x0s)), "per_seed", "fl": FL nominal
    (compensate=False) per initial condition, "trained_on": the policy's recorded plant}."""
    per_ic, fl, trained_on = [], None, None
    for i in range(seeds):
        path = api.export_policy(run_dir, out / f"policy_seed{i}.npz", index=i)
        policy = deploy.load(path)
        trained_on = policy.meta["trained_on"]
        per_ic.append([steady_rmse(deploy.Controller(policy), x0, true) for x0 in x0s])
        if fl is None:
            fl = [steady_rmse(deploy.Controller(policy, compensate=False), x0, true) for x0 in x0s]
    per_ic = np.asarray(per_ic, np.float64)
    return {"per_ic": per_ic, "per_seed": per_ic.mean(1).tolist(), "fl": np.asarray(fl, np.float64),
            "trained_on": trained_on, "v_max": policy.meta["v_max"]}


def verdicts(ident: dict, fl: np.ndarray, rl_id: list, rl_true: list) -> dict:
    """CRITERION on the measured figures."""
    fl_mean = float(np.mean(fl))
    ratio = [a / b for a, b in zip(rl_id, rl_true)]
    return {"identified_within_3_sigma": bool(all(abs(t["z"]) < Z_MAX for t in ident.values())),
            "beats_fl": bool(all(r < BEAT * fl_mean for r in rl_id)),
            "cut_of_fl_per_seed": [1.0 - r / fl_mean for r in rl_id],
            "close_to_true": bool(all(r <= CLOSE for r in ratio)), "ratio_per_seed": ratio}


def _json(x):
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def run(episodes: int = EPISODES, seeds: int = SEEDS, lr: float = LR, runs: int = RUNS,
        deploy_runs: int = DEPLOY_RUNS, out: pathlib.Path = OUT, reuse: bool = False, prior: bool = True,
        duration: float = DURATION, noise_seed: int = NOISE_SEED, figure: bool = True, log=print) -> dict:
    """The whole road (module docstring), measured: the results document."""
    t_all = time.perf_counter()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    true_path = write_true(out / "true.json")
    plant_path, ident, wall = identify(out, true_path, duration, noise_seed, figure, reuse)
    for name, t in ident.items():
        log(f"[identified] {name} = {t['value']:.6g} +- {t['std']:.2g} {t['unit']} (truth {t['truth']:.6g}: "
            f"{t['z']:+.2f} sigma)")
    trains = {"identified": training("identified", plant_path, episodes, seeds, lr),
              "true": training("true", true_path, episodes, seeds, lr)}
    if prior:
        trains["prior"] = training("prior", "aero2", episodes, seeds, lr)
    dirs = {k: out / k for k in trains}
    for k, t in trains.items():
        wall[f"train_{k}_s"] = launch.train(t, dirs[k], reuse=reuse, log=lambda line: log(f"[identified] {line}"))
    t0 = time.perf_counter()
    fl = evaluate_fl(dirs["true"], true_path, runs)
    ev = {k: evaluate_on(d, true_path, seeds, runs) for k, d in dirs.items()}
    wall["evaluate_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    true = params_dict(plantfile.load(true_path).params)
    x0s = initial_conditions(true_path, runs)[:deploy_runs]
    dep = deployed(dirs["identified"], out, true, x0s, seeds)
    wall["deploy_s"] = time.perf_counter() - t0
    jax_id = ev["identified"]["per_ic"][:, :deploy_runs]
    rl_id, rl_true = ev["identified"]["per_seed"], ev["true"]["per_seed"]
    doc = {
        "what": "end to end in simulation (issue 35 item 6): excite -> log -> identify -> train on the plant file -> "
                "export -> deploy.simulate on the true plant",
        "criterion": CRITERION,
        "true_plant": {**params_dict(TRUE), "v_max": V_MAX, **lumped(TRUE)},
        "presets": {**{k: lumped(p.params()) for k, p in plant.PRESETS.items()},
                    "controller (Table 1)": lumped(plant.nominal_plant())},
        "identification": {"sensor": {"counts_per_rev": 2880, "rate_noise_rad_s": 0.02, "seed": noise_seed},
                           "excitation_s": duration, "terms": ident,
                           "plant_file": {**params_dict(plantfile.load(plant_path).params),
                                          **lumped(plantfile.load(plant_path).params)},
                           "note": "I_p, M_b, D_t of the plant file are the aero2 preset's (not identified), so its "
                                   "D_m and K_v are the truth's times 0.0232 / 0.0245; the simulation depends on "
                                   "omega0_sq and b alone, which is what is compared",
                           "source": {k: plantfile.load(plant_path).source[k] for k in
                                      ("noise", "rms_residual", "residual_lag1", "segments", "converged")}},
        "training": {"algo": "baseline", "lr": lr, "seeds": list(range(seeds)), "episodes": episodes,
                     "fields": {k: v for k, v in train_config("PLANT", episodes).items() if k != "plant"},
                     "early_stopping": "off (patience = budget)", "lr_schedule": "linear decay to 0 over the budget"},
        "evaluation": {"plant": "the true plant (true.json)", "runs": runs, "seed": 0, "steady_after_s": 10.0,
                       "reference": "pi/4 sin(pi t / 5)", "v_max": V_MAX, "in": "JAX, api.evaluate_checkpoint"},
        "rmse_steady": {
            "fl": {"mean_ci_over_ics": mean_ci(fl), "note": "FL with Table 1's nominal model, the compensator off; "
                                                            "no seed"},
            **{f"fl_rl_{k}": {"per_seed": e["per_seed"], "mean_ci": e["mean_ci"]} for k, e in ev.items()},
            "identified_vs_true": {"ratio_gmean_ci": ratio_ci(rl_id, rl_true), "diff_ci": paired_diff(rl_id, rl_true)},
        },
        "deployed": {"runs": int(len(x0s)), "per_seed": dep["per_seed"], "fl_mean": float(np.mean(dep["fl"])),
                     "max_rel_diff_vs_jax": float(np.max(np.abs(dep["per_ic"] / jax_id - 1.0))),
                     "fl_max_rel_diff_vs_jax": float(np.max(np.abs(dep["fl"] / fl[:deploy_runs] - 1.0))),
                     "trained_on": dep["trained_on"], "v_max": dep["v_max"]},
        "verdicts": {**verdicts(ident, fl, rl_id, rl_true),
                     "deployed_agrees": bool(np.all(np.abs(dep["per_ic"] / jax_id - 1.0) <= DEPLOY_RTOL))},
        "machine": reproduce.machine(), "jax": jax.__version__,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "wall_s": {**{k: round(v, 1) for k, v in wall.items()}, "total_s": round(time.perf_counter() - t_all, 1)},
        "runs_dir": str(out.relative_to(paths.HERE.parent)) if out.is_relative_to(paths.HERE.parent) else str(out),
    }
    if "prior" in ev:
        doc["rmse_steady"]["prior_vs_identified"] = {"ratio_gmean_ci": ratio_ci(ev["prior"]["per_seed"], rl_id)}
    return _json(doc)


def main(argv=None) -> int:
    """Run the road at the given budget and write RESULT."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=EPISODES, help=f"training budget per run (default {EPISODES})")
    p.add_argument("--seeds", type=int, default=SEEDS, help=f"seeds per training (default {SEEDS})")
    p.add_argument("--lr", type=float, default=LR, help=f"initial learning rate (default {LR:g})")
    p.add_argument("--runs", type=int, default=RUNS, help=f"evaluation initial conditions (default {RUNS})")
    p.add_argument("--deploy-runs", type=int, default=DEPLOY_RUNS,
                   help=f"initial conditions of the NumPy deployment check (default {DEPLOY_RUNS})")
    p.add_argument("--reuse", action="store_true", help="keep the identification and complete trainings in "
                                                        f"{OUT}")
    p.add_argument("--no-prior", action="store_true", help="leave out the training on the aero2 preset (no "
                                                           "identification)")
    p.add_argument("--out", default=str(RESULT), help=f"results file (default {RESULT})")
    args = p.parse_args(argv)
    api.setup()
    doc = run(args.episodes, args.seeds, args.lr, args.runs, min(args.deploy_runs, args.runs), reuse=args.reuse,
              prior=not args.no_prior)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    r = doc["rmse_steady"]
    line = ", ".join(f"{k} {v['mean_ci'][0]:.4f} [{v['mean_ci'][1]:.4f}, {v['mean_ci'][2]:.4f}]"
                     for k, v in r.items() if k.startswith("fl_rl"))
    print(f"[identified] steady RMSE on the true plant: FL {r['fl']['mean_ci_over_ics'][0]:.4f}, {line} rad; "
          f"verdicts {doc['verdicts']}; {doc['wall_s']['total_s']:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
