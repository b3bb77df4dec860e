"""Classical compensators for the evaluation protocol: a smooth sliding-mode term, a linear
extended state observer, integral action on eta, and two references: FL with the true model
(oracle) and FL with lambda retuned (the second half of this module; the retuning rule itself is
aerojax/retune.py).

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
from aerojax import margins, plant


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


# --- FL + integral action, oracle FL, FL with lambda retuned -----------------------------------
#
# FL + PI on eta puts d_hat = k_p eta + k_i I, I' = eta, into (4). With the closed loop (5),
# eta' = -lam eta + d - d_hat, the eta loop becomes s^2 + (lam + k_p) s + k_i for d; a constant d
# is then rejected exactly (eta -> 0, I -> d / k_i), which FL alone leaves as eta = d / lam.
# Design rule (pole placement, written before any evaluation): both poles of the eta loop at s = -p,
# k_p = max(2 p - lam, 0) and k_i = p^2, starting from p dt = 0.5 (5 rad/s at 10 Hz: the sampling
# rule of the observer above; k_p = 7 1/s, k_i = 25 1/s^2 for lam = 3); the integrator runs at the
# control rate (forward Euler over the period).
# What is in its loop (issue 34; stated before the PI was evaluated under any sensor model): the
# gains are kept only where the sampled eta loop they close meets stated margins, else p is lowered.
# The loop is aerojax.margins.sampled_loop: the environment's simulated plant (as smc_for uses it) and
# the controller's model, lam, the zero-order hold at the control period, and the rate filter of the
# environment's sensor model when its rate is the filtered difference; linearised at alpha = 0 and
# alpha = pi/4 (PI_OPERATING_POINTS, the reference's range), broken at the plant input. Required at
# both points (PI_GAIN_MARGIN_DB, PI_PHASE_MARGIN_DEG): stable; phase margin >= 30 deg at every gain
# crossover (|pm|: a lead or a lag of 30 deg keeps it stable), the textbook minimum (e.g. Skogestad
# and Postlethwaite, Multivariable Feedback Control, 2nd ed., sec. 2.4.3: "typically PM > 30 deg") and
# the margin a filter in the loop erodes (its lag); gain margins of 3 dB either way (upper >= 3 dB,
# lower <= -3 dB: the loop stays stable with the input gain b a factor sqrt(2) off the simulated
# plant's, which holds 91 % of the +-20 % parameter spread's draws of b = 2 K_v D_t / I_p). Not the
# textbook 6 dB: the pole placement has 4.6 dB at 10 Hz with an exact model (8.9 dB on Table 1's
# plant, whose b is 0.61 of the model's), and the rule is meant to keep its documented gains where
# nothing in the loop (filter, delay) takes margin away. Where FL alone (d_hat = 0) in the
# same loop already falls short of a stated margin (lam and the period are the environment's, not the
# PI's: lam = 12 at 10 Hz leaves FL 2.6 dB), the PI may cost at most 3 dB of its gain margin and 10 deg
# of its phase margin there. Otherwise p <- 0.8 p (PI_LADDER) and the check is repeated, at most
# PI_LADDER_STEPS times (down to 0.8^20 = 1.2 % of the first p); if no rung meets the margins the PI
# is left out, k_p = k_i = 0 (FL alone), and the design says so. IntegralAction records the p used,
# the number of steps down, whether the margins were met and the worst margins over the operating
# points. With the true state (no sensor model, or a measured rate) the first rung meets them on
# Table 1's plant and on the AERO 2 preset at 10 Hz (8.9 dB, 39 deg) and with an exact model
# (4.6 dB, 37 deg), so k_p = 7, k_i = 25 there as before; with the filtered difference the first
# rung is unstable (spectral radius 1.001 on Table 1's plant: the 0.468 rad of the old table) and the
# rule steps down 5 times, to p = 1.64 rad/s (k_p = 0.28 1/s, k_i = 2.68 1/s^2; tests/test_margins.py).
# Anti-windup under a voltage limit: conditional integration, the integrator holds while the
# applied voltage sits at +-v_max and integrating would push it further (d_hat enters (4) as
# -d_hat / b_hat, so at +v_max an eta < 0 would raise V further).
#
# Oracle FL is (4) with the true plant's parameters as its model: d = d_ext only, and without an
# injected disturbance the remaining error is the zero-order hold's. It is FL with the true model,
# not a floor: a compensator may go below it (the learned one and FL + PI do, REPORT.md), since a
# d_hat that anticipates the hold's residual r (aerojax/stability.py) removes error the exact
# model leaves. FL with lambda retuned (SetLam) takes its lambda from aerojax/retune.py.

PI_GAIN_MARGIN_DB = 3.0
"""The PI rule's required upper gain margin and (negated) lower gain margin, dB."""
PI_PHASE_MARGIN_DEG = 30.0
"""The PI rule's required phase margin at every gain crossover, degrees."""
PI_FL_ALLOWANCE = (3.0, 10.0)
"""Where FL alone falls short of a stated margin: how much of FL's own (dB, degrees) the PI may cost."""
PI_LADDER = 0.8
PI_LADDER_STEPS = 20
PI_OPERATING_POINTS = (0.0, math.pi / 4)
"""The pitches (rad) the PI rule's loop is linearised at."""


