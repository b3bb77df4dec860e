"""The closed-loop AERO pitch axis as a functional environment (gymnax style): the one step.

One step is one control period (0.1 s by default): at t_k the controller observes
s_k = (alpha, alpha_dot, alpha_d, alpha_d_dot), the action is the compensator d_hat_k (rad/s^2),
the feedback-linearisation law (4) gives V_m,k, the voltage is held (zero-order hold) while RK4
integrates the plant (1) over `substeps` steps to t_{k+1}, and the reward (15) is measured where
the action has acted, r_k = -|eta(t_{k+1})| ln(1 + t_{k+1} / reward_time_unit).

    obs, state = reset(key, params)
    obs, state, reward, done, info = step(key, state, d_hat, params)

`EnvParams` (what is fixed for an episode: plant, controller, nominal reference and its
randomisation, disturbance range, rho_0, timing) and `EnvState` (what changes: alpha, alpha_dot,
step index k and time t, the reference and disturbance drawn at reset) are frozen pytrees, so a
batch of different plants or states is just a batched pytree under `vmap`. `rollout.episode`
scans this same `step`, so Gymnasium users (aerojax.gym_env), the trainer and the evaluation all
share one implementation of the closed loop.

Time is kept as the integer step k, and t_k = k * control_dt is computed in float32 from it
(no drift from repeated addition); eta and the reward are evaluated at t_{k+1} = (k+1) control_dt,
the same instant (and the same reference values) as the next observation.

Bit-for-bit: XLA rounds a computation differently depending on what it is fused with (a step
inside `lax.scan` next to a policy network, or a jitted step on its own), so `step` passes its
inputs (state, action, params, and the plant `Model`s computed from params) through an
`optimization_barrier`: the step compiles to the same arithmetic in every context. With the same
EnvParams values as constants of the compiled function (as aerojax's trainer, evaluation and
Gymnasium wrapper all use them), stepping the environment in a Python loop reproduces
`rollout.episode` bit for bit (tests/test_env.py, tests/test_gym_env.py). Params passed as traced
arguments instead give the same numbers to float32 rounding. The Models (M_b g D_m / I_p and
2 K_v D_t / I_p for plant and controller) are computed before the barrier so that they are folded
into constants rather than recomputed every control period.

`done` is true at the time limit (`truncated`, T = duration / control_dt steps) or when the pitch
leaves +-alpha_limit or stops being finite (`diverged`). The plant is deterministic and `key` is not
used by the step: the sensor noise (sensors.py) comes from the episode's sensor key in the state.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from aerojax import controller as ctl
from aerojax import disturbance as dist_mod
from aerojax import plant, plantfile
from aerojax import reference as ref_mod
from aerojax import sensors
from aerojax.fields import POSITIVE, POSITIVE_INT, param, validated


ALPHA0_RANGE = (math.pi / 6, math.pi / 3)
"""The paper's rho_0 for alpha(0), rad."""
RATE0_RANGE = (-0.1, 0.1)
"""The paper's rho_0 for alpha_dot(0), rad/s."""
ALPHA_LIMIT = math.pi
"""Default divergence bound on |alpha|, rad."""
REWARD_TIME_UNIT = 1.0
"""t in seconds in the reward (15): r = -|eta| ln(1 + t / REWARD_TIME_UNIT)."""


