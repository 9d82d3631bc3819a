#!/usr/bin/env bash
# Load benchmark: the release server with a long sweep running on every
# worker, then wrk with 200 connections for 10 s each on
#   1. GET  /v1/jobs/{id}          (polling a running sweep's status),
#   2. POST /v1/models             (a new model name per request: real inserts),
#   3. GET  /v1/jobs/{id}/result   (a finished small vectormap's JSON result).
# Prints each run's throughput, p50/p99 latency and error counts (socket errors
# and non-2xx answers), and a summary table. Loopback only; stops by itself.
#
#   bash benches/load.sh                   # defaults: as `musclefeas serve`
#   LOAD_SERVER_ARGS="--threads 1" bash benches/load.sh
#   LOAD_SWEEPS=0 bash benches/load.sh     # baseline: no CPU work running
#   LOAD_ANONYMOUS=1 bash benches/load.sh  # no tokens (the single-user quick start)
#
# By default an admin token is created first, so every request is authenticated
# (token lookup included) as on a shared server; admins are exempt from the
# per-user request rate, which would otherwise answer most of these with 429.
#
# Needs wrk (Debian: apt-get install -y wrk) and a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=target/release/musclefeas
MODELS="${MUSCLEFEAS_MODELS:-../shared/models}"
CONNS="${LOAD_CONNECTIONS:-200}"
DURATION="${LOAD_SECONDS:-10}"
command -v wrk >/dev/null || { echo "error: wrk not found (apt-get install -y wrk)" >&2; exit 1; }
[ -x "$BIN" ] || cargo build --release
tmp=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
auth=()
if [ -z "${LOAD_ANONYMOUS:-}" ]; then
  auth=(-H "Authorization: Bearer $("$BIN" token create --database "$tmp/load.db" --name load --role admin 2>/dev/null)")
fi
# shellcheck disable=SC2086
"$BIN" serve --listen "127.0.0.1:$port" --database "$tmp/load.db" ${LOAD_SERVER_ARGS:-} 2>"$tmp/server.log" &
pid=$!
cleanup() { kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT
for _ in $(seq 1 100); do curl -fs "$base/healthz" >/dev/null 2>&1 && break; sleep 0.1; done
workers=$(sed -n 's/.*workers=\([0-9]*\).*/\1/p' "$tmp/server.log" | head -1)
json_id() { python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])'; }
post() { curl -fs "${auth[@]}" -H 'content-type: application/json' "$base$1" --data-binary "$2"; }

demo=$(post /v1/models @examples/demo-leg.json | json_id)
cat=$(post /v1/models @"$MODELS/cat-birdy.json" | json_id)
small=$(post /v1/jobs '{"kind":"vectormap","model":"'"$demo"'","directions":{"fibonacci":500}}' | json_id)
for _ in $(seq 1 600); do
  curl -fs "${auth[@]}" "$base/v1/jobs/$small" | grep -q '"status":"succeeded"' && break
  sleep 0.1
done
# One long reference-solver sweep per worker (distinct sizes: distinct jobs).
sweeps=()
for w in $(seq 1 "${LOAD_SWEEPS:-${workers:-2}}"); do
  sweeps+=("$(post /v1/jobs '{"kind":"vectormap","model":"'"$cat"'","directions":{"fibonacci":'$((100000 - w))'},"solver":"reference"}' | json_id)")
done
sleep 2
running=$(curl -fs "${auth[@]}" "$base/v1/jobs?status=running" | { grep -o "\"status\":\"running\"" || true; } | wc -l)
echo "== server: ${LOAD_SERVER_ARGS:-default args}, workers=$workers, $(nproc) CPUs; sweeps running: $running"

cat >"$tmp/post_model.lua" <<'LUA'
local f = io.open("examples/demo-leg.json", "rb")
local body = f:read("*a")
f:close()
local n = 0
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
request = function()
  n = n + 1
  local b = body:gsub('"demo%-leg%-synthetic"', '"load-' .. tostring(math.random(1, 1e9)) .. '-' .. n .. '"', 1)
  return wrk.format(nil, nil, nil, b)
end
LUA
cat >"$tmp/report.lua" <<'LUA'
done = function(summary, latency, requests)
  local errors = summary.errors.connect + summary.errors.read + summary.errors.write
      + summary.errors.timeout + summary.errors.status
  io.write(string.format("RESULT %d %.1f %.2f %.2f %d %d\n", summary.requests,
      summary.requests / (summary.duration / 1e6), latency:percentile(50) / 1000,
      latency:percentile(99) / 1000, errors, summary.errors.status))
end
LUA
cat "$tmp/report.lua" >>"$tmp/post_model.lua"

declare -a rows
run() {
  local name=$1 url=$2 script=$3
  echo "== wrk -c $CONNS -d ${DURATION}s: $name"
  wrk -t 2 -c "$CONNS" -d "${DURATION}s" --timeout 10s --latency "${auth[@]}" -s "$script" "$url" | tee "$tmp/$name.out" | grep -v '^RESULT'
  rows+=("$name $(sed -n 's/^RESULT //p' "$tmp/$name.out")")
}
status_job=${sweeps[0]:-$small}
run status "$base/v1/jobs/$status_job" "$tmp/report.lua"
run post_model "$base/v1/models" "$tmp/post_model.lua"
run result "$base/v1/jobs/$small/result" "$tmp/report.lua"

progress=$(curl -fs "${auth[@]}" "$base/v1/jobs/$status_job" | python3 -c 'import json,sys; j=json.load(sys.stdin); print(j["status"], j.get("progress"))')
echo
echo "== summary (status polled on $status_job: $progress)"
printf '%-11s %9s %10s %9s %9s %7s %9s\n' endpoint requests "req/s" "p50 ms" "p99 ms" errors non-2xx
for r in "${rows[@]}"; do
  # shellcheck disable=SC2086
  printf '%-11s %9s %10s %9s %9s %7s %9s\n' $r
done
for s in "${sweeps[@]+"${sweeps[@]}"}"; do curl -fs "${auth[@]}" -X DELETE "$base/v1/jobs/$s" >/dev/null || true; done
