#!/usr/bin/env bash
# Schema-checked API: creates an admin token, starts the release server on a
# temporary SQLite file and a free loopback port (so every request is
# authenticated, as on a shared server), waits for /healthz, posts the demo model (so generated job
# bodies can meet a real model id in the examples), runs schemathesis against
# the served /openapi.json with the checks "no 5xx" and "response matches its
# schema" and a bounded number of examples, then stops the server.
# Env: SCHEMATHESIS_EXAMPLES (default 60 per operation).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=target/release/musclefeas
[ -x "$BIN" ] || { echo "error: $BIN not built (run cargo build --release)" >&2; exit 1; }
if ! command -v schemathesis >/dev/null 2>&1; then
  echo "== installing schemathesis from PyPI"
  for try in 1 2 3; do
    python3 -m pip install --quiet schemathesis && break
    [ "$try" = 3 ] && exit 1
    sleep 10
  done
fi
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
curl -fs -H "$auth" -H 'content-type: application/json' --data-binary @examples/demo-leg.json "$base/v1/models" >/dev/null
echo "== schemathesis against $base/openapi.json (checks: not_a_server_error, response_schema_conformance, status_code_conformance, content_type_conformance)"
status=0
schemathesis run "$base/openapi.json" \
  --header "$auth" \
  --checks not_a_server_error,response_schema_conformance,status_code_conformance,content_type_conformance \
  --max-examples "${SCHEMATHESIS_EXAMPLES:-60}" \
  --request-timeout 30 \
  --generation-deterministic \
  --suppress-health-check all \
  --no-color || status=$?
if [ "$status" -ne 0 ]; then
  echo "== schemathesis FAILED (exit $status); server log tail:" >&2
  tail -20 "$tmp/server.log" >&2
fi
exit "$status"
