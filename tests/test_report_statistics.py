"""The statistics behind experiments/REPORT.md, on hand-built numbers: exact binomial intervals and
Fisher's test (experiments/stats/exact.py, stats/collapse.py), the paired claim helper and the
verdict logic (experiments/stats/intervals.py, stats/verdicts.py, experiments/report/), the
plateau convergence and the 20-seed collapse count (experiments/analysis.py), and the report's new
sections on a results.json that has the new keys."""

import copy
import json
import math
import pathlib
import types

import numpy as np
import pytest

from experiments.report import claims, document
from experiments.report.text import counts_ci, shown
from experiments.stats import collapse, exact, intervals, verdicts


# ------------------------------------------------------------------ exact counts

@pytest.mark.parametrize("k, n, lo, hi", [(0, 5, 0.0, 0.522), (3, 5, 0.147, 0.947), (5, 5, 0.478, 1.0),
                                          (2, 5, 0.053, 0.853), (0, 20, 0.0, 0.168), (10, 20, 0.272, 0.728)])
def test_clopper_pearson_known_values(k, n, lo, hi):
    got = exact.clopper_pearson(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-4)


def test_clopper_pearson_closed_forms_and_symmetry():
    a = 0.025
    assert exact.clopper_pearson(0, 5)[1] == pytest.approx(1 - a ** (1 / 5), abs=1e-12)
    assert exact.clopper_pearson(5, 5)[0] == pytest.approx(a ** (1 / 5), abs=1e-12)
    for n in (5, 20):
        for k in range(n + 1):
            lo, hi = exact.clopper_pearson(k, n)
            lo2, hi2 = exact.clopper_pearson(n - k, n)
            assert (lo, hi) == pytest.approx((1 - hi2, 1 - lo2), abs=1e-12)
            assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_clopper_pearson_against_the_beta_quantiles():
    stats = pytest.importorskip("scipy.stats")
    for k, n in [(1, 5), (3, 5), (4, 20), (17, 20), (7, 30)]:
        lo, hi = exact.clopper_pearson(k, n)
        assert lo == pytest.approx(stats.beta.ppf(0.025, k, n - k + 1), abs=1e-9)
        assert hi == pytest.approx(stats.beta.ppf(0.975, k + 1, n - k), abs=1e-9)


def test_clopper_pearson_rejects_impossible_counts():
    for k, n in [(6, 5), (-1, 5), (1, 0), (1.5, 5)]:
        with pytest.raises(ValueError):
            exact.clopper_pearson(k, n)
    assert exact.clopper_pearson(np.int64(3), np.int64(5)) == exact.clopper_pearson(3, 5)


def test_fisher_exact_known_values():
    assert exact.fisher_exact(3, 5, 0, 5) == pytest.approx(42 / 252)  # 0.167
    assert exact.fisher_exact(3, 5, 0, 5) == pytest.approx(0.167, abs=5e-4)
    assert exact.fisher_exact(0, 5, 3, 5) == exact.fisher_exact(3, 5, 0, 5)
    assert exact.fisher_exact(4, 5, 0, 5) == pytest.approx(12 / 252)  # the first below 0.05 with 5 seeds
    assert exact.fisher_exact(5, 5, 0, 5) == pytest.approx(2 / 252)
    assert exact.fisher_exact(2, 5, 2, 5) == pytest.approx(1.0)
    assert exact.fisher_exact(0, 5, 0, 5) == pytest.approx(1.0)


def test_fisher_exact_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    for k1, n1, k2, n2 in [(3, 5, 0, 5), (12, 20, 3, 20), (7, 20, 5, 20), (1, 4, 9, 11), (0, 20, 6, 20)]:
        want = stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="two-sided")[1]
        assert exact.fisher_exact(k1, n1, k2, n2) == pytest.approx(want, rel=1e-9)


def test_collapse_counts():
    out = collapse.collapse_counts({"V(s)": [True] * 3 + [False] * 2, "V(s, t)": [False] * 5})
    v = out["variants"]
    assert (v["V(s)"]["collapsed"], v["V(s)"]["seeds"], v["V(s, t)"]["collapsed"]) == (3, 5, 0)
    assert v["V(s)"]["ci"] == pytest.approx([0.147, 0.947], abs=5e-4)
    assert v["V(s, t)"]["ci"] == pytest.approx([0.0, 0.522], abs=5e-4)
    assert out["fisher_p"] == pytest.approx(42 / 252)
    assert "last deterministic evaluation" in out["definition"]
    assert collapse.collapse_counts({"one": [True, False]})["fisher_p"] is None


