"""A fixed-capacity replay buffer of transitions, on the device, for the off-policy learner (learners/sac.py).

One run's buffer holds `capacity` transitions (s_k, d_hat_k, r_k, s_{k+1}, tau_k, tau_{k+1}) as
float32 arrays with a leading capacity axis (tau = t / duration, for a critic that sees the
time); `ptr` is the slot the next transition is written to and `size` how many slots hold one.
Writing is a ring: once full, the oldest transition is overwritten. Sampling draws a minibatch
uniformly, with replacement, from the filled slots. Pure functions over a frozen pytree: under
`vmap` every run has its own buffer, inside the jitted chunk (no host round trip per step).

Memory per run: capacity x 12 float32 = 48 bytes per transition (60,000 transitions: 2.9 MB).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

FLOATS_PER_TRANSITION = 12
"""obs (4) + action (1) + reward (1) + next obs (4) + tau (1) + next tau (1)."""


@struct.dataclass
class Buffer:
    """obs (C, 4) rad, rad/s; action (C,) d_hat, rad/s^2; reward (C,) r_k of Eq. (15); next_obs
    (C, 4); tau, tau_next (C,) t / duration; ptr: next slot (int32); size: filled slots (int32)."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    tau: jax.Array
    tau_next: jax.Array
    ptr: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return self.action.shape[-1]


@struct.dataclass
class Batch:
    """A minibatch of transitions (leading batch axis), the fields of Buffer without the ring."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    tau: jax.Array
    tau_next: jax.Array


def init(capacity: int, obs_dim: int = 4) -> Buffer:
    """An empty buffer of `capacity` transitions."""
    z = jnp.zeros((capacity,), jnp.float32)
    zo = jnp.zeros((capacity, obs_dim), jnp.float32)
    return Buffer(obs=zo, action=z, reward=z, next_obs=zo, tau=z, tau_next=z,
                  ptr=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(buf: Buffer, obs, action, reward, next_obs, tau, tau_next) -> Buffer:
    """The buffer with one transition written at `ptr` (overwriting the oldest when full)."""
    i = buf.ptr
    f = jnp.float32
    return buf.replace(obs=buf.obs.at[i].set(jnp.asarray(obs, f)), action=buf.action.at[i].set(jnp.asarray(action, f)),
                       reward=buf.reward.at[i].set(jnp.asarray(reward, f)),
                       next_obs=buf.next_obs.at[i].set(jnp.asarray(next_obs, f)),
                       tau=buf.tau.at[i].set(jnp.asarray(tau, f)), tau_next=buf.tau_next.at[i].set(jnp.asarray(tau_next, f)),
                       ptr=(i + 1) % buf.capacity, size=jnp.minimum(buf.size + 1, buf.capacity))


def indices(buf: Buffer, key: jax.Array, batch: int) -> jax.Array:
    """`batch` slot indices drawn uniformly from the filled slots 0..size-1 (slot 0 when empty)."""
    return jax.random.randint(key, (batch,), 0, jnp.maximum(buf.size, 1))


def sample(buf: Buffer, key: jax.Array, batch: int) -> Batch:
    """A minibatch of `batch` transitions drawn uniformly, with replacement, from the filled slots."""
    idx = indices(buf, key, batch)
    return Batch(obs=buf.obs[idx], action=buf.action[idx], reward=buf.reward[idx], next_obs=buf.next_obs[idx],
                 tau=buf.tau[idx], tau_next=buf.tau_next[idx])
