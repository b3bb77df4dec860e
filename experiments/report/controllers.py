"""REPORT.md section 5: FL + RL against the classical compensators, saturation, sensors and the
AERO 2 preset."""

from __future__ import annotations

from experiments.report.text import RERUN, shown

CONTROLLERS = {"fl": "FL", "fl_rl": "FL + RL", "fl_rl_aero2": "FL + RL (trained on aero2)",
               "fl_rl_sat24": "FL + RL (trained at +-24 V)", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO"}
"""The controllers of the section's tables, by key of results.json, in column order."""


def _cell(c, m, fmt="{:.4f}"):
    """'mean [lo, hi]' of a controller's [mean, lo, hi], or 'mean (constant)' when the interval has no
    width (the metric does not vary over what the interval varies over)."""
    v = c[m]
    return shown(v[0], v[1], v[2], fmt)


def section(doc) -> list[str]:
    """Section 5: steady RMSE of every controller per condition, time at the voltage limit, what they say."""
    rows = doc["controllers"]
    by = {r["condition"]: r for r in rows}
    lines = ["## 5. FL + RL against classical compensators, saturation, sensors and the AERO 2 preset", "",
             "`python -m experiments.controllers experiments/runs`: every controller on the same 100 runs per "
             "condition (`python -m aerojax.evaluate --controller fl fl_rl fl_smc fl_eso` with the condition's flags). "
             "FL + SMC: smooth sliding-mode term, k = the bound of the lumped disturbance on the simulated plant, "
             "phi from the 10 Hz hold; FL + ESO: linear extended state observer, bandwidth 0.5 / dt = 5 rad/s; both "
             "by the rules written in aerojax/baselines.py, not tuned on these numbers. FL + RL: the full-horizon "
             "REINFORCE-with-baseline compensator (lr 1e-4) trained on Table 1's plant without saturation, sensors "
             "or disturbance; for the AERO 2 rows also the one trained on the AERO 2 preset (`--plant aero2`), and "
             "for +-24 V the one trained with that limit (`--v-max 24`). Sensor: the AERO 2 pitch encoder (2880 "
             "counts/rev) and the rate measured with 0.02 rad/s noise, or estimated by a filtered difference "
             "(tau = 0.1 s) of the quantised pitch (aerojax/sensors.py). aero2: Quanser's published AERO 2 values "
             "(User Manual Table 2.2; K_v from Table 1) with its +-24 V, FL still designed with Table 1's "
             "controller model. Steady RMSE (rad, t >= 10 s): FL, SMC, ESO: mean over the 100 runs [95 % interval "
             "over the runs, i.e. the initial conditions, and the disturbances, plants and sensor noise where these are "
             "drawn]; FL + RL: mean over 5 seeds of the 100-run means [95 % interval over the seeds]; intervals "
             "by experiments/controllers.py, " + ("percentile bootstrap" if "intervals" in doc else
                                                  f"Student-t in this results.json, which predates the bootstrap "
                                                  f"({RERUN})") + ". *(constant)*: the value does not vary over the "
             "runs (the steady window starts at 10 s, by when the initial condition is forgotten), so it gets no "
             "interval.", "",
             "| condition | " + " | ".join(CONTROLLERS.values()) + " |", "|---" * (len(CONTROLLERS) + 1) + "|"]
    for r in rows:
        lines.append(f"| {r['condition']} | " + " | ".join(_cell(r[c], "rmse_steady") if c in r else "" for c in CONTROLLERS)
                     + " |")
    lines += _effort(rows)
    sat = [r for r in rows if any(r[c]["saturation_fraction"][0] > 0 for c in CONTROLLERS if c in r)
           or r["config"].get("plant") == "aero2"]
    lines += ["", "Time at the voltage limit (fraction of the control periods, mean over runs or seeds):", "",
              "| condition | " + " | ".join(CONTROLLERS.values()) + " |", "|---" * (len(CONTROLLERS) + 1) + "|"]
    for r in sat:
        lines.append(f"| {r['condition']} | " + " | ".join(f"{r[c]['saturation_fraction'][0]:.2f}" if c in r else ""
                                                          for c in CONTROLLERS) + " |")
    nom, v24 = by["paper (Table 1)"], by["+-24 V"]
    a2, dev = by["aero2 (+-24 V)"], by["aero2 + disturbance + sensor"]
    best = min(("fl_smc", "fl_eso"), key=lambda c: nom[c]["rmse_steady"][0])
    lines += ["", "What the numbers say:",
              f"- On the paper's set-up the learned compensator is the most accurate: {_cell(nom['fl_rl'], 'rmse_steady')} "
              f"rad against {CONTROLLERS[best]}'s {_cell(nom[best], 'rmse_steady')} and FL's "
              f"{nom['fl']['rmse_steady'][0]:.4f}. Under the injected disturbance, which it never saw, and under the "
              f"parameter spread it loses that lead: {by['disturbance']['fl_rl']['rmse_steady'][0]:.4f} and "
              f"{by['parameter spread 0.2']['fl_rl']['rmse_steady'][0]:.4f} rad against SMC's "
              f"{by['disturbance']['fl_smc']['rmse_steady'][0]:.4f} / {by['parameter spread 0.2']['fl_smc']['rmse_steady'][0]:.4f}"
              f" and ESO's {by['disturbance']['fl_eso']['rmse_steady'][0]:.4f} / "
              f"{by['parameter spread 0.2']['fl_eso']['rmse_steady'][0]:.4f}: the observers estimate whatever "
              "the disturbance is, the network learned one plant's mismatch.",
              f"- Saturation removes every compensator's benefit on Table 1's plant: holding pi/4 there takes 37.5 V, "
              f"so at +-24 V FL is at the limit {v24['fl']['saturation_fraction'][0]:.0%} of the time and no "
              f"compensator can do better than the amplifier allows (steady RMSE FL {v24['fl']['rmse_steady'][0]:.3f}, "
              f"FL + RL {v24['fl_rl']['rmse_steady'][0]:.3f}, trained at +-24 V "
              f"{v24['fl_rl_sat24']['rmse_steady'][0]:.3f}, SMC {v24['fl_smc']['rmse_steady'][0]:.3f}, ESO "
              f"{v24['fl_eso']['rmse_steady'][0]:.3f} rad). The paper's task on Table 1's plant is outside the AERO 2's "
              "amplifier range; training with the limit does not recover the benefit.",
              f"- The sensors cost FL + RL little when the rate is measured ({by['sensor, measured rate']['fl_rl']['rmse_steady'][0]:.4f} "
              f"rad) and more when it is a filtered 10 Hz difference ({by['sensor, difference']['fl_rl']['rmse_steady'][0]:.4f} rad, "
              f"still below FL's {by['sensor, difference']['fl']['rmse_steady'][0]:.4f}, and below SMC's "
              f"{by['sensor, difference']['fl_smc']['rmse_steady'][0]:.4f} and ESO's "
              f"{by['sensor, difference']['fl_eso']['rmse_steady'][0]:.4f}); the encoder's step is 2.2 mrad "
              "(0.63 mrad RMS).",
              f"- On the AERO 2 preset the amplifier is no longer the limit (FL's largest voltage "
              f"{a2['fl']['max_abs_voltage'][0]:.1f} V on average over the runs, never saturated; pi/4 takes 10.7 V there), but Table 1's "
              f"controller model is further from the device: FL's steady RMSE is {a2['fl']['rmse_steady'][0]:.3f} rad. The "
              f"compensator trained on Table 1 does not transfer ({a2['fl_rl']['rmse_steady'][0]:.3f}); one trained on the "
              f"preset reaches {_cell(a2['fl_rl_aero2'], 'rmse_steady')} against SMC's "
              f"{a2['fl_smc']['rmse_steady'][0]:.4f} and ESO's {a2['fl_eso']['rmse_steady'][0]:.4f}, and with the "
              f"disturbance and the sensors together {dev['fl_rl_aero2']['rmse_steady'][0]:.4f} against "
              f"{dev['fl_smc']['rmse_steady'][0]:.4f} and {dev['fl_eso']['rmse_steady'][0]:.4f}. A compensator has to be "
              "trained on the plant it will run on; the classical ones need no training, and what the disturbance "
              f"and the sensors add to their error is smaller (SMC {a2['fl_smc']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_smc']['rmse_steady'][0]:.4f}, ESO {a2['fl_eso']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_eso']['rmse_steady'][0]:.4f}, FL + RL {a2['fl_rl_aero2']['rmse_steady'][0]:.4f} -> "
              f"{dev['fl_rl_aero2']['rmse_steady'][0]:.4f} rad).", ""]
    return lines


EFFORT = (("rms_voltage", "RMS V", "{:.1f}"), ("max_abs_voltage", "peak V", "{:.1f}"),
          ("rms_voltage_increment", "RMS dV", "{:.2f}"))
"""The effort columns (issue 34): RMS voltage, peak |V| (each run's max) and RMS voltage increment (V per
control period, the chatter)."""


def _effort(rows) -> list[str]:
    """Effort beside accuracy: per condition and controller RMS V / peak V / RMS dV, each mean [95 %
    interval] over what the RMSE's interval varies over; a results.json without the increment shows
    the two voltages alone."""
    have = [e for e in EFFORT if all(e[0] in r[c] for r in rows for c in CONTROLLERS if c in r)]
    lines = ["", "Effort (" + " / ".join(f"{label} (V{' per period' if k == 'rms_voltage_increment' else ''})"
                                         for k, label, _ in have)
             + "; same intervals as above):", "",
             "| condition | " + " | ".join(CONTROLLERS.values()) + " |", "|---" * (len(CONTROLLERS) + 1) + "|"]
    for r in rows:
        lines.append(f"| {r['condition']} | " + " | ".join(
            "<br>".join(shown(*r[c][k], fmt) for k, _, fmt in have) if c in r else "" for c in CONTROLLERS) + " |")
    return lines
