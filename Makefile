# The two commands of the README: `make demo` (set up, then run the main job) and `make test`.
# Each bootstraps everything it needs on a fresh Debian/Ubuntu machine: a .venv, pip installs, iproute2.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
OUT ?= results/demo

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
	$(BIN)/pierlio table2 --out $(OUT)
	@# The localization job on an embedded default: a simulated run under the pier in 30 cm / 2 s waves.
	rm -rf $(OUT)/under-pier-bag
	$(BIN)/pierlio simulate under-pier --out $(OUT)/under-pier-bag --duration 40 --wave-height 0.3 --seed 1
	$(BIN)/pierlio run $(OUT)/under-pier-bag --out $(OUT)/under-pier-run --no-gnss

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
