"""REPORT.md section 5b: does learning pay? The matched comparison of experiments/matched.py
(results/matched.json, doc["matched"]): feasibility first, then per feasible condition every row
trained or designed for that condition, accuracy and effort side by side, and the verdicts by the
criterion printed before them."""

from __future__ import annotations

from experiments.report.text import shown

ORDER = ("fl_rl", "fl_rl_int", "fl_rl_hybrid", "fl_int", "fl_smc", "fl_eso", "fl_lam", "fl_oracle", "fl")
LABELS = {"fl": "FL", "fl_int": "FL + PI", "fl_smc": "FL + SMC", "fl_eso": "FL + ESO", "fl_lam": "FL, lambda retuned",
          "fl_oracle": "FL, true model (oracle)", "fl_rl": "FL + RL", "fl_rl_int": "FL + RL, integral input",
          "fl_rl_hybrid": "FL + PI + RL (hybrid)"}
COLUMNS = (("rmse_steady", "{:.4f}"), ("rms_voltage", "{:.1f}"), ("max_abs_voltage", "{:.1f}"),
           ("rms_voltage_increment", "{:.2f}"), ("saturation_fraction", "{:.2f}"))


def _verdict(key: str, row: dict) -> str:
    v = row.get("vs_pi")
    if key == "fl_int" or v is None:
        return "(reference)" if key == "fl_int" else ""
    if "sign_test" in v:  # a learned row: its seeds against the PI's mean
        peak = "at no more peak voltage" if v["no_more_peak"] else "with more peak voltage"
        return (f"{v['verdict']}: {v['below_pi']} of {v['seeds']} seeds below PI (sign test p = "
                f"{v['sign_test']['p']:.4f}), {peak}")
    d = v["diff_vs_pi"]
    return f"{v['verdict']} ({d[0]:+.4f} [{d[1]:+.4f}, {d[2]:+.4f}] rad)"


def _margin(m: dict) -> str:
    if not m["stable"]:
        return f"**unstable** ({m['spectral_radius']:.3f})"
    return f"{m['gain_margin_db']:.1f} / {m['phase_margin_deg']:.0f} / {m['delay_margin_s']:.2f}"


