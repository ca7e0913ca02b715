#!/usr/bin/env bash
# Load benchmark of hatpd over loopback: requests/s and p50/p99 latency of GET /v1/health and
# of stateless DWR planning (POST /v1/plan) with 1, 16 and 64 connections, each while 100
# server-sent event streams of the DWR session are held open; then the time from an
# invalidating update (POST /v1/sessions/{id}/updates) to the `replanned` event; then the
# latency of GET /v1/health while hostile clients are connected (slowloris, 1000 connections,
# pipelining, 100 MB bodies, all at once).
#
# Requirements (this script installs nothing): a Release hatpd
#   cmake -S . -B build-release -DCMAKE_BUILD_TYPE=Release && cmake --build build-release --target hatpd
# plus `wrk` (Debian package `wrk`) and python3 (standard library only).
# scripts/setup.sh must install the `wrk` package for this script.
#
# Usage: bench/server_bench.sh [--quick] [--hatpd PATH] [--duration SECONDS] [--trials N]
#                              [--streams N] [--connections 1,16,64] [--rows FILE]
#                              [--memory] [--abuse-duration S] [-- EXTRA_HATPD_FLAGS...]
#   --quick        2 s per wrk row, 50 replanning trials, 2 s per abuse row (default: 10 s,
#                  200 and 5 s)
#   --abuse-duration S  seconds per abuse row (0: no abuse rows)
#   --hatpd PATH   the server binary (default: build-release/server/hatpd; env HATPD)
#   --rows FILE    also keep the measured rows as JSON lines in FILE
#   --memory       run hatpd with --data-dir none (no SQLite) instead of a temporary data dir
# The server runs on 127.0.0.1 (ephemeral port) with a temporary SQLite data dir, its default
# 2 plan workers and 2 HTTP threads unless flags after `--` say otherwise. Helpers live in
# bench/server/: wrk_report.lua (wrk script: POST body, JSON summary), sse_hold.py (holds the
# streams), replan_latency.py (update -> replanned trials), abuse_latency.py (the hostile
# clients and the health probe), report.py (the table).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
HERE=$ROOT/bench/server

HATPD=${HATPD:-$ROOT/build-release/server/hatpd}
DURATION=10
TRIALS=200
ABUSE_DURATION=5
STREAMS=100
CONNECTIONS=1,16,64
ROWS_OUT=""
MEMORY=0
EXTRA=()
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) DURATION=2; TRIALS=50; ABUSE_DURATION=2 ;;
    --hatpd) HATPD=$2; shift ;;
    --duration) DURATION=$2; shift ;;
    --trials) TRIALS=$2; shift ;;
    --abuse-duration) ABUSE_DURATION=$2; shift ;;
    --streams) STREAMS=$2; shift ;;
    --connections) CONNECTIONS=$2; shift ;;
    --rows) ROWS_OUT=$2; shift ;;
    --memory) MEMORY=1 ;;
    --) shift; EXTRA=("$@"); break ;;
    -h|--help) sed -n '2,28p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "server_bench: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done

for tool in wrk python3; do
  if ! command -v "$tool" >/dev/null; then
    echo "server_bench: '$tool' is not installed (scripts/setup.sh installs it; or apt-get install $tool)" >&2
    exit 2
  fi
done
if [ ! -x "$HATPD" ]; then
  echo "server_bench: no hatpd at $HATPD; build it first:" >&2
  echo "  cmake -S . -B build-release -DCMAKE_BUILD_TYPE=Release && cmake --build build-release --target hatpd" >&2
  exit 2
fi

TMP=$(mktemp -d "${TMPDIR:-/tmp}/hatpd-bench.XXXXXX")
HATPD_PID=""
SSE_PID=""
cleanup() {
  [ -n "$SSE_PID" ] && kill "$SSE_PID" 2>/dev/null || true
  if [ -n "$HATPD_PID" ]; then
    kill "$HATPD_PID" 2>/dev/null || true
    wait "$HATPD_PID" 2>/dev/null || true
  fi
  rm -rf "$TMP"
}
trap cleanup EXIT

