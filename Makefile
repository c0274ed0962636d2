# The README quickstart: `make demo` and `make test`. Only python3 is needed beforehand.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: demo test test-slow lint bench docs sysdeps clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e .
	touch $@

$(DEVSTAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e '.[dev,docs]'
	touch $@ $(STAMP)

demo: $(STAMP)
	$(PY) -m gmpc.demo

# MuJoCo's offscreen renderer needs EGL (Debian packages); best effort: without it the
# render tests skip with a message naming MUJOCO_GL and the package.
sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep -q libEGL.so.1; then \
	  (command -v apt-get >/dev/null && (apt-get update -qq && \
	   apt-get install -y -qq libegl1 libgl1-mesa-dri >/dev/null) || \
	   echo "note: could not install libegl1; MuJoCo rendering will be unavailable"); fi

test: $(DEVSTAMP) sysdeps
	$(PY) -m pytest -q -m "not slow"
	@if [ -f docs/conf.py ]; then $(MAKE) --no-print-directory docs; fi

docs: $(DEVSTAMP)
	MUJOCO_GL=egl $(VENV)/bin/sphinx-build -W --keep-going -q -b html docs docs/_build/html

test-slow: $(DEVSTAMP)
	$(PY) -m pytest -q -m slow

lint: $(DEVSTAMP)
	$(VENV)/bin/ruff check gmpc problems dm_tasks analysis tests benchmarks docs/examples docs/conf.py
	$(VENV)/bin/mypy gmpc problems dm_tasks analysis

bench: $(STAMP)
	$(PY) -m gmpc.cli bench --out benchmarks/results.json

clean:
	rm -rf $(VENV) build *.egg-info
