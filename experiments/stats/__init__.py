"""The statistics of the experiments, pure functions over per-seed (or per-run) numbers: the
lowest layer of experiments/ (it imports numpy and aerojax.metrics, nothing else of aerojax and
nothing of experiments/).

- intervals: percentile bootstrap intervals of a mean, paired comparisons over shared seeds,
  the paired ratio of the sensitivity study, median and range;
- exact: the exact binomial (Clopper-Pearson) interval and Fisher's exact test, for small counts;
- collapse: what a collapsed seed is (its last evaluation worse than FL's), its onset, and the
  counts of collapsed seeds with their exact intervals;
- verdicts: the three-valued verdict of a claim and the tests a verdict's wording uses (a value
  near its threshold, a summary that does not vary).
"""
