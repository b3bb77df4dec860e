# aerojax: every target builds .venv on first use (and again only when pyproject.toml or constraints.txt changes).
# make install: the package with the test tools and the light optional extras (gym, gymnax, tensorboard),
# at the exact versions of constraints.txt; make bench adds the heavy ones (torch, for the
# benchmark's PyTorch peer, and rejax with TensorFlow Probability, benchmarks/rejax_ppo.py).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# OUT=DIR: make sweep writes DIR/sweep, make evaluate DIR/evaluate (refused when they hold a run:
# OVERWRITE=1 replaces it); default: a new runs/sweep/DATE-TIME (runs/evaluate/...) each time, with
# runs/sweep/latest (runs/evaluate/latest) pointing at the newest
OUT    ?=
OVERWRITE ?=
# SEEDS / RUNS: override the CLI defaults (sweep: 3 seeds, evaluate: 100 runs), e.g. make sweep SEEDS=5
# PRESET=paper: the paper's stopping rule read literally (every run stops at episode 800, README)
# REUSE=1: make reproduce keeps finished trainings whose configuration matches (development)
SEEDS  ?=
RUNS   ?=
PRESET ?=
# PROCESSES=N: make sweep as N processes on this machine (aerojax.launch; the cores split between them)
PROCESSES ?=

.PHONY: install test test-fast evaluate sweep bench reproduce sensitivity matched clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,gym,gymnax,tensorboard]'
	@touch $(STAMP)

# TEST_WORKERS: pytest-xdist workers (the tests are compile-bound, one core each; 0 runs them in
# this process, the order of the files)
TEST_WORKERS ?= 2

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS)

# the edit-test loop: every test not marked slow (training, end-to-end, command-line subprocesses)
test-fast: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m "not slow"

evaluate: $(STAMP)
	$(PY) -m aerojax.evaluate $(if $(RUNS),--runs $(RUNS)) $(if $(OUT),--out $(OUT)/evaluate) $(if $(OVERWRITE),--overwrite)

sweep: $(STAMP)
	$(PY) -m $(if $(PROCESSES),aerojax.launch --processes $(PROCESSES) --,aerojax.sweep) $(if $(PRESET),--preset $(PRESET)) $(if $(SEEDS),--seeds $(SEEDS)) $(if $(OUT),--out $(OUT)/sweep) $(if $(OVERWRITE),--overwrite)

reproduce: $(STAMP)
	$(PY) -m experiments.reproduce $(if $(REUSE),--reuse)

# gamma x beta x lr for REINFORCE-with-baseline, 5 seeds, one program (issue 14; not part of reproduce),
# then REPORT.md rendered again with its section 7
sensitivity: $(STAMP)
	$(PY) -m experiments.sensitivity $(if $(REUSE),--reuse)
	$(PY) -m experiments.report

# does learning pay? every learned compensator trained under its condition, 24 trainings of 5 runs
# x 10,000 episodes (issue 34; about an hour on 2 cores; not part of reproduce), results/matched.json,
# then REPORT.md rendered again with its section 5b
matched: $(STAMP)
	$(PY) -m experiments.matched $(if $(REUSE),--reuse)
	$(PY) -m experiments.report

bench: $(STAMP)
	$(PY) -m pip install --quiet -c constraints.txt -e '.[bench]'
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) .pytest_cache
