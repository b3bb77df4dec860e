"""REPORT.md's evaluation (Fig. 4 analogue) and robustness to the injected disturbance (Fig. 5
analogue): FL alone and FL + RL on the same 100 simulations, per protocol."""

from __future__ import annotations

from experiments.report.text import RERUN, TITLES, ci3, shown
from experiments.stats.intervals import boot
from experiments.stats.verdicts import constant


def section(doc) -> list[str]:
    """The section's conditions, then one table per protocol, without and with the disturbance."""
    lines = ["## Evaluation (Fig. 4 analogue) and robustness to the injected disturbance (Fig. 5 analogue)", "",
             "100 simulations, alpha(0) ~ U(pi/6, pi/3), alpha_dot(0) ~ U(-0.1, 0.1) (seed 0), nominal reference; "
             "FL alone vs FL + the deterministic compensator (Eq. (14)) of REINFORCE-with-baseline at lr 1e-4. "
             "Disturbance: d(t) = A_d [sin + cos + 0.2 sin cos](w_d t) with A_d ~ U(0.1, 0.5) rad/s^2, "
             "w_d ~ U(0.5, 2.0) rad/s per run, no retraining. The state does not contain d(t), and training never "
             "saw it, so the compensator reacts to it only through the state's response."
             + ("" if "intervals" in doc else " The intervals over the 100 runs in these tables are Student-t ones: "
                f"this results.json predates the bootstrap ({RERUN})."), ""]
    for key in ("evaluation", "robustness"):
        for name in ("paper", "full"):
            lines += _eval_section(doc, name, key)
    return lines


def _over_runs(cell: dict, m: str, fmt="{:.4f}") -> str:
    """One controller's metric over the evaluation runs: mean [interval] or, when it does not vary
    over the runs, the value and 'constant'."""
    lo, hi = cell["ci95"][m]
    return shown(cell[m], lo, hi, fmt, cell.get("constant", {}).get(m))


def _eval_section(doc, t, key) -> list[str]:
    """One table: FL alone, FL + RL seed 0 and FL + RL across seeds, per metric (`key`: evaluation or robustness)."""
    ev = doc[key][t]
    fig = "fig4" if key == "evaluation" else "fig5"
    what = "random initial conditions" if key == "evaluation" else "random initial conditions and injected disturbance"
    over = "initial conditions" if key == "evaluation" else "initial conditions and disturbances"
    runs = ev.get("runs", 100)
    n = len(ev["per_seed"])
    method = "bootstrap" if "intervals" in doc else "Student-t"
    lines = [f"#### {TITLES[t]}, {what}", "", f"![{fig}](results/{fig}_{t}.png)", "",
             f"| metric | FL alone: mean over the {runs} {over} [95 % {method} CI over them] | FL + RL, seed 0: the same | "
             f"FL + RL across seeds: mean of the {n} seeds' {runs}-run means [95 % bootstrap CI over the seeds] |",
             "|---|---|---|---|"]
    s0 = next(s for s in ev["per_seed"] if s["seed"] == 0)
    consts = []
    for m in ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage"):
        across = boot([s["fl_rl"][m] for s in ev["per_seed"]])
        lines.append(f"| {m} | {_over_runs(s0['fl'], m)} | {_over_runs(s0['fl_rl'], m)} | {ci3(across, '{:.4f}')} |")
        consts += [f"{name} {m}" for name, cell in (("FL", s0["fl"]), ("FL + RL", s0["fl_rl"]))
                   if constant(cell[m], *cell["ci95"][m], cell.get("constant", {}).get(m))]
    lines.append("")
    if consts:
        lines += [f"*Constant*: {', '.join(consts)} do not vary over the {runs} {over} (to float32 rounding), so they "
                  "get no interval" + (": the steady window starts at 10 s, by when the initial condition is "
                                       "forgotten." if key == "evaluation" else "."), ""]
    return lines
