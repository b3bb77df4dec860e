"""Render experiments/REPORT.md from experiments/results/results.json (never edited by hand).

`python experiments/report.py` re-renders REPORT.md from the committed JSON; tests/test_report.py
checks that the committed REPORT.md is exactly what this renders.
"""

from __future__ import annotations

import json
import pathlib

HERE = pathlib.Path(__file__).resolve().parent
LRS = (1e-3, 1e-4, 1e-5)
NAMES = {"baseline": "REINFORCE-with-baseline", "reinforce": "REINFORCE"}
TRAINING_TITLES = {"paper": "paper protocol (delta = 500)", "full": "full horizon (20,000 episodes, no stopping)"}


def _row(doc, training, algo, lr):
    return next(r for r in doc["trainings"][training]["settings"] if r["algo"] == algo and r["lr"] == lr)


def _ci(c, fmt="{:.1f}"):
    if c is None:
        return "n/a"
    m, _, lo, hi = c
    return f"{fmt.format(m)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def claims(doc) -> list[tuple[str, str, str]]:
    """(claim, verdict, evidence) for the five claims of the paper, computed from the results."""
    out = []
    full = "full"
    # 1: higher final return and faster convergence at all three learning rates
    higher, faster, ev = [], [], []
    for lr in LRS:
        b, r = _row(doc, full, "baseline", lr), _row(doc, full, "reinforce", lr)
        hb = b["final_return_ci"][2] > r["final_return_ci"][3]  # intervals separated, baseline above
        lower = b["final_return_ci"][3] < r["final_return_ci"][2]
        rel = "baseline higher, intervals separated" if hb else ("baseline lower, intervals separated" if lower
                                                                  else "intervals overlap")
        cb, cr = _mean(b["convergence_episode"]), _mean(r["convergence_episode"])
        fb = cb is not None and (cr is None or cb < cr)
        higher.append(hb)
        faster.append(fb)
        ev.append(f"lr {lr:g}: final return {b['final_return_ci'][0]:.1f} vs {r['final_return_ci'][0]:.1f}"
                  f" ({rel}); 90 % convergence at episode "
                  f"{'n/a' if cb is None else f'{cb:.0f}'} vs {'never' if cr is None else f'{cr:.0f}'}")
    n = sum(h and f for h, f in zip(higher, faster))
    verdict = "reproduced" if n == 3 else ("partly" if any(higher) or any(faster) else "not reproduced")
    out.append(("1. REINFORCE-with-baseline reaches a higher final return and converges faster than "
                "REINFORCE at all three learning rates", verdict, "; ".join(ev)))
    # 2: baseline at 1e-4 stable in about 2,500 episodes
    b = _row(doc, full, "baseline", 1e-4)
    c = _mean(b["convergence_episode"])
    ok = c is not None and 1250 <= c <= 5000
    r25, rfin = _mean(b["return_at"]["2500"]), b["final_return_ci"][0]
    out.append(("2. At lr 1e-4 the baseline variant is stable in about 2,500 episodes",
                "reproduced" if ok else "not reproduced",
                f"90 % convergence episode, mean over seeds: {'n/a' if c is None else f'{c:.0f}'} "
                f"(per seed {b['convergence_episode']}); counted as reproduced within a factor 2 of 2,500. "
                f"Smoothed return at 2,500: {r25:.1f}, final {rfin:.1f}: it keeps improving slowly"))
    # 3: REINFORCE at 1e-5 has not converged after 15,000 episodes
    r = _row(doc, full, "reinforce", 1e-5)
    late = [e is None or e > 15000 for e in r["convergence_episode"]]
    r15, r20 = _mean(r["return_at"].get("15000", [])), _mean(r["return_at"].get("20000", []))
    verdict = "reproduced" if all(late) else ("partly" if any(late) else "not reproduced")
    out.append(("3. REINFORCE at lr 1e-5 has not converged after 15,000 episodes", verdict,
                f"90 % convergence episode per seed {r['convergence_episode']} (None: no improvement); smoothed "
                f"return at 15,000 {r15:.1f}, at 20,000 {r20:.1f}"))
    # 4 and 5: evaluation with and without disturbance, for both trainings
    for key, claim in (("evaluation", "4. FL + compensator tracks better than FL alone, with similar control effort"),
                       ("robustness", "5. The compensator keeps its benefit under the injected disturbance "
                                      "without retraining")):
        parts, verdicts = [], []
        for t in ("paper", "full"):
            ev_ = doc["trainings"][t][key]
            seeds = ev_["per_seed"]
            better = [s["fl_rl"]["rmse_steady"] < s["fl"]["rmse_steady"] for s in seeds]
            effort = [abs(s["fl_rl"]["rms_voltage"] / s["fl"]["rms_voltage"] - 1) <= 0.1 for s in seeds]
            ratio = [s["fl_rl"]["rmse_steady"] / s["fl"]["rmse_steady"] for s in seeds]
            ok = all(better) and (key == "robustness" or all(effort))
            some = any(better)
            verdicts.append("reproduced" if ok else ("partly" if some else "not reproduced"))
            dv = _mean([s["fl_rl"]["rms_voltage"] / s["fl"]["rms_voltage"] - 1 for s in seeds]) * 100
            parts.append(f"{TRAINING_TITLES[t]}: steady RMS error of FL + RL / FL = "
                         f"{min(ratio):.2f} to {max(ratio):.2f} over {len(seeds)} seeds "
                         f"({sum(better)}/{len(seeds)} better), RMS voltage {dv:+.1f} %")
        v = verdicts[0] if verdicts[0] == verdicts[1] else "partly"
        out.append((claim, v, "; ".join(parts)))
    return out


