"""Discrete-time gain, phase and delay margins of the sampled eta loop (design-time, NumPy float64).

The loop that the linear designs close around the pitch axis, linearised about a pitch alpha_op
(rad) with the reference held (it is exogenous: deviations of e are deviations of alpha), at the
control period dt (s) and broken at the plant input, the voltage:

- plant (2), linearised, zero-order hold: alpha'' = -c alpha + b u, c = omega0^2 cos(alpha_op)
  (1/s^2) and b (rad/s^2 per V) of the simulated plant ("true"), u (V) held over each period:
  x_{k+1} = Phi x_k + Gamma u_k, x = (alpha, alpha_dot), the exact discretisation;
- the sensor (sensors.py, linearised: quantisation and noise left out): the pitch as it is; the rate
  as it is ("measured", or no sensor model) or the filtered difference ("difference")
      rate_k = a rate_{k-1} + (1 - a)(alpha_k - alpha_{k-1}) / dt,   a = exp(-dt / rate_tau)
  (states alpha_{k-1}, rate_{k-1});
- the law (4) linearised, with the controller's model c_hat = omega0_hat^2 cos(alpha_op), b_hat:
      V_c,k = (c_hat alpha_k - d_hat_k - lam rate_k - lam eta_k) / b_hat,   eta_k = rate_k + lam alpha_k;
- the compensator (baselines.py): FL alone, d_hat = 0 (None); FL + PI, d_hat_k = k_p eta_k + k_i I_k,
  I_{k+1} = I_k + dt eta_k (PI; the anti-windup is inactive in the linear loop); FL + ESO (ESO),
  d_hat_k = z2_k, z1_{k+1} = z1 + dt (-c_hat alpha_k + b_hat V_c,k + z2 + 2 omega_o (rate_k - z1)),
  z2_{k+1} = z2 + dt omega_o^2 (rate_k - z1): the observer reads the controller's own command V_c
  (it sits on the controller's side of the break; a gain or delay at the plant input is not seen).

So x_{k+1} = A x_k + B u_k, V_c,k = C x_k (no direct term: u_k acts on x_{k+1}); the closed loop is
u = V_c, and the loop transfer function is L(z) = -C (zI - A)^{-1} B (negative-feedback convention:
closed loop 1 + L = 0). The parameter mismatch of the true model enters as the gain b / b_hat and
the drift c - (b / b_hat) c_hat of the linearisation.

Margins (`margins`), for z = e^{j theta}, theta = omega dt in [0, pi]:
- gain: with u = k V_c the loop is stable for k in (k_low, k_up); stability can change only where
  L meets the negative real axis, L = -1 / k (a crossing, or theta = 0 or pi, where L is real), so
  k_up is the smallest such k > 1 (inf: none) and k_low the largest in (0, 1) (0: none); gain margin
  20 log10 k_up (dB), lower gain margin 20 log10 k_low (dB, <= 0; -inf: any reduction is tolerated).
  When the loop is unstable at k = 1 they bound the stable interval nearest to 1 (gain_margin_db < 0:
  the gain must come down by that much; NaN: no positive k stabilises);
- phase: at each gain crossover |L| = 1, pm = 180 deg + arg L wrapped to (-180, 180]; the phase
  margin is the crossover's pm of smallest magnitude (negative where a phase lead, not a lag, of
  that size reaches -1; in an unstable loop it means nothing);
- delay: a delay of N samples multiplies L by e^{-j N theta}: at each crossover the lag that
  reaches -1 is (180 deg + arg L) mod 360 deg, so N_c = lag_c / theta_c; the delay margin is the
  smallest N_c (samples) and N_c dt (s), inf without a crossover, 0 when already unstable. An
  integer delay below it keeps the loop stable, the next integer above it destabilises
  (tests/test_margins.py).

Everything is NumPy in float64 (design-time analysis: no JAX, no jax.config).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from aerojax import plant, sensors

GRID = 4001
"""Points of the log-spaced frequency grid theta in [THETA_MIN, pi] on which crossings are found
(each then refined by bisection to float64 precision)."""
THETA_MIN = 1e-6


@dataclasses.dataclass(frozen=True)
class PI:
    """FL + PI on eta: k_p (1/s), k_i (1/s^2)."""

    k_p: float
    k_i: float


@dataclasses.dataclass(frozen=True)
class ESO:
    """FL + ESO: observer bandwidth omega_o (rad/s), l1 = 2 omega_o, l2 = omega_o^2."""

    omega_o: float


@dataclasses.dataclass(frozen=True)
class Loop:
    """The sampled loop broken at the plant input: x_{k+1} = A x_k + B u_k, V_c,k = C x_k; `states`
    names the components of x; dt (s)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    states: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Margins:
    """The margins of a Loop (module docstring): stable (spectral radius of A + B C < 1), k_low and
    k_up (the stable gain interval), gain_margin_db, gain_margin_low_db, phase_crossover (rad/s,
    where arg L = -180 deg at k_up; NaN: none), phase_margin_deg and gain_crossover (rad/s; inf / NaN
    without a crossover), delay_margin_s and delay_margin_samples."""

    stable: bool
    spectral_radius: float
    k_low: float
    k_up: float
    gain_margin_db: float
    gain_margin_low_db: float
    phase_crossover: float
    phase_margin_deg: float
    gain_crossover: float
    delay_margin_s: float
    delay_margin_samples: float


