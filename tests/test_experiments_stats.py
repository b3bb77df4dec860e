"""Issue 34's statistics of the experiments: the exact paired tests (McNemar, sign, permutation)
against scipy, the counts a stored median [min, max] of a 0/1 value allows, the bounds of every
stored quantity (no interval in experiments/results/*.json leaves its quantity's bound), the
sensitivity study's intervals recomputed from its per-seed values, claim 3 at three learning-rate
gates and the settled fractions of section 9."""

import copy
import itertools
import json
import math
import pathlib

import numpy as np
import pytest

from experiments.report import claims, document
from experiments.report import control as report_control
from experiments.report import sensitivity as report_sensitivity
from experiments.stats import bounds, exact

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
OLD = pathlib.Path(__file__).parent / "data" / "results_before_bootstrap.json"


# ------------------------------------------------------------------ exact paired tests

def test_mcnemar_known_values_and_floor():
    assert exact.mcnemar(4, 0) == pytest.approx(2 / 16)  # the 5-seed collapse contrast: 0.125
    assert exact.mcnemar(0, 4) == exact.mcnemar(4, 0)
    assert exact.mcnemar(5, 0) == pytest.approx(0.0625) == exact.smallest_sign_p(5)  # 5 seeds never reach 0.05
    assert exact.mcnemar(0, 0) == 1.0 and exact.mcnemar(3, 3) == 1.0
    assert exact.mcnemar(8, 0) == pytest.approx(2 / 256)
    assert exact.smallest_sign_p(5) > 0.05 > exact.smallest_sign_p(6)
    with pytest.raises(ValueError):
        exact.mcnemar(-1, 2)
    m = exact.mcnemar_flags([True, True, False, True, False], [False, True, False, False, True])
    assert (m["pairs"], m["both"], m["a_only"], m["b_only"], m["neither"]) == (5, 1, 2, 1, 1)
    assert m["p"] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        exact.mcnemar_flags([True], [True, False])


def test_paired_tests_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    for b, c in [(4, 0), (7, 2), (12, 3), (0, 9), (5, 5), (1, 30)]:
        assert exact.mcnemar(b, c) == pytest.approx(stats.binomtest(b, b + c, 0.5).pvalue, rel=1e-12)
    rng = np.random.default_rng(3)
    for n in (5, 8, 11):
        d = rng.normal(0.3, 1.0, n)
        t = exact.sign_test(d)
        want = stats.binomtest(int((d > 0).sum()), n, 0.5).pvalue
        assert t["p"] == pytest.approx(want, rel=1e-12) and t["positive"] + t["negative"] == n
        res = stats.permutation_test((d,), np.mean, permutation_type="samples", n_resamples=np.inf,
                                     alternative="two-sided")
        assert exact.permutation_paired(d) == pytest.approx(res.pvalue, rel=1e-9)