def _conv(row) -> str:
    n = sum(c is not None for c in row["convergence_episode"])
    if n == 0:
        return "never (no seed improved)"
    txt = _ci(row["convergence_ci"], "{:.0f}") if n > 1 else f"{row['convergence_ci'][0]:.0f}"
    return txt if n == len(row["convergence_episode"]) else f"{txt} ({n} of {len(row['convergence_episode'])} seeds improved)"


def _collapse(doc) -> str:
    row = _row(doc, "full", "baseline", 1e-3)
    bad = [i for i, f in enumerate(row["final_return"]) if f < -1000]
    c = doc["collapse_check"]
    at2500 = ", ".join(f"{x:.0f}" for x in row["return_at"]["2500"])
    finals = ", ".join(f"{row['final_return'][i]:.0f}" for i in bad)
    return ("- **Late collapse of REINFORCE-with-baseline at lr 1e-3.** "
            f"{len(bad)} of {len(row['final_return'])} seeds first reach returns near the best of any setting "
            f"(smoothed return at 2,500: {at2500}) and then fall to a final return of {finals} without recovering. "
            f"The deterministic policy of seed {c['seed']} at the end outputs a mean |d_hat| of "
            f"{c['mean_abs_d_hat']:.2f} rad/s^2 (bound 10) and leaves a steady error of {c['rmse_steady']:.3f} rad "
            f"(FL alone: {c['fl_rmse_steady']:.3f}). Our reading: with a large step the mean is pushed deep into the "
            "saturated part of the bound mu = 10 tanh(raw / 10), where its gradient is small, and the normalised "
            "advantages (which always have unit scale, however small the real differences) keep pushing; vanilla "
            "REINFORCE at 1e-3 does not collapse in any seed. The paper's single run per setting would not show "
            "this; its claim 1 fails at 1e-3 for this reason.")


def _training_section(doc, t) -> list[str]:
    tr = doc["trainings"][t]
    conv = t == "full"  # over 800 episodes the convergence episode is not meaningful
    lines = [f"### Training: {TRAINING_TITLES[t]}", "", f"![Fig. 3 analogue](results/fig3_{t}.png)", "",
             "| algorithm | lr | episodes trained (per seed) | final return, mean [95 % CI] |"
             + (" 90 % convergence episode, mean [95 % CI] |" if conv else ""),
             "|---|---|---|---|" + ("---|" if conv else "")]
    for row in tr["settings"]:
        lines.append(f"| {NAMES[row['algo']]} | {row['lr']:g} | {', '.join(map(str, row['episodes']))} | "
                     f"{_ci(row['final_return_ci'])} |" + (f" {_conv(row)} |" if conv else ""))
    lines += ["", "Final return: mean return G_0 of each seed's last 100 trained episodes (exploration on). "
              "Convergence episode: first episode where the 100-episode moving average has covered 90 % of "
              "the way from its start to its final level (mean of the last 500 smoothed values).", ""]
    return lines


