"""Figures, from numpy arrays only (matplotlib with the Agg backend; no JAX here)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LABELS = {"fl": "FL", "fl_rl": "FL + RL compensator"}
COLOURS = {"fl": "tab:blue", "fl_rl": "tab:red"}


def _band(ax, t, runs, colour, label):
    """Mean over runs (axis 0) with a +-1 std band."""
    m, s = runs.mean(axis=0), runs.std(axis=0)
    ax.plot(t, m, color=colour, lw=1.2, label=label)
    ax.fill_between(t, m - s, m + s, color=colour, alpha=0.2, lw=0)


def response(results: dict[str, dict[str, np.ndarray]], path, title: str = "") -> None:
    """The paper's four-panel figure (Figs. 4-5): (a) alpha vs alpha_d, (b) tracking error,
    (c) voltage, (d) d_hat; mean over runs with a +-1 std band, one colour per controller."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    first = next(iter(results.values()))
    t, tc = first["time"], first["time_control"]
    axes[0].plot(t, first["alpha_d"].mean(axis=0), "k--", lw=1.0, label=r"$\alpha_d$")
    for name, r in results.items():
        c, lab = COLOURS.get(name, None), LABELS.get(name, name)
        _band(axes[0], t, r["alpha"], c, lab)
        _band(axes[1], t, r["error"], c, lab)
        _band(axes[2], tc, r["voltage"], c, lab)
        _band(axes[3], tc, r["d_hat"], c, lab)
    if np.any(first["d_ext"] != 0):
        _band(axes[3], t, first["d_ext"], "0.5", "injected d(t)")
    ylabels = [r"(a) $\alpha$ (rad)", r"(b) $\tilde\alpha$ (rad)", r"(c) $V_m$ (V)", r"(d) $\hat d$ (rad/s$^2$)"]
    for ax, yl in zip(axes, ylabels):
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
