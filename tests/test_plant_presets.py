"""The device preset (--plant paper|aero2): Quanser's published AERO 2 values and the device's limit."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import cli, compensators, deploy, evaluate, export, networks, plant, run, train
from aerojax import controller as ctl


def test_aero2_values_are_quanser_table_2_2_and_paper_is_table_1():
    p = plant.aero2_plant()
    assert (p.M_b, p.D_m, p.I_p, p.D_t) == (1.07, 2.42e-3, 2.32e-2, 0.168)
    assert p.K_v == plant.true_plant().K_v  # not published by Quanser: Table 1's value, documented
    assert plant.PRESETS["paper"].params() == plant.true_plant() and plant.PRESETS["paper"].v_max is None
    assert plant.PRESETS["aero2"].v_max == 24.0


def test_the_device_holds_the_papers_set_point_within_its_amplifier(x64):
    """Static balance of (1) at alpha = pi/4: 2 K_v D_t V = M_b g D_m sin(alpha). The RK4 plant held
    at that voltage stays at rest (an equilibrium), and the voltage is 10.7 V on the AERO 2 values
    against 37.5 V on Table 1's."""
    for p, volts in ((plant.aero2_plant(), 10.69), (plant.true_plant(), 37.52)):
        v = float(p.M_b * p.g * p.D_m * math.sin(math.pi / 4) / (2 * p.K_v * p.D_t))
        assert v == pytest.approx(volts, abs=0.01)
        x = (jnp.float64(math.pi / 4), jnp.float64(0.0))
        for _ in range(100):
            x, _ = plant.hold_step(p, x, 0.0, jnp.float64(v), lambda t: 0.0, 0.01, 10)
        assert abs(float(x[0]) - math.pi / 4) < 1e-9 and abs(float(x[1])) < 1e-9


def test_configs_take_the_preset_plant_and_its_limit_unless_overridden():
    e = train.env_params(run.TrainConfig(plant="aero2"))
    assert e.plant == plant.aero2_plant() and e.v_max == 24.0
    assert e.controller.nominal == plant.nominal_plant()  # FL keeps Table 1's controller model
    assert train.env_params(run.TrainConfig(plant="aero2", v_max=18.0)).v_max == 18.0
    assert train.env_params(run.TrainConfig()).plant == plant.true_plant()
    ev = evaluate.env_params(evaluate.EvalConfig(plant="aero2"))
    assert ev.plant == plant.aero2_plant() and ev.v_max == 24.0
    # parameter spread is drawn around the preset
    _, _, plants = evaluate.draw_conditions(evaluate.EvalConfig(runs=200, plant="aero2", param_spread=0.1))
    ratio = np.asarray(plants.D_m) / 2.42e-3
    assert ratio.min() >= 0.9 - 1e-6 and ratio.max() <= 1.1 + 1e-6 and abs(ratio.mean() - 1) < 0.02


@pytest.mark.slow
def test_fl_stays_inside_the_device_limit_on_aero2_but_not_on_table_1():
    """FL on the AERO 2 values needs far less voltage to follow the paper's reference than on
    Table 1's plant: it never reaches +-24 V there, while on Table 1 it is saturated a large part
    of the time."""
    res = {}
    for name in ("paper", "aero2"):
        cfg = evaluate.EvalConfig(runs=8, plant=name, v_max=24.0)
        res[name] = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None)})["fl"]
    assert np.all(res["aero2"]["saturation_fraction"] == 0.0) and np.all(res["aero2"]["max_abs_voltage"] < 24.0)
    assert res["paper"]["saturation_fraction"].mean() > 0.3


@pytest.mark.slow
def test_evaluate_cli_with_the_preset_and_a_bad_name(tmp_path, capsys):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "2", "--plant", "aero2", "--controller", "fl", "fl_smc"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["plant"] == "aero2" and doc["fl"]["max_abs_voltage"] <= 24.0 + 1e-4
    assert "saturated" in capsys.readouterr().out  # the device limit applies without --v-max
    with pytest.raises(SystemExit) as exc:
        cli.evaluate_main(["--plant", "aero3"])
    assert exc.value.code == 2 and "--plant" in capsys.readouterr().err


@pytest.mark.slow
def test_export_records_the_training_plant_and_deploy_simulates_it(tmp_path):
    cfg = run.TrainConfig(plant="aero2")
    actor = networks.init_params(jax.random.PRNGKey(2), cfg.net)["actor"]
    meta, arrays = export.document(cfg, actor, {"test": True})
    assert meta["v_max"] == 24.0 and meta["trained_on"]["preset"] == "aero2"
    assert meta["trained_on"]["D_m"] == pytest.approx(2.42e-3) and meta["lam"] == ctl.LAM
    assert export.document(run.TrainConfig(), actor, {})[0]["trained_on"]["preset"] == "paper"
    path = export.write(tmp_path / "p.npz", meta, arrays)
    # the JAX-free closed loop on the recorded plant reproduces evaluate's FL + initial compensator
    ctrl = deploy.Controller(deploy.load(path))
    true = {k: v for k, v in meta["trained_on"].items() if k != "preset"}
    sim = deploy.simulate(ctrl, (0.8, 0.0), true)
    cfg_e = evaluate.EvalConfig(runs=1, plant="aero2", alpha0=0.8, omega0=0.0)
    ref = evaluate.evaluate(cfg_e, {"fl_rl": (evaluate.learned_mean_fn(cfg.net), actor)})["fl_rl"]
    np.testing.assert_allclose(sim["voltage"], ref["voltage"][0], atol=2e-3)
