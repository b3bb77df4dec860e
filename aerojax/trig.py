"""sin and cos that XLA:CPU can vectorise (float32), exact library versions otherwise.

XLA:CPU lowers `jnp.sin`/`jnp.cos` to scalar libm calls, which keeps the 40 RK4 stage
evaluations of every control step from being vectorised across runs (see benchmarks/README.md:
the plant alone was the largest cost of an episode). For float32 inputs these functions instead
reduce the argument to [-pi/2, pi/2] with branch-free arithmetic and evaluate an odd degree-11
least-squares polynomial: the error is below 3e-7 (sin) and 6e-7 (cos) absolute for |x| <= 100 (a few float32 ulps
of 1; jnp.sin: 3e-8). float64 inputs (the numerical-order tests)
use `jnp.sin`/`jnp.cos` unchanged.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# odd least-squares fit of sin on [-pi/2, pi/2] at Chebyshev nodes: x * P(x^2), low order first
_SIN_COEF = (0.9999999998895522, -0.1666666654119254, 0.008333329258778933,
             -0.00019840702329372705, 2.7518833735315496e-06, -2.3794386469204834e-08)


_TWO_PI_HI = 6.28125  # 2 pi split into a short head (exact products for |k| < 2^15) and the rest
_TWO_PI_LO = 2.0 * math.pi - 6.28125


def _sin32(x: jax.Array, shift: float = 0.0) -> jax.Array:
    """sin(x + shift): the shift is added after the range reduction, so it costs no accuracy."""
    k = jnp.floor((x + shift) * (0.5 / math.pi) + 0.5)
    r = ((x - k * _TWO_PI_HI) - k * _TWO_PI_LO) + shift  # about [-pi, pi]; k * _TWO_PI_HI is exact
    half_pi = 0.5 * math.pi
    r = jnp.where(r > half_pi, math.pi - r, jnp.where(r < -half_pi, -math.pi - r, r))  # [-pi/2, pi/2]
    r2 = r * r
    acc = jnp.asarray(_SIN_COEF[-1], x.dtype)
    for c in _SIN_COEF[-2::-1]:
        acc = acc * r2 + c
    return r * acc


def sin(x: jax.Array) -> jax.Array:
    """sin(x); vectorisable polynomial for float32, jnp.sin otherwise."""
    x = jnp.asarray(x)
    return _sin32(x) if x.dtype == jnp.float32 else jnp.sin(x)


def cos(x: jax.Array) -> jax.Array:
    """cos(x) = sin(x + pi/2); same implementation choice as `sin`."""
    x = jnp.asarray(x)
    return _sin32(x, 0.5 * math.pi) if x.dtype == jnp.float32 else jnp.cos(x)
