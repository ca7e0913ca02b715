#!/usr/bin/env python3
"""Restart cost against history (issue 16, defect 12): per row, a fresh data directory gets N
updates to one session (over HTTP, as a client would send them) and P plan versions; then hatpd
is killed with SIGKILL and started again on the same data. Prints, per row, the time from the
start of the process to its first answer, its VmRSS before the kill and after the restart, the
size of the database, and checks that the session came back whole (seq and world).

    bench/server/restart_bench.py [--hatpd build-release/server/hatpd] [--updates 10000,100000,300000]
        [--plans 1000] [--clients 4] [--clean] [--restart-hatpd PATH] [-- extra hatpd flags]

--clean stops with SIGTERM instead of SIGKILL (a clean stop writes the snapshots first).
--restart-hatpd restarts with another build (an upgrade: e.g. data written by an older one).
Standard library only."""
import argparse
import http.client
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "server", "tests"))
from hatpd_process import Hatpd  # noqa: E402
sys.path.insert(0, HERE)
from abuse_latency import rss_kb  # noqa: E402

DOMAIN = """
factdatabase {
  define entityAttributes Agent { dynamic atom int n; dynamic atom int m; dynamic atom Agent peer; }
  X = new Agent; Y = new Agent;
}
HTN {
  action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
}
"""


class Client:
    """One keep-alive connection."""

    def __init__(self, port):
        self.port = port
        self.conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)

    def request(self, method, path, body=None):
        data = json.dumps(body) if body is not None else None
        for attempt in range(3):
            try:
                self.conn.request(method, path, body=data,
                                  headers={"Content-Type": "application/json"})
                resp = self.conn.getresponse()
                text = resp.read()
                return resp.status, json.loads(text) if text else None
            except (http.client.HTTPException, OSError):
                self.conn.close()
                self.conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
                if attempt == 2:
                    raise


def fill(port, sid, updates, clients):
    """`updates` updates over `clients` connections; each sets X.m and Y.m (and X.peer)."""
    def work(first, count):
        c = Client(port)
        for i in range(first, first + count):
            body = {"changes": [{"entity": "X", "attribute": "m", "value": i},
                                {"entity": "Y", "attribute": "m", "value": -i},
                                {"entity": "X", "attribute": "peer", "value": "Y" if i % 2 else "X"}]}
            st, answer = c.request("POST", "/v1/sessions/%s/updates" % sid, body)
            if st != 200 or not answer.get("applied"):
                raise RuntimeError("update %d: %s %s" % (i, st, answer))
    per = updates // clients
    threads = [threading.Thread(target=work, args=(1 + k * per, per if k < clients - 1 else updates - per * k))
               for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def plan_versions(port, sid, plans):
    c = Client(port)
    for _ in range(plans):
        st, job = c.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(X)"})
        if st not in (200, 201, 202):
            raise RuntimeError("plan: %s %s" % (st, job))
        st, done = c.request("GET", "/v1/plans/%s?wait_ms=10000" % job["id"])
        if st != 200:
            raise RuntimeError("plan %s: %s" % (job["id"], done))


def session_state(port, sid):
    st, sess = Client(port).request("GET", "/v1/sessions/" + sid)
    if st != 200:
        raise RuntimeError("session: %s %s" % (st, sess))
    return sess["seq"], sess["world"]


def row(binary, updates, plans, clients, clean, extra, restart_binary=None, restart_extra=None):
    data_dir = tempfile.mkdtemp(prefix="hatpd-restart-")
    server = Hatpd(binary, "--no-defaults", *extra, data_dir=data_dir, start_timeout=600)
    try:
        server.start()
        c = Client(server.port)
        st, dom = c.request("POST", "/v1/domains", {"name": "counter", "source": DOMAIN})
        st, sess = c.request("POST", "/v1/sessions", {"domain": dom["id"]})
        sid = sess["id"]
        t0 = time.perf_counter()
        fill(server.port, sid, updates, clients)
        plan_versions(server.port, sid, plans)
        fill_s = time.perf_counter() - t0
        time.sleep(2.0)  # the snapshotter's round, if any
        before = session_state(server.port, sid)
        rss_before = rss_kb(server.proc.pid)
        server.stop(signal.SIGTERM if clean else signal.SIGKILL)
        db = sum(os.path.getsize(os.path.join(data_dir, f)) for f in os.listdir(data_dir)
                 if f.startswith("hatpd.sqlite"))
        if restart_binary:  # an upgrade: the data of one build, restarted by another
            server.binary = restart_binary
            server.extra = ["--no-defaults"] + list(restart_extra or [])
        t1 = time.perf_counter()
        server.start()  # returns once the port is written: recovery is done
        st, _ = Client(server.port).request("GET", "/v1/health")
        restart_s = time.perf_counter() - t1
        rss_after = rss_kb(server.proc.pid)
        after = session_state(server.port, sid)
        ok = "yes" if after == before else "NO"
        return {"updates": updates, "plans": plans, "fill_s": fill_s, "db_mb": db / 1e6,
                "restart_s": restart_s, "rss_before_mb": rss_before / 1024.0,
                "rss_after_mb": rss_after / 1024.0, "same": ok}
    finally:
        server.stop(signal.SIGKILL)
        shutil.rmtree(data_dir, ignore_errors=True)


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1:]
        argv = argv[:argv.index("--")]
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--hatpd", default=os.path.join(ROOT, "build-release", "server", "hatpd"))
    p.add_argument("--updates", default="10000,100000,300000")
    p.add_argument("--plans", type=int, default=1000)
    p.add_argument("--clients", type=int, default=4)
    p.add_argument("--clean", action="store_true", help="stop with SIGTERM, not SIGKILL")
    p.add_argument("--restart-hatpd", default=None,
                   help="restart with this hatpd instead (an upgrade); its flags after '--restart-flags'")
    p.add_argument("--restart-flags", default="", help="space-separated flags of --restart-hatpd")
    a = p.parse_args(argv)
    print("restart_bench: %s, %s, %d plan versions per row, hatpd flags: %s%s"
          % (a.hatpd, "SIGTERM" if a.clean else "SIGKILL", a.plans, " ".join(extra) or "(none)",
             ", restarted by " + a.restart_hatpd if a.restart_hatpd else ""))
    print("| updates | plan versions | fill s | db MB | restart s | VmRSS before MB | VmRSS after MB | after/before | same session |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|:---:|")
    for n in [int(x) for x in a.updates.split(",") if x]:
        r = row(a.hatpd, n, a.plans, a.clients, a.clean, extra, a.restart_hatpd,
                a.restart_flags.split())
        print("| %d | %d | %.1f | %.1f | %.2f | %.1f | %.1f | %.2f | %s |" % (
            r["updates"], r["plans"], r["fill_s"], r["db_mb"], r["restart_s"], r["rss_before_mb"],
            r["rss_after_mb"], r["rss_after_mb"] / max(r["rss_before_mb"], 1e-9), r["same"]))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
