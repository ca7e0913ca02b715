#!/usr/bin/env python3
"""Integration tests: start hatpd on an ephemeral port with a temporary data directory and
drive it over real HTTP. Usage: integration_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import os
import signal
import socket
import sys
import threading
import time
import unittest

from hatpd_process import Hatpd, postgres_unavailable
from shared_domains import LOOP_DOMAIN

HATPD = None
EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples")


def example(*parts):
    with open(os.path.join(EXAMPLES, *parts)) as f:
        return f.read()


DWR_GOAL = "Transport(C1,P21); Transport(C2,P22)"

# H does not know where T is; away from R it does not see R put T on C, so it cannot act on it.
BELIEF_DOMAIN = """factdatabase {
  define entityType Human : Agent;
  define entityType Robot : Agent;
  define entityType Place, Thing;
  define entityAttributes Agent { dynamic atom Place at; }
  define entityAttributes Thing { dynamic atom Place on; }
  A, C = new Place;
  T = new Thing;
  H = new Human;
  R = new Robot;
  H.at = A;
  R.at = A;
  T.on = A;
}
HTN {
  function near(Agent X, Agent Y) = X.at == Y.at;
  action SomewhereOpen(Human X, Thing O) { preconditions { EXIST(Place P, {}, {O.on == P;}); }; effects {}; }
  action GoTo(Human X, Place P) { preconditions {}; effects { X.at = P; }; }
  action Shift(Robot X, Thing O, Place P) { preconditions {}; effects { O.on = P; }; }
  method Away(Human X, Robot Y, Thing O) { { preconditions {}; subtasks { 1: GoTo(X, C); 2: Shift(Y, O, C) > 1; 3: SomewhereOpen(X, O) > 2; }; } }
}
observability {
  agents { H; };
  copresence near;
  observable Thing.on;
}
beliefs { H { unknown T.on; }; }
"""


class Server(Hatpd):
    """hatpd (hatpd_process.Hatpd) with HTTP requests."""

    def __init__(self, *extra, data_dir=None):
        super().__init__(HATPD, *extra, data_dir=data_dir, prefix="hatpd-test-")

    def request(self, method, path, body=None, headers=None, raw=None, timeout=30):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        data = raw if raw is not None else (json.dumps(body) if body is not None else None)
        h = {"Content-Type": "application/json"}
        h.update(headers or {})
        conn.request(method, path, body=data, headers=h)
        resp = conn.getresponse()
        text = resp.read().decode()
        conn.close()
        try:
            parsed = json.loads(text) if text else None
        except ValueError:
            parsed = text
        return resp.status, parsed, dict(resp.getheaders())

    def wait_plan(self, plan_id, wait_ms=10000):
        status, body, _ = self.request("GET", "/v1/plans/%s?wait_ms=%d" % (plan_id, wait_ms))
        assert status == 200, body
        return body


class EventReader:
    """Reads a server-sent event stream on a thread into a list."""

    def __init__(self, server, session, last_event_id=None):
        self.events = []
        self.comments = 0
        self.lock = threading.Lock()
        self.sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
        head = "GET /v1/sessions/%s/events HTTP/1.1\r\nHost: x\r\n" % session
        if last_event_id is not None:
            head += "Last-Event-ID: %s\r\n" % last_event_id
        self.sock.sendall((head + "\r\n").encode())
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        buf = b""
        try:
            while True:
                chunk = self.sock.recv(65536)
                if not chunk:
                    return
                buf += chunk
                while b"\n\n" in buf:
                    block, buf = buf.split(b"\n\n", 1)
                    self._parse(block.decode())
        except OSError:
            return

    def _parse(self, block):
        if block.startswith("HTTP/1.1"):
            block = block.split("\r\n\r\n", 1)[1] if "\r\n\r\n" in block else ""
        ev = {}
        for line in block.split("\n"):
            if line.startswith(":"):
                with self.lock:
                    self.comments += 1
            elif line.startswith("id: "):
                ev["id"] = int(line[4:])
            elif line.startswith("event: "):
                ev["type"] = line[7:]
            elif line.startswith("data: "):
                ev["data"] = json.loads(line[6:])
        if "type" in ev:
            with self.lock:
                self.events.append(ev)

    def wait_for(self, predicate, timeout=10):
        deadline = time.time() + timeout
        while time.time() < deadline:
            with self.lock:
                for e in self.events:
                    if predicate(e):
                        return e
            time.sleep(0.01)
        raise AssertionError("event not received; got %s" % [e.get("type") for e in self.events])

    def close(self):
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


def session_id(server, name):
    status, body, _ = server.request("GET", "/v1/sessions")
    for s in body["sessions"]:
        if s["name"] == name:
            return s["id"]
    raise AssertionError("no session " + name)


class ServerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server("--heartbeat-ms", "200").start()

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def new_dwr_session(self):
        s = self.server
        dwr = session_id(s, "dwr")
        _, sess, _ = s.request("GET", "/v1/sessions/" + dwr)
        status, body, _ = s.request("POST", "/v1/sessions", {"domain": sess["domain"], "state": self.dwr_state()})
        self.assertEqual(status, 201, body)
        return body["id"]

    @staticmethod
    def dwr_state():
        return example("dwr", "problem.hatp")

    def test_health_and_version(self):
        status, body, _ = self.server.request("GET", "/v1/health")
        self.assertEqual(status, 200)
        self.assertEqual(body["status"], "ok")
        status, body, _ = self.server.request("GET", "/v1/version")
        self.assertEqual(body["api"], "v1")

    def test_default_sessions_are_ready(self):
        status, body, _ = self.server.request("GET", "/v1/sessions")
        names = {s["name"] for s in body["sessions"]}
        self.assertTrue({"dwr", "cleantable"} <= names, names)

    def test_domains_lifecycle_and_diagnostics(self):
        s = self.server
        status, body, _ = s.request("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
        self.assertEqual(status, 201, body)
        did = body["id"]
        self.assertIn("Forever", body["summary"]["tasks"])
        status, body, _ = s.request("GET", "/v1/domains/" + did)
        self.assertEqual(body["source"], LOOP_DOMAIN)
        status, body, _ = s.request("GET", "/v1/domains")
        self.assertIn(did, [d["id"] for d in body["domains"]])
        status, body, _ = s.request("POST", "/v1/domains", {"name": "bad", "source": "factdatabase {\n  define entityType A\n}"})
        self.assertEqual(status, 400)
        diag = body["error"]["details"]["diagnostics"][0]
        self.assertEqual((diag["line"], diag["column"]), (3, 1))
        self.assertIn("expected ';'", diag["message"])
        status, body, _ = s.request("DELETE", "/v1/domains/" + did)
        self.assertEqual(status, 200)
        status, body, _ = s.request("GET", "/v1/domains/" + did)
        self.assertEqual(status, 404)
        # A domain used by a session cannot be deleted.
        dwr = session_id(s, "dwr")
        _, sess, _ = s.request("GET", "/v1/sessions/" + dwr)
        status, body, _ = s.request("DELETE", "/v1/domains/" + sess["domain"])
        self.assertEqual(status, 409)

    def test_plan_job_long_poll_and_result(self):
        s = self.server
        sid = self.new_dwr_session()
        status, body, headers = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": DWR_GOAL})
        self.assertEqual(status, 202, body)
        self.assertEqual(headers["Location"], "/v1/plans/" + body["id"])
        plan = s.wait_plan(body["id"])
        self.assertEqual(plan["status"], "succeeded")
        self.assertEqual(plan["result"]["status"], "optimal")
        self.assertEqual(plan["result"]["cost"], 21)
        self.assertEqual(len(plan["result"]["actions"]), 11)
        self.assertEqual(plan["result"]["actions"][1]["agents"], ["K1", "R1"])
        # The team's view: three streams joined by links, and a schedule.
        self.assertEqual(sorted(plan["result"]["streams"].keys()), ["K1", "K2", "R1"])
        self.assertGreater(len(plan["result"]["links"]), 0)
        self.assertEqual(len(plan["result"]["schedule"]), 11)
        self.assertLess(plan["result"]["makespan"], 21)
        status, body, _ = s.request("DELETE", "/v1/plans/" + plan["id"])
        self.assertEqual(status, 409)
        status, body, _ = s.request("GET", "/v1/plans/nope")
        self.assertEqual(status, 404)

    def test_stateless_plan_matches_cli_shape(self):
        domain = example("dwr", "dwr.hatp")
        status, body, _ = self.server.request("POST", "/v1/plan", {"domain": domain, "state": self.dwr_state(), "goal": DWR_GOAL})
        self.assertEqual(status, 200, body)
        for key in ("status", "cost", "actions", "tree", "stats"):
            self.assertIn(key, body)
        self.assertEqual(body["cost"], 21)
        self.assertEqual(body["actions"][0]["name"], "Take")
        status, body, _ = self.server.request("POST", "/v1/plan", {"domain": domain, "state": self.dwr_state(), "goal": DWR_GOAL, "functions": {"costToMove": 0}})
        self.assertEqual(body["cost"], 12)
        status, body, _ = self.server.request("POST", "/v1/plan", {"domain": domain, "state": self.dwr_state(), "goal": "Nope(C1)"})
        self.assertEqual(status, 400)
        self.assertEqual(body["error"]["details"]["path"], "/goal")

    def test_social_rules_judge_session_plans(self):
        s = self.server
        sid = session_id(s, "cleantable")
        # The domain's hard rule PutDownForHuman makes the handover plan (15) win over 14.
        status, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "CleanTable(TABLE1)"})
        self.assertEqual(status, 202, body)
        plan = s.wait_plan(body["id"])["result"]
        self.assertEqual(plan["cost"], 15)
        self.assertIn("GiveObject", [a["name"] for a in plan["actions"]])
        rules = {r["name"]: r for r in plan["social_rules"]["rules"]}
        self.assertTrue(rules["PutDownForHuman"]["score"]["satisfied"])
        self.assertGreater(rules["PutDownForHuman"]["rejected_prefixes"], 0)
        # Overridden per request: switched off, the put-down plan is cheaper.
        status, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "CleanTable(TABLE1)", "options": {"social_rules": {"disable": ["PutDownForHuman"]}}})
        plan = s.wait_plan(body["id"])["result"]
        self.assertEqual(plan["cost"], 14)
        self.assertNotIn("GiveObject", [a["name"] for a in plan["actions"]])
        status, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "CleanTable(TABLE1)", "options": {"social_rules": False}})
        plan = s.wait_plan(body["id"])["result"]
        self.assertEqual(plan["cost"], 14)
        self.assertNotIn("social_rules", plan)
        # A bad override is answered at once, naming the place.
        status, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "CleanTable(TABLE1)", "options": {"social_rules": {"disable": ["NoSuchRule"]}}})
        self.assertEqual(status, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/options/social_rules")
        self.assertIn("NoSuchRule", body["error"]["message"])
        status, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "CleanTable(TABLE1)", "options": {"social_rules": {"add": "x"}}})
        self.assertEqual(status, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/options/social_rules/add")

    def test_stateless_plan_with_added_rule(self):
        domain = example("cleantable", "cleantable.hatp")
        state = example("cleantable", "problem.hatp")
        req = {"domain": domain, "state": state, "goal": "CleanTable(TABLE1)", "options": {"social_rules": {"disable": "*"}}}
        status, body, _ = self.server.request("POST", "/v1/plan", req)
        self.assertEqual(status, 200, body)
        self.assertEqual(body["cost"], 14)
        # The same rule, given by the request as a soft one: the penalty (5) is dearer than the handover.
        req["options"]["social_rules"]["add"] = ("undesirableSequence NoPutDown { pattern { Place(Robot R, O, F); "
                                                 "Pick(Human H, O, F); }; within 1 on O; penalty 5; }")
        req["options"]["social_rules"]["enable"] = ["NoPutDown"]
        status, body, _ = self.server.request("POST", "/v1/plan", req)
        self.assertEqual(status, 200, body)
        self.assertEqual(body["cost"], 15, body.get("social_rules"))
        self.assertEqual(body["social_rules"]["rules"][-1]["name"], "NoPutDown")

    def test_cancel_really_stops_the_search(self):
        s = self.server
        status, body, _ = s.request("POST", "/v1/domains", {"name": "loop2", "source": LOOP_DOMAIN})
        status, sess, _ = s.request("POST", "/v1/sessions", {"domain": body["id"]})
        self.assertEqual(status, 201, sess)
        status, job, _ = s.request("POST", "/v1/sessions/%s/plans" % sess["id"],
                                   {"goal": "Forever(X)", "options": {"time_limit_ms": 60000, "depth_limit": 1000000}})
        self.assertEqual(status, 202)
        time.sleep(0.3)
        t0 = time.time()
        status, body, _ = s.request("DELETE", "/v1/plans/" + job["id"])
        self.assertEqual(status, 202, body)
        plan = s.wait_plan(job["id"], 5000)
        self.assertEqual(plan["status"], "cancelled")
        self.assertLess(time.time() - t0, 3)

    def test_concurrent_plan_jobs(self):
        s = self.server
        sids = [self.new_dwr_session() for _ in range(4)]
        results = []

        def run(sid):
            st, body, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": DWR_GOAL})
            results.append(s.wait_plan(body["id"]))

        threads = [threading.Thread(target=run, args=(sid,)) for sid in sids for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(len(results), 8)
        self.assertTrue(all(r["status"] == "succeeded" and r["result"]["cost"] == 21 for r in results))

    def test_updates_sequence_numbers_and_errors(self):
        s = self.server
        sid = self.new_dwr_session()
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                    {"seq": 1, "changes": [{"entity": "L2", "attribute": "occupied", "value": True}]})
        self.assertEqual(status, 200, body)
        self.assertTrue(body["applied"])
        # The same sequence number again: ignored, never applied twice.
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                    {"seq": 1, "changes": [{"entity": "L2", "attribute": "occupied", "value": False}]})
        self.assertFalse(body["applied"])
        _, sess, _ = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["world"]["L2"]["occupied"], True)
        self.assertEqual(sess["seq"], 1)
        # A bad change names its JSON path and changes nothing (atomic).
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                    {"seq": 2, "changes": [{"entity": "L2", "attribute": "occupied", "value": False},
                                                           {"entity": "NOPE", "attribute": "at", "value": "L1"}]})
        self.assertEqual(status, 400)
        self.assertEqual(body["error"]["details"]["path"], "/changes/1")
        _, sess, _ = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["world"]["L2"]["occupied"], True)
        # Type errors.
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                    {"changes": [{"entity": "R1", "attribute": "at", "value": 3}]})
        self.assertEqual(status, 400)
        self.assertEqual(body["error"]["details"]["path"], "/changes/0")
        self.assertIn("entity", body["error"]["message"])
        # Observations change one agent's beliefs only.
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                    {"observations": [{"agent": "K2", "entity": "C1", "attribute": "in", "value": "L2"}]})
        self.assertEqual(status, 200, body)
        _, beliefs, _ = s.request("GET", "/v1/sessions/%s/beliefs/K2" % sid)
        self.assertEqual(beliefs["beliefs"]["C1"]["in"], "L2")
        self.assertEqual(beliefs["divergences"],
                         [{"entity": "C1", "attribute": "in", "world": "L1", "belief": "L2", "known": True}])
        _, div, _ = s.request("GET", "/v1/sessions/%s/divergences" % sid)
        self.assertEqual(list(div["divergences"].keys()), ["K2"])
        status, _, _ = s.request("GET", "/v1/sessions/%s/beliefs/NOPE" % sid)
        self.assertEqual(status, 404)

    def test_divergences_say_which_matter_for_the_plan(self):
        # Sally-Anne (examples/beliefs): Sally believes the marble is still in the basket; her
        # Fetch in the current plan reads where it is, not where the robot is.
        s = self.server
        st, dom, _ = s.request("POST", "/v1/domains",
                               {"name": "sally-div", "source": example("beliefs", "sally_anne.hatp")})
        self.assertEqual(st, 201, dom)
        st, sess, _ = s.request("POST", "/v1/sessions", {"domain": dom["id"]})
        self.assertEqual(st, 201, sess)
        sid = sess["id"]
        st, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid, {
            "changes": [{"entity": "MARBLE", "attribute": "on", "value": "BOX"}],
            "observations": [{"agent": "SALLY", "entity": "MARBLE", "attribute": "on", "value": "BASKET"},
                             {"agent": "SALLY", "entity": "ROBOT", "attribute": "at", "value": "OUTSIDE"}]})
        self.assertEqual(st, 200, body)
        _, div, _ = s.request("GET", "/v1/sessions/%s/divergences" % sid)
        self.assertNotIn("matters", div["divergences"]["SALLY"][0])  # no plan yet
        st, job, _ = s.request("POST", "/v1/sessions/%s/plans" % sid,
                               {"goal": "GetObject(SALLY, ROBOT, MARBLE)", "options": {"belief_aware": True}})
        plan = s.wait_plan(job["id"])
        self.assertEqual([a["name"] for a in plan["result"]["actions"]], ["Tell", "Fetch"])
        _, div, _ = s.request("GET", "/v1/sessions/%s/divergences" % sid)
        self.assertEqual(div["plan"], job["id"])
        facts = {(d["entity"], d["attribute"]): d for d in div["divergences"]["SALLY"]}
        self.assertEqual(set(facts), {("MARBLE", "on"), ("ROBOT", "at")})
        # Her Fetch (action 1) reads where the marble is, after the Tell (action 0) corrects it.
        self.assertEqual(facts[("MARBLE", "on")]["matters"], True)
        self.assertEqual(facts[("MARBLE", "on")]["needed_by"], 1)
        self.assertEqual(facts[("MARBLE", "on")]["synced_by"], 0)
        self.assertEqual(facts[("MARBLE", "on")]["belief"], "BASKET")
        self.assertEqual(facts[("ROBOT", "at")]["matters"], False)
        self.assertIsNone(facts[("ROBOT", "at")]["needed_by"])
        s.request("DELETE", "/v1/sessions/%s" % sid)

    def test_error_codes(self):
        s = self.server
        status, body, _ = s.request("GET", "/v1/nothing")
        self.assertEqual(status, 404)
        self.assertEqual(body["error"]["code"], "not_found")
        status, body, _ = s.request("POST", "/v1/domains", raw="{not json")
        self.assertEqual(status, 400)
        self.assertEqual(body["error"]["code"], "invalid_json")
        status, body, _ = s.request("POST", "/v1/domains", {"source": 42})
        self.assertEqual(status, 400)
        self.assertEqual(body["error"]["details"]["path"], "/source")
        status, body, _ = s.request("POST", "/v1/sessions/%s/updates" % session_id(s, "dwr"),
                                    {"changes": [{"entity": "R1"}]})
        self.assertEqual(status, 400)
        self.assertTrue(body["error"]["details"]["path"].startswith("/changes/0"), body)
        # Announce a 9 MiB body: the server answers 413 without reading it.
        conn = http.client.HTTPConnection("127.0.0.1", s.port, timeout=10)
        conn.putrequest("POST", "/v1/domains")
        conn.putheader("Content-Type", "application/json")
        conn.putheader("Content-Length", str(9 * 1024 * 1024))
        conn.endheaders()
        conn.send(b'{"source": "' + b"x" * 1000)
        resp = conn.getresponse()
        self.assertEqual(resp.status, 413)
        self.assertEqual(json.loads(resp.read())["error"]["code"], "too_large")
        conn.close()
        status, body, _ = s.request("GET", "/v1/plans/x?wait_ms=abc")
        self.assertEqual(status, 400)

    def test_event_stream_with_resume_and_heartbeat(self):
        s = self.server
        sid = self.new_dwr_session()
        reader = EventReader(s, sid)
        time.sleep(0.1)
        s.request("POST", "/v1/sessions/%s/updates" % sid, {"changes": [{"entity": "L1", "attribute": "occupied", "value": True}]})
        first = reader.wait_for(lambda e: e["type"] == "update_applied")
        st, job, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": DWR_GOAL})
        reader.wait_for(lambda e: e["type"] == "plan_found" and e["data"]["plan"] == job["id"])
        time.sleep(0.5)
        self.assertGreater(reader.comments, 1)  # heartbeats
        reader.close()
        # Resume: only the events after the given id.
        resumed = EventReader(s, sid, last_event_id=first["id"])
        e = resumed.wait_for(lambda e: e["type"] == "plan_queued")
        time.sleep(0.2)
        with resumed.lock:
            ids = [x["id"] for x in resumed.events]
        self.assertTrue(all(i > first["id"] for i in ids), ids)
        self.assertEqual(len(ids), len(set(ids)))
        resumed.close()
        # Health stays fast while streams are open.
        t0 = time.time()
        status, _, _ = s.request("GET", "/v1/health")
        self.assertEqual(status, 200)
        self.assertLess(time.time() - t0, 1)

    def assertExplanation(self, result):
        """result.explanation as schemas/plan_result.schema.json describes it (its required
        members, no other members, the kind among the enumerated ones)."""
        with open(os.path.join(EXAMPLES, "..", "schemas", "plan_result.schema.json")) as f:
            spec = json.load(f)["definitions"]["explanation"]
        e = result["explanation"]
        for key in spec["required"]:
            self.assertIn(key, e)
        for key in e:
            self.assertIn(key, spec["properties"], key)
        self.assertIn(e["kind"], spec["properties"]["kind"]["enum"])
        return e

    def test_no_plan_explains_where_the_search_failed_deepest(self):
        s = self.server
        # Stateless: the crane cannot put a container it does not hold.
        status, r, _ = s.request("POST", "/v1/plan", {"domain": example("dwr", "dwr.hatp"),
                                                     "state": self.dwr_state(),
                                                     "goal": "Put(K1,C1,P21)"})
        self.assertEqual(status, 200, r)
        self.assertEqual(r["status"], "no_plan")
        e = self.assertExplanation(r)
        self.assertEqual(e["kind"], "action_precondition")
        self.assertEqual(e["action"], "Put(K1, C1, P21)")
        self.assertEqual(e["condition"], "K.holding == C")
        line = example("dwr", "dwr.hatp").split("\n").index("      K.holding == C;") + 1
        self.assertEqual(e["location"], "domain:%d:7" % line)
        self.assertEqual(e["depth"], {"actions": 0, "tree_nodes": 0})
        # A session's plan job, belief-aware: H cannot act on a fact it does not know; the
        # job failed, its result and the plan_failed event say why.
        status, d, _ = s.request("POST", "/v1/domains", {"name": "unknown", "source": BELIEF_DOMAIN})
        self.assertEqual(status, 201, d)
        status, sess, _ = s.request("POST", "/v1/sessions", {"domain": d["id"]})
        self.assertEqual(status, 201, sess)
        reader = EventReader(s, sess["id"])
        st, job, _ = s.request("POST", "/v1/sessions/%s/plans" % sess["id"],
                               {"goal": "Away(H, R, T)", "options": {"belief_aware": True}})
        self.assertEqual(st, 202, job)
        done = s.wait_plan(job["id"])
        self.assertEqual(done["status"], "failed", done)
        e = self.assertExplanation(done["result"])
        self.assertEqual(e["kind"], "blocked")
        self.assertEqual(e["agent"], "H")
        self.assertEqual(e["action"], "SomewhereOpen(H, T)")
        self.assertEqual(e["fact"], "T.on")
        self.assertEqual(e["believed"], "unknown")
        self.assertEqual(e["actual"], "C")
        self.assertEqual(e["depth"]["actions"], 2)
        self.assertEqual(e["within"], ["Away(H, R, T)"])
        failed = reader.wait_for(lambda ev: ev["type"] == "plan_failed")
        self.assertEqual(failed["data"]["why"], e["message"])
        self.assertIn("not applicable in the beliefs of H", failed["data"]["why"])
        reader.close()

    def test_invalidating_update_triggers_replan(self):
        s = self.server
        sid = self.new_dwr_session()
        reader = EventReader(s, sid)
        st, job, _ = s.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": DWR_GOAL})
        plan = s.wait_plan(job["id"])
        self.assertEqual(plan["status"], "succeeded")
        # The executor reports the first action done: its effects reach the world.
        st, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                {"action_status": {"plan": job["id"], "action": 0, "status": "succeeded"}})
        self.assertEqual(st, 200, body)
        _, sess, _ = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["world"]["K1"]["holding"], "C1")
        self.assertEqual(sess["current_plan"]["actions_done"], 1)
        # Someone puts C2 on P22 by hand: the plan's Take(K1, C2, P12) no longer applies.
        changes = [
            {"entity": "C2", "attribute": "pile", "value": "P22"},
            {"entity": "C2", "attribute": "in", "value": "L2"},
            {"entity": "P12", "attribute": "contains", "remove": "C2"},
            {"entity": "P12", "attribute": "top", "value": None},
            {"entity": "P22", "attribute": "contains", "add": "C2"},
            {"entity": "P22", "attribute": "top", "value": "C2"},
        ]
        st, body, _ = s.request("POST", "/v1/sessions/%s/updates" % sid, {"changes": changes})
        self.assertEqual(st, 200, body)
        inv = reader.wait_for(lambda e: e["type"] == "plan_invalidated")
        self.assertEqual(inv["data"]["plan"], job["id"])
        rep = reader.wait_for(lambda e: e["type"] == "replanned")
        self.assertEqual(rep["data"]["replaces"], job["id"])
        new = s.wait_plan(rep["data"]["plan"])
        names = [a["name"] for a in new["result"]["actions"]]
        # The crane already holds C1: the new plan loads it, and leaves C2 where it is.
        self.assertEqual(names, ["Load", "Move", "Unload", "Put"])
        self.assertEqual(new["version"], 2)
        reader.close()

    def test_restart_after_kill_keeps_every_acknowledged_update(self):
        server = Server("--no-defaults").start()
        try:
            st, dom, _ = server.request("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
            st, sess, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            acked = 0
            for i in range(1, 41):
                st, body, _ = server.request("POST", "/v1/sessions/%s/updates" % sess["id"],
                                             {"seq": i, "changes": [{"entity": "X", "attribute": "n", "value": i}]})
                self.assertEqual(st, 200)
                acked = i
            st, job, _ = server.request("POST", "/v1/sessions/%s/plans" % sess["id"], {"goal": "step(X); step(X)"})
            done = server.wait_plan(job["id"])
            # The executor reports the first step done: its effect (n + 1) must survive.
            st, body, _ = server.request("POST", "/v1/sessions/%s/updates" % sess["id"],
                                         {"action_status": {"plan": job["id"], "action": 0, "status": "succeeded"}})
            self.assertTrue(body["action_status"]["effects_applied"], body)
            acked += 1
            # A newer plan version must not hide the older plan's reported effects on replay.
            st, job2, _ = server.request("POST", "/v1/sessions/%s/plans" % sess["id"], {"goal": "step(X)"})
            server.wait_plan(job2["id"])
            server.stop(signal.SIGKILL)
            server.start()
            st, after, _ = server.request("GET", "/v1/sessions/" + sess["id"])
            self.assertEqual(st, 200, after)
            self.assertEqual(after["seq"], acked)
            self.assertEqual(after["world"]["X"]["n"], acked)  # 40 from the changes, +1 from the step
            self.assertEqual(after["world"]["X"]["@type"], "Agent")
            st, plan, _ = server.request("GET", "/v1/plans/" + job["id"])
            self.assertEqual(plan["status"], done["status"])
            # Replaying a journal entry after the restart is refused, not applied twice.
            st, body, _ = server.request("POST", "/v1/sessions/%s/updates" % sess["id"],
                                         {"seq": acked, "changes": [{"entity": "X", "attribute": "n", "value": 0}]})
            self.assertFalse(body["applied"])
            # New ids do not collide with old ones, even with a deleted one's after a restart.
            st, sess2, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            self.assertNotEqual(sess2["id"], sess["id"])
            st, _, _ = server.request("DELETE", "/v1/sessions/" + sess2["id"])
            self.assertEqual(st, 200)
            server.stop(signal.SIGKILL)
            server.start()
            st, sess3, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            self.assertEqual(st, 201, sess3)
            self.assertNotIn(sess3["id"], (sess["id"], sess2["id"], dom["id"], job["id"], job2["id"]))
            st, _, _ = server.request("GET", "/v1/sessions/" + sess2["id"])
            self.assertEqual(st, 404)
        finally:
            server.cleanup()


class LimitsTest(unittest.TestCase):
    def test_sigterm_cancels_jobs_and_exits_cleanly(self):
        server = Server("--no-defaults", "--workers", "1").start()
        st, dom, _ = server.request("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
        st, sess, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
        slow = {"goal": "Forever(X)", "options": {"time_limit_ms": 60000, "depth_limit": 1000000}}
        st, running, _ = server.request("POST", "/v1/sessions/%s/plans" % sess["id"], slow)
        st, queued, _ = server.request("POST", "/v1/sessions/%s/plans" % sess["id"], slow)
        time.sleep(0.2)
        t0 = time.time()
        self.assertEqual(server.stop(signal.SIGTERM), 0)
        self.assertLess(time.time() - t0, 5)
        self.assertIn("stopped", server.log_text())
        # Both jobs are on record as cancelled after the restart.
        server.start()
        try:
            for job in (running, queued):
                st, plan, _ = server.request("GET", "/v1/plans/" + job["id"])
                self.assertEqual(plan["status"], "cancelled", plan)
        finally:
            server.cleanup()

    def test_bearer_token(self):
        env_token = "s3cret"
        os.environ["HATPD_TOKEN"] = env_token
        try:
            server = Server("--no-defaults").start()
            st, _, _ = server.request("GET", "/v1/health")
            self.assertEqual(st, 200)
            st, body, _ = server.request("GET", "/v1/sessions")
            self.assertEqual(st, 401)
            st, body, _ = server.request("GET", "/v1/sessions", headers={"Authorization": "Bearer " + env_token})
            self.assertEqual(st, 200)
        finally:
            del os.environ["HATPD_TOKEN"]
            server.cleanup()

    def test_queue_full_and_per_session_limit(self):
        server = Server("--no-defaults", "--workers", "1", "--max-queue", "1", "--max-jobs-per-session", "2").start()
        try:
            st, dom, _ = server.request("POST", "/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
            st, sess, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            slow = {"goal": "Forever(X)", "options": {"time_limit_ms": 3000, "depth_limit": 1000000}}
            codes = []
            for _ in range(4):
                st, body, headers = server.request("POST", "/v1/sessions/%s/plans" % sess["id"], slow)
                codes.append(st)
                if st in (429, 503):
                    self.assertIn("Retry-After", headers)
                time.sleep(0.1)
            self.assertEqual(codes[0], 202)
            self.assertIn(codes[2], (429, 503))
            st, sess2, _ = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            st, body, headers = server.request("POST", "/v1/sessions/%s/plans" % sess2["id"], slow)
            self.assertEqual(st, 503)
            self.assertEqual(body["error"]["code"], "queue_full")
        finally:
            server.cleanup()


if __name__ == "__main__":
    HATPD = sys.argv[1]
    if postgres_unavailable():
        print("skipped: HATP_TEST_STORE=postgres but " + postgres_unavailable())
        sys.exit(77)  # CTest's SKIP_RETURN_CODE
    unittest.main(argv=[sys.argv[0]] + sys.argv[2:], verbosity=2)
