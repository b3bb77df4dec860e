"""REPORT.md section 2: the training curves (Fig. 3 analogues) of both protocols."""

from __future__ import annotations

from experiments.report.text import NAMES, RERUN, SHORT, TITLES, ci3, eps, med_range
from experiments.stats.intervals import boot


def section(doc) -> list[str]:
    """Section 2: both protocols' tables and the full-horizon training's evaluations."""
    lines = ["## 2. Training curves (Fig. 3 analogues)", "",
             f"Both algorithms x lr {{1e-3, 1e-4, 1e-5}} x {doc['seeds']} seeds (seed s shares initial networks and "
             "initial conditions across settings). Curves: 100-episode moving average of G_0, mean over seeds, "
             "band from the worst to the best seed. Final return: mean G_0 of each seed's last 100 trained "
             "episodes (exploration on); final cut: of FL's steady error, the run's last deterministic "
             "evaluation.", ""]
    lines += _training(doc, "paper") + _training(doc, "full")
    return lines + ["Deterministic evaluations of the full-horizon training (steady RMSE, median over seeds):", "",
                    "![evaluations](results/eval_full.png)", ""]


def _training(doc, t) -> list[str]:
    """One protocol's table (`t`: paper or full): per setting episodes, final return, final cut, convergence."""
    conv = t == "full"
    n = doc["seeds"]
    lines = [f"### Training: {TITLES[t]}", "", f"![Fig. 3 analogue](results/fig3_{t}.png)", "",
             f"| algorithm | lr | episodes (per seed) | final return: mean [95 % bootstrap CI over the {n} seeds] | "
             f"final cut of FL's error: median (range over the {n} seeds) |"
             + (" episodes to evaluation convergence, plateau criterion (per seed; restricted mean, censored at "
                "the budget) | for comparison only, the old 90 % criterion: training curve; evaluations (restricted "
                "means) |" if conv else ""),
             "|---|---|---|---|---|" + ("---|---|" if conv else "")]
    for row in doc["trainings"][t]["settings"]:
        episodes = sorted(set(row["episodes"]))
        line = (f"| {NAMES[row['algo']]} | {row['lr']:g} | {', '.join(map(str, episodes))} | {ci3(boot(row['final_return']))} | "
                f"{med_range(row['final_eval_cut'])} |")
        if conv:
            pe = row.get("plateau_eval")
            line += (f" {eps(pe)}; {row['plateau_eval_rmst']:.0f} |" if pe is not None else
                     " not in this results.json |")
            line += f" {row['conv_train_rmst']:.0f}; {row['conv_eval_rmst']:.0f} |"
        lines.append(line)
    lines.append("")
    if conv and any("plateau_eval" not in row for row in doc["trainings"][t]["settings"]):
        lines += [f"The plateau convergence is not in this results.json (it was written before the criterion was "
                  f"added): {RERUN}. Per seed, the old criterion gave: " + "; ".join(
                      f"{SHORT[row['algo']]} {row['lr']:g} training curve {eps(row['conv_train'])}, evaluations "
                      f"{eps(row['conv_eval'])}" for row in doc["trainings"][t]["settings"]) + ".", ""]
    return lines
