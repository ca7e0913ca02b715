#!/usr/bin/env python3
"""Tests of the Python client against a real hatpd started on an ephemeral port.
Usage: test_client.py PATH_TO_HATPD [unittest args] (or HATPD=... in the environment)."""
import os
import sys
import time
import unittest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..")
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "server", "tests"))

from hatp_client import Client, Event, HatpError, TransportError  # noqa: E402
from hatpd_process import Hatpd as HatpdProcess  # noqa: E402
from shared_domains import LOOP_DOMAIN as LOOP  # noqa: E402

HATPD = os.environ.get("HATPD")
with open(os.path.join(ROOT, "examples", "dwr", "problem.hatp")) as f:
    DWR_STATE = f.read()
DWR_GOAL = "Transport(C1,P21); Transport(C2,P22)"
# R1 moves to L2: the first plan's Load(K1,R1,C1) at L1 no longer applies.
MOVE_R1 = [
    {"entity": "R1", "attribute": "at", "value": "L2"},
    {"entity": "L1", "attribute": "occupied", "value": False},
    {"entity": "L2", "attribute": "occupied", "value": True},
]
COUNTER = ("factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }\n"
           "HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } }")


def start_hatpd(*extra, env=None):
    """hatpd on an ephemeral port with a temporary data directory; cleanup() stops it."""
    return HatpdProcess(HATPD, "--heartbeat-ms", "500", *extra, env=env,
                        prefix="hatp-pyclient-").start()


class ClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = start_hatpd()
        cls.c = Client(cls.server.url, timeout=20)

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def new_dwr_session(self, name):
        """A fresh DWR session (the default one is shared with other tests)."""
        return self.c.create_session(self.c.find_session("dwr")["domain"], name=name, state=DWR_STATE)

    # ------------------------------------------------------------------ simple routes

    def test_health_and_version(self):
        self.assertEqual(self.c.health()["status"], "ok")
        v = self.c.version()
        self.assertEqual((v["api"], v["name"]), ("v1", "hatpd"))

    def test_default_sessions(self):
        names = {s["name"]: s for s in self.c.list_sessions()}
        self.assertIn("dwr", names)
        self.assertIn("cleantable", names)
        info = self.c.get_session(names["dwr"]["id"])
        self.assertEqual(info["world"]["R1"]["@type"], "Agent")
        domains = {d["name"] for d in self.c.list_domains()}
        self.assertTrue({"dwr", "cleantable"} <= domains)

    def test_domain_lifecycle_and_errors(self):
        d = self.c.create_domain(COUNTER, name="counter-py")
        self.assertEqual(d["summary"]["actions"], ["step"])
        self.assertEqual(self.c.get_domain(d["id"])["source"], COUNTER)
        s = self.c.create_session(d["id"], name="counter-session")
        with self.assertRaises(HatpError) as cm:
            self.c.delete_domain(d["id"])
        self.assertEqual((cm.exception.status, cm.exception.code), (409, "in_use"))
        self.assertEqual(cm.exception.details["session"], s["id"])
        self.assertEqual(self.c.delete_session(s["id"]), {"deleted": s["id"]})
        self.assertEqual(self.c.delete_domain(d["id"]), {"deleted": d["id"]})
        with self.assertRaises(HatpError) as cm:
            self.c.get_domain(d["id"])
        self.assertEqual(cm.exception.code, "not_found")

        with self.assertRaises(HatpError) as cm:
            self.c.create_domain("factdatabase {\n  define entityType A\n}", name="bad")
        e = cm.exception
        self.assertEqual((e.status, e.code), (400, "invalid_domain"))
        diag = e.details["diagnostics"][0]
        self.assertEqual((diag["file"], diag["line"]), ("bad", 3))

    def test_schema_error_carries_path(self):
        with self.assertRaises(HatpError) as cm:
            self.c.request_plan("s2", DWR_GOAL, options={"mode": "fastest"})
        self.assertEqual(cm.exception.code, "invalid_request")
        self.assertEqual(cm.exception.details["path"], "/options/mode")

    def test_unreachable_server_is_a_transport_error(self):
        import socket
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        with self.assertRaises(TransportError):
            Client("http://127.0.0.1:%d" % port, timeout=2).health()

    def test_beliefs_and_divergences(self):
        dwr = self.c.find_session("dwr")
        s = self.c.create_session(dwr["domain"], name="k2-confused", state=DWR_STATE,
                                  beliefs={"K2": [{"entity": "C1", "attribute": "in", "value": "L2"}]})
        try:
            b = self.c.get_beliefs(s["id"], "K2")
            self.assertEqual(b["beliefs"]["C1"]["in"], "L2")
            self.assertEqual(self.c.get_divergences(s["id"]),
                             {"K2": [{"attribute": "in", "belief": "L2", "entity": "C1", "known": True,
                                      "world": "L1"}]})
            with self.assertRaises(HatpError) as cm:
                self.c.get_beliefs(s["id"], "NOPE")
            self.assertEqual(cm.exception.status, 404)
        finally:
            self.c.delete_session(s["id"])

    # ------------------------------------------------------------------ plans

    def test_plan_long_poll_and_team_view(self):
        s = self.new_dwr_session("plan-py")
        try:
            job = self.c.request_plan(s["id"], DWR_GOAL)
            self.assertIn(job["status"], ("queued", "running", "succeeded"))
            done = self.c.wait_plan(job["id"], timeout_s=30)
            self.assertEqual(done["status"], "succeeded")
            r = done["result"]
            self.assertEqual(r["status"], "optimal")
            self.assertEqual(r["cost"], 21)
            self.assertEqual(set(r["streams"]), {"R1", "K1", "K2"})
            self.assertEqual(len(r["schedule"]), len(r["actions"]))
            self.assertGreater(r["makespan"], 0)
            self.assertEqual(self.c.get_session(s["id"])["current_plan"]["id"], job["id"])
        finally:
            self.c.delete_session(s["id"])

    def test_cancel_plan(self):
        d = self.c.create_domain(LOOP, name="loop-py")
        s = self.c.create_session(d["id"])
        try:
            job = self.c.request_plan(s["id"], "Forever(X)", options={"time_limit_ms": 60000, "depth_limit": 1000000})
            still = self.c.get_plan(job["id"], wait_ms=200)
            self.assertIn(still["status"], ("queued", "running"))
            self.assertEqual(self.c.cancel_plan(job["id"])["status"], "cancelling")
            self.assertEqual(self.c.wait_plan(job["id"], timeout_s=20)["status"], "cancelled")
            with self.assertRaises(HatpError) as cm:
                self.c.cancel_plan(job["id"])
            self.assertEqual((cm.exception.status, cm.exception.code), (409, "finished"))
        finally:
            self.c.delete_session(s["id"])
            self.c.delete_domain(d["id"])

    def test_stateless_plan(self):
        dwr = self.c.find_session("dwr")
        source = self.c.get_domain(dwr["domain"])["source"]
        r = self.c.plan(source, DWR_GOAL, state=DWR_STATE)
        self.assertEqual((r["status"], r["cost"]), ("optimal", 21))
        r = self.c.plan(source, DWR_GOAL, state=DWR_STATE,
                        functions={"costToMove": 0}, options={"mode": "first"})
        self.assertEqual((r["status"], r["cost"]), ("first", 12))
        with self.assertRaises(HatpError) as cm:
            self.c.plan(source, "Nope(C1)", state=DWR_STATE)
        self.assertEqual(cm.exception.code, "invalid_goal")

    def test_update_sequence_numbers(self):
        s = self.new_dwr_session("seq-py")
        try:
            u = self.c.post_update(s["id"], changes=[{"entity": "L2", "attribute": "occupied", "value": True}],
                                   seq=5, source="py-test")
            self.assertEqual((u["applied"], u["seq"]), (True, 5))
            again = self.c.post_update(s["id"], changes=[{"entity": "L2", "attribute": "occupied", "value": True}],
                                       seq=5)
            self.assertEqual((again["applied"], again["last_seq"]), (False, 5))
            with self.assertRaises(HatpError) as cm:
                self.c.post_update(s["id"], changes=[{"entity": "Y", "attribute": "at", "value": "L1"}])
            self.assertEqual(cm.exception.code, "invalid_update")
            self.assertEqual(cm.exception.details["path"], "/changes/0")
        finally:
            self.c.delete_session(s["id"])

    # ------------------------------------------------------------------ events

    def test_events_plan_update_replan(self):
        s = self.new_dwr_session("events-py")
        try:
            with self.c.events(s["id"]) as events:
                self.assertTrue(events.wait_connected())
                job = self.c.request_plan(s["id"], DWR_GOAL)
                found = events.wait_for(lambda e: e.type == "plan_found", timeout=30)
                self.assertEqual((found.data["plan"], found.data["cost"]), (job["id"], 21))
                self.c.post_update(s["id"], changes=MOVE_R1, source="tracker")
                invalid = events.wait_for(lambda e: e.type == "plan_invalidated", timeout=30)
                self.assertEqual(invalid.data["plan"], job["id"])
                replanned = events.wait_for(lambda e: e.type == "replanned", timeout=30)
                self.assertEqual(replanned.data["replaces"], job["id"])
                new = self.c.wait_plan(replanned.data["plan"])
                self.assertEqual(new["replaces"], job["id"])
                self.assertEqual(new["result"]["cost"], 24)
                # The replan starts by bringing R1 back to L1.
                first = new["result"]["actions"][0]
                self.assertEqual((first["name"], first["args"][:3]), ("Move", ["R1", "L2", "L1"]))
                last_id = events.last_event_id
            self.assertIsNotNone(last_id)

            # Resume from an id: exactly the events after it, then the new ones.
            with self.c.events(s["id"], last_event_id=last_id - 2) as again:
                replayed = [again.next(timeout=10), again.next(timeout=10)]
                self.assertEqual([e.id for e in replayed], [last_id - 1, last_id])
                self.assertEqual(replayed[-1].type, "replanned")
                self.c.post_update(s["id"], changes=[{"entity": "L2", "attribute": "occupied", "value": True}])
                e = again.next(timeout=10)
                self.assertEqual((e.id, e.type), (last_id + 1, "update_applied"))
        finally:
            self.c.delete_session(s["id"])

    def test_events_reconnect_without_loss(self):
        s = self.new_dwr_session("reconnect-py")
        try:
            events = self.c.events(s["id"], retry_s=0.05)
            self.assertTrue(events.wait_connected())
            seen = []
            for i in range(6):
                self.c.post_update(s["id"], changes=[{"entity": "L2", "attribute": "occupied", "value": i % 2 == 0}])
                if i == 2:
                    seen.append(events.next(timeout=10))
                    events.drop_connection()  # the next updates land while disconnected
            deadline = time.time() + 20
            while len(seen) < 6 and time.time() < deadline:
                seen.append(events.next(timeout=10))
            events.close()
            self.assertEqual([e.type for e in seen], ["update_applied"] * 6)
            self.assertEqual([e.data["seq"] for e in seen], [1, 2, 3, 4, 5, 6])
            self.assertEqual(len({e.id for e in seen}), 6)
            self.assertGreaterEqual(events.connections, 2)
        finally:
            self.c.delete_session(s["id"])

    def test_events_end_when_session_deleted(self):
        s = self.new_dwr_session("closing-py")
        events = self.c.events(s["id"])
        self.assertTrue(events.wait_connected())
        self.c.delete_session(s["id"])
        got = list(events)
        self.assertEqual(got[-1], Event(None, "closed", {}))
        with self.assertRaises(HatpError) as cm:
            list(self.c.events(s["id"]))
        self.assertEqual((cm.exception.status, cm.exception.code), (404, "not_found"))

    def test_heartbeats_keep_a_quiet_stream_open(self):
        # Heartbeats every 500 ms keep a 2 s idle limit from firing; none are lost.
        s = self.new_dwr_session("idle-py")
        try:
            events = self.c.events(s["id"], idle_timeout_s=2.0)
            self.assertTrue(events.wait_connected())
            with self.assertRaises(TimeoutError):
                events.next(timeout=2.5)
            self.assertEqual(events.connections, 1)
            events.close()
        finally:
            self.c.delete_session(s["id"])


