"""The fit of the pitch model to a log: simulation error, multiple shooting, Levenberg-Marquardt.

The fitted model is Eq. (1) divided by I_p, with two terms the simulator does not have:

    alpha'' = -omega0_sq sin(alpha) - c alpha_dot + b (V - V_0)

omega0_sq = M_b g D_m / I_p (1/s^2) and b = 2 K_v D_t / I_p (rad/s^2 per V) are what the pitch
alone identifies (aerojax.plant.Model). c (1/s) is viscous friction: the AERO's pitch is usually
modelled with a damping term (Quanser's courseware: a pitch damping D_p), and a real device's
damping left out of the model would be absorbed into b and omega0_sq. V_0 (V) is the voltage at
which the rotors give no net torque (an asymmetry of the two rotors, an offset of the
amplifier): left out, it would be absorbed into omega0_sq through sin(alpha). Both are estimated with their standard
deviations and recorded in the plant file under "identified" as not simulated. On the simulator
they come out at 0 within their uncertainty, at a small cost in precision (measured: the std of
omega0_sq unchanged, that of b 1.4 times larger). On a plant with c = 0.3 1/s and V_0 = 0.5 V
the full model recovers all four terms, while Eq. (1) alone misses b by 8 %
(tests/test_identify.py). FitConfig(friction=False, offset=False) fits Eq. (1) alone.

The log's voltages are held over each period (zero-order hold). The record is cut into segments
of `segment` s (multiple shooting: each segment's initial state (alpha, alpha_dot) is a free
parameter, started from the data, so a long record never has to be simulated in one piece); each
segment is simulated by RK4 (`aerojax.plant.rk4_step`, `substeps` steps per logged interval of at
most `max_substep` s) in JAX, and the residuals are the measured minus the simulated pitch and,
where the rate is measured, rate, each divided by its noise level. Levenberg-Marquardt on those
residuals (the Jacobian by jax.jacfwd per segment; the normal equations in float64 NumPy, the
initial states eliminated segment by segment, so the cost grows linearly with the record) runs
twice: first with the noise levels of FitConfig, then with each channel's level re-estimated
from the first fit's residuals. The covariance of the estimates is the Gauss-Newton one,
s^2 (J^T J)^-1, scaled by the residual variance s^2 = sum r^2 / (M - P) (M residuals, P free
parameters: the model terms and every segment's initial state); it assumes white measurement
noise and a correct model: Fit.lag1, the residuals' lag-one autocorrelation, says when they are
not (about 0 when white).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import plant
from aerojax.identify import logs

TERMS = ("omega0_sq", "b", "c", "V_0")
"""The fitted model's terms, in the order of Fit.value."""
UNITS = {"omega0_sq": "1/s^2", "b": "rad/s^2/V", "c": "1/s", "V_0": "V"}


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """segment: multiple-shooting segment length (s); friction, offset: fit c and V_0 (else held
    at 0); use_rate: fit the alpha_dot column where the log has one (off: a rate that is a filtered
    estimate, not a measurement); max_substep: the longest RK4 step (s); iterations: the most
    Levenberg-Marquardt iterations per stage; tol: the relative decrease of the cost that ends a
    stage; sigma_alpha (rad), sigma_rate (rad/s): the first stage's noise levels."""

    segment: float = 5.0
    friction: bool = True
    offset: bool = True
    use_rate: bool = True
    max_substep: float = 0.01
    iterations: int = 40
    tol: float = 1e-10
    sigma_alpha: float = 1e-3
    sigma_rate: float = 0.02

    @property
    def free(self) -> tuple[bool, ...]:
        """Which of TERMS are fitted."""
        return (True, True, self.friction, self.offset)


@dataclasses.dataclass(frozen=True)
class Fit:
    """The estimates `value` (4,) of TERMS (0 where not fitted), their covariance `cov` (4, 4),
    `free`, the segments' initial states `x0` (S, 2), the simulated states at the log's samples
    `simulated` (N, 2), each channel's noise level (`sigma_alpha` rad, `sigma_rate` rad/s, None
    without a rate) and RMS residual, the lag-one autocorrelation of the pitch residual within
    the segments `lag1` (near 0 for white noise; large: model error the std does not cover),
    `segments` and samples per segment, RK4 `substeps` per interval, the iterations of both
    stages, whether the last stage `converged`."""

    value: np.ndarray
    cov: np.ndarray
    free: tuple
    x0: np.ndarray
    simulated: np.ndarray
    sigma_alpha: float
    sigma_rate: float | None
    rms_alpha: float
    rms_rate: float | None
    lag1: float
    segments: int
    segment_samples: int
    substeps: int
    iterations: int
    converged: bool

    @property
    def std(self) -> np.ndarray:
        """The 1-sigma uncertainty of each term (4,), 0 where not fitted."""
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def term(self, name: str) -> tuple[float, float]:
        """(estimate, standard deviation) of one of TERMS."""
        i = TERMS.index(name)
        return float(self.value[i]), float(self.std[i])

    @property
    def correlation(self) -> np.ndarray:
        """The correlation matrix of the fitted terms (4, 4; identity rows for fixed ones)."""
        s = np.where(self.std > 0, self.std, 1.0)
        return self.cov / np.outer(s, s) + np.diag(self.std == 0).astype(float)


