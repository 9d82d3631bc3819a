#!/usr/bin/env bash
# Schema-checked API, stateful: creates an admin token, starts the release
# server on a temporary SQLite file and a free loopback port (so every request
# is authenticated, as on a shared server), waits for /healthz, posts the demo
# model (so list routes have something to link from) and runs a small
# vectormap on it to success (the operations on one job take its id, and
# generated job requests the model's, .ci/schemathesis.toml), then runs
# schemathesis against the served /openapi.json with every check
# (`--checks all` but three, below: no 5xx,
# status codes, content types and bodies match their schemas, ...) in all its
# phases, the stateful one following the spec's OpenAPI links (post a model ->
# submit a job on it -> read the job, its result and a figure; post a motion ->
# read it; create a token -> revoke it). Prints the coverage (operations
# answered 2xx out of all, .ci/coverage.py) from the run's HAR report.
# Schemathesis is installed from PyPI into target/contract-venv (.ci/contract-venv.sh).
# Env: SCHEMATHESIS_EXAMPLES (default 30 per operation).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=target/release/musclefeas
[ -x "$BIN" ] || { echo "error: $BIN not built (run cargo build --release)" >&2; exit 1; }
VENV=target/contract-venv
bash .ci/contract-venv.sh
tmp=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
token=$("$BIN" token create --database "$tmp/st.db" --name ci --role admin 2>/dev/null)
auth="Authorization: Bearer $token"
"$BIN" serve --listen "127.0.0.1:$port" --database "$tmp/st.db" --workers 1 --threads 1 \
  2>"$tmp/server.log" &
pid=$!
cleanup() { kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT
for _ in $(seq 1 100); do
  curl -fs "$base/healthz" >/dev/null 2>&1 && break
  kill -0 "$pid" 2>/dev/null || { cat "$tmp/server.log" >&2; exit 1; }
  sleep 0.1
done
curl -fs "$base/healthz" >/dev/null
ST_MODEL=$(curl -fs -H "$auth" -H 'content-type: application/json' --data-binary @examples/demo-leg.json "$base/v1/models" \
  | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
# A finished job for the operations on one job (.ci/schemathesis.toml).
ST_JOB=$(curl -fs -H "$auth" -H 'content-type: application/json' "$base/v1/jobs" \
  -d '{"kind": "vectormap", "model": "'"$ST_MODEL"'", "directions": {"fibonacci": 20}, "alphas": [0.5, 1]}' \
  | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
for _ in $(seq 1 300); do
  curl -fs -H "$auth" "$base/v1/jobs/$ST_JOB" | grep -q '"status":"succeeded"' && break
  sleep 0.1
done
export ST_MODEL ST_JOB
echo "== schemathesis against $base/openapi.json (checks: all; phases: examples, coverage, fuzzing, stateful)"
# Checks left out, each for its reason:
# - positive_data_acceptance / negative_data_rejection ("schema-valid is
#   accepted", "schema-invalid is rejected"): the request schemas do not yet
#   carry every rule the validation enforces (a job names a stored model or
#   motion, a model has at least one dof and consistent matrix shapes, a
#   direction is non-zero, at most 200 million walk steps, ...), and the
#   validation takes an integer-valued number such as 11315.0 for an integer
#   field as invalid where JSON Schema calls it an integer.
# - use_after_free ("deleted resource still available"): DELETE /v1/jobs/{id}
#   cancels a job, which stays readable (`cancelled`, or as it was once
#   finished); the only other DELETE, of a token, has no GET to check.
# Revoking a token is its own run: the fuzzer can read the ids of every token
# (GET /v1/tokens, /v1/me), the one it authenticates with too.
run() {
  "$VENV/bin/schemathesis" --config-file .ci/schemathesis.toml run "$base/openapi.json" \
    --header "$auth" \
    --checks all \
    --exclude-checks positive_data_acceptance,negative_data_rejection,use_after_free \
    --phases examples,coverage,fuzzing,stateful \
    --max-examples "${SCHEMATHESIS_EXAMPLES:-30}" \
    --request-timeout 30 \
    --generation-deterministic \
    --suppress-health-check all \
    --no-color "$@"
}
status=0
run --exclude-operation-id delete_token --report har --report-har-path "$tmp/run.har" || status=$?
run --include-operation-id post_token --include-operation-id delete_token \
  --report har --report-har-path "$tmp/tokens.har" || status=$?
curl -fs "$base/openapi.json" >"$tmp/openapi.json"
python3 .ci/coverage.py "$tmp/openapi.json" "$tmp/run.har" "$tmp/tokens.har"
if [ "$status" -ne 0 ]; then
  echo "== schemathesis FAILED (exit $status); server log tail:" >&2
  tail -20 "$tmp/server.log" >&2
fi
exit "$status"
