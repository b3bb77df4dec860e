"""The experiments around aerojax: `make reproduce` (python -m experiments.reproduce) and `make
sensitivity` (python -m experiments.sensitivity, then python -m experiments.report). Run from the
repository root (`python -m` puts it on sys.path); not part of the installed package.

Layers, each importing only from the ones before it (and from aerojax, never aerojax.cli):
    paths            where the runs, results and REPORT.md live
    stats/           statistics: bootstrap and paired intervals, exact counts, verdicts (numpy and
                     aerojax.metrics only)
    launch           the one launcher: trainings as data (Training), trained through aerojax.api in
                     this process, reused when complete, each distinct training once
    studies          every study's trainings, as data
    collapse, controllers, robustness, stop_readings
                     measurements on run directories (each with its own command line)
    analysis, control_study, sensitivity
                     the studies' analyses: run directories -> results/*.json and figures
    report/          render only: results/*.json -> REPORT.md, one module per section
    reproduce        the `make reproduce` driver
"""
