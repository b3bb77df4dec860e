"""Classical compensators for the evaluation protocol: a smooth sliding-mode term, a linear
extended state observer, integral action on eta, and two references: FL with the true model
(oracle) and FL with lambda retuned (the second half of this module).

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
import numpy as np
from flax import struct

from aerojax import disturbance as dist_mod
from aerojax import env, metrics, plant, rollout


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
# Design rule (written before any evaluation): pole placement of the eta loop, both poles at
# s = -p with p dt = 0.5 (5 rad/s at 10 Hz: the sampling rule of the observer above), so
# k_p = max(2 p - lam, 0) and k_i = p^2 (k_p = 7 1/s, k_i = 25 1/s^2 for lam = 3); the integrator
# runs at the control rate (forward Euler over the period). The eta loop with the 10 Hz hold keeps
# its discrete poles inside the unit circle (tests/test_baselines.py checks the spectral radius).
# Anti-windup under a voltage limit: conditional integration, the integrator holds while the
# applied voltage sits at +-v_max and integrating would push it further (d_hat enters (4) as
# -d_hat / b_hat, so at +v_max an eta < 0 would raise V further).
#
# Oracle FL is (4) with the true plant's parameters as its model: d = d_ext only, and without an
# injected disturbance the remaining error is the zero-order hold's (the floor any compensator
# approaches). FL with lambda retuned: the best lambda of LAM_SWEEP on the simulator (rule: the
# smallest mean steady RMSE, t >= STEADY_AFTER at the control instants, of FL alone over
# LAM_DESIGN_RUNS initial conditions from rho_0 drawn with the design seed LAM_DESIGN_SEED, never
# the evaluation's; the environment's plant, voltage limit and timing, the nominal reference, no
# injected disturbance), among the lambdas whose mean RMS voltage stays within LAM_VOLTAGE_BUDGET
# (+10 %, about what the learned compensator spends) of FL's at the environment's own lambda.
# Without that budget the rule would take the largest lambda: lambda = 16 cuts the steady error
# to 2.4 mrad with an RMS voltage of 311 V and peaks of 3,600 V (measured when this rule was set).

LAM_SWEEP = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0)
"""The lambdas (1/s) the retuning rule tries."""
LAM_DESIGN_RUNS = 16
LAM_DESIGN_SEED = 2026
LAM_VOLTAGE_BUDGET = 1.1
"""The retuned lambda's mean RMS voltage may be at most this times FL's at the environment's lambda."""


@struct.dataclass
class IntegralAction:
    """FL + PI on eta: gains k_p (1/s), k_i (1/s^2), lam (1/s) of eta, control period dt (s),
    the amplifier limit v_max (V; inf without one) for the anti-windup."""

    k_p: jax.Array | float
    k_i: jax.Array | float
    lam: jax.Array | float
    v_max: jax.Array | float = float("inf")
    dt: float = struct.field(pytree_node=False, default=0.1)


def integral_design(lam: float = 3.0, control_dt: float = 0.1, v_max: float | None = None) -> IntegralAction:
    """The pole-placement rule above: double pole at p = 0.5 / dt."""
    p = 0.5 / control_dt
    return IntegralAction(k_p=max(2.0 * p - lam, 0.0), k_i=p * p, lam=lam,
                          v_max=float("inf") if v_max is None else float(v_max), dt=control_dt)


def integral_for(params) -> IntegralAction:
    """The rule for an environment (env.EnvParams): its lambda, control period and voltage limit."""
    return integral_design(float(params.controller.lam), params.timing.control_dt, params.v_max)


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


def retuned_lam(params, lams=LAM_SWEEP, runs: int = LAM_DESIGN_RUNS, seed: int = LAM_DESIGN_SEED,
                budget: float = LAM_VOLTAGE_BUDGET) -> tuple[float, dict]:
    """The retuning rule above for an environment (env.EnvParams): (the chosen lambda, {lambda:
    {"steady_rmse" (rad), "rms_voltage" (V), "within_budget"}}) of FL alone over the design
    conditions; a diverging lambda scores inf. The environment's own lambda is always tried."""
    own = float(params.controller.lam)
    lams = tuple(sorted(set(map(float, lams)) | {own}))
    x0s = jax.vmap(env.initial_state)(jax.random.split(jax.random.PRNGKey(seed), runs))
    t = rollout.control_times(params.timing)
    zeros = jnp.zeros(params.timing.steps)

    def score(lam):
        p = params.replace(controller=params.controller.replace(lam=lam))

        def one(x0):
            traj = rollout.episode(p, env.init_state(p, x0), lambda obs, xi: jnp.zeros((), obs.dtype), zeros)
            return jnp.stack([metrics.steady_rmse(t, traj.obs[:, 0] - traj.obs[:, 2]),
                              jnp.sqrt(jnp.mean(traj.voltage ** 2))])
        return jnp.mean(jax.vmap(one)(x0s), axis=0)

    res = np.asarray(jax.jit(jax.vmap(score))(jnp.asarray(lams, jnp.float32)), np.float64)
    res = np.where(np.isfinite(res), res, np.inf)
    limit = budget * res[lams.index(own), 1]
    ok = res[:, 1] <= limit
    table = {lam: {"steady_rmse": float(r), "rms_voltage": float(v), "within_budget": bool(o)}
             for lam, (r, v), o in zip(lams, res, ok)}
    best = min((i for i in range(len(lams)) if ok[i]), key=lambda i: res[i, 0])
    return lams[best], table
