#!/usr/bin/env bash
# Install the project into a virtual environment, pinned by a constraints file.
#
#   .ci/install.sh VENV PYTHON CONSTRAINTS TARGET
#
#   VENV         the environment to create or update (e.g. .venv)
#   PYTHON       interpreter for a new VENV (e.g. python3, python3.12)
#   CONSTRAINTS  fully pinned versions (constraints/lock.txt or constraints/floors.txt)
#   TARGET       what to install, e.g. '.[all,dev,docs]' (installed editable)
#
#   .ci/install.sh --uv     only bootstrap uv into .venv-tools (for `make lock`)
#
# Installer: uv (pinned below), bootstrapped with pip into .venv-tools with only python3
# present; if that fails, or with GMPC_INSTALLER=pip, pip does the same install (slower).
# Prints one line per stage.
set -euo pipefail

uv_version=0.13.15
tools=.venv-tools
installer=${GMPC_INSTALLER:-uv}
# uv: never fetch an interpreter (only PyPI is reachable); use the system ones
export UV_PYTHON_DOWNLOADS=never

now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f s", b - a }'; }

if [ "${1:-}" = --uv ]; then
  [ -x "$tools/bin/uv" ] || { python3 -m venv "$tools" && "$tools/bin/python" -m pip install \
    --quiet --disable-pip-version-check "uv==$uv_version" 2> >(grep -v "is ignored" >&2); }
  exit 0
fi
venv=$1 python=$2 constraints=$3 target=$4

t0=$(now)
if [ "$installer" = uv ] && [ ! -x "$tools/bin/uv" ]; then
  t=$(now)
  echo "[install 1/3] installer: uv $uv_version into $tools (pip) ..."
  if ! { python3 -m venv "$tools" &&
         "$tools/bin/python" -m pip install --quiet --disable-pip-version-check \
           "uv==$uv_version" 2> >(grep -v "is ignored" >&2); }; then
    echo "[install 1/3] uv could not be installed; falling back to pip"
    installer=pip
  else
    echo "[install 1/3] installer: uv $uv_version ready ($(since "$t"))"
  fi
else
  echo "[install 1/3] installer: $installer$([ "$installer" = uv ] && echo " ($("$tools/bin/uv" --version))")"
fi

t=$(now)
if [ ! -x "$venv/bin/python" ]; then
  # the interpreter itself (not a shim such as pyenv's)
  if ! exe=$("$python" -c 'import sys; print(sys.executable)' 2>/dev/null); then
    echo "error: interpreter '$python' does not run; pass one that does, e.g." \
         "PY=/usr/bin/python3.12 (apt-get install python3.12 where available)" >&2
    exit 2
  fi
  if [ "$installer" = uv ]; then
    "$tools/bin/uv" venv --quiet --python "$exe" "$venv"
  else
    "$python" -m venv "$venv"
  fi
fi
echo "[install 2/3] environment: $venv, $("$venv/bin/python" -c 'import sys; print("Python", sys.version.split()[0])') ($(since "$t"))"

t=$(now)
echo "[install 3/3] packages: $target pinned by $constraints ($installer) ..."
if [ "$installer" = uv ]; then
  "$tools/bin/uv" pip install --quiet --python "$venv/bin/python" \
    --constraint "$constraints" --editable "$target"
else
  if ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
    "$venv/bin/python" -m ensurepip --upgrade --default-pip >/dev/null
  fi
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    --constraint "$constraints" --editable "$target" 2> >(grep -v "is ignored" >&2)
fi
n=$("$venv/bin/python" -c 'import importlib.metadata as m; print(len(list(m.distributions())))')
size=$(du -sh "$venv" | cut -f1)
echo "[install 3/3] packages: $n installed, $venv is $size ($(since "$t"); install total $(since "$t0"))"
