"""Flax actor and critic (paper section 4: fully connected 64 x 64 x 64).

Choices the paper leaves open (each a field of `NetConfig`):
- activation: tanh in every hidden layer (smooth, bounded, the usual choice for small
  policy-gradient MLPs on continuous control);
- input scaling: none by default (`obs_scale` all ones): the state s = (alpha, alpha_dot, alpha_d,
  alpha_d_dot) is already O(1) in rad and rad/s;
- initialisation: orthogonal, gain sqrt(2) for hidden layers; the actor's last layer has gain
  0.01 so that the initial mean compensator is ~0 (the untrained controller is FL plus
  exploration noise); the critic's last layer gain 1;
- bounded mean: mu = bound * tanh(slope * raw / bound) with bound = 10 rad/s^2 (the paper's
  [-10, 10]) and `mean_slope` = 1 (unit slope at zero; 10 gives mu = 10 tanh(raw));
- log sigma: one learnable scalar initialised to 0 (the paper), so sigma = 1 rad/s^2 at first;
- critic output: V = value_scale * raw with value_scale = 100 (returns are O(-100) to O(-1000);
  an O(1) network output then reaches them within a few hundred Adam steps);
- parameters: plain layers `layer_i` ({kernel, bias}), drawn by the Flax modules `Actor` and
  `Critic` (which fix the architecture and the initialisers); every forward pass (training,
  rollout trace and replay, evaluation, export) is `actor_forward` / `critic_apply` over them;
- the update does not repeat the actor's forward pass: the rollout keeps the hidden activations
  of every step (`actor_forward`'s `hidden`) and the loss
  differentiates through them (`actor_replay`, a custom VJP: the same backward pass, no second
  forward pass over the 600 states);
- memory (`integral_input`, off by default): the integral of eta, I (rad), divided by
  `integral_scale` (1 rad), is a fifth input of actor and critic (aerojax/memory.py carries it);
  `n_inputs` and `input_scale` give the input's length and divisors;
- critic input: the state s only (the paper's V(s)); `critic_time` = True (an option against the
  late collapse, REPORT.md) adds the episode's elapsed fraction t / duration as a fifth input: the
  reward (15) depends on t explicitly and the horizon is finite, so the true value is a function of
  (s, t) that a critic of s alone can only average over time.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp

from aerojax.fields import FINITE, POSITIVE, POSITIVE_INT, param, validated


@validated
@dataclasses.dataclass(frozen=True)
class NetConfig:
    """Architecture of actor and critic (static, hashable)."""

    hidden: tuple[int, ...] = param((64, 64, 64), "hidden layer widths of actor and critic (paper: 64 64 64)",
                                    POSITIVE_INT, nargs="+")
    mean_bound: float = param(10.0, "bound of the actor's mean d_hat, rad/s^2 (paper: 10)", POSITIVE)
    mean_slope: float = param(1.0, "slope at zero of the bounded mean, mu = bound tanh(slope raw / bound) "
                                   "(default 1)", POSITIVE)
    log_std_init: float = param(0.0, "initial log sigma of the policy (paper: 0)", FINITE)
    value_scale: float = param(100.0, "critic output scale, units of return (default 100)", POSITIVE)
    obs_scale: tuple[float, float, float, float] = param(
        (1.0, 1.0, 1.0, 1.0), "divisors of the 4 state components before the networks (default 1 1 1 1)",
        POSITIVE, nargs=4)
    actor_out_gain: float = param(0.01, "orthogonal-init gain of the actor's last layer (default 0.01)", POSITIVE)
    critic_time: bool = param(False, "the critic also sees t / duration (default: off, V(s) as the paper)")
    integral_input: bool = param(False, "memory for the learner: the integral of eta (the FL + PI integrator of "
                                        "aerojax.memory, conditional integration at a voltage limit) is a fifth "
                                        "input of the actor and the critic (default: off, s alone as the paper)")
    integral_scale: float = param(1.0, "divisor of the integral of eta before the networks, rad (default 1)",
                                  POSITIVE)


def n_inputs(cfg: NetConfig) -> int:
    """The networks' input length: s (4) and, with integral_input, the integral of eta."""
    return 4 + int(cfg.integral_input)


def input_scale(cfg: NetConfig) -> tuple[float, ...]:
    """The divisors of the networks' input: obs_scale and, with integral_input, integral_scale."""
    return tuple(cfg.obs_scale) + ((cfg.integral_scale,) if cfg.integral_input else ())


def _torso(x: jax.Array, hidden: tuple[int, ...]) -> jax.Array:
    for width in hidden:
        x = jnp.tanh(nn.Dense(width, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)))(x))
    return x


