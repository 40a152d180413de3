#!/usr/bin/env bash
# Load on the lab service: requests/s and p99 latency of GET /api/tests/{id} while both
# workers run a test. Uses wrk on loopback. Usage: bench/server_load.sh [duration_s] [connections]
# Env: VGL_BIN (default build/bin/vgl), VGL_BENCH_PARTICLES (grains of the two busy tests).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
duration="${1:-10}"
connections="${2:-64}"
bin="${VGL_BIN:-build/bin/vgl}"
particles="${VGL_BENCH_PARTICLES:-5000}"
command -v wrk >/dev/null || { echo "server_load: wrk is needed (apt-get install wrk)" >&2; exit 1; }
command -v curl >/dev/null || { echo "server_load: curl is needed" >&2; exit 1; }

tmp="$(mktemp -d)"
log="$tmp/serve.log"
"$bin" serve --host 127.0.0.1 --port 0 --db "$tmp/bench.sqlite" --workers 2 \
  --max-particles 1000000 --max-run-seconds 1e9 --presets-dir presets 2>"$log" &
pid=$!
cleanup() { kill -TERM "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT

port=""
for _ in $(seq 1 100); do
  port="$(sed -n 's/.*listening on http:\/\/127.0.0.1:\([0-9]*\).*/\1/p' "$log")"
  [ -n "$port" ] && break
  sleep 0.1
done
[ -n "$port" ] || { echo "server_load: the server did not start" >&2; cat "$log" >&2; exit 1; }
base="http://127.0.0.1:$port"

# The quick preset, larger and longer, so that both workers stay busy for the whole run.
body="$(python3 -c "import json; r=json.load(open('presets/quick.json'))['request']; r['name']='bench'; r['specimen']['particles']=$particles; r['test']['loading']['max_axial_strain']=0.15; print(json.dumps(r))")"
for _ in 1 2; do
  curl -sf -X POST -H 'Content-Type: application/json' -d "$body" "$base/api/tests" >/dev/null
done
busy=0
for _ in $(seq 1 300); do
  busy="$(curl -sf -H "Accept: application/json" "$base/api/metrics" | python3 -c 'import json,sys; print(json.load(sys.stdin)["busy_workers"])')"
  [ "$busy" = 2 ] && break
  sleep 0.1
done
[ "$busy" = 2 ] || { echo "server_load: the workers did not start (busy=$busy)" >&2; exit 1; }

out="$(wrk -t2 -c"$connections" -d"${duration}s" --latency "$base/api/tests/1")"
echo "$out"
busy_after="$(curl -sf -H "Accept: application/json" "$base/api/metrics" | python3 -c 'import json,sys; print(json.load(sys.stdin)["busy_workers"])')"
rps="$(echo "$out" | awk '/Requests\/sec/ {print $2}')"
p99="$(echo "$out" | awk '$1 == "99%" {print $2}')"
errors="$(echo "$out" | awk '/Non-2xx|Socket errors/ {print}')"
echo
echo "server_load: GET /api/tests/{id}, $connections connections, ${duration}s, busy workers before/after: 2/$busy_after"
echo "server_load: requests/s $rps, p99 latency $p99${errors:+, $errors}"
