#!/usr/bin/env bash
# The contract tools from PyPI (openapi-spec-validator and
# datamodel-code-generator for .ci/openapi.sh, schemathesis for
# .ci/schemathesis.sh) in target/contract-venv, installed once. .ci/run starts
# this in the background at set-up, so the download overlaps the build; the two
# steps run it again, which waits for that install (flock) and then finds it done.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=target/contract-venv
TOOLS="openapi-spec-validator datamodel-code-generator schemathesis"
mkdir -p target
exec 9>target/contract-venv.lock
flock 9
if [ "$(cat "$VENV/installed" 2>/dev/null)" != "$TOOLS" ]; then
  echo "== installing $TOOLS from PyPI into $VENV"
  python3 -m venv "$VENV"
  for try in 1 2 3; do
    # shellcheck disable=SC2086
    "$VENV/bin/pip" install --quiet $TOOLS && break
    [ "$try" = 3 ] && exit 1
    sleep 10
  done
  echo "$TOOLS" >"$VENV/installed"
fi