def section(doc) -> list[str]:
    """Section 5b, or a line saying how to produce it when results/matched.json is missing."""
    m = doc.get("matched")
    head = ["## 5b. Does learning pay? Every controller trained or designed for its condition", ""]
    if not m:
        return head + ["Not measured yet: `python -m experiments.matched` (then `python -m experiments.report`).", ""]
    feasible = [c for c in m["conditions"] if c["feasibility"]["feasible"]]
    lines = head + [
        f"`python -m experiments.matched` (experiments/matched.py; {m['date']}, {m['machine']}). Section 5 scores "
        "compensators trained on Table 1's plant under every condition: it is the generalisation row (trained "
        "under Table 1, evaluated under each). Here every learned row is trained under the condition it is scored "
        f"on (REINFORCE-with-baseline, lr {m['lr']:g}, {m['seeds']} seeds, {m['budget']:,} episodes without "
        "stopping: half the paper's horizon, a choice of cost): the disturbance as a family drawn per training "
        "episode (never the evaluation's signal), a new plant within +-20 % per episode, the sensor model, the "
        "preset, the limit. Three learned rows: the paper's compensator of s; the integral of eta as a fifth input "
        "(`--integral-input`); and the hybrid, learned on top of FL + PI (`--base fl_int`). Every classical row is "
        "designed for the condition by its written rule (aerojax/baselines.py; the PI's rule checks the margins of "
        "the sampled loop with whatever rate filter the condition has). Every row under a condition runs in the "
        f"same environment, the same voltage limit included, on the same {m['runs']} initial conditions.", "",
        "**Feasibility, stated first.** A condition is feasible when the voltage the true plant needs to follow "
        "the nominal reference exactly (aerojax.feasibility: its peak over the reference, plus the worst case of the "
        "injected disturbance where the condition has one) is within its voltage limit. An infeasible condition "
        "trains nothing and is left out of every tally.", "",
        "| condition | voltage needed (V) | of which the disturbance | limit (V) | feasible |", "|---|---|---|---|---|"]
    for c in m["conditions"]:
        f = c["feasibility"]
        lim = "none" if f["v_max"] is None else f"+-{f['v_max']:g}"
        lines.append(f"| {c['condition']} | {f['peak_voltage']:.1f} | {f['disturbance_voltage']:.1f} | {lim} | "
                     f"{'yes' if f['feasible'] else '**no**'} |")
    lines += ["", f"**Criterion** (stated before the tables): {m['criterion']}", "",
              "Columns: steady RMSE (rad, t >= 10 s), RMS voltage (V), peak voltage (V, the mean over runs of each "
              "run's max |V|), RMS voltage increment (V per control period, the chatter) and the fraction of periods "
              "at the limit. Classical rows: mean over the initial conditions [95 % bootstrap interval over them]; "
              "learned rows: mean over seeds of each seed's mean [95 % bootstrap interval over the seeds].", ""]
    for c in feasible:
        lines += [f"**{c['condition']}**", "",
                  "| controller | steady RMSE | RMS V | peak V | RMS dV | at limit | against FL + PI |",
                  "|---|---|---|---|---|---|---|"]
        for key in ORDER:
            row = c["rows"].get(key)
            if row is None:
                continue
            cells = [shown(*row[k], fmt) for k, fmt in COLUMNS]
            lines.append(f"| {LABELS[key]} | " + " | ".join(cells) + f" | {_verdict(key, row)} |")
        lines.append("")
    shown_keys = [k for k in ORDER if any(k in c["rows"] for c in feasible)]
    lines += ["**(16)-(18) with the hold.** The bound (18) says |eta| ends within epsilon / lambda, epsilon = "
              "sup |d_tilde| measured on the run (a posteriori); the zero-order hold adds its residual r to (5), so "
              "the check is sup |eta| lambda / (epsilon + sup |r|) <= 1 (aerojax/stability.py). Median [min, max] "
              "over the runs (a learned row's seeds pooled), t >= 10 s:", "",
              "| condition | " + " | ".join(LABELS[k] for k in shown_keys) + " |", "|---" * (len(shown_keys) + 1) + "|"]
    for c in feasible:
        cells = []
        for key in shown_keys:
            st = c["rows"].get(key, {}).get("stability")
            cells.append("" if not st else f"{st['eta_bound_ratio_hold'][0]:.2f} [{st['eta_bound_ratio_hold'][1]:.2f}, "
                                           f"{st['eta_bound_ratio_hold'][2]:.2f}]")
        lines.append(f"| {c['condition']} | " + " | ".join(cells) + " |")
    lines += ["", "The paper's a-priori bound: |d_tilde| <= epsilon_a fixed before any run (the model mismatch over "
              "the operating range, the disturbance's peak, and the compensator's own bound: 0 for FL, the mean "
              "bound for a learned one; aerojax/stability.py a_priori_bound) gives |eta| <= epsilon_a / lambda. It is "
              "*vacuous* where that exceeds sup |eta| with the pitch held at 0 (no tracking at all):", "",
              "| condition | FL: eta bound (rad/s) | learned: eta bound (rad/s) | no tracking (rad/s) |",
              "|---|---|---|---|"]
    for c in feasible:
        a = c.get("a_priori")
        if a:
            cells = [f"{a[k]['eta_bound']:.2f}" + (" (vacuous)" if a[k]["vacuous"] else "") for k in ("fl", "learned")]
            lines.append(f"| {c['condition']} | " + " | ".join(cells) + f" | {a['fl']['eta_idle']:.2f} |")
    lines.append("")
    lines += ["**Margins of the linear designs** (aerojax/margins.py: the sampled eta loop at alpha = 0, broken at "
              "the voltage, with the condition's rate filter, on the simulated plant; gain margin dB / phase margin "
              "deg / delay margin s, or *unstable* with the closed loop's spectral radius). They say which linear "
              "design the table can trust:", "",
              "| condition | FL | FL + PI | FL + PI, first rung (section 8's) | FL + ESO |", "|---|---|---|---|---|"]
    for c in feasible:
        mg = c.get("margins")
        if mg:
            cells = [_margin(mg[k]["true"]) for k in ("fl", "fl_int", "fl_int_first", "fl_eso")]
            lines.append(f"| {c['condition']} | " + " | ".join(cells) + " |")
    lines.append("")
    lines += _generalisation(m.get("generalisation"))
    lines += ["**The goal** (one learned row better than FL + PI at no more peak voltage under every feasible "
              "condition):", ""]
    for key, g in m["goal"].items():
        said = "met" if g["met"] else ("not met: missed under " + ", ".join(g["conditions_missed"]))
        if g.get("not_trained"):
            said += f" (not trained under {', '.join(g['not_trained'])})"
        lines.append(f"- {LABELS[key]}: {said}" + (f" (met under {', '.join(g['conditions_met'])})"
                                                   if g["conditions_met"] and not g["met"] else ""))
    return lines + [""]


