"""Intervals that cannot mislead (aerojax.metrics): percentile bootstrap intervals respect the
bounds of bounded, bimodal data where Student-t intervals do not; paired differences; constant
metrics; determinism and coverage."""

import json

import numpy as np
import pytest

from aerojax import metrics, run
from aerojax.rundir import tables


def test_bimodal_rmse_t_interval_goes_negative_bootstrap_does_not():
    """Eight seeds near 3 mrad and two that failed near 60 mrad (RMSE >= 0)."""
    rng = np.random.default_rng(1)
    x = np.concatenate([0.003 + rng.uniform(-5e-4, 5e-4, 8), 0.06 + rng.uniform(-2e-3, 2e-3, 2)])
    _, _, t_lo, _ = metrics.mean_ci95(x)
    m, lo, hi = metrics.bootstrap_ci(x)
    assert t_lo < 0.0  # the Student-t interval claims a negative RMSE is plausible
    assert lo >= x.min() >= 0.0 and hi <= x.max() and lo <= m <= hi
    assert m == pytest.approx(np.mean(x))


def test_t975_is_the_exact_student_t_quantile():
    """scipy.stats.t.ppf against the closed forms at 1 and 2 degrees of freedom (Cauchy: tan(0.475 pi);
    (2p - 1) / sqrt(2 p (1 - p)) at p = 0.975) and the normal limit; the old fit beyond 30 degrees of
    freedom (1.96 + 2.4 / dof) was 2e-3 low at 31."""
    assert metrics.t975(1) == pytest.approx(np.tan(0.475 * np.pi), rel=1e-12)
    assert metrics.t975(2) == pytest.approx(0.95 / np.sqrt(2 * 0.975 * 0.025), rel=1e-12)
    assert metrics.t975(4) == pytest.approx(2.7764451051977934, rel=1e-12)
    assert metrics.t975(10 ** 7) == pytest.approx(1.959963984540054, rel=1e-6)
    assert metrics.t975(31) == pytest.approx(2.039513446396408, rel=1e-12)
    assert metrics.t975(31) - (1.96 + 2.4 / 31) > 2e-3
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="^dof: got"):
            metrics.t975(bad)


def test_cut_fraction_t_interval_exceeds_one_bootstrap_does_not():
    x = np.array([1.0] * 8 + [0.5, 0.55])  # cuts <= 1
    _, _, _, t_hi = metrics.mean_ci95(x)
    _, lo, hi = metrics.bootstrap_ci(x)
    assert t_hi > 1.0 and hi <= 1.0 and lo >= x.min()


def test_paired_difference_excludes_zero_where_unpaired_intervals_overlap():
    rng = np.random.default_rng(2)
    a = rng.normal(-100.0, 10.0, 20)  # plant/seed-to-plant variation shared by both
    b = a + 0.5 + rng.normal(0.0, 0.05, 20)  # b is consistently 0.5 higher on the same plants
    _, a_lo, a_hi = metrics.bootstrap_ci(a)
    _, b_lo, b_hi = metrics.bootstrap_ci(b)
    assert a_lo < b_hi and b_lo < a_hi  # the unpaired intervals overlap
    d, lo, hi = metrics.paired_diff_ci(a, b)
    assert d == pytest.approx(np.mean(a - b)) and lo <= d <= hi < 0.0
    with pytest.raises(ValueError, match=r"^b: got 19 values; expected"):
        metrics.paired_diff_ci(a, b[:-1])