class AuthTest(unittest.TestCase):
    def test_bearer_token(self):
        env = dict(os.environ, HATPD_TOKEN="s3cret")
        server = start_hatpd("--no-defaults", env=env)
        try:
            with self.assertRaises(HatpError) as cm:
                Client(server.url).list_sessions()
            self.assertEqual((cm.exception.status, cm.exception.code), (401, "unauthorized"))
            c = Client(server.url, token="s3cret")
            self.assertEqual(c.list_sessions(), [])
            d = c.create_domain(COUNTER)
            s = c.create_session(d["id"])
            with c.events(s["id"]) as events:
                self.assertTrue(events.wait_connected())
                c.post_update(s["id"], changes=[{"entity": "X", "attribute": "n", "value": 3}])
                self.assertEqual(events.next(timeout=10).type, "update_applied")
            with self.assertRaises(HatpError) as cm:
                list(Client(server.url).events(s["id"]))
            self.assertEqual(cm.exception.status, 401)
        finally:
            server.cleanup()


if __name__ == "__main__":
    if len(sys.argv) > 1 and not sys.argv[1].startswith("-"):
        HATPD = sys.argv.pop(1)
    if not HATPD:
        sys.exit("usage: test_client.py PATH_TO_HATPD [unittest args]")
    unittest.main()
