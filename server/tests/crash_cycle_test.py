"""Crash cycles (issue 16): writers post numbered updates, plan jobs and domains while hatpd is
killed with SIGKILL at random moments, 24 times, with snapshots every 40 updates so that the
cycles cross snapshots and the pruning of the journal behind them. After every restart (and at
the end): every acknowledged update is present exactly once, every acknowledged job and domain
is kept.

Each update writer has its own `source` and numbers its updates with `source_seq`; an update
whose answer was lost to a kill is sent again with the same number until it gets one, so each
(source, source_seq) is either answered "applied" once, or "duplicate" because it was applied
before the kill. Each update adds its own number to X.seen and nothing else changes the world:
the set must be exactly the numbers answered, and the session's seq (one per update applied)
its size, so a lost update and an update applied twice both fail.

    python3 crash_cycle_test.py path/to/hatpd [--seed N] [--cycles N]
"""
import http.client
import json
import os
import random
import signal
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hatpd_process import Hatpd  # noqa: E402

HATPD = None
SEED = None
CYCLES = 24
WRITERS = 3

DOMAIN = """
factdatabase { define entityAttributes Agent { dynamic atom int n; dynamic set int seen; } X = new Agent; }
HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } }
"""


class Down(Exception):
    """hatpd is not answering (killed, or not yet restarted)."""


class Cluster:
    """The server and where it listens now (its port changes at each start)."""

    def __init__(self, server):
        self.server = server
        self.lock = threading.Lock()
        self.port = server.port

    def request(self, method, path, body=None, timeout=10):
        with self.lock:
            port = self.port
        if port is None:
            raise Down()
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
            conn.request(method, path, body=json.dumps(body) if body is not None else None,
                         headers={"Content-Type": "application/json"})
            resp = conn.getresponse()
            text = resp.read()
            conn.close()
        except (OSError, http.client.HTTPException):
            raise Down()
        return resp.status, json.loads(text) if text else None


