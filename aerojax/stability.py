"""Evidence for the Lyapunov argument (16)-(18) along one evaluated run (pure jnp functions).

The controller's model (3) is alpha'' = f_hat(alpha) + b_hat V + d: whatever the true plant does
beyond the model is the lumped disturbance

    d(t) = (f - f_hat)(alpha(t)) + (b - b_hat) V(t) + d_ext(t)       (rad/s^2)

with f, b of the true plant (params.plant) and f_hat, b_hat of the controller's model
(params.controller.nominal; a `tune` of evaluate.simulate that changes the model is applied
first), V the voltage applied to the plant (held between control instants; after the clip when
there is a voltage limit) and d_ext the injected disturbance. With d_tilde = d - d_hat and
eta = e_dot + lam e (true state, lam the law's gain), the law (4) gives eta' + lam eta = d_tilde
(5), V = eta^2/2 (16) has V' = eta (d_tilde - lam eta) (17), and |d_tilde| < epsilon gives
V' <= -(lam |eta| - epsilon) |eta| (18): |eta| is ultimately bounded by epsilon / lam.

Everything is evaluated on the fine 100 Hz grid with the voltage and d_hat of the control period
that starts at each sample (right-continuous; the last sample, t = duration, keeps the last
period's). Per run, over the steady window t >= steady_after (s):

- `epsilon` (rad/s^2): sup |d_tilde|, taken over both one-sided values at every control instant
  (the held V and d_hat of the period ending there and of the one starting there), so it bounds
  d_tilde on the whole window, not only at the samples;
- `eta_max_steady` (rad/s): sup |eta| over the fine samples;
- `eta_bound_ratio` (dimensionless): eta_max_steady lam / epsilon; <= 1 means |eta| stayed inside
  epsilon / lam, as (18) predicts. 0 when eta_max_steady = 0; NaN when epsilon = 0 < eta_max_steady
  (the bound epsilon / lam = 0 is violated by any eta, the ratio is unbounded: e.g. an exact model
  without disturbance, where eta is driven only by what (5) leaves out, below; inside_bound then
  reads 0). NaN rather than inf keeps metrics.summarise's statistics well defined;
- `inside_bound` (fraction of the steady fine samples with |eta| lam <= epsilon, i.e. inside
  epsilon / lam);
- `corr_d_hat_d` (dimensionless): Pearson correlation of d_hat (held) with d over the steady fine
  samples; NaN when either is constant there (e.g. FL alone, d_hat = 0; or an exact model with a
  constant d_ext), where a correlation is undefined;
- `d_tilde_rms_steady` (rad/s^2): RMS of d_tilde over the steady fine samples.

(5) holds exactly in continuous time with the law applied continuously. What the simulation adds
to it, and so what can make eta_bound_ratio exceed 1: the zero-order hold (the law is evaluated
at t_k and held, so on [t_k, t_k+1) eta' + lam eta = d_tilde + r(t) with the hold residual
r = [f_hat(alpha(t)) - f_hat(alpha_k)] - [alpha_d''(t) - alpha_d''(t_k)] + lam [e_dot(t) - e_dot_k]
+ lam [eta(t) - eta_k], zero at t_k), sensor noise (the law sees measured states, eta here is the
true one) and a voltage limit (a clipped V is not the law's, so (5) does not hold while saturated).
The hold's share is first order in the control period: with an exact model and no disturbance
(d_tilde = 0) it alone leaves |eta| up to 0.026 rad/s at the paper's 10 Hz (0.0028 at 100 Hz). So
the ratio tests (18) where d_tilde dominates (FL alone on the paper's plant: 0.989, all runs) and
exceeds 1 where epsilon / lam is not large against that (a good compensator: fl_eso about 1.5) or
where the bound is tight (a constant d_tilde: 1.16 at 10 Hz, 1.017 at 100 Hz).

The hold residual is computed along each run (`hold_residual`): r = q(t) - q(t_k) with
q = f_hat(alpha) - alpha_d'' + lam e_dot + lam eta of the true state, on the same fine grid and with
both one-sided values at the control instants (the end of each period is r just before the next
t_k, where it is largest). With it (18) reads sup |eta| <= (epsilon + sup |r|) / lam (with the hold:
|d_tilde + r| <= epsilon + sup |r| on the window), and two more metrics, appended to NAMES:

- `hold_residual_sup` (rad/s^2): sup |r| over the steady window (one-sided values included);
- `eta_bound_ratio_hold` (dimensionless): eta_max_steady lam / (epsilon + hold_residual_sup);
  <= 1 is what (18) with the hold predicts (0 when eta_max_steady = 0; NaN when the denominator is
  0 < eta_max_steady). What r leaves out is the sensor's error (with a sensor model the law's
  alpha_k, e_dot_k, eta_k are the measured ones) and the clip of a voltage limit: under either the
  ratio may exceed 1 for a reason r does not show.

Measured on the paper's set-up (Table 1, 10 Hz, t >= 10 s; tests/test_hold_residual.py): sup |r|
0.25 rad/s^2 for FL, 0.22 for FL + PI and FL + ESO, 0.17 for FL with the exact model (0.086 at
20 Hz, 0.043 at 40 Hz: first order); eta_bound_ratio_hold 0.74 (FL), 0.26 (FL + PI, whose
eta_bound_ratio is 1.22), 0.60 (FL + ESO, 1.51), 0.46 (exact model, where eta_bound_ratio is NaN).

The a-priori bound (`a_priori_bound`) is (18) with epsilon known before any run: over the operating
range |alpha| <= alpha_max, |V| <= v_bound, |d_ext| <= d_ext_max the lumped disturbance is bounded by
D_bar = |omega0^2 - omega0_hat^2| sin(alpha_max) + |b - b_hat| v_bound + d_ext_max (baselines'
sliding-mode rule), and a compensator with |d_hat| <= d_hat_bound (the learned one: the actor's
mean_bound, 10 rad/s^2; FL alone: 0) has |d_tilde| <= epsilon_a = D_bar + d_hat_bound, so ultimately
|eta| <= epsilon_a / lam and |e| <= epsilon_a / lam^2 (the hold residual comes on top). It is
vacuous where epsilon_a / lam is at least the |eta| of not tracking at all (the pitch held at 0:
sup |alpha_d_dot + lam alpha_d| = A sqrt(omega^2 + lam^2) for alpha_d = A sin(omega t)), and it
cannot show that a compensator helps whenever d_hat_bound > 0: epsilon_a then exceeds FL's own D_bar.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from aerojax import controller as ctl
from aerojax import metrics, plant
from aerojax import reference as ref_mod

NAMES = ("epsilon", "eta_max_steady", "eta_bound_ratio", "inside_bound", "corr_d_hat_d", "d_tilde_rms_steady",
         "hold_residual_sup", "eta_bound_ratio_hold")
"""The per-run stability metrics of `evidence`, in their order."""
TRACES = ("d_lumped", "d_tilde")
"""The per-run traces of `evidence` on the fine grid (rad/s^2): d and d_tilde = d - d_hat."""


def lumped_disturbance(true: plant.PlantParams, nominal: plant.PlantParams, alpha: jnp.ndarray,
                       voltage: jnp.ndarray, d_ext: jnp.ndarray) -> jnp.ndarray:
    """d = (f - f_hat)(alpha) + (b - b_hat) V + d_ext (rad/s^2) for the true plant `true` and the
    controller's model `nominal`, pitch alpha (rad), applied voltage V (V), d_ext (rad/s^2).
    f - f_hat = -(omega0_sq - omega0_sq_hat) sin(alpha) (plant.Model) is formed from the parameter
    difference, so that it is exactly 0 for an exact model (no cancellation of two roundings)."""
    m, m_hat = plant.model(true), plant.model(nominal)
    gap = plant.Model(omega0_sq=m.omega0_sq - m_hat.omega0_sq, b=m.b - m_hat.b)
    return plant.drift(gap, alpha) + plant.input_gain(gap) * voltage + d_ext


def held(values: jnp.ndarray, substeps: int) -> jnp.ndarray:
    """Control-instant values (T,) on the fine grid (T substeps + 1,): each held over its control
    period, the last sample keeping the last period's."""
    return jnp.concatenate([jnp.repeat(values, substeps), values[-1:]])


