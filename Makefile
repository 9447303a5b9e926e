# Interject: `make run` starts the main job, `make test` runs every test suite.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH ?=

.PHONY: setup run test test-expensive bench lint format clean

setup: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c requirements.lock -e ".[dev]"
	touch $(STAMP)

run: setup
	$(VENV)/bin/interject demo gridworld

test: setup
	$(VENV)/bin/pytest

test-expensive: setup
	INTERJECT_EXPENSIVE=1 $(VENV)/bin/pytest -m expensive

bench: setup
	$(VENV)/bin/interject bench $(BENCH)

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf $(VENV) var .pytest_cache .ruff_cache
