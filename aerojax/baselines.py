"""Classical compensators for the evaluation protocol (issue 12, item 4): a smooth sliding-mode term
and a linear extended state observer.

FL + SMC puts d_hat = k sat(eta / phi) into the law (4). With the closed loop (5),
eta' = -lam eta + d - d_hat, outside the boundary layer |eta| > phi this gives
eta eta' <= -lam eta^2 - |eta| (k - |d|) < 0 whenever k >= |d| (the sliding condition), and inside
it eta' = -(lam + k / phi) eta + d: a constant d leaves eta = d / (lam + k / phi) instead of FL's
d / lam.

Design rule (written down before any evaluation, not tuned on the results):
- k = D_bar, the bound on the lumped disturbance that FL with the nominal model leaves over the
  operating range, from the two parameter sets of Table 1:
  d = (f - f_hat)(alpha) + (b - b_hat) V + d_ext, so
  D_bar = |omega0^2 - omega0_hat^2| sin(alpha_max) + |b - b_hat| v_bound + d_ext_max,
  with alpha_max = pi/3 (the largest initial pitch; the reference peaks at pi/4), v_bound = 40 V
  (the largest voltage FL asks for in the paper's protocol, README; under a voltage limit
  v_bound = min(40 V, v_max), the most the amplifier can apply) and d_ext_max = 1.5 A_d_max
  (the injected disturbance's peak, disturbance.py); "true" is the simulated plant (Table 1's
  dynamic model, or the --plant preset);
- phi from the sampling: inside the layer the loop has the rate lam + k / phi, and with a
  0.1 s zero-order hold it stays well damped for (lam + k / phi) dt <= 1, so
  phi = k / (1 / dt - lam).
The paper's values give k = 3.48 rad/s^2 and phi = 0.50 rad/s (tests/test_baselines.py).

FL + ESO estimates d on line from the measured rate and puts the estimate into (4). The observer
of the rate dynamics alpha_dot' = f_hat(alpha) + b_hat V + d, with states (w_hat, d_hat), runs at
the control rate (forward Euler over the period dt, the voltage V the one applied in it):
    e = alpha_dot - w_hat
    w_hat <- w_hat + dt (f_hat(alpha) + b_hat V + d_hat + l1 e),   d_hat <- d_hat + dt l2 e,
with l1 = 2 omega_o, l2 = omega_o^2: the estimation error obeys (s + omega_o)^2 (bandwidth
parameterisation), and with the exact model a constant d is estimated exactly at a set point.
Design rule for the bandwidth: omega_o = 0.5 / dt (5 rad/s at 10 Hz): the discrete error poles are
1 - omega_o dt = 0.5, well inside the unit circle, and omega_o is faster than the closed loop
(lam = 3 1/s); a faster observer is limited by the sampling, not tuned.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from aerojax import disturbance as dist_mod
from aerojax import plant


V_BOUND = 40.0
"""The bound on |V_m| over the operating range in the sliding-mode rule (V): FL on Table 1 asks for
up to about 41 V; under a voltage limit the rule uses the limit instead (baselines.smc_for)."""


@struct.dataclass
class SlidingMode:
    """The smooth sliding-mode term: gain k (rad/s^2), boundary layer phi (rad/s), lam (1/s) of eta."""

    k: jax.Array | float
    phi: jax.Array | float
    lam: jax.Array | float


def smc_compensator(p: SlidingMode, obs: jax.Array) -> jax.Array:
    """d_hat = k sat(eta / phi) from s = (alpha, alpha_dot, alpha_d, alpha_d_dot) (rad/s^2)."""
    eta = (obs[1] - obs[3]) + p.lam * (obs[0] - obs[2])
    return p.k * jnp.clip(eta / p.phi, -1.0, 1.0)


def smc_design(true: plant.PlantParams | None = None, nominal: plant.PlantParams | None = None,
               lam: float = 3.0, control_dt: float = 0.1, alpha_max: float = math.pi / 3,
               v_bound: float = V_BOUND, d_ext_max: float | None = None) -> SlidingMode:
    """The design rule of the module docstring (defaults: Table 1, lam = 3, 10 Hz, the paper's
    operating range and aerojax's disturbance range)."""
    true = plant.true_plant() if true is None else true
    nominal = plant.nominal_plant() if nominal is None else nominal
    d_ext_max = 1.5 * dist_mod.DisturbanceRange().A_d_max if d_ext_max is None else d_ext_max
    m, mh = plant.model(true), plant.model(nominal)
    k = (abs(float(m.omega0_sq) - float(mh.omega0_sq)) * math.sin(alpha_max) + abs(float(m.b) - float(mh.b)) * v_bound
         + d_ext_max)
    return SlidingMode(k=k, phi=k / (1.0 / control_dt - lam), lam=lam)


def smc_for(params) -> SlidingMode:
    """The sliding-mode rule for an environment (env.EnvParams, env.build): its simulated plant as
    "true", its nominal model, lambda and control period, and under its voltage limit that limit
    as the bound on |V|."""
    v_bound = V_BOUND if params.v_max is None else min(V_BOUND, params.v_max)
    return smc_design(true=params.plant, nominal=params.controller.nominal, lam=float(params.controller.lam),
                      control_dt=params.timing.control_dt, v_bound=v_bound)


@struct.dataclass
class ESO:
    """The extended state observer: bandwidth omega_o (rad/s), the nominal model's omega0_hat^2
    (1/s^2) and b_hat (rad/s^2 per V), the control period dt (s)."""

    omega_o: jax.Array | float
    omega0_sq_hat: jax.Array | float
    b_hat: jax.Array | float
    dt: float = struct.field(pytree_node=False, default=0.1)


def eso_design(nominal: plant.PlantParams | None = None, control_dt: float = 0.1) -> ESO:
    """The design rule of the module docstring: omega_o = 0.5 / dt, the nominal model of Table 1."""
    mh = plant.model(plant.nominal_plant() if nominal is None else nominal)
    return ESO(omega_o=0.5 / control_dt, omega0_sq_hat=float(mh.omega0_sq), b_hat=float(mh.b), dt=control_dt)


def eso_init(p: ESO, obs0: jax.Array) -> jax.Array:
    """(w_hat, d_hat) at the start: the measured rate, no disturbance."""
    return jnp.stack([obs0[1], jnp.zeros((), obs0.dtype)])


def eso_d_hat(p: ESO, obs: jax.Array, c: jax.Array) -> jax.Array:
    """The estimate used in this period's law (4) (rad/s^2)."""
    return c[1]


def eso_update(p: ESO, c: jax.Array, obs: jax.Array, voltage: jax.Array) -> jax.Array:
    """One period of the observer with the measured state of this period and the voltage applied."""
    e = obs[1] - c[0]
    f_hat = -p.omega0_sq_hat * jnp.sin(obs[0])
    w = c[0] + p.dt * (f_hat + p.b_hat * voltage + c[1] + 2.0 * p.omega_o * e)
    return jnp.stack([w, c[1] + p.dt * p.omega_o ** 2 * e])


@dataclasses.dataclass(frozen=True)
class Stateful:
    """A compensator with a state (evaluate.simulate, rollout.episode(observer=...)):
    init(params, obs0) -> c, d_hat(params, obs, c), update(params, c, obs, voltage) -> c."""

    init: Callable
    d_hat: Callable
    update: Callable


ESO_COMPENSATOR = Stateful(eso_init, eso_d_hat, eso_update)


def eso_for(params) -> ESO:
    """The observer's rule for an environment (env.EnvParams): its nominal model and its control
    period (the observer runs at the episode's rate)."""
    return eso_design(nominal=params.controller.nominal, control_dt=params.timing.control_dt)