class Actor(nn.Module):
    """The actor's architecture and initialisers as a Flax module, used by `init_params` only
    (its auto-named Dense_i layers fix the initial weights drawn from a key); every forward pass
    after that is `actor_forward` over the plain layers (tests: equal to this module bit for bit).
    The last layer is initialised with gain 1 and scaled by actor_out_gain in `init_params`."""

    cfg: NetConfig = NetConfig()

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = _torso(obs / jnp.asarray(input_scale(self.cfg), obs.dtype), self.cfg.hidden)
        raw = nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0))(x)[..., 0]
        return _mean(self.cfg, raw), self.param("log_std", nn.initializers.zeros, ())


class Critic(nn.Module):
    """The critic's architecture and initialisers (V(s), or V(s, t) with cfg.critic_time), used by
    `init_params` only; the forward pass is `critic_apply` over the plain layers."""

    cfg: NetConfig = NetConfig()

    @nn.compact
    def __call__(self, obs: jax.Array, tau: jax.Array | None = None) -> jax.Array:
        x = _inputs(self.cfg, obs, tau)
        x = _torso(x, self.cfg.hidden)
        raw = nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0))(x)[..., 0]
        return self.cfg.value_scale * raw


def plain(flax_params: dict) -> dict:
    """Flax's Dense_i layers renamed layer_i (the same leaves in the same order)."""
    return {(f"layer_{k[6:]}" if k.startswith("Dense_") else k): v for k, v in flax_params.items()}


def init_params(key: jax.Array, cfg: NetConfig, scalars=None) -> dict:
    """{'actor': {'layer_0', ..., 'layer_n', 'log_std'}, 'critic': {'layer_0', ..., 'layer_n'}}:
    plain layers {'kernel' (in, out), 'bias' (out,)} for one agent, drawn by the Flax modules.
    `scalars` (default cfg; anything with `log_std_init` and `actor_out_gain`, e.g. a resolved
    run.Hyper with traced values) sets log sigma and the gain of the actor's last layer: orthogonal
    init with gain g is g times the gain-1 draw, bit for bit."""
    s = cfg if scalars is None else scalars
    k_a, k_c = jax.random.split(key)
    obs = jnp.zeros((n_inputs(cfg),), jnp.float32)
    actor = plain(Actor(cfg).init(k_a, obs)["params"])
    last = f"layer_{len(cfg.hidden)}"
    kernel = actor[last]["kernel"]
    actor[last] = {**actor[last], "kernel": jnp.asarray(s.actor_out_gain, kernel.dtype) * kernel}
    actor["log_std"] = jnp.full((), s.log_std_init, jnp.float32)
    critic = plain(Critic(cfg).init(k_c, obs, jnp.zeros((), jnp.float32))["params"])
    return {"actor": actor, "critic": critic}


def layers(params: dict) -> list[dict]:
    """The plain layers of an actor's or critic's parameters, input first."""
    return [params[f"layer_{i}"] for i in range(sum(k.startswith("layer_") for k in params))]


def zero_output(actor_params: dict) -> dict:
    """The actor with a zero last layer (kernel and bias): mu_theta(s) = 0 exactly for every s,
    so d_hat = 0 (14) and the controller is feedback linearisation alone. Works on a single
    actor's or on a batch of them (leading run axis)."""
    last = f"layer_{len(layers(actor_params)) - 1}"
    return {**actor_params, last: jax.tree.map(jnp.zeros_like, actor_params[last])}


def dense(layer: dict, x: jax.Array) -> jax.Array:
    """One dense layer (kernel (in, out), bias (out,)): the operations of flax.linen.Dense."""
    y = jax.lax.dot_general(x, layer["kernel"], (((x.ndim - 1,), (0,)), ((), ())))
    return y + jnp.reshape(layer["bias"], (1,) * (y.ndim - 1) + (-1,))


def _mean(s, raw: jax.Array) -> jax.Array:
    """The bounded mean (14): mu = bound tanh(slope raw / bound), rad/s^2."""
    return s.mean_bound * jnp.tanh(s.mean_slope * raw / s.mean_bound)


def _inputs(cfg: NetConfig, obs: jax.Array, tau: jax.Array | None) -> jax.Array:
    x = obs / jnp.asarray(input_scale(cfg), obs.dtype)
    if cfg.critic_time:
        x = jnp.concatenate([x, jnp.broadcast_to(tau, x.shape[:-1])[..., None].astype(x.dtype)], axis=-1)
    return x


def actor_forward(cfg: NetConfig, actor_params, obs: jax.Array,
                  scalars=None) -> tuple[jax.Array, jax.Array, tuple[jax.Array, ...]]:
    """THE actor forward pass: (mu (...,), log_std, hidden) for obs (..., n_inputs) (s, and
    the integral of eta with integral_input); hidden are the
    outputs of the tanh layers, len(cfg.hidden) arrays (..., width), for `actor_replay`.
    `scalars` (default cfg): where mean_bound and mean_slope are read (a run's traced values)."""
    s = cfg if scalars is None else scalars
    ls = layers(actor_params)
    x, hidden = obs / jnp.asarray(input_scale(cfg), obs.dtype), []
    for layer in ls[:-1]:
        x = jnp.tanh(dense(layer, x))
        hidden.append(x)
    return _mean(s, dense(ls[-1], x)[..., 0]), actor_params["log_std"], tuple(hidden)


