import json

import numpy as np
import pytest

from aerojax import cli, compensators, evaluate, metrics, plant, stability, transients


def test_metrics_on_a_known_signal():
    t = np.linspace(0.0, 60.0, 6001)
    e = 0.1 * np.sin(t)
    v = np.full(600, 2.0)
    m = {k: float(x) for k, x in metrics.episode_metrics(t, e, v).items()}
    assert m["rmse"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-2)
    assert m["iae"] == pytest.approx(0.1 * np.sum(np.abs(np.sin(t[:-1]))) * 0.01, rel=1e-3)
    assert m["max_abs_error_steady"] == pytest.approx(0.1, rel=1e-3)
    assert m["rms_voltage"] == pytest.approx(2.0) and m["max_abs_voltage"] == pytest.approx(2.0)


def test_ci95_uses_student_t():
    m, s, lo, hi = metrics.mean_ci95(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert m == 3.0 and hi - m == pytest.approx(2.776 * np.std([1, 2, 3, 4, 5], ddof=1) / np.sqrt(5), rel=1e-3)


@pytest.mark.slow
def test_cli_writes_metrics_trajectories_and_figure(tmp_path, capsys):
    out = tmp_path / "ev"
    assert cli.evaluate_main(["--out", str(out), "--runs", "4", "--seed", "3", "--alpha0", "0.9"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    for k in (*metrics.METRIC_NAMES, *transients.NAMES):
        assert np.isfinite(doc["fl"][k]) and len(doc["fl"]["per_run"][k]) == 4
    assert doc["fl"]["rmse_steady"] > 0.03  # FL alone with the paper's model mismatch
    assert doc["fl"]["settled_2"] == 0.0 and doc["fl"]["settling_time_2"] == 60.0  # censored: never in 2 %
    st = doc["fl"]["stability"]
    assert st["runs"] == 4 and all(len(st["per_run"][k]) == 4 for k in stability.NAMES)
    assert 0.0 < st["eta_bound_ratio"] <= 1.0 and st["inside_bound"] == 1.0 and np.isnan(st["corr_d_hat_d"])
    tr = np.load(out / "trajectories.npz")
    assert tr["fl/alpha"].shape == (4, 6001) and np.all(tr["fl/alpha"][:, 0] == np.float32(0.9))
    assert tr["fl/d_lumped"].shape == tr["fl/d_tilde"].shape == (4, 6001)
    np.testing.assert_array_equal(tr["fl/d_tilde"], tr["fl/d_lumped"])  # FL alone: d_hat = 0
    printed = capsys.readouterr().out
    assert "transient: overshoot" in printed and "stability: epsilon" in printed
    assert (out / "response.png").stat().st_size > 10_000


@pytest.mark.slow
def test_disturbance_changes_the_response_but_not_the_initial_conditions():
    cfg = evaluate.EvalConfig(runs=3)
    plain = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None)})["fl"]
    dist = evaluate.evaluate(evaluate.EvalConfig(runs=3, disturbance=True),
                             {"fl": (compensators.zero_compensator, None)})["fl"]
    np.testing.assert_array_equal(plain["alpha"][:, 0], dist["alpha"][:, 0])
    assert np.all(dist["rmse_steady"] > plain["rmse_steady"])
    assert np.all(np.abs(dist["d_ext"]).max(axis=1) > 0.1)


@pytest.mark.slow
def test_batched_evaluation_keeps_every_metric_and_bounds_the_traces():
    """--runs beyond one batch: metrics for every run (equal to one big batch up to the float32
    rounding of a different batch size), bands over all runs, traces only for the first runs,
    one compiled program for all batches (the last batch is padded)."""
    ctrl = {"fl": (compensators.zero_compensator, None)}
    whole = evaluate.evaluate(evaluate.EvalConfig(runs=11, disturbance=True), ctrl)["fl"]
    before = evaluate.simulate._cache_size()
    parts = evaluate.evaluate(evaluate.EvalConfig(runs=11, disturbance=True, batch=5, keep_traces=4), ctrl)["fl"]
    assert evaluate.simulate._cache_size() == before + 1
    for m in metrics.METRIC_NAMES:
        assert parts[m].shape == (11,)
        np.testing.assert_allclose(parts[m], whole[m], rtol=1e-5)
    assert parts["alpha"].shape == (4, 6001) and parts["voltage"].shape == (4, 600)
    np.testing.assert_allclose(parts["alpha"], whole["alpha"][:4], rtol=1e-5, atol=1e-6)
    for k in evaluate.TRACES:
        np.testing.assert_allclose(parts[f"mean/{k}"], whole[k].mean(axis=0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(parts[f"std/{k}"], whole[k].std(axis=0), rtol=1e-4, atol=1e-5)


@pytest.mark.slow
def test_a_huge_number_of_runs_is_not_held_in_memory(tmp_path):
    """The CLI accepts any --runs: what it keeps is bounded by --batch and --keep-traces
    (a run of 2,000 simulations keeps 10 traces)."""
    out = tmp_path / "many"
    assert cli.evaluate_main(["--runs", "2000", "--batch", "250", "--keep-traces", "10", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["fl"]["runs"] == 2000 and len(doc["fl"]["per_run"]["rmse"]) == 2000
    tr = np.load(out / "trajectories.npz")
    assert tr["fl/alpha"].shape == (10, 6001)


@pytest.mark.slow
def test_parameter_variations_perturb_the_true_plant_only():
    """--param-spread S: each run's five plant parameters lie within +-S of Table 1, the initial
    conditions are those of the unperturbed evaluation, S = 0 is exactly Table 1, and the spread
    of FL's steady error across runs grows with S (the nominal model no longer fits one plant)."""
    x0a, _, none = evaluate.draw_conditions(evaluate.EvalConfig(runs=50))
    x0b, _, plants = evaluate.draw_conditions(evaluate.EvalConfig(runs=50, param_spread=0.3))
    assert none is None
    np.testing.assert_array_equal(x0a, x0b)
    true = plant.true_plant()
    for name in ("I_p", "M_b", "D_m", "K_v", "D_t"):
        u = np.asarray(getattr(plants, name)) / getattr(true, name)
        assert 0.7 - 1e-6 <= u.min() and u.max() <= 1.3 + 1e-6 and u.std() > 0.1, name
    ctrl = {"fl": (compensators.zero_compensator, None)}
    flat = evaluate.evaluate(evaluate.EvalConfig(runs=8), ctrl)["fl"]["rmse_steady"]
    zero = evaluate.evaluate(evaluate.EvalConfig(runs=8, param_spread=0.0), ctrl)["fl"]["rmse_steady"]
    varied = evaluate.evaluate(evaluate.EvalConfig(runs=8, param_spread=0.3), ctrl)["fl"]["rmse_steady"]
    np.testing.assert_array_equal(flat, zero)
    assert np.std(varied) > 5 * np.std(flat)
