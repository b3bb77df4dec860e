"""The gymnax-compatible environment: gymnax's own API (auto-reset, spaces, PureJaxRL's LogWrapper)
drives aerojax's env.step, bit for bit."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnax = pytest.importorskip("gymnax")
from gymnax.wrappers.purerl import LogWrapper  # noqa: E402

from aerojax import env, run  # noqa: E402
from aerojax import gymnax_env  # noqa: E402
from aerojax.gymnax_env import AeroPitchGymnax  # noqa: E402


def _same(a, b):
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in
               zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


@pytest.mark.slow
def test_gymnax_steps_are_env_steps_bit_for_bit_and_reset_at_the_time_limit():
    g = AeroPitchGymnax()
    p = g.params
    ref_step = jax.jit(functools.partial(env.step, params=p))
    key = jax.random.PRNGKey(3)
    obs, st = g.reset(key)  # params None: default_params, constants of the compiled step
    _, st_ref = env.reset(key, p)
    assert _same(st, st_ref) and obs.shape == (5,)
    actions = np.asarray(jax.random.uniform(jax.random.PRNGKey(1), (p.timing.steps + 3,), minval=-1.3, maxval=1.3))
    rewards = []
    for k, a in enumerate(actions):
        key, sub = jax.random.split(key)
        k_step, k_reset = jax.random.split(sub)  # as gymnax's Environment.step splits it
        obs, new, r, done, info = g.step(sub, st, jnp.array([a], jnp.float32))
        d_hat = jnp.float32(np.clip(a, -1, 1)) * jnp.float32(10.0)
        o_ref, s_ref, r_ref, done_ref, i_ref = ref_step(k_step, st, d_hat)
        assert np.array_equal(r, r_ref) and bool(done) == bool(done_ref) and info["d_hat"] == d_hat
        assert np.array_equal(info["voltage"], i_ref["voltage"])
        rewards.append(float(r))
        if k == p.timing.steps - 1:  # the 60 s limit: auto-reset to the episode reset_env draws
            assert bool(done) and bool(info["truncated"]) and info["discount"] == 1.0
            o_new, s_new = env.reset(k_reset, p)
            assert _same(new, s_new) and obs[4] == 0.0
            # the reference's rates are computed from the (equal) state in another fusion context
            np.testing.assert_allclose(obs[:4], o_new, rtol=1e-6, atol=1e-7)
        else:
            assert not bool(done)
            assert _same(new, s_ref) and np.array_equal(obs[:4], o_ref) and obs[4] == s_ref.t
        st = new
    assert np.all(np.isfinite(rewards)) and max(rewards) <= 0.0  # r = -|eta| ln(1 + t) <= 0


@pytest.mark.slow
def test_a_purejaxrl_style_scan_over_a_batch_of_environments():
    """PureJaxRL's recipe unchanged: LogWrapper, vmapped reset/step over a batch of params, random
    actions from action_space, lax.scan; the logged episode returns are the sums of the rewards."""
    base = AeroPitchGymnax.from_config(run.TrainConfig(lam=2.5))
    assert float(base.params.controller.lam) == 2.5 and base.action_bound == 10.0
    g = LogWrapper(base)
    n, steps = 3, 2 * base.params.timing.steps
    one = base.default_params
    params = jax.tree.map(lambda x: jnp.stack([x] * n), one)
    params = params.replace(env=params.env.replace(ref_spread=jnp.array([0.0, 0.1, 0.2])))
    obs, state = jax.vmap(g.reset)(jax.random.split(jax.random.PRNGKey(0), n), params)
    space = base.action_space(one)

    def body(carry, key):
        obs, state = carry
        k_act, k_step = jax.random.split(key)
        a = jax.vmap(space.sample)(jax.random.split(k_act, n))
        obs, state, r, done, info = jax.vmap(g.step)(jax.random.split(k_step, n), state, a, params)
        return (obs, state), (r, done, info["returned_episode"], info["returned_episode_returns"], obs)

    _, (r, done, ended, returns, seen) = jax.jit(lambda c: jax.lax.scan(body, c, jax.random.split(jax.random.PRNGKey(1), steps)))(
        (obs, state))
    r, done, ended, returns = map(np.asarray, (r, done, ended, returns))
    assert np.array_equal(np.nonzero(done[:, 0])[0], [599, 1199]) and np.array_equal(done, ended)
    for i in range(n):
        np.testing.assert_allclose(returns[599, i], r[:600, i].sum(), rtol=1e-5)
        np.testing.assert_allclose(returns[1199, i], r[600:, i].sum(), rtol=1e-5)
    box = base.observation_space(one)
    assert bool(jnp.all(jax.vmap(jax.vmap(box.contains))(seen)))
    assert space.shape == (1,) and float(space.low) == -1.0 and base.num_actions == 1


def test_make_returns_the_env_and_its_default_params_as_gymnax_make_does():
    g, params = gymnax_env.make("AeroPitch-v0")
    assert isinstance(g, AeroPitchGymnax) and _same(params, g.default_params) and g.name == "AeroPitch-v0"
    assert params.max_steps_in_episode == 600 and params.action_bound == 10.0
    obs, state = g.reset(jax.random.PRNGKey(0), params)
    assert g.observation_space(params).contains(obs)
    obs, state, reward, done, info = g.step(jax.random.PRNGKey(1), state, g.action_space(params).sample(jax.random.PRNGKey(2)),
                                            params)
    assert obs.shape == (5,) and float(reward) <= 0.0 and not bool(done) and float(state.t) == pytest.approx(0.1)
    lighter, p2 = gymnax_env.make("AeroPitch-v0", params=env.paper_params(alpha_limit=0.6), action_bound=5.0)
    assert p2.action_bound == 5.0 and float(p2.env.alpha_limit) == 0.6 and lighter.action_bound == 5.0
    assert gymnax_env.registered_envs == ("AeroPitch-v0",)


@pytest.mark.parametrize("bad", ["Pendulum-v1", "aerojax/AeroPitch-v0", ""])
def test_make_of_an_unknown_id_is_one_line_listing_the_ids(bad):
    with pytest.raises(ValueError) as exc:
        gymnax_env.make(bad)
    assert str(exc.value) == f"env_id: got {bad!r}; expected one of AeroPitch-v0"
