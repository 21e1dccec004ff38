# The two commands of the README: `make run` (the main job on its embedded default) and
# `make test`. Both create .venv when it is missing and install the pinned dependencies.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: run test test-all bench lint clean

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements.lock
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/rmc-calibrate

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m ""

# Every benchmark in benchmarks/ (each prints JSON lines); stops at the first that fails.
bench: $(STAMP)
	set -e; for b in $(sort $(wildcard benchmarks/*.py)); do echo "== $$b"; $(BIN)/python $$b; done

lint: $(STAMP)
	$(BIN)/ruff check .

# Also the view and results cache (.cache/rmc; `rmc-cache prune` bounds it instead) and
# build leftovers. A cache elsewhere ($$RMC_CACHE_DIR) is the user's to remove.
clean:
	rm -rf $(VENV) outputs multirun .cache/rmc build dist *.egg-info
