import numpy as np
import pytest

from aerojax import curves, stopping


def test_smooth_is_a_trailing_mean_over_full_windows_only():
    x = np.array([1.0, 2.0, 3.0, 4.0, np.nan, np.nan])
    s = curves.smooth(x, 2)
    assert np.isnan(s[0])  # no partial window at the start
    np.testing.assert_allclose(s[1:4], [1.5, 2.5, 3.5])
    assert np.all(np.isnan(s[4:]))
    assert np.all(np.isnan(curves.smooth(np.ones(99), 100)))


def test_no_convergence_on_a_partial_window():
    """The defect of the first reproduction: a noisy curve whose first returns are good by chance
    "converged" at episodes 1-2 on partial windows. With full windows only, a flat noisy run
    converges nowhere near the start (or not at all)."""
    rng = np.random.default_rng(0)
    r = -250.0 + rng.normal(0, 20.0, 5000)
    r[:2] = -50.0  # two lucky episodes
    ep = curves.convergence_episode(r)
    assert ep is None or ep >= 100


def test_non_converged_runs_are_censored_not_dropped():
    n = np.arange(4000)
    fast = np.where(n < 500, -300 + 0.4 * n, -100.0)
    slow = np.where(n < 2000, -300 + 0.1 * n, -100.0)
    never = np.full(4000, -300.0)
    t, ok = curves.convergence_times([fast, slow, never], budget=4000)
    assert ok.tolist() == [True, True, False] and t[2] == 4000
    assert 450 < t[0] < 560 and 1800 < t[1] < 2100  # 90 % of the rise, plus the lag of the trailing mean
    # dropping the censored run would make this setting look faster than it is
    rmt = curves.restricted_mean_time(t, 4000)
    assert rmt == pytest.approx((t[0] + t[1] + 4000) / 3) and rmt > np.mean(t[:2])


def test_still_improving_after_an_episode():
    n = np.arange(20000)
    rising = -300 + 200 * n / 20000  # improves all the way
    flat_after_5k = np.where(n < 5000, -300 + 0.04 * n, -100.0)
    assert curves.still_improving(rising, at=15000) is True
    assert curves.still_improving(flat_after_5k, at=15000) is False
    assert curves.still_improving(rising[:12000], at=15000) is None


def test_convergence_episode_on_a_known_curve():
    n = np.arange(4000)
    r = np.where(n < 1000, -300 + 0.2 * n, -100.0)  # linear rise to -100 at 1000, then flat
    ep = curves.convergence_episode(r, fraction=0.9, width=100)
    # the 100-episode average reaches 90 % of the rise (-300 + ...) shortly after episode 900
    assert 900 < ep < 1000
    assert curves.convergence_episode(-n.astype(float)) is None  # a run that only gets worse


def test_posthoc_stop_equals_the_rule_inside_training():
    rule = stopping.StopRule(window=20, patience=20, delta=3.0, delta_mode="absolute")
    rng = np.random.default_rng(0)
    r = np.concatenate([np.linspace(-200, -100, 200), np.full(300, -100.0)]) + rng.normal(0, 1, 500)
    ep = stopping.stop_episode(r, rule)
    assert ep is not None and 200 < ep <= 240
    assert stopping.stop_episode(r[:ep - 1], rule) is None  # it does not fire earlier
