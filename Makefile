# The README quickstart: `make demo` and `make test`. Only python3 is needed beforehand.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: demo test test-slow lint bench clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e .
	touch $@

$(DEVSTAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@ $(STAMP)

demo: $(STAMP)
	$(PY) -m gmpc.demo

test: $(DEVSTAMP)
	$(PY) -m pytest -q -m "not slow"

test-slow: $(DEVSTAMP)
	$(PY) -m pytest -q -m slow

lint: $(DEVSTAMP)
	$(VENV)/bin/ruff check gmpc problems dm_tasks analysis tests benchmarks
	$(VENV)/bin/ruff format --check gmpc problems dm_tasks analysis tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info
