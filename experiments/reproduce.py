"""Reproduce the paper's experiments (section 4) and the studies around them: `make reproduce`, that
is `python -m experiments.reproduce [--reuse]` from the repository root.

1. The trainings of the paper study and of the control study (experiments/studies.py PAPER and
   CONTROL; what each is for is said there), each distinct one once, in this process through
   aerojax.api (experiments/launch.py), into experiments/runs/NAME.
2. The analysis (experiments/analysis.py: the readings table, the claims judged with censored
   convergence on training returns and on the evaluations, the collapse diagnosis and remedies,
   the slope x lr study, Fig. 4/5 analogues, the robustness table and the controller comparison)
   and the control study's measurements (experiments/control_study.py, results.json's "control"
   and results/control.json): experiments/results/results.json and the figures.
3. experiments/REPORT.md, rendered from the JSON (experiments/report/), with section 7 from
   results/sensitivity.json (`make sensitivity` is not rerun here).

`--reuse` skips a training whose output directory is complete and was trained with exactly the
configuration and runs asked for (its config.json); the report then states the time the training
took when it ran.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

from aerojax import api
from experiments import analysis, control_study, controllers, launch, paths, studies
from experiments.report import document


def machine() -> str:
    """The CPU this ran on, as every figure must say: model, AMX or not, cores."""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
        model = next(line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name"))
        amx = " with AMX" if "amx_tile" in text else ""
    except (OSError, StopIteration):
        model, amx = "unknown CPU", ""
    return f"{model}{amx}, {os.cpu_count()} cores"


def _log(line: str) -> None:
    print(f"[reproduce] {line}", flush=True)


def main(argv=None) -> int:
    """Train, analyse, write results.json and control.json, render REPORT.md."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reuse", action="store_true", help="reuse complete training outputs in experiments/runs")
    args = p.parse_args(argv)
    (seeds,) = {t.seeds for t in studies.PAPER}  # the paper study's seeds per setting (5)
    # The trainings and the analysis share this process. Every core is a CPU device (api.setup()),
    # as in the `python -m aerojax.sweep` process each training used to run in: a training shards
    # over at most one device per run. The analysis used to run after api.setup(devices=1); it
    # evaluates with vmap on the default device (aerojax/evaluate shards nothing), so its numbers do
    # not depend on the device count (checked: every controller's evaluation and a training episode
    # are bit-identical with 1 and 8 devices). No process boundary is needed.
    api.setup()
    timing = launch.train_all(studies.PAPER + studies.CONTROL, paths.RUNS, args.reuse, log=_log)
    paths.RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    doc = analysis.analyse(paths.RUNS, paths.RESULTS, seeds)
    doc["control"] = control_study.analyse(paths.RUNS, controllers.CONDITIONS)
    (paths.RESULTS / "control.json").write_text(json.dumps(doc["control"], indent=1))
    analysis_s = time.perf_counter() - t0
    doc["timing"] = {"train_s": timing, "analysis_s": analysis_s, "total_s": sum(timing.values()) + analysis_s}
    doc["machine"] = machine()
    doc["date"] = time.strftime("%Y-%m-%d")
    (paths.RESULTS / "results.json").write_text(json.dumps(doc, indent=1))
    document.write(document.with_sensitivity(doc))  # section 7 stays: `make sensitivity` is not rerun here
    _log(f"wrote {paths.RESULTS}/results.json, figures and {paths.REPORT} in {doc['timing']['total_s'] / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
