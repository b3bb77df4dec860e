"""Soft actor-critic (SAC) of the same compensator: an off-policy learner for few episodes.

The actor is the paper's: the bounded mean (14) of the same network, and the stochastic policy
(13), d_hat ~ N(mu_theta(s), sigma^2) with one learned log sigma, not squashed: the deployed
compensator is the mean, exactly as for the REINFORCE runs (evaluate, export and deploy read
params["actor"] alone). What SAC adds, in the variant of Haarnoja et al. (2018b) as
Stable-Baselines3 implements it (the peer of the benchmark), with its defaults where we have no
reason to differ:
- twin critics Q_1, Q_2 (s, d_hat) -> return, the actor's torso (tanh, cfg.net.hidden), input
  (s / obs_scale, d_hat / mean_bound) and, with cfg.net.critic_time, t / duration; output
  sac_q_scale x the last layer (returns of O(-10) to O(-100) at gamma 0.99);
- target critics, Polyak-averaged after every update with sac_tau (0.005);
- the entropy temperature alpha = exp(log_alpha), tuned so that the policy's entropy approaches
  sac_target_entropy (-1 nats = -dim(action)), from alpha = sac_alpha_init (1);
- a replay buffer of sac_buffer transitions per run (replay.py), on the device;
- sac_updates gradient updates (1) every sac_every control steps (1) once sac_warmup transitions
  (100) are stored, each on a minibatch of sac_batch (256) transitions; Adam with the run's learning rate kappa,
  constant (no decay, no clipping), for actor, critics and log_alpha alike;
- order in an update: the temperature's loss, then the critics' (the target with the
  temperature before its step), then the actor's (through the updated critics), then the targets;
- the discount sac_gamma (0.99); time-limit ends are truncations (bootstrapped), not terminals.
The logged return of an episode stays the paper's G_0 with gamma (0.999), as for REINFORCE.
With memory (aerojax.memory) the integrator is carried through the episode, the networks' input
(and the replay buffer's states) include the integral, and the action stored is the learned term u
(d_hat = base + u).

Losses on a minibatch (a' ~ pi(.|s') and a_pi ~ pi(.|s) reparameterised, a = mu + sigma xi):
  y = r + sac_gamma (min_j Qbar_j(s', a') - alpha ln pi(a'|s'))
  L_Q = 1/2 sum_j mean (Q_j(s, a) - y)^2,  L_pi = mean (alpha ln pi(a_pi|s) - min_j Q_j(s, a_pi)),
  L_alpha = -mean (log_alpha (ln pi(a_pi|s) + target_entropy)).
"""

from __future__ import annotations

import dataclasses
import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from aerojax import env, episodes, losses, memory, networks, replay, returns, rollout
from aerojax.learners import base


class QNet(nn.Module):
    """One critic's architecture and initialisers (orthogonal, gain sqrt(2) hidden, 1 last), used
    for initialisation only; the forward pass is `q_apply` over the plain layers."""

    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = jnp.tanh(nn.Dense(width, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)))(x))
        return nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0))(x)[..., 0]


def q_inputs(net: networks.NetConfig, obs, action, tau, h):
    """(s / obs_scale, d_hat / mean_bound [, tau]) along the last axis."""
    x = [obs / jnp.asarray(networks.input_scale(net), obs.dtype), (action / h.mean_bound)[..., None]]
    if net.critic_time:
        x.append(jnp.broadcast_to(tau, action.shape)[..., None])
    return jnp.concatenate(x, axis=-1)


def networks_init(key: jax.Array, net: networks.NetConfig, scalars=None) -> dict:
    """{'actor': the paper's actor (networks.init_params), 'critic': twin critics, every leaf with a
    leading axis of 2}."""
    k_pg, k1, k2 = jax.random.split(key, 3)
    actor = networks.init_params(k_pg, net, scalars)["actor"]
    x = jnp.zeros((networks.n_inputs(net) + 1 + int(net.critic_time),), jnp.float32)
    q = [networks.plain(QNet(net.hidden).init(k, x)["params"]) for k in (k1, k2)]
    return {"actor": actor, "critic": jax.tree.map(lambda a, b: jnp.stack([a, b]), *q)}