def test_summarise_marks_a_constant_metric_and_is_json():
    doc = metrics.summarise({"const": np.full(50, 0.1), "var": np.linspace(0.0, 1.0, 50)})
    assert doc["constant"] == {"const": True, "var": False}
    assert doc["ci95"]["const"] == [doc["const"], doc["const"]] and doc["std"]["const"] < 1e-15
    lo, hi = doc["ci95"]["var"]
    assert 0.0 <= lo < doc["var"] < hi <= 1.0
    assert doc["median"]["var"] == pytest.approx(0.5) and doc["range"]["var"] == [0.0, 1.0]
    assert doc["runs"] == 50 and len(doc["per_run"]["var"]) == 50
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc  # plain floats and bools
    nan = metrics.summarise({"m": np.array([1.0, np.nan, 2.0])})  # a failed run is not dropped
    assert np.isnan(nan["m"]) and np.isnan(nan["ci95"]["m"]).all() and nan["constant"]["m"] is False


def test_bootstrap_is_deterministic_and_covers_about_95_percent():
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, 30)
    assert metrics.bootstrap_ci(x, seed=7) == metrics.bootstrap_ci(x, seed=7)
    assert metrics.bootstrap_ci(x, seed=7) != metrics.bootstrap_ci(x, seed=8)
    covered = 0
    for i in range(200):
        _, lo, hi = metrics.bootstrap_ci(rng.normal(0.0, 1.0, 30), n_boot=2000, seed=i)
        covered += lo <= 0.0 <= hi
    assert 0.88 <= covered / 200 <= 0.99


def test_bootstrap_edge_cases(monkeypatch):
    assert metrics.bootstrap_ci([0.25]) == (0.25, 0.25, 0.25)
    assert metrics.bootstrap_ci([np.nan, 0.25, np.nan]) == (0.25, 0.25, 0.25)  # NaNs dropped
    assert np.isnan(metrics.bootstrap_ci([])).all() and np.isnan(metrics.bootstrap_ci([np.nan])).all()
    m, lo, hi = metrics.bootstrap_ci([1.0, 2.0, 3.0, 10.0], stat=np.median)
    assert m == 2.5 and 1.0 <= lo <= m <= hi <= 10.0
    x = np.random.default_rng(4).exponential(1.0, 500)
    whole = metrics.bootstrap_ci(x, n_boot=4000)
    monkeypatch.setattr(metrics, "BOOT_CHUNK", 1000)  # resampled in chunks of 2 rows: the same interval, up to noise
    chunked = metrics.bootstrap_ci(x, n_boot=4000)
    np.testing.assert_allclose(chunked, whole, atol=0.02)
    with pytest.raises(ValueError, match=r"^level: got 95; expected"):
        metrics.bootstrap_ci(x, level=95)


def test_settings_table_intervals_are_bootstrap_over_seeds():
    cfg = run.TrainConfig()
    rmse = [0.003, 0.0031, 0.0029, 0.0032, 0.06]  # one failed seed of five
    ret = [-20.0, -21.0, -19.5, -20.5, -300.0]  # returns <= 0
    summaries = [{"algo": "baseline", "lr": 1e-3, "seed": i, "final_mean_return": g, "final_eval_steady_rmse": e}
                 for i, (g, e) in enumerate(zip(ret, rmse))]
    summaries.append({"algo": "reinforce", "lr": 1e-3, "seed": 0, "final_mean_return": -50.0,
                      "final_eval_steady_rmse": 0.01})
    rows = {r["algo"]: r for r in tables.settings_table(summaries, cfg)}
    b = rows["baseline"]
    assert metrics.mean_ci95(np.array(rmse))[2] < 0 and metrics.mean_ci95(np.array(ret))[3] > 0  # what t claimed
    assert min(rmse) <= b["eval_ci95_lo"] <= b["final_eval_steady_rmse"] <= b["eval_ci95_hi"] <= max(rmse)
    assert min(ret) <= b["return_ci95_lo"] <= b["final_mean_return"] <= b["return_ci95_hi"] <= max(ret) < 0
    one = rows["reinforce"]  # one seed: the value itself
    assert (one["return_ci95_lo"], one["return_ci95_hi"], one["eval_ci95_lo"]) == (-50.0, -50.0, 0.01)
    assert set(tables.SUMMARY_COLUMNS) <= set(b)
