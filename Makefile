# The two commands of the README live here.
#   make run        - set up the environment, run Simulation 1 as a multi-process fleet, write its report
#   make test       - set up the environment if needed, run the whole test suite (what CI runs)
#   make test-fast  - unit + integration tests, no slow ones (under a minute)
#   make check      - ruff + mypy on the packages (configured in pyproject.toml)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast check bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/auvfleet run sim1

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "(unit or integration) and not slow"

check: $(STAMP)
	$(BIN)/ruff check comms config vehicle world tests bench
	$(BIN)/mypy comms config vehicle world

bench: $(STAMP)
	$(BIN)/python bench/bench_dynamics.py
	$(BIN)/python bench/bench_ukf.py
	$(BIN)/python bench/bench_fleet.py
	$(BIN)/python bench/guidance_report.py

clean:
	rm -rf $(VENV) runs
