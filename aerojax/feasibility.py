"""Can the plant follow the reference at all? The voltage exact tracking needs, against the limit.

Along alpha = alpha_d the plant of Eq. (1)-(2), alpha'' = f(alpha) + b V + d_ext, needs

    V_ref(t) = (alpha_d''(t) - f(alpha_d(t)) - d_ext(t)) / b                        (V)

(Eq. (1) has no damping term, so alpha_d_dot does not enter). No controller can track exactly
with less: a limit v_max below max |V_ref| forces a tracking error whatever the compensation, so
such a condition says nothing about compensators. For alpha_d = A sin(w t) and u = A sin(w t),
with omega0_sq = M_b g D_m / I_p (plant.model),

    V_ref = (omega0_sq sin(u) - w^2 u) / b,   u over [-A, A],

odd in u, so its peak P(A, w) = max_{0 <= u <= A} |omega0_sq sin u - w^2 u| / |b|: at u = A or
where cos u = w^2 / omega0_sq (closed form). P never decreases with A, and for each u the value
is convex in w^2, so over the reference's randomisation (A and w within +-spread of nominal,
reference.sample_reference) the worst case is P at the largest amplitude and one of the two
extreme frequencies: exact, not sampled. The holding voltage |f(A)| / |b| = omega0_sq |sin A| / |b|
is what holding the reference's largest angle takes (Table 1's plant at pi/4: 37.5 V).

An injected disturbance (disturbance.py) adds up to max |d| / |b|, with max |d| = A_d_max
(sqrt(2) + 0.1) (the bracket sin + cos + 0.1 sin 2wt peaks at wt = pi/4): added to P, a bound
that is reached when the disturbance's peak meets the reference's peak of the opposite sign.

Everything here is host-side float64 NumPy of fixed parameters (the verdict of a condition, not a
traced quantity), except `reference_voltage`, a jnp function of time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from aerojax import disturbance as dist_mod
from aerojax import plant
from aerojax import reference as ref_mod

DISTURBANCE_PEAK = math.sqrt(2.0) + 0.1
"""max_t |sin(w t) + cos(w t) + 0.2 sin(w t) cos(w t)|: the peak of d(t) per unit A_d."""


def reference_voltage(params: plant.PlantParams, ref: ref_mod.Reference, t, dist: dist_mod.Disturbance | None = None):
    """V_ref(t) (V, the shape of t (s)): the voltage that keeps the plant `params` exactly on
    alpha_d of `ref`, (alpha_d'' - f(alpha_d) - d_ext) / b (Eq. (2)); d_ext = 0 without `dist`."""
    alpha_d, _, alpha_d_ddot = ref_mod.desired(ref, t)
    d_ext = 0.0 if dist is None else dist_mod.disturbance(dist, t)
    return (alpha_d_ddot - plant.drift(params, alpha_d) - d_ext) / plant.input_gain(params)


def _coefficients(params: plant.PlantParams) -> tuple[float, float]:
    m = plant.model(params)
    return float(m.omega0_sq), abs(float(m.b))


def peak_voltage(params: plant.PlantParams, amplitude: float, omega: float) -> float:
    """P(A, w) = max_t |V_ref(t)| (V) of alpha_d = A sin(w t) on `params` without disturbance:
    the largest |omega0_sq sin u - w^2 u| / |b| over 0 <= u <= |A| (rad, rad/s), exact (u = |A|
    and every critical point cos u = w^2 / omega0_sq inside)."""
    w0sq, b = _coefficients(params)
    a, wsq = abs(float(amplitude)), float(omega) ** 2
    u = [a]
    if w0sq != 0.0 and abs(wsq / w0sq) <= 1.0:
        root = math.acos(wsq / w0sq)
        for n in range(int(a / (2 * math.pi)) + 2):
            u += [c for c in (2 * math.pi * n + root, 2 * math.pi * n - root) if 0.0 < c < a]
    u = np.asarray(u)
    return float(np.max(np.abs(w0sq * np.sin(u) - wsq * u)) / b)


def worst_peak_voltage(params: plant.PlantParams, ref: ref_mod.Reference, spread: float = 0.0) -> float:
    """max of P(A, w) (V) over A and w within +-spread (fraction) of ref's: P at the largest
    amplitude A (1 + spread) and the worse of w (1 - spread), w (1 + spread) (module docstring)."""
    a = abs(float(ref.amplitude)) * (1.0 + spread)
    return max(peak_voltage(params, a, float(ref.omega) * (1.0 + sgn * spread)) for sgn in (-1.0, 1.0))


def holding_voltage(params: plant.PlantParams, angle: float) -> float:
    """|f(angle)| / |b| = omega0_sq |sin(angle)| / |b| (V): the steady voltage that holds the
    plant at a constant pitch `angle` (rad)."""
    w0sq, b = _coefficients(params)
    return abs(w0sq * math.sin(float(angle))) / b


def disturbance_voltage(params: plant.PlantParams, rng: dist_mod.DisturbanceRange | None) -> float:
    """The most voltage (V) that cancelling an injected disturbance drawn from `rng` takes,
    A_d_max DISTURBANCE_PEAK / |b|; 0 without one (None)."""
    if rng is None:
        return 0.0
    return abs(float(rng.A_d_max)) * DISTURBANCE_PEAK / _coefficients(params)[1]


@dataclasses.dataclass(frozen=True)
class Feasibility:
    """The verdict of one condition, voltages in V. peak_voltage: worst-case max |V_ref| over the
    reference's spread plus disturbance_voltage; holding_voltage: the most that holding any angle
    the reference reaches takes (its largest, A (1 + spread), up to pi/2); disturbance_voltage:
    the injected disturbance's worst share (0 without); v_max: the limit (None: none); margin: the
    headroom asked for (V); feasible: v_max is None or peak_voltage + margin <= v_max."""

    peak_voltage: float
    holding_voltage: float
    disturbance_voltage: float
    v_max: float | None
    margin: float
    feasible: bool

    def to_dict(self) -> dict:
        """The record as plain JSON values."""
        return dataclasses.asdict(self)


def assess(params, margin: float = 0.0, spread: float | None = None,
           disturbance: dist_mod.DisturbanceRange | None = None) -> Feasibility:
    """The Feasibility of an environment `params` (env.EnvParams, as env.build returns it: its
    plant, reference, v_max (V), ref_spread and disturbance range): `spread` (fraction) replaces
    params.ref_spread when given (0 for the evaluation's nominal reference), `disturbance` the
    injected range when given (else params.disturbance; None: none); `margin` (V, >= 0)."""
    if margin < 0:
        raise ValueError(f"margin: got {margin!r}; expected a voltage >= 0")
    spread = float(params.ref_spread) if spread is None else float(spread)
    rng = params.disturbance if disturbance is None else disturbance
    extra = disturbance_voltage(params.plant, rng)
    peak = worst_peak_voltage(params.plant, params.reference, spread) + extra
    hold = holding_voltage(params.plant, min(abs(float(params.reference.amplitude)) * (1.0 + spread), math.pi / 2))
    v_max = None if params.v_max is None else float(params.v_max)
    return Feasibility(peak_voltage=peak, holding_voltage=hold, disturbance_voltage=extra, v_max=v_max,
                       margin=float(margin), feasible=v_max is None or peak + margin <= v_max)


def largest_amplitude(params: plant.PlantParams, v_max: float, omega: float = ref_mod.NOMINAL_OMEGA,
                      spread: float = 0.0, margin: float = 0.0, rng: dist_mod.DisturbanceRange | None = None,
                      upper: float = math.pi, tol: float = 1e-10) -> float:
    """The largest nominal amplitude A (rad, in [0, upper]) whose reference A sin(omega t) (omega
    in rad/s), randomised within +-spread, `params` can follow under +-v_max (V) with `margin` (V)
    to spare and the disturbance range `rng` (None: none): bisection to `tol` (rad) on the
    worst-case peak, which never decreases with A. NaN when even A = 0 is infeasible."""
    budget = float(v_max) - float(margin) - disturbance_voltage(params, rng)
    ref = ref_mod.Reference(amplitude=1.0, omega=float(omega))

    def peak(a):
        return worst_peak_voltage(params, ref.replace(amplitude=a), spread)

    if budget < 0:
        return math.nan
    if peak(upper) <= budget:
        return float(upper)
    lo, hi = 0.0, float(upper)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak(mid) <= budget else (lo, mid)
    return lo
