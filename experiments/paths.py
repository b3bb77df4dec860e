"""Where the experiments keep their files: the trainings in experiments/runs/NAME (not
committed), the measurements and figures in experiments/results/, the report in
experiments/REPORT.md."""

from __future__ import annotations

import pathlib

HERE = pathlib.Path(__file__).resolve().parent
RUNS = HERE / "runs"
RESULTS = HERE / "results"
REPORT = HERE / "REPORT.md"
