# Two entry points for a fresh machine with Python 3.11: `make demo` and `make test`.
# Both create (once) and reuse the virtual environment in .venv.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.modebench-installed
SSM_STAMP := $(VENV)/.ssm-installed
RESULTS ?= results/demo

.PHONY: install ssm demo test lint perf clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev,ssm]'
	touch $@

# ssm 0.0.1 builds only against an already-installed cython/numpy/autograd.
$(SSM_STAMP): $(STAMP)
	$(BIN)/pip install --quiet --no-build-isolation ssm==0.0.1
	touch $@

install: $(STAMP) $(SSM_STAMP)

ssm: $(SSM_STAMP)

demo: install
	$(BIN)/bench run --method oracle --method random --method hmm --method swmpo --env pointmass --profile smoke --results $(RESULTS)
	$(BIN)/bench leaderboard --results $(RESULTS) --out $(RESULTS)

test: install
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

lint: install
	$(BIN)/ruff check bench envs methods tests benchmarks

perf: install
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) results .pytest_cache
