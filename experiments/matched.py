"""Does learning pay? Every learned compensator trained under the condition it is scored on (issue 34).

    make matched   (python -m experiments.matched [--reuse] [--runs 100]: trains, measures, writes results/matched.json)
    python -m experiments.report                              # renders REPORT.md

The conditions are section 8's (experiments/controllers.py), each written ONCE as TrainConfig /
EvalConfig fields by dotted path (the two share the names plant, v_max, sensor.*, param_spread and
disturbance): the training under a condition sees it as a randomised family (the disturbance
drawn per training episode from the evaluation's range, never the evaluation's signal; a new
plant within +-20 % per episode; the sensor model with its noise; the preset; the limit), and the
evaluation scores it on 100 initial conditions of seed 0 (the evaluation's own disturbances and
plants). Feasibility comes first (aerojax.feasibility on the evaluation's environment with the
nominal reference and, where the condition injects one, the disturbance's worst case): a condition
whose reference needs more than its voltage limit is marked infeasible, trains nothing and is left
out of every tally; "aero2 at +-18 V" is the feasible limited condition added in their place.

Per feasible condition: three learned rows, REINFORCE-with-baseline at lr LR, SEEDS seeds, BUDGET
episodes without stopping, trained into experiments/runs/matched/CONDITION/VARIANT: `fl_rl` (the
paper's compensator of s), `fl_rl_int` (`--integral-input`: the integral of eta as a fifth input)
and `fl_rl_hybrid` (`--base fl_int`: learned on top of FL + PI); and the classical rows designed for
that condition by their written rules (aerojax/baselines.py, aerojax/compensators.py): FL, FL + PI,
FL + SMC, FL + ESO, FL with lambda retuned, and FL with the true model (the oracle: FL with the true
plant as its model, not a floor: a compensator may go below it). Every row under a condition runs
in the same environment (the same voltage limit for all). Per row: steady RMSE (rad), RMS voltage,
peak voltage, RMS voltage increment (V per period), saturated fraction; classical rows the mean with
its 95 % bootstrap interval over the 100 initial conditions, learned rows the mean over seeds of
each seed's 100-run mean with the 95 % bootstrap interval over seeds. The verdicts follow CRITERION,
stated before any number.

BUDGET is 10,000 episodes, half the paper's horizon (a choice of cost: 21 trainings of 5 runs; the
learning-rate schedule decays over the budget); the train-on-Table-1 table of section 8 (20,000
episodes) stays as the generalisation row beside it (trained under Table 1, scored under each).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import numpy as np

from aerojax import api, baselines, compensators, evaluate, feasibility, fields, margins, memory, stability
from experiments import launch, paths, reproduce
from experiments.stats.exact import sign_test
from experiments.stats.intervals import finite_median_range, mean_ci, paired_diff

LR = 1e-4
SEEDS = 5
BUDGET = 10_000
TRAIN_BASE = {"episodes": BUDGET, "stop.patience": BUDGET, "eval_every": 500}
"""Every matched training: the budget without stopping (patience = budget), evaluated every 500."""

SENSOR = {"sensor.enabled": True}
DIFFERENCE = {"sensor.enabled": True, "sensor.rate": "difference"}


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition: `key` (its directory), `label` (section 8's name), `fields` (TrainConfig and
    EvalConfig fields by dotted path: the training's family and the evaluation's condition)."""

    key: str
    label: str
    fields: dict


CONDITIONS = (
    Condition("paper", "paper (Table 1)", {}),
    Condition("disturbance", "disturbance", {"disturbance": True}),
    Condition("spread", "parameter spread 0.2", {"param_spread": 0.2}),
    Condition("v24", "+-24 V", {"v_max": 24.0}),
    Condition("v18", "+-18 V", {"v_max": 18.0}),
    Condition("sensor_rate", "sensor, measured rate", SENSOR),
    Condition("sensor_diff", "sensor, difference", DIFFERENCE),
    Condition("aero2", "aero2 (+-24 V)", {"plant": "aero2"}),
    Condition("aero2_v18", "aero2 at +-18 V", {"plant": "aero2", "v_max": 18.0}),
    Condition("aero2_device", "aero2 + disturbance + sensor", {"plant": "aero2", "disturbance": True, **SENSOR}),
)
VARIANTS = {"fl_rl": {}, "fl_rl_int": {"net.integral_input": True}, "fl_rl_hybrid": {"base": "fl_int"}}
"""The learned rows: the paper's compensator, with the integral of eta as an input, on top of FL + PI."""
CLASSICAL = ("fl", "fl_int", "fl_smc", "fl_eso", "fl_lam", "fl_oracle")
METRICS = ("rmse_steady", "rms_voltage", "max_abs_voltage", "rms_voltage_increment", "saturation_fraction")
STABILITY = ("eta_bound_ratio", "eta_bound_ratio_hold", "hold_residual_sup")
"""(16)-(18) along each run (aerojax/stability.py): sup|eta| lam / epsilon, the same with the hold's
residual, sup|eta| lam / (epsilon + sup|r|) (<= 1 is what (18) predicts with the hold), and sup|r|."""
LABELS = {"fl": "FL", "fl_int": "FL + PI", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO", "fl_lam": "FL, lambda retuned",
          "fl_oracle": "FL, true model", "fl_rl": "FL + RL", "fl_rl_int": "FL + RL, integral input",
          "fl_rl_hybrid": "FL + PI + RL (hybrid)"}