def pearson(x: jnp.ndarray, y: jnp.ndarray, mask: jnp.ndarray) -> jnp.ndarray:
    """Pearson correlation of x and y over the samples where `mask`; NaN when x or y is constant
    there (or no sample is)."""
    n = jnp.maximum(jnp.sum(mask), 1)
    dx = jnp.where(mask, x - jnp.sum(jnp.where(mask, x, 0.0)) / n, 0.0)
    dy = jnp.where(mask, y - jnp.sum(jnp.where(mask, y, 0.0)) / n, 0.0)

    def constant(z):
        return jnp.max(jnp.where(mask, z, -jnp.inf)) <= jnp.min(jnp.where(mask, z, jnp.inf))

    den = jnp.sqrt(jnp.sum(dx * dx) * jnp.sum(dy * dy))
    ok = ~constant(x) & ~constant(y) & (den > 0)
    return jnp.where(ok, jnp.sum(dx * dy) / jnp.where(ok, den, 1.0), jnp.nan)


def _ratio(eta_max: jnp.ndarray, lam, bound: jnp.ndarray) -> jnp.ndarray:
    """eta_max lam / bound: 0 when eta_max = 0, NaN when bound = 0 < eta_max (unbounded)."""
    return jnp.where(eta_max == 0, 0.0, jnp.where(bound > 0, eta_max * lam / jnp.where(bound > 0, bound, 1.0), jnp.nan))


