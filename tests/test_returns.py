import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import returns as ret


def _loop_returns(r, gamma):
    g, out = 0.0, np.zeros(len(r))
    for k in reversed(range(len(r))):
        g = r[k] + gamma * g
        out[k] = g
    return out


def _loop_gae(r, v, gamma, beta):
    """Independent formulation: A_k = sum_l (gamma beta)^l delta_{k+l}, V(s_T) = 0."""
    T = len(r)
    v_next = np.append(v[1:], 0.0)
    delta = r + gamma * v_next - v
    return np.array([sum((gamma * beta) ** l * delta[k + l] for l in range(T - k)) for k in range(T)])


def test_discounted_returns_by_hand():
    g = ret.discounted_returns(jnp.array([1.0, 2.0, 3.0]), 0.5)
    # G_2 = 3, G_1 = 2 + 0.5 * 3, G_0 = 1 + 0.5 * 3.5
    np.testing.assert_allclose(g, [2.75, 3.5, 3.0])


def test_gae_by_hand():
    r, v = jnp.array([1.0, 0.0, -1.0]), jnp.array([0.5, 0.2, 0.1])
    a = ret.gae(r, v, 0.9, 0.5)
    d = np.array([1 + 0.9 * 0.2 - 0.5, 0 + 0.9 * 0.1 - 0.2, -1 + 0.0 - 0.1])
    a2 = d[2]
    a1 = d[1] + 0.45 * a2
    a0 = d[0] + 0.45 * a1
    np.testing.assert_allclose(a, [a0, a1, a2], rtol=1e-6)


@pytest.mark.parametrize("gamma,beta", [(0.999, 0.98), (0.9, 0.5), (1.0, 1.0)])
def test_against_plain_loops(gamma, beta):
    rng = np.random.default_rng(1)
    r, v = rng.normal(size=50), rng.normal(size=50)
    np.testing.assert_allclose(ret.discounted_returns(jnp.asarray(r), gamma), _loop_returns(r, gamma), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret.gae(jnp.asarray(r), jnp.asarray(v), gamma, beta), _loop_gae(r, v, gamma, beta),
                               rtol=1e-4, atol=1e-4)


def test_gae_with_beta_one_is_return_minus_value():
    rng = np.random.default_rng(2)
    r, v = jnp.asarray(rng.normal(size=600)), jnp.asarray(rng.normal(size=600))
    np.testing.assert_allclose(ret.gae(r, v, 0.999, 1.0), ret.discounted_returns(r, 0.999) - v, rtol=1e-4, atol=1e-3)


def test_gae_with_beta_zero_is_the_td_error():
    r, v = jnp.array([1.0, 2.0, 3.0]), jnp.array([0.3, 0.2, 0.1])
    np.testing.assert_allclose(ret.gae(r, v, 0.9, 0.0), [1 + 0.18 - 0.3, 2 + 0.09 - 0.2, 3 - 0.1], rtol=1e-6)


def test_normalise():
    x = ret.normalise(jnp.array([1.0, 2.0, 3.0, 10.0]))
    assert float(jnp.mean(x)) == pytest.approx(0.0, abs=1e-6)
    assert float(jnp.std(x)) == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.isfinite(ret.normalise(jnp.zeros(5))))


def test_rank_is_checked():
    with pytest.raises(AssertionError):
        ret.discounted_returns(jnp.zeros((2, 3)), 0.9)