def test_collapsed_and_onset():
    ev = np.array([0.06, 0.01, 0.002, 0.003, 0.07, 0.9])
    assert collapse.collapsed(ev) and collapse.onset(ev, np.arange(6) * 100) == 400
    assert not collapse.collapsed(np.array([0.06, 0.01, 0.002, 0.003]))


# ------------------------------------------------------------------ paired comparisons and verdicts

def test_paired_order_sees_a_difference_that_unpaired_intervals_hide():
    """Seeds differ a lot from each other, the two settings very little, always in the same direction."""
    b = np.array([-300.0, -200.0, -120.0, -80.0, -50.0])
    a = b + np.array([4.0, 5.0, 6.0, 5.0, 4.5])  # a is higher at every seed
    _, alo, ahi = intervals.boot(a)
    _, blo, bhi = intervals.boot(b)
    assert alo < bhi and blo < ahi  # the unpaired intervals overlap
    word, (d, lo, hi) = intervals.paired_order(a, b)
    assert word == "higher" and d == pytest.approx(4.9) and 0 < lo <= hi
    assert intervals.paired_order(b, a)[0] == "lower"
    mixed = b + np.array([5.0, -5.0, 4.0, -4.0, 0.5])
    assert intervals.paired_order(mixed, b)[0] == "not distinguishable"


def test_paired_aligns_by_seed():
    a = {"seeds": [0, 1, 2], "x": [10.0, 11.0, 12.0]}
    b = {"seeds": [2, 0, 1], "x": [2.0, 0.0, 1.0]}
    assert intervals.paired(a, b, "x") == ([10.0, 11.0, 12.0], [0.0, 1.0, 2.0])
    assert intervals.paired({"x": [1, 2]}, {"x": [3, 4]}, "x") == ([1, 2], [3, 4])
    with pytest.raises(ValueError):
        intervals.paired({"x": [1, 2]}, {"x": [3]}, "x")


def test_verdicts_are_three_valued():
    assert verdicts.verdict([True, True]) == "reproduced"
    assert verdicts.verdict([False, False]) == "not reproduced"
    assert verdicts.verdict([True, False]) == "partly"
    assert verdicts.verdict([True, False, None]) == "partly"  # decided whatever the missing part is
    assert verdicts.verdict([True, None]) == "not judged yet"
    assert verdicts.verdict([False, None]) == "not judged yet (at most partly)"


def test_constant_and_near():
    assert verdicts.constant(0.06, 0.06, 0.06)
    assert verdicts.constant(0.0034878006, 0.0034878006, 0.0034878007)  # float32 rounding
    assert not verdicts.constant(0.0826, 0.0811, 0.0842)
    assert verdicts.constant(0.06, 0.05, 0.07, flag=True)
    assert verdicts.near(0.1014, 0.10) and verdicts.near(0.0995, 0.10) and not verdicts.near(0.12, 0.10)
    assert shown(0.06, 0.06, 0.06) == "0.0600 (constant)"
    assert shown(0.07191, 0.07190, 0.07192) == "0.0719 (interval within +-5e-05)"
    assert shown(0.0826, 0.0811, 0.0842) == "0.0826 [0.0811, 0.0842]"
    assert counts_ci([True, True, True, False, False]) == "3/5 [0.15, 0.95]"


# ------------------------------------------------------------------ analysis helpers

@pytest.fixture(scope="module")
def analysis():
    from experiments import analysis  # experiments/analysis.py (imports the evaluation stack)

    return analysis


def _training(ev, budget=20000, every=100):
    ep = np.arange(0, budget + 1, every)
    return {"h": {"eval_steady_rmse": np.atleast_2d(ev), "eval_episode": ep},
            "cfg": types.SimpleNamespace(episodes=budget)}


def test_plateau_convergence(analysis):
    ep = np.arange(0, 20001, 100).astype(float)
    fl = 0.06
    fast = np.where(ep < 1000, fl * (1 - ep / 1000), 0.0) + 0.003  # settles at episode 1,000
    assert analysis.plateau(_training(fast), 0) == 1000
    # improves in proportion to the cumulative lr e - e^2 / (2B): never settles while the lr is up
    prog = (ep - ep ** 2 / 40000) / 10000
    slow = fl * (1 - 0.95 * prog)
    assert analysis.plateau(_training(slow), 0) is None
    from aerojax import curves

    assert curves.convergence_episode(-slow[1:] * 1000, width=5, final=10) is not None  # the old one fires
    collapsed = np.where(ep < 8000, 0.003, 0.9)
    collapsed[0] = fl
    assert analysis.plateau(_training(collapsed), 0) is None


