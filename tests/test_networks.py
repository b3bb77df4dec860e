"""The actor's recorded forward pass (networks.actor_trace) and the update that differentiates
through it (networks.actor_replay) against Flax's module and jax.grad of a recomputation; the plain
parameter layers and the one forward pass."""

import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import networks, run, train
from aerojax.learners import pg


def _params(cfg, dtype=jnp.float32):
    p = networks.init_params(jax.random.PRNGKey(0), cfg)["actor"]
    noise = iter(jax.random.split(jax.random.PRNGKey(3), 16))
    return jax.tree.map(lambda x: (x + 0.2 * jax.random.normal(next(noise), x.shape)).astype(dtype), p)


def _flax(p):
    """Plain layers renamed back to Flax's Dense_i (the module's own parameter names)."""
    return {(f"Dense_{k[6:]}" if k.startswith("layer_") else k): v for k, v in p.items()}


@pytest.mark.slow
def test_the_one_forward_pass_is_the_flax_module_bit_for_bit():
    """actor_forward over the plain layers = flax's Actor module (which defines the architecture
    and draws the initial weights), batched and one state at a time as the rollout calls it; the
    same for the critic."""
    cfg = networks.NetConfig()
    p = _params(cfg)
    obs = jax.random.normal(jax.random.PRNGKey(1), (600, 4))
    mu, log_std = networks.Actor(cfg).apply({"params": _flax(p)}, obs)
    mu2, log_std2, hidden = networks.actor_forward(cfg, p, obs)
    np.testing.assert_array_equal(mu, mu2)
    assert log_std == log_std2 and [h.shape for h in hidden] == [(600, 64)] * 3
    one = jax.jit(lambda o: networks.actor_forward(cfg, p, o)[0])
    np.testing.assert_array_equal(one(obs[7]), jax.jit(lambda o: networks.Actor(cfg).apply({"params": _flax(p)}, o)[0])(obs[7]))
    for c in (cfg, networks.NetConfig(critic_time=True, hidden=(16, 8))):
        q = networks.init_params(jax.random.PRNGKey(2), c)["critic"]
        tau = jnp.linspace(0.0, 1.0, 600)
        np.testing.assert_array_equal(networks.critic_apply(c, q, obs, tau),
                                      networks.Critic(c).apply({"params": _flax(q)}, obs, tau))


def test_parameters_are_plain_layers_and_take_traced_initial_scalars():
    """init_params gives layer_i/{kernel, bias} and log_std; a traced last-layer gain and initial
    log sigma give the static configuration's parameters bit for bit."""
    cfg = networks.NetConfig(actor_out_gain=0.05, log_std_init=-0.5)
    p = networks.init_params(jax.random.PRNGKey(0), cfg)
    assert sorted(p["actor"]) == ["layer_0", "layer_1", "layer_2", "layer_3", "log_std"]
    assert sorted(p["critic"]) == ["layer_0", "layer_1", "layer_2", "layer_3"]
    assert float(p["actor"]["log_std"]) == -0.5

    @jax.jit
    def traced(gain, log_std):
        return networks.init_params(jax.random.PRNGKey(0), networks.NetConfig(),
                                    types.SimpleNamespace(actor_out_gain=gain, log_std_init=log_std))

    q = traced(jnp.float32(0.05), jnp.float32(-0.5))
    for x, y in zip(jax.tree.leaves(p), jax.tree.leaves(q), strict=True):
        np.testing.assert_array_equal(x, y)
    base = networks.init_params(jax.random.PRNGKey(0), networks.NetConfig())["actor"]["layer_3"]["kernel"]
    np.testing.assert_allclose(p["actor"]["layer_3"]["kernel"], 5.0 * base, rtol=1e-6)


@pytest.mark.parametrize("cfg", [networks.NetConfig(),
                                 networks.NetConfig(hidden=(32, 16), obs_scale=(1.0, 2.0, 0.5, 3.0), mean_slope=3.0)])
@pytest.mark.slow
def test_replay_gradient_is_the_recomputed_gradient(x64, cfg):
    """In float64: the gradient through the recorded activations equals jax.grad of the Flax actor
    (to 1e-13), for every layer and log sigma, including another depth, obs scaling and slope."""
    p = _params(cfg, jnp.float64)
    obs = jax.random.normal(jax.random.PRNGKey(1), (600, 4), jnp.float64)
    a = jax.random.normal(jax.random.PRNGKey(2), (600,), jnp.float64)
    trace = jax.jit(lambda q: networks.actor_trace(cfg, q, obs)[2])  # each computation one program
    hidden = trace(p)

    def loss(apply):
        def f(q):
            mu, log_std = apply(q)
            return jnp.sum(jnp.sin(a) * (a - mu) ** 2 * jnp.exp(-log_std)) + log_std
        return f

    replay = jax.jit(lambda q, h: jax.grad(loss(lambda r: networks.actor_replay(cfg, r, obs, h)))(q))
    g_ref = jax.jit(jax.grad(loss(lambda q: networks.actor_apply(cfg, q, obs))))(p)
    g_rep = replay(p, hidden)
    for x, y in zip(jax.tree.leaves(g_rep), jax.tree.leaves(g_ref), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-13 * float(jnp.max(jnp.abs(y))))
    # a stale record (activations of other parameters) gives another gradient: the record is used
    stale = trace(jax.tree.map(lambda x: 1.1 * x, p))
    g_stale = replay(p, stale)
    assert not np.allclose(g_stale["layer_0"]["kernel"], g_ref["layer_0"]["kernel"], rtol=1e-3)


@pytest.mark.slow
def test_training_loss_with_the_record_equals_the_recomputed_loss():
    """pg.loss_fn on a collected trajectory (with its record) and on the same trajectory without
    it (actor recomputed): the same loss and gradients to float32 rounding."""
    cfg = run.TrainConfig()
    s = train.init_state(cfg, jnp.uint32(4), run.Hyper(kappa=jnp.float32(1e-4), w_baseline=jnp.float32(1.0)))
    traj = pg.collect(cfg, s.params["actor"], s.key, s.episode)
    assert traj.aux is not None
    bare = dataclasses.replace(traj, aux=None)
    for w in (1.0, 0.0):
        (l1, _), g1 = jax.value_and_grad(lambda p: pg.loss_fn(cfg, p, jnp.float32(w), traj), has_aux=True)(s.params)
        (l2, _), g2 = jax.value_and_grad(lambda p: pg.loss_fn(cfg, p, jnp.float32(w), bare), has_aux=True)(s.params)
        assert float(l1) == pytest.approx(float(l2), rel=1e-5)
        for x, y in zip(jax.tree.leaves(g1), jax.tree.leaves(g2), strict=True):
            np.testing.assert_allclose(x, y, rtol=2e-4, atol=2e-4 * float(jnp.max(jnp.abs(y))))
