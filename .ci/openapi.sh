#!/usr/bin/env bash
# The committed spec, checked from outside: validates openapi/openapi.json with
# openapi-spec-validator, generates a Python client (pydantic models) from it
# with datamodel-code-generator, and checks that the generated request model of
# POST /v1/jobs accepts every job example in README.md (.ci/readme_jobs.py).
# Both tools come from PyPI into target/contract-venv.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=target/contract-venv
if [ ! -x "$VENV/bin/openapi-spec-validator" ] || [ ! -x "$VENV/bin/datamodel-codegen" ]; then
  echo "== installing openapi-spec-validator and datamodel-code-generator from PyPI into $VENV"
  python3 -m venv "$VENV"
  for try in 1 2 3; do
    "$VENV/bin/pip" install --quiet openapi-spec-validator datamodel-code-generator && break
    [ "$try" = 3 ] && exit 1
    sleep 10
  done
fi
"$VENV/bin/openapi-spec-validator" openapi/openapi.json
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$VENV/bin/datamodel-codegen" --input openapi/openapi.json --input-file-type openapi \
  --output-model-type pydantic_v2.BaseModel --output "$tmp/client_models.py"
echo "== generated $(grep -c '^class ' "$tmp/client_models.py") models from openapi/openapi.json"
"$VENV/bin/python" .ci/readme_jobs.py README.md "$tmp/client_models.py" openapi/openapi.json
