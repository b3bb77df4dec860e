"""Figures, from numpy arrays only (no JAX here).

matplotlib through its object-oriented Figure alone, never pyplot: importing this module chooses
no backend and changes nothing of matplotlib's global state (a notebook keeps its inline figures),
and writing a PNG needs no backend. Every figure function returns its Figure (to restyle, show in a
notebook cell or save elsewhere) and writes it to `path` when one is given.
"""

from __future__ import annotations

import warnings

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from aerojax.curves import smooth

DPI = 120
"""The resolution of the PNGs the figure functions write."""

LABELS = {"fl": "FL", "fl_rl": "FL + RL", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO", "fl_int": "FL + PI on eta",
          "fl_oracle": "FL, true model", "fl_lam": "FL, lambda retuned"}
"""The label of each controller of aerojax.compensators; another name `fl_x` is labelled `FL + X`."""
COLOURS = {"fl": "tab:blue", "fl_rl": "tab:red", "fl_smc": "tab:green", "fl_eso": "tab:purple", "fl_int": "tab:orange",
           "fl_oracle": "black", "fl_lam": "tab:cyan"}
"""One colour per controller; other names take the next of SPARE_COLOURS, never one of these."""
SPARE_COLOURS = ("tab:brown", "tab:pink", "tab:olive", "tab:gray")


