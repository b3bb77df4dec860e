import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from aerojax import losses, networks


def test_gaussian_log_prob_closed_form():
    a, mu, log_std = np.array([0.3, -2.0, 5.0]), np.array([0.0, -1.0, 4.0]), np.array([0.0, 0.5, -1.0])
    got = losses.gaussian_log_prob(jnp.asarray(a), jnp.asarray(mu), jnp.asarray(log_std))
    np.testing.assert_allclose(got, norm.logpdf(a, loc=mu, scale=np.exp(log_std)), rtol=1e-5)


@pytest.mark.slow
def test_actor_mean_never_leaves_its_bound():
    cfg = networks.NetConfig()
    params = networks.init_params(jax.random.PRNGKey(0), cfg)["actor"]
    # blow the output layer up so the raw output is huge
    params = jax.tree.map(lambda x: x * 1e4, params)
    obs = jax.random.normal(jax.random.PRNGKey(1), (1000, 4)) * 100.0
    mu, log_std = networks.actor_apply(cfg, params, obs)
    assert float(jnp.max(jnp.abs(mu))) <= 10.0
    assert float(jnp.max(jnp.abs(mu))) > 9.9  # the bound is reached, not a much smaller one


def test_initial_policy_is_fl_plus_unit_noise():
    cfg = networks.NetConfig()
    params = networks.init_params(jax.random.PRNGKey(0), cfg)["actor"]
    mu, log_std = networks.actor_apply(cfg, params, jax.random.normal(jax.random.PRNGKey(1), (100, 4)))
    assert float(log_std) == 0.0 and float(jnp.max(jnp.abs(mu))) < 0.1


def _episode(seed=0):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.normal(size=60)) - 1.0, jnp.asarray(rng.normal(size=60))


def test_reinforce_weights_are_normalised_returns_and_baseline_weights_normalised_gae():
    from aerojax import returns as ret
    r, v = _episode()
    w0, g = losses.policy_weights(r, v, 0.0, 0.99, 0.95)
    w1, _ = losses.policy_weights(r, v, 1.0, 0.99, 0.95)
    np.testing.assert_allclose(w0, ret.normalise(ret.discounted_returns(r, 0.99)), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(w1, ret.normalise(ret.gae(r, v, 0.99, 0.95)), rtol=1e-5, atol=1e-5)


def test_policy_gradient_pushes_up_actions_with_positive_weight():
    """d/dmu of -sum w ln pi = -sum w (a - mu) / sigma^2: descending it moves mu towards a where w > 0."""
    a = jnp.array([1.0, -1.0])
    w = jnp.array([1.0, -1.0])
    grad = jax.grad(lambda mu: losses.actor_loss(losses.gaussian_log_prob(a, mu, jnp.zeros(())), w))(jnp.zeros(2))
    np.testing.assert_allclose(grad, [-1.0, -1.0])


def test_critic_loss_is_scaled_mse():
    assert float(losses.critic_loss(jnp.array([0.0, 100.0]), jnp.array([100.0, 100.0]), 100.0)) == pytest.approx(0.5)


def test_mean_slope_scales_the_bounded_mean_at_zero_only():
    """mu = bound tanh(slope raw / bound): slope 10 multiplies small means by 10 and keeps the
    bound; slope 1 (the default) is today's network bit for bit."""
    obs = jnp.array([[0.5, -0.2, 0.3, 0.1], [3.0, 2.0, -1.0, 0.5]])
    params = networks.init_params(jax.random.PRNGKey(0), networks.NetConfig())["actor"]
    big = jax.tree.map(lambda x: x * 300.0, params)  # drives the raw output far beyond the bound
    mu1, _ = networks.actor_apply(networks.NetConfig(), params, obs)
    mu10, _ = networks.actor_apply(networks.NetConfig(mean_slope=10.0), params, obs)
    np.testing.assert_allclose(mu10, 10.0 * mu1, rtol=1e-3)  # |mu| << bound: linear part of tanh
    sat, _ = networks.actor_apply(networks.NetConfig(mean_slope=10.0), big, obs)
    assert np.all(np.abs(np.asarray(sat)) <= 10.0) and np.max(np.abs(np.asarray(sat))) > 9.9


@pytest.mark.slow
def test_a_critic_that_sees_time_can_fit_a_value_that_depends_on_time():
    """critic_time adds tau = t / duration as an input. On a target that depends on t alone (the
    state is the same at every step, as when the pitch sits on the reference), V(s) can at best
    fit the target's mean, V(s, t) fits the target itself."""
    import optax
    tau = jnp.linspace(0.0, 1.0, 600, endpoint=False)
    obs = jnp.zeros((600, 4))
    target = -100.0 * (1.0 - tau)  # e.g. the return still to come falls linearly to 0
    errs = {}
    for with_time in (False, True):
        cfg = networks.NetConfig(critic_time=with_time)
        params = networks.init_params(jax.random.PRNGKey(0), cfg)["critic"]
        opt = optax.adam(1e-3)
        state = opt.init(params)

        @jax.jit
        def step(p, s):
            g = jax.grad(lambda q: losses.critic_loss(networks.critic_apply(cfg, q, obs, tau), target, 100.0))(p)
            u, s = opt.update(g, s, p)
            return optax.apply_updates(p, u), s

        for _ in range(1500):
            params, state = step(params, state)
        v = networks.critic_apply(cfg, params, obs, tau)
        errs[with_time] = float(jnp.sqrt(jnp.mean((v - target) ** 2)))
    assert errs[False] == pytest.approx(float(jnp.std(target)), rel=0.02)  # the mean, nothing more
    assert errs[True] < 0.05 * errs[False], errs
    with pytest.raises(ValueError, match="tau"):
        networks.critic_apply(networks.NetConfig(critic_time=True), params, obs)
