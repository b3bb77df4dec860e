"""REINFORCE and REINFORCE-with-baseline losses (paper Eqs. (7), (11), (12)), unbatched.

Both algorithms share one loss with a traced switch `w_baseline` in {0, 1}, so runs of both kinds
live in one vmapped program:
- weights = normalise(w A_k + (1 - w) G_k): the normalised GAE advantages for the baseline variant,
  the normalised discounted returns for vanilla REINFORCE (the policy gradient (7) with G_t);
- actor loss  = -sum_k weights_k ln pi(a_k | s_k)                      (Eq. (11), a sum over steps)
- critic loss = w * mean_k ((V(s_k) - G_k) / value_scale)^2            (Eq. (12) / value_scale^2)
  (with w = 0 the critic's gradient is exactly zero, so Adam leaves it unchanged).
Dividing Eq. (12) by value_scale^2 keeps the critic's gradient O(1); with a per-network Adam it
changes only the interplay with gradient clipping.
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp

from aerojax import returns as ret


def gaussian_log_prob(a: jax.Array, mu: jax.Array, log_std: jax.Array) -> jax.Array:
    """ln N(a; mu, exp(log_std)^2), elementwise."""
    z = (a - mu) * jnp.exp(-log_std)
    return -0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi)


def policy_weights(rewards: jax.Array, values: jax.Array, w_baseline: jax.Array, gamma, beta) -> tuple[jax.Array, jax.Array]:
    """(weights, G): the stop-gradient per-step weights of the policy gradient and the returns."""
    chex.assert_rank([rewards, values], 1)
    g = ret.discounted_returns(rewards, gamma)
    adv = ret.gae(rewards, jax.lax.stop_gradient(values), gamma, beta)
    weights = ret.normalise(w_baseline * adv + (1.0 - w_baseline) * g)
    return jax.lax.stop_gradient(weights), g


def actor_loss(log_probs: jax.Array, weights: jax.Array) -> jax.Array:
    """-sum_k weights_k ln pi(a_k | s_k) (Eq. (11))."""
    chex.assert_equal_shape([log_probs, weights])
    return -jnp.sum(weights * log_probs)


def critic_loss(values: jax.Array, g: jax.Array, value_scale: float) -> jax.Array:
    """mean_k ((V(s_k) - G_k) / value_scale)^2 (Eq. (12) up to the constant value_scale^2)."""
    chex.assert_equal_shape([values, g])
    return jnp.mean(((values - g) / value_scale) ** 2)