@struct.dataclass
class IntegralAction:
    """FL + PI on eta: gains k_p (1/s), k_i (1/s^2), lam (1/s) of eta, control period dt (s),
    the amplifier limit v_max (V; inf without one) for the anti-windup. What the rule did (static):
    the pole p (rad/s) of the gains, ladder_steps (times p was lowered), margins_met (False: no rung
    met the margins, k_p = k_i = 0), and the worst margins over the operating points of the loop as
    designed: gain_margin_db, gain_margin_low_db (dB), phase_margin_deg (|pm|; -inf: none)."""

    k_p: jax.Array | float
    k_i: jax.Array | float
    lam: jax.Array | float
    v_max: jax.Array | float = float("inf")
    dt: float = struct.field(pytree_node=False, default=0.1)
    p: float = struct.field(pytree_node=False, default=5.0)
    ladder_steps: int = struct.field(pytree_node=False, default=0)
    margins_met: bool = struct.field(pytree_node=False, default=True)
    gain_margin_db: float = struct.field(pytree_node=False, default=math.inf)
    gain_margin_low_db: float = struct.field(pytree_node=False, default=-math.inf)
    phase_margin_deg: float = struct.field(pytree_node=False, default=math.inf)


def _worst(ms: list[margins.Margins]) -> tuple[bool, float, float, float]:
    """(all stable, worst upper gain margin, worst lower gain margin (dB), worst |pm| (deg)); a
    margin that is NaN (unstable) reads -inf, +inf for the lower one."""
    def clean(x, bad):
        return bad if math.isnan(x) else x
    return (all(m.stable for m in ms), min(clean(m.gain_margin_db, -math.inf) for m in ms),
            max(clean(m.gain_margin_low_db, math.inf) for m in ms),
            min(clean(abs(m.phase_margin_deg), -math.inf) for m in ms))


def integral_design(lam: float = 3.0, control_dt: float = 0.1, v_max: float | None = None,
                    true: plant.PlantParams | None = None, nominal: plant.PlantParams | None = None,
                    sensor=None) -> IntegralAction:
    """The rule above: pole placement from p = 0.5 / dt, lowered by PI_LADDER until the sampled loop
    (simulated plant `true`, default Table 1's; the controller's model `nominal`, default Table 1's;
    the sensor model `sensor`, a sensors.SensorModel or None) meets the margins."""
    true = plant.true_plant() if true is None else true
    nominal = plant.nominal_plant() if nominal is None else nominal

    def loops(comp):
        return [margins.margins(margins.sampled_loop(true, nominal, lam, control_dt, comp, sensor, a))
                for a in PI_OPERATING_POINTS]

    fl = _worst(loops(None))
    fl_stable, fl_gm, _, fl_pm = fl
    need_gm, need_pm = PI_GAIN_MARGIN_DB, PI_PHASE_MARGIN_DEG
    if fl_stable:
        need_gm = min(need_gm, fl_gm - PI_FL_ALLOWANCE[0])
        need_pm = min(need_pm, fl_pm - PI_FL_ALLOWANCE[1])
    v_lim = float("inf") if v_max is None else float(v_max)
    p = 0.5 / control_dt
    for step in range(PI_LADDER_STEPS + 1):
        k_p, k_i = max(2.0 * p - lam, 0.0), p * p
        stable, gm, gm_low, pm = _worst(loops(margins.PI(k_p, k_i)))
        if stable and gm >= need_gm and gm_low <= -PI_GAIN_MARGIN_DB and pm >= need_pm:
            return IntegralAction(k_p=k_p, k_i=k_i, lam=lam, v_max=v_lim, dt=control_dt, p=p, ladder_steps=step,
                                  gain_margin_db=gm, gain_margin_low_db=gm_low, phase_margin_deg=pm)
        p *= PI_LADDER
    _, gm, gm_low, pm = fl
    return IntegralAction(k_p=0.0, k_i=0.0, lam=lam, v_max=v_lim, dt=control_dt, p=0.0, ladder_steps=PI_LADDER_STEPS,
                          margins_met=False, gain_margin_db=gm, gain_margin_low_db=gm_low, phase_margin_deg=pm)


def integral_for(params) -> IntegralAction:
    """The rule for an environment (env.EnvParams): its simulated plant, nominal model, lambda,
    control period, sensor model (params.sensor) and voltage limit."""
    return integral_design(float(params.controller.lam), params.timing.control_dt, params.v_max,
                           true=params.plant, nominal=params.controller.nominal, sensor=params.sensor)


def _eta(p, obs: jax.Array) -> jax.Array:
    return (obs[1] - obs[3]) + p.lam * (obs[0] - obs[2])


def integral_init(p: IntegralAction, obs0: jax.Array) -> jax.Array:
    """The integral of eta at the start: 0 (rad)."""
    return jnp.zeros((), obs0.dtype)


def integral_d_hat(p: IntegralAction, obs: jax.Array, c: jax.Array) -> jax.Array:
    """d_hat = k_p eta + k_i I (rad/s^2)."""
    return p.k_p * _eta(p, obs) + p.k_i * c


def integral_update(p: IntegralAction, c: jax.Array, obs: jax.Array, voltage: jax.Array) -> jax.Array:
    """I <- I + dt eta, held while the voltage is at a limit and eta would drive it further."""
    eta = _eta(p, obs)
    at_limit = jnp.abs(voltage) >= p.v_max * (1.0 - 1e-6)
    windup = at_limit & (jnp.sign(voltage) * eta < 0)
    return jnp.where(windup, c, c + p.dt * eta)


INTEGRAL_COMPENSATOR = Stateful(integral_init, integral_d_hat, integral_update)


@dataclasses.dataclass(frozen=True)
class OracleFL:
    """A `tune` of evaluate.simulate: the controller's model is the run's true plant."""

    def __call__(self, params):
        return params.replace(controller=params.controller.replace(nominal=params.plant))


@dataclasses.dataclass(frozen=True)
class SetLam:
    """A `tune` of evaluate.simulate: the controller's lambda set to `lam` (1/s)."""

    lam: float

    def __call__(self, params):
        return params.replace(controller=params.controller.replace(lam=jnp.asarray(self.lam, jnp.float32)))
