"""The AERO pitch axis (paper Eq. (1)), its RK4 integrator and the zero-order hold.

    I_p alpha'' + M_b g D_m sin(alpha) = 2 K_v D_t V_m                  (1)
    alpha'' = f(alpha) + b V_m + d_ext(t),                              (2), plus d_ext
    f(alpha) = -M_b g D_m sin(alpha) / I_p,   b = 2 K_v D_t / I_p.

Table 1 of the paper gives two parameter sets: the "dynamic model" (the true plant, simulated)
and the "controller" model (what feedback linearisation believes, giving f_hat and b_hat).
Table 1 lists D_m and D_t in mm and K_v in mN/V; `PlantParams` holds SI units throughout.

The plant state is `x = (alpha, alpha_dot)` (rad, rad/s): a length-2 array or, on the hot path, a
tuple of two scalars (a stacked state would make XLA:CPU compute both components of every RK4
stage in one non-vectorised kernel; see benchmarks/README.md). Everything here is a pure function
of its arguments; `PlantParams` is a frozen pytree, so a batch of different plants is a batched
`PlantParams` under `vmap`.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from aerojax import trig
from aerojax.fields import POSITIVE, one_of, param

G_EARTH = 9.81  # m/s^2, the paper's value


@struct.dataclass
class PlantParams:
    """Physical parameters of the pitch axis, SI units.

    I_p: moment of inertia (kg m^2); M_b: body mass (kg); D_m: pitch axis to centre of mass (m);
    K_v: voltage-to-thrust constant (N/V); D_t: rotor centre to pitch axis (m); g (m/s^2).
    """

    I_p: jax.Array | float
    M_b: jax.Array | float
    D_m: jax.Array | float
    K_v: jax.Array | float
    D_t: jax.Array | float
    g: jax.Array | float = G_EARTH


def true_plant() -> PlantParams:
    """Table 1, "Dynamic model" column: the plant that is simulated."""
    return PlantParams(I_p=2.15e-2, M_b=1.075, D_m=7.95e-3, K_v=5e-3, D_t=158e-3)


PERTURBED = ("I_p", "M_b", "D_m", "K_v", "D_t")
"""The fields a parameter variation draws (perturbed_plant), in the order of its factors; g never."""


def perturbed_plant(key: jax.Array, spread: float | jax.Array | tuple, base: PlantParams | None = None) -> PlantParams:
    """`base` (default: the true plant) with each of I_p, M_b, D_m, K_v, D_t multiplied by an
    independent U(1 - spread, 1 + spread) factor (g unchanged): a parameter variation. `spread` is
    one half-width for every field (a fraction, a Python float or traced) or a tuple of five, one
    per field of PERTURBED (0: that field exactly base's); the per-field draw with five equal
    half-widths is the scalar one, bit for bit (the same bits, the same float32 bounds)."""
    base = true_plant() if base is None else base
    if isinstance(spread, (tuple, list)):  # the bounds as the scalar's: 1 -+ s in float64, then float32
        lo, hi = (np.asarray([1.0 + sign * float(s) for s in spread], np.float32) for sign in (-1.0, 1.0))
    else:
        lo, hi = 1.0 - spread, 1.0 + spread
    u = jax.random.uniform(key, (5,), minval=lo, maxval=hi)
    return base.replace(I_p=base.I_p * u[0], M_b=base.M_b * u[1], D_m=base.D_m * u[2], K_v=base.K_v * u[3],
                        D_t=base.D_t * u[4])


def aero2_plant() -> PlantParams:
    """Quanser's published AERO 2 values (Quanser Aero 2 User Manual, Table 2.2 "Quanser Aero 2
    System Parameters"): M_b = 1.07 kg (mass of body), D_m = 2.42 mm (the manual's "displacement of
    center of mass (z-axis)", -2.42 mm: below the pitch axis, the pendulous sign of Eq. (1)),
    I_p = J_p = 2.32e-2 kg m^2 (pitch inertia), D_t = 0.168 m (thrust displacement).

    K_v is not published by Quanser (the manual gives the DC motor's constants, not the
    voltage-to-thrust gain; Quanser's courseware has it identified on each device), so this preset
    keeps the paper's Table 1 "dynamic model" value, K_v = 5 mN/V: replace it by the value
    identified on your device (`aero2_plant().replace(K_v=...)`). With these values holding the
    paper's alpha = pi/4 takes M_b g D_m sin(alpha) / (2 K_v D_t) = 10.7 V, inside the amplifier's
    +-24 V (Table 1's plant needs 37.5 V)."""
    return PlantParams(I_p=2.32e-2, M_b=1.07, D_m=2.42e-3, K_v=5e-3, D_t=0.168)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named simulated plant (`--plant NAME`): its PlantParams and the amplifier limit (V) that
    comes with the device (None: no saturation, as the paper)."""

    params: Callable[[], PlantParams]
    v_max: float | None
    source: str


PRESETS = {
    "paper": Preset(true_plant, None, "the paper's Table 1, dynamic model column"),
    "aero2": Preset(aero2_plant, 24.0, "Quanser Aero 2 User Manual, Table 2.2 (K_v from Table 1: not published); "
                                       "amplifier +-24 V maximum (+-18 V recommended)"),
}
"""`--plant paper|aero2` of train, sweep and evaluate (`--plant PATH.json`: a plant file,
aerojax.plantfile.resolve). The controller's nominal model stays the paper's Table 1 "controller"
column with either (FL is designed with the model the paper gives; the compensator learns the
mismatch); `--v-max` overrides the preset's limit."""


def v_max_param():
    """The `v_max` field of the training and evaluation configs (`--v-max`)."""
    return param(None, "amplifier limit, V (AERO 2: 24 max, 18 recommended): the commanded voltage of (4) is "
                       "clipped to +-V before the plant (default: the --plant preset's, none for paper, 24 for "
                       "aero2, a plant file's v_max)", POSITIVE)


def preset_param():
    """The `plant` field of the training and evaluation configs (`--plant`): a preset name or the
    path of a plant file (aerojax.plantfile, resolved there)."""
    return param("paper", "the simulated plant: paper (Table 1's dynamic model), aero2 (Quanser's published "
                          "AERO 2 values, +-24 V amplifier; aerojax/plant.py) or PATH.json, a plant file (python "
                          "-m aerojax.identify; its v_max is the default limit; a run records its values, and "
                          "resume, evaluate --checkpoint and export use those); the controllers keep Table 1's "
                          "controller model", one_of(*PRESETS, suffix=".json"), metavar="{paper,aero2,PATH.json}")


def preset_v_max(name: str, v_max: float | None) -> float | None:
    """The voltage limit of a run on preset `name`: `v_max` when given, else the device's."""
    return PRESETS[name].v_max if v_max is None else v_max


def nominal_plant() -> PlantParams:
    """Table 1, "Controller" column: the model feedback linearisation is designed with."""
    return PlantParams(I_p=1e-2, M_b=1.0, D_m=5e-3, K_v=3e-3, D_t=200e-3)


@struct.dataclass
class Model:
    """The two combinations of PlantParams that the dynamics use: alpha'' = -omega0_sq sin(alpha)
    + b V_m, with omega0_sq = M_b g D_m / I_p (1/s^2) and b = 2 K_v D_t / I_p (rad/s^2 per V).

    Every function here that takes PlantParams also takes a Model: env.step computes the Models
    once per step, before its optimization barrier, so that they are constants of the compiled
    step rather than arithmetic repeated in every control period."""

    omega0_sq: jax.Array | float
    b: jax.Array | float


def model(params: PlantParams | Model) -> Model:
    """The Model of `params` (a Model is returned as it is)."""
    if isinstance(params, Model):
        return params
    return Model(omega0_sq=params.M_b * params.g * params.D_m / params.I_p,
                 b=2.0 * params.K_v * params.D_t / params.I_p)


def drift(params: PlantParams | Model, alpha: jax.Array) -> jax.Array:
    """f(alpha) = -M_b g D_m sin(alpha) / I_p (rad/s^2), Eq. (2)."""
    return -model(params).omega0_sq * trig.sin(alpha)


def input_gain(params: PlantParams | Model) -> jax.Array:
    """b = 2 K_v D_t / I_p (rad/s^2 per V), Eq. (2)."""
    return model(params).b


def vector_field(params: PlantParams | Model, x, voltage: jax.Array, d_ext: jax.Array):
    """dx/dt for x = (alpha, alpha_dot), motor voltage V_m (V) and an added acceleration d_ext
    (rad/s^2); returned in the container type of x (array or tuple)."""
    alpha, alpha_dot = x[0], x[1]
    alpha_ddot = drift(params, alpha) + input_gain(params) * voltage + d_ext
    return (alpha_dot, alpha_ddot) if isinstance(x, tuple) else jnp.stack([alpha_dot, alpha_ddot])


def energy(params: PlantParams, x: jax.Array) -> jax.Array:
    """Mechanical energy per unit inertia of the unforced pendulum (J / (kg m^2) = rad^2/s^2).

    E = alpha_dot^2 / 2 + (M_b g D_m / I_p)(1 - cos(alpha)); conserved when V_m = 0 and d_ext = 0.
    """
    return 0.5 * x[1] ** 2 + model(params).omega0_sq * (1.0 - jnp.cos(x[0]))


def rk4_step(fun: Callable, t: jax.Array, x, dt: float):
    """One classic fourth-order Runge-Kutta step of dx/dt = fun(t, x) from t to t + dt; x is any
    pytree of arrays and fun returns the same structure."""

    def axpy(a, y, k):
        return jax.tree.map(lambda yi, ki: yi + a * ki, y, k)

    k1 = fun(t, x)
    k2 = fun(t + 0.5 * dt, axpy(0.5 * dt, x, k1))
    k3 = fun(t + 0.5 * dt, axpy(0.5 * dt, x, k2))
    k4 = fun(t + dt, axpy(dt, x, k3))
    return jax.tree.map(lambda y, a, b, c, d: y + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), x, k1, k2, k3, k4)


def hold_step(
    params: PlantParams | Model,
    x: tuple[jax.Array, jax.Array],
    t: jax.Array,
    voltage: jax.Array,
    d_ext_fn: Callable[[jax.Array], jax.Array],
    dt: float,
    substeps: int,
    record: bool = False,
    scan: bool = False,
) -> tuple[tuple[jax.Array, jax.Array], jax.Array | None]:
    """Integrate one control interval with the voltage held constant (zero-order hold).

    Runs `substeps` RK4 steps of size `dt` (s) from time t (s) on x = (alpha, alpha_dot);
    `d_ext_fn(t)` is the injected disturbance acceleration (rad/s^2). Returns the state at the end
    of the interval and, with `record`, the states after each substep, shape (substeps, 2). With
    `scan` (what env.step uses, in training and evaluation) the substeps are a `lax.scan`; without
    it a Python loop unrolled into the caller's program: the same operations at the same float32
    times, equal to the scan to float32 rounding (tests/test_plant.py). The scan is what the
    programs use because the unrolled loop costs at every compilation: tracing the training's chunk
    program took 1.2-1.5 s unrolled against 0.3 s scanned (10 substeps), and unrolled and recorded,
    XLA's CPU program grows exponentially slower beyond about 17 substeps (15 s for two 60 s
    episodes at 20). The default training's outputs are bit for bit the same either way (measured:
    both algorithms, 150 episodes, returns, evaluations and parameters).
    """

    def fun(tau, y):
        return vector_field(params, y, voltage, d_ext_fn(tau))

    x = (x[0], x[1])
    if scan:
        offsets = jnp.asarray([i * dt for i in range(substeps)], jnp.float32)  # = the loop's f32(i dt)

        def body(y, offset):
            y = rk4_step(fun, t + offset, y, dt)
            return y, (jnp.stack(y) if record else None)

        x, states = jax.lax.scan(body, x, offsets)
        return x, states
    states = []
    for i in range(substeps):
        x = rk4_step(fun, t + i * dt, x, dt)
        states.append(jnp.stack(x) if record else None)
    return x, (jnp.stack(states) if record else None)