def hold_residual(nominal: plant.PlantParams, lam, alpha: jnp.ndarray, alpha_dot: jnp.ndarray,
                  alpha_d: jnp.ndarray, alpha_d_dot: jnp.ndarray, alpha_d_ddot: jnp.ndarray,
                  substeps: int) -> jnp.ndarray:
    """The zero-order hold's residual r (rad/s^2, module docstring) of every control period with
    both its end samples, (T, substeps + 1): r = q(t) - q(t_k), q = f_hat(alpha) - alpha_d'' +
    lam e_dot + lam eta, from the fine-grid (M = T substeps + 1,) true pitch alpha (rad), rate
    (rad/s) and the reference alpha_d, alpha_d_dot, alpha_d_ddot (rad, rad/s, rad/s^2); the
    controller's model `nominal` and gain lam (1/s). Column 0 is 0 (t_k), the last is r at t_{k+1}
    from the left."""
    steps = (alpha.shape[0] - 1) // substeps
    e, e_dot = alpha - alpha_d, alpha_dot - alpha_d_dot
    q = plant.drift(nominal, alpha) - alpha_d_ddot + lam * e_dot + lam * ctl.combined_error(lam, e, e_dot)
    idx = jnp.arange(steps)[:, None] * substeps + jnp.arange(substeps + 1)[None, :]
    return q[idx] - q[idx[:, :1]]


