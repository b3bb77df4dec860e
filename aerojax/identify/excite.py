"""The excitation experiment: a safe, informative run for identification, in deploy's real-time
loop with its safety stops (aerojax.deploy.run_loop behind a PlantIO).

The excitation is feedback linearisation (4) (aerojax.deploy's NumPy law, no compensator) with
the prior model of the base preset (aero2: Quanser's AERO 2 values) tracking a multisine pitch
reference inside the operating range [0, pi/3], plus an optional pseudo-random binary voltage
dither (off by default):

    alpha_d(t) = s(t) (centre + sum_i a_i sin(omega_i t + phi_i)),   sum_i a_i = amplitude,
    V(t)       = V_FL(4) + dither * p(t),   p = +-1 held for dither_hold s (seeded), clipped to +-v_max.

Why: omega0_sq is seen through sin(alpha), so the pitch sweeps the operating range (default
pi/6 +- 0.45 rad: 0.07 to 0.97 rad, inside [0, pi/3]); b is separated from omega0_sq by the
reference's acceleration (the voltage is not a function of the pitch alone); friction by the
rate. The dither was measured not to help in simulation (a 1 V dither changed the standard
deviations of omega0_sq and b by under 5 %, with the prior model right or wrong), so it is off;
it remains for a device whose loop would make V nearly a function of the pitch. The three sines
(omega = 0.3, 0.8, 1.5 rad/s, Schroeder phases, equal amplitudes) are slow enough for lambda = 3
1/s to track, and s(t) (a smooth step over `ramp` s from 0) starts the reference at rest at 0
rad. On the AERO 2 preset the largest voltage is 15 V (16.5 V with the sensors' noise fed back),
inside Quanser's recommended 18 V. Duration: 120 s by default (24 segments of 5 s; a 60 s run
gives 1.4 to 1.6 times the standard deviations of a 120 s one, measured on the AERO 2 preset).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np

from aerojax import controller, deploy
from aerojax.identify import logs

OPERATING_RANGE = (0.0, math.pi / 3)
"""The pitch range (rad) the reference stays in."""


@dataclasses.dataclass(frozen=True)
class Excitation:
    """The excitation's design: duration (s); the reference's centre and amplitude (rad, the
    reference within centre +- amplitude), its angular frequencies omegas (rad/s) and start-up
    ramp (s); the dither's amplitude (V) and hold (s), its seed; lam (1/s) of the law (4); the
    control period (s)."""

    duration: float = 120.0
    centre: float = math.pi / 6
    amplitude: float = 0.45
    omegas: tuple = (0.3, 0.8, 1.5)
    ramp: float = 5.0
    dither: float = 0.0
    dither_hold: float = 0.5
    seed: int = 0
    lam: float = controller.LAM
    control_dt: float = 0.1

    def check(self) -> Excitation:
        """Itself, or IdentifyError (one line) when the reference could leave OPERATING_RANGE or a
        value is not positive."""
        lo, hi = OPERATING_RANGE
        for name in ("duration", "ramp", "dither_hold", "control_dt", "lam"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise logs.IdentifyError(f"--{name.replace('_', '-')}: got {v!r}; expected a finite number > 0")
        if not (math.isfinite(self.dither) and self.dither >= 0):
            raise logs.IdentifyError(f"--dither: got {self.dither!r}; expected a finite voltage >= 0")
        if not (lo <= self.centre <= hi):
            raise logs.IdentifyError(f"--centre: got {self.centre!r}; expected a pitch in [0, {hi:.4g}] rad (pi/3)")
        room = min(self.centre - lo, hi - self.centre)
        if not (0 < self.amplitude <= room + 1e-12):
            raise logs.IdentifyError(f"--amplitude: got {self.amplitude!r}; expected a pitch amplitude in (0, "
                                     f"{room:.4g}] rad with --centre {self.centre:.4g} (the reference inside [0, "
                                     "pi/3])")
        return self

    def phases(self) -> np.ndarray:
        """Schroeder's phases phi_i = -pi i (i - 1) / K (a low peak of the sum)."""
        k = np.arange(1, len(self.omegas) + 1)
        return -np.pi * k * (k - 1) / len(self.omegas)


