# Entry points for a fresh machine with Python 3.11: `make demo`, `make test` (the fast tier) and
# `make test-all` (the full tier, what CI runs). All create (once) and reuse the virtual environment in .venv.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.modebench-installed
SSM_STAMP := $(VENV)/.ssm-installed
RESULTS ?= results/demo

.PHONY: install ssm demo test test-all coverage mutate lint perf clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev,ssm,ray]'
	touch $@

# ssm 0.0.1 builds only against an already-installed cython/numpy/autograd.
$(SSM_STAMP): $(STAMP)
	$(BIN)/pip install --quiet --no-build-isolation ssm==0.0.1
	touch $@

install: $(STAMP) $(SSM_STAMP)

ssm: $(SSM_STAMP)

# The suite's point in about two minutes: the quick profile's data and budgets on pointmass, 2 seeds.
demo: install
	$(BIN)/bench run --method oracle --method random --method hmm --method swmpo --env pointmass --profile quick \
		--seeds 2 --task modes --results $(RESULTS)
	$(BIN)/bench leaderboard --results $(RESULTS) --out $(RESULTS)
	$(BIN)/bench report --results $(RESULTS) --out $(RESULTS)/report

# Fast tier (<= 10 minutes on 2 cores): unit and property tests and a covering smoke design
# (tests/tiers.py). The full tier adds the smoke product, the slow end-to-end checks and Ray.
FAST := not slow and not matrix and not ray
test: install
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup -m "$(FAST)" --durations=20

test-all: install
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=20

# The same run with a line-coverage summary. Not part of `make test`: tracing slows Python-bound
# code by about half (env rollouts 6.4 s -> 9.7 s), enough to push the slowest smoke runs (rslds)
# towards their fit time limit; torch-bound tests (SWMPO) cost the same either way.
coverage: install
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --cov=bench --cov=envs --cov=methods \
		--cov-report=term-missing:skip-covered

# Mutation testing (mutmut, configured in pyproject.toml's [tool.mutmut]) of bench/metrics.py,
# stats.py, records.py and leaderboard.py against their fast unit and property tests; not part of
# `make test` (about 5-10 minutes on 2 cores). Starts afresh each time; prints killed/survived per
# module. `$(BIN)/mutmut show NAME` shows a survivor's change.
mutate: install
	rm -rf mutants
	$(BIN)/mutmut run --max-children 2 > $(VENV)/mutmut-run.log 2>&1 || { tail -c 3000 $(VENV)/mutmut-run.log; exit 1; }
	@$(BIN)/mutmut results --all true | sed -E 's/^ *bench\.([a-z_]+)\..*: (.*)$$/\1 \2/' | sort | uniq -c
	@$(BIN)/mutmut results

lint: install
	$(BIN)/ruff check bench envs methods tests benchmarks

perf: install
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) results .pytest_cache mutants .hypothesis .coverage