def q_apply(cfg, q_params, obs, action, tau, h) -> jax.Array:
    """Both critics: (2, ...) returns for obs (..., 4), action (...)."""
    x = q_inputs(cfg.net, obs, action, tau, h)

    def one(p):
        ls = networks.layers(p)
        y = x
        for layer in ls[:-1]:
            y = jnp.tanh(networks.dense(layer, y))
        return cfg.sac.sac_q_scale * networks.dense(ls[-1], y)[..., 0]
    return jax.vmap(one)(q_params)


@struct.dataclass
class Learner:
    """What a SAC run learns with, carried through the steps of an episode: params {'actor',
    'critic'}, the target critics, the three Adam states, log_alpha and the replay buffer."""

    params: dict
    target: dict
    opt_actor: optax.OptState
    opt_critic: optax.OptState
    opt_alpha: optax.OptState
    log_alpha: jax.Array
    buffer: replay.Buffer


LEARNER_FIELDS = tuple(f.name for f in dataclasses.fields(Learner))


@struct.dataclass
class SacState(Learner):
    """Complete state of one SAC run: the Learner's fields and what every run has (stopping
    states, data key, status, traced scalars), so the scheduler, checkpoints and evaluation
    treat it as any run's (learners.base)."""

    stop: object
    stop_eval: object
    key: jax.Array
    reason: jax.Array
    hyper: object

    @property
    def episode(self) -> jax.Array:
        """Episodes done."""
        return self.stop.n

    @property
    def learner(self) -> Learner:
        return Learner(**{n: getattr(self, n) for n in LEARNER_FIELDS})

    def with_learner(self, lr: Learner) -> "SacState":
        return self.replace(**{n: getattr(lr, n) for n in LEARNER_FIELDS})


def optimiser(kappa) -> optax.GradientTransformation:
    """Adam at the run's constant learning rate kappa (Stable-Baselines3's: no decay, no clipping)."""
    return optax.adam(kappa)


def init_state(cfg, params: dict, h, **common) -> SacState:
    """A fresh SAC run from its initial networks; `common`: stop, stop_eval, key, reason, hyper."""
    opt = optimiser(h.kappa)
    log_alpha = jnp.asarray(math.log(cfg.sac.sac_alpha_init), jnp.float32)
    return SacState(params=params, target=params["critic"], opt_actor=opt.init(params["actor"]),
                    opt_critic=opt.init(params["critic"]), opt_alpha=opt.init(log_alpha), log_alpha=log_alpha,
                    buffer=replay.init(cfg.sac.sac_buffer, networks.n_inputs(cfg.net)), **common)


def _sample(cfg, h, actor, obs, key):
    """(a ~ pi(.|obs) reparameterised, ln pi(a|obs), mu)."""
    mu, log_std, _ = networks.actor_forward(cfg.net, actor, obs, h)
    a = mu + jnp.exp(log_std) * jax.random.normal(key, mu.shape)
    return a, losses.gaussian_log_prob(a, mu, log_std), mu


def alpha_grad(logp: jax.Array, target_entropy) -> jax.Array:
    """d L_alpha / d log_alpha for L_alpha = -mean(log_alpha (ln pi + target_entropy)), ln pi held
    fixed: -mean(ln pi + target_entropy). Positive (alpha falls) while the policy's entropy,
    -mean(ln pi), exceeds the target."""
    return -jnp.mean(jax.lax.stop_gradient(logp) + target_entropy)


