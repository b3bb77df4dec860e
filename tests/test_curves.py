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


BUDGET = 20000
EVAL_EPISODES = np.arange(0, BUDGET + 1, 500)  # an evaluation every 500 episodes, 0 = untrained


def _lr_limited(e):
    """A run that improves in proportion to the cumulative learning rate (lr decaying linearly
    from kappa to 0 over the budget): it never plateaus, it only stops when the lr vanishes."""
    return -300.0 + 400.0 * (e - e ** 2 / (2.0 * BUDGET)) / BUDGET  # -300 at 0, -100 at the budget


def test_a_run_stopped_only_by_the_vanishing_lr_has_not_converged():
    n = np.arange(1, BUDGET + 1, dtype=np.float64)
    old = curves.convergence_episode(_lr_limited(n))
    assert 12500 < old < 15000  # the old criterion: "converged" at ~14,000 (0.68 of the budget)
    lr = curves.linear_lr_fraction(EVAL_EPISODES, BUDGET)
    assert curves.plateau_episode(_lr_limited(EVAL_EPISODES), EVAL_EPISODES, lr, band=5.0) is None
    # it settles within the band only at ~16,800 episodes, where the lr is < 25 % of its start
    assert curves.plateau_episode(_lr_limited(EVAL_EPISODES), EVAL_EPISODES, lr, band=5.0,
                                  min_lr_fraction=0.0) in range(16500, 17500)


def test_a_run_that_plateaus_early_has_converged_early():
    lr = curves.linear_lr_fraction(EVAL_EPISODES, BUDGET)
    early = -100.0 - 200.0 * np.exp(-EVAL_EPISODES / 1000.0)  # time constant 1,000 episodes
    # within 5 of -100 from 1000 ln 40 = 3689 episodes on: the next evaluation, at 80 % of the lr
    assert curves.plateau_episode(early, EVAL_EPISODES, lr, band=5.0) == 4000
    rmse = 0.003 + 0.05 * np.exp(-EVAL_EPISODES / 1000.0)  # lower is better
    assert curves.plateau_episode(rmse, EVAL_EPISODES, lr, band=1e-3, higher_is_better=False) == 4000


def test_plateau_of_a_constant_run_a_collapse_and_bad_input():
    lr = curves.linear_lr_fraction(EVAL_EPISODES, BUDGET)
    assert curves.plateau_episode(np.full(EVAL_EPISODES.size, -100.0), EVAL_EPISODES, lr, band=0.0) == 0
    collapse = np.where(EVAL_EPISODES < 2000, -100.0, -300.0)  # flat again, but far worse than at the start
    assert curves.plateau_episode(collapse, EVAL_EPISODES, lr, band=5.0) is None
    late = np.where(EVAL_EPISODES < 9000, -300.0 + EVAL_EPISODES / 45.0, -100.0)
    late[np.arange(late.size) % 7 == 3] = np.nan  # evaluations missing: ignored
    assert curves.plateau_episode(late, EVAL_EPISODES, lr, band=1.0) == 9000
    with pytest.raises(ValueError, match=r"^episodes, lr_fraction: got"):
        curves.plateau_episode(late, EVAL_EPISODES[:-1], lr, band=1.0)
    with pytest.raises(ValueError, match=r"^band: got -1.0; expected"):
        curves.plateau_episode(late, EVAL_EPISODES, lr, band=-1.0)
