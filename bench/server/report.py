#!/usr/bin/env python3
"""Prints the table of bench/server_bench.sh from its JSON-lines file (standard library only).

Usage: report.py ROWS.jsonl [--title TEXT]

Each line is one row: {"kind": "wrk", "name", "connections", "rps", "p50_us", "p99_us",
"errors", ...} from wrk_report.lua, or {"kind": "replan", "name", "trials", "replanned_p50_ms",
...} from replan_latency.py, or {"kind": "abuse", "phase", "p99_ms", ...} from
abuse_latency.py, with a "target" the row is compared with and "server_cpu_ms", the
CPU time hatpd used during the row (the table shows it per request or per trial: the CPU time
is 10 ms-granular, so short rows give coarse figures)."""
import json
import sys


def ms(us):
    return "%.2f" % (us / 1000.0)


def cpu_per_op(r, ops):
    """hatpd's CPU time (user + system) per request or trial, from /proc, in ms."""
    if "server_cpu_ms" not in r or not ops:
        return "-"
    return "%.3f" % (r["server_cpu_ms"] / float(ops))


def main():
    path = sys.argv[1]
    title = sys.argv[3] if len(sys.argv) > 3 and sys.argv[2] == "--title" else None
    rows = [json.loads(line) for line in open(path) if line.strip()]
    if title:
        print(title)
    head = "%-46s %6s %9s %8s %8s %8s %7s %9s  %s" % (
        "row", "conns", "req/s", "p50 ms", "p99 ms", "max ms", "errors", "cpu ms/op", "target")
    print(head)
    print("-" * len(head))
    for r in rows:
        target = r.get("target")
        verdict = ""
        if r["kind"] == "wrk":
            e = r["errors"]
            errors = e["connect"] + e["read"] + e["write"] + e["status"] + e["timeout"]
            p99_ms = r["p99_us"] / 1000.0
            if target:
                verdict = "p99 < %g ms: %s" % (target, "ok" if p99_ms < target else "MISSED")
            print("%-46s %6d %9.0f %8s %8s %8s %7d %9s  %s" % (
                r["name"], r["connections"], r["rps"], ms(r["p50_us"]), ms(r["p99_us"]),
                ms(r["max_us"]), errors, cpu_per_op(r, r["requests"]), verdict))
        elif r["kind"] == "replan":
            p50, p99 = r["replanned_p50_ms"], r["replanned_p99_ms"]
            if target:
                verdict = "p99 < %g ms: %s" % (target, "ok" if p99 < target else "MISSED")
            name = "%s (%d trials)" % (r["name"], r["trials"])
            print("%-46s %6s %9s %8.2f %8.2f %8.2f %7d %9s  %s" % (
                name, "1", "-", p50, p99, r["replanned_max_ms"], 0,
                cpu_per_op(r, r["trials"] + r.get("warmup", 0)), verdict))
            note = "  of which: update round trip p50 %.2f / p99 %.2f ms, to plan_invalidated " \
                   "p50 %.2f / p99 %.2f ms" % (r["update_rtt_p50_ms"], r["update_rtt_p99_ms"],
                                               r["invalidated_p50_ms"], r["invalidated_p99_ms"])
            if r.get("replanned_missing"):
                note += "; `replanned` event missing in %d trials" % r["replanned_missing"]
            print(note)
        elif r["kind"] == "abuse":
            if target:
                verdict = "p99 < %g ms: %s" % (target, "ok" if r["p99_ms"] < target else "MISSED")
            print("%-46s %6s %9s %8.2f %8.2f %8.2f %7d %9s  %s" % (
                "GET /v1/health during " + r["phase"], r["load_connections"], "-", r["p50_ms"],
                r["p99_ms"], r["max_ms"], r["errors"], "-", verdict))
            print("  the load: %s; %d of its requests answered in %g s; %d probe answers; "
                  "hatpd VmRSS peak %.0f MB" % (r["load"], r["load_requests"], r["duration_s"],
                                                r["samples"], r["peak_rss_kb"] / 1024.0))
    sse = [r for r in rows if r["kind"] == "sse"]
    for r in sse:
        print("event streams: %d opened, %d still open at the end, %d events and %d heartbeats "
              "received in all" % (r["streams_opened"], r["streams_open_at_end"],
                                    r["events_received"], r["heartbeats_received"]))


if __name__ == "__main__":
    main()
