#!/usr/bin/env bash
# The Python environment of the OpenSim and Python-client tests and benchmarks:
# a virtual environment at $MUSCLEFEAS_PYTHON_VENV (default target/python-venv)
# with this package installed editable with its opensim and test extras
# (OpenSim 4.6 and numpy from PyPI), made by $MUSCLEFEAS_PYTHON, else python3.11
# (OpenSim's wheel), else python3. A stamp in it holds the pyproject.toml it was
# installed from; while that is unchanged this returns at once. Prints the
# environment's python on stdout (progress goes to stderr). The tests run
# this before their first Python (tests/common/python.rs); .ci/run runs it in
# the background during the build, so the tests find it ready.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
VENV=${MUSCLEFEAS_PYTHON_VENV:-$root/target/python-venv}
STAMP=$VENV/musclefeas-installed.toml
# The environment's python, as an absolute path.
say() { echo "$(cd "$VENV" && pwd)/bin/python"; }
if cmp -s python/pyproject.toml "$STAMP"; then
  say
  exit 0
fi
PY=${MUSCLEFEAS_PYTHON:-$(command -v python3.11 || command -v python3 || true)}
if [ -z "$PY" ]; then
  echo "error: no Python found: install python3.11 or set MUSCLEFEAS_PYTHON" >&2
  exit 1
fi
mkdir -p "$(dirname "$VENV")"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" >&2
for try in 1 2 3; do
  "$VENV/bin/python" -m pip install --quiet --editable "$root/python[opensim,test]" >&2 && break
  [ "$try" = 3 ] && exit 1
  sleep 10
done
cp python/pyproject.toml "$STAMP"
say
