"""The pitch sensors (issue 12, item 3): what the controller, the observers and the actor see.

Off by default: without a SensorModel (EnvParams.sensor = None) everything sees the true state, bit
for bit as before. With one, at every control instant t_k the loop reads

- the pitch, quantised by the encoder and with additive noise:
      alpha_m,k = q round((alpha(t_k) + n_alpha) / q),   q = 2 pi / counts_per_rev,
  counts_per_rev = 2880 for the AERO 2's pitch encoder (Quanser's Python API for the device,
  `pal.products.aero2.Aero2`: pitchAngle = 2 pi counts / 2880; 0: no quantisation),
  n_alpha ~ N(0, alpha_noise^2);
- the rate, by `rate`:
  "measured": alpha_dot(t_k) + n_rate, n_rate ~ N(0, rate_noise^2) (the AERO 2 reports a pitch
  rate, Quanser's "other" channel 14002 in counts/s); or
  "difference": the finite difference of the measured pitch over the control period through a
  first-order low-pass filter,
      v_k = (alpha_m,k - alpha_m,k-1) / dt,   rate_k = a rate_{k-1} + (1 - a) v_k,   a = exp(-dt / rate_tau)
  (rate_tau = 0: the raw difference), started at rate_0 = 0 with alpha_m,-1 = alpha_m,0 (a loop
  that reads the encoder only at its own 10 Hz instants; a faster HIL sample would do better).

Chosen where Quanser's documentation is silent (parameters, not constants): rate_noise = 0.02 rad/s,
about one encoder count per control period (2 pi / 2880 / 0.1 s = 0.022 rad/s); rate_tau = 0.1 s,
one control period; alpha_noise = 0 (an encoder has no analogue noise; its error is the
quantisation).

The noise of step k is drawn from fold_in(key, k) with the episode's sensor key, so a reading does
not depend on how episodes are batched. Everything is a pure function of frozen pytrees.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from aerojax.fields import NONNEG, NONNEG_INT, one_of, param, validated

AERO2_PITCH_COUNTS = 2880
"""Counts per revolution of the AERO 2 pitch encoder (Quanser's pal.products.aero2)."""


@validated
@dataclasses.dataclass(frozen=True)
class SensorModel:
    """Static sensor configuration (hashable); `enabled` False is no sensor model at all."""

    enabled: bool = param(False, "the controller, the observers and the actor see the measured pitch and rate "
                                 "(encoder quantisation, rate measured with noise or by a filtered difference; "
                                 "aerojax/sensors.py) instead of the true state", flag="--sensor")
    counts_per_rev: int = param(AERO2_PITCH_COUNTS, "pitch encoder counts per revolution (AERO 2: 2880, "
                                                    "Quanser's pal.products.aero2; 0: no quantisation)",
                                NONNEG_INT, flag="--encoder-counts")
    rate: str = param("measured", "the rate the controller sees: measured (true rate plus noise) or difference "
                                  "(filtered finite difference of the measured pitch)",
                      one_of("measured", "difference"), flag="--sensor-rate")
    rate_noise: float = param(0.02, "std of the rate measurement's noise, rad/s (default 0.02, about one "
                                    "encoder count per control period)", NONNEG)
    alpha_noise: float = param(0.0, "std of additive noise on the pitch before quantisation, rad (default 0)",
                               NONNEG)
    rate_tau: float = param(0.1, "time constant of the difference's low-pass filter, s, 0: the raw difference "
                                 "(default 0.1, one control period)", NONNEG)


@struct.dataclass
class Reading:
    """The reading at the current control instant: alpha (rad), rate (rad/s), the episode's key."""

    alpha: jax.Array
    rate: jax.Array
    key: jax.Array


def quantise(model: SensorModel, alpha: jax.Array) -> jax.Array:
    """q round(alpha / q) with q = 2 pi / counts_per_rev (rad); alpha itself without quantisation."""
    if not model.counts_per_rev:
        return alpha
    q = 2.0 * math.pi / model.counts_per_rev
    return jnp.round(alpha / q) * q


def _noise(model: SensorModel, key: jax.Array, k: jax.Array, dtype) -> tuple[jax.Array, jax.Array]:
    """(n_alpha, n_rate) of step k; exact zeros for a zero standard deviation (no draw)."""
    if model.alpha_noise == 0.0 and model.rate_noise == 0.0:
        return jnp.zeros((), dtype), jnp.zeros((), dtype)
    n = jax.random.normal(jax.random.fold_in(key, k), (2,), dtype)
    return n[0] * model.alpha_noise, n[1] * model.rate_noise


def first_reading(model: SensorModel, key: jax.Array, alpha: jax.Array, alpha_dot: jax.Array,
                  k: jax.Array | int = 0) -> Reading:
    """The reading at the episode's first instant (step k)."""
    n_a, n_r = _noise(model, key, jnp.asarray(k, jnp.int32), alpha.dtype)
    alpha_m = quantise(model, alpha + n_a)
    rate = alpha_dot + n_r if model.rate == "measured" else jnp.zeros((), alpha.dtype)
    return Reading(alpha=alpha_m, rate=rate, key=key)


def next_reading(model: SensorModel, prev: Reading, alpha: jax.Array, alpha_dot: jax.Array, k: jax.Array,
                 dt: float) -> Reading:
    """The reading at step k from the true state there and the previous reading (dt: control period, s)."""
    n_a, n_r = _noise(model, prev.key, k, alpha.dtype)
    alpha_m = quantise(model, alpha + n_a)
    if model.rate == "measured":
        rate = alpha_dot + n_r
    else:
        a = math.exp(-dt / model.rate_tau) if model.rate_tau > 0 else 0.0
        rate = a * prev.rate + (1.0 - a) * (alpha_m - prev.alpha) / dt
    return Reading(alpha=alpha_m, rate=rate, key=prev.key)