class CrashCycleTest(unittest.TestCase):
    def test_acknowledged_updates_jobs_and_domains_survive_sigkill_cycles(self):
        rng = random.Random(SEED)
        print("crash_cycle_test: seed %d, %d cycles" % (SEED, CYCLES), flush=True)
        server = Hatpd(HATPD, "--no-defaults", "--workers", "1", "--snapshot-every-updates", "40",
                       "--snapshot-every-s", "0.3", "--journal-keep", "15", "--plan-keep", "-1",
                       prefix="hatpd-crash-")
        server.start()
        c = Cluster(server)
        try:
            st, dom = c.request("POST", "/v1/domains", {"name": "count", "source": DOMAIN})
            self.assertEqual(st, 201, dom)
            st, sess = c.request("POST", "/v1/sessions", {"domain": dom["id"]})
            self.assertEqual(st, 201, sess)
            sid = sess["id"]
            applied = set()      # numbers answered "applied"
            duplicates = set()   # numbers answered "duplicate" (applied before a kill)
            jobs, domains = [], [dom["id"]]
            state_lock = threading.Lock()
            stop = threading.Event()
            errors = []

            def update_writer(w):
                q = 0
                while not stop.is_set():
                    q += 1
                    number = w * 1000000 + q
                    body = {"source": "w%d" % w, "source_seq": q,
                            "changes": [{"entity": "X", "attribute": "seen", "add": number}]}
                    while True:  # until this update has an answer
                        try:
                            st, answer = c.request("POST", "/v1/sessions/%s/updates" % sid, body)
                        except Down:
                            if stop.is_set():
                                return
                            time.sleep(0.01)
                            continue
                        if st != 200:
                            errors.append("update %d: %s %s" % (number, st, answer))
                            return
                        with state_lock:
                            (applied if answer["applied"] else duplicates).add(number)
                        break

            def job_writer():
                while not stop.is_set():
                    try:
                        st, job = c.request("POST", "/v1/sessions/%s/plans" % sid,
                                            {"goal": "step(X)"})
                    except Down:
                        time.sleep(0.01)
                        continue
                    if st in (201, 202):
                        with state_lock:
                            jobs.append(job["id"])
                    elif st != 429:  # too many in progress: try again
                        errors.append("plan: %s %s" % (st, job))
                        return
                    time.sleep(0.02)

            def domain_writer():
                k = 0
                while not stop.is_set():
                    k += 1
                    try:
                        st, d = c.request("POST", "/v1/domains",
                                          {"name": "d%d" % k, "source": DOMAIN})
                    except Down:
                        time.sleep(0.01)
                        continue
                    if st != 201:
                        errors.append("domain: %s %s" % (st, d))
                        return
                    with state_lock:
                        domains.append(d["id"])
                    time.sleep(0.1)

            threads = [threading.Thread(target=update_writer, args=(w,)) for w in range(WRITERS)]
            threads += [threading.Thread(target=job_writer), threading.Thread(target=domain_writer)]
            for t in threads:
                t.start()
            checked_jobs = 0
            for cycle in range(CYCLES):
                time.sleep(rng.uniform(0.2, 1.0))
                server.stop(signal.SIGKILL)
                with c.lock:
                    c.port = None
                with state_lock:  # everything acknowledged before the kill
                    acked = set(applied) | set(duplicates)
                    acked_jobs, acked_domains = list(jobs), list(domains)
                server.start()
                with c.lock:
                    c.port = server.port
                self.assertFalse(errors, errors)
                st, s = c.request("GET", "/v1/sessions/" + sid)
                self.assertEqual(st, 200, s)
                seen = set(s["world"]["X"]["seen"])
                self.assertFalse(acked - seen, "cycle %d: acknowledged updates lost" % cycle)
                # Only these updates change seq: one per number ever applied.
                self.assertEqual(s["seq"], len(seen), "cycle %d: an update applied twice" % cycle)
                for jid in acked_jobs[checked_jobs:]:
                    st, j = c.request("GET", "/v1/plans/" + jid)
                    self.assertEqual(st, 200, "cycle %d: job %s lost" % (cycle, jid))
                checked_jobs = len(acked_jobs)
                for did in acked_domains[-5:]:
                    st, d = c.request("GET", "/v1/domains/" + did)
                    self.assertEqual(st, 200, "cycle %d: domain %s lost" % (cycle, did))
            stop.set()
            for t in threads:
                t.join(30)
            self.assertFalse(errors, errors)
            # The end: after a last kill, the world holds exactly the numbers answered.
            server.stop(signal.SIGKILL)
            server.start()
            with c.lock:
                c.port = server.port
            st, s = c.request("GET", "/v1/sessions/" + sid)
            seen = set(s["world"]["X"]["seen"])
            self.assertEqual(applied & duplicates, set(), "a number answered both ways")
            self.assertEqual(seen, applied | duplicates)
            self.assertEqual(s["seq"], len(seen))
            for jid in jobs:
                st, _ = c.request("GET", "/v1/plans/" + jid)
                self.assertEqual(st, 200, "job %s lost" % jid)
            for did in domains:
                st, _ = c.request("GET", "/v1/domains/" + did)
                self.assertEqual(st, 200, "domain %s lost" % did)
            log = server.log_text()
            snapshots = log.count("retention: session %s:" % sid)
            print("crash_cycle_test: %d updates (%d answered duplicate after a kill), %d jobs, "
                  "%d domains, %d journal prunings" % (len(seen), len(duplicates), len(jobs),
                                                       len(domains), snapshots), flush=True)
            self.assertGreater(snapshots, CYCLES // 2, "the cycles did not cross snapshots")
        finally:
            stop.set()
            server.cleanup()


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    if "--seed" in sys.argv:
        i = sys.argv.index("--seed")
        SEED = int(sys.argv[i + 1])
        del sys.argv[i:i + 2]
    if "--cycles" in sys.argv:
        i = sys.argv.index("--cycles")
        CYCLES = int(sys.argv[i + 1])
        del sys.argv[i:i + 2]
    if SEED is None:
        SEED = random.SystemRandom().randrange(1 << 30)
    unittest.main()
