# catal-bench. `make help` lists the targets. Every target installs the virtual environment it needs.
PROFILE ?= smoke
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed
# One torch thread per process: two single-thread workers use this machine's two cores best (docs/performance.md).
export OMP_NUM_THREADS ?= 1
export DVC_NO_ANALYTICS := 1
export PATH := $(abspath $(BIN)):$(PATH)
# dvc under PROFILE: params.yaml's profile is set for the command and restored after it (no tracked file changes).
DVC := $(BIN)/python -m benchmark with-profile $(PROFILE) -- $(BIN)/dvc

.PHONY: help install install-ray test bench replicate tasks rollouts collect cells table1 table2 stats figures fig2 fig3 fig4 fig5 fig6 disentanglement inference report paper-shapes gpu-check verify lock plots-page clean

help:  ## list the targets
	@grep -E '^[a-z0-9-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | column -t -s "$$(printf '\t')"

$(INSTALLED): requirements.lock pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null || { echo "error: catal-bench \
	needs Python 3.11 (the lock files pin wheels for it); '$(PYTHON)' is $$($(PYTHON) --version 2>&1). Run make \
	PYTHON=python3.11 ..." >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps -r requirements.lock
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(BIN)/pip check --disable-pip-version-check
	touch $@

install: $(INSTALLED)  ## create .venv from requirements.lock and install the suite into it

RAY_INSTALLED := $(VENV)/.ray-installed
$(RAY_INSTALLED): $(INSTALLED) requirements-ray.lock
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps -r requirements.lock -r requirements-ray.lock
	$(BIN)/pip check --disable-pip-version-check
	touch $@

install-ray: $(RAY_INSTALLED)  ## add the optional Ray executor (requirements-ray.lock) to .venv

TEST_INSTALLED := $(VENV)/.test-installed
$(TEST_INSTALLED): $(RAY_INSTALLED) requirements-test.lock
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps -r requirements.lock -r requirements-ray.lock \
		-r requirements-test.lock
	$(BIN)/pip check --disable-pip-version-check
	touch $@

test: $(TEST_INSTALLED)  ## run the test suite, Ray's two-node cluster tests included
	$(BIN)/python -m pytest -n 2 --dist worksteal -q tests

replicate: $(INSTALLED)  ## run the whole pipeline for PROFILE (smoke | mini | paper; default smoke)
	$(BIN)/python -m benchmark with-profile $(PROFILE) $(if $(filter mini paper,$(PROFILE)),--publish-lock) -- $(BIN)/dvc repro

tasks: $(INSTALLED)  ## build the task manifests of PROFILE
	$(DVC) repro --glob 'tasks@*'

rollouts: $(INSTALLED)  ## roll a random policy through every task of PROFILE
	$(DVC) repro --glob 'random-rollouts@*'

collect: $(INSTALLED)  ## collect the offline datasets of PROFILE (resumes a killed run)
	$(DVC) repro --glob 'collect@*'

cells: $(INSTALLED)  ## train and evaluate every grid cell of PROFILE (resumes killed runs)
	$(DVC) repro --glob 'cell@*'

table1 table2: $(INSTALLED)  ## Tables 1 and 2 of PROFILE (Markdown, LaTeX, CSV in results/PROFILE/tables/)
	$(DVC) repro tables

stats: $(INSTALLED)  ## statistics of PROFILE (results/PROFILE/statistics/stats.md and CSVs)
	$(DVC) repro statistics

fig2 fig3 fig4 fig5 fig6: $(INSTALLED)  ## one figure of PROFILE (paper_figures/PROFILE/figN.png and .pdf)
	$(DVC) repro $@

figures: fig2 fig3 fig4 fig5 fig6  ## every figure of PROFILE

disentanglement: $(INSTALLED)  ## MIG / DCI / SAP of every method's codes, and the figures' claims measured
	$(DVC) repro disentanglement

inference: $(INSTALLED)  ## where task inference breaks: each run's decodability and usage of its code, and the figure
	$(DVC) repro inference-figure

report: $(INSTALLED)  ## results/PROFILE/REPORT.md: the paper beside ours, claim by claim
	$(DVC) repro report

paper-shapes: $(INSTALLED)  ## the whole pipeline at the paper profile's shapes with its step counts cut, through the report
	$(BIN)/python -m benchmark with-profile paper-shapes -- $(BIN)/dvc repro

gpu-check: $(TEST_INSTALLED)  ## CUDA tests, stacked-seed and collector benchmarks, a paper-shapes cell on the GPU: results/gpu-check/
	$(BIN)/python tools/gpu_check.py

verify: $(INSTALLED)  ## run the smoke profile twice from clean and compare the sha256 of every output file
	$(BIN)/python -m benchmark use-profile smoke
	rm -rf results/smoke paper_figures/smoke && $(BIN)/dvc repro --force
	find results/smoke paper_figures/smoke -type f | sort | xargs sha256sum > .verify-first.sha256
	rm -rf results/smoke paper_figures/smoke && $(BIN)/dvc repro --force
	find results/smoke paper_figures/smoke -type f | sort | xargs sha256sum > .verify-second.sha256
	diff .verify-first.sha256 .verify-second.sha256 && echo "verify: every file of the smoke profile is identical"
	rm -f .verify-first.sha256 .verify-second.sha256

bench: $(TEST_INSTALLED)  ## the pytest-benchmark suite; figures to .benchmarks/bench.json
	$(BIN)/python -m pytest tests/perf --benchmark-only --benchmark-json=.benchmarks/bench.json -p no:xdist

lock: $(TEST_INSTALLED)  ## rewrite the three lock files from .venv (after adding a dependency to pyproject.toml)
	$(BIN)/python tools/lock_requirements.py

plots-page:  ## rewrite .dvc/plots_page.html (dvc plots show's offline page) from the npm registry's Vega tarballs
	mkdir -p build/vega && cd build/vega && npm pack --silent vega@5.20.2 vega-lite@5.2.0 vega-embed@6.18.2
	$(PYTHON) tools/plots_page.py build/vega

clean:  ## remove the virtual environment and caches (results are kept)
	rm -rf $(VENV) .pytest_cache .benchmarks
