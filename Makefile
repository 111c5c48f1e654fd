# The two commands of the README: `make demo` (set up, then run the main job) and `make test`.
# Each bootstraps everything it needs on a fresh Debian/Ubuntu machine: a .venv, pip installs, iproute2.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
OUT ?= results

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 10), "pierlio needs Python >= 3.10"'
	@$(PYTHON) -m venv $(VENV) 2>/dev/null || { scripts/apt-install python3-venv && $(PYTHON) -m venv $(VENV); }
	@# open3d's wheel links libusb (for its RealSense support) but does not ship it.
	scripts/apt-install libusb-1.0-0
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	@touch $@

demo: $(STAMP)
	@# The main job on an embedded default: a simulated mixed run (open sea, under the pier, back) in 30 cm
	@# waves, our estimator with and without GNSS and plain kiss-icp on it, and the report (OUT/latest/).
	$(BIN)/pierlio demo --out $(OUT)

lint: $(STAMP)
	$(BIN)/ruff check pierlio tests tools
	$(BIN)/ruff format --check pierlio tests tools
	$(BIN)/mypy

test: lint
	@command -v ip >/dev/null 2>&1 || scripts/apt-install iproute2
	scripts/netns-run $(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python -m pierlio.benchmarks.sim_speed
	$(BIN)/python -m pierlio.benchmarks.sensor_speed

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