def test_last_evals_scatter_leaves_out_collapsed_runs(analysis):
    ep = np.arange(0, 2001, 100)
    ev = np.tile(np.where(ep == 0, 0.06, 0.003), (3, 1))
    ev[1, -10:] = 0.003 + 0.0006 * np.tile([1.0, -1.0], 5)  # cut +-0.01 around 0.95
    ev[2, -5:] = 0.9  # collapsed
    t = {"runs": [{}] * 3, "h": {"eval_steady_rmse": ev, "eval_episode": ep}}
    sc = analysis.last_evals_scatter(t)
    assert sc["runs"] == 2 and sc["median"] == pytest.approx(0.5 * np.std(np.tile([0.01, -0.01], 5), ddof=1))
    assert sc["max"] == pytest.approx(np.std(np.tile([0.01, -0.01], 5), ddof=1))


def test_collapse_seeds_counts_both_variants(tmp_path, analysis, fake_training):
    fake_training(tmp_path / "vs", [True] * 3 + [False] * 2)
    fake_training(tmp_path / "vst", [False] * 5, critic_time=True)
    out = analysis.collapse_seeds(tmp_path / "vs", tmp_path / "vst")
    v = out["variants"]
    assert (v["V(s)"]["collapsed"], v["V(s, t)"]["collapsed"]) == (3, 0)
    assert v["V(s)"]["ci"] == pytest.approx([0.147, 0.947], abs=5e-4)
    assert out["fisher_p"] == pytest.approx(42 / 252) and out["missing"] == []
    assert (v["V(s)"]["critic_time"], v["V(s, t)"]["critic_time"]) == (False, True)
    assert [p["onset_episode"] for p in v["V(s)"]["per_seed"]] == [1500, 1500, 1500, None, None]
    one = analysis.collapse_seeds(tmp_path / "vs", tmp_path / "absent")
    assert one["fisher_p"] is None and one["missing"] == [str(tmp_path / "absent")]
    assert analysis.collapse_seeds(tmp_path / "a", tmp_path / "b") is None
    json.dumps(out)  # plain JSON types


# ------------------------------------------------------------------ the report on a results.json with the new keys

OLD = pathlib.Path(__file__).parent / "data" / "results_before_bootstrap.json"
"""A results.json written by the analysis before the bootstrap intervals and the plateau criterion
(the one committed with them): render must keep working on it, and the fake new keys below are
built on its numbers."""


def _old_doc() -> dict:
    return document.with_sensitivity(json.loads(OLD.read_text()))


def _new_doc():
    doc = copy.deepcopy(_old_doc())
    doc["intervals"] = {"method": "percentile bootstrap"}
    doc["plateau"] = {"band_fraction_of_fl": 0.05, "final_evaluations": 10, "min_lr_fraction": 0.25,
                      "last_evals_cut_std": {"median": 0.004, "max": 0.012, "runs": 27}}
    plateaus = {("baseline", 1e-3): [None, None, 900, 1200, None], ("baseline", 1e-4): [800, 1500, 900, 800, 1100],
                ("baseline", 1e-5): [4000, 4400, 5200, 4100, 4800], ("reinforce", 1e-3): [2000, 2500, 1800, 2100, 1900],
                ("reinforce", 1e-4): [2400, 2700, 3100, 2100, 1800], ("reinforce", 1e-5): [None] * 5}
    for row in doc["trainings"]["full"]["settings"]:
        row["seeds"] = list(range(5))
        row["plateau_eval"] = plateaus[(row["algo"], row["lr"])]
        row["plateau_eval_rmst"] = float(np.mean([20000 if x is None else x for x in row["plateau_eval"]]))
        row["plateau_start_eval"] = row["plateau_eval"]  # the new analysis's gate-free starts (none after 15,000)
    dg = doc["collapse"]["diagnosis"]
    onsets = {d["seed"]: d["onset_episode"] for d in dg if d["collapsed"]}
    for d in dg:
        d["before"]["episodes"] = [1, 1000]
        d["matched"] = [dict(d["last"], onset_seed=s, episodes=[e - 999, e], lr_fraction=1 - e / 20000)
                        for s, e in onsets.items() if s != d["seed"]]
    doc["collapse"]["seeds20"] = collapse.collapse_counts({"V(s)": [True] * 12 + [False] * 8,
                                                           "V(s, t)": [True] * 2 + [False] * 18})
    doc["collapse"]["seeds20"].update(lr=1e-3, missing=[])
    for name, v in doc["collapse"]["seeds20"]["variants"].items():
        v["per_seed"] = [{"seed": k, "collapsed": k < v["collapsed"], "onset_episode": 5000 if k < v["collapsed"] else None,
                          "final_eval_rmse": 0.01} for k in range(v["seeds"])]
    for row in doc["param_robustness"]:
        m = row["fl_rl_rmse_steady"][0]
        row["fl_rl_per_seed"] = {"rmse_steady": [m * f for f in (0.9, 0.95, 1.0, 1.05, 1.1)],
                                 "rms_voltage": [row["fl_rl_rms_voltage"][0]] * 5}
    return doc


