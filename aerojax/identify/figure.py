"""The fit figure: measured and simulated pitch over the log, and the residuals.

matplotlib through its object-oriented Figure alone (no pyplot): saving a PNG needs no backend,
so importing this module changes nothing of matplotlib's global state.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from aerojax.identify import fit, logs


def _broken(t: np.ndarray, x: np.ndarray, every: int) -> tuple[np.ndarray, np.ndarray]:
    """t and x with a NaN after every `every` samples: one line per segment."""
    n = len(t)
    cut = np.arange(every, n, every)
    return np.insert(t.astype(float), cut, np.nan), np.insert(x.astype(float), cut, np.nan)


def fit_figure(log: logs.Log, result: fit.Fit, path, title: str = "") -> Figure:
    """Write a PNG at `path`: the measured pitch (dots) and each segment's simulation (lines, the
    fitted model from its fitted initial state), the pitch residual (mrad) with +-2 sigma, and the
    held voltage (V). Returns the Figure."""
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax, res, volt = fig.subplots(3, 1, sharex=True, height_ratios=[3, 1.5, 1.2])
    ax.plot(log.t, log.alpha, ".", ms=2.5, color="black", label="measured")
    ax.plot(*_broken(log.t, result.simulated[:, 0], result.segment_samples), color="tab:red", lw=1.0,
            label=f"simulated ({result.segments} segments of {result.segment_samples} samples)")
    for k in range(result.segment_samples, log.samples, result.segment_samples):
        ax.axvline(log.t[k], color="0.85", lw=0.6, zorder=0)
    ax.set_ylabel("pitch alpha (rad)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "pitch model fit")
    r = (log.alpha - result.simulated[:, 0]) * 1e3
    res.plot(log.t, r, lw=0.6, color="tab:blue")
    for s in (-2, 2):
        res.axhline(s * result.sigma_alpha * 1e3, color="0.5", ls="--", lw=0.8)
    res.set_ylabel("residual (mrad)")
    volt.step(log.t, log.voltage, where="post", lw=0.8, color="tab:green")
    volt.set_ylabel("voltage (V)")
    volt.set_xlabel("t (s)")
    fig.savefig(path, dpi=110)
    return fig
