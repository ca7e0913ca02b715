-- wrk script of bench/server_bench.sh.
-- Without HATP_BENCH_BODY: plain GETs of the URL given to wrk (e.g. /v1/health).
-- With HATP_BENCH_BODY=FILE: POSTs FILE as the JSON body (e.g. the stateless POST /v1/plan).
-- Either way, done() prints one JSON line (prefix "HATP_BENCH ") that server_bench.sh collects:
-- requests, duration, errors and latency percentiles in microseconds.
local body_file = os.getenv("HATP_BENCH_BODY")
if body_file and body_file ~= "" then
  local f = assert(io.open(body_file, "rb"))
  wrk.method = "POST"
  wrk.body = f:read("*a")
  f:close()
  wrk.headers["Content-Type"] = "application/json"
end

function done(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'HATP_BENCH {"requests": %d, "duration_us": %d, "rps": %.1f, ' ..
    '"p50_us": %d, "p90_us": %d, "p99_us": %d, "max_us": %d, "mean_us": %.1f, ' ..
    '"errors": {"connect": %d, "read": %d, "write": %d, "status": %d, "timeout": %d}}\n',
    summary.requests, summary.duration, summary.requests / (summary.duration / 1e6),
    latency:percentile(50), latency:percentile(90), latency:percentile(99), latency.max,
    latency.mean, e.connect, e.read, e.write, e.status, e.timeout))
end
