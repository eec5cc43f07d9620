# FocusNav: one command each. The virtual environment lives in .venv/.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# CPU default. On a CUDA machine: make install TORCH_SPEC="torch torchvision"
TORCH_SPEC ?= torch==2.13.0 torchvision==0.28.0

.PHONY: install demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet $(TORCH_SPEC)
	$(BIN)/pip install --quiet -e ".[dev,export]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/focusnav demo

test: $(STAMP)
	$(BIN)/python -m pytest tests

test-fast: $(STAMP)
	$(BIN)/python -m pytest tests -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

bench: $(STAMP)
	$(BIN)/focusnav bench env --json runs/bench/env.json
	$(BIN)/focusnav bench sensors --json runs/bench/sensors.json
	$(BIN)/focusnav bench backend --json runs/bench/backend.json
	$(BIN)/focusnav bench policy --json runs/bench/policy.json
	$(BIN)/focusnav bench planner --json runs/bench/planner.json

clean:
	rm -rf $(VENV) runs
