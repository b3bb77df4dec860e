"""The effort metrics of aerojax.metrics against independent NumPy computations: RMS voltage
increment (the chatter measure) over the whole episode and over the steady window."""

import numpy as np
import pytest

from aerojax import compensators, evaluate, metrics

T = np.arange(6001) * 0.01  # the evaluation's fine grid: 60 s at 100 Hz, t = 0 included
OLD_NAMES = ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage",
             "saturation_fraction")


def _m(v, steady_after=10.0, e=None):
    e = 0.05 * np.sin(T) if e is None else e
    return {k: float(x) for k, x in metrics.episode_metrics(T, e, np.asarray(v, np.float32), steady_after).items()}


def _reference(v, steady_after=10.0, control_dt=0.1):
    """Independent NumPy: RMS of the steps, whole and between voltages both held at t_k >= steady_after."""
    v = np.asarray(v, np.float64)
    first = int(np.ceil(steady_after / control_dt - 1e-9))
    return np.sqrt(np.mean(np.diff(v) ** 2)), np.sqrt(np.mean(np.diff(v[first:]) ** 2))


def test_new_names_are_appended_after_the_old_ones():
    assert metrics.METRIC_NAMES[:len(OLD_NAMES)] == OLD_NAMES
    assert metrics.METRIC_NAMES[len(OLD_NAMES):] == ("rms_voltage_increment", "rms_voltage_increment_steady")
    assert set(_m(np.zeros(600))) == set(metrics.METRIC_NAMES)


def test_increments_of_hand_built_sequences():
    """A ramp steps by its slope; an alternating +-c steps by 2c; a constant by 0."""
    m = _m(0.25 * np.arange(600))
    assert m["rms_voltage_increment"] == pytest.approx(0.25, rel=1e-5)
    assert m["rms_voltage_increment_steady"] == pytest.approx(0.25, rel=1e-5)
    m = _m(3.0 * (-1.0) ** np.arange(600))
    assert m["rms_voltage_increment"] == pytest.approx(6.0, rel=1e-6)
    assert m["rms_voltage"] == pytest.approx(3.0, rel=1e-6) and m["max_abs_voltage"] == 3.0
    assert _m(np.full(600, 7.0))["rms_voltage_increment"] == 0.0


def test_the_steady_window_starts_at_the_first_control_instant_inside_it():
    """0 V until t_99 = 9.9 s, then +-1 V from t_100 = 10 s: the step into the window (0 -> 1 at
    t_100) belongs to the whole episode, not to the steady window, whose 499 steps are all 2 V."""
    v = np.where(np.arange(600) < 100, 0.0, (-1.0) ** np.arange(600))
    m = _m(v)
    assert m["rms_voltage_increment_steady"] == pytest.approx(2.0, rel=1e-6)
    assert m["rms_voltage_increment"] == pytest.approx(np.sqrt((1.0 + 499 * 4.0) / 599), rel=1e-6)
    # a later window: steps from t_k >= 30 s only
    assert _m(v, steady_after=30.0)["rms_voltage_increment_steady"] == pytest.approx(2.0, rel=1e-6)
    # a window beyond the episode has no step: 0, as steady_rmse
    assert _m(v, steady_after=100.0)["rms_voltage_increment_steady"] == 0.0


@pytest.mark.parametrize("steady_after", [0.0, 10.0, 12.35])
def test_random_voltages_against_numpy(steady_after):
    v = np.random.default_rng(3).normal(0.0, 5.0, 600).astype(np.float32)
    m = _m(v, steady_after)
    whole, steady = _reference(v, steady_after)
    assert m["rms_voltage_increment"] == pytest.approx(whole, rel=1e-5)
    assert m["rms_voltage_increment_steady"] == pytest.approx(steady, rel=1e-5)
    assert m["rms_voltage"] == pytest.approx(np.sqrt(np.mean(v.astype(np.float64) ** 2)), rel=1e-5)


def test_control_instants_are_the_fine_grid_samples():
    tc = np.asarray(metrics.control_instants(np.asarray(T, np.float32), 600))
    np.testing.assert_array_equal(tc, np.asarray(T, np.float32)[::10][:600])


@pytest.mark.slow
def test_a_closed_loop_run_against_numpy():
    """FL alone, two runs through evaluate: the per-run increments are those of its voltage trace."""
    res = evaluate.evaluate(evaluate.EvalConfig(runs=2, seed=1), {"fl": (compensators.zero_compensator, None)})["fl"]
    assert {"rms_voltage_increment", "rms_voltage_increment_steady"} <= set(evaluate.RUN_METRICS)
    for i in range(2):
        whole, steady = _reference(res["voltage"][i])
        assert res["rms_voltage_increment"][i] == pytest.approx(whole, rel=1e-5)
        assert res["rms_voltage_increment_steady"][i] == pytest.approx(steady, rel=1e-5)
    # FL's transient steps are larger than its steady ones (the large initial error is removed first)
    assert np.all(res["rms_voltage_increment"] > res["rms_voltage_increment_steady"])
    assert np.all(res["rms_voltage_increment_steady"] > 0)