def test_sign_test_drops_ties_and_permutation_floor():
    t = exact.sign_test([0.0, 1.0, 2.0, -0.5, 3.0])
    assert (t["positive"], t["negative"], t["zero"]) == (3, 1, 1) and t["p"] == pytest.approx(0.625)
    assert exact.sign_test([0.0] * 5)["p"] == 1.0
    assert exact.permutation_paired([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(exact.smallest_sign_p(5))
    with pytest.raises(ValueError):
        exact.permutation_paired(np.ones(17))


def test_the_permutation_test_takes_a_mean_zero_up_to_rounding_as_zero():
    """Decimal differences that cancel: mean 0 up to rounding, so p = 1 (scipy.stats.permutation_test,
    whose tie tolerance is relative to the observed mean, gives 0.984 here: why it is not used)."""
    stats = pytest.importorskip("scipy.stats")
    d = [0.0, -0.1, -0.1, -0.1, -0.2, 0.2, 0.0, 0.1, -0.1, 0.3]
    assert abs(np.mean(d)) < 1e-15 and exact.permutation_paired(d) == 1.0
    res = stats.permutation_test((np.array(d),), np.mean, permutation_type="samples", vectorized=True,
                                 n_resamples=np.inf, alternative="two-sided")
    assert res.pvalue < 0.99
    assert exact.permutation_paired([2.0]) == 1.0 and exact.permutation_paired([]) == 1.0


def test_counts_a_median_and_range_allow():
    # numpy's median of 100 values of 0/1: 0 up to 49 ones, 0.5 at 50, 1 from 51
    assert exact.counts_consistent(0.0, 0.0, 1.0, 100) == (1, 49)
    assert exact.counts_consistent(1.0, 0.0, 1.0, 100) == (51, 99)
    assert exact.counts_consistent(0.5, 0.0, 1.0, 100) == (50, 50)
    assert exact.counts_consistent(1.0, 1.0, 1.0, 500) == (500, 500)
    assert exact.counts_consistent(0.0, 0.0, 0.0, 7) == (0, 0)
    assert exact.counts_consistent(0.3, 0.0, 1.0, 5) is None  # not a summary of 0/1 values
    for n in (5, 6, 100):
        for k in range(n + 1):  # every count is recovered as a range that holds it
            v = np.r_[np.zeros(n - k), np.ones(k)]
            lo, hi = exact.counts_consistent(np.median(v), v.min(), v.max(), n)
            assert lo <= k <= hi


def test_the_interval_of_a_range_of_counts_covers_each_counts_interval():
    lo, hi = exact.clopper_pearson_counts(1, 49, 100)
    for k in range(1, 50):
        a, b = exact.clopper_pearson(k, 100)
        assert lo <= a and b <= hi
    assert (lo, hi) == (exact.clopper_pearson(1, 100)[0], exact.clopper_pearson(49, 100)[1])


# ------------------------------------------------------------------ bounds of every stored interval

def _results_files():
    files = sorted(RESULTS.glob("*.json"))
    assert {"results.json", "control.json", "sensitivity.json"} <= {f.name for f in files}
    return files


@pytest.mark.parametrize("path", _results_files(), ids=lambda p: p.name)
def test_no_interval_in_the_results_crosses_its_bound(path):
    """Every number under a bounded quantity's key (RMSE, times, voltages, episodes >= 0; fractions
    in [0, 1]; returns <= 0; cuts <= 1; correlations in [-1, 1]), intervals' ends included."""
    doc = json.loads(path.read_text())
    assert bounds.crossings(doc) == []
    assert bounds.crossing_intervals(doc) == []


def test_the_bound_check_looks_at_the_intervals_it_must():
    sens = json.loads((RESULTS / "sensitivity.json").read_text())
    found = {(p.split(".")[-1], q) for p, q, _, _ in bounds.intervals(sens)}
    assert {("rmse_ci", "rmse"), ("eval_return_sum_ci", "eval_return_sum"), ("vs_paper", "vs_paper")} <= found
    res = json.loads((RESULTS / "results.json").read_text())
    qs = {q for _, q, _, _ in bounds.intervals(res)}
    assert {"final_return", "rmse_steady", "rms_voltage", "saturation_fraction", "fraction"} <= qs
    # one interval moved below 0 is found, under whichever convention it is stored
    bad = copy.deepcopy(sens)
    bad["settings"][2]["rmse_ci"][1] = -0.004
    assert [c[0] for c in bounds.crossings(bad)] == ["settings[2].rmse_ci[1]"]
    bad = copy.deepcopy(res)
    bad["evaluation"]["full"]["per_seed"][0]["fl_rl"]["ci95"]["saturation_fraction"][1] = 1.2
    bad["collapse"]["seeds20"]["variants"]["V(s)"]["ci"][0] = -0.1
    bad["trainings"]["full"]["settings"][0]["final_return_ci"][2] = 3.0
    assert len(bounds.crossings(bad)) == 3


def test_the_bound_check_finds_the_old_student_t_intervals():
    """The results.json written before the bootstrap: its t intervals of the final return reach above 0."""
    old = json.loads(OLD.read_text())
    crossed = bounds.crossing_intervals(old)
    assert crossed and all(q in ("final_return", "final_eval_cut") for _, q, _, _, _ in crossed)


def test_bounds_by_name():
    assert bounds.bound("rmse_steady") == (0.0, math.inf) and bounds.bound("settled_5") == (0.0, 1.0)
    assert bounds.bound("final_return") == (-math.inf, 0.0) and bounds.bound("final_eval_cut")[1] == 1.0
    assert bounds.bound("rl_minus_pi") == (-math.inf, math.inf)  # a difference has no bound
    assert bounds.bound("cut90_episode") == (0.0, math.inf) and bounds.bound("return_std") == (0.0, math.inf)
    assert bounds.bound("k_p") is None and bounds.bound("fisher_p") == (0.0, 1.0)
    assert bounds.quantity("eval_return_sum_ci") == "eval_return_sum"


# ------------------------------------------------------------------ the sensitivity study's intervals

@pytest.fixture(scope="module")
def sensitivity():
    from experiments import sensitivity  # imports aerojax.api

    return sensitivity


def _same(a, b, path="doc"):
    """a == b, floats to 1e-12 relative: numpy's vectorised float64 exp and log (the bootstrap's log
    ratios) pick their SIMD code by processor and differ in the last bit between them (measured: one
    value of sensitivity.json, 1.321045897943485 against ...847, on an AMD EPYC with AVX512-VP2INTERSECT);
    every other difference, of a key, a length, a type or a value, is one."""
    if isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0), f"{path}: {a!r} != {b!r}"
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), f"{path}: keys {sorted(a.keys() ^ b.keys())}"
        for k in a:
            _same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{path}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