@validated
@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Static timing of an episode: duration (s), control period (s), RK4 substeps per period."""

    duration: float = param(60.0, "episode length, s (paper: 60)", POSITIVE)
    control_dt: float = param(0.1, "control period, s (paper: 0.1, 10 Hz)", POSITIVE)
    substeps: int = param(10, "RK4 steps per control period (paper: 10, 100 Hz)", POSITIVE_INT)

    @property
    def steps(self) -> int:
        """Number of control steps T."""
        return int(round(self.duration / self.control_dt))

    @property
    def plant_dt(self) -> float:
        """RK4 step (s)."""
        return self.control_dt / self.substeps


@struct.dataclass
class EnvParams:
    """Everything fixed during an episode; any array leaf may be batched under vmap.

    plant: the simulated plant (Table 1 "dynamic model"); controller: FL's nominal model and lam;
    reference: the nominal alpha_d; ref_spread: `reset` draws A and omega within +-ref_spread
    (fraction) of it (0: nominal); disturbance: `reset` draws one d(t) per episode from this range,
    None: no injected disturbance; alpha0_range (rad) / rate0_range (rad/s): rho_0;
    reward_time_unit (s) in (15); alpha_limit (rad): divergence bound; timing: static EpisodeSpec;
    reward_eta_unit (static): "rad" (eta in rad/s in (15), default) or "deg" (deg/s);
    reward_rate (static): "control", one reward per control period at t_{k+1} (default), or
    "substeps", r_k = sum over the RK4 substeps of -|eta(tau)| ln(1 + tau) at 100 Hz;
    v_max (static, V): the amplifier's limit, the commanded V_m of (4) is clipped to +-v_max before
    the plant (None: no saturation, as the paper; the AERO 2 allows +-24 V, +-18 V recommended);
    sensor (static): a sensors.SensorModel, the controller and the policy see its readings of the
    pitch and rate (None: the true state, the default).
    """

    plant: plant.PlantParams
    controller: ctl.Controller
    reference: ref_mod.Reference = ref_mod.Reference()
    ref_spread: jax.Array | float = 0.0
    disturbance: dist_mod.DisturbanceRange | None = None
    alpha0_range: tuple = ALPHA0_RANGE
    rate0_range: tuple = RATE0_RANGE
    reward_time_unit: jax.Array | float = REWARD_TIME_UNIT
    alpha_limit: jax.Array | float = ALPHA_LIMIT
    timing: EpisodeSpec = struct.field(pytree_node=False, default=EpisodeSpec())
    reward_rate: str = struct.field(pytree_node=False, default="control")
    reward_eta_unit: str = struct.field(pytree_node=False, default="rad")
    v_max: float | None = struct.field(pytree_node=False, default=None)
    sensor: sensors.SensorModel | None = struct.field(pytree_node=False, default=None)


@struct.dataclass
class EnvState:
    """alpha (rad), alpha_dot (rad/s), k (control steps done), t = k control_dt (s, float32), the
    episode's reference and injected disturbance (None: none) and, with a sensor model, the reading
    at t_k (`measured`, a sensors.Reading; None without one)."""

    alpha: jax.Array
    alpha_dot: jax.Array
    k: jax.Array
    t: jax.Array
    reference: ref_mod.Reference
    disturbance: dist_mod.Disturbance | None = None
    measured: sensors.Reading | None = None


def paper_params(timing: EpisodeSpec = EpisodeSpec(), **overrides) -> EnvParams:
    """The paper's set-up: Table 1 plant and controller, lam = 3 1/s, nominal reference
    alpha_d = pi/4 sin(pi t / 5), no injected disturbance; `overrides` replace fields."""
    p = EnvParams(plant=plant.true_plant(), controller=ctl.default_controller(), timing=timing)
    return p.replace(**overrides)


def build(cfg, scalars=None) -> EnvParams:
    """THE environment of a run, from its description: `cfg` a run.TrainConfig (or anything with
    its fields plant, v_max, sensor, spec, reward_rate), `scalars` the run's values of lam (1/s),
    ref_spread, reward_time_unit (s) and alpha_limit (rad) (a resolved run.Hyper, traced inside a
    program; default cfg's). The simulated plant of cfg.plant (plantfile.of: a preset of
    plant.PRESETS, or a plant file's values as cfg.plant_file recorded them), the paper's nominal
    model in the law (4) with gain lam, no injected disturbance, the voltage limit cfg.v_max (else
    the plant's), the sensor model when enabled, the timing cfg.spec. Training, the periodic
    evaluation, `evaluate --checkpoint`, the classical baselines, export and online learning all
    build their environment here, so they cannot disagree."""
    s = cfg if scalars is None else scalars
    simulated = plantfile.of(cfg)
    return EnvParams(plant=simulated.params(),
                     controller=ctl.Controller(plant.nominal_plant(), s.lam),
                     ref_spread=s.ref_spread, reward_time_unit=s.reward_time_unit,
                     alpha_limit=s.alpha_limit, timing=cfg.spec, reward_rate=cfg.reward_rate,
                     reward_eta_unit=getattr(cfg, "reward_eta_unit", "rad"),
                     v_max=simulated.v_max if cfg.v_max is None else cfg.v_max,
                     sensor=cfg.sensor if cfg.sensor.enabled else None)


def time_of(k: jax.Array, timing: EpisodeSpec) -> jax.Array:
    """t_k = k * control_dt (s, float32)."""
    return jnp.asarray(k).astype(jnp.float32) * timing.control_dt


def init_state(params: EnvParams, x0: jax.Array, reference: ref_mod.Reference | None = None,
               disturbance: dist_mod.Disturbance | None = None, k: jax.Array | int = 0,
               sensor_key: jax.Array | None = None) -> EnvState:
    """State at step k (default 0) from x0 = [alpha, alpha_dot]; the reference defaults to the
    nominal one of `params`. With params.sensor, the first reading uses `sensor_key` (default
    PRNGKey(0)): the key of the episode's sensor noise."""
    k = jnp.asarray(k, jnp.int32)
    measured = None
    if params.sensor is not None:
        key = jax.random.PRNGKey(0) if sensor_key is None else sensor_key
        measured = sensors.first_reading(params.sensor, key, x0[0], x0[1], k)
    return EnvState(alpha=x0[0], alpha_dot=x0[1], k=k, t=time_of(k, params.timing),
                    reference=params.reference if reference is None else reference, disturbance=disturbance,
                    measured=measured)


def seen(state: EnvState) -> tuple[jax.Array, jax.Array]:
    """(alpha, alpha_dot) as the controller sees them: the sensor's reading, or the true state."""
    if state.measured is None:
        return state.alpha, state.alpha_dot
    return state.measured.alpha, state.measured.rate


def observe(state: EnvState) -> jax.Array:
    """s = (alpha, alpha_dot, alpha_d, alpha_d_dot) at t (rad, rad/s), shape (4,): the pitch and
    rate as the controller sees them (`seen`)."""
    des = ref_mod.desired(state.reference, state.t)
    return jnp.stack([*seen(state), des[0], des[1]])


def initial_state(key: jax.Array, alpha_range=ALPHA0_RANGE, rate_range=RATE0_RANGE) -> jax.Array:
    """Draw x0 from the paper's rho_0: alpha(0) ~ U(pi/6, pi/3) rad, alpha_dot(0) ~ U(-0.1, 0.1) rad/s."""
    k1, k2 = jax.random.split(key)
    alpha = jax.random.uniform(k1, (), minval=alpha_range[0], maxval=alpha_range[1])
    rate = jax.random.uniform(k2, (), minval=rate_range[0], maxval=rate_range[1])
    return jnp.stack([alpha, rate])


def reset(key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
    """A new episode: x0 ~ rho_0, a reference within +-ref_spread of nominal and, when
    params.disturbance is a range, one injected disturbance; returns (s_0, state)."""
    k_x0, k_ref, k_d = jax.random.split(key, 3)
    x0 = initial_state(k_x0, params.alpha0_range, params.rate0_range)
    ref = ref_mod.sample_reference(k_ref, params.ref_spread, params.reference)
    dist = None if params.disturbance is None else dist_mod.sample_disturbance(k_d, params.disturbance)
    state = init_state(params, x0, ref, dist, sensor_key=jax.random.fold_in(key, 3))
    return observe(state), state


def reward(eta_next: jax.Array, t_next: jax.Array, time_unit: float | jax.Array = REWARD_TIME_UNIT) -> jax.Array:
    """r = -|eta| ln(1 + t / time_unit), Eq. (15); eta in rad/s, t in s."""
    return -jnp.abs(eta_next) * jnp.log1p(t_next / time_unit)


ETA_UNITS = {"rad": 1.0, "deg": 180.0 / math.pi}
"""The unit eta is measured in inside the reward (15) (eta itself is rad/s): rad/s (aerojax's
reading) or deg/s (x 57.3, a reading of the paper's reward scale)."""


def _in_reward_unit(eta: jax.Array, params: EnvParams) -> jax.Array:
    """eta (rad/s) in the reward's unit; rad/s leaves the program unchanged (no multiplication)."""
    return eta if params.reward_eta_unit == "rad" else eta * jnp.float32(ETA_UNITS[params.reward_eta_unit])


def step(key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams,
         record_substeps: bool = False) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict]:
    """One control period with d_hat = action (rad/s^2): returns (s_{k+1}, state, r_k, done, info).

    info: `voltage` V_m,k applied to the plant (V; the law (4) clipped to +-v_max when params.v_max
    is set), `saturated` (the law asked for more than v_max), `eta` eta(t_{k+1}) (rad/s), `t`
    t_{k+1} (s), `d_hat`, `truncated` (time limit), `diverged` (|alpha| > alpha_limit or non-finite)
    and, with `record_substeps`, `substates`: the plant state after each RK4 step, (substeps, 2).
    The substeps run as a lax.scan (plant.hold_step), in training as in evaluation.
    """
    del key  # deterministic plant; the sensor noise's key is the episode's, in state.measured
    timing = params.timing
    models = (plant.model(params.plant), plant.model(params.controller.nominal))
    state, action, params, (true_m, nominal_m) = jax.lax.optimization_barrier((state, action, params, models))
    ctrl = params.controller.replace(nominal=nominal_m)
    d_hat = jnp.asarray(action, state.alpha.dtype)
    x = (state.alpha, state.alpha_dot)
    des = ref_mod.desired(state.reference, state.t)
    voltage = ctl.voltage(ctrl, seen(state), des, d_hat)
    if params.v_max is None:
        saturated = jnp.zeros((), bool)
    else:
        saturated = jnp.abs(voltage) > params.v_max
        voltage = jnp.clip(voltage, -params.v_max, params.v_max)

    if state.disturbance is None:
        def d_ext(tau):
            return jnp.zeros((), state.alpha.dtype)
    else:
        def d_ext(tau):
            return dist_mod.disturbance(state.disturbance, tau)

    substep_reward = params.reward_rate == "substeps"
    x_next, sub = plant.hold_step(true_m, x, state.t, voltage, d_ext, timing.plant_dt, timing.substeps,
                                  record_substeps or substep_reward, scan=True)
    k = state.k + 1
    t_next = time_of(k, timing)
    des_next = ref_mod.desired(state.reference, t_next)
    e, e_dot = ctl.tracking_error(x_next, des_next[0], des_next[1])
    eta_next = ctl.combined_error(ctrl.lam, e, e_dot)
    if substep_reward:  # tau_i = (k substeps + i + 1) plant_dt, i = 0..substeps-1; the last is t_{k+1}
        n = state.k * timing.substeps + 1 + jnp.arange(timing.substeps, dtype=jnp.int32)
        tau = n.astype(jnp.float32) * timing.plant_dt
        des_sub = ref_mod.desired(state.reference, tau)
        eta_sub = ctl.combined_error(ctrl.lam, *ctl.tracking_error((sub[:, 0], sub[:, 1]), des_sub[0], des_sub[1]))
        r = jnp.sum(reward(_in_reward_unit(eta_sub, params), tau, params.reward_time_unit))
    else:
        r = reward(_in_reward_unit(eta_next, params), t_next, params.reward_time_unit)
    measured = None if params.sensor is None else sensors.next_reading(
        params.sensor, state.measured, x_next[0], x_next[1], k, timing.control_dt)
    new = state.replace(alpha=x_next[0], alpha_dot=x_next[1], k=k, t=t_next, measured=measured)
    diverged = ~(jnp.abs(x_next[0]) <= params.alpha_limit) | ~jnp.isfinite(x_next[1])
    truncated = k >= timing.steps
    info = {"voltage": voltage, "saturated": saturated, "eta": eta_next, "t": t_next, "d_hat": d_hat,
            "truncated": truncated, "diverged": diverged}
    if record_substeps:
        info["substates"] = sub
    obs_next = jnp.stack([*seen(new), des_next[0], des_next[1]])  # = observe(new)
    return obs_next, new, r, truncated | diverged, info
