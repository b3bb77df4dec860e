"""Transient metrics on hand-built error signals with known answers (aerojax.transients)."""

import numpy as np
import pytest

from aerojax import compensators, evaluate, transients

T = np.arange(6001) * 0.01  # the evaluation's fine grid: 60 s at 100 Hz, t = 0 included
V = np.full(600, 3.0)
DT = 0.01


def _metrics(e, v=V, steady_after=10.0):
    return {k: float(x) for k, x in transients.transient_metrics(T, np.asarray(e, np.float32), v,
                                                                 steady_after).items()}


@pytest.mark.slow
@pytest.mark.parametrize("tau", [0.5, 1.0, 2.0])
def test_a_decaying_exponential(tau):
    e0 = 0.8
    m = _metrics(e0 * np.exp(-T / tau))
    assert m["overshoot"] == 0.0 and m["overshoot_beyond_steady"] == 0.0
    assert m["rise_time"] == pytest.approx(tau * np.log(9.0), abs=1e-3)  # interpolated crossings
    # settling: the first sample of the final stretch inside the band, within one sample after the exact time
    for pct in (2, 5):
        exact = tau * np.log(100 / pct)
        assert exact - 1e-6 <= m[f"settling_time_{pct}"] <= exact + DT + 1e-6, pct
        assert m[f"settled_{pct}"] == 1.0
    assert m["steady_band_entry"] == pytest.approx(10.0)  # monotone: it enters its own steady maximum at t = 10
    assert m["peak_voltage"] == 3.0


def test_a_damped_oscillation_has_the_classic_first_undershoot():
    """e = e0 exp(-s t)(cos w t + s/w sin w t): e' = -e0 (s^2 + w^2)/w exp(-s t) sin w t, so the first
    extremum past zero is at t = pi/w with e = -e0 exp(-s pi / w)."""
    e0, s, w = 0.9, 0.6, 2.0
    e = e0 * np.exp(-s * T) * (np.cos(w * T) + s / w * np.sin(w * T))
    m = _metrics(e)
    assert m["overshoot"] == pytest.approx(np.exp(-s * np.pi / w), rel=1e-4)
    steady_max = np.abs(e[T >= 10.0]).max()  # 0.9 exp(-6) sqrt(1 + s^2/w^2) at most: small
    assert m["overshoot_beyond_steady"] == pytest.approx(np.exp(-s * np.pi / w) - steady_max / e0, rel=1e-4)
    # the envelope e0 exp(-s t) sqrt(1 + s^2/w^2) bounds |e|; 2 % band entry before the envelope's own
    envelope_2 = np.log(np.sqrt(1 + (s / w) ** 2) / 0.02) / s
    assert 0.0 < m["settling_time_2"] <= envelope_2 + DT and m["settled_2"] == 1.0
    assert m["settling_time_5"] < m["settling_time_2"]


def test_the_sign_of_e0_only_picks_the_side():
    e0, s, w = 0.9, 0.6, 2.0
    e = e0 * np.exp(-s * T) * (np.cos(w * T) + s / w * np.sin(w * T))
    pos, neg = _metrics(e), _metrics(-e)
    for k in transients.NAMES:
        assert neg[k] == pytest.approx(pos[k], rel=1e-6), k


def test_a_signal_that_never_enters_the_band_is_censored():
    e0 = 0.8
    m = _metrics(e0 * (0.5 + 0.5 * np.exp(-T)))  # stays above 50 % of e0
    assert m["settled_2"] == 0.0 and m["settled_5"] == 0.0
    assert m["settling_time_2"] == 60.0 and m["settling_time_5"] == 60.0  # the duration: a lower bound
    assert np.isnan(m["rise_time"])  # never reaches 10 %: undefined, not censored
    assert m["overshoot"] == 0.0
    assert m["steady_band_entry"] == pytest.approx(10.0)


def test_a_steady_error_that_keeps_crossing_the_band_never_settles():
    """A decay onto a periodic error larger than the band: the last exit is near the end of the
    episode, which is not settling (the flag says so), while the steady band is entered early."""
    e0 = 0.8
    e = e0 * np.exp(-T / 0.5) + 0.08 * np.sin(np.pi * T / 5 + 0.3)
    m = _metrics(e)
    assert m["settled_5"] == 0.0 and m["settling_time_5"] == 60.0
    assert m["overshoot"] == pytest.approx(0.08 / e[0], rel=1e-3)  # the steady excursion opposite e(0)
    assert m["overshoot_beyond_steady"] == 0.0  # ... and nothing beyond it: the transient is monotone
    assert 0.0 < m["steady_band_entry"] < 10.0


def test_a_late_settling_counts_only_within_the_steady_window():
    e = 0.8 * np.exp(-T / 4.0)  # 2 % band at 4 ln 50 = 15.6 s, after the steady window's start
    assert _metrics(e, steady_after=10.0)["settled_2"] == 0.0
    m = _metrics(e, steady_after=20.0)
    assert m["settled_2"] == 1.0 and m["settling_time_2"] == pytest.approx(4 * np.log(50), abs=DT + 1e-6)


def test_zero_initial_error_gives_undefined_fractions():
    m = _metrics(np.zeros_like(T))
    assert np.isnan(m["overshoot"]) and np.isnan(m["overshoot_beyond_steady"]) and np.isnan(m["rise_time"])


@pytest.mark.slow
def test_fl_alone_transients_in_the_evaluation():
    """From alpha(0) in rho_0: no settling in a 2 % band (the steady error of the model mismatch is
    larger), the steady band is entered within the first seconds, peak_voltage is max_abs_voltage."""
    r = evaluate.evaluate(evaluate.EvalConfig(runs=3), {"fl": (compensators.zero_compensator, None)})["fl"]
    for k in transients.NAMES:
        assert r[k].shape == (3,)
    np.testing.assert_array_equal(r["peak_voltage"], r["max_abs_voltage"])
    assert np.all(r["settled_2"] == 0.0) and np.all(r["settling_time_2"] == 60.0)
    assert np.all((r["steady_band_entry"] > 0.5) & (r["steady_band_entry"] < 10.0))
    assert np.all((r["rise_time"] > 0.1) & (r["rise_time"] < 3.0))
    # FL's excursion opposite e0 is its periodic steady error, hardly a transient overshoot
    assert np.all(r["overshoot"] > 0.05) and np.all(r["overshoot_beyond_steady"] < 0.1 * r["overshoot"])
