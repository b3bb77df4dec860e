"""Discounted returns, GAE and advantage normalisation (unbatched; callers vmap).

Index convention: step k owns (s_k, a_k, r_k), k = 0..T-1, where r_k is the reward of action a_k
(see rollout.py). The 60 s end of an episode is treated as terminal: the return and the value
beyond the last step are `bootstrap` = 0 by default. This matches the paper's finite-horizon
G_t = sum_{k=t}^{T} gamma^{k-t} r_k (defined with Eq. (7); the sum of the state value (8)) that the critic
regresses on (Eq. (12)), and the reward's
explicit time dependence (ln(1 + t)) makes the task finite-horizon anyway.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def discounted_returns(rewards: jax.Array, gamma: float | jax.Array, bootstrap: float | jax.Array = 0.0) -> jax.Array:
    """G_k = r_k + gamma G_{k+1}, G_T = bootstrap (G_t of Eq. (7)). rewards: (T,) -> (T,)."""
    chex.assert_rank(rewards, 1)

    def body(g, r):
        g = r + gamma * g
        return g, g

    _, g = jax.lax.scan(body, jnp.asarray(bootstrap, rewards.dtype), rewards, reverse=True)
    return g


def gae(rewards: jax.Array, values: jax.Array, gamma: float | jax.Array, beta: float | jax.Array,
        bootstrap: float | jax.Array = 0.0) -> jax.Array:
    """Generalised advantage estimates (Eqs. (9)-(10)).

    delta_k = r_k + gamma V(s_{k+1}) - V(s_k), with V(s_T) = bootstrap;
    A_k = delta_k + gamma beta A_{k+1}, A_T = 0. rewards, values: (T,) -> (T,).
    """
    chex.assert_rank([rewards, values], 1)
    chex.assert_equal_shape([rewards, values])
    next_values = jnp.concatenate([values[1:], jnp.asarray(bootstrap, values.dtype)[None]])
    deltas = rewards + gamma * next_values - values

    def body(a, d):
        a = d + gamma * beta * a
        return a, a

    _, adv = jax.lax.scan(body, jnp.zeros((), rewards.dtype), deltas, reverse=True)
    return adv


def normalise(x: jax.Array, eps: float = 1e-8) -> jax.Array:
    """(x - mean) / (std + eps) over the episode (the paper's normalised advantages)."""
    chex.assert_rank(x, 1)
    return (x - jnp.mean(x)) / (jnp.std(x) + eps)
