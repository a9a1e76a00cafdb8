# The two commands of the README live here.
#   make run        - set up the environment, run Simulation 1 as a multi-process fleet, write its report
#   make test       - set up the environment if needed, run the whole test suite (what CI runs)
#   make test-fast  - unit + integration tests, no slow ones (under a minute)
#   make check      - ruff + mypy on the packages (configured in pyproject.toml)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast check bench clean browser

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,dev,video,browser,cluster,interop,ocean]'
	$(BIN)/auvfleet kernels
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/auvfleet run sim1

test: $(STAMP) browser
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "(unit or integration) and not slow and not browser"

check: $(STAMP)
	$(BIN)/ruff check comms config vehicle world auvfleet tests bench examples
	$(BIN)/mypy comms config vehicle world auvfleet

# headless chromium + chromedriver for the viewer's browser tests (tests/test_viewer_browser.py).
# Installed from Debian's package manager when missing; if that cannot be done (not root, no apt),
# say why and go on: those tests then skip with the same reason.
browser:
	@if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then \
	  echo "browser: chromium and chromedriver present"; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null) \
	    || echo "browser: apt-get could not install chromium (browser tests will skip)"; \
	elif command -v apt-get >/dev/null 2>&1 && command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then \
	  (sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null) \
	    || echo "browser: apt-get could not install chromium (browser tests will skip)"; \
	else \
	  echo "browser: chromium missing and apt-get unavailable without root (browser tests will skip)"; \
	fi

# one table (issue 13): kernels compiled vs numpy, per vehicle-sample cost, zenoh real-time factors at
# 4/8/16/32 vehicles, start-up, peak RSS and the loss_delay sweep (minutes; BENCH_ARGS=--no-sweep skips it)
BENCH_ARGS ?=
bench: $(STAMP)
	nice -n 10 $(BIN)/python bench/bench_all.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) runs
