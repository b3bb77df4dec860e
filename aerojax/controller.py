"""Feedback linearisation with a disturbance compensator (paper Eqs. (4)-(5)).

    e = alpha - alpha_d,   eta = e_dot + lam e                                 (combined error)
    V_m = (-f_hat(alpha) - d_hat + alpha_d'' - lam e_dot - lam eta) / b_hat    (4)

f_hat and b_hat come from the nominal ("controller") plant parameters. Applied to the model (3),
alpha'' = f_hat + b_hat V_m + d, the law gives the closed loop eta' + lam eta = d - d_hat (5).
The Lyapunov function V = eta^2 / 2 (16) then has V' = eta (d_tilde - lam eta) (17). The paper
does not saturate V_m and neither does aerojax (see README: the nominal model asks for more than
the real amplifier's range).
"""

from __future__ import annotations

import jax
from flax import struct

from aerojax import plant

LAM = 3.0
"""The paper's control gain lambda (1/s): the one definition of its default."""


@struct.dataclass
class Controller:
    """The controller's model and gain: `nominal` plant parameters and lam (1/s), paper: 3."""

    nominal: plant.PlantParams
    lam: jax.Array | float = LAM


def default_controller() -> Controller:
    """The paper's controller: Table 1 "Controller" column, lam = 3 1/s."""
    return Controller(nominal=plant.nominal_plant(), lam=LAM)


def tracking_error(x: jax.Array, alpha_d: jax.Array, alpha_d_dot: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(e, e_dot) = (alpha - alpha_d, alpha_dot - alpha_d_dot) in rad and rad/s."""
    return x[0] - alpha_d, x[1] - alpha_d_dot


def combined_error(lam: jax.Array | float, e: jax.Array, e_dot: jax.Array) -> jax.Array:
    """eta = e_dot + lam e (rad/s)."""
    return e_dot + lam * e


def voltage(
    ctrl: Controller,
    x: jax.Array,
    desired: tuple[jax.Array, jax.Array, jax.Array],
    d_hat: jax.Array,
) -> jax.Array:
    """Motor voltage V_m (V) of Eq. (4) for state x = [alpha, alpha_dot], the reference triple
    (alpha_d, alpha_d_dot, alpha_d_ddot) and the compensator d_hat (rad/s^2)."""
    alpha_d, alpha_d_dot, alpha_d_ddot = desired
    e, e_dot = tracking_error(x, alpha_d, alpha_d_dot)
    eta = combined_error(ctrl.lam, e, e_dot)
    f_hat = plant.drift(ctrl.nominal, x[0])
    b_hat = plant.input_gain(ctrl.nominal)
    return (-f_hat - d_hat + alpha_d_ddot - ctrl.lam * e_dot - ctrl.lam * eta) / b_hat
