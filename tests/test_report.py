"""experiments/REPORT.md is generated from experiments/results/results.json, never typed by hand."""

import json
import pathlib

import pytest

from experiments.report import document
from experiments.report import sensitivity as sensitivity_section

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results" / "results.json"


def test_committed_report_is_rendered_from_the_committed_json():
    doc = document.load()  # results.json, and results/sensitivity.json of `make sensitivity`
    assert (ROOT / "experiments" / "REPORT.md").read_text() == document.render(doc)


def test_committed_figures_exist():
    for name in document.FIGURES:
        assert (ROOT / "experiments" / "results" / f"{name}.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_sensitivity_study_runs_end_to_end_on_a_short_budget(tmp_path):
    """experiments/sensitivity.py: the 135-run grid in one program (20 episodes of 20 s here, the
    group size given: no calibration run), the analysis, the figure and its REPORT section; the
    committed REPORT.md is not touched (--results elsewhere)."""
    from experiments import sensitivity

    before = (ROOT / "experiments" / "REPORT.md").read_text()
    assert sensitivity.main(["--out", str(tmp_path / "runs"), "--results", str(tmp_path / "res"), "--set",
                             "episodes=20", "chunk=20", "eval_every=20", "stop.window=20", "stop.patience=20",
                             "host.progress=false", "host.group=16", "spec.duration=20"]) == 0
    assert (ROOT / "experiments" / "REPORT.md").read_text() == before
    doc = json.loads((tmp_path / "res" / "sensitivity.json").read_text())
    assert len(doc["runs"]) == 135 and len(doc["settings"]) == 27
    assert {(r["gamma"], r["gae_beta"], r["lr"]) for r in doc["runs"]} == {
        (g, b, lr) for g in sensitivity.GAMMAS for b in sensitivity.BETAS for lr in sensitivity.LRS}
    assert sum("vs_paper" not in s for s in doc["settings"]) == 3  # the paper's setting, once per lr
    assert (tmp_path / "res" / "sensitivity.png").stat().st_size > 10_000
    section = "\n".join(sensitivity_section.section({"sensitivity": doc}))
    assert "## 7. Sensitivity" in section and section.count("| 0.0001 |") == 9
