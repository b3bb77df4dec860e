"""The pitch-axis model (1) in NumPy alone, for aerojax.deploy's simulation (no JAX):

    I_p alpha'' = -M_b g D_m sin(alpha) + 2 K_v D_t V,   i.e.   alpha'' = -omega0^2 sin(alpha) + b V

`coefficients` gives (omega0^2 (1/s^2), b (rad/s^2/V)) of a plant {I_p, M_b, D_m, K_v, D_t, g} (SI);
`rk4_hold` integrates the state (alpha rad, alpha_dot rad/s) over dt s under a held voltage V.
"""

from __future__ import annotations

import math

import numpy as np


def coefficients(plant: dict) -> tuple[float, float]:
    """(omega0^2, b) of the pitch-axis model (1) from {I_p, M_b, D_m, K_v, D_t, g} (SI)."""
    return plant["M_b"] * plant["g"] * plant["D_m"] / plant["I_p"], 2.0 * plant["K_v"] * plant["D_t"] / plant["I_p"]


def rk4_hold(x: np.ndarray, v: float, w0: float, b: float, dt: float) -> np.ndarray:
    """One classical RK4 step of dt (s) from x = (alpha, alpha_dot) under the held voltage v (V)."""
    def f(y):
        return np.array([y[1], -w0 * math.sin(y[0]) + b * v])

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
