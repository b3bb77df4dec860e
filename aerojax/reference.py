"""The desired pitch trajectory alpha_d(t) = A sin(omega t) and its randomisation.

The paper's nominal reference is A = pi/4 rad, omega = pi/5 rad/s (section 4). During training
"the desired trajectory's amplitude and frequency were randomized every 400 episodes around their
nominal values"; the paper gives no range. aerojax draws each of A and omega uniformly within
+-`spread` (a fraction, default 0.2, i.e. +-20 %) of its nominal value: wide enough to make the
task non-stationary, narrow enough that the largest reference (0.94 rad, 0.75 rad/s) stays well
inside the pitch range of the real device (about +-1.1 rad).
"""

from __future__ import annotations

import math

import jax
from flax import struct

from aerojax import trig

NOMINAL_AMPLITUDE = math.pi / 4  # rad
NOMINAL_OMEGA = math.pi / 5  # rad/s
SPREAD = 0.2
"""Default half-width of the randomisation, a fraction of the nominal values (+-20 %)."""


@struct.dataclass
class Reference:
    """alpha_d(t) = amplitude * sin(omega * t); amplitude in rad, omega in rad/s."""

    amplitude: jax.Array | float = NOMINAL_AMPLITUDE
    omega: jax.Array | float = NOMINAL_OMEGA


def desired(ref: Reference, t: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(alpha_d, alpha_d_dot, alpha_d_ddot) at time t (s): rad, rad/s, rad/s^2."""
    s, c = trig.sin(ref.omega * t), trig.cos(ref.omega * t)
    a, w = ref.amplitude, ref.omega
    return a * s, a * w * c, -a * w * w * s


def sample_reference(key: jax.Array, spread: float | jax.Array = SPREAD, nominal: Reference = Reference()) -> Reference:
    """Draw A ~ U(A0 (1-spread), A0 (1+spread)) and omega likewise around `nominal` (A0, omega0)."""
    u = jax.random.uniform(key, (2,), minval=1.0 - spread, maxval=1.0 + spread)
    return Reference(amplitude=nominal.amplitude * u[0], omega=nominal.omega * u[1])
