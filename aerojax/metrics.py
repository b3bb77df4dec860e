"""Tracking and effort metrics of one evaluated episode (pure numpy-in, jnp-out functions).

All metrics are SI: errors in rad, IAE in rad s, voltages in V. Errors are sampled at the 100 Hz
plant rate, including t = 0; voltages are the 10 Hz held values (each held for one control period,
so a plain mean over them is the time average).

Effort (V): `rms_voltage` and `max_abs_voltage` (the peak; transients' peak_voltage is the same
number) over the whole episode, and the chatter measure `rms_voltage_increment`, the RMS of the
steps V_{k+1} - V_k between consecutive held voltages (V per control period). The increment is
taken over the whole episode because the amplifier and motor see every step, the transient's
included (the slew of a large initial correction is part of a controller's cost); its steady-window
twin `rms_voltage_increment_steady` isolates the steady chatter (SMC, a noisy learned term) from
the initial transient that dominates the whole-episode value.

Intervals (numpy only). Every interval says what varies under it:
- `summarise` (the evaluate command's metrics.json): over the evaluation runs of one fixed
  controller, i.e. over the initial conditions (and the disturbances / plant parameters when
  these are drawn), never over training seeds;
- rundir.settings_table (summary.csv, the sweep's table): over the training seeds of a setting.
They are percentile bootstrap intervals (`bootstrap_ci`): the quantities are bounded (RMSE >= 0,
returns <= 0, cuts <= 1) and often bimodal (a few runs fail), where a Student-t interval
(`mean_ci95`, kept for backwards use) is symmetric by construction and can leave the possible
range, e.g. a negative RMSE bound. A percentile interval of the mean never leaves the range of the
data. Differences between two controllers or settings evaluated on the same runs/seeds are judged
by `paired_diff_ci` (the interval of the mean paired difference), not by comparing two intervals.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy import special

STEADY_AFTER = 10.0
"""Start of the steady window (s) of every steady-state metric: the one definition of its default."""

METRIC_NAMES = ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage",
                "saturation_fraction", "rms_voltage_increment", "rms_voltage_increment_steady")


def steady_rmse(time: jnp.ndarray, error: jnp.ndarray, steady_after: float = STEADY_AFTER) -> jnp.ndarray:
    """RMS of `error` (rad) over the samples with time >= steady_after (s); 0 if there are none."""
    steady = time >= steady_after
    n_steady = jnp.maximum(jnp.sum(steady), 1)
    return jnp.sqrt(jnp.sum(jnp.where(steady, error * error, 0.0)) / n_steady)


def control_instants(time: jnp.ndarray, n_control: int) -> jnp.ndarray:
    """t_k (s, (n_control,)): the samples of the fine grid `time` (s, (M,), from t_0 = 0 to the
    episode's end) at the control instants k (M - 1) / n_control, k = 0..n_control - 1, i.e.
    time[k substeps] when M - 1 = n_control substeps (the evaluation's grid): the same float32
    clock as the fine grid, so the steady window starts at the same sample for both."""
    m = jnp.shape(time)[0]
    return jnp.asarray(time)[(np.arange(n_control) * (m - 1)) // max(n_control, 1)]


def rms_voltage_increment(voltage: jnp.ndarray, mask: jnp.ndarray | None = None) -> jnp.ndarray:
    """sqrt(mean_k (V_{k+1} - V_k)^2) (V per control period) over the T - 1 steps between the T
    held voltages `voltage` (V, (T,)); with `mask` ((T - 1,), bool) over the steps where it is
    True only. 0 when there is no step (T < 2 or an empty mask). The step into V_0 (from the
    amplifier at rest before t = 0) is not counted."""
    dv = jnp.diff(jnp.asarray(voltage))
    mask = jnp.ones(dv.shape, bool) if mask is None else mask
    n = jnp.maximum(jnp.sum(mask), 1)
    return jnp.sqrt(jnp.sum(jnp.where(mask, dv * dv, 0.0)) / n)


def episode_metrics(time: jnp.ndarray, error: jnp.ndarray, voltage: jnp.ndarray,
                    steady_after: float = STEADY_AFTER, v_max: float | None = None) -> dict[str, jnp.ndarray]:
    """Metrics of one episode from the fine time grid `time` (s, shape (M,)), the tracking error on
    it (rad, (M,)) and the held voltages applied to the plant (V, (T,)). `steady_after` (s) starts
    the steady window; `saturation_fraction` is the fraction of control periods whose voltage sits
    at the amplifier's limit +-v_max (0 without a limit); `rms_voltage_increment` is the RMS of
    V_{k+1} - V_k over the whole episode and `rms_voltage_increment_steady` over the steps whose
    both voltages are applied in the steady window, t_k >= steady_after (control_instants; V per
    control period, rms_voltage_increment)."""
    steady = time >= steady_after
    t_control = control_instants(time, jnp.shape(voltage)[0])
    abs_e = jnp.abs(error)
    dt = jnp.diff(time)
    return {
        "rmse": jnp.sqrt(jnp.mean(error ** 2)),
        "rmse_steady": steady_rmse(time, error, steady_after),
        "iae": jnp.sum(0.5 * (abs_e[1:] + abs_e[:-1]) * dt),
        "max_abs_error_steady": jnp.max(jnp.where(steady, abs_e, 0.0)),
        "rms_voltage": jnp.sqrt(jnp.mean(voltage ** 2)),
        "max_abs_voltage": jnp.max(jnp.abs(voltage)),
        "saturation_fraction": (jnp.zeros(()) if v_max is None
                                else jnp.mean((jnp.abs(jnp.asarray(voltage)) >= v_max).astype(jnp.float32))),
        "rms_voltage_increment": rms_voltage_increment(voltage),
        "rms_voltage_increment_steady": rms_voltage_increment(voltage, t_control[:-1] >= steady_after),
    }


def t975(dof: int) -> float:
    """Student-t 97.5 % quantile for `dof` >= 1 degrees of freedom: scipy.special.stdtrit(dof,
    0.975), what scipy.stats.t.ppf computes (exact to double precision; it replaced a 3-decimal table
    up to 30 degrees of freedom and the fit 1.96 + 2.4 / dof beyond). scipy.special, not
    scipy.stats: the lighter import on every path that imports this module."""
    if isinstance(dof, bool) or int(dof) != dof or dof < 1:
        raise ValueError(f"dof: got {dof!r}; expected an integer >= 1")
    return float(special.stdtrit(int(dof), 0.975))


def mean_ci95(values: np.ndarray) -> tuple[float, float, float, float]:
    """(mean, std, lo, hi) of a sample: the 95 % Student-t interval of the mean,
    mean +- t_{0.975, n-1} std / sqrt(n). For n = 1 the interval is the single value."""
    v = np.asarray(values, dtype=np.float64)
    m = float(np.mean(v))
    if v.size < 2:
        return m, 0.0, m, m
    s = float(np.std(v, ddof=1))
    half = t975(v.size - 1) * s / np.sqrt(v.size)
    return m, s, m - half, m + half


BOOT_CHUNK = 4_000_000
"""Most resampled values held at once by bootstrap_ci (bounds its memory: 32 MB of indices)."""


def bootstrap_ci(values, stat=np.mean, level: float = 0.95, n_boot: int = 10_000,
                 seed: int = 0) -> tuple[float, float, float]:
    """(estimate, lo, hi): stat of the sample and its percentile bootstrap interval at `level`,
    the (1 -+ level) / 2 quantiles of stat over n_boot resamples of the sample with replacement
    (indices drawn from np.random.default_rng(seed): deterministic for a fixed seed). `stat` takes
    an `axis` argument (np.mean, np.median, ...). The interval varies over whatever the sample's
    entries differ in (runs, seeds). NaNs are dropped; one value gives the value itself, an empty
    sample NaNs. For a location statistic (mean, median) it never leaves [min, max] of the data.

    Kept rather than scipy.stats.bootstrap(..., method="percentile", batch=rows,
    rng=np.random.default_rng(seed)): that draws the same resamples and the same bootstrap
    distribution, but takes its quantiles with scipy.stats.quantile, whose interpolation rounds
    differently from numpy.quantile's: for 20 or 100 values about 4 intervals in 10 differ from
    these in the last bit (one ulp at one end; for 5 values about 1 in 100, where resampled means
    tie). The intervals of experiments/results/*.json were written by this function and a rerun
    must reproduce them bit for bit: the 90 that results.json and sensitivity.json let one
    recompute from their per-seed values (5 seeds each) agree either way, but the summaries over
    100 runs (stored without their per-run values) would not all."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: got {level!r}; expected a probability in (0, 1)")
    if int(n_boot) < 1:
        raise ValueError(f"n_boot: got {n_boot!r}; expected a positive integer")
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[~np.isnan(v)]
    if v.size == 0:
        return np.nan, np.nan, np.nan
    est = float(stat(v))
    if v.size == 1:
        return est, est, est
    rng = np.random.default_rng(seed)
    boot = np.empty(int(n_boot))
    rows = max(1, BOOT_CHUNK // v.size)
    for i in range(0, boot.size, rows):
        idx = rng.integers(0, v.size, size=(min(rows, boot.size - i), v.size))
        boot[i:i + idx.shape[0]] = stat(v[idx], axis=1)
    lo, hi = np.quantile(boot, [(1.0 - level) / 2, (1.0 + level) / 2])
    return est, float(lo), float(hi)


def paired_diff_ci(a, b, level: float = 0.95, n_boot: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """(mean difference, lo, hi) of a - b over pairs (a[i], b[i] on the same run/seed/plant): the
    percentile bootstrap interval of mean(a - b), resampling pairs (bootstrap_ci). Pairs with a
    NaN are dropped. It removes the variation the two share, so it can exclude 0 where the two
    unpaired intervals overlap. ValueError unless a and b have the same length."""
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.size != b.size:
        raise ValueError(f"b: got {b.size} values; expected as many as a ({a.size}), paired")
    return bootstrap_ci(a - b, np.mean, level, n_boot, seed)


def summarise(per_run: dict[str, np.ndarray], n_boot: int = 10_000, seed: int = 0) -> dict:
    """Averaged metrics of one controller over its evaluation runs, with their spread.

    varies_over: the runs, i.e. the initial conditions (and the disturbances / plant parameters
    when these are drawn) of one fixed controller, not training seeds. Keys: each metric's mean at
    the top level, plus sub-dictionaries `std` (sample std, ddof 1; 0 for one run), `ci95` ([lo,
    hi] percentile bootstrap interval of the mean over runs, bootstrap_ci), `median`, `range` ([min,
    max] over runs), `constant` (True where the metric does not vary across runs, max - min <=
    1e-12 max(1, |mean|): its ci95 is then [mean, mean], not an interval), `per_run` (lists), and
    `runs`. A NaN in any run makes that metric's statistics NaN (a failed run is not dropped).
    Units are the metrics' own (metrics.episode_metrics). Plain Python floats/bools (JSON)."""
    out: dict = {}
    subs = {k: {} for k in ("std", "ci95", "median", "range", "constant", "per_run")}
    for name, vals in per_run.items():
        v = np.asarray(vals, dtype=np.float64).ravel()
        m = float(np.mean(v)) if v.size else np.nan
        if v.size == 0 or np.isnan(v).any():
            s, lo, hi, med, vmin, vmax, const = np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, False
        else:
            vmin, vmax, med = float(np.min(v)), float(np.max(v)), float(np.median(v))
            s = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
            const = bool(vmax - vmin <= 1e-12 * max(1.0, abs(m)))
            lo, hi = (m, m) if const else bootstrap_ci(v, np.mean, 0.95, n_boot, seed)[1:]
        out[name] = m
        subs["std"][name] = s
        subs["ci95"][name] = [float(lo), float(hi)]
        subs["median"][name] = med
        subs["range"][name] = [vmin, vmax]
        subs["constant"][name] = const
        subs["per_run"][name] = [float(x) for x in v]
    out.update(subs)
    out["runs"] = int(len(next(iter(per_run.values()))))
    return out
