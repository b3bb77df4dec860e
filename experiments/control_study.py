"""The control engineer's questions, measured: part of `make reproduce` (alone: `python -m
experiments.control_study [--reuse]`, then `python -m experiments.report`), results in
experiments/results/control.json, rendered into REPORT.md by experiments/report/control.py.

Trainings: experiments/studies.py CONTROL, into experiments/runs/control/NAME (robust training
over param_spread {0, 0.2}; the readings of the reward's scale, scale_deg, scale_steps and
scale_both, whose rad/s and seconds reading is the paper study's `paper`; the control periods
0.05 and 0.2 s, dt005 and dt02, whose 0.1 s is `full`; the collapse on 20 seeds, collapse_vs and
collapse_vst, analysed by experiments/analysis.py).

Measurements (each with what it varies over):
1. `classical`: under every condition of section 5 (controllers.CONDITIONS) the paired
   comparison of FL + RL (reproduce's `full`, lr 1e-4, 5 seeds) with FL + integral action (a PI on
   eta, aerojax/baselines.py): per seed the mean over the 100 initial conditions of RL's steady
   RMSE minus PI's (the same conditions), the paired bootstrap interval of that difference over
   seeds, and the verdict by the stated criterion (CRITERION).
2. `transients`, `stability`: on the paper's set-up and with the injected disturbance, every
   controller's transient metrics (aerojax/transients.py) and the evidence for (16)-(18)
   (aerojax/stability.py): medians with [min, max] over the 100 initial conditions (FL + RL: over
   its 5 seeds x 100 conditions).
3. `robust`: the robust-trained and the nominal-trained compensator at S = 0, 0.1, 0.2, 0.3: per
   plant (100 plants per S, the same for both) the difference of steady RMSE averaged over seeds,
   with its bootstrap interval over plants, and per seed the count of plants on which each is
   worse than FL.
4. `readings`: the stop episodes each reading of the reward's scale gives at delta = 500, against
   the paper's (READING_CRITERION).
5. `sampling`: FL, FL + PI and FL + RL trained at that period, at control periods 0.05, 0.1, 0.2 s.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np

from aerojax import api, compensators, env, evaluate, feasibility, rundir, stability, transients
from experiments import controllers, launch, paths, studies
from experiments.stats.intervals import finite_median_range, mean_ci, paired_diff

CLASSICAL = ("fl", "fl_int", "fl_oracle", "fl_lam", "fl_smc", "fl_eso")
CRITERION = ("FL + RL beats FL + PI under a condition when the paired 95 % bootstrap interval over seeds of "
             "(RL's steady RMSE - PI's), each seed's mean over the same 100 initial conditions, lies below 0; "
             "PI beats RL when it lies above 0; otherwise neither is shown better")
READING_CRITERION = ("a reading reproduces the paper's stop episodes when every REINFORCE-with-baseline run at lr "
                     "1e-4 stops within [1,500, 4,000] episodes (the paper: about 2,500) and every REINFORCE run "
                     "at lr 1e-5 trains past 15,000 episodes (the paper: not converged after 15,000)")
READINGS = {"eta in rad/s, t in s": "paper", "eta in deg/s": "control/scale_deg",
            "t in control steps": "control/scale_steps", "eta in deg/s, t in steps": "control/scale_both"}
EFFORT = ("rms_voltage", "max_abs_voltage", "rms_voltage_increment")
"""The effort beside accuracy in measurement 1: RMS voltage, peak |V| (each run's max) and RMS voltage
increment (V per control period, the chatter), each as mean_ci (classical: over the initial conditions;
FL + RL: over its seeds' means)."""
SPREADS = (0.0, 0.1, 0.2, 0.3)
PERIODS = {0.05: ("control/dt005", 5), 0.1: ("full", 10), 0.2: ("control/dt02", 20)}


NEEDED = [t for t in studies.PAPER if t.name in ("paper", "full")] + \
    [t for t in studies.CONTROL if not t.name.startswith("control/collapse")]
"""The trainings analyse() reads: the paper study's `paper` (the literal protocol, for the readings)
and `full` (FL + RL), and the control study's but the collapse runs (experiments/analysis.py reads
those, in `make reproduce`)."""


def _seeds(d: pathlib.Path, algo="baseline", lr=1e-4, **setting) -> list[int]:
    """Indices of the runs of (algo, lr) with the grid values `setting` in the run directory d."""
    _, specs, _, _ = rundir.read_config(d)
    return [i for i, r in enumerate(specs)
            if r["algo"] == algo and r["lr"] == lr and all(r.get(k, 0.0) == v for k, v in setting.items())]


def _policies(d: pathlib.Path, **kw) -> list:
    """(mean_fn, actor params) of every run _seeds(d, **kw) picks."""
    return [evaluate.load_policy(d, i)[:2] for i in _seeds(d, **kw)]


def _log(msg: str) -> None:
    print(f"[control] {msg}", flush=True)


def classical(runs_dir: pathlib.Path, conditions: dict, runs: int = 100) -> list[dict]:
    """Measurement 1, with every classical controller's steady RMSE (median [min, max] over the
    initial conditions) beside it, the effort (EFFORT, with intervals) and the condition's feasibility
    (aerojax.feasibility: the voltage the true plant needs to follow the nominal reference, with the
    disturbance's worst case where the condition injects one, against its limit)."""
    rl_pols = _policies(runs_dir / "full")
    rows = []
    for name, cond in conditions.items():
        t0 = time.perf_counter()
        cfg = evaluate.EvalConfig(runs=runs, **cond)
        params = evaluate.env_params(cfg)
        ctrl, designs = compensators.build(CLASSICAL, params)
        res = evaluate.evaluate(cfg, ctrl, params)
        rl = [evaluate.evaluate(cfg, {"fl_rl": p}, params)["fl_rl"] for p in rl_pols]
        pi = res["fl_int"]["rmse_steady"]
        diffs = np.array([r["rmse_steady"].mean() - pi.mean() for r in rl])
        d, lo, hi = paired_diff(np.array([r["rmse_steady"].mean() for r in rl]), np.full(len(rl), pi.mean()))
        verdict = "FL + RL better" if hi < 0 else "FL + PI better" if lo > 0 else "no clear difference"
        feas = feasibility.assess(params, spread=0.0, disturbance=cfg.disturbance_range if cfg.disturbance else None)
        effort = {c: {m: mean_ci(np.asarray(res[c][m], np.float64)) for m in EFFORT} for c in CLASSICAL}
        effort["fl_rl"] = {m: mean_ci([float(np.mean(r[m])) for r in rl]) for m in EFFORT}
        rows.append({"condition": name, "designs": {k: v for k, v in designs.items() if k != "fl_lam"} |
                     {"fl_lam": {"lam": designs["fl_lam"]["lam"]}},
                     "feasibility": feas.to_dict(),
                     "rmse_steady": {c: finite_median_range(res[c]["rmse_steady"]) for c in CLASSICAL} |
                     {"fl_rl": finite_median_range(np.concatenate([r["rmse_steady"] for r in rl]))},
                     "rms_voltage": {c: finite_median_range(res[c]["rms_voltage"]) for c in CLASSICAL} |
                     {"fl_rl": finite_median_range(np.concatenate([r["rms_voltage"] for r in rl]))},
                     "effort": effort,
                     "rl_minus_pi": [d, lo, hi], "rl_minus_pi_per_seed": diffs.tolist(),
                     "rl_over_pi": float(np.mean([r["rmse_steady"].mean() for r in rl]) / pi.mean()),
                     "verdict": verdict, "seeds": len(rl)})
        _log(f"classical: {name} ({time.perf_counter() - t0:.1f} s)")
    return rows


def transient_and_stability(runs_dir: pathlib.Path, runs: int = 100) -> dict:
    """Measurement 2."""
    rl_pols = _policies(runs_dir / "full")
    out = {}
    for label, cond in (("paper (Table 1)", {}), ("disturbance", {"disturbance": True})):
        cfg = evaluate.EvalConfig(runs=runs, **cond)
        params = evaluate.env_params(cfg)
        ctrl, _ = compensators.build(CLASSICAL, params)
        res = evaluate.evaluate(cfg, ctrl, params)
        rl = [evaluate.evaluate(cfg, {"fl_rl": p}, params)["fl_rl"] for p in rl_pols]
        res["fl_rl"] = {k: np.concatenate([r[k] for r in rl]) for k in (*transients.NAMES, *stability.NAMES)}
        out[label] = {c: {k: finite_median_range(res[c][k]) for k in (*transients.NAMES, *stability.NAMES)} for c in res}
        for c in res:  # the 0/1 outcomes as counts [k, n] (the report's exact binomial intervals need them)
            for k in ("settled_5", "settled_2"):
                x = np.asarray(res[c][k], np.float64)
                out[label][c][f"{k}_count"] = [int(np.sum(x > 0.5)), int(x.size)]
        _log(f"transients and stability: {label}")
    return out


def robust(runs_dir: pathlib.Path, runs: int = 100) -> list[dict]:
    """Measurement 3."""
    d = runs_dir / "control" / "robust"
    nominal, robust_ = _policies(d, param_spread=0.0), _policies(d, param_spread=0.2)
    rows = []
    for s in SPREADS:
        cfg = evaluate.EvalConfig(runs=runs, param_spread=s)
        params = evaluate.env_params(cfg)
        fl = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None)}, params)["fl"]["rmse_steady"]
        per = {}
        for label, pols in (("nominal", nominal), ("robust", robust_)):
            per[label] = np.stack([evaluate.evaluate(cfg, {"x": p}, params)["x"]["rmse_steady"] for p in pols])
        diff = per["robust"].mean(0) - per["nominal"].mean(0)  # per plant, averaged over seeds
        rows.append({"param_spread": s, "fl": finite_median_range(fl),
                     **{label: finite_median_range(v.mean(0)) for label, v in per.items()},
                     "robust_minus_nominal": mean_ci(diff),
                     "worse_than_fl": {label: [int((v[k] > fl).sum()) for k in range(len(v))] for label, v in per.items()},
                     "plants": runs, "seeds": {label: len(v) for label, v in per.items()}})
        _log(f"robust: spread {s:g}")
    return rows


