# The README quickstart: `make demo` and `make test`. Only python3 is needed beforehand.
#
# Installs go through .ci/install.sh: uv (bootstrapped with pip into .venv-tools; pip is the
# fallback, GMPC_INSTALLER=pip forces it) installs the project editable, every version pinned
# by constraints/lock.txt (refresh with `make lock`), so a clean clone gets the same packages.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
LOCK   := constraints/lock.txt
FLOORS := constraints/floors.txt
INSTALL := bash .ci/install.sh
UV     := .venv-tools/bin/uv
STAMP  := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev
# what `make test` installs: every extra, the test and lint tools, the docs builder
ALL    := .[all,dev,docs]
# what `make demo` installs: every extra but `video` (MP4 output only; ~165 MB of ffmpeg)
DEMO   := .[mujoco,dask,parquet]
# the extras `make lock` resolves (everything; the lock then pins any subset)
LOCK_EXTRAS := --extra all --extra dev --extra docs
# pytest-xdist runs the fast tests on every core; each worker's BLAS keeps one thread (two
# workers with a threaded OpenBLAS each on 2 cores spent most of their time contending:
# a 2000x21 SVD took 0.3 s instead of 2 ms). Only the thread count is set here: the BLAS
# kernel (OPENBLAS_CORETYPE, OPENBLAS_L2_SIZE) is the machine's own.
# The generated C is compiled at -O0 in the tests (gmpc.backends.codegen.OPT_ENV): the same
# numbers, compiled 4x faster (a fresh machine compiles ~130 libraries); `gmpc bench` keeps -O2.
PYTEST := -m pytest -q -m "not slow" -n auto --durations=25
TEST_ENV := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 GMPC_CODEGEN_OPT=-O0

.PHONY: demo test test-slow test-core test-min test-py lint bench headline docs lock sysdeps clean

$(STAMP): pyproject.toml $(LOCK)
	@$(INSTALL) $(VENV) $(PYTHON) $(LOCK) '$(DEMO)'
	@touch $@

$(DEVSTAMP): pyproject.toml $(LOCK)
	@$(INSTALL) $(VENV) $(PYTHON) $(LOCK) '$(ALL)'
	@touch $@ $(STAMP)

demo: $(STAMP)
	$(PY) -m gmpc.demo

# MuJoCo's offscreen renderer needs EGL (Debian packages); best effort: without it the
# render tests skip with a message naming MUJOCO_GL and the package.
sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep -q libEGL.so.1; then \
	  echo "[sysdeps] installing libegl1 libgl1-mesa-dri (MuJoCo offscreen rendering)"; \
	  (command -v apt-get >/dev/null && (apt-get update -qq && \
	   apt-get install -y -qq libegl1 libgl1-mesa-dri >/dev/null) || \
	   echo "note: could not install libegl1; MuJoCo rendering will be unavailable"); fi

# CI (.ci/run) runs this: lint (ruff, mypy, import contracts), the fast tests, the docs.
test: $(DEVSTAMP) sysdeps
	@$(MAKE) --no-print-directory lint
	@echo "[test] pytest (not slow)"
	$(TEST_ENV) $(PY) $(PYTEST)
	@if [ -f docs/conf.py ]; then echo "[test] docs"; $(MAKE) --no-print-directory docs && \
	  echo "[test] the built docs load nothing from another host" && \
	  $(PY) -m pytest -q -p no:cacheprovider tests/test_docs_offline.py; fi

docs: $(DEVSTAMP)
	MUJOCO_GL=egl $(VENV)/bin/sphinx-build -j auto -W --keep-going -q -b html docs docs/_build/html

test-slow: $(DEVSTAMP)
	$(PY) -m pytest -q -m slow

# The core without any extra (no dm-control/MuJoCo, dask, pyarrow) in its own venv: the
# tests of the extras skip, naming the extra.
test-core: pyproject.toml $(LOCK)
	@$(INSTALL) .venv-core $(PYTHON) $(LOCK) '.[dev]'
	$(TEST_ENV) .venv-core/bin/python $(PYTEST)

# Exactly the lower bounds of pyproject.toml (constraints/floors.txt) in .venv-min.
test-min: pyproject.toml $(FLOORS)
	@$(INSTALL) .venv-min $(PYTHON) $(FLOORS) '.[all,dev]'
	$(TEST_ENV) .venv-min/bin/python $(PYTEST)

# The fast tests under another interpreter, e.g. `make test-py PY=python3.12` (.venv-python3.12).
# Without dm-control on Python >= 3.13 (labmaze has no wheel there): the MuJoCo tests skip.
# PY may be a path (e.g. PY=/root/.pyenv/versions/3.13.0/bin/python3.13).
test-py:
	@if [ "$(PY)" = "$(VENV)/bin/python" ]; then echo "usage: make test-py PY=python3.12"; exit 2; fi
	@extras=$$($(PY) -c 'import sys; print("dask,parquet,dev" if sys.version_info >= (3, 13) else "all,dev")') && \
	  $(INSTALL) .venv-$(notdir $(PY)) $(PY) $(LOCK) ".[$$extras]"
	$(TEST_ENV) .venv-$(notdir $(PY))/bin/python $(PYTEST)

lint: $(DEVSTAMP)
	@echo "[lint] ruff"
	$(VENV)/bin/ruff check gmpc problems dm_tasks analysis tests benchmarks docs/examples docs/conf.py
	@echo "[lint] mypy"
	$(VENV)/bin/mypy gmpc problems dm_tasks analysis
	@if grep -q '^\[tool\.importlinter\]' pyproject.toml; then \
	  echo "[lint] import contracts"; $(VENV)/bin/lint-imports; fi

# the benchmark and the demo record feed the README's headline numbers (gmpc headline)
bench: $(STAMP)
	$(PY) -m gmpc.cli bench --out benchmarks/results.json
	$(PY) -m gmpc.cli headline

headline: $(STAMP)
	$(PY) -m gmpc.cli demo --record benchmarks/demo.json
	$(PY) -m gmpc.cli headline

# Refresh the pins: the lock (newest releases, for Python 3.11-3.13) and the floors (every
# direct dependency at its lower bound, for Python 3.11).
lock:
	@$(INSTALL) --uv
	$(UV) pip compile --quiet pyproject.toml $(LOCK_EXTRAS) --universal --python-version 3.11 \
	  --upgrade -o $(LOCK)
	$(UV) pip compile --quiet pyproject.toml --extra all --extra dev --python-version 3.11 \
	  --resolution lowest-direct --upgrade -o $(FLOORS)

clean:
	rm -rf $(VENV) .venv-core .venv-min .venv-python3* .venv-tools build *.egg-info
