"""REPORT.md sections 8-12, the control study's (experiments/control_study.py): rendered from
results.json's "control" (doc["control"]). Every table says what its numbers vary over; every
verdict follows a criterion printed before it."""

from __future__ import annotations

import math

from experiments.stats.exact import clopper_pearson, clopper_pearson_counts, counts_consistent, sign_test

RUNS = 100
"""Initial conditions per controller in the transient study (control_study.transient_and_stability's
`runs`; control.json does not record it, the section's text states it)."""
SETTLED = ("settled_5", "settled_2")
"""The 0/1 transient metrics (a run settled in the band or not), shown as fractions of runs."""

NAMES = {"fl": "FL", "fl_int": "FL + PI on eta", "fl_oracle": "FL, true model", "fl_lam": "FL, lambda retuned",
         "fl_smc": "FL + SMC", "fl_eso": "FL + ESO", "fl_rl": "FL + RL"}


def _m(c, fmt="{:.4f}") -> str:
    """median [min, max]."""
    if c is None or any(not math.isfinite(x) for x in c):
        return "-"
    return f"{fmt.format(c[0])} [{fmt.format(c[1])}, {fmt.format(c[2])}]"


def _below(r: dict) -> str:
    """'k of n (p = ...)': seeds whose RL - PI is below 0, with the exact sign test (stats.exact)."""
    per = r.get("rl_minus_pi_per_seed")
    if not per:
        return "-"
    t = sign_test(per)
    return f"{t['negative']} of {len(per)} (p = {t['p']:.3g})"


def _classical(c) -> list[str]:
    """Section 8: the classical answers and FL + RL against FL + PI per condition."""
    rows = c["classical"]
    order = ["fl", "fl_oracle", "fl_lam", "fl_int", "fl_smc", "fl_eso", "fl_rl"]
    lines = ["## 8. The classical answers: integral action, the true model, a retuned lambda", "",
             "Steady RMS tracking error (rad, t >= 10 s): median [min, max] over the 100 initial conditions "
             "(FL + RL: over its 5 seeds x 100 conditions; REINFORCE-with-baseline, lr 1e-4, 20,000 episodes, "
             "trained on Table 1's plant). Every classical design follows a rule written in aerojax/baselines.py "
             "before any evaluation: FL + PI on eta has both poles of the eta loop at 5 rad/s (k_p = 7 1/s, "
             "k_i = 25 1/s^2 for lambda = 3 at 10 Hz, conditional integration at a voltage limit); the oracle is "
             "(4) with the true plant as its model (FL with the true model; not a floor: FL + RL and FL + PI go "
             "below it on the paper's set-up); the retuned lambda is the best of 1 to 16 1/s on 16 design runs whose "
             "RMS voltage stays within +10 % of FL's.", "",
             "This table is the generalisation row, not the comparison to deploy by: the learned compensator is "
             "trained under Table 1 only and scored under every condition (trained under one condition, evaluated "
             "under the others); section 5b trains it under each condition and has the whole matrix. "
             + ("The PI's rule checks the margins of its sampled loop with the condition's rate filter (gains per "
                "condition below); an infeasible condition (its reference needs more than its voltage limit, "
                "aerojax.feasibility) is marked and left out of the tally. Effort is in the table after this one."
                if any("feasibility" in r for r in rows) else
                "This control.json predates the PI's rule that checks its sampled loop (under \"sensor, "
                "difference\" that PI is unstable: aerojax/margins.py), the feasibility flags and the effort "
                "columns: `python -m experiments.control_study` regenerates it."), "",
             "| condition | " + " | ".join(NAMES[k] for k in order) + " |", "|---" * (len(order) + 1) + "|"]
    for r in rows:
        lam = r["designs"].get("fl_lam", {}).get("lam")
        cells = [_m(r["rmse_steady"].get(k)) + (f" (lambda {lam:g})" if k == "fl_lam" and lam else "") for k in order]
        lines.append(f"| {r['condition']} | " + " | ".join(cells) + " |")
    lines += _effort(rows)
    lines += ["", "**FL + RL against FL + PI.** Criterion: " + c["criteria"]["classical"] + ".", "",
              "Beside it, how many seeds have RL below PI, with the exact two-sided sign test's p: with "
              f"{_rl_seeds(c)} seeds its smallest p is {2 * 0.5 ** _rl_seeds(c):.4f} (all seeds agree), so the verdicts "
              "are orderings of the learned compensators against the one PI design, not differences significant at "
              "the 5 % level (PI's value does not depend on the seed: the interval varies over the learned "
              "compensators only).", "",
              "| condition | RL - PI, steady RMSE (rad) [paired 95 % bootstrap over seeds] | seeds with RL < PI (sign test "
              "p) | RL / PI | verdict |", "|---|---|---|---|---|"]
    for r in rows:
        d = r["rl_minus_pi"]
        verdict = r["verdict"] if _feasible(r) else f"infeasible ({r['verdict']}; not tallied)"
        lines.append(f"| {r['condition']} | {d[0]:+.4f} [{d[1]:+.4f}, {d[2]:+.4f}] | {_below(r)} | "
                     f"{r['rl_over_pi']:.2f} | {verdict} |")
    tallied = [r for r in rows if _feasible(r)]
    n_rl = sum(r["verdict"] == "FL + RL better" for r in tallied)
    n_pi = sum(r["verdict"] == "FL + PI better" for r in tallied)
    n_none = len(tallied) - n_rl - n_pi
    rest = f", and not distinguishable under {n_none}" if n_none else " (no condition undecided)"
    better = [r["condition"] for r in tallied if r["verdict"] == "FL + RL better"]
    left = len(rows) - len(tallied)
    lines += ["", f"In short: trained on Table 1 alone, FL + RL is better than one line of classical control "
                  f"(integral action on eta) under {n_rl} of {len(tallied)} feasible conditions "
                  f"({'; '.join(better) or 'none'}), worse under {n_pi}{rest}"
                  + (f"; {left} infeasible condition{'s' if left > 1 else ''} left out" if left else "") + ".", ""]
    return lines


