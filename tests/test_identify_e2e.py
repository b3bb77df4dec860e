"""End to end in simulation (issue 35 item 6; experiments/identified.py at a test's budget): a
simulated plant unlike every preset (identified.TRUE), read through the AERO 2-like encoder and
rate-noise sensors, is excited (`python -m aerojax.identify --excite --sim --sensor --fast`),
identified from the log (`--log ... --out plant.json`), a compensator is trained on the plant
file and, identically (the same seeds, budget and program), on a plant file of the true values,
exported, and run with NumPy alone (deploy.simulate) on the TRUE plant.

Budget: REINFORCE-with-baseline at lr 1e-3, 2 seeds x 200 episodes per training (the smallest that
learns clearly here: 100 episodes leave 0.041-0.046 rad, 200 leave 0.020-0.022), 20 evaluation
initial conditions. Measured on AMD EPYC, 2 cores: 42 s for the module (82 s when the cores were
contended), nearly all of it the fixture (two trainings of 15-25 s each with their compilation,
the fit 1-3 s, the evaluations 5 s).

Criteria (measured values in brackets):
- identification: every identified term within 3 sigma of the truth, omega0_sq and b (z = -0.89
  and -0.18), c and V_0 against 0 (0.08, 0.33);
- beats FL nominal: on the true plant every seed's steady RMSE is below a quarter of FL's with
  Table 1's nominal model, a cut of at least 75 % (0.0218 and 0.0204 against 0.1742 rad: 87.5 and
  88.3 %);
- close to the true-plant compensator: paired by seed, the ratio identified / true lies within
  [0.9, 1.1] (0.9995, 0.9993: the identification error, 1e-4 relative, barely moves the training;
  a compensator trained on the aero2 preset instead, with no identification, leaves 0.026-0.032
  rad at this budget, 1.3 to 1.5 times);
- the exported file in deploy.simulate on the true plant equals the JAX evaluation on the same
  plant from the same initial condition to 1e-3 relative (8e-6 measured).
"""

import numpy as np
import pytest
from trainings import once

from aerojax import api, deploy, plant, plantfile
from experiments import identified, launch

pytestmark = pytest.mark.slow

SEEDS, EPISODES, LR, RUNS = 2, 200, 1e-3, 20
BEAT, CLOSE = 0.25, 0.1


@pytest.fixture(scope="session")
def road():
    """The chain, once per test run (tests/trainings.py; read only): the plant files, the terms, the
    two run directories, FL's and each training's per-seed steady RMSE on the true plant."""
    return once("identify-e2e", _road)


def _road(out):
    true_path = identified.write_true(out / "true.json")
    plant_path, terms, _ = identified.identify(out, true_path, duration=120.0, noise_seed=0, figure=False)
    dirs = {}
    for name, path in (("identified", plant_path), ("true", true_path)):
        dirs[name] = out / name
        launch.train(identified.training(name, path, EPISODES, SEEDS, LR), dirs[name], log=lambda line: None)
    fl = identified.evaluate_fl(dirs["true"], true_path, RUNS)
    rmse = {k: identified.evaluate_on(d, true_path, SEEDS, RUNS) for k, d in dirs.items()}
    return {"out": out, "true": true_path, "plant": plant_path, "terms": terms, "dirs": dirs, "fl": fl,
            "rmse": rmse}


def test_the_true_plant_is_no_preset():
    true = plant.model(identified.TRUE)
    for p in (*(pr.params() for pr in plant.PRESETS.values()), plant.nominal_plant()):
        m = plant.model(p)
        assert abs(float(m.omega0_sq) / float(true.omega0_sq) - 1) > 0.15 and abs(float(m.b) / float(true.b) - 1) > 0.2


def test_the_identified_terms_are_within_three_sigma_of_the_truth(road):
    terms = road["terms"]
    assert set(terms) == {"omega0_sq", "b", "c", "V_0"}
    for name, t in terms.items():
        assert abs(t["z"]) < 3.0, (name, t)
    for name in ("omega0_sq", "b"):  # and precise: the sensors' noise leaves about 1e-4 relative
        t = terms[name]
        assert abs(t["rel_error"]) < 2e-3 and t["std"] / t["truth"] < 1e-3, (name, t)
    pf = plantfile.load(road["plant"])
    assert pf.source["rate_used"] and abs(pf.source["residual_lag1"]) < 0.3  # the model is right, the noise white
    assert pf.source["noise"]["alpha_rad"] == pytest.approx(2 * np.pi / 2880 / np.sqrt(12), rel=0.15)


def test_the_compensator_of_the_identified_plant_beats_fl_and_matches_the_true_plants(road):
    fl = float(np.mean(road["fl"]))
    ident, true = road["rmse"]["identified"]["per_seed"], road["rmse"]["true"]["per_seed"]
    assert fl > 0.1, fl  # Table 1's nominal model is far from this plant
    for i, (a, b) in enumerate(zip(ident, true)):
        assert a < BEAT * fl and b < BEAT * fl, (i, a, b, fl)
        assert abs(a / b - 1.0) <= CLOSE, (i, a, b)


def test_the_exported_file_on_the_true_plant_is_the_jax_evaluation(road, tmp_path):
    run_dir = road["dirs"]["identified"]
    policy = deploy.load(api.export_policy(run_dir, tmp_path / "policy.npz", index=0))
    pf = plantfile.load(road["plant"])  # the file was trained on the identification, not on the truth
    assert policy.meta["trained_on"] == {"preset": road["plant"], **identified.params_dict(pf.params)}
    assert policy.meta["v_max"] == 24.0
    true = identified.params_dict(plantfile.load(road["true"]).params)
    x0 = identified.initial_conditions(road["true"], RUNS)[0]
    jax_rl = float(road["rmse"]["identified"]["per_ic"][0, 0])
    np_rl = identified.steady_rmse(deploy.Controller(policy), x0, true)
    assert np_rl == pytest.approx(jax_rl, rel=1e-3)
    np_fl = identified.steady_rmse(deploy.Controller(policy, compensate=False), x0, true)
    assert np_fl == pytest.approx(float(road["fl"][0]), rel=1e-3)
    assert np_rl < BEAT * np_fl
