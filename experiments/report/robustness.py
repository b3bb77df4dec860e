"""REPORT.md section 4: robustness to parameter variations (FL and FL + RL on perturbed plants)."""

from __future__ import annotations

from experiments.report.text import RERUN
from experiments.stats.intervals import boot


def section(doc) -> list[str]:
    """Section 4: FL and FL + RL steady RMSE and RMS voltage per parameter spread S."""
    pr = doc["param_robustness"]
    per_seed = all("fl_rl_per_seed" in r for r in pr)
    method = "bootstrap" if per_seed else "Student-t"
    lines = ["## 4. Robustness to parameter variations", "",
             "`python -m aerojax.evaluate --param-spread S` (and `experiments/robustness.py`): per evaluation run "
             "the true plant's I_p, M_b, D_m, K_v, D_t are drawn uniformly within +-S of Table 1 (seeded: every seed "
             "sees the same 100 plants); the controller keeps the nominal model and the compensator trained on "
             "Table 1 (full horizon, REINFORCE-with-baseline, lr 1e-4). FL: mean over the 100 plants (FL does not "
             "depend on the seed: one value, no interval over seeds); FL + RL: mean over the 5 seeds of the 100-plant "
             f"means, 95 % {method} interval over the seeds.", "",
             f"| S | disturbance | FL steady RMSE (rad) | FL + RL steady RMSE (rad) [95 % {method} CI over seeds] | "
             f"FL RMS voltage (V) | FL + RL RMS voltage (V) [95 % {method} CI over seeds] |", "|---|---|---|---|---|---|"]
    for r in pr:
        if "fl_rl_per_seed" in r:
            a, v = boot(r["fl_rl_per_seed"]["rmse_steady"]), boot(r["fl_rl_per_seed"]["rms_voltage"])
        else:
            a, v = r["fl_rl_rmse_steady"], r["fl_rl_rms_voltage"]
        lines.append(f"| {r['param_spread']:.1f} | {'yes' if r['disturbance'] else 'no'} | {r['fl']['rmse_steady']:.4f} | "
                     f"{a[0]:.4f} [{a[1]:.4f}, {a[2]:.4f}] | {r['fl']['rms_voltage']:.2f} | {v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}] |")
    if not per_seed:
        lines += ["", f"This results.json has no per-seed values for this table, only Student-t intervals ({RERUN})."]
    lines += ["", "The compensator learned Table 1's particular mismatch between the true plant and the nominal "
              "model, not a robust correction: its advantage over FL shrinks quickly as the true plant moves away "
              "from the one it was trained on.", ""]
    return lines
