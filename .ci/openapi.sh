#!/usr/bin/env bash
# The committed spec, checked from outside: validates openapi/openapi.json with
# openapi-spec-validator, generates a Python client (pydantic models) from it
# with datamodel-code-generator, and checks that the generated request model of
# POST /v1/jobs accepts every job example of README.md and docs/guide.md (.ci/readme_jobs.py).
# Both tools come from PyPI into target/contract-venv (.ci/contract-venv.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=target/contract-venv
bash .ci/contract-venv.sh
"$VENV/bin/openapi-spec-validator" openapi/openapi.json
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$VENV/bin/datamodel-codegen" --input openapi/openapi.json --input-file-type openapi \
  --output-model-type pydantic_v2.BaseModel --output "$tmp/client_models.py"
echo "== generated $(grep -c '^class ' "$tmp/client_models.py") models from openapi/openapi.json"
"$VENV/bin/python" .ci/readme_jobs.py "$tmp/client_models.py" openapi/openapi.json README.md docs/guide.md
