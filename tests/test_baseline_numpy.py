"""The NumPy baseline of the benchmark computes what the JAX trainer computes (float64).

With the same weights and data: the hand-written backprop equals jax.grad of pg.loss_fn for
actor and critic, the hand-written clip + Adam equals pg.optimiser, and the Python-loop episode
equals rollout.episode. That makes the benchmark's speed-up a like-for-like comparison.
"""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from aerojax import env, networks, reference, rollout, run
from aerojax.learners import pg

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import baseline_numpy as bn  # noqa: E402


def _to_flax(p):
    tree = {f"layer_{i}": {"kernel": jnp.asarray(p[2 * i]), "bias": jnp.asarray(p[2 * i + 1])} for i in range(4)}
    if len(p) == 9:
        tree["log_std"] = jnp.asarray(p[8])
    return tree


def _from_flax(tree):
    out = [np.asarray(tree[f"layer_{i}"][k]) for i in range(4) for k in ("kernel", "bias")]
    return out + ([np.asarray(tree["log_std"])] if "log_std" in tree else [])


def _close(a, b, rtol=1e-9):
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=rtol, atol=rtol * max(1.0, np.max(np.abs(y))))


@pytest.mark.slow
def test_numpy_baseline_matches_the_jax_trainer(x64):
    rng = np.random.default_rng(1)
    actor = bn.init_mlp(rng, 1.0) + [np.asarray(0.3)]  # output gain 1: mu leaves the linear part of its tanh
    critic = bn.init_mlp(rng, 1.0)
    for p in actor[1:8:2] + critic[1::2]:
        p += 0.1 * rng.standard_normal(p.shape)  # non-zero biases
    cfg = run.TrainConfig(episodes=10)

    # gradients on a short random batch: hand-written backprop vs jax.grad of pg.loss_fn
    n = 24
    obs = rng.standard_normal((n, 4))
    obs[:, 1] *= 3.0
    d_hat, rew = 4.0 * rng.standard_normal(n), -rng.uniform(0.0, 3.0, n)
    la, lc, ga, gc, g0 = bn.losses_and_grads(actor, critic, obs, d_hat, rew)
    traj = rollout.Trajectory(obs=jnp.asarray(obs), d_hat=jnp.asarray(d_hat), voltage=jnp.zeros(n),
                              eta_next=jnp.zeros(n), reward=jnp.asarray(rew), final=jnp.zeros(2))
    params = {"actor": _to_flax(actor), "critic": _to_flax(critic)}
    (loss, (g0_jax, _)), grads = jax.jit(jax.value_and_grad(
        lambda p: pg.loss_fn(cfg, p, jnp.asarray(1.0), traj), has_aux=True))(params)
    assert grads["actor"]["layer_0"]["kernel"].dtype == jnp.float64
    np.testing.assert_allclose(la + lc, loss, rtol=1e-10)
    np.testing.assert_allclose(g0, g0_jax, rtol=1e-12)
    _close(ga, _from_flax(grads["actor"]))
    _close(gc, _from_flax(grads["critic"]))

    # three updates of clip + Adam with a decaying rate: clipped once, then below the clip norm
    kappa = 1e-2
    opt = pg.optimiser(kappa, cfg)

    @jax.jit
    def update(p, state, scale):
        upd, state = opt.update(jax.tree.map(lambda x: scale * x, grads["actor"]), state, p)
        return optax.apply_updates(p, upd), state

    assert 1e-3 * optax.tree.norm(grads["actor"]) < cfg.max_grad_norm < optax.tree.norm(grads["actor"])
    adam, p_np = bn.Adam(actor, kappa, cfg.episodes), [p.copy() for p in actor]
    p_jax, state = params["actor"], opt.init(params["actor"])
    for scale in (1.0, 1e-3, 1e-4):
        p_jax, state = update(p_jax, state, scale)
        adam.step(p_np, [scale * g for g in ga])
    _close(p_np, _from_flax(p_jax), rtol=1e-8)

    # the Python-loop episode vs rollout.episode (50 control steps, same weights and noise)
    steps, ref = 50, reference.Reference(amplitude=0.7, omega=0.6)
    x0, xi = np.array([0.8, 0.05]), rng.standard_normal(steps)
    obs_np, d_np, eta_np, final_np = bn.episode(actor, x0, xi, ref.amplitude, ref.omega, steps)

    def d_hat_fn(o, xi_k):
        return networks.d_hat_train(cfg.net, params["actor"], o, xi_k)

    p = env.paper_params(timing=env.EpisodeSpec(duration=steps * bn.CONTROL_DT), reference=ref)
    tr = rollout.episode(p, env.init_state(p, jnp.asarray(x0)), d_hat_fn, jnp.asarray(xi))
    # env.time_of is float32 even under x64, hence the looser tolerance
    _close([obs_np, d_np, eta_np, np.array(final_np), bn.rewards_of(eta_np)],
           [tr.obs, tr.d_hat, tr.eta_next, tr.final, tr.reward], rtol=1e-6)
