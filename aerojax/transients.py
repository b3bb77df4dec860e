"""Transient metrics of one evaluated episode: how the large initial error is removed.

From alpha(0) ~ U(pi/6, pi/3) (the paper's rho_0) and alpha_d(0) = 0 the initial tracking error
e0 = e(0) = alpha(0) - alpha_d(0) is large and positive; these metrics describe its removal. They
are pure jnp functions of one run's traces (`evaluate.simulate` vmaps them over the runs), on the
fine 100 Hz grid `time` (s, including t = 0; its last sample is the episode's duration) for the
error e (rad) and on the control instants for the held voltage V (V). Bands and levels are
fractions of |e0|; "time" is a time on the episode's clock (s, from t = 0).

- `overshoot` (fraction of |e0|, >= 0): the largest excursion of e past zero to the side opposite
  e0, max_t max(0, -sign(e0) e(t)) / |e0| over the whole episode, 0 if e never crosses zero. In a
  tracking task this includes the steady-state error's own excursions to that side, so it is at
  least (largest steady excursion opposite e0) / |e0| even for a monotone transient: for FL alone
  on the paper's plant it is almost all steady error.
- `overshoot_beyond_steady` (fraction of |e0|, >= 0): the part of that excursion beyond the run's
  steady maximum M (below), max(0, max_t(-sign(e0) e(t)) - M) / |e0|: the transient's own
  overshoot, 0 when the transient crosses zero by no more than the steady error does.
- `rise_time` (s): t_10 - t_90, where t_p is the first time |e| <= p |e0|, linearly interpolated
  between the two samples around the crossing (|e| falling from 90 % to 10 % of |e0| for the first
  time). NaN when |e| never falls to 10 % of |e0| (undefined, not censored).
- `settling_time_2`, `settling_time_5` (s): the last time |e| is outside the band 2 % (5 %) of |e0|
  (|e| > 0.02 |e0|), plus one sample, i.e. the time of the first sample of the final stretch inside
  the band, to within one sample (0.01 s); no interpolation. The run has settled (`settled_2`,
  `settled_5` = 1.0) when that stretch covers the whole steady window, i.e. the settling time is
  <= steady_after and the last sample is inside; otherwise it never settles (0.0; a boolean as a
  float, so its mean is the fraction of runs that settled) and the settling time is the episode's
  duration (censored: a lower bound, not a time; read it with its flag). Why not "settled when
  the last sample is in the band": a periodic steady error that keeps crossing the band would
  then "settle" at whichever crossing happens last, e.g. 59.9 s of a 60 s episode. In tracking the
  steady error may exceed 2 % or 5 % of |e0| (FL alone with the paper's model mismatch: about
  0.08 rad against 0.02 to 0.05 rad), so a run may never settle in the band; `steady_band_entry`
  is the band that always exists.
- `steady_band_entry` (s): the first time after which |e| stays within the run's own steady
  maximum M = max |e| over t >= steady_after (metrics' max_abs_error_steady), with the same "last
  time outside, plus one sample" rule (|e| > M is outside); 0 when |e| <= M throughout. By the
  definition of M it is <= steady_after: the time to enter the steady band.
- `peak_voltage` (V): max |V| over the episode's held voltages (= metrics' max_abs_voltage).

With e0 = 0 (alpha(0) pinned at alpha_d(0)) the fractions of |e0| are undefined: the overshoots and
rise_time are NaN, the settling times 0 (settled) unless |e| ever leaves 0.
"""

from __future__ import annotations

import jax.numpy as jnp

from aerojax import metrics

NAMES = ("overshoot", "overshoot_beyond_steady", "rise_time", "settling_time_2", "settled_2", "settling_time_5",
         "settled_5", "steady_band_entry", "peak_voltage")
"""The per-run transient metrics of `transient_metrics`, in their order."""


def first_below(time: jnp.ndarray, abs_e: jnp.ndarray, level: jnp.ndarray) -> jnp.ndarray:
    """The first time (s) with abs_e <= level, linearly interpolated between that sample and the
    one before it; time[0] when the first sample is already at or below it; NaN if never."""
    below = abs_e <= level
    i = jnp.argmax(below)  # the first True (0 when none: masked below)
    j = jnp.maximum(i - 1, 0)
    a0, a1 = abs_e[j], abs_e[i]
    frac = jnp.clip((a0 - level) / jnp.where(a0 > a1, a0 - a1, 1.0), 0.0, 1.0)
    t = jnp.where(i == 0, time[0], time[j] + frac * (time[i] - time[j]))
    return jnp.where(jnp.any(below), t, jnp.nan)


def band_entry(time: jnp.ndarray, abs_e: jnp.ndarray, band: jnp.ndarray,
               settle_by: float | jnp.ndarray = jnp.inf) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(entry time (s), settled): the time of the sample after the last one with abs_e > band
    (time[0] when none is outside), settled when that sample exists and its time is <= settle_by
    (s); when not settled, (time[-1], False): censored at the end of the episode."""
    outside = abs_e > band
    n = abs_e.shape[0]
    last = jnp.where(jnp.any(outside), n - 1 - jnp.argmax(outside[::-1]), -1)
    entry = time[jnp.minimum(last + 1, n - 1)]
    settled = (last < n - 1) & (entry <= settle_by)
    return jnp.where(settled, entry, time[-1]), settled


def transient_metrics(time: jnp.ndarray, error: jnp.ndarray, voltage: jnp.ndarray,
                      steady_after: float = metrics.STEADY_AFTER) -> dict[str, jnp.ndarray]:
    """The metrics of NAMES (module docstring) of one episode: the fine grid `time` (s, (M,)), the
    tracking error on it (rad, (M,)), the held voltages (V, (T,)); `steady_after` (s) starts the
    steady window that defines the band of steady_band_entry."""
    time, error = jnp.asarray(time), jnp.asarray(error)
    abs_e = jnp.abs(error)
    e0 = error[0]
    a0 = jnp.abs(e0)
    scale = jnp.where(a0 > 0, a0, jnp.nan)  # NaN fractions for e0 = 0
    opposite = jnp.max(jnp.maximum(-jnp.sign(e0) * error, 0.0))
    steady_max = jnp.max(jnp.where(time >= steady_after, abs_e, 0.0))
    out = {"overshoot": opposite / scale,
           "overshoot_beyond_steady": jnp.maximum(opposite - steady_max, 0.0) / scale,
           "rise_time": first_below(time, abs_e, 0.1 * scale) - first_below(time, abs_e, 0.9 * scale)}
    for pct in (2, 5):
        t, ok = band_entry(time, abs_e, pct / 100 * a0, steady_after)
        out[f"settling_time_{pct}"], out[f"settled_{pct}"] = t, ok.astype(jnp.float32)
    out["steady_band_entry"] = band_entry(time, abs_e, steady_max)[0]
    out["peak_voltage"] = jnp.max(jnp.abs(jnp.asarray(voltage)))
    return out
