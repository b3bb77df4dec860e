"""REINFORCE and REINFORCE-with-baseline (the paper's learners): one update per episode.

Per episode n of a run (episodes.episode_start: keys, plant, reference, x0 and noise from the
run's key and n alone): the rollout with d_hat_k = mu(s_k) + sigma xi_k (Eq. (13)) and rewards
r_k (Eq. (15)); the loss (losses.py: the actor's (11) plus w_baseline x the critic's (12); GAE
and normalised advantages with a baseline, normalised G_t without); per network the gradient
clipped to global norm max_grad_norm (0.5) and an Adam step with the learning rate
kappa (1 - u / episodes) after u updates (linear decay to 0 over the horizon). Vanilla
REINFORCE (w_baseline = 0) trains in programs without the critic (`critic = False`), with the
same numbers. With memory (aerojax.memory: the integral of eta as an input, or the FL + PI base)
the rollout carries the integrator, the networks see its features and the Gaussian (13) is over
the learned term u (d_hat = base + u).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from aerojax import env, episodes, losses, memory, networks, returns, rollout, run, stopping
from aerojax.learners import base
from aerojax.run import Hyper, TrainConfig


@struct.dataclass
class State:
    """Complete state of one policy-gradient run (every leaf gains a leading run axis when batched):
    the networks and their Adam states, and what every run has (learners.base); `hyper` holds its
    traced scalars (kappa, w_baseline and the HYPER names a grid varies, run.Hyper)."""

    params: dict
    opt_actor: optax.OptState
    opt_critic: optax.OptState
    stop: stopping.StopState
    stop_eval: stopping.StopState
    key: jax.Array
    reason: jax.Array  # RUNNING, EARLY_STOP, BUDGET or DIVERGED
    hyper: Hyper

    @property
    def episode(self) -> jax.Array:
        """Episodes done."""
        return self.stop.n


def linear_decay(kappa: jax.Array, episodes) -> optax.Schedule:
    """lr = kappa (1 - u / episodes) after u updates, 0 from u = episodes on (to float32 rounding):
    optax.linear_schedule(kappa, 0, episodes), whose checks (`episodes <= 0`) need a Python int,
    for a budget that is a Python int or a program's traced datum (run.RUNTIME). u / episodes is
    computed as u * (1 / episodes), which is what XLA makes of optax's division by a constant, so
    both give optax's bits (tests/test_runtime_numbers.py)."""
    episodes = jnp.asarray(episodes, jnp.int32)

    def schedule(count):
        count = jnp.clip(count - 0, 0, episodes)
        frac = 1 - count.astype(jnp.float32) * (1.0 / episodes.astype(jnp.float32))
        return (kappa - 0.0) * (frac ** 1) + 0.0
    return schedule


def optimiser(kappa: jax.Array, cfg: TrainConfig, h: Hyper | None = None) -> optax.GradientTransformation:
    """Global-norm clipping (at h's max_grad_norm, default cfg's) then Adam with
    lr = kappa (1 - u / episodes) after u updates (episodes: h's budget, a program's datum)."""
    h = run.resolve(cfg, h)
    return optax.chain(optax.clip_by_global_norm(h.max_grad_norm), optax.adam(linear_decay(kappa, h.episodes)))


def init(cfg: TrainConfig, params: dict, h: Hyper, common: dict) -> State:
    """A fresh run from its drawn networks (networks.init_params): Adam states and the common fields."""
    opt = optimiser(h.kappa, cfg, h)
    return State(params=params, opt_actor=opt.init(params["actor"]), opt_critic=opt.init(params["critic"]), **common)


def collect(cfg: TrainConfig, actor_params, key: jax.Array, n: jax.Array,
            h: Hyper | None = None) -> rollout.Trajectory:
    """Roll out episode n of a run (episodes.episode_start) with the stochastic policy of Eq. (13); the
    trajectory keeps the actor's hidden activations of every step (traj.aux) for the update."""
    h = run.resolve(cfg, h)
    params, state0, xi = episodes.episode_start(cfg, h, key, n)
    mem = memory.of(cfg, h)
    if mem is None:
        return rollout.episode(params, state0,
                               lambda obs, xi_k: networks.d_hat_train_trace(cfg.net, actor_params, obs, xi_k, h), xi,
                               with_aux=True)

    def act(obs, xi_k, c):  # d_hat = base + u, u ~ N(mu(features), sigma^2): the Gaussian is over u
        x = memory.features(mem, obs, c)
        u, hidden = networks.d_hat_train_trace(cfg.net, actor_params, x, xi_k, h)
        return memory.base_term(mem, obs, c) + u, {"hidden": hidden, "inputs": x, "action": u}
    observer = (memory.init(mem, env.observe(state0)), lambda c, obs, v: memory.update(mem, c, obs, v))
    return rollout.episode(params, state0, act, xi, with_aux=True, observer=observer)


def taken(traj: rollout.Trajectory) -> tuple[jax.Array, jax.Array, tuple | None]:
    """(the networks' inputs (T, n_inputs), the action of the Gaussian (13) (T,), the recorded
    hidden activations or None) of an episode: s and d_hat for the plain compensator; with memory
    (aerojax.memory) the inputs with the integral and the learned term u = d_hat - base."""
    if isinstance(traj.aux, dict):
        return traj.aux["inputs"], traj.aux["action"], traj.aux["hidden"]
    return traj.obs, traj.d_hat, traj.aux


