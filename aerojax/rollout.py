"""One closed-loop episode as a `lax.scan` of `env.step` over the control steps.

Timing (section 4): the controller runs at 10 Hz, the plant is integrated by RK4 at 100 Hz, and
the voltage is held between control instants. A 60 s episode is T = 600 control steps. Step k
owns (s_k, a_k = d_hat_k, r_k), where r_k = -|eta(t_{k+1})| ln(1 + t_{k+1}) (Eq. (15)) is measured
where the action has acted (see env.py); the episode has T rewards, the last at t = 60 s.

The scan carries only (alpha, alpha_dot), plus the sensor's reading with a sensor model and the
observer's state with an observer (None otherwise: no leaves, the same program); the step index
comes in as the scanned input and the episode's reference and disturbance are loop constants, so
the loop body is `env.step` itself with nothing else carried (a stacked or larger carry is slower
on XLA:CPU, see benchmarks/README.md).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from aerojax import env

DHatFn = Callable[[jax.Array, jax.Array], jax.Array]
"""d_hat_fn(obs, xi) -> d_hat: obs is s_k (shape (4,)), xi the k-th row of the per-step input
(with episode(..., with_aux=True): d_hat_fn(obs, xi) -> (d_hat, aux), aux any pytree)."""


@struct.dataclass
class Trajectory:
    """Per-control-step record of one episode (leading axis T).

    obs: s_k (T, 4); d_hat: compensator (T,) rad/s^2; voltage: V_m (T,) V; eta_next: eta(t_{k+1})
    (T,) rad/s; reward: r_k (T,), Eq. (15); final: state at t_T (2,); substates: (T, substeps, 2)
    plant states after every RK4 step, or None when not recorded.
    """

    obs: jax.Array
    d_hat: jax.Array
    voltage: jax.Array
    eta_next: jax.Array
    reward: jax.Array
    final: jax.Array
    substates: jax.Array | None = None
    aux: object = None

    @property
    def error(self) -> jax.Array:
        """Tracking error e_k = alpha - alpha_d at the control instants (T,), rad."""
        return self.obs[:, 0] - self.obs[:, 2]


def control_times(spec: env.EpisodeSpec) -> jax.Array:
    """t_k = k * control_dt for k = 0..T-1 (s, float32), as env.time_of."""
    return env.time_of(jnp.arange(spec.steps, dtype=jnp.int32), spec)


def episode(params: env.EnvParams, state0: env.EnvState, d_hat_fn: DHatFn, xi: jax.Array,
            record_substeps: bool = False, with_aux: bool = False, observer=None) -> Trajectory:
    """Simulate one episode of params.timing.steps control steps from `state0` (env.init_state or
    env.reset), with d_hat_k = d_hat_fn(s_k, xi[k]).

    `xi` has leading axis T (for example the exploration noise of Eq. (13)). For feedback
    linearisation alone use `d_hat_fn = lambda obs, xi: 0.0`. The episode always runs to the time
    limit: divergence is the caller's decision (train.py freezes a diverged run). with_aux: d_hat_fn
    returns (d_hat, aux) and the trajectory keeps every step's aux. observer: a compensator with a
    state carried from step to step, (c0, update) with d_hat_fn(obs, xi, c) and c_next =
    update(c, obs, voltage applied in the period) (for example baselines.eso; with with_aux,
    d_hat_fn(obs, xi, c) -> (d_hat, aux): the learned compensator with memory, aerojax.memory).
    """
    steps = params.timing.steps
    key = jax.random.PRNGKey(0)  # env.step does not use its key (the sensor noise's is in state0.measured)

    def body(carry, inp):
        x, meas, c = carry
        k, xi_k = inp
        s = env.EnvState(alpha=x[0], alpha_dot=x[1], k=k, t=env.time_of(k, params.timing),
                         reference=state0.reference, disturbance=state0.disturbance, measured=meas)
        obs = env.observe(s)
        if observer is not None:
            d_hat, aux = d_hat_fn(obs, xi_k, c) if with_aux else (d_hat_fn(obs, xi_k, c), None)
        else:
            d_hat, aux = d_hat_fn(obs, xi_k) if with_aux else (d_hat_fn(obs, xi_k), None)
        d_hat = jnp.asarray(d_hat, s.alpha.dtype)
        _, s_next, r, _, info = env.step(key, s, d_hat, params, record_substeps)
        packed = jnp.concatenate([obs, jnp.stack([d_hat, info["voltage"], info["eta"], r.astype(obs.dtype)])])
        x_next = (s_next.alpha, s_next.alpha_dot)
        c_next = None if observer is None else observer[1](c, obs, info["voltage"])
        return (x_next, s_next.measured, c_next), (packed, info["substates"] if record_substeps else None, aux)

    ks = state0.k + jnp.arange(steps, dtype=jnp.int32)
    x0 = (state0.alpha, state0.alpha_dot)
    carry0 = (x0, state0.measured, None if observer is None else observer[0])
    (final, _, _), (packed, sub, aux) = jax.lax.scan(body, carry0, (ks, xi))
    return Trajectory(obs=packed[:, :4], d_hat=packed[:, 4], voltage=packed[:, 5], eta_next=packed[:, 6],
                      reward=packed[:, 7], final=jnp.stack(final), substates=sub, aux=aux)
