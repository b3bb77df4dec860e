import numpy as np

from aerojax import curves, stopping


def test_smooth_is_a_trailing_mean_that_skips_nan():
    x = np.array([1.0, 2.0, 3.0, 4.0, np.nan, np.nan])
    s = curves.smooth(x, 2)
    np.testing.assert_allclose(s[:4], [1.0, 1.5, 2.5, 3.5])
    assert np.all(np.isnan(s[4:]))


def test_convergence_episode_on_a_known_curve():
    n = np.arange(4000)
    r = np.where(n < 1000, -300 + 0.2 * n, -100.0)  # linear rise to -100 at 1000, then flat
    ep = curves.convergence_episode(r, fraction=0.9, width=100)
    # the 100-episode average reaches 90 % of the rise (-300 + ...) shortly after episode 900
    assert 900 < ep < 1000
    assert curves.convergence_episode(-n.astype(float)) is None  # a run that only gets worse


def test_posthoc_stop_equals_the_rule_inside_training():
    rule = stopping.StopRule(window=20, patience=20, delta=3.0)
    rng = np.random.default_rng(0)
    r = np.concatenate([np.linspace(-200, -100, 200), np.full(300, -100.0)]) + rng.normal(0, 1, 500)
    ep = stopping.stop_episode(r, rule)
    assert ep is not None and 200 < ep <= 240
    assert stopping.stop_episode(r[:ep - 1], rule) is None  # it does not fire earlier
