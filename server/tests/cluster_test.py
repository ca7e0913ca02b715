#!/usr/bin/env python3
"""Three hatpd nodes on one PostgreSQL database (--store postgresql://... --node-id N), against a
real server started by the test (pg_server.py): one owner per session, 307 redirects to it from
the other nodes (routes, plans, the event stream), GET /v1/cluster and health, ids unique
across nodes; failover: the owner killed with SIGKILL, another node serving the session
within the lease time with nothing acknowledged lost; and crash cycles: writers on random
nodes while nodes are killed and restarted 20 times, every acknowledged update journaled once. Skips, saying why, without PostgreSQL.
Usage: cluster_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import random
import signal
import socket
import sys
import threading
import time
import os
import unittest
from urllib.parse import urlsplit

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python"))
from hatp_client import Client  # noqa: E402  (the Python client follows the redirects)
from hatpd_process import Hatpd, http_json
from pg_server import start_or_skip
from shared_domains import LOOP_DOMAIN

HATPD = None
PG = None
# Short in the failover test, which measures it; longer elsewhere, so that a heartbeat delayed
# by a loaded machine (the suite runs tests in parallel) never costs a node its leases.
FAILOVER_LEASE_MS = 1500
LEASE_MS = 5000

request = http_json


def follow(port, method, path, body=None, hops=3):
    """The request, following 307s as a client does: (status, body, ports visited)."""
    visited = [port]
    for _ in range(hops + 1):
        st, answer, headers = request(port, method, path, body)
        if st != 307:
            return st, answer, visited
        target = urlsplit(headers["Location"])
        port = target.port
        path = target.path + ("?" + target.query if target.query else "")
        visited.append(port)
    raise AssertionError("more than %d redirects: %s" % (hops, visited))


def setUpModule():
    global PG
    PG = start_or_skip()


def tearDownModule():
    if PG:
        PG.stop()


class ClusterTest(unittest.TestCase):
    def setUp(self):
        self.db = "c_%s" % self._testMethodName.lower()
        self.url = PG.create_database(self.db)
        lease = FAILOVER_LEASE_MS if "failover" in self._testMethodName else LEASE_MS
        self.nodes = [Hatpd(HATPD, "--no-defaults", "--store", self.url, "--node-id", str(n),
                            "--lease-ms", str(lease)) for n in (1, 2, 3)]
        for node in self.nodes:
            node.start()

    def tearDown(self):
        for node in self.nodes:
            node.cleanup()

    def make_session(self, node):
        st, dom, _ = request(node.port, "POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
        self.assertEqual(st, 201, dom)
        st, sess, _ = request(node.port, "POST", "/v1/sessions", {"domain": dom["id"]})
        self.assertEqual(st, 201, sess)
        return dom["id"], sess["id"]

    def test_owner_redirects_cluster_view_and_unique_ids(self):
        n1, n2, n3 = self.nodes
        dom, sid = self.make_session(n1)
        # The owner serves it; the others redirect there, keeping method, path and query.
        st, body, _ = request(n1.port, "GET", "/v1/sessions/" + sid)
        self.assertEqual(st, 200, body)
        st, body, headers = request(n2.port, "GET", "/v1/sessions/%s?x=1" % sid)
        self.assertEqual(st, 307, body)
        self.assertEqual(headers["Location"], "http://127.0.0.1:%d/v1/sessions/%s?x=1" % (n1.port, sid))
        self.assertEqual(body["error"]["code"], "moved")
        # An update posted to another node lands once, on the owner, through the redirect.
        st, body, visited = follow(n3.port, "POST", "/v1/sessions/%s/updates" % sid,
                                   {"seq": 1, "changes": [{"entity": "X", "attribute": "n", "value": 7}]})
        self.assertEqual((st, body["applied"]), (200, True), body)
        self.assertEqual(visited, [n3.port, n1.port])
        self.assertEqual(PG.psql("SELECT count(*) FROM updates", database=self.db), "1")
        # Plans: made on the owner, read anywhere.
        st, job, visited = follow(n2.port, "POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(X)"})
        self.assertEqual(st, 202, job)
        st, plan, visited = follow(n2.port, "GET", "/v1/plans/%s?wait_ms=10000" % job["id"])
        self.assertEqual(plan["status"], "succeeded", plan)
        self.assertEqual(visited, [n2.port, n1.port])
        # The event stream redirects too.
        with socket.create_connection(("127.0.0.1", n2.port), timeout=10) as sock:
            sock.sendall(("GET /v1/sessions/%s/events HTTP/1.1\r\nHost: x\r\n\r\n" % sid).encode())
            head = sock.recv(4096).decode()
        self.assertTrue(head.startswith("HTTP/1.1 307"), head)
        self.assertIn("Location: http://127.0.0.1:%d/v1/sessions/%s/events" % (n1.port, sid), head)
        # Unknown sessions are 404 everywhere, not redirected.
        st, body, _ = request(n2.port, "GET", "/v1/sessions/s999999")
        self.assertEqual(st, 404, body)

        st, view, _ = request(n3.port, "GET", "/v1/cluster")
        self.assertEqual(st, 200, view)
        self.assertEqual(view["node_id"], "3")
        self.assertEqual([n["node_id"] for n in view["nodes"]], ["1", "2", "3"])
        self.assertTrue(all(n["alive"] for n in view["nodes"]), view)
        self.assertEqual(view["nodes"][0]["advertise"], "127.0.0.1:%d" % n1.port)
        self.assertEqual([(l["session"], l["node_id"], l["epoch"]) for l in view["leases"]], [(sid, "1", 1)])
        st, health, _ = request(n1.port, "GET", "/v1/health")
        self.assertEqual(health["cluster"]["node_id"], "1")
        self.assertEqual(health["cluster"]["owned_sessions"], [sid])
        self.assertEqual(health["cluster"]["database"]["state"], "ok")

        # A domain made on node 1 is usable on node 3, which started before it existed; ids made
        # on several nodes at once never collide.
        ids, lock = [], threading.Lock()

        def create(node):
            for _ in range(20):
                st, sess, _ = request(node.port, "POST", "/v1/sessions", {"domain": dom})
                self.assertEqual(st, 201, sess)
                with lock:
                    ids.append(sess["id"])

        threads = [threading.Thread(target=create, args=(n,)) for n in self.nodes]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(len(set(ids)), 60, sorted(ids))
        self.assertNotIn(sid, ids)
        # Each is served by the node that made it.
        st, view, _ = request(n1.port, "GET", "/v1/cluster")
        self.assertEqual(sorted(n["leases"] for n in view["nodes"]), [20, 20, 21])

    def test_failover_after_kill9_keeps_every_acknowledged_update(self):
        n1, n2, n3 = self.nodes
        dom, sid = self.make_session(n1)
        for seq in range(1, 21):
            st, body, _ = request(n1.port, "POST", "/v1/sessions/%s/updates" % sid,
                                  {"seq": seq, "changes": [{"entity": "X", "attribute": "n", "value": seq}]})
            self.assertTrue(body["applied"], body)
        st, job, _ = request(n1.port, "POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(X); step(X)"})
        st, plan, _ = request(n1.port, "GET", "/v1/plans/%s?wait_ms=10000" % job["id"])
        self.assertEqual(plan["status"], "succeeded", plan)

        n1.stop(signal.SIGKILL)
        killed = time.time()
        # Clients keep asking node 2; until the lease ends they are sent to the dead owner.
        served = None
        while time.time() - killed < 10:
            try:
                st, body, visited = follow(n2.port, "GET", "/v1/sessions/" + sid)
            except OSError:
                time.sleep(0.05)  # redirected to the dead node: try again
                continue
            if st == 200:
                served = time.time() - killed
                break
            self.assertIn(st, (503,), body)
            time.sleep(0.05)
        self.assertIsNotNone(served, "no node took the session over")
        # The lease time plus a heartbeat and a reload, with room for a loaded machine.
        self.assertLess(served, FAILOVER_LEASE_MS / 1000 + 3.0, "failover took %.2f s" % served)
        sys.stderr.write("\nfailover: served again %.0f ms after kill -9 (lease %d ms)\n"
                         % (served * 1000, FAILOVER_LEASE_MS))
        new_owner = visited[-1]
        self.assertIn(new_owner, (n2.port, n3.port))
        self.assertEqual(body["seq"], 20)
        self.assertEqual(body["world"]["X"]["n"], 20)
        self.assertEqual(body["current_plan"]["id"], job["id"])
        # The new owner goes on: the journal continues, duplicates are refused.
        st, body, _ = follow(n3.port, "POST", "/v1/sessions/%s/updates" % sid,
                             {"seq": 20, "changes": [{"entity": "X", "attribute": "n", "value": 0}]})
        self.assertFalse(body["applied"], body)
        st, body, _ = follow(n3.port, "POST", "/v1/sessions/%s/updates" % sid,
                             {"seq": 21, "changes": [{"entity": "X", "attribute": "n", "value": 21}]})
        self.assertTrue(body["applied"], body)
        st, plan, _ = follow(n3.port, "GET", "/v1/plans/" + job["id"])
        self.assertEqual(plan["status"], "succeeded")
        st, view, _ = request(n2.port, "GET", "/v1/cluster")
        lease = [l for l in view["leases"] if l["session"] == sid][0]
        self.assertEqual(lease["epoch"], 2)
        self.assertEqual(lease["node_id"], "2" if new_owner == n2.port else "3")
        self.assertFalse([n for n in view["nodes"] if n["node_id"] == "1"][0]["alive"])
        # The old owner restarted (same node id) does not take it back: it redirects.
        n1.start()
        st, body, visited = follow(n1.port, "GET", "/v1/sessions/" + sid)
        self.assertEqual(st, 200, body)
        self.assertEqual(visited, [n1.port, new_owner])
        self.assertEqual(body["seq"], 21)
        self.assertEqual(PG.psql("SELECT count(*), count(DISTINCT seq) FROM updates "
                                 "WHERE session_id = '%s'" % sid, database=self.db), "21|21")

    def test_python_client_follows_redirects(self):
        n1, n2, n3 = self.nodes
        dom, sid = self.make_session(n1)
        client = Client(n2.url)  # not the owner
        with client.events(sid) as stream:
            self.assertTrue(stream.wait_connected())
            answer = client.post_update(sid, changes=[{"entity": "X", "attribute": "n", "value": 5}], seq=1)
            self.assertTrue(answer["applied"], answer)
            event = stream.wait_for(lambda e: e.type == "update_applied", timeout=10)
            self.assertEqual(event.data["seq"], 1)
        self.assertEqual(client.get_session(sid)["world"]["X"]["n"], 5)
        job = client.request_plan(sid, "step(X)")
        self.assertEqual(client.wait_plan(job["id"])["status"], "succeeded")

    def test_writers_on_random_nodes_through_20_kill9_cycles(self):
        """Writers post numbered updates to random nodes (following redirects) while a random
        node is killed with SIGKILL and restarted, 20 times: every acknowledged update is in the
        journal exactly once, with no gap, and the session's owner serves all of them."""
        dom, _ = self.make_session(self.nodes[0])
        sessions = []
        for node in self.nodes:
            st, sess, _ = request(node.port, "POST", "/v1/sessions", {"domain": dom})
            self.assertEqual(st, 201, sess)
            sessions.append(sess["id"])
        acked = {sid: 0 for sid in sessions}
        stop = threading.Event()
        errors = []
        rng = random.Random()
        seed = rng.randrange(1 << 30)
        rng.seed(seed)

        def writer(sid, wrng):
            seq = 1
            while not stop.is_set():
                node = wrng.choice(self.nodes)
                body = {"seq": seq, "changes": [{"entity": "X", "attribute": "n", "value": seq}]}
                try:
                    if node.port is None:
                        raise OSError("down")
                    st, answer, _ = follow(node.port, "POST", "/v1/sessions/%s/updates" % sid, body)
                except (OSError, http.client.HTTPException, AssertionError):
                    time.sleep(0.02)
                    continue
                if st == 200:
                    if not answer["applied"] and answer.get("last_seq", seq) < seq:
                        errors.append("%s seq %d refused: %s" % (sid, seq, answer))
                    acked[sid] = seq
                    seq += 1
                elif st not in (500, 503):
                    errors.append("%s seq %d: %d %s" % (sid, seq, st, answer))
                    return
                else:
                    time.sleep(0.02)

        threads = [threading.Thread(target=writer, args=(sid, random.Random(seed + i)), daemon=True)
                   for i, sid in enumerate(sessions)]
        for t in threads:
            t.start()
        for _ in range(20):
            time.sleep(rng.uniform(0.1, 0.6))
            victim = rng.choice(self.nodes)
            victim.stop(signal.SIGKILL)
            time.sleep(rng.uniform(0.0, 0.3))
            victim.start()
        # Let every session find a live owner again and the writers get through.
        deadline = time.time() + 3 * LEASE_MS / 1000
        marks = dict(acked)
        while time.time() < deadline and any(acked[s] <= marks[s] for s in sessions):
            time.sleep(0.1)
        stop.set()
        for t in threads:
            t.join(timeout=30)
        self.assertEqual(errors, [], "seed %d" % seed)
        sys.stderr.write("\nacknowledged %s over 20 kills (seed %d)\n" % (acked, seed))
        for sid in sessions:
            self.assertGreater(acked[sid], marks[sid], "%s stalled after the kills (seed %d)" % (sid, seed))
            count, distinct, top = map(int, PG.psql(
                "SELECT count(*), count(DISTINCT seq), coalesce(max(seq), 0) FROM updates "
                "WHERE session_id = '%s'" % sid, database=self.db).split("|"))
            self.assertEqual(count, distinct)
            self.assertEqual(count, top, "gap in the journal of %s (seed %d)" % (sid, seed))
            self.assertGreaterEqual(top, acked[sid], "acknowledged update lost (seed %d)" % seed)
            self.assertLessEqual(top, acked[sid] + 1)
            st, after, _ = follow(self.nodes[0].port, "GET", "/v1/sessions/" + sid)
            self.assertEqual(st, 200, after)
            self.assertEqual(after["seq"], top, "seed %d" % seed)
            self.assertEqual(after["world"]["X"]["n"], top)


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