def _feasible(r: dict) -> bool:
    """Whether a condition of section 8 is feasible (a control.json without the flag: assumed so)."""
    return r.get("feasibility", {}).get("feasible", True)


EFFORT = (("rms_voltage", "{:.1f}"), ("max_abs_voltage", "{:.1f}"), ("rms_voltage_increment", "{:.2f}"))


def _effort(rows) -> list[str]:
    """Section 8's effort: per condition and controller RMS V / peak V / RMS dV, mean [95 % bootstrap
    interval] (classical: over the 100 initial conditions; FL + RL: over its seeds' means), with the
    condition's feasibility; nothing for a control.json without them."""
    if not all("effort" in r for r in rows):
        return []
    order = ["fl", "fl_oracle", "fl_lam", "fl_int", "fl_smc", "fl_eso", "fl_rl"]
    lines = ["", "Effort beside the accuracy above: RMS voltage (V) / peak voltage (V, each run's max |V|) / RMS "
                 "voltage increment (V per control period, the chatter), mean [95 % bootstrap interval over the 100 "
                 "initial conditions; FL + RL over its seeds' means]; the voltage the reference needs on the true "
                 "plant (aerojax.feasibility) against the condition's limit:", "",
             "| condition | needed / limit (V) | " + " | ".join(NAMES[k] for k in order) + " |",
             "|---" * (len(order) + 2) + "|"]
    for r in rows:
        f = r["feasibility"]
        lim = "none" if f["v_max"] is None else f"+-{f['v_max']:g}"
        need = f"{f['peak_voltage']:.1f} / {lim}" + ("" if f["feasible"] else " **infeasible**")
        cells = ["<br>".join(_mean_ci(r["effort"][k][m], fmt) for m, fmt in EFFORT) for k in order]
        lines.append(f"| {r['condition']} | {need} | " + " | ".join(cells) + " |")
    pi = [f"{r['condition']}: k_p {r['designs']['fl_int']['k_p']:.2f}, k_i {r['designs']['fl_int']['k_i']:.2f}"
          for r in rows if "k_p" in r["designs"].get("fl_int", {})]
    if pi:
        lines += ["", "FL + PI's gains per condition (1/s, 1/s^2): " + "; ".join(pi) + "."]
    return lines


def _mean_ci(c, fmt) -> str:
    return f"{fmt.format(c[0])} [{fmt.format(c[1])}, {fmt.format(c[2])}]"


def _rl_seeds(c) -> int:
    """FL + RL's seeds in the control study (its classical rows record them; 5 by the study's design)."""
    return next((r["seeds"] for r in c.get("classical", []) if "seeds" in r), 5)


