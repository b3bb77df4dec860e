"""REPORT.md, rendered from experiments/results/results.json (and results/sensitivity.json when
`make sensitivity` has run); never edited by hand. Render only: it reads the JSON and writes
REPORT.md, nothing else (`python -m experiments.report`; tests/test_report.py checks that the
committed REPORT.md is exactly what it renders from the committed JSON).

One module per section, in the report's order (document.render assembles them): claims (the
claims table and the definitions), readings (1), training (2), collapse (3), robustness (4),
controllers (5), slope (6), sensitivity (7), evaluation (Fig. 4 and 5 analogues), control (the
control study, 8-12), choices (the choices the paper leaves open); text: how every section writes
names, numbers and intervals.

Statistics (experiments/stats/, the only computation here besides formatting). Every interval
says what it varies over (seeds, plants, initial conditions). Intervals over seeds are computed
here, from the per-seed values results.json holds, as 95 % percentile bootstrap intervals of the
mean (aerojax.metrics.bootstrap_ci; 10,000 resamples, seed 0), and two settings that share seeds
(seed s of both starts from the same networks and sees the same conditions) are compared by the
paired interval of their per-seed differences (aerojax.metrics.paired_diff_ci), never by two
overlapping intervals. Verdicts follow the criteria printed before them (stats.verdicts).
Bounded or bimodal per-seed quantities (the cut, <= 1, with collapsed seeds far below) are shown
as median and range. A quantity that does not vary over what an interval would vary over is said
to be constant instead of getting an interval. Fractions (collapsed seeds, runs that settled) get
exact Clopper-Pearson intervals; two arms on the same seeds are compared by exact paired tests
(McNemar for collapsed or not, the sign test for per-seed differences), two counts on different
seeds by Fisher's exact test (stats.exact). *Significant* is written only where such a stated
test gives p < 0.05; with 5 paired seeds none can (its smallest p is 0.0625), so the report says
how many seeds agree in sign. Claim 3 is judged at learning-rate gates of 15, 25 and 35 % and
flagged where the verdicts differ. No stored interval leaves its quantity's bound
(stats.bounds, tested over every results file). Intervals over
evaluation runs come from the analysis (aerojax.metrics.summarise); in a results.json without the
`intervals` key (written before the analysis used the bootstrap) they are Student-t ones and the
report says so. Keys the analysis adds (plateau convergence, matched collapse windows, the
20-seed collapse study, per-seed robustness values) are optional: without them the report says
what is missing.
"""