def td_target(cfg, h, actor, target: dict, alpha, b: replay.Batch, key: jax.Array) -> jax.Array:
    """y = r + sac_gamma (min_j Qbar_j(s', a') - alpha ln pi(a'|s')), a' ~ pi(.|s') (no gradient;
    every transition bootstrapped: an episode's end is a time limit, not a terminal state)."""
    a_next, logp_next, _ = _sample(cfg, h, actor, b.next_obs, key)
    q_next = jnp.min(q_apply(cfg, target, b.next_obs, a_next, b.tau_next, h), axis=0)
    return jax.lax.stop_gradient(b.reward + h.sac_gamma * (q_next - alpha * logp_next))


def sac_update(cfg, h, lr: Learner, key: jax.Array) -> tuple[Learner, jax.Array]:
    """One gradient update of temperature, critics, actor and targets on a fresh minibatch:
    (learner, diagnostics (grad norm actor, grad norm critics, RMS TD error of Q_1))."""
    k_b, k_pi, k_next = jax.random.split(key, 3)
    b = replay.sample(lr.buffer, k_b, cfg.sac.sac_batch)
    opt = optimiser(h.kappa)
    alpha = jnp.exp(lr.log_alpha)
    _, logp_now, _ = _sample(cfg, h, lr.params["actor"], b.obs, k_pi)
    g_alpha = alpha_grad(logp_now, h.sac_target_entropy)
    upd, opt_alpha = opt.update(g_alpha, lr.opt_alpha, lr.log_alpha)
    log_alpha = optax.apply_updates(lr.log_alpha, upd)

    y = td_target(cfg, h, lr.params["actor"], lr.target, alpha, b, k_next)

    def critic_loss(qp):
        q = q_apply(cfg, qp, b.obs, b.action, b.tau, h)
        return 0.5 * jnp.sum(jnp.mean((q - y) ** 2, axis=-1)), q[0]
    g_q, q1 = jax.grad(critic_loss, has_aux=True)(lr.params["critic"])
    upd, opt_critic = opt.update(g_q, lr.opt_critic, lr.params["critic"])
    critic = optax.apply_updates(lr.params["critic"], upd)

    def actor_loss(ap):
        a, logp, _ = _sample(cfg, h, ap, b.obs, k_pi)
        return jnp.mean(alpha * logp - jnp.min(q_apply(cfg, critic, b.obs, a, b.tau, h), axis=0))
    g_a = jax.grad(actor_loss)(lr.params["actor"])
    upd, opt_actor = opt.update(g_a, lr.opt_actor, lr.params["actor"])
    actor = optax.apply_updates(lr.params["actor"], upd)

    target = optax.incremental_update(critic, lr.target, h.sac_tau)
    diag = jnp.stack([optax.tree.norm(g_a), optax.tree.norm(g_q), jnp.sqrt(jnp.mean((q1 - y) ** 2))])
    return Learner({"actor": actor, "critic": critic}, target, opt_actor, opt_critic, opt_alpha, log_alpha,
                   lr.buffer), diag


def updates(cfg, h, lr: Learner, key: jax.Array) -> tuple[Learner, jax.Array]:
    """cfg.sac.sac_updates updates (their diagnostics averaged); none while the buffer holds fewer
    than sac_warmup transitions (diagnostics NaN then)."""
    new, diag = jax.lax.scan(lambda c, k: sac_update(cfg, h, c, k), lr, jax.random.split(key, cfg.sac.sac_updates))
    on = lr.buffer.size >= max(cfg.sac.sac_warmup, 1)
    new = jax.tree.map(lambda a, b: jnp.where(on, a, b), new, lr)
    return new, jnp.where(on, jnp.mean(diag, axis=0), jnp.nan)