def test_render_with_the_new_keys():
    doc = _new_doc()
    text = document.render(doc)
    cl = {c[0][:2]: c for c in claims.claims(doc)}
    # claim 1: lower final return at 1e-3 (3 seeds collapse), so at most partly; faster everywhere else
    assert cl["1."][2] == "partly"
    assert "paired difference" in cl["1."][3] and "(faster;" in cl["1."][3]
    assert "baseline faster in all 5 seeds, sign test p = 0.0625" in cl["1."][3]
    assert cl["2."][2] == "reproduced" and cl["3."][2] == "reproduced"
    assert cl["4."][2] == "partly" and "hinges on the 10 % threshold by a hair" in cl["4."][3]
    assert "at 11 % it would be 'reproduced'" in cl["4."][3]
    assert cl["6."][2] == "partly" and "Student-t" not in cl["6."][3]
    assert "not in this results.json" not in text.split("## 1.")[0]
    assert "| V(s) | 20 | 12 | 0.60 [0.36, 0.81] | 7/15 [0.21, 0.73]" in text  # seeds 5-19: the fresh ones
    # the paired test on the 15 seeds no exploratory run used: 7 collapse with V(s) only, none with V(s, t) only
    assert "on the 15 fresh seeds, exact McNemar p = 0.0156: 7 seeds collapse with V(s) only, 0 with V(s, t) only" in text
    assert "the critic's input matters, V(s, t) collapsing in fewer seeds" in text
    assert "at seed 0's onset" in text and "(3 against 2 seeds: a description, not a test)" in text
    assert "[95 % bootstrap CI over seeds]" in text and "predates" not in text
    assert "last 10 evaluations: median 0.004, largest 0.012" in text


def test_render_says_what_an_older_json_lacks():
    text = document.render(_old_doc())
    assert "Missing: this results.json has no 20-seed collapse study" in text
    assert "evaluation convergence by the plateau criterion: not in this results.json" in text
    assert "no window matched in episode in this results.json" in text
    assert "+280.2" not in text and "[-18.56, 2.23]" not in text  # the Student-t intervals the reviewer found
    assert "0.0600 [0.0600, 0.0600]" not in text and "0.0600 (constant)" in text
    for line in text.splitlines():
        if line.startswith(("| REINFORCE | ", "| REINFORCE-with-baseline | ")) and "[" in line:  # training tables
            cells = line.split("|")
            lo_hi = cells[4].split("[")[1].rstrip("] ").split(",")
            assert all(float(x) <= 0 for x in lo_hi)  # a return interval never leaves the returns' range


def test_report_control_sections_are_appended(monkeypatch):
    fake = types.SimpleNamespace(sections=lambda doc: ["## 99. A control section", "", "body", ""])
    monkeypatch.setattr(document, "report_control", fake)
    assert "## 99. A control section\n\nbody\n" in document.render(document.load())
    monkeypatch.setattr(document, "report_control", None)
    assert "## 99." not in document.render(document.load())


def test_sensitivity_ratio_is_paired():
    base = np.array([0.002, 0.004, 0.008, 0.016, 0.032])
    m, lo, hi = intervals.ratio_ci(base * 0.9, base)
    assert m == pytest.approx(0.9) and lo == pytest.approx(0.9) and hi == pytest.approx(0.9)
    m, lo, hi = intervals.ratio_ci(base * np.array([0.8, 0.9, 1.0, 0.85, 0.95]), base)
    assert math.exp(np.mean(np.log([0.8, 0.9, 1.0, 0.85, 0.95]))) == pytest.approx(m) and hi <= 1.0