def _settled(cell: dict, key: str, n: int) -> str:
    """A 0/1 metric as the fraction of n runs with its exact 95 % interval: from `KEY_count` ([k, n])
    when control.json has it; else from the stored median [min, max] when it fixes the count (all
    runs agree: k = 0 or n); else the counts it allows and the interval covering theirs."""
    if f"{key}_count" in cell:
        k, n = cell[f"{key}_count"]
        lo, hi = clopper_pearson(k, n)
        return f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k}/{n})"
    c = cell[key]
    if c is None or any(not math.isfinite(x) for x in c):
        return "-"
    ks = counts_consistent(*c, n)
    if ks is None:
        return f"{_m(c, '{:.2f}')} (not a 0/1 summary of {n} runs)"
    k_lo, k_hi = ks
    if k_lo == k_hi:
        lo, hi = clopper_pearson(k_lo, n)
        return f"{k_lo / n:.2f} [{lo:.2f}, {hi:.2f}] ({k_lo}/{n})"
    lo, hi = clopper_pearson_counts(k_lo, k_hi, n)
    return f"{k_lo}-{k_hi} of {n}, [{lo:.2f}, {hi:.2f}] (*count not stored*)"


def _transients(c) -> list[str]:
    """Section 9: transient metrics and the evidence for (16)-(18) per controller."""
    ts = c["transients_stability"]
    keys = [("overshoot", "overshoot (of |e0|)", "{:.3f}"), ("rise_time", "rise time (s)", "{:.2f}"),
            ("settling_time_5", "5 % settling (s)", "{:.2f}"), ("settled_5", "settled in 5 %", "{:.2f}"),
            ("settling_time_2", "2 % settling (s)", "{:.2f}"), ("settled_2", "settled in 2 %", "{:.2f}"),
            ("steady_band_entry", "steady band entry (s)", "{:.2f}"), ("peak_voltage", "peak |V| (V)", "{:.1f}")]
    seeds = _rl_seeds(c)
    lines = ["## 9. Transients and the evidence for (16)-(18)", "",
             f"From alpha(0) ~ U(pi/6, pi/3): median [min, max] over the {RUNS} initial conditions (FL + RL over "
             f"{seeds} seeds x {RUNS}). Definitions in aerojax/transients.py (a settling time is the episode's length "
             "when the band is never kept). *Settled in 5 % / 2 %*: the fraction of the runs that settled in the band, "
             f"with its exact (Clopper-Pearson) 95 % interval over the {RUNS} initial conditions (FL + RL: the "
             f"{seeds * RUNS} runs of its {seeds} seeds pooled, as if independent, which runs of one seed are not: read "
             "its interval as descriptive) and the count." + ("" if all(
                 f"{k}_count" in cell for res in ts.values() for cell in res.values() for k in SETTLED) else
                 " Where control.json holds only the median [min, max] of the 0/1 outcome and the runs disagree, the "
                 "count is not stored: the cell gives the counts that median and range allow and the interval that "
                 "covers the exact interval of each of them (marked *count not stored*; `python -m "
                 "experiments.control_study` writes the counts)."), ""]
    for cond, res in ts.items():
        have = [k for k in keys if all(k[0] in res[ctl] for ctl in res)]
        lines += [f"**{cond}**", "", "| controller | " + " | ".join(h for _, h, _ in have) + " |",
                  "|---" * (len(have) + 1) + "|"]
        lines += [f"| {NAMES.get(ctl, ctl)} | " + " | ".join(
            _settled(res[ctl], k, RUNS * (seeds if ctl == "fl_rl" else 1)) if k in SETTLED else _m(res[ctl][k], f)
            for k, _, f in have) + " |" for ctl in res]
        lines.append("")
    lines += ["The stability argument (16)-(18) bounds |eta| by epsilon / lambda where epsilon bounds "
              "d_tilde = d - d_hat. Along every evaluated run (t >= 10 s): epsilon = sup |d_tilde| (rad/s^2), the "
              "ratio sup |eta| lambda / epsilon (<= 1: |eta| stayed inside the bound), and the correlation of d_hat "
              "with the lumped disturbance d the controller faces (aerojax/stability.py; undefined for d_hat = 0).", ""]
    for cond, res in ts.items():
        lines += [f"**{cond}**", "", "| controller | epsilon (rad/s^2) | sup|eta| lambda / epsilon | fraction inside "
                  "epsilon/lambda | corr(d_hat, d) | RMS d_tilde (rad/s^2) |", "|---|---|---|---|---|---|"]
        for ctl, r in res.items():
            lines.append(f"| {NAMES.get(ctl, ctl)} | {_m(r.get('epsilon'), '{:.3f}')} | {_m(r.get('eta_bound_ratio'), '{:.2f}')} | "
                         f"{_m(r.get('inside_bound'), '{:.2f}')} | {_m(r.get('corr_d_hat_d'), '{:.2f}')} | "
                         f"{_m(r.get('d_tilde_rms_steady'), '{:.3f}')} |")
        lines.append("")
    return lines


