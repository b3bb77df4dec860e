"""The matched comparison (experiments/matched.py): each condition written once is the training's
family and the evaluation's condition, infeasible conditions train nothing, the verdicts follow the
stated criterion, and a measured condition renders into the report's section 5b."""

import dataclasses

import numpy as np
import pytest

from aerojax import api, evaluate, sensors
from experiments import launch, matched
from experiments.report import matched as report_matched


def test_a_condition_is_the_trainings_family_and_the_evaluations_condition():
    by = {c.key: c for c in matched.CONDITIONS}
    device = by["aero2_device"]
    ecfg = matched.eval_config(device, runs=7)
    assert (ecfg.runs, ecfg.plant, ecfg.disturbance, ecfg.sensor) == (7, "aero2", True, sensors.SensorModel(enabled=True))
    names = {t.name: t for t in matched.trainings()}
    cfg = launch.config(names["matched/aero2_device/fl_rl_hybrid"])
    assert (cfg.plant, cfg.disturbance, cfg.sensor, cfg.base) == ("aero2", True, sensors.SensorModel(enabled=True),
                                                                  "fl_int")
    assert launch.config(names["matched/spread/fl_rl_int"]).param_spread == 0.2
    assert launch.config(names["matched/spread/fl_rl_int"]).net.integral_input
    diff = launch.config(names["matched/sensor_diff/fl_rl"]).sensor
    assert diff.rate == "difference" and diff == matched.eval_config(by["sensor_diff"]).sensor
    # feasibility first: Table 1's reference needs 33.3 V, so its +-24 V and +-18 V rows train nothing
    assert not matched.assess(by["v24"])["feasible"] and not matched.assess(by["v18"])["feasible"]
    assert matched.assess(by["aero2_v18"])["feasible"]
    assert not any(n.startswith(("matched/v24/", "matched/v18/")) for n in names)
    assert len(names) == 3 * sum(matched.assess(c)["feasible"] for c in matched.CONDITIONS)
    assert all(launch.config(t).episodes == matched.BUDGET == launch.config(t).stop.patience for t in names.values())


def test_the_verdicts_follow_the_stated_criterion():
    better = matched.verdict_learned([0.001, 0.002, 0.0015], [40.0, 41.0, 39.0], pi_rmse=0.003, pi_peak=41.0)
    assert better["verdict"] == "better" and better["below_pi"] == 3 and better["no_more_peak"]
    assert better["sign_test"]["p"] == pytest.approx(0.25)  # 3 of 3 agree: 2 / 2^3
    mixed = matched.verdict_learned([0.001, 0.004], [50.0, 30.0], pi_rmse=0.003, pi_peak=41.0)
    assert mixed["verdict"] == "mixed" and not mixed["no_more_peak"]
    assert matched.verdict_learned([0.004, 0.005], [1, 1], 0.003, 41.0)["verdict"] == "worse"
    rng = np.random.default_rng(0)
    pi = rng.uniform(0.01, 0.02, 100)
    assert matched.verdict_classical(pi - 0.001, pi)["verdict"] == "better"
    assert matched.verdict_classical(pi + 0.001, pi)["verdict"] == "worse"
    noise = rng.normal(0, 1e-3, 100)
    assert matched.verdict_classical(pi + noise - noise.mean(), pi)["verdict"] == "not distinguishable"


@pytest.mark.slow
def test_a_measured_condition_renders_with_its_learned_rows(tmp_path):
    cond = matched.Condition("aero2_v18", "aero2 at +-18 V", {"plant": "aero2", "v_max": 18.0})
    for v, extra in matched.VARIANTS.items():
        if v == "fl_rl_int":
            continue  # one learned row missing: the report shows the others
        t = launch.Training(f"matched/{cond.key}/{v}", fields={"episodes": 4, "chunk": 2, "eval_every": 2,
                                                               "stop.window": 2, "stop.patience": 2,
                                                               "spec.duration": 20.0, **cond.fields, **extra},
                            algos=("baseline",), lrs=(1e-3,), seeds=2)
        launch.train(t, tmp_path / t.name, host=api.HostConfig(progress=False, devices=1))
    row = matched.measure_condition(cond, tmp_path, runs=3)
    assert row["feasibility"]["feasible"] and set(row["rows"]) == {*matched.CLASSICAL, "fl_rl", "fl_rl_hybrid"}
    learned = row["rows"]["fl_rl_hybrid"]
    assert len(learned["per_seed"]["rmse_steady"]) == 2 and learned["vs_pi"]["seeds"] == 2
    assert all(r["max_abs_voltage"][2] <= 18.0 + 1e-4 for r in row["rows"].values())  # one limit for every row
    doc = {"matched": {"criterion": matched.CRITERION, "lr": 1e-3, "seeds": 2, "budget": 4, "runs": 3,
                       "date": "today", "machine": "test", "conditions": [row],
                       "goal": matched.goal([row])}}
    text = "\n".join(report_matched.section(doc))
    tables, tally = text.split("**The goal**")
    assert "**aero2 at +-18 V**" in tables and "FL + PI + RL (hybrid)" in tables
    assert "FL + RL, integral input" not in tables and "not trained under aero2_v18" in tally
    assert text.index("**Criterion**") < text.index("| controller |")
    assert "FL + PI + RL (hybrid): " in tally
    # the generalisation matrix: trained under aero2 at +-18 V, scored there (its diagonal is the row
    # above, the same evaluation) and under aero2 at +-24 V, where nothing was trained
    other = next(c for c in matched.CONDITIONS if c.key == "aero2")
    g = matched.generalisation(tmp_path, runs=3, log=lambda _: None, conditions=(cond, other))
    cell = g["cells"]["fl_rl_hybrid"]["aero2_v18"]
    assert cell["aero2_v18"]["per_seed"]["rmse_steady"] == learned["per_seed"]["rmse_steady"]
    assert set(cell) == {"aero2_v18", "aero2"} and g["cells"]["fl_rl_int"]["aero2_v18"] == {}
    assert g["cells"]["fl_rl"]["aero2"] == {} and set(g["fl_int"]) == {"aero2_v18", "aero2"}
    assert cell["aero2"]["max_abs_voltage"][2] <= 24.0 + 1e-4 and cell["aero2"]["max_abs_voltage"][2] > 0
    doc["matched"]["generalisation"] = g
    text = "\n".join(report_matched.section(doc))
    matrix = text.split("**Generalisation**")[1]
    assert "| trained under aero2 at +-18 V |" in matrix and "not trained" in matrix