CRITERION = (
    "Against FL + PI under each feasible condition, on the same 100 initial conditions. A learned row (n seeds) "
    "is *better* when every seed's mean steady RMSE over the 100 conditions is below FL + PI's mean, *worse* "
    "when every seed's is above, otherwise *mixed*; with 5 seeds all agreeing the exact two-sided sign test gives "
    "p = 0.0625, so no verdict is called significant: 'all n seeds agree' is what it says. *At no more peak "
    "voltage* when every seed's mean peak |V| is at most FL + PI's. A classical row (one design, no seeds) is "
    "better (worse) when the paired 95 % bootstrap interval over the 100 initial conditions of its steady RMSE "
    "minus FL + PI's lies below (above) 0. The goal: one learned row better than FL + PI at no more peak voltage "
    "under every feasible condition.")


def eval_config(c: Condition, runs: int = 100) -> evaluate.EvalConfig:
    """The evaluation of condition c: EvalConfig(runs) with c's fields."""
    cfg = evaluate.EvalConfig(runs=runs)
    for path, value in c.fields.items():
        cfg = fields.replace(cfg, path, value)
    return cfg


def explicit(c: Condition) -> set:
    """The environment paths condition c sets (they override nothing: the evaluation has no checkpoint)."""
    return {p for p in evaluate.ENV_PATHS if p in c.fields}


def assess(c: Condition) -> dict:
    """Feasibility of condition c (aerojax.feasibility.assess on its evaluation environment with the
    nominal reference, and the disturbance's worst case where c injects one), as a dict."""
    cfg = eval_config(c)
    params = evaluate.env_params(cfg, explicit=explicit(c))
    rng = cfg.disturbance_range if cfg.disturbance else None
    return feasibility.assess(params, spread=0.0, disturbance=rng).to_dict()


def trainings(conditions=CONDITIONS) -> list[launch.Training]:
    """The learned rows' trainings of the feasible conditions, as data (launch.Training)."""
    return [launch.Training(f"matched/{c.key}/{v}", fields={**TRAIN_BASE, **c.fields, **VARIANTS[v]},
                            algos=("baseline",), lrs=(LR,), seeds=SEEDS)
            for c in conditions if assess(c)["feasible"] for v in VARIANTS]


def _metrics(res: dict) -> dict:
    return {m: np.asarray(res[m], np.float64) for m in (*METRICS, *STABILITY)}


def _stability(runs: dict) -> dict:
    """Per STABILITY name, [median, min, max] over the runs given (a learned row's seeds pooled)."""
    return {m: finite_median_range(runs[m]) for m in STABILITY}


def verdict_learned(per_seed_rmse, per_seed_peak, pi_rmse: float, pi_peak: float) -> dict:
    """CRITERION for a learned row: its per-seed means against FL + PI's means."""
    diffs = np.asarray(per_seed_rmse, np.float64) - pi_rmse
    sign = sign_test(diffs)
    word = "better" if np.all(diffs < 0) else "worse" if np.all(diffs > 0) else "mixed"
    return {"verdict": word, "seeds": len(diffs), "below_pi": int(np.sum(diffs < 0)), "sign_test": sign,
            "no_more_peak": bool(np.all(np.asarray(per_seed_peak, np.float64) <= pi_peak))}


def verdict_classical(rmse: np.ndarray, pi_rmse: np.ndarray) -> dict:
    """CRITERION for a classical row: the paired bootstrap interval over the initial conditions."""
    d = paired_diff(rmse, pi_rmse)
    return {"verdict": "better" if d[2] < 0 else "worse" if d[1] > 0 else "not distinguishable",
            "diff_vs_pi": d}


