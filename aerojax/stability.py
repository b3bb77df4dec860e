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
"""

from __future__ import annotations

import jax.numpy as jnp

from aerojax import controller as ctl
from aerojax import metrics, plant

NAMES = ("epsilon", "eta_max_steady", "eta_bound_ratio", "inside_bound", "corr_d_hat_d", "d_tilde_rms_steady")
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


def evidence(params, time: jnp.ndarray, alpha: jnp.ndarray, alpha_dot: jnp.ndarray, alpha_d: jnp.ndarray,
             alpha_d_dot: jnp.ndarray, voltage: jnp.ndarray, d_hat: jnp.ndarray, d_ext: jnp.ndarray,
             steady_after: float = metrics.STEADY_AFTER) -> dict[str, jnp.ndarray]:
    """The metrics of NAMES and the traces of TRACES (module docstring) of one run of the
    environment `params` (env.EnvParams, as the run's controller had it: true plant, model, lam):
    the fine grid `time` (s, (M,), M = T substeps + 1) with alpha (rad), alpha_dot (rad/s), the
    reference alpha_d, alpha_d_dot and d_ext on it, and the applied voltage (V) and d_hat (rad/s^2)
    at the T control instants."""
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
    n = jnp.maximum(jnp.sum(steady), 1)
    epsilon = jnp.max(jnp.where(time[idx] >= steady_after, jnp.abs(dt_periods), 0.0))
    abs_eta = jnp.abs(eta)
    eta_max = jnp.max(jnp.where(steady, abs_eta, 0.0))
    ratio = jnp.where(eta_max == 0, 0.0,
                      jnp.where(epsilon > 0, eta_max * lam / jnp.where(epsilon > 0, epsilon, 1.0), jnp.nan))
    return {"epsilon": epsilon, "eta_max_steady": eta_max, "eta_bound_ratio": ratio,
            "inside_bound": jnp.sum(steady & (abs_eta * lam <= epsilon)) / n,
            "corr_d_hat_d": pearson(held(d_hat, substeps), d, steady),
            "d_tilde_rms_steady": jnp.sqrt(jnp.sum(jnp.where(steady, d_tilde * d_tilde, 0.0)) / n),
            "d_lumped": d, "d_tilde": d_tilde}
