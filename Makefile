# The two commands of the README live here.
#   make run   - set up the environment, run Simulation 1 as a multi-process fleet, write its report
#   make test  - set up the environment if needed, run the whole test suite
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,plot]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/auvfleet run sim1

test: $(STAMP)
	$(BIN)/python -m pytest -q

# one table (issue 13): kernels compiled vs numpy, per vehicle-sample cost, zenoh real-time factors at
# 4/8/16/32 vehicles, start-up, peak RSS and the loss_delay sweep (minutes; BENCH_ARGS=--no-sweep skips it)
BENCH_ARGS ?=
bench: $(STAMP)
	nice -n 10 $(BIN)/python bench/bench_all.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) runs
