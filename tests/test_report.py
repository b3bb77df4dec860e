"""experiments/REPORT.md is generated from experiments/results/results.json, never typed by hand."""

import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import report  # noqa: E402

RESULTS = ROOT / "experiments" / "results" / "results.json"


def test_committed_report_is_rendered_from_the_committed_json():
    doc = json.loads(RESULTS.read_text())
    assert (ROOT / "experiments" / "REPORT.md").read_text() == report.render(doc)


def test_committed_figures_exist():
    for name in report.FIGURES:
        assert (ROOT / "experiments" / "results" / f"{name}.png").stat().st_size > 10_000