@dataclasses.dataclass(frozen=True)
class Segments:
    """The log cut into S segments of L samples (the last one padded): alpha, rate, voltage,
    hold h (s, 0 after the last sample) and `index` into the log (-1: padding), each (S, L)."""

    alpha: np.ndarray
    rate: np.ndarray
    voltage: np.ndarray
    h: np.ndarray
    index: np.ndarray
    has_rate: bool


def rate_of(log: logs.Log) -> np.ndarray:
    """The measured rate, or the central difference of the pitch where there is none (rad/s)."""
    return log.alpha_dot if log.alpha_dot is not None else np.gradient(log.alpha, log.t)


def segments(log: logs.Log, segment: float, use_rate: bool = True) -> Segments:
    """Cut `log` into about duration / segment equal segments (at least one)."""
    n = log.samples
    per = segment / float(np.median(np.diff(log.t)))
    count = max(1, int(round(n / per)))
    length = math.ceil(n / count)
    count = math.ceil(n / length)
    index = np.arange(count * length).reshape(count, length)
    index = np.where(index < n, index, -1)
    h = np.append(np.diff(log.t), 0.0)
    rate = rate_of(log)

    def take(x):
        return np.where(index >= 0, np.append(x, 0.0)[index], 0.0)

    h_seg = take(h)
    h_seg[:, -1] = 0.0  # the last sample of a segment starts no interval of it
    return Segments(alpha=take(log.alpha), rate=take(rate), voltage=take(log.voltage), h=h_seg, index=index,
                    has_rate=use_rate and log.alpha_dot is not None)


def equation_error_start(log: logs.Log, free: tuple) -> np.ndarray:
    """A first estimate of TERMS by least squares on finite differences: the rate's change over
    each interval against the model's right-hand side at its midpoint (biased by noise; only a
    start for the simulation-error fit)."""
    r = rate_of(log)
    h = np.diff(log.t)
    acc = np.diff(r) / h
    mid_alpha, mid_rate = 0.5 * (log.alpha[1:] + log.alpha[:-1]), 0.5 * (r[1:] + r[:-1])
    cols = np.stack([-np.sin(mid_alpha), log.voltage[:-1], -mid_rate, np.ones_like(h)], 1)
    use = np.array(free, bool)
    coef = np.zeros(4)
    coef[use] = np.linalg.lstsq(cols[:, use], acc, rcond=None)[0]
    b = coef[1] if abs(coef[1]) > 1e-9 else 1e-3
    return np.array([coef[0], b, coef[2], -coef[3] / b if free[3] else 0.0])


def _field(theta, x, v):
    """The fitted model's dx/dt for x = (alpha, alpha_dot) under the voltage v."""
    return x[1], -theta[0] * jnp.sin(x[0]) - theta[2] * x[1] + theta[1] * (v - theta[3])


def _segment_states(theta, x0, voltage, h, substeps: int):
    """The simulated states (L, 2) of one segment from x0 under its held voltages (RK4)."""

    def interval(x, vh):
        v, hold = vh
        step = hold / substeps

        def sub(_, y):
            return plant.rk4_step(lambda _t, z: _field(theta, z, v), 0.0, y, step)

        x = jax.lax.fori_loop(0, substeps, sub, x)
        return x, jnp.stack(x)

    _, xs = jax.lax.scan(interval, (x0[0], x0[1]), (voltage[:-1], h[:-1]))
    return jnp.concatenate([x0[None], xs])


def _segment_residuals(theta, x0, seg, substeps: int):
    """(L, 2) weighted residuals of one segment: w_alpha (alpha - sim) and w_rate (rate - sim)."""
    xs = _segment_states(theta, x0, seg["voltage"], seg["h"], substeps)
    return jnp.stack([seg["w_alpha"] * (seg["alpha"] - xs[:, 0]), seg["w_rate"] * (seg["rate"] - xs[:, 1])], -1)


