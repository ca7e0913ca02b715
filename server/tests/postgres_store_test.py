#!/usr/bin/env python3
"""hatpd on the PostgreSQL store (--store postgresql://...), against a real PostgreSQL server
that the test starts from Debian's binaries (pg_server.py): the session/update/plan flow,
kill -9 and a restart on the same database, and writers posting numbered updates through
kill -9 cycles, with every acknowledged update in the journal exactly once (checked in the
database itself). Skips, saying why, when the PostgreSQL binaries are missing.
Usage: postgres_store_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import random
import signal
import sys
import threading
import time
import unittest

from hatpd_process import Hatpd, http_json
from pg_server import start_or_skip
from shared_domains import LOOP_DOMAIN

HATPD = None
PG = None  # one server for the module; a database per test


def request(port, method, path, body=None, timeout=30):
    return http_json(port, method, path, body, timeout)[:2]


def setUpModule():
    global PG
    PG = start_or_skip()


def tearDownModule():
    if PG:
        PG.stop()


class PostgresStoreTest(unittest.TestCase):
    def setUp(self):
        self.db = "t_%s" % self._testMethodName.lower()
        self.url = PG.create_database(self.db)
        self.server = Hatpd(HATPD, "--no-defaults", "--store", self.url)

    def tearDown(self):
        self.server.cleanup()

    def req(self, method, path, body=None):
        return request(self.server.port, method, path, body)

    def sql(self, text):
        return PG.psql(text, database=self.db)

    def test_flow_survives_kill9_and_restart(self):
        s = self.server.start()
        self.assertIn("store=postgresql://", s.log_text())
        st, dom = self.req("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
        self.assertEqual(st, 201, dom)
        st, sess = self.req("POST", "/v1/sessions", {"domain": dom["id"]})
        self.assertEqual(st, 201, sess)
        sid = sess["id"]
        for i in range(1, 31):
            st, body = self.req("POST", "/v1/sessions/%s/updates" % sid,
                                {"seq": i, "changes": [{"entity": "X", "attribute": "n", "value": i}]})
            self.assertEqual(st, 200, body)
            self.assertTrue(body["applied"], body)
        st, job = self.req("POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(X); step(X)"})
        self.assertEqual(st, 202, job)
        st, done = self.req("GET", "/v1/plans/%s?wait_ms=10000" % job["id"])
        self.assertEqual(done["status"], "succeeded", done)
        self.assertEqual([a["name"] for a in done["result"]["actions"]], ["step", "step"])
        st, body = self.req("POST", "/v1/sessions/%s/updates" % sid,
                            {"action_status": {"plan": job["id"], "action": 0, "status": "succeeded"}})
        self.assertTrue(body["action_status"]["effects_applied"], body)
        # What PostgreSQL holds: the 31 updates, the plan, the domain and the session.
        self.assertEqual(self.sql("SELECT count(*), min(seq), max(seq) FROM updates "
                                  "WHERE session_id = '%s'" % sid), "31|1|31")
        self.assertEqual(self.sql("SELECT count(*) FROM plans WHERE id = '%s'" % job["id"]), "1")

        s.stop(signal.SIGKILL)
        s.start()
        st, after = self.req("GET", "/v1/sessions/" + sid)
        self.assertEqual(st, 200, after)
        self.assertEqual(after["seq"], 31)
        self.assertEqual(after["world"]["X"]["n"], 31)  # 30 from the changes, +1 from the step
        st, plan = self.req("GET", "/v1/plans/" + job["id"])
        self.assertEqual(plan["status"], "succeeded")
        # A journal entry posted again after the restart is refused, not applied twice.
        st, body = self.req("POST", "/v1/sessions/%s/updates" % sid,
                            {"seq": 31, "changes": [{"entity": "X", "attribute": "n", "value": 0}]})
        self.assertEqual(st, 200, body)
        self.assertFalse(body["applied"], body)
        st, again = self.req("GET", "/v1/sessions/" + sid)
        self.assertEqual(again["world"]["X"]["n"], 31)
        # Ids stay unique across the restart (the id ceiling is in the database).
        st, sess2 = self.req("POST", "/v1/sessions", {"domain": dom["id"]})
        self.assertNotIn(sess2["id"], (sid, dom["id"], job["id"]))
        # Deleting a session deletes its journal and plans in the database.
        st, _ = self.req("DELETE", "/v1/sessions/" + sid)
        self.assertEqual(st, 200)
        self.assertEqual(self.sql("SELECT (SELECT count(*) FROM updates WHERE session_id = '%s')"
                                  " + (SELECT count(*) FROM plans WHERE session_id = '%s')"
                                  % (sid, sid)), "0")

    def test_writers_through_kill9_cycles_lose_nothing_and_apply_nothing_twice(self):
        s = self.server.start()
        st, dom = self.req("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
        sessions = [self.req("POST", "/v1/sessions", {"domain": dom["id"]})[1]["id"] for _ in range(3)]
        acked = {sid: 0 for sid in sessions}  # each writer's highest acknowledged seq
        stop = threading.Event()
        errors = []

        def writer(sid):
            seq = 1
            while not stop.is_set():
                body = {"seq": seq, "changes": [{"entity": "X", "attribute": "n", "value": seq}]}
                try:
                    st, answer = request(s.port, "POST", "/v1/sessions/%s/updates" % sid, body, timeout=5)
                except (OSError, http.client.HTTPException, TypeError):
                    time.sleep(0.02)  # down or restarting (s.port is None meanwhile): retry
                    continue
                if st == 200:
                    # applied, or refused as already applied: a retry of an update whose
                    # answer the kill cut off. Either way it is in the journal.
                    if not answer["applied"] and answer.get("last_seq", seq) < seq:
                        errors.append("seq %d refused but last_seq %s" % (seq, answer))
                    acked[sid] = seq
                    seq += 1
                elif st != 500:
                    errors.append("seq %d: %d %s" % (seq, st, answer))
                    return

        threads = [threading.Thread(target=writer, args=(sid,), daemon=True) for sid in sessions]
        for t in threads:
            t.start()
        rng = random.Random()
        seed = rng.randrange(1 << 30)
        rng.seed(seed)
        cycles = 8
        for _ in range(cycles):
            time.sleep(rng.uniform(0.2, 0.8))
            s.stop(signal.SIGKILL)
            s.start()
        time.sleep(0.5)
        stop.set()
        for t in threads:
            t.join(timeout=30)
        self.assertEqual(errors, [], "seed %d" % seed)
        sys.stderr.write("\nacknowledged %s over %d kills (seed %d)\n" % (acked, cycles, seed))
        s.stop(signal.SIGKILL)
        s.start()
        for sid in sessions:
            self.assertGreater(acked[sid], 0, "writer of %s never got an answer" % sid)
            count, distinct, top = map(int, self.sql(
                "SELECT count(*), count(DISTINCT seq), coalesce(max(seq), 0) FROM updates "
                "WHERE session_id = '%s'" % sid).split("|"))
            self.assertEqual(count, distinct)
            # 1..top with no gap, every acknowledged one included, at most one in flight more.
            self.assertEqual(count, top, "gap in the journal of %s (seed %d)" % (sid, seed))
            self.assertGreaterEqual(top, acked[sid], "acknowledged update lost (seed %d)" % seed)
            self.assertLessEqual(top, acked[sid] + 1)
            st, after = self.req("GET", "/v1/sessions/" + sid)
            self.assertEqual(after["seq"], top)
            self.assertEqual(after["world"]["X"]["n"], top)


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