def _cell(c: dict) -> str:
    r, pk, v = c["rmse_steady"], c["max_abs_voltage"], c["vs_pi"]
    return f"{shown(*r, '{:.4f}')}<br>{shown(*pk, '{:.1f}')} V<br>{v['verdict']}"


def _generalisation(g) -> list[str]:
    """The generalisation matrix (trained under X, scored under Y) of every learned row, with the
    tally on and off its diagonal."""
    if not g:
        return ["**Generalisation** (trained under X, scored under Y): not measured yet: `python -m "
                "experiments.matched --matrix-only`.", ""]
    conds = g["conditions"]
    lines = ["**Generalisation** (trained under the row's condition X, scored under the column's Y; issue 34's "
             "matrix). Each cell: steady RMSE (rad), the mean over seeds of each seed's mean over Y's "
             f"{g['runs']} initial conditions [95 % bootstrap interval over the seeds]; peak voltage (V, the same); "
             "and the verdict against FL + PI designed for Y by the criterion above (all seeds below / above its "
             "mean). The diagonal is the matched table's learned row. The hybrid keeps the PI gains designed for X.",
             ""]
    for v, rows in g["cells"].items():
        if not any(rows.values()):
            continue
        lines += [f"*{LABELS[v]}*", "", "| trained under \\ scored under | " + " | ".join(c["label"] for c in conds)
                  + " |", "|---" * (len(conds) + 1) + "|"]
        on, off = [0, 0], [0, 0]
        for x in conds:
            row = rows.get(x["key"], {})
            if not row:
                lines.append(f"| trained under {x['label']} | " + " | ".join("not trained" for _ in conds) + " |")
                continue
            cells = []
            for y in conds:
                c = row.get(y["key"])
                cells.append(_cell(c) if c else "")
                if c:
                    tally = on if x["key"] == y["key"] else off
                    tally[0] += c["vs_pi"]["verdict"] == "better"
                    tally[1] += 1
            lines.append(f"| trained under {x['label']} | " + " | ".join(cells) + " |")
        pi = g["fl_int"]
        lines.append("| FL + PI (designed for Y) | " + " | ".join(
            f"{pi[y['key']]['rmse_steady']:.4f}<br>{pi[y['key']]['max_abs_voltage']:.1f} V" for y in conds) + " |")
        lines += ["", f"{LABELS[v]} is better than FL + PI in {on[0]} of {on[1]} matched cells (the diagonal) and in "
                      f"{off[0]} of {off[1]} mismatched ones (trained under another condition).", ""]
    return lines