def learn_episode(cfg, h, s: SacState, params: env.EnvParams, state0: env.EnvState, xi: jax.Array,
                  key: jax.Array):
    """One training episode of a SAC run, learning while it acts: at every control step the
    stochastic policy acts (d_hat = mu + sigma xi_k), the transition is stored, and after every
    sac_every steps the updates run. Returns (state, the episode's rollout.Trajectory-like record (obs, d_hat, voltage,
    eta_next, reward, final), diagnostics as OUTPUTS[4:])."""
    steps = params.timing.steps
    duration = params.timing.duration
    mem = memory.of(cfg, h)

    def act(carry, inp):  # one control step: act, step the plant, store the transition
        x, meas, lr, c = carry
        k, xi_k, key_k = inp
        s_k = env.EnvState(alpha=x[0], alpha_dot=x[1], k=k, t=env.time_of(k, params.timing),
                           reference=state0.reference, disturbance=state0.disturbance, measured=meas)
        obs = env.observe(s_k)
        feat = obs if mem is None else memory.features(mem, obs, c)
        mu, log_std, _ = networks.actor_forward(cfg.net, lr.params["actor"], feat, h)
        u = mu + jnp.exp(log_std) * xi_k  # the learned term; with memory d_hat = base + u
        d_hat = u if mem is None else memory.base_term(mem, obs, c) + u
        obs_next, s_next, r, _, info = env.step(key_k, s_k, d_hat, params)
        c_next = None if mem is None else memory.update(mem, c, obs, info["voltage"])
        feat_next = obs_next if mem is None else memory.features(mem, obs_next, c_next)
        buf = replay.add(lr.buffer, feat, u, r, feat_next, s_k.t / duration, s_next.t / duration)
        packed = jnp.concatenate([obs, jnp.stack([d_hat, info["voltage"], info["eta"], r.astype(obs.dtype), mu])])
        return ((s_next.alpha, s_next.alpha_dot), s_next.measured, lr.replace(buffer=buf), c_next), packed

    def body(carry, inp):  # sac_every control steps, then the updates
        if every == 1:
            (x, meas, lr, c), packed = act(carry, inp)
        else:
            (x, meas, lr, c), packed = jax.lax.scan(act, carry, inp)
        lr, diag = updates(cfg, h, lr, inp[2] if every == 1 else inp[2][-1])
        return (x, meas, lr, c), (packed, diag)

    every = cfg.sac.sac_every
    ks = state0.k + jnp.arange(steps, dtype=jnp.int32)
    inputs = (ks, xi, jax.random.split(key, steps))
    if every > 1:
        inputs = jax.tree.map(lambda a: a.reshape((steps // every, every) + a.shape[1:]), inputs)
    c0 = None if mem is None else memory.init(mem, env.observe(state0))
    carry0 = ((state0.alpha, state0.alpha_dot), state0.measured, s.learner, c0)
    (final, _, lr, _), (packed, diag) = jax.lax.scan(body, carry0, inputs)
    packed = packed.reshape((steps,) + packed.shape[-1:])
    mu = packed[:, 8]
    diag = jnp.concatenate([jnp.nanmean(diag, axis=0), jnp.stack([jnp.mean(jnp.abs(mu)), jnp.max(jnp.abs(mu))])])
    record = dict(obs=packed[:, :4], d_hat=packed[:, 4], voltage=packed[:, 5], eta_next=packed[:, 6],
                  reward=packed[:, 7], final=jnp.stack(final))
    return s.with_learner(lr), record, diag


def init(cfg, params: dict, h, common: dict) -> SacState:
    """The interface's init (learners.base): a fresh run from its drawn networks (networks_init)."""
    return init_state(cfg, params, h, **common)


def episode(cfg, h, s: SacState, critic: bool = True):
    """The interface's episode: episode s.episode of a SAC run, learning at every step
    (learn_episode), from the same episode start as any run (keys, plant, reference, x0, noise);
    `critic` is not used (SAC always trains its critics)."""
    params, state0, xi = episodes.episode_start(cfg, h, s.key, s.episode)
    k_updates = jax.random.fold_in(episodes.episode_keys(s.key, s.episode, h.ref_every)[2], 1)  # minibatches, samples
    new, rec, diag = learn_episode(cfg, h, s, params, state0, xi, k_updates)
    traj = rollout.Trajectory(**rec)
    return new, traj, returns.discounted_returns(traj.reward, h.gamma)[0], diag


LEARNER = base.Learner("sac", networks_init, init, episode)
"""Soft actor-critic of the same compensator."""