DATA_DIR=$TMP/data
[ "$MEMORY" = 1 ] && DATA_DIR=none
"$HATPD" --listen 127.0.0.1:0 --data-dir "$DATA_DIR" --port-file "$TMP/port" "${EXTRA[@]}" \
  >"$TMP/hatpd.log" 2>&1 &
HATPD_PID=$!
for _ in $(seq 200); do
  [ -s "$TMP/port" ] && break
  if ! kill -0 "$HATPD_PID" 2>/dev/null; then
    echo "server_bench: hatpd exited:" >&2; cat "$TMP/hatpd.log" >&2; exit 1
  fi
  sleep 0.05
done
[ -s "$TMP/port" ] || { echo "server_bench: hatpd did not start" >&2; exit 1; }
PORT=$(cat "$TMP/port")
BASE=http://127.0.0.1:$PORT

# The DWR session and the stateless request body (domain + state + goal), checked once.
read -r DWR_SESSION < <(python3 - "$PORT" "$ROOT" "$TMP/plan.json" <<'EOF'
import http.client, json, sys
port, root, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
body = {"domain": open(root + "/examples/dwr/dwr.hatp").read(),
        "state": open(root + "/examples/dwr/problem.hatp").read(),
        "goal": "Transport(C1,P21); Transport(C2,P22)"}
json.dump(body, open(out, "w"))
c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
c.request("POST", "/v1/plan", json.dumps(body), {"Content-Type": "application/json"})
r = c.getresponse(); plan = json.loads(r.read())
if r.status != 200 or plan.get("cost") != 21:
    sys.exit("server_bench: POST /v1/plan answered %d %s" % (r.status, str(plan)[:300]))
c.request("GET", "/v1/sessions")
sessions = json.loads(c.getresponse().read())["sessions"]
ids = [s["id"] for s in sessions if s["name"] == "dwr"]
if not ids:
    sys.exit("server_bench: no 'dwr' session (was hatpd started with --no-defaults?)")
print(ids[0])
EOF
)
[ -n "${DWR_SESSION:-}" ] || { echo "server_bench: setup failed (see above)" >&2; exit 1; }

if [ "$STREAMS" -gt 0 ]; then
  python3 "$HERE/sse_hold.py" --port "$PORT" --session "$DWR_SESSION" --count "$STREAMS" \
    --ready "$TMP/sse.ready" >"$TMP/sse.json" &
  SSE_PID=$!
  for _ in $(seq 200); do
    [ -s "$TMP/sse.ready" ] && break
    kill -0 "$SSE_PID" 2>/dev/null || { echo "server_bench: could not open the event streams" >&2; exit 1; }
    sleep 0.05
  done
  [ -s "$TMP/sse.ready" ] || { echo "server_bench: the event streams did not open" >&2; exit 1; }
fi

# CPU time hatpd has used so far, in ms (user + system, from /proc): the rows report it per
# request, a figure that depends much less than latency on what else runs on the machine.
CLK_TCK=$(getconf CLK_TCK)
cpu_ms() { awk -v t="$CLK_TCK" '{printf "%.0f", ($14 + $15) * 1000 / t}' "/proc/$HATPD_PID/stat"; }
ROWS=$TMP/rows.jsonl
: >"$ROWS"
# wrk_row NAME CONNECTIONS TARGET_MS URL [BODY_FILE]
wrk_row() {
  local name=$1 conns=$2 target=$3 url=$4 body=${5:-}
  local threads=$(( conns < 2 ? conns : 2 ))
  local out cpu0 cpu1
  cpu0=$(cpu_ms)
  out=$(HATP_BENCH_BODY=$body wrk -t "$threads" -c "$conns" -d "${DURATION}s" --timeout 10s \
        -s "$HERE/wrk_report.lua" "$url" 2>&1) || { echo "$out" >&2; exit 1; }
  cpu1=$(cpu_ms)
  local line
  line=$(printf '%s\n' "$out" | sed -n 's/^HATP_BENCH //p')
  [ -n "$line" ] || { echo "server_bench: no summary from wrk:" >&2; echo "$out" >&2; exit 1; }
  python3 -c 'import json,sys; r=json.loads(sys.argv[1]); r.update(kind="wrk", name=sys.argv[2], connections=int(sys.argv[3]), target=float(sys.argv[4]) if sys.argv[4] else None, server_cpu_ms=int(sys.argv[5])); print(json.dumps(r))' \
    "$line" "$name" "$conns" "$target" "$((cpu1 - cpu0))" >>"$ROWS"
  echo "  $name, $conns connections: done" >&2
}