def evidence(params, time: jnp.ndarray, alpha: jnp.ndarray, alpha_dot: jnp.ndarray, alpha_d: jnp.ndarray,
             alpha_d_dot: jnp.ndarray, voltage: jnp.ndarray, d_hat: jnp.ndarray, d_ext: jnp.ndarray,
             steady_after: float = metrics.STEADY_AFTER, *, alpha_d_ddot: jnp.ndarray) -> dict[str, jnp.ndarray]:
    """The metrics of NAMES and the traces of TRACES (module docstring) of one run of the
    environment `params` (env.EnvParams, as the run's controller had it: true plant, model, lam):
    the fine grid `time` (s, (M,), M = T substeps + 1) with alpha (rad), alpha_dot (rad/s), the
    reference alpha_d, alpha_d_dot, alpha_d_ddot (rad/s^2) and d_ext on it, and the applied voltage
    (V) and d_hat (rad/s^2) at the T control instants."""
    steps = voltage.shape[0]
    substeps = (time.shape[0] - 1) // steps
    true, nominal, lam = params.plant, params.controller.nominal, params.controller.lam
    # every control period with both its end samples: (T, substeps + 1)
    idx = jnp.arange(steps)[:, None] * substeps + jnp.arange(substeps + 1)[None, :]
    d_periods = lumped_disturbance(true, nominal, alpha[idx], voltage[:, None], d_ext[idx])
    dt_periods = d_periods - d_hat[:, None]
    d = jnp.concatenate([d_periods[:, :substeps].reshape(-1), d_periods[-1, -1:]])
    d_tilde = d - held(d_hat, substeps)

    eta = ctl.combined_error(lam, alpha - alpha_d, alpha_dot - alpha_d_dot)
    steady = time >= steady_after
    steady_periods = time[idx] >= steady_after
    n = jnp.maximum(jnp.sum(steady), 1)
    epsilon = jnp.max(jnp.where(steady_periods, jnp.abs(dt_periods), 0.0))
    r = hold_residual(nominal, lam, alpha, alpha_dot, alpha_d, alpha_d_dot, alpha_d_ddot, substeps)
    r_sup = jnp.max(jnp.where(steady_periods, jnp.abs(r), 0.0))
    abs_eta = jnp.abs(eta)
    eta_max = jnp.max(jnp.where(steady, abs_eta, 0.0))
    return {"epsilon": epsilon, "eta_max_steady": eta_max, "eta_bound_ratio": _ratio(eta_max, lam, epsilon),
            "inside_bound": jnp.sum(steady & (abs_eta * lam <= epsilon)) / n,
            "corr_d_hat_d": pearson(held(d_hat, substeps), d, steady),
            "d_tilde_rms_steady": jnp.sqrt(jnp.sum(jnp.where(steady, d_tilde * d_tilde, 0.0)) / n),
            "hold_residual_sup": r_sup, "eta_bound_ratio_hold": _ratio(eta_max, lam, epsilon + r_sup),
            "d_lumped": d, "d_tilde": d_tilde}


@dataclasses.dataclass(frozen=True)
class APriori:
    """The a-priori bound of (18) (module docstring): d_bar (rad/s^2, the lumped disturbance's bound
    over the operating range), epsilon_a = d_bar + d_hat_bound (rad/s^2), eta_bound = epsilon_a / lam
    (rad/s), e_bound = eta_bound / lam (rad), eta_idle (rad/s, sup |eta| with the pitch held at 0),
    `vacuous` (eta_bound >= eta_idle: no better than not tracking) and `weaker_than_fl` (epsilon_a >
    d_bar: the bound is FL's own, loosened by the compensator's range)."""

    d_bar: float
    epsilon_a: float
    eta_bound: float
    e_bound: float
    eta_idle: float
    vacuous: bool
    weaker_than_fl: bool


def a_priori_bound(true: plant.PlantParams, nominal: plant.PlantParams, lam: float, v_bound: float,
                   d_hat_bound: float = 0.0, d_ext_max: float = 0.0, alpha_max: float = math.pi / 3,
                   reference: ref_mod.Reference = ref_mod.Reference()) -> APriori:
    """The a-priori bound for the simulated plant `true` and the controller's model `nominal`, gain
    lam (1/s), over |alpha| <= alpha_max (rad; default pi/3, the largest initial pitch), |V| <=
    v_bound (V; baselines.V_BOUND, or the voltage limit), |d_ext| <= d_ext_max (rad/s^2; 0: none
    injected) and a compensator with |d_hat| <= d_hat_bound (rad/s^2; FL alone 0, the learned one
    its mean_bound), for the reference alpha_d = A sin(omega t). Computed before any run."""
    m, mh = plant.model(true), plant.model(nominal)
    d_bar = (abs(float(m.omega0_sq) - float(mh.omega0_sq)) * math.sin(alpha_max)
             + abs(float(m.b) - float(mh.b)) * v_bound + d_ext_max)
    eps = d_bar + d_hat_bound
    eta_bound = eps / lam
    eta_idle = float(reference.amplitude) * math.hypot(float(reference.omega), lam)
    return APriori(d_bar=d_bar, epsilon_a=eps, eta_bound=eta_bound, e_bound=eta_bound / lam, eta_idle=eta_idle,
                   vacuous=eta_bound >= eta_idle, weaker_than_fl=eps > d_bar)