def test_the_committed_sensitivity_json_is_what_with_intervals_writes(sensitivity):
    doc = json.loads((RESULTS / "sensitivity.json").read_text())
    assert doc["intervals"]["method"] == "percentile bootstrap" and doc["intervals"]["seed"] == 0
    _same(json.loads(json.dumps(sensitivity.with_intervals(doc))), doc)  # recomputing changes nothing
    with pytest.raises(AssertionError, match="rmse"):  # a change beyond the last bits is one
        _same(sensitivity.with_intervals({**doc, "runs": [{**r, "rmse": r["rmse"] * 1.001} for r in doc["runs"]]}), doc)


def test_with_intervals_recomputes_from_the_per_seed_values(sensitivity):
    """A setting whose 5 seeds include one far-off (bimodal RMSE): the old Student-t interval went below
    0; the bootstrap one stays within the per-seed values, and vs_paper pairs by seed."""
    rows, runs = [], []
    vals = {0.999: [0.004, 0.82, 0.008, 0.002, 0.006], 0.99: [0.002, 0.003, 0.004, 0.001, 0.003]}
    for g, v in vals.items():
        rows.append({"lr": 1e-3, "gamma": g, "gae_beta": 0.98, "rmse": v, "rmse_ci": [0.17, 0.36, -0.28, 0.62]})
        runs += [{"lr": 1e-3, "gamma": g, "gae_beta": 0.98, "seed": s, "rmse": x, "eval_return_sum": -1000 * x}
                 for s, x in zip([3, 0, 4, 1, 2], v)]  # stored out of seed order
    doc = {"grid": {"paper": {"gamma": 0.999, "gae_beta": 0.98}, "seeds": 5}, "runs": runs, "settings": rows}
    out = sensitivity.with_intervals(doc)
    bad, good = out["settings"]
    assert bad["rmse_ci"][0] == pytest.approx(np.mean(vals[0.999]))
    assert min(vals[0.999]) <= bad["rmse_ci"][1] <= bad["rmse_ci"][2] <= max(vals[0.999])
    assert bad["eval_return_sum_ci"][2] <= 0.0 and "vs_paper" not in bad  # the paper's own setting
    ratios = np.array(vals[0.99]) / np.array(vals[0.999])
    assert good["vs_paper"][0] == pytest.approx(np.exp(np.mean(np.log(ratios))))
    assert good["vs_paper_signs"] == {"positive": 0, "negative": 5, "zero": 0, "p": pytest.approx(0.0625)}
    assert bounds.crossings(out) == [] and bounds.crossings(doc) != []
    with pytest.raises(ValueError, match="no runs"):
        sensitivity.with_intervals({**doc, "runs": runs[:5]})


def test_from_results_rewrites_only_the_intervals(tmp_path, sensitivity):
    doc = json.loads((RESULTS / "sensitivity.json").read_text())
    old = copy.deepcopy(doc)
    for r in old["settings"]:  # as the file was before: Student-t [mean, std, lo, hi], no signs
        r["rmse_ci"] = [r["rmse_ci"][0], 0.0, -1.0, 1.0]
        r.pop("vs_paper_signs", None)
    old.pop("intervals")
    (tmp_path / "sensitivity.json").write_text(json.dumps(old))
    assert sensitivity.main(["--from-results", "--results", str(tmp_path)]) == 0
    _same(json.loads((tmp_path / "sensitivity.json").read_text()), doc)


def test_section_7_flags_only_settings_whose_seeds_all_agree():
    sv = json.loads((RESULTS / "sensitivity.json").read_text())
    text = "\n".join(report_sensitivity.section({"sensitivity": sv}))
    assert "significantly" not in text.lower().replace("no comparison of 5 seeds can be significant", "")
    for r in sv["settings"]:
        sg = r.get("vs_paper_signs")
        if sg is None:
            continue
        row = next(line for line in text.splitlines()
                   if line.startswith(f"| {r['lr']:g} | {r['gamma']} | {r['gae_beta']} |"))
        flagged = "**lower**" in row or "**higher**" in row
        assert flagged == (sg["positive"] in (0, 5) and sg["zero"] == 0)
    assert "smallest p with 5 seeds is 0.0625" in text


# ------------------------------------------------------------------ claim 3 at three gates