def reference(design: Excitation, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(alpha_d, alpha_d_dot, alpha_d_ddot) at t (s): the ramped multisine (rad, rad/s, rad/s^2)."""
    t = np.asarray(t, np.float64)
    w = np.asarray(design.omegas, np.float64)
    a = design.amplitude / len(w)
    arg = np.multiply.outer(t, w) + design.phases()
    m = design.centre + a * np.sin(arg).sum(-1)
    m1 = a * (w * np.cos(arg)).sum(-1)
    m2 = -a * (w ** 2 * np.sin(arg)).sum(-1)
    u = np.clip(t / design.ramp, 0.0, 1.0)
    inside = (t > 0) & (t < design.ramp)
    s, s1, s2 = 3 * u ** 2 - 2 * u ** 3, np.where(inside, 6 * u * (1 - u) / design.ramp, 0.0), \
        np.where(inside, (6 - 12 * u) / design.ramp ** 2, 0.0)
    return s * m, s1 * m + s * m1, s2 * m + 2 * s1 * m1 + s * m2


def dither_signs(design: Excitation) -> np.ndarray:
    """The dither's +-1 levels, one per hold from the end of the ramp (seeded by design.seed)."""
    n = int(math.ceil(design.duration / design.dither_hold)) + 2
    return np.random.default_rng(design.seed).choice([-1.0, 1.0], n)


class ExcitationController:
    """What deploy.run_loop drives: `.policy.meta["control_dt"]` and `.step(alpha, alpha_dot, t)`
    -> V. The law (4) is aerojax.deploy.Controller's with d_hat = 0 and the prior model `nominal`
    ({I_p, M_b, D_m, K_v, D_t, g}, SI); the dither is added after it and the sum clipped to
    +-v_max (None: no limit)."""

    def __init__(self, design: Excitation, nominal: dict, v_max: float | None):
        self.design, self.v_max = design.check(), v_max
        meta = {"nominal": dict(nominal), "lam": design.lam, "reference": {"amplitude": 0.0, "omega": 0.0},
                "control_dt": design.control_dt, "v_max": None, "excitation": dataclasses.asdict(design)}
        self.policy = deploy.Policy(layers=(), meta=meta)
        self.law = deploy.Controller(self.policy, v_max=None, compensate=False)
        self.signs = dither_signs(design)

    def dither(self, t: float) -> float:
        """The dither voltage at t (s): 0 during the ramp."""
        d = self.design
        if t < d.ramp:
            return 0.0
        return d.dither * float(self.signs[min(int((t - d.ramp) / d.dither_hold + 1e-9), len(self.signs) - 1)])

    def step(self, alpha: float, alpha_dot: float, t: float) -> float:
        """The voltage (V) to hold for the next period from the measured pitch (rad), rate (rad/s)
        and the time since the start (s)."""
        a_d, ad_d, add_d = (float(x) for x in reference(self.design, t))
        v = self.law.law(alpha, alpha_dot, a_d, ad_d, add_d, d_hat=0.0) + self.dither(t)
        return v if self.v_max is None else min(max(v, -self.v_max), self.v_max)


class MeasuredPlant:
    """A PlantIO that reads another through the AERO 2's sensors as aerojax.sensors models them
    ("measured" rate): the pitch quantised to counts_per_rev per revolution, the rate with white
    noise of std rate_noise (rad/s), seeded."""

    def __init__(self, io, counts_per_rev: int = 2880, rate_noise: float = 0.02, seed: int = 0):
        self.io, self.q, self.rate_noise = io, 2 * math.pi / counts_per_rev if counts_per_rev else 0.0, rate_noise
        self.rng = np.random.default_rng(seed)

    def enable(self) -> None:
        self.io.enable()

    def read(self) -> tuple[float, float]:
        alpha, rate = self.io.read()
        alpha = self.q * round(alpha / self.q) if self.q else alpha
        return alpha, rate + self.rate_noise * float(self.rng.standard_normal())

    def write(self, volts: float) -> None:
        self.io.write(volts)

    def disable(self) -> None:
        self.io.disable()


class VirtualClock:
    """A clock for run_loop that advances only when slept on (s): a run as fast as the CPU allows."""

    def __init__(self, t0: float = 0.0):
        self.t = t0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += max(s, 0.0)


def run(design: Excitation, io, nominal: dict, v_max: float | None, pitch_limit: float = 1.5,
        clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> dict:
    """The excitation on `io` in deploy.run_loop (its safety stops: 0 V beyond |alpha| >
    pitch_limit rad, on a non-finite reading or any error); its result, with "excitation"."""
    ctrl = ExcitationController(design, nominal, v_max)
    res = deploy.run_loop(ctrl, io, design.duration, pitch_limit, clock=clock, sleep=sleep)
    return res | {"excitation": dataclasses.asdict(design)}


def simulate(design: Excitation, true: dict, nominal: dict, v_max: float | None, x0=(0.0, 0.0),
             sensor: bool = False, seed: int = 0, virtual: bool = True, pitch_limit: float = 1.5) -> dict:
    """`run` on deploy.SimulatedPlant of `true` ({I_p, M_b, D_m, K_v, D_t, g}, SI) from x0, read
    through MeasuredPlant (seed) with `sensor`, on a VirtualClock with `virtual` (else real time)."""
    clock = VirtualClock() if virtual else time.monotonic
    io = deploy.SimulatedPlant(true, x0, clock=clock)
    io = MeasuredPlant(io, seed=seed) if sensor else io
    return run(design, io, nominal, v_max, pitch_limit, clock=clock, sleep=clock.sleep if virtual else time.sleep)