def _actor(cfg: TrainConfig, h: Hyper, actor_params, traj: rollout.Trajectory) -> tuple[jax.Array, jax.Array]:
    """(mu, log_std) over the episode's states: from the activations the rollout recorded (no
    second forward pass; networks.actor_replay) when it recorded them, else recomputed."""
    inputs, _, hidden = taken(traj)
    if hidden is None:
        return networks.actor_apply(cfg.net, actor_params, inputs, h)
    return networks.actor_replay(cfg.net, actor_params, inputs, hidden, h)


def loss_fn(cfg: TrainConfig, params: dict, w_baseline: jax.Array, traj: rollout.Trajectory,
            h: Hyper | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """Actor loss (11) plus w_baseline * critic loss (12) for one episode; aux = (G_0, the
    diagnostics (critic RMS error, mean |mu|, max |mu|)). Scalars from h (default cfg's)."""
    h = run.resolve(cfg, h)
    mu, log_std = _actor(cfg, h, params["actor"], traj)
    tau = rollout.control_times(cfg.spec) / cfg.spec.duration
    inputs, action, _ = taken(traj)
    values = networks.critic_apply(cfg.net, params["critic"], inputs, tau, h)
    weights, g = losses.policy_weights(traj.reward, values, w_baseline, h.gamma, h.gae_beta)
    la = losses.actor_loss(losses.gaussian_log_prob(action, mu, log_std), weights)
    lc = losses.critic_loss(values, g, h.value_scale)
    diag = jnp.stack([jnp.sqrt(jnp.mean((values - g) ** 2)), jnp.mean(jnp.abs(mu)), jnp.max(jnp.abs(mu))])
    return la + w_baseline * lc, (g[0], jax.lax.stop_gradient(diag))


def actor_only_loss(cfg: TrainConfig, actor_params: dict, traj: rollout.Trajectory,
                    h: Hyper | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """Vanilla REINFORCE's loss without the critic it does not use: the actor loss (11) with the
    normalised G_t. The same numbers as `loss_fn` with w_baseline = 0 (0 * A + G = G, and the
    critic term has no actor gradient), at the cost of the actor alone; the critic's RMS error in
    the diagnostics is NaN (a REINFORCE run has no trained critic)."""
    h = run.resolve(cfg, h)
    mu, log_std = _actor(cfg, h, actor_params, traj)
    g = returns.discounted_returns(traj.reward, h.gamma)
    la = losses.actor_loss(losses.gaussian_log_prob(taken(traj)[1], mu, log_std),
                           jax.lax.stop_gradient(returns.normalise(g)))
    diag = jnp.stack([jnp.full((), jnp.nan, g.dtype), jnp.mean(jnp.abs(mu)), jnp.max(jnp.abs(mu))])
    return la, (g[0], jax.lax.stop_gradient(diag))


def update(cfg: TrainConfig, s: State,
           critic: bool = True) -> tuple[State, rollout.Trajectory, jax.Array, jax.Array]:
    """Episode s.episode of a run and one optimiser step: (state with new parameters and Adam
    states, the episode's trajectory, its return G_0, the diagnostics of OUTPUTS[4:]). Stopping
    state and status are unchanged. critic = False (static; only for REINFORCE runs, w_baseline =
    0) skips the critic's forward and backward pass: its gradient is then the exact zero that
    w_baseline = 0 gives, and Adam still sees it, so every result is the same."""
    h = run.resolve(cfg, s.hyper)
    traj = collect(cfg, s.params["actor"], s.key, s.episode, h)
    if critic:
        grads, (g0, diag) = jax.grad(lambda p: loss_fn(cfg, p, h.w_baseline, traj, h), has_aux=True)(s.params)
    else:
        g_actor, (g0, diag) = jax.grad(lambda p: actor_only_loss(cfg, p, traj, h), has_aux=True)(s.params["actor"])
        grads = {"actor": g_actor, "critic": jax.tree.map(jnp.zeros_like, s.params["critic"])}
    norms = jnp.stack([optax.tree.norm(grads["actor"]), optax.tree.norm(grads["critic"])])
    opt = optimiser(h.kappa, cfg, h)
    upd_a, opt_a = opt.update(grads["actor"], s.opt_actor, s.params["actor"])
    upd_c, opt_c = opt.update(grads["critic"], s.opt_critic, s.params["critic"])
    params = {"actor": optax.apply_updates(s.params["actor"], upd_a),
              "critic": optax.apply_updates(s.params["critic"], upd_c)}
    return s.replace(params=params, opt_actor=opt_a, opt_critic=opt_c), traj, g0, jnp.concatenate([norms, diag])


def episode(cfg: TrainConfig, h: Hyper, s: State, critic: bool = True):
    """The interface's episode (learners.base): `update` (h: the run's resolved scalars, as
    run.resolve(cfg, s.hyper) gives them)."""
    return update(cfg, s, critic)


LEARNER = base.Learner("pg", networks.init_params, init, episode)
"""The policy-gradient learner: REINFORCE-with-baseline and vanilla REINFORCE."""