def _claim3(doc):
    return next(c for c in claims.claims(doc) if c[0].startswith("3."))


def test_claim_3_at_the_three_gates_on_the_committed_results():
    doc = document.load()
    row = next(r for r in doc["trainings"]["full"]["settings"] if r["algo"] == "reinforce" and r["lr"] == 1e-5)
    starts = [p for p in row["plateau_eval"]]
    verdicts = {g: claims.verdict(claims.late_at_gate(row, g, 0.25, 20000, 15000)) for g in claims.GATES}
    # every seed's plateau starts between 13,000 (the 35 % gate's limit) and 15,000 (the 25 % gate's)
    assert all(p is not None and 13000 < p <= 15000 for p in starts)
    assert verdicts == {0.15: "not reproduced", 0.25: "not reproduced", 0.35: "reproduced"}
    _, _, v, ev = _claim3(doc)
    assert v == "not reproduced (sensitive to the gate)" and "**the verdict is sensitive to the gate**" in ev


def test_late_at_gate_from_stored_and_gate_free_plateaus():
    stored = {"plateau_eval": [13400, None, 9000]}
    assert claims.late_at_gate(stored, 0.25, 0.25, 20000, 15000) == [False, True, False]
    assert claims.late_at_gate(stored, 0.35, 0.25, 20000, 15000) == [True, True, False]
    # below the stored gate a seed without a plateau might have one starting at 15,000: undecided
    assert claims.late_at_gate(stored, 0.15, 0.25, 20000, 15000) == [False, None, False]
    assert claims.late_at_gate(stored, 0.15, 0.25, 20000, 14000) == [False, True, False]  # a hidden one starts >= 15,000
    free = {"plateau_eval": [13400, None, 9000], "plateau_start_eval": [13400, 16000, 9000]}
    assert claims.late_at_gate(free, 0.15, 0.25, 20000, 15000) == [False, True, False]
    assert claims.late_at_gate(free, 0.15, 0.25, 20000, 16000) == [False, False, False]


def test_claim_3_is_not_flagged_when_the_gates_agree():
    doc = copy.deepcopy(document.load())
    row = next(r for r in doc["trainings"]["full"]["settings"] if r["algo"] == "reinforce" and r["lr"] == 1e-5)
    row["plateau_eval"] = [8000, 9000, 8500, 7000, 9900]
    _, _, v, ev = _claim3(doc)
    assert v == "not reproduced" and "sensitive" not in ev
    row["plateau_eval"] = [None] * 5
    row["plateau_start_eval"] = [None] * 5
    assert _claim3(doc)[2] == "reproduced"
    del row["plateau_start_eval"]
    assert _claim3(doc)[2] == "reproduced (undecided at the 15 % gate)"


# ------------------------------------------------------------------ settled fractions (section 9)

def test_settled_cells_are_fractions_with_exact_intervals():
    assert report_control._settled({"settled_5": [1.0, 1.0, 1.0]}, "settled_5", 100) == "1.00 [0.96, 1.00] (100/100)"
    assert report_control._settled({"settled_5": [0.0, 0.0, 0.0]}, "settled_5", 500) == "0.00 [0.00, 0.01] (0/500)"
    assert report_control._settled({"settled_2": [0.0, 0.0, 1.0]}, "settled_2", 100) == \
        "1-49 of 100, [0.00, 0.59] (*count not stored*)"
    assert report_control._settled({"settled_2": [0.0, 0.0, 1.0], "settled_2_count": [7, 100]}, "settled_2", 100) == \
        "0.07 [0.03, 0.14] (7/100)"


def test_section_9_shows_no_median_of_a_0_1_value():
    text = "\n".join(report_control.sections(document.load()))
    s9 = text.split("## 9.")[1].split("The stability argument")[0]
    rows = [line.split(" | ") for line in s9.splitlines() if line.startswith("| FL")]
    assert rows
    header = next(line for line in s9.splitlines() if line.startswith("| controller"))
    cols = [i for i, h in enumerate(header.split(" | ")) if h.startswith("settled")]
    assert len(cols) == 2
    for r in rows:
        for i in cols:
            assert "/" in r[i] or "count not stored" in r[i], r[i]


def test_itertools_is_what_the_permutation_test_enumerates():
    """The sign flips the permutation test counts are every assignment (checked by brute force)."""
    d = [0.5, -1.0, 2.0, 0.25]
    obs = abs(sum(d))
    hits = sum(abs(sum(s * x for s, x in zip(signs, d))) >= obs - 1e-12 for signs in itertools.product((1, -1), repeat=4))
    assert exact.permutation_paired(d) == pytest.approx(hits / 16)
