import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import wasserstein_distance

from aerojax import stopping


def _reference_rule(returns, window, patience, delta):
    """Plain-Python reading of the rule in stopping.py, with scipy's W1. Returns the stop episode
    (number of episodes done when it fires) or None."""
    best, n_best = None, None
    for n in range(1, len(returns) + 1):
        if n < window:
            continue
        cur = returns[n - window:n]
        if n == window:
            best, n_best = cur, n
            continue
        if np.mean(cur) > np.mean(best) and wasserstein_distance(cur, best) >= delta:
            best, n_best = cur, n
        elif n - n_best >= patience:
            return n
    return None


def _jax_rule(returns, rule):
    def body(s, r):
        s = stopping.update(rule, s, r)
        return s, s.stopped

    s, stopped = jax.lax.scan(body, stopping.init(rule), jnp.asarray(returns, jnp.float32))
    return (int(s.stop_episode) if bool(s.stopped) else None), np.asarray(stopped)


def test_wasserstein_matches_scipy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=400), rng.normal(2.0, 3.0, size=400)
    got = stopping.wasserstein1(jnp.sort(jnp.asarray(a)), jnp.sort(jnp.asarray(b)))
    assert float(got) == pytest.approx(wasserstein_distance(a, b), rel=1e-5)


def test_stops_on_a_plateau_not_while_improving():
    rule = stopping.StopRule(window=50, patience=50, delta=5.0, delta_mode="absolute")
    rng = np.random.default_rng(1)
    n = np.arange(1500)
    rising = -500.0 + 0.5 * n + rng.normal(0, 3, n.size)  # +25 per window: improves every few episodes
    assert _jax_rule(rising, rule)[0] is None
    plateau = np.where(n < 600, -500.0 + 0.5 * n, -200.0) + rng.normal(0, 3, n.size)
    stop, flags = _jax_rule(plateau, rule)
    assert stop is not None and 600 < stop <= 600 + rule.window + rule.patience
    assert not flags[: stop - 1].any() and flags[stop - 1:].all()  # fires once, then stays stopped


def test_earliest_stop_is_window_plus_patience():
    rule = stopping.StopRule(window=40, patience=30, delta=500.0, delta_mode="absolute")
    flat = np.full(200, -100.0)
    assert _jax_rule(flat, rule)[0] == 70


def test_a_drop_is_not_an_improvement():
    rule = stopping.StopRule(window=20, patience=20, delta=5.0, delta_mode="absolute")
    falling = -100.0 - 2.0 * np.arange(300)
    assert _jax_rule(falling, rule)[0] == 40


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_the_plain_reference(seed):
    rng = np.random.default_rng(seed)
    window, patience, delta = 30, 25, float(rng.uniform(1, 6))
    drift = rng.uniform(0, 0.3)
    r = np.cumsum(rng.normal(drift, 2.0, 800)) - 300
    r = r.astype(np.float32).astype(np.float64)
    got, _ = _jax_rule(r, stopping.StopRule(window, patience, delta, "absolute"))
    assert got == _reference_rule(r, window, patience, delta)


def test_relative_and_spread_thresholds_are_scale_free():
    """The same learning curve on a 10x larger return scale stops at the same episode with a
    relative or spread threshold, and not with an absolute one."""
    rng = np.random.default_rng(3)
    n = np.arange(3000)
    r = -100.0 + 60.0 * (1 - np.exp(-n / 600.0)) + rng.normal(0, 2.0, n.size)
    for mode, delta in (("relative", 0.02), ("spread", 0.5)):
        rule = stopping.StopRule(window=100, patience=100, delta=delta, delta_mode=mode)
        a, b = stopping.stop_episode(r, rule), stopping.stop_episode(10.0 * r, rule)
        assert a is not None and a == b and 200 < a < 3000, (mode, a, b)
    absolute = stopping.StopRule(window=100, patience=100, delta=2.0, delta_mode="absolute")
    assert stopping.stop_episode(r, absolute) != stopping.stop_episode(10.0 * r, absolute)


@pytest.mark.slow
def test_relative_threshold_by_hand():
    """Relative: an improvement needs W1 >= delta |mean(best)|. The window moves from -100 to -96
    one return at a time, so W1 = 0.4 m after m new returns: with delta 0.03 (W1 >= 3) the first
    improvement is at m = 8 (episode 18); with delta 0.05 (W1 >= 5) there is none."""
    base = np.full(10, -100.0)
    up = np.full(10, -96.0)
    for delta, n_best in ((0.03, 18), (0.05, 10)):
        rule = stopping.StopRule(window=10, patience=10, delta=delta, delta_mode="relative")
        s = stopping.init(rule)
        for v in np.concatenate([base, up]):
            s = stopping.update(rule, s, jnp.float32(v))
        assert int(s.n_best) == n_best, (delta, int(s.n_best))


def test_the_batched_rule_equals_the_rule_run_by_run():
    rng = np.random.default_rng(3)
    rows = np.cumsum(rng.normal(0.05, 2.0, (4, 600)), axis=1) - 300
    rule = stopping.StopRule(window=50, patience=60, delta=1.0, delta_mode="absolute")
    got = stopping.stop_episodes(rows, rule)
    assert got == [stopping.stop_episode(r, rule) for r in rows]
    assert len(set(got)) > 1  # the rows stop at different episodes


@pytest.mark.slow
def test_the_window_is_kept_sorted_without_sorting():
    """The incrementally maintained window equals sort(ring) after every episode once the ring is
    full, with ties (repeated values) and a signed range."""
    rule = stopping.StopRule(window=7, patience=1000, delta=1.0, delta_mode="absolute")
    rng = np.random.default_rng(5)
    xs = np.round(rng.normal(0.0, 3.0, 200), 0).astype(np.float32)  # many ties
    s = stopping.init(rule)
    for n, x in enumerate(xs):
        s = stopping.update(rule, s, jnp.asarray(x))
        if n + 1 >= rule.window:
            np.testing.assert_array_equal(np.asarray(s.window), np.sort(np.asarray(s.ring)))
        else:
            assert np.sum(np.isinf(np.asarray(s.window))) == rule.window - n - 1


def test_a_traced_unit_of_delta_is_the_constant_unit_bit_for_bit():
    """delta and its unit as a program's data (run.RUNTIME: the mode's code, stopping.MODES): every
    state of the rule over a noisy rising sequence equals the state with both as constants, for
    each unit, with thresholds at which the windows do improve and then stop improving."""
    rng = np.random.default_rng(3)
    returns = jnp.asarray(np.concatenate([np.linspace(-200, -100, 60), np.full(60, -100.0)]) + rng.normal(0, 3, 120),
                          jnp.float32)

    def states(rule, delta=None, mode=None):
        def body(s, r):
            s = stopping.update(rule, s, r, delta, None, mode)
            return s, s
        return jax.lax.scan(body, stopping.init(rule), returns)[1]

    traced = jax.jit(lambda d, m: states(stopping.StopRule(8, 8), d, m))
    for mode, delta in (("absolute", 5.0), ("relative", 0.02), ("spread", 0.5)):
        rule = stopping.StopRule(8, 8, delta, mode)
        want = jax.jit(lambda: states(rule))()
        got = traced(jnp.float32(delta), jnp.int32(stopping.MODES.index(mode)))
        for x, y in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        n_best = np.asarray(want.n_best)
        assert len(np.unique(n_best)) > 3 and bool(want.stopped[-1]), mode  # it improved, then it stopped