def measure_condition(c: Condition, runs_dir: pathlib.Path, runs: int = 100) -> dict:
    """One condition's rows, feasibility first."""
    feas = assess(c)
    cfg = eval_config(c, runs)
    params = evaluate.env_params(cfg, explicit=explicit(c))
    controllers, designs = compensators.build(CLASSICAL, params)
    res = {k: _metrics(v) for k, v in evaluate.evaluate(cfg, controllers, params).items()}
    rows = {k: {**{m: mean_ci(v[m]) for m in METRICS}, "stability": _stability(v)} for k, v in res.items()}
    pi = res["fl_int"]
    for k in CLASSICAL:
        if k != "fl_int":
            rows[k]["vs_pi"] = verdict_classical(res[k]["rmse_steady"], pi["rmse_steady"])
    for v in VARIANTS:
        d = runs_dir / "matched" / c.key / v
        if not feas["feasible"] or not (d / "runs.json").is_file():
            continue
        per_seed, pooled = [], {m: [] for m in STABILITY}
        for i in range(len(api.read(d).runs)):
            fn, p, _ = evaluate.load_policy(d, i)
            r = _metrics(evaluate.evaluate(cfg, {v: (fn, memory.deployed(p, params.v_max))}, params)[v])
            per_seed.append({m: float(np.mean(r[m])) for m in METRICS})
            for m in STABILITY:
                pooled[m].extend(r[m].tolist())
        rows[v] = {m: mean_ci([s[m] for s in per_seed]) for m in METRICS}
        rows[v]["stability"] = _stability(pooled)
        rows[v]["per_seed"] = {m: [s[m] for s in per_seed] for m in METRICS}
        rows[v]["vs_pi"] = verdict_learned(rows[v]["per_seed"]["rmse_steady"], rows[v]["per_seed"]["max_abs_voltage"],
                                           float(np.mean(pi["rmse_steady"])), float(np.mean(pi["max_abs_voltage"])))
    return {"key": c.key, "condition": c.label, "fields": c.fields, "feasibility": feas, "designs": designs,
            "a_priori": a_priori(params, cfg), "margins": loop_margins(params, designs), "rows": rows}


def loop_margins(params, designs: dict) -> dict:
    """Discrete margins (aerojax.margins, at alpha = 0) of the linear designs under the condition,
    FL, FL + PI (its design here, and the pole placement's first rung, the PI of section 8) and FL +
    ESO, each with the condition's rate filter, on the true
    (simulated) plant and on the controller's own model: {design: {"true" | "nominal": {stable,
    spectral_radius, gain_margin_db, phase_margin_deg, delay_margin_s}}}."""
    pi, eso = designs["fl_int"], designs["fl_eso"]
    lam, dt, nominal = float(params.controller.lam), params.timing.control_dt, params.controller.nominal
    p0 = 0.5 / dt  # the pole placement's first rung: the PI of section 8, before the rule checked its loop
    comps = {"fl": None, "fl_int": margins.PI(pi["k_p"], pi["k_i"]), "fl_int_first": margins.PI(max(2 * p0 - lam, 0.0),
                                                                                              p0 * p0),
             "fl_eso": margins.ESO(eso["omega_o"])}
    out = {}
    for name, comp in comps.items():
        out[name] = {}
        for model, true in (("true", params.plant), ("nominal", nominal)):
            m = margins.margins(margins.sampled_loop(true, nominal, lam, dt, comp, params.sensor))
            out[name][model] = {k: getattr(m, k) for k in ("stable", "spectral_radius", "gain_margin_db",
                                                           "phase_margin_deg", "delay_margin_s")}
    return out


def a_priori(params, cfg: evaluate.EvalConfig) -> dict:
    """The paper's a-priori bound (stability.a_priori_bound) under the condition, for FL alone and
    for a learned compensator (|d_hat| <= the networks' mean bound), as dicts."""
    v_bound = baselines.V_BOUND if params.v_max is None else min(baselines.V_BOUND, params.v_max)
    d_ext = 1.5 * cfg.disturbance_range.A_d_max if cfg.disturbance else 0.0
    out = {}
    for name, bound in (("fl", 0.0), ("learned", api.TrainConfig().net.mean_bound)):
        b = stability.a_priori_bound(params.plant, params.controller.nominal, float(params.controller.lam), v_bound,
                                     bound, d_ext)
        out[name] = dataclasses.asdict(b)
    return out


def goal(conditions: list[dict]) -> dict:
    """Which learned rows are better than FL + PI at no more peak voltage under every feasible condition."""
    feasible = [c for c in conditions if c["feasibility"]["feasible"]]
    out = {}
    for v in VARIANTS:
        ok = [c["key"] for c in feasible if v in c["rows"] and c["rows"][v]["vs_pi"]["verdict"] == "better"
              and c["rows"][v]["vs_pi"]["no_more_peak"]]
        out[v] = {"met": len(ok) == len(feasible) and bool(feasible), "conditions_met": ok,
                  "conditions_missed": [c["key"] for c in feasible if c["key"] not in ok],
                  "not_trained": [c["key"] for c in feasible if v not in c["rows"]]}
    return out