def _eval_section(doc, t, key) -> list[str]:
    ev = doc["trainings"][t][key]
    fig = "fig4" if key == "evaluation" else "fig5"
    what = "random initial conditions" if key == "evaluation" else "random initial conditions and injected disturbance"
    lines = [f"#### {TRAINING_TITLES[t]}, {what}", "", f"![{fig}](results/{fig}_{t}.png)", "",
             "| metric | FL alone (100 runs, mean [95 % CI]) | FL + RL, seed 0 (100 runs) | "
             "FL + RL across seeds (mean [95 % CI] of seed means) |", "|---|---|---|---|"]
    s0 = next(s for s in ev["per_seed"] if s["seed"] == 0)
    for m in ("rmse", "rmse_steady", "iae", "max_abs_error_steady", "rms_voltage", "max_abs_voltage"):
        fl = (s0["fl"][m], 0, *s0["fl"]["ci95"][m])
        rl = (s0["fl_rl"][m], 0, *s0["fl_rl"]["ci95"][m])
        lines.append(f"| {m} | {_ci(fl, '{:.4f}')} | {_ci(rl, '{:.4f}')} | {_ci(ev['fl_rl_across_seeds'][m], '{:.4f}')} |")
    lines += ["", "Per seed (rmse_steady in rad, rms_voltage in V): " + "; ".join(
        f"seed {s['seed']}: {s['fl_rl']['rmse_steady']:.4f} rad, {s['fl_rl']['rms_voltage']:.2f} V" for s in ev["per_seed"])
        + f" (FL alone: {s0['fl']['rmse_steady']:.4f} rad, {s0['fl']['rms_voltage']:.2f} V).", ""]
    return lines


def render(doc) -> str:
    t = doc["timing"]
    lines = ["# aerojax: reproduction of the paper's experiments", "",
             "Generated by `make reproduce` (experiments/reproduce.py) from experiments/results/results.json; "
             "do not edit by hand. Paper: Lima and Bessa, *Learning-based control of a single-DOF Aero system* "
             "(`../shared/paper.tex`, section 4).", "",
             f"Run on {doc['date']}, {doc['machine']}: training {t['train_paper_s'] / 60:.1f} min (paper protocol) + "
             f"{t['train_full_s'] / 60:.1f} min (full horizon), evaluation and analysis {t['analysis_s'] / 60:.1f} min; "
             f"`make reproduce` took {t['total_s'] / 60:.1f} min in all.", "",
             "## The claims", "", "| claim | verdict | our numbers |", "|---|---|---|"]
    for c, v, e in claims(doc):
        lines.append(f"| {c} | **{v}** | {e} |")
    best = max(r["final_return_ci"][0] for r in doc["trainings"]["full"]["settings"])
    diffs = [DIFFERENCES[0].replace("{best}", f"{best:.0f}")] + DIFFERENCES[1:]
    lines += ["", "## What differs from the paper, and why we think so", ""] + diffs + [_collapse(doc), ""]
    lines += ["## Training (Fig. 3 analogues)", "",
              f"Both algorithms x lr {{1e-3, 1e-4, 1e-5}} x {doc['seeds']} seeds (seed s shares initial networks and "
              "initial conditions across settings). Curves: 100-episode moving average of G_0, mean over seeds, "
              "band from the worst to the best seed.", ""]
    for name in ("paper", "full"):
        lines += _training_section(doc, name)
    lines += ["### Where the stopping rule would stop, by delta", "",
              "From the full-horizon returns (exact: a run is identical up to its stop). Window 400, patience 400; "
              "mean over seeds of the stop episode ('-' = never within 20,000 episodes).", "",
              "| algorithm | lr | " + " | ".join(f"delta {d:g}" for d in doc["deltas"]) + " |",
              "|---|---|" + "---|" * len(doc["deltas"])]
    for row in doc["trainings"]["full"]["settings"]:
        cells = []
        for d in doc["deltas"]:
            eps = row["stop_episode_by_delta"][str(d)]
            never = sum(e is None for e in eps)
            m = _mean(eps)
            cells.append("-" if m is None else f"{m:.0f}" + (f" ({never} never)" if never else ""))
        lines.append(f"| {NAMES[row['algo']]} | {row['lr']:g} | " + " | ".join(cells) + " |")
    lines += ["", "## Evaluation (Fig. 4 analogue) and robustness (Fig. 5 analogue)", "",
              "100 simulations, alpha(0) ~ U(pi/6, pi/3), alpha_dot(0) ~ U(-0.1, 0.1) (seed 0), nominal reference; "
              "FL alone vs FL + the deterministic compensator (Eq. (14)) of REINFORCE-with-baseline at lr 1e-4. "
              "Robustness: the same initial conditions plus d(t) = A_d [sin + cos + 0.2 sin cos](w_d t) with "
              "A_d ~ U(0.1, 0.5) rad/s^2, w_d ~ U(0.5, 2.0) rad/s per run, no retraining. Intervals over the 100 "
              "simulations are Student-t 95 % intervals of the mean; 'across seeds' is the interval over the 5 "
              "seed means. Figures: seed 0, mean +- 1 std over the 100 runs.", ""]
    for key in ("evaluation", "robustness"):
        for name in ("paper", "full"):
            lines += _eval_section(doc, name, key)
    lines += ["## Choices the paper leaves open", "", "| what | aerojax's choice |", "|---|---|"] + CHOICES + [""]
    return "\n".join(lines) + "\n"


