"""The PyTorch baseline of the benchmark computes what the JAX trainer computes (float64).

With the same weights and data, the networks made double: the Python-loop episode equals
rollout.episode (and baseline_numpy.episode), autograd's gradients of the torch losses equal
jax.grad of pg.loss_fn for actor and critic, and clip_grad_norm_ + torch.optim.Adam + LambdaLR
equal pg.optimiser over three steps (clipped once, then below the clip norm, decaying rate).
torch is an optional benchmark extra: the test is skipped where it is not installed.
"""

import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

from aerojax import env, networks, reference, rollout, run  # noqa: E402
from aerojax.learners import pg

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import baseline_numpy as bn  # noqa: E402
import baseline_torch as bt  # noqa: E402


def _layers(net):
    return [m for m in net.torso if isinstance(m, torch.nn.Linear)]


def _to_flax(net, grad=False):
    """The flax tree of a torch Actor/Critic's parameters (or of their .grad)."""
    val = (lambda t: t.grad) if grad else (lambda t: t)
    tree = {f"layer_{i}": {"kernel": jnp.asarray(val(lin.weight).detach().numpy().T),
                           "bias": jnp.asarray(val(lin.bias).detach().numpy())} for i, lin in enumerate(_layers(net))}
    if isinstance(net, bt.Actor):
        tree["log_std"] = jnp.asarray(val(net.log_std).detach().numpy())
    return tree


def _close(a, b, rtol=1e-9):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape
        np.testing.assert_allclose(x, y, rtol=rtol, atol=rtol * max(1.0, np.max(np.abs(y))))


def test_torch_baseline_matches_the_jax_trainer(x64):
    rng = np.random.default_rng(2)
    actor_np = bn.init_mlp(rng, 1.0) + [np.asarray(0.3)]  # output gain 1: mu leaves the linear part of its tanh
    critic_np = bn.init_mlp(rng, 1.0)
    for p in actor_np[1:8:2] + critic_np[1::2]:
        p += 0.1 * rng.standard_normal(p.shape)  # non-zero biases
    actor, critic = bt.Actor(actor_np, torch.float64), bt.Critic(critic_np, torch.float64)
    params = {"actor": _to_flax(actor), "critic": _to_flax(critic)}
    assert actor.log_std.dtype == torch.float64 and params["actor"]["layer_0"]["kernel"].dtype == jnp.float64
    cfg = run.TrainConfig(episodes=10)

    # the Python-loop episode vs rollout.episode and baseline_numpy.episode (50 steps, same noise)
    steps, ref = 50, reference.Reference(amplitude=0.7, omega=0.6)
    x0, xi = np.array([0.8, 0.05]), rng.standard_normal(steps)
    obs, d_hat, eta, final = bt.episode(actor, x0, xi, ref.amplitude, ref.omega, steps)
    assert obs.dtype == d_hat.dtype == torch.float64 and not obs.requires_grad
    obs_np, d_np, eta_np, final_np = bn.episode(actor_np, x0, xi, ref.amplitude, ref.omega, steps)
    _close([obs.numpy(), d_hat.numpy(), eta, np.array(final)], [obs_np, d_np, eta_np, np.array(final_np)], rtol=1e-11)
    assert np.ptp(d_hat.numpy()) > 1.0  # the actor does move the compensation

    def d_hat_fn(o, xi_k):
        return networks.d_hat_train(cfg.net, params["actor"], o, xi_k)

    p = env.paper_params(timing=env.EpisodeSpec(duration=steps * bn.CONTROL_DT), reference=ref)
    tr = rollout.episode(p, env.init_state(p, jnp.asarray(x0)), d_hat_fn, jnp.asarray(xi))
    # env.time_of is float32 even under x64, hence the looser tolerance
    _close([obs.numpy(), d_hat.numpy(), eta, np.array(final), bn.rewards_of(eta)],
           [tr.obs, tr.d_hat, tr.eta_next, tr.final, tr.reward], rtol=1e-6)

    # losses and autograd's gradients on a random batch vs jax.grad of pg.loss_fn
    n = 24
    obs = rng.standard_normal((n, 4))
    obs[:, 1] *= 3.0
    d_hat, rew = 4.0 * rng.standard_normal(n), -rng.uniform(0.0, 3.0, n)
    la, lc, g0 = bt.losses(actor, critic, torch.from_numpy(obs), torch.from_numpy(d_hat), rew)
    (la + lc).backward()
    traj = rollout.Trajectory(obs=jnp.asarray(obs), d_hat=jnp.asarray(d_hat), voltage=jnp.zeros(n),
                              eta_next=jnp.zeros(n), reward=jnp.asarray(rew), final=jnp.zeros(2))
    (loss, (g0_jax, _)), grads = jax.jit(jax.value_and_grad(
        lambda q: pg.loss_fn(cfg, q, jnp.asarray(1.0), traj), has_aux=True))(params)
    assert grads["actor"]["layer_0"]["kernel"].dtype == jnp.float64
    np.testing.assert_allclose((la + lc).item(), loss, rtol=1e-10)
    np.testing.assert_allclose(g0, g0_jax, rtol=1e-12)
    _close(_to_flax(actor, grad=True), grads["actor"])
    _close(_to_flax(critic, grad=True), grads["critic"])

    # three clip + Adam steps with a decaying rate: clipped once, then below the clip norm
    kappa = 1e-2
    opt = pg.optimiser(kappa, cfg)

    @jax.jit
    def update(q, state, scale):
        upd, state = opt.update(jax.tree.map(lambda x: scale * x, grads["actor"]), state, q)
        return optax.apply_updates(q, upd), state

    assert 1e-3 * optax.tree.norm(grads["actor"]) < cfg.max_grad_norm < optax.tree.norm(grads["actor"])
    g_torch = [q.grad.clone() for q in actor.parameters()]
    opt_t, sched = bt.optimiser(actor, kappa, cfg.episodes)
    q_jax, state = params["actor"], opt.init(params["actor"])
    for scale in (1.0, 1e-3, 1e-4):
        q_jax, state = update(q_jax, state, scale)
        for q, g in zip(actor.parameters(), g_torch):
            q.grad = scale * g
        bt.step(actor, opt_t, sched)
    assert sched.get_last_lr() == [pytest.approx(kappa * 0.7)]
    # clip_grad_norm_ divides by norm + 1e-6 where optax divides by norm: a relative 1e-6 on step 1
    _close(_to_flax(actor), q_jax, rtol=1e-8)
    assert not np.allclose(np.asarray(q_jax["log_std"]), 0.3)  # the steps did move the parameters


def test_torch_baseline_run_smoke():
    res = bt.run(1, seed=3)
    assert res["impl"] == "torch_loop" and res["episodes"] == 1 and res["threads"] == 1
    assert res["episodes_per_s"] > 0 and np.isfinite(res["mean_return"]) and res["mean_return"] < 0