def _policies(runs_dir: pathlib.Path, c: Condition, v: str) -> list:
    """(mean_fn, params) of every seed of variant v trained under condition c ([] when not trained)."""
    d = runs_dir / "matched" / c.key / v
    if not (d / "runs.json").is_file():
        return []
    return [evaluate.load_policy(d, i)[:2] for i in range(len(api.read(d).runs))]


def generalisation(runs_dir: pathlib.Path, runs: int = 100, log=print, conditions=CONDITIONS) -> dict:
    """The generalisation matrix (issue 34): every learned row trained under a feasible condition X
    (the matched trainings) scored under every feasible condition Y, on Y's 100 initial conditions.
    Per (variant, X, Y): the mean over seeds of each seed's mean steady RMSE, peak |V| and RMS voltage
    increment, each with its 95 % bootstrap interval over the seeds, and the verdict of CRITERION
    against FL + PI designed for Y; per Y, FL + PI's means. The diagonal (X = Y) is the matched table's
    row. A compensator is evaluated as it was trained (the hybrid's PI gains are X's) in Y's environment,
    its integrator's anti-windup at Y's voltage limit, the limit it is clipped to there."""
    feasible = [c for c in conditions if assess(c)["feasible"]]
    pols = {(v, x.key): _policies(runs_dir, x, v) for v in VARIANTS for x in feasible}
    cells = {v: {x.key: {} for x in feasible} for v in VARIANTS}
    pi_ref = {}
    for y in feasible:
        t0 = time.perf_counter()
        cfg = eval_config(y, runs)
        params = evaluate.env_params(cfg, explicit=explicit(y))
        ctrl, _ = compensators.build(("fl_int",), params)
        pi = _metrics(evaluate.evaluate(cfg, ctrl, params)["fl_int"])
        pi_ref[y.key] = {m: float(np.mean(pi[m])) for m in METRICS}
        for (v, x), ps in pols.items():
            if not ps:
                continue
            per_seed = []
            for fn, p in ps:  # with memory, the integrator holds at Y's limit (memory.at_limit)
                r = _metrics(evaluate.evaluate(cfg, {v: (fn, memory.deployed(p, params.v_max))}, params)[v])
                per_seed.append({m: float(np.mean(r[m])) for m in METRICS})
            col = {m: [s[m] for s in per_seed] for m in METRICS}
            cells[v][x][y.key] = {"rmse_steady": mean_ci(col["rmse_steady"]),
                                  "max_abs_voltage": mean_ci(col["max_abs_voltage"]),
                                  "rms_voltage_increment": mean_ci(col["rms_voltage_increment"]),
                                  "per_seed": col,
                                  "vs_pi": verdict_learned(col["rmse_steady"], col["max_abs_voltage"],
                                                           pi_ref[y.key]["rmse_steady"],
                                                           pi_ref[y.key]["max_abs_voltage"])}
        log(f"[matched] generalisation: evaluated under {y.label}: {time.perf_counter() - t0:.0f} s")
    return {"conditions": [{"key": c.key, "label": c.label} for c in feasible], "fl_int": pi_ref, "cells": cells,
            "runs": runs}


def measure(runs_dir: pathlib.Path, runs: int = 100, log=print) -> dict:
    """Every condition (measure_condition) and the goal's tally."""
    out = []
    for c in CONDITIONS:
        t0 = time.perf_counter()
        out.append(measure_condition(c, runs_dir, runs))
        log(f"[matched] {c.label}: {time.perf_counter() - t0:.0f} s")
    return {"criterion": CRITERION, "lr": LR, "seeds": SEEDS, "budget": BUDGET, "runs": runs,
            "trainings": [launch.describe(t) for t in trainings()], "conditions": out, "goal": goal(out),
            "generalisation": generalisation(runs_dir, runs, log),
            "machine": reproduce.machine(), "date": time.strftime("%Y-%m-%d")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reuse", action="store_true", help="keep trainings already complete with the same configuration")
    p.add_argument("--runs", type=int, default=100, help="initial conditions per evaluation (default 100)")
    p.add_argument("--measure-only", action="store_true", help="measure the trainings there are, train nothing")
    p.add_argument("--matrix-only", action="store_true",
                   help="measure only the generalisation matrix of the trainings there are, into the existing "
                        "results/matched.json")
    args = p.parse_args(argv)
    api.setup(devices=2)
    out = paths.RESULTS / "matched.json"
    if args.matrix_only:
        if not out.is_file():
            p.error(f"--matrix-only: got no {out}; expected the matched study's results (run it without the flag)")
        doc = json.loads(out.read_text())
        doc["generalisation"] = generalisation(paths.RUNS, args.runs)
        out.write_text(json.dumps(doc, indent=1, default=float))
        return 0
    wall = {} if args.measure_only else launch.train_all(trainings(), paths.RUNS, reuse=args.reuse)
    doc = measure(paths.RUNS, args.runs)
    doc["train_s"] = wall
    paths.RESULTS.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
