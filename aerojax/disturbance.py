"""The injected disturbance of the paper's robustness study (section 4).

    d(t) = A_d [sin(w_d t) + cos(w_d t) + 0.2 sin(w_d t) cos(w_d t)]    (rad/s^2, added to alpha'')

The paper samples A_d and w_d at random for each run but gives no ranges. aerojax draws
A_d ~ U(0.1, 0.5) rad/s^2 and w_d ~ U(0.5, 2.0) rad/s by default. Why these: the bracket peaks at
about 1.5, so the disturbance peaks between 0.15 and 0.75 rad/s^2, the same order as the model
error that feedback linearisation leaves with the paper's parameters (about 0.5 to 1.3 rad/s^2)
and as the gravity term (up to 2.8 rad/s^2), without exceeding what 24 V of thrust can cancel
(about 1.8 rad/s^2). The frequencies span from slower than the reference (pi/5 = 0.63 rad/s) to
about three times faster, still well below the 10 Hz control rate. `A_d = 0` is no disturbance.
"""

from __future__ import annotations

import jax
from flax import struct

from aerojax import trig


@struct.dataclass
class Disturbance:
    """Amplitude A_d (rad/s^2) and angular frequency w_d (rad/s) of the injected signal."""

    A_d: jax.Array | float = 0.0
    w_d: jax.Array | float = 1.0


@struct.dataclass
class DisturbanceRange:
    """Uniform sampling ranges for `sample_disturbance`: A_d in rad/s^2, w_d in rad/s."""

    A_d_min: float = 0.1
    A_d_max: float = 0.5
    w_d_min: float = 0.5
    w_d_max: float = 2.0


def disturbance(dist: Disturbance, t: jax.Array) -> jax.Array:
    """d(t) in rad/s^2 at time t (s)."""
    s, c = trig.sin(dist.w_d * t), trig.cos(dist.w_d * t)
    return dist.A_d * (s + c + 0.2 * s * c)


def sample_disturbance(key: jax.Array, rng: DisturbanceRange = DisturbanceRange()) -> Disturbance:
    """Draw one disturbance with A_d and w_d uniform in `rng`."""
    k1, k2 = jax.random.split(key)
    return Disturbance(
        A_d=jax.random.uniform(k1, (), minval=rng.A_d_min, maxval=rng.A_d_max),
        w_d=jax.random.uniform(k2, (), minval=rng.w_d_min, maxval=rng.w_d_max),
    )