@functools.partial(jax.jit, static_argnames="substeps")
def states(theta, x0s, voltage, h, substeps: int):
    """The simulated states (S, L, 2) of all segments."""
    return jax.vmap(_segment_states, (None, 0, 0, 0, None))(theta, x0s, voltage, h, substeps)


@functools.partial(jax.jit, static_argnames="substeps")
def residuals(theta, x0s, seg, substeps: int):
    """The weighted residuals (S, L, 2) of all segments."""
    return jax.vmap(_segment_residuals, (None, 0, 0, None))(theta, x0s, seg, substeps)


@functools.partial(jax.jit, static_argnames="substeps")
def linearise(theta, x0s, seg, substeps: int):
    """(residuals (S, L, 2), d/d theta (S, L, 2, 4), d/d x0 (S, L, 2, 2)): forward mode per segment."""
    f = functools.partial(_segment_residuals, substeps=substeps)
    jt, jx = jax.vmap(jax.jacfwd(f, argnums=(0, 1)), (None, 0, 0))(theta, x0s, seg)
    return jax.vmap(f, (None, 0, 0))(theta, x0s, seg), jt, jx


def _device(seg: Segments, sigma_alpha: float, sigma_rate: float) -> dict:
    dtype = jnp.result_type(float)
    valid = (seg.index >= 0).astype(np.float64)
    w_rate = valid / sigma_rate if seg.has_rate else np.zeros_like(valid)
    arrays = {"alpha": seg.alpha, "rate": seg.rate, "voltage": seg.voltage, "h": seg.h,
              "w_alpha": valid / sigma_alpha, "w_rate": w_rate}
    return {k: jnp.asarray(v, dtype) for k, v in arrays.items()}


def _normal(r, jt, jx, use) -> tuple:
    """The blocks of J^T J and J^T r from the per-segment Jacobians, in float64: (A_tt (F, F),
    A_tx (S, F, 2), A_xx (S, 2, 2), g_t (F,), g_x (S, 2)) for the F free terms and each segment's
    initial state (J is block-diagonal in the states). einsum, not BLAS: a multi-threaded BLAS
    on busy cores took 80 ms for J^T J of a 60 s log, einsum 1 ms."""
    s = r.shape[0]
    r = np.asarray(r, np.float64).reshape(s, -1)
    jt = np.asarray(jt, np.float64).reshape(s, r.shape[1], 4)[:, :, use]
    jx = np.asarray(jx, np.float64).reshape(s, r.shape[1], 2)
    return (np.einsum("smi,smj->ij", jt, jt), np.einsum("smi,smj->sij", jt, jx), np.einsum("smi,smj->sij", jx, jx),
            np.einsum("smi,sm->i", jt, r), np.einsum("smi,sm->si", jx, r))


def _reduced(a_tt, a_tx, inv_xx):
    """The Schur complement A_tt - sum_s A_tx,s A_xx,s^-1 A_xt,s (F, F): the normal matrix of the
    terms with the initial states eliminated (its inverse is the terms' block of (J^T J)^-1)."""
    return a_tt - np.einsum("sik,skl,sjl->ij", a_tx, inv_xx, a_tx)