def readings(runs_dir: pathlib.Path) -> list[dict]:
    """Measurement 4: stop episodes per (algorithm, lr) of each reading."""
    rows = []
    for label, sub in READINGS.items():
        d = runs_dir / sub
        if not rundir.is_finished(d):
            rows.append({"reading": label, "missing": str(d)})
            continue
        summ = rundir.read_summaries(d)
        seeds = 2 if sub.startswith("control/") else None
        stops = {}
        for s in summ:
            if seeds is not None and s["seed"] >= seeds:
                continue
            stops.setdefault(f"{s['algo']} {s['lr']:g}", []).append(s["stop_episode"] or 20000)
        base = stops.get("baseline 0.0001", [])
        rein = stops.get("reinforce 1e-05", [])
        ok = bool(base and rein and all(1500 <= e <= 4000 for e in base) and all(e > 15000 for e in rein))
        rows.append({"reading": label, "stops": stops, "reproduces": ok})
    return rows


def sampling(runs_dir: pathlib.Path, runs: int = 100) -> list[dict]:
    """Measurement 5."""
    rows = []
    for dt, (sub, substeps) in PERIODS.items():
        spec = env.EpisodeSpec(control_dt=dt, substeps=substeps)
        cfg = evaluate.EvalConfig(runs=runs, spec=spec)
        params = evaluate.env_params(cfg)
        ctrl, designs = compensators.build(("fl", "fl_int"), params)
        res = evaluate.evaluate(cfg, ctrl, params)
        rl = [evaluate.evaluate(cfg, {"x": p}, params)["x"]["rmse_steady"] for p in _policies(runs_dir / sub)]
        rows.append({"control_dt": dt, "fl": finite_median_range(res["fl"]["rmse_steady"]), "fl_int": finite_median_range(res["fl_int"]["rmse_steady"]),
                     "fl_int_gains": designs["fl_int"], "fl_rl": finite_median_range(np.concatenate(rl)) if rl else None,
                     "fl_rl_per_seed": [float(r.mean()) for r in rl], "trained_in": sub})
        _log(f"sampling: control period {dt:g} s")
    return rows