def controller_style(names) -> dict[str, tuple[str, str]]:
    """{name: (label, colour)} for the controllers in `names`: distinct colours and readable labels
    (FL, FL + RL, FL + SMC, FL + ESO; `fl_x` -> `FL + X`, anything else as it is)."""
    out, spare = {}, iter(SPARE_COLOURS * (1 + len(list(names)) // len(SPARE_COLOURS)))
    for name in names:
        label = LABELS.get(name) or ("FL + " + name[3:].replace("_", " ").upper() if name.startswith("fl_") else name)
        out[name] = (label, COLOURS.get(name) or next(spare))
    return out


def _save(fig: Figure, path) -> Figure:
    """fig, written as a PNG at `path` first when a path is given (None: only returned)."""
    if path is not None:
        fig.savefig(path, dpi=DPI)
    return fig


def curve_labels(fig: Figure) -> list[str]:
    """The labels of the curves on fig's first axes that have a finite point, in the order drawn
    (returns_figure: one per setting with a finite smoothed return)."""
    return [line.get_label() for line in fig.axes[0].get_lines()
            if not line.get_label().startswith("_") and np.isfinite(np.asarray(line.get_ydata(), float)).any()]


def _band(ax, t, m, s, colour, label):
    """A mean curve with a +-1 std band."""
    ax.plot(t, m, color=colour, lw=1.2, label=label)
    ax.fill_between(t, m - s, m + s, color=colour, alpha=0.2, lw=0)


def response(results: dict[str, dict[str, np.ndarray]], path=None, title: str = "") -> Figure:
    """The paper's four-panel figure (Figs. 4-5): (a) alpha vs alpha_d, (b) tracking error,
    (c) voltage, (d) d_hat; mean over runs with a +-1 std band, one colour per controller.
    `results[name]` holds `mean/<trace>` and `std/<trace>` (evaluate.evaluate), `time` and
    `time_control`. Returns the Figure (written to `path` when given)."""
    fig = Figure(figsize=(8, 10))
    axes = fig.subplots(4, 1, sharex=True)
    first = next(iter(results.values()))
    t, tc = first["time"], first["time_control"]
    axes[0].plot(t, first["mean/alpha_d"], "k--", lw=1.0, label=r"$\alpha_d$")
    style = controller_style(list(results))
    for name, r in results.items():
        lab, c = style[name]
        for ax, tt, k in ((axes[0], t, "alpha"), (axes[1], t, "error"), (axes[2], tc, "voltage"),
                          (axes[3], tc, "d_hat")):
            _band(ax, tt, r[f"mean/{k}"], r[f"std/{k}"], c, lab)
    if np.any(first["mean/d_ext"] != 0) or np.any(first["std/d_ext"] != 0):
        _band(axes[3], t, first["mean/d_ext"], first["std/d_ext"], "0.5", "injected d(t)")
    ylabels = [r"(a) $\alpha$ (rad)", r"(b) $\tilde\alpha$ (rad)", r"(c) $V_m$ (V)", r"(d) $\hat d$ (rad/s$^2$)"]
    for ax, yl in zip(axes, ylabels):
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def _groups(runs: list) -> dict[tuple, list[int]]:
    """Run indices per setting: (algo, lr, the run's grid values as sorted pairs); runs are
    run.Run (algo, lr, settings)."""
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(runs):
        groups.setdefault((r.algo, r.lr, tuple(sorted(r.settings))), []).append(i)
    return groups


def _style(runs: list, groups: dict, key: tuple) -> tuple[str, object]:
    """(label, colour) of a setting: coloured by learning rate, or by setting in a grid."""
    algo, lr, extra = key
    cmap = colormaps["viridis"]
    label = f"{'REINFORCE-with-baseline' if algo == 'baseline' else 'REINFORCE'}, lr {lr:g}"
    label += "".join(f", {k} {v:g}" for k, v in extra)
    if any(k[2] for k in groups):
        keys = sorted(groups)
        return label, cmap(keys.index(key) / max(len(keys) - 1, 1) * 0.85)
    lrs = sorted({r.lr for r in runs}, reverse=True)
    return label, cmap(lrs.index(lr) / max(len(lrs) - 1, 1) * 0.85)


def eval_figure(episodes: np.ndarray, steady_rmse: np.ndarray, runs: list[dict], path=None,
                fl: np.ndarray | None = None) -> Figure:
    """The periodic deterministic evaluation: steady RMSE (rad, log scale) of the mean policy
    against training episodes, per (algorithm, learning rate): the median over seeds (one collapsed
    seed would dominate a mean on this log scale) with a min-max band. `fl` (runs,): feedback
    linearisation alone's steady RMSE in the same evaluation, drawn as a black dotted line (the
    median over runs; the runs of a grid over lam or the plant have different ones, shown as a grey
    band from the smallest to the largest). Returns the Figure (written to `path` when given)."""
    groups = _groups(runs)
    fig = Figure(figsize=(9, 5))
    ax = fig.subplots()
    for key, idx in sorted(groups.items()):
        algo = key[0]
        v = steady_rmse[idx]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            m, lo, hi = np.nanmedian(v, 0), np.nanmin(v, 0), np.nanmax(v, 0)
        label, colour = _style(runs, groups, key)
        ax.plot(episodes, m, "-" if algo == "baseline" else "--", color=colour, lw=1.2, label=label)
        if len(idx) > 1:
            ax.fill_between(episodes, lo, hi, color=colour, alpha=0.15, lw=0)
    if not (np.isfinite(steady_rmse) & (steady_rmse > 0)).any():
        ax.text(0.5, 0.5, "no periodic evaluation yet", ha="center", va="center", transform=ax.transAxes)
        return _save(fig, path)
    if fl is not None and np.isfinite(fl).any():
        lo, mid, hi = np.nanmin(fl), np.nanmedian(fl), np.nanmax(fl)
        ax.axhline(mid, color="black", ls=":", lw=1.2, label=f"FL alone (d_hat = 0): {mid:.4f} rad")
        if hi > lo:
            ax.axhspan(lo, hi, color="grey", alpha=0.12, lw=0)
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("steady RMSE (rad)")
    ax.set_title("periodic deterministic evaluation of the mean policy (episode 0: untrained, d_hat ~ 0)",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def returns_figure(returns: np.ndarray, runs: list[dict], path=None, width: int = 100, inset: int = 7500) -> Figure:
    """The paper's Fig. 3: smoothed return per (algorithm, learning rate), mean over seeds with a
    min-max band where there are several, and an inset of the first `inset` episodes. The moving
    average is over `width` episodes, at most a quarter of those trained (a short training still
    shows a curve); with nothing trained the axis says so. Returns the Figure (written to `path`
    when given); curve_labels(fig) lists the settings with a finite smoothed return."""
    groups = _groups(runs)
    fig = Figure(figsize=(9, 5))
    ax = fig.subplots()
    n_ep = returns.shape[1]
    trained = np.nonzero(np.isfinite(returns).any(axis=0))[0]
    last = int(trained[-1]) + 1 if trained.size else 1  # the x range ends where the last run stopped
    width = max(1, min(width, last // 4))  # a short training still shows a curve (20 episodes: width 5)
    if not trained.size:
        ax.text(0.5, 0.5, "no episode trained yet", ha="center", va="center", transform=ax.transAxes)
    ins = ax.inset_axes([0.45, 0.08, 0.5, 0.45]) if last > 1.5 * inset else None
    styles = {"baseline": "-", "reinforce": "--"}
    for key, idx in sorted(groups.items()):
        algo = key[0]
        curves = np.stack([smooth(returns[i], width) for i in idx])
        with warnings.catch_warnings():  # all-NaN columns after every seed has stopped
            warnings.simplefilter("ignore", RuntimeWarning)
            m = np.nanmean(curves, axis=0)
            lo, hi = np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)
        t = np.arange(1, n_ep + 1)
        label, colour = _style(runs, groups, key)
        if len(idx) > 1:
            label += f" ({len(idx)} seeds)"
        for a in (ax, ins) if ins is not None else (ax,):
            a.plot(t, m, styles.get(algo, "-"), color=colour, lw=1.2, label=label if a is ax else None)
            if len(idx) > 1:
                a.fill_between(t, lo, hi, color=colour, alpha=0.15, lw=0)
    ax.set_xlim(0, last)
    ax.set_xlabel("episode")
    ax.set_ylabel(rf"return $G_0$ (moving average of {width})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    if ins is not None:
        ins.set_xlim(0, inset)
        ins.grid(alpha=0.3)
        ins.tick_params(labelsize=7)
    fig.tight_layout()
    return _save(fig, path)


def online_figure(rows: list[dict], fl: float, path=None) -> Figure:
    """Learning online (aerojax.online): steady RMSE (rad, log scale) per episode of the acting
    (stochastic) policy and of the deterministic mean simulated from alpha(0) = pi/4 (episode 0:
    the run's compensator before learning online), with FL alone on the same plant. Returns the
    Figure (written to `path` when given)."""
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ep = [r["episode"] for r in rows]
    ax.plot(ep, [r["deterministic_steady_rmse"] for r in rows], "o-", color="C0", label="deterministic mean (14)")
    acting = [(r["episode"], r["acting_steady_rmse"]) for r in rows if "acting_steady_rmse" in r]
    if acting:
        ax.plot(*zip(*acting), "s--", color="C1", label="acting (stochastic) policy, the episode itself")
    ax.axhline(fl, color="black", ls=":", lw=1.2, label=f"FL alone (d_hat = 0): {fl:.4f} rad")
    ax.set_yscale("log")
    ax.set_xlabel("episode of learning online")
    ax.set_ylabel("steady RMSE (rad)")
    ax.set_title("learning online on a plant the run was not trained on", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
