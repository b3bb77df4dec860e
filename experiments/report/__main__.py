"""`python -m experiments.report`: render experiments/REPORT.md from experiments/results/*.json."""

from experiments import paths
from experiments.report import document

document.write(document.load())
print(f"[report] wrote {paths.REPORT}", flush=True)