def actor_apply(cfg: NetConfig, actor_params, obs: jax.Array, scalars=None) -> tuple[jax.Array, jax.Array]:
    """(mu, log_std) for obs of shape (..., 4)."""
    mu, log_std, _ = actor_forward(cfg, actor_params, obs, scalars)
    return mu, log_std


actor_trace = actor_forward
"""(mu, log_std, hidden): what the training rollout records (the name the update's docs use)."""


def d_hat_train(cfg: NetConfig, actor_params, obs: jax.Array, xi: jax.Array, scalars=None) -> jax.Array:
    """Eq. (13): d_hat ~ N(mu_theta(s), sigma^2), sampled as mu + sigma xi with xi ~ N(0, 1) (rad/s^2)."""
    mu, log_std = actor_apply(cfg, actor_params, obs, scalars)
    return mu + jnp.exp(log_std) * xi


def d_hat_train_trace(cfg: NetConfig, actor_params, obs: jax.Array, xi: jax.Array,
                      scalars=None) -> tuple[jax.Array, tuple[jax.Array, ...]]:
    """(d_hat_train, the hidden activations of actor_forward): what the training rollout records."""
    mu, log_std, hidden = actor_forward(cfg, actor_params, obs, scalars)
    return mu + jnp.exp(log_std) * xi, hidden


def d_hat_deploy(cfg: NetConfig, actor_params, obs: jax.Array, scalars=None) -> jax.Array:
    """Eq. (14): the deployed, deterministic compensator d_hat = mu_theta(s) (rad/s^2)."""
    return actor_forward(cfg, actor_params, obs, scalars)[0]


def critic_apply(cfg: NetConfig, critic_params, obs: jax.Array, tau: jax.Array | None = None,
                 scalars=None) -> jax.Array:
    """V(s) for obs of shape (..., 4) (units of return, value_scale times the last layer); with
    cfg.critic_time V(s, t) with tau = t / duration of the shape of obs[..., 0] (required then)."""
    if cfg.critic_time and tau is None:
        raise ValueError("critic_time: the critic needs tau = t / duration")
    s = cfg if scalars is None else scalars
    ls = layers(critic_params)
    x = _inputs(cfg, obs, tau)
    for layer in ls[:-1]:
        x = jnp.tanh(dense(layer, x))
    return s.value_scale * dense(ls[-1], x)[..., 0]


@jax.custom_vjp
def _torso_replay(layers: list[dict], x: jax.Array, hidden: tuple[jax.Array, ...]) -> jax.Array:
    """The torso's output for input x, read from `hidden` (its recorded activations) instead of
    recomputed; the gradient with respect to the layers is the torso's own."""
    return hidden[-1]


def _torso_replay_fwd(layers, x, hidden):
    return hidden[-1], (layers, x, hidden)


def _torso_replay_bwd(res, g):
    layers, x, hidden = res
    grads = [None] * len(layers)
    for i in reversed(range(len(layers))):
        h, inp = hidden[i], hidden[i - 1] if i else x
        dz = (g + g * h) * (1.0 - h)  # tanh'(z) = 1 - tanh(z)^2, written as jax's own tanh rule
        flat_in, flat_dz = inp.reshape(-1, inp.shape[-1]), dz.reshape(-1, dz.shape[-1])
        grads[i] = {"kernel": flat_in.T @ flat_dz, "bias": jnp.sum(flat_dz, axis=0)}
        if i:
            g = jax.lax.dot_general(dz, layers[i]["kernel"], (((dz.ndim - 1,), (1,)), ((), ())))
    return grads, jnp.zeros_like(x), tuple(jnp.zeros_like(h) for h in hidden)


_torso_replay.defvjp(_torso_replay_fwd, _torso_replay_bwd)


def actor_replay(cfg: NetConfig, actor_params, obs: jax.Array, hidden: tuple[jax.Array, ...],
                 scalars=None) -> tuple[jax.Array, jax.Array]:
    """(mu, log_std) of `actor_apply` at obs whose hidden activations `hidden` were recorded by
    `actor_forward` with these same parameters: only the last layer is recomputed, and the gradient
    is that of actor_apply (to float32 rounding: the recorded activations come from per-step
    matrix-vector products, a recomputation would use one matrix product over all steps)."""
    s = cfg if scalars is None else scalars
    ls = layers(actor_params)
    x = obs / jnp.asarray(input_scale(cfg), obs.dtype)
    h = _torso_replay(ls[:-1], x, tuple(jax.lax.stop_gradient(a) for a in hidden))
    return _mean(s, dense(ls[-1], h)[..., 0]), actor_params["log_std"]
