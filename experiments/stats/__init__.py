"""The statistics of the experiments, pure functions over per-seed (or per-run) numbers: the
lowest layer of experiments/ (it imports numpy, scipy.stats and aerojax.metrics, nothing else of
aerojax and nothing of experiments/).

- intervals: percentile bootstrap intervals of a mean, paired comparisons over shared seeds,
  the paired ratio of the sensitivity study, median and range;
- exact: the exact binomial (Clopper-Pearson) interval, Fisher's exact test of two counts on
  different seeds, and the exact paired tests for arms on the same seeds (McNemar for 0/1
  outcomes, the sign test and the paired permutation test for differences; with 5 pairs none
  gives p below 0.0625), from scipy.stats but the permutation test; the counts a stored median
  [min, max] of a 0/1 value allows;
- collapse: what a collapsed seed is (its last evaluation worse than FL's), its onset, and the
  counts of collapsed seeds with their exact intervals, paired by seed where the arms share them;
- bounds: the bound of every quantity the results files hold (RMSE, times, voltages >= 0,
  fractions in [0, 1], returns <= 0, cuts <= 1) and the check that no stored number leaves it;
- verdicts: the three-valued verdict of a claim and the tests a verdict's wording uses (a value
  near its threshold, a summary that does not vary).
"""