def _step(blocks, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """The Levenberg-Marquardt step (A + mu diag(A)) dz = -g, solved by eliminating the
    initial states (2 x 2 blocks): (d theta (F,), d x0 (S, 2))."""
    a_tt, a_tx, a_xx, g_t, g_x = blocks
    floor = 1e-12 * max(float(np.max(np.diag(a_tt))), float(np.max(a_xx[:, [0, 1], [0, 1]])), 1e-300)
    d_tt = a_tt + mu * np.diag(np.maximum(np.diag(a_tt), floor))
    d_xx = a_xx + mu * np.maximum(a_xx[:, [0, 1], [0, 1]], floor)[:, :, None] * np.eye(2)
    inv_xx = np.linalg.inv(d_xx)
    rhs = -(g_t - np.einsum("sik,skl,sl->i", a_tx, inv_xx, g_x))
    d_theta = np.linalg.solve(_reduced(d_tt, a_tx, inv_xx), rhs)
    d_x0 = -np.einsum("skl,sl->sk", inv_xx, g_x + np.einsum("sil,i->sl", a_tx, d_theta))
    return d_theta, d_x0


def _levenberg_marquardt(theta, x0s, data, free, substeps, iterations, tol):
    """Minimise sum r^2 over the free terms and the initial states; returns (theta, x0s, the
    terms' covariance without the residual variance ((J^T J)^-1, F x F), residuals there,
    iterations, converged)."""
    use = np.array(free, bool)
    dtype = data["alpha"].dtype

    def cost_of(th, x0):
        r = np.asarray(residuals(jnp.asarray(th, dtype), jnp.asarray(x0, dtype), data, substeps), np.float64)
        return float(np.sum(r ** 2)) if np.all(np.isfinite(r)) else math.inf

    theta, x0s = np.array(theta, np.float64), np.array(x0s, np.float64)
    mu, converged, it = 1e-3, False, 0
    cost = cost_of(theta, x0s)
    for it in range(1, iterations + 1):
        blocks = _normal(*linearise(jnp.asarray(theta, dtype), jnp.asarray(x0s, dtype), data, substeps), use)
        while True:
            d_theta, d_x0 = _step(blocks, mu)
            trial = theta.copy()
            trial[use] += d_theta
            new = cost_of(trial, x0s + d_x0)
            if new < cost:
                theta, x0s = trial, x0s + d_x0
                break
            mu *= 4.0
            if mu > 1e12:
                new = cost
                break
        decrease, cost = cost - new, new
        mu = max(mu / 3.0, 1e-12)
        if decrease <= tol * max(cost, 1e-300):
            converged = True
            break
    r, jt, jx = linearise(jnp.asarray(theta, dtype), jnp.asarray(x0s, dtype), data, substeps)
    a_tt, a_tx, a_xx, _, _ = _normal(r, jt, jx, use)
    cov = np.linalg.pinv(_reduced(a_tt, a_tx, np.linalg.pinv(a_xx)))
    return theta, x0s, cov, np.asarray(r, np.float64), it, converged


def _noise_levels(r, valid, used, has_rate, dof) -> tuple[float, float]:
    """Each channel's noise level from the weighted residuals r (S, L, 2) of weights 1 / used:
    the RMS raw residual, scaled by M / (M - P) (the free parameters' share)."""
    m = int(valid.sum()) * (2 if has_rate else 1)
    out = []
    for i in range(2 if has_rate else 1):
        raw = r[..., i][valid] * used[i]
        out.append(max(float(np.sqrt(np.mean(raw ** 2) * m / dof)), 1e-12))
    return out[0], (out[1] if has_rate else used[1])


def fit(log: logs.Log, config: FitConfig = FitConfig()) -> Fit:
    """The simulation-error fit of the model (module docstring) to a checked log (logs.check)."""
    seg = segments(log, config.segment, config.use_rate)
    substeps = max(1, math.ceil(float(np.max(np.diff(log.t))) / config.max_substep - 1e-9))
    free = config.free
    theta = equation_error_start(log, free)
    x0s = np.stack([seg.alpha[:, 0], seg.rate[:, 0]], 1)
    valid = seg.index >= 0
    sigma, total = (config.sigma_alpha, config.sigma_rate), 0
    for _ in range(2):  # the configured noise levels, then each channel's from the first fit
        used = sigma
        theta, x0s, inv, r, its, converged = _levenberg_marquardt(theta, x0s, _device(seg, *used), free, substeps,
                                                                  config.iterations, config.tol)
        total += its
        m = int(valid.sum()) * (2 if seg.has_rate else 1)
        dof = max(m - int(sum(free)) - x0s.size, 1)
        sigma = _noise_levels(r, valid, used, seg.has_rate, dof)
    use = np.flatnonzero(np.array(free, bool))
    cov = np.zeros((4, 4))
    cov[np.ix_(use, use)] = float(np.sum(r ** 2)) / dof * inv
    dtype = jnp.result_type(float)
    xs = np.asarray(states(jnp.asarray(theta, dtype), jnp.asarray(x0s, dtype), jnp.asarray(seg.voltage, dtype),
                           jnp.asarray(seg.h, dtype), substeps), np.float64)
    sim = np.zeros((log.samples, 2))
    sim[seg.index[valid]] = xs[valid]
    rms = np.sqrt(np.mean((log.alpha - sim[:, 0]) ** 2))
    e = np.where(valid, seg.alpha - xs[..., 0], 0.0)
    pair = valid[:, 1:] & valid[:, :-1]
    lag1 = float(np.sum((e[:, 1:] * e[:, :-1])[pair]) / max(np.sum(e[valid] ** 2), 1e-300))
    rms_rate = float(np.sqrt(np.mean((log.alpha_dot - sim[:, 1]) ** 2))) if seg.has_rate else None
    return Fit(value=np.asarray(theta, np.float64), cov=cov, free=free, x0=np.asarray(x0s), simulated=sim,
               sigma_alpha=sigma[0], sigma_rate=sigma[1] if seg.has_rate else None, rms_alpha=float(rms),
               rms_rate=rms_rate, lag1=lag1, segments=int(seg.index.shape[0]), segment_samples=int(seg.index.shape[1]),
               substeps=substeps, iterations=total, converged=converged)
