#!/usr/bin/env bash
# The Python environment the OpenSim and Python-client tests use
# (target/python-venv: the repository's package, editable, with its opensim and
# test extras), made before the tests need it. .ci/run starts this in the
# background at set-up so that the download (OpenSim, numpy) overlaps the
# build, and waits for it before the tests. It follows tests/common/python.rs's
# protocol (the interpreter, the stamp holding the pyproject.toml installed):
# the tests then find the environment ready; without this script they make it
# themselves.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${MUSCLEFEAS_PYTHON_VENV:-target/python-venv}
PY=${MUSCLEFEAS_PYTHON:-$(command -v python3.11 || command -v python3)}
STAMP=$VENV/musclefeas-installed.toml
if cmp -s python/pyproject.toml "$STAMP"; then
  exit 0
fi
mkdir -p "$(dirname "$VENV")"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
for try in 1 2 3; do
  "$VENV/bin/python" -m pip install --quiet --editable "$PWD/python[opensim,test]" && break
  [ "$try" = 3 ] && exit 1
  sleep 10
done
cp python/pyproject.toml "$STAMP"