def zoh(c: float, b: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of alpha'' = -c alpha + b u under a zero-order hold of dt (s): Phi = [[C, S],
    [-c S, C]], Gamma = b [G, S] with C = cos(w dt), S = sin(w dt) / w, G = (1 - C) / c (w^2 = c;
    cosh / sinh for c < 0), from their power series (exact at c = 0, 60 terms)."""
    x, cs, ss, gs = -c * dt * dt, 0.0, 0.0, 0.0
    term = 1.0  # x^n / (2n)!
    for n in range(60):
        cs += term
        ss += term / (2 * n + 1)
        gs += term / ((2 * n + 1) * (2 * n + 2))
        term *= x / ((2 * n + 1) * (2 * n + 2))
    big_c, big_s, big_g = cs, ss * dt, gs * dt * dt
    return np.array([[big_c, big_s], [-c * big_s, big_c]]), b * np.array([big_g, big_s])


def sampled_loop(true: plant.PlantParams | plant.Model, nominal: plant.PlantParams | plant.Model, lam: float,
                 dt: float, compensator: PI | ESO | None = None, sensor: sensors.SensorModel | None = None,
                 alpha_op: float = 0.0) -> Loop:
    """The Loop of the module docstring: simulated plant `true`, the controller's model `nominal`,
    gain lam (1/s), control period dt (s), `compensator` (None: FL alone), the sensor model (its rate
    filter when it has rate "difference"; None or "measured": the rate itself), about alpha_op (rad)."""
    m, mh = plant.model(true), plant.model(nominal)
    c, b = float(m.omega0_sq) * math.cos(alpha_op), float(m.b)
    c_hat, b_hat = float(mh.omega0_sq) * math.cos(alpha_op), float(mh.b)
    difference = sensor is not None and sensor.enabled and sensor.rate == "difference"
    names = ["alpha", "alpha_dot"] + (["alpha_prev", "rate_prev"] if difference else [])
    names += {PI: ["I"], ESO: ["w_hat", "d_hat"]}.get(type(compensator), [])
    n = len(names)
    idx = {s: i for i, s in enumerate(names)}

    def unit(s):
        v = np.zeros(n)
        v[idx[s]] = 1.0
        return v

    if difference:
        a = math.exp(-dt / sensor.rate_tau) if sensor.rate_tau > 0 else 0.0
        rate = a * unit("rate_prev") + (1.0 - a) * (unit("alpha") - unit("alpha_prev")) / dt
    else:
        rate = unit("alpha_dot")
    eta = rate + lam * unit("alpha")
    if isinstance(compensator, PI):
        d_hat = compensator.k_p * eta + compensator.k_i * unit("I")
    elif isinstance(compensator, ESO):
        d_hat = unit("d_hat")
    else:
        d_hat = np.zeros(n)
    C = (c_hat * unit("alpha") - d_hat - lam * rate - lam * eta) / b_hat
    phi, gamma = zoh(c, b, dt)
    A, B = np.zeros((n, n)), np.zeros(n)
    A[:2, :2], B[:2] = phi, gamma
    if difference:
        A[idx["alpha_prev"]] = unit("alpha")
        A[idx["rate_prev"]] = rate
    if isinstance(compensator, PI):
        A[idx["I"]] = unit("I") + dt * eta
    elif isinstance(compensator, ESO):
        w = compensator.omega_o
        innov = rate - unit("w_hat")
        A[idx["w_hat"]] = unit("w_hat") + dt * (-c_hat * unit("alpha") + b_hat * C + unit("d_hat") + 2 * w * innov)
        A[idx["d_hat"]] = unit("d_hat") + dt * w * w * innov
    return Loop(A=A, B=B, C=C, dt=dt, states=tuple(names))


def frequency_response(loop: Loop, theta: np.ndarray) -> np.ndarray:
    """L(e^{j theta}) = -C (e^{j theta} I - A)^{-1} B for theta (rad per sample), complex (len(theta),);
    inf at an open-loop pole on the unit circle (the undamped pendulum's, the integrator's)."""
    theta = np.atleast_1d(np.asarray(theta, np.float64))
    n = loop.A.shape[0]
    m = np.exp(1j * theta)[:, None, None] * np.eye(n)[None] - loop.A[None]
    rhs = np.broadcast_to(loop.B.astype(complex), (theta.size, n))[..., None]
    try:
        return -(np.linalg.solve(m, rhs)[..., 0] @ loop.C)
    except np.linalg.LinAlgError:  # a point exactly on a pole: evaluate one by one
        out = np.full(theta.size, complex(math.inf, math.inf))
        for i in range(theta.size):
            try:
                out[i] = -(np.linalg.solve(m[i], rhs[i])[:, 0] @ loop.C)
            except np.linalg.LinAlgError:
                pass
        return out


def spectral_radius(loop: Loop, k: float = 1.0) -> float:
    """max |eig(A + k B C)|: the closed loop u = k V_c is stable when < 1."""
    return float(np.max(np.abs(np.linalg.eigvals(loop.A + k * np.outer(loop.B, loop.C)))))


def _roots(loop: Loop, fn, grid: np.ndarray) -> list[float]:
    """The theta of every sign change of fn(L(e^{j theta})) on `grid`, refined by bisection (all
    brackets at once, 60 halvings: far below float64's resolution of the grid step)."""
    vals = fn(frequency_response(loop, grid))
    i = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    if not i.size:
        return []
    lo, hi, f_lo = grid[i], grid[i + 1], vals[i]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f_mid = fn(frequency_response(loop, mid))
        same = np.sign(f_mid) == np.sign(f_lo)
        lo, f_lo, hi = np.where(same, mid, lo), np.where(same, f_mid, f_lo), np.where(same, hi, mid)
    return [float(t) for t in 0.5 * (lo + hi)]


def _stable_interval(loop: Loop, gains: list[float]) -> tuple[float, float]:
    """The interval of positive gains between consecutive critical gains that contains 1 when the
    loop is stable there, else the stable one nearest to 1 in log distance ((NaN, NaN): none)."""
    edges = [0.0] + sorted(g for g in set(gains) if g > 0) + [math.inf]
    best, dist = (math.nan, math.nan), math.inf
    for lo, hi in zip(edges[:-1], edges[1:]):
        probe = 1.0 if lo < 1.0 < hi else (hi / 2 if lo == 0 else 2 * lo if hi == math.inf else math.sqrt(lo * hi))
        if spectral_radius(loop, probe) < 1.0:
            d = 0.0 if lo < 1.0 < hi else min(abs(math.log(lo)) if lo > 0 else math.inf,
                                              abs(math.log(hi)) if hi < math.inf else math.inf)
            if d < dist:
                best, dist = (lo, hi), d
    return best


def margins(loop: Loop) -> Margins:
    """Gain, phase and delay margins of `loop` (module docstring)."""
    grid = np.geomspace(THETA_MIN, math.pi, GRID)

    def im(L):  # Im L scaled, NaN at a pole (inf / inf): a sign change there is no crossing
        with np.errstate(invalid="ignore"):
            return L.imag / np.maximum(1.0, np.abs(L))

    real_axis = [t for t in _roots(loop, im, grid) if abs(im(frequency_response(loop, t))[0]) <= 1e-7]
    ends = frequency_response(loop, np.array([0.0, math.pi]))  # L is real at z = 1 and z = -1
    crossings = [(t, frequency_response(loop, t)[0].real) for t in real_axis] + [(math.pi, ends[1].real)]
    if abs(ends[0]) < 1e8:  # z = 1 unless a pole sits there (an integrator)
        crossings.append((0.0, ends[0].real))
    critical = [(-1.0 / r, t) for t, r in crossings if r < 0]
    k_low, k_up = _stable_interval(loop, [k for k, _ in critical])
    rho = spectral_radius(loop)
    stable = rho < 1.0
    at_up = [t for k, t in critical if k == k_up]
    phase_crossover = at_up[0] / loop.dt if at_up else math.nan

    gain_cross = _roots(loop, lambda L: np.abs(L) - 1.0, grid)
    pm, lag = [], []
    for t in gain_cross:
        ph = math.degrees(np.angle(frequency_response(loop, t)[0])) + 180.0
        wrapped = (ph + 180.0) % 360.0 - 180.0  # in [-180, 180)
        pm.append(180.0 if wrapped == -180.0 else wrapped)
        lag.append(math.radians(ph % 360.0) / t)
    if gain_cross:
        i = int(np.argmin(np.abs(pm)))
        phase_margin, gain_crossover = pm[i], gain_cross[i] / loop.dt
        samples = float(min(lag)) if stable else 0.0
    else:
        phase_margin, gain_crossover, samples = math.inf, math.nan, (math.inf if stable else 0.0)

    def db(k):
        return 20.0 * math.log10(k) if k > 0 else (-math.inf if k == 0 else math.nan)

    return Margins(stable=stable, spectral_radius=rho, k_low=k_low, k_up=k_up,
                   gain_margin_db=db(k_up) if not math.isnan(k_up) else math.nan,
                   gain_margin_low_db=db(k_low) if not math.isnan(k_low) else math.nan,
                   phase_crossover=phase_crossover, phase_margin_deg=phase_margin, gain_crossover=gain_crossover,
                   delay_margin_s=samples * loop.dt, delay_margin_samples=samples)