DIFFERENCES = [
    "- **The stopping threshold.** With the reward (15) sampled at 10 Hz, G_0 (the discounted sum of Eq. (6)) lies between about -300 "
    "(untrained) and {best} (the best setting's final return), so no 400-episode window ever moves by a "
    "Wasserstein distance of delta = 500 and the literal rule "
    "stops every run at episode 800, the earliest it can (window + patience). The paper's Fig. 3 has runs "
    "going past 15,000 episodes, so its return scale must be larger than ours by one to two orders of "
    "magnitude (a reward summed at the 100 Hz plant rate, an undiscounted sum or a different time unit "
    "would each change it); the paper does not say. We therefore also trained every run for the full "
    "20,000 episodes and judge claims 1-3 on those curves; the delta table shows where the rule fires "
    "for thresholds that fit our scale.",
    "- **Single runs vs seeds.** The paper shows one run per curve; with 5 seeds the spread between seeds "
    "of one setting is often as large as the gap between settings (bands in the figures), so claims "
    "about orderings are judged on intervals, not on single curves.",
    "- **The disturbance is not observed.** The state s = (alpha, alpha_dot, alpha_d, alpha_d_dot) does "
    "not contain d(t) or its phase, and training never saw a disturbance, so the compensator can react to "
    "d(t) only through the state's response to it (the learned d_hat acts partly as extra state "
    "feedback). Its benefit survives (claim 5) but is a smaller fraction than without disturbance "
    "(compare the rmse_steady ratios of claims 4 and 5, and d_hat with d(t) in Fig. 5).",
]

CHOICES = [
    "| activation, input scaling | tanh hidden layers; no input scaling (the state is O(1) rad and rad/s) |",
    "| initialisation | orthogonal, gain sqrt 2; actor output gain 0.01 (initial d_hat ~ 0); log sigma = 0 (paper) |",
    "| bounded mean | mu = 10 tanh(raw / 10) in [-10, 10] rad/s^2 (paper's bound) |",
    "| critic output scale | V = 100 x network output; critic loss = Eq. (12) / 100^2 |",
    "| optimisers | one Adam per network, each after its own global-norm clip at 0.5; lr kappa (1 - u / 20,000) |",
    "| loss reduction | Eq. (11) summed over the 600 steps; weights normalised over the episode |",
    "| REINFORCE | Eq. (11) with normalised G_t; the critic's loss weight is 0 |",
    "| reward time | r_k = -abs(eta(t_{k+1})) ln(1 + t_{k+1}), t in seconds, at 10 Hz |",
    "| end of episode | the 60 s limit is terminal: V(s_T) = 0, G_T = 0 |",
    "| logged return | G_0, discounted with gamma = 0.999 (Eq. (6)) |",
    "| early stopping reading | improvement = mean rises and W1(current window, best window) >= delta; stop after "
    "patience episodes without one (aerojax/stopping.py) |",
    "| reference randomisation | A and omega uniform within +-20 % of pi/4 and pi/5, redrawn every 400 episodes |",
    "| disturbance ranges | A_d ~ U(0.1, 0.5) rad/s^2, w_d ~ U(0.5, 2.0) rad/s |",
    "| input saturation | none (as the paper; FL asks for up to about 40 V) |",
    "| evaluation | deterministic mean policy, initial conditions from seed 0, nominal reference |",
]


def write(doc) -> None:
    (HERE / "REPORT.md").write_text(render(doc))


if __name__ == "__main__":
    write(json.loads((HERE / "results" / "results.json").read_text()))