def analyse(runs_dir: pathlib.Path, conditions: dict) -> dict:
    """Every measurement, each with its wall time (s)."""
    doc, timing = {}, {}
    for key, fn in (("classical", lambda: classical(runs_dir, conditions)),
                    ("transients_stability", lambda: transient_and_stability(runs_dir)),
                    ("robust", lambda: robust(runs_dir)), ("readings", lambda: readings(runs_dir)),
                    ("sampling", lambda: sampling(runs_dir))):
        t0 = time.perf_counter()
        doc[key] = fn()
        timing[key] = time.perf_counter() - t0
        _log(f"{key} measured in {timing[key]:.0f} s")
    doc["timing_s"] = timing
    doc["criteria"] = {"classical": CRITERION, "readings": READING_CRITERION}
    return doc


def main(argv=None) -> int:
    """Train what is missing (NEEDED, launch.train_all), measure, write
    results/control.json and merge it into results/results.json as "control" (render REPORT.md
    with `python -m experiments.report`). The trainings and the measurements share this process:
    the evaluations are vmapped on one device, so the CPU devices the trainings shard over do not
    change them (checked: bit-identical with 1 and 8 devices)."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reuse", action="store_true", help="reuse complete training outputs in experiments/runs")
    args = p.parse_args(argv)
    api.setup()
    wall = launch.train_all(NEEDED, paths.RUNS, args.reuse)
    doc = analyse(paths.RUNS, controllers.CONDITIONS)
    doc["timing_s"]["train"] = {name.removeprefix("control/"): s for name, s in wall.items()}
    paths.RESULTS.mkdir(parents=True, exist_ok=True)
    (paths.RESULTS / "control.json").write_text(json.dumps(doc, indent=1))
    main_doc = paths.RESULTS / "results.json"
    if main_doc.is_file():
        full = json.loads(main_doc.read_text())
        full["control"] = doc
        main_doc.write_text(json.dumps(full, indent=1))
    _log(f"wrote {paths.RESULTS}/control.json" + (" and its part of results.json (render REPORT.md: python -m "
                                                  "experiments.report)" if main_doc.is_file() else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
