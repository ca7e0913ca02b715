#!/usr/bin/env python3
"""Occupancy-update throughput over HTTP (issue 19): point clouds posted to
POST /v1/sessions/{id}/updates of a library session (0.05 m voxels), one cloud per request on
a keep-alive connection, each answered once journaled and inserted into the octree with ray
casting. The clouds are those of bench/gtp's gtp_bench (a simulated depth sensor in the
library: rays to the floor and walls, 0.5 to 4 m), so the two figures compare: gtp_bench
measures the insertion alone, this the whole path (HTTP, JSON, base64, checks, the journal's
SQLite commit, the insertion, the plan re-check).

Usage: occupancy_http.py HATPD [--points 1000,5000,20000] [--clouds 10] [--plan]
Starts its own hatpd (temporary data directory). With --plan, a plan of the session is being
executed while the clouds arrive (each update re-checks its stored solutions where the map
changed; a cloud that invalidates it starts a replan, and clouds that arrive while that
searches are journaled and answered at once, then applied when the search ends). Prints a
table: points per cloud, clouds, points/s (until the map has every cloud), ms per update
(the HTTP round trip) p50 / p99.""" 
import argparse
import base64
import http.client
import json
import os
import random
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(ROOT, "server", "tests"))
from hatpd_process import Hatpd  # noqa: E402


def read(*parts):
    with open(os.path.join(ROOT, *parts)) as f:
        return f.read()


def sensor_cloud(rng, n):
    """n points seen from a random origin 1.2 m up: the library's floor and walls, 0.5-4 m."""
    ox, oy, oz = rng.uniform(0, 6), rng.uniform(-2, 2), 1.2
    flat = []
    while len(flat) < 3 * n:
        d = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.6, 0.2)]
        norm = sum(c * c for c in d) ** 0.5
        t = rng.uniform(0.5, 4.0) / norm
        x, y, z = ox + t * d[0], oy + t * d[1], max(0.0, oz + t * d[2])
        if -3.5 <= x <= 9.5 and -5.2 <= y <= 5.0:  # the map's limits (bounds + 2 m)
            flat += [x, y, z]
    return {"type": "cloud", "origin": [ox, oy, oz],
            "points": base64.b64encode(struct.pack("<%df" % len(flat), *flat)).decode()}


def percentile(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("hatpd")
    ap.add_argument("--points", default="1000,5000,20000")
    ap.add_argument("--clouds", type=int, default=10)
    ap.add_argument("--plan", action="store_true")
    args = ap.parse_args()
    server = Hatpd(args.hatpd, "--no-defaults", prefix="hatpd-occ-bench-").start()
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=120)

    def call(method, path, body=None):
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers={"Content-Type": "application/json"})
        r = conn.getresponse()
        text = r.read()
        return r.status, json.loads(text) if text else None

    scene = json.loads(read("examples", "library", "scene.json"))
    scene.pop("$schema", None)
    st, d = call("POST", "/v1/domains", {"name": "library", "source": read("examples", "library", "library.hatp")})
    rows = []
    try:
        for n in [int(x) for x in args.points.split(",")]:
            st, s = call("POST", "/v1/sessions", {"domain": d["id"], "scene": scene,
                                                  "state": read("examples", "library", "problem.hatp")})
            sid = s["id"]
            if args.plan:
                st, job = call("POST", "/v1/sessions/%s/execute" % sid,
                               {"goal": "BringBook(book1, H1)", "options": {"mode": "first"}})
                call("GET", "/v1/plans/%s?wait_ms=30000" % job["id"])
            rng = random.Random(7)
            bodies = [json.dumps({"occupancy": [sensor_cloud(rng, n)]}) for _ in range(args.clouds)]
            times = []
            start = time.perf_counter()
            for body in bodies:
                t = time.perf_counter()
                conn.request("POST", "/v1/sessions/%s/updates" % sid, body=body,
                             headers={"Content-Type": "application/json"})
                r = conn.getresponse()
                answer = r.read()
                if r.status != 200:
                    raise SystemExit("update refused: %s" % answer[:300])
                times.append((time.perf_counter() - t) * 1000)
            # Clouds that arrive while a replan searches are journaled at once and applied
            # when it ends: the rate counts until the map has them all.
            while True:
                st, occ = call("GET", "/v1/sessions/%s/occupancy" % sid)
                if occ["pending_changes"] == 0:
                    break
                time.sleep(0.005)
            total = time.perf_counter() - start
            rows.append((n, args.clouds, n * args.clouds / total, percentile(times, 0.5),
                         percentile(times, 0.99), occ["occupied"]))
    finally:
        conn.close()
        server.cleanup()
    print("| points per cloud | clouds | points/s | ms per update p50 | p99 | occupied leaves after |")
    print("|--:|--:|--:|--:|--:|--:|")
    for n, c, rate, p50, p99, leaves in rows:
        print("| %d | %d | %.1fk | %.1f | %.1f | %d |" % (n, c, rate / 1000, p50, p99, leaves))


if __name__ == "__main__":
    main()
