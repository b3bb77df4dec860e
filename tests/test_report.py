"""experiments/REPORT.md is generated from experiments/results/results.json, never typed by hand."""

import json
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import report  # noqa: E402

RESULTS = ROOT / "experiments" / "results" / "results.json"


def test_committed_report_is_rendered_from_the_committed_json():
    doc = report.load()  # results.json, and results/sensitivity.json of `make sensitivity`
    assert (ROOT / "experiments" / "REPORT.md").read_text() == report.render(doc)


def test_committed_figures_exist():
    for name in report.FIGURES:
        assert (ROOT / "experiments" / "results" / f"{name}.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_sensitivity_study_runs_end_to_end_on_a_short_budget(tmp_path):
    """experiments/sensitivity.py: the 135-run grid in one program (20 episodes of 20 s here, the
    group size given: no calibration run), the analysis, the figure and its REPORT section; the
    committed REPORT.md is not touched (--results elsewhere)."""
    import sensitivity

    before = (ROOT / "experiments" / "REPORT.md").read_text()
    assert sensitivity.main(["--out", str(tmp_path / "runs"), "--results", str(tmp_path / "res"), "--",
                             "--episodes", "20", "--chunk", "20", "--eval-every", "20", "--window", "20",
                             "--patience", "20", "--no-progress", "--group", "16", "--duration", "20"]) == 0
    assert (ROOT / "experiments" / "REPORT.md").read_text() == before
    doc = json.loads((tmp_path / "res" / "sensitivity.json").read_text())
    assert len(doc["runs"]) == 135 and len(doc["settings"]) == 27
    assert {(r["gamma"], r["gae_beta"], r["lr"]) for r in doc["runs"]} == {
        (g, b, lr) for g in sensitivity.GAMMAS for b in sensitivity.BETAS for lr in sensitivity.LRS}
    assert sum("vs_paper" not in s for s in doc["settings"]) == 3  # the paper's setting, once per lr
    assert (tmp_path / "res" / "sensitivity.png").stat().st_size > 10_000
    section = "\n".join(report._sensitivity({"sensitivity": doc}))
    assert "## 7. Sensitivity" in section and section.count("| 0.0001 |") == 9