LOAD_BEFORE=$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo "?")
echo "server_bench: hatpd on port $PORT, $STREAMS event streams open on session $DWR_SESSION, ${DURATION}s per row" >&2
# Warm-up (not recorded): the first requests pay for lazy initialisation.
HATP_BENCH_BODY=$TMP/plan.json wrk -t 1 -c 4 -d 1s -s "$HERE/wrk_report.lua" "$BASE/v1/plan" >/dev/null
IFS=, read -r -a CONN_LIST <<<"$CONNECTIONS"
for c in "${CONN_LIST[@]}"; do
  wrk_row "GET /v1/health" "$c" 5 "$BASE/v1/health"
done
for c in "${CONN_LIST[@]}"; do
  target=""
  [ "$c" = 16 ] && target=5
  wrk_row "POST /v1/plan (DWR, stateless)" "$c" "$target" "$BASE/v1/plan" "$TMP/plan.json"
done

# replan_row NAME REPLAN_ARGS...
replan_row() {
  local name=$1; shift
  local out line cpu0 cpu1
  cpu0=$(cpu_ms)
  out=$(python3 "$HERE/replan_latency.py" --port "$PORT" --trials "$TRIALS" "$@" 2>&1) || { echo "$out" >&2; exit 1; }
  cpu1=$(cpu_ms)
  line=$(printf '%s\n' "$out" | sed -n 's/^HATP_BENCH //p')
  python3 -c 'import json,sys; r=json.loads(sys.argv[1]); r.update(kind="replan", name=sys.argv[2], target=10.0, server_cpu_ms=int(sys.argv[3])); print(json.dumps(r))' \
    "$line" "$name" "$((cpu1 - cpu0))" >>"$ROWS"
  echo "  $name: done" >&2
}
replan_row "update -> replanned (dwr, +$STREAMS streams)" --session "$DWR_SESSION"
replan_row "update -> replanned (own session)" --session "$DWR_SESSION" --fresh \
  --state "$ROOT/examples/dwr/problem.hatp"

if [ -n "$SSE_PID" ]; then
  kill "$SSE_PID" 2>/dev/null || true
  wait "$SSE_PID" 2>/dev/null || true
  SSE_PID=""
  if [ -s "$TMP/sse.json" ]; then
    python3 -c 'import json,sys; r=json.loads(open(sys.argv[1]).read()); r["kind"]="sse"; print(json.dumps(r))' \
      "$TMP/sse.json" >>"$ROWS"
  fi
fi

# GET /v1/health while hostile clients are connected (after the event streams are closed).
if [ "$ABUSE_DURATION" != 0 ]; then
  out=$(python3 "$HERE/abuse_latency.py" --port "$PORT" --pid "$HATPD_PID" \
        --duration "$ABUSE_DURATION" 2>&1) || { echo "$out" >&2; exit 1; }
  printf '%s\n' "$out" | sed -n 's/^HATP_BENCH //p' | python3 -c '
import json, sys
for line in sys.stdin:
    r = json.loads(line); r.update(kind="abuse", target=20.0); print(json.dumps(r))' >>"$ROWS"
  echo "  abuse rows: done" >&2
fi

LOAD_AFTER=$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo "?")
[ -n "$ROWS_OUT" ] && cp "$ROWS" "$ROWS_OUT"
echo
python3 "$HERE/report.py" "$ROWS" --title \
  "hatpd $(basename "$(dirname "$(dirname "$HATPD")")") on 127.0.0.1, $(nproc) CPUs, ${DURATION}s per wrk row, $STREAMS event streams open, data dir: $([ "$MEMORY" = 1 ] && echo none || echo temporary)${EXTRA[*]:+, flags: ${EXTRA[*]}}
load average before: $LOAD_BEFORE, after: $LOAD_AFTER (other processes share these CPUs with wrk, hatpd and the clients)"