def _robust(c) -> list[str]:
    """Section 10: robust-trained against nominal-trained compensators per spread S."""
    lines = ["## 10. Robust training", "",
             "REINFORCE-with-baseline at lr 1e-4, 5 seeds, 20,000 episodes, trained on Table 1's plant (nominal) or "
             "with each training episode's plant drawn within +-20 % of it (robust, `--param-spread 0.2`), in one "
             "program. Evaluated on 100 plants per spread S (the same plants for both): steady RMSE median "
             "[min, max] over plants of the seed-mean; robust - nominal per plant with its 95 % bootstrap interval "
             "over plants; the number of plants (of 100) on which each seed's compensator is worse than FL.", "",
             "| S | FL | nominal-trained | robust-trained | robust - nominal [95 % over plants] | worse than FL: nominal "
             "per seed | robust per seed |", "|---|---|---|---|---|---|---|"]
    for r in c["robust"]:
        d = r["robust_minus_nominal"]
        lines.append(f"| {r['param_spread']:.1f} | {_m(r['fl'])} | {_m(r['nominal'])} | {_m(r['robust'])} | "
                     f"{d[0]:+.4f} [{d[1]:+.4f}, {d[2]:+.4f}] | {r['worse_than_fl']['nominal']} | "
                     f"{r['worse_than_fl']['robust']} |")
    return lines + [""]


def _readings(c) -> list[str]:
    """Section 11: stop episodes of the literal rule under each reading of the reward's scale."""
    lines = ["## 11. The reward's scale and the literal stopping rule", "",
             "The paper's rule (window 400, patience 400, delta = 500 on each episode's G_0) under four readings of "
             "the reward (15); stop episodes per run (2 seeds; 5 for the rad/s reading, reproduce's `paper`). "
             "Criterion: " + c["criteria"]["readings"] + ".", "",
             "| reading | " + " | ".join(["baseline 1e-3", "baseline 1e-4", "baseline 1e-5", "reinforce 1e-3",
                                          "reinforce 1e-4", "reinforce 1e-5"]) + " | reproduces |", "|---" * 8 + "|"]
    for r in c["readings"]:
        if "missing" in r:
            lines.append(f"| {r['reading']} | not trained ({r['missing']}) |||||| - |")
            continue
        cells = [", ".join(f"{e:,}" for e in r["stops"].get(k, [])) or "-" for k in
                 ("baseline 0.001", "baseline 0.0001", "baseline 1e-05", "reinforce 0.001", "reinforce 0.0001",
                  "reinforce 1e-05")]
        lines.append(f"| {r['reading']} | " + " | ".join(cells) + f" | {'yes' if r['reproduces'] else 'no'} |")
    return lines + [""]


def _sampling(c) -> list[str]:
    """Section 12: steady RMSE at control periods 0.05, 0.1 and 0.2 s."""
    lines = ["## 12. The sampling period", "",
             "Steady RMSE (rad) at control periods 0.05, 0.1 and 0.2 s (the plant integrated at 100 Hz): median "
             "[min, max] over 100 initial conditions; FL + RL trained at that period (3 seeds at 0.05 and 0.2 s, "
             "5 at 0.1 s), over seeds x conditions. FL + PI's gains follow its rule at each period.", "",
             "| control period (s) | FL | FL + PI (k_p, k_i) | FL + RL |", "|---|---|---|---|"]
    for r in c["sampling"]:
        g = r["fl_int_gains"]
        lines.append(f"| {r['control_dt']:g} | {_m(r['fl'])} | {_m(r['fl_int'])} ({g['k_p']:g}, {g['k_i']:g}) | "
                     f"{_m(r['fl_rl'])} |")
    return lines + [""]


def sections(doc: dict) -> list[str]:
    """The control study's sections, or a line saying it has not run."""
    c = doc.get("control")
    if not c:
        return ["## 8. The control study", "", "Not run yet (`python -m experiments.control_study`).", ""]
    t = c.get("timing_s", {})
    out = _classical(c) + _transients(c) + _robust(c) + _readings(c) + _sampling(c)
    spent = ", ".join(f"{k} {v:.0f} s" for k, v in t.items() if isinstance(v, (int, float)))
    return out + [f"Measured in: {spent} (evaluations; the trainings' times are in the timing table).", ""]
