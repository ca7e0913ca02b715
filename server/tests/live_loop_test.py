#!/usr/bin/env python3
"""The live session loop against a real hatpd (issue 18): plans checked with the semantics the
planner used, and a session that cannot be given an executable plan says so once instead of
replanning forever. Usage: live_loop_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import os
import random
import sys
import time
import unittest

from hatpd_process import Hatpd

HATPD = None
EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples")
SALLY_GOAL = "SallyAnne(SALLY, ROBOT, MARBLE, BOX)"


def example(*parts):
    with open(os.path.join(EXAMPLES, *parts)) as f:
        return f.read()


class Server(Hatpd):
    def __init__(self):
        super().__init__(HATPD, "--no-defaults")

    def request(self, method, path, body=None, timeout=30):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        text = resp.read().decode()
        conn.close()
        return resp.status, json.loads(text) if text else None

    def session(self, domain_file, **extra):
        status, body = self.request("POST", "/v1/domains",
                                    {"name": os.path.basename(domain_file),
                                     "source": example(*domain_file.split("/"))})
        assert status == 201, body
        spec = {"domain": body["id"]}
        spec.update(extra)
        status, body = self.request("POST", "/v1/sessions", spec)
        assert status == 201, body
        return body["id"]

    def plan(self, session, body):
        status, job = self.request("POST", "/v1/sessions/%s/plans" % session, body)
        assert status == 202, job
        status, done = self.request("GET", "/v1/plans/%s?wait_ms=20000" % job["id"])
        assert status == 200 and done["status"] == "succeeded", done
        return done

    def version(self, session):
        status, body = self.request("GET", "/v1/sessions/" + session)
        assert status == 200, body
        return (body.get("current_plan") or {}).get("version", 0), body

    def settled_version(self, session, seconds):
        """The session's plan version after `seconds` with nothing posted: a loop shows as a
        version that keeps growing (thousands per second before the fix)."""
        time.sleep(seconds)
        first, _ = self.version(session)
        time.sleep(0.5)
        second, body = self.version(session)
        self.assertions.assertEqual(first, second, "still replanning: %s" % body)
        return second, body


class RunawayReplanning(unittest.TestCase):
    def setUp(self):
        self.server = Server().start()
        self.server.assertions = self

    def tearDown(self):
        self.server.cleanup()

    def test_belief_blind_plan_is_not_invalidated_by_beliefs_it_never_modelled(self):
        # Issue 18, defect 1, as reported: the web page's default request (no belief_aware).
        s = self.server
        sid = s.session("beliefs/sally_anne.hatp")
        plan = s.plan(sid, {"goal": SALLY_GOAL})
        names = [a["name"] for a in plan["result"]["actions"]]
        self.assertIn("Fetch", names)  # belief-blind: Sally just fetches the marble
        version, body = s.settled_version(sid, 3)
        self.assertLessEqual(version, 2, body)
        self.assertFalse(body["current_plan"].get("invalid", False), body)
        self.assertEqual(body["current_plan"]["id"], plan["id"])

    def test_untracked_robot_sees_a_change_nobody_observed(self):
        # The same loop with belief_aware: an update observed by nobody; the robot, not a
        # tracked agent (observability tracks Humans), acts on the changed fact.
        s = self.server
        sid = s.session("beliefs/sally_anne.hatp")
        s.plan(sid, {"goal": SALLY_GOAL, "options": {"belief_aware": True}})
        status, body = s.request("POST", "/v1/sessions/%s/updates" % sid, {
            "changes": [{"entity": "MARBLE", "attribute": "on", "value": "BOX",
                         "observed_by": []}]})
        self.assertEqual(status, 200, body)
        version, body = s.settled_version(sid, 3)
        self.assertLessEqual(version, 3, body)
        status, robot = s.request("GET", "/v1/sessions/%s/beliefs/ROBOT" % sid)
        if status == 200:  # the robot's beliefs, where served, are the world
            self.assertEqual(robot["beliefs"]["MARBLE"]["on"], "BOX", robot)


class ClearRefusals(unittest.TestCase):
    """Issue 18, defect 6: what was answered 200 and ignored, accepted, or found only at plan
    time is a 4xx naming the JSON path."""

    @classmethod
    def setUpClass(cls):
        cls.server = Server().start()
        cls.server.assertions = None

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def dwr_session(self):
        return self.server.session("dwr/dwr.hatp", state=example("dwr", "problem.hatp"))

    def test_a_status_for_a_plan_that_does_not_exist(self):
        sid = self.dwr_session()
        status, body = self.server.request("POST", "/v1/sessions/%s/updates" % sid, {
            "action_status": {"plan": "p999", "action": 0, "status": "succeeded"}})
        self.assertEqual(status, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/action_status/plan")
        self.assertIn("p999", body["error"]["message"])

    def test_a_write_to_a_static_attribute(self):
        sid = self.dwr_session()
        status, body = self.server.request("POST", "/v1/sessions/%s/updates" % sid, {
            "changes": [{"entity": "L1", "attribute": "pos", "value": 3}]})
        self.assertEqual(status, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/changes/0")
        self.assertIn("static", body["error"]["message"])
        _, sess = self.server.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["world"]["L1"]["pos"], 0)

    def test_a_domain_whose_observability_block_does_not_compile(self):
        source = example("beliefs", "sally_anne.hatp").replace(
            "copresence sameRoom;", "copresence sameRoomm;")
        status, body = self.server.request("POST", "/v1/domains", {"name": "broken", "source": source})
        self.assertEqual(status, 400, body)
        self.assertEqual(body["error"]["code"], "invalid_domain")
        diag = body["error"]["details"]["diagnostics"][0]
        self.assertIn("sameRoomm", diag["message"])
        self.assertEqual(diag["line"], source[:source.index("sameRoomm")].count("\n") + 1)
        # The same domain with the block intact is taken.
        status, body = self.server.request("POST", "/v1/domains", {
            "name": "fine", "source": example("beliefs", "sally_anne.hatp")})
        self.assertEqual(status, 201, body)


class WhatIf(unittest.TestCase):
    """Issue 18, defect 5: a live session can be asked for a plan that replaces nothing."""

    def setUp(self):
        self.server = Server().start()
        self.server.assertions = self

    def tearDown(self):
        self.server.cleanup()

    def test_a_what_if_plan_leaves_the_executed_plan_alone(self):
        s = self.server
        sid = s.session("dwr/dwr.hatp", state=example("dwr", "problem.hatp"))
        executed = s.plan(sid, {"goal": "Transport(C1,P21); Transport(C2,P22)",
                                "options": {"execute": True}})
        # What if only C1 had to go? Planned from the same world, with a version of its own.
        what_if = s.plan(sid, {"goal": "Transport(C1,P21)", "options": {"adopt": False}})
        self.assertLess(len(what_if["result"]["actions"]), len(executed["result"]["actions"]))
        self.assertGreater(what_if["version"], executed["version"])
        _, body = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(body["current_plan"]["id"], executed["id"])
        self.assertEqual(body["current_plan"]["goal"], "Transport(C1,P21); Transport(C2,P22)")
        # Reports go to the executed plan; an update that breaks it replans that one's goal.
        status, _ = s.request("POST", "/v1/sessions/%s/updates" % sid, {
            "action_status": {"plan": executed["id"], "action": 0, "status": "succeeded"}})
        self.assertEqual(status, 200)
        # And a restart keeps the executed plan current, not the newer what-if.
        s.stop()
        s.start()
        _, body = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(body["current_plan"]["id"], executed["id"])
        self.assertEqual(body["current_plan"]["actions_done"], 1)


# Every example domain a session can plan symbolically, with a goal: (domain, state, goal,
# options).
DOMAINS = [
    ("dwr/dwr.hatp", "dwr/problem.hatp", "Transport(C1,P21); Transport(C2,P22)", {}),
    ("cleantable/cleantable.hatp", "cleantable/problem.hatp", "CleanTable(TABLE1)",
     {"mode": "first"}),
    ("beliefs/sally_anne.hatp", None, SALLY_GOAL, {}),
    ("beliefs/sally_anne.hatp", None, SALLY_GOAL, {"belief_aware": True}),
    ("beliefs/two_humans.hatp", None, "Tidy(ALICE, BOB, ROBOT)", {"belief_aware": True}),
    ("beliefs/boxes.hatp", "beliefs/boxes_opaque.hatp", "StoreAndGet(HUMAN, ROBOT, CUBE)",
     {"belief_aware": True}),
    ("beliefs/cubes.hatp", "beliefs/cubes_2_opaque.hatp", "Session(H1, C1)",
     {"belief_aware": True}),
]


class VersionsPerUpdate(unittest.TestCase):
    """The property of the loop guard: whatever updates arrive, a session makes a bounded
    number of plan versions per update (at most 3 automatic replans each)."""

    UPDATES = 12

    def setUp(self):
        self.server = Server().start()
        self.server.assertions = self

    def tearDown(self):
        self.server.cleanup()

    def quiet_version(self, sid):
        """The session's plan version once it stops changing (its jobs done); fails when it
        keeps changing for 10 s (a session replanning forever)."""
        last, since, start = None, time.time(), time.time()
        while True:
            version, body = self.server.version(sid)
            if version != last:
                last, since = version, time.time()
            elif time.time() - since > 0.25:
                return version
            self.assertLess(time.time() - start, 10, "still replanning: %s" % body)
            time.sleep(0.02)

    @staticmethod
    def random_change(rng, world):
        """A change of one dynamic-looking fact to a value the world uses for that attribute
        (or NULL); some are refused by the server (static attributes, wrong types): fine."""
        entity = rng.choice(sorted(world))
        attrs = [a for a in world[entity] if not a.startswith("@")]
        if not attrs:
            return None
        attr = rng.choice(sorted(attrs))
        values = [w[attr] for w in world.values() if attr in w]
        value = rng.choice(values + [None])
        if isinstance(world[entity][attr], list):
            pool = sorted({v for vs in values if isinstance(vs, list) for v in vs})
            if not pool:
                return None
            return {"entity": entity, "attribute": attr,
                    rng.choice(["add", "remove"]): rng.choice(pool)}
        if isinstance(value, list):
            return None
        change = {"entity": entity, "attribute": attr, "value": value}
        if rng.random() < 0.3:
            change["observed_by"] = []
        return change

    def test_random_updates_make_a_bounded_number_of_versions(self):
        rng = random.Random(18)
        s = self.server
        worst = {}
        for domain, state, goal, options in DOMAINS:
            spec = {"state": example(*state.split("/"))} if state else {}
            sid = s.session(domain, **spec)
            s.plan(sid, {"goal": goal, "options": options})
            before = self.quiet_version(sid)
            applied = 0
            for _ in range(self.UPDATES):
                world = s.request("GET", "/v1/sessions/" + sid)[1]["world"]
                change = self.random_change(rng, world)
                if change is None:
                    continue
                status, body = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                         {"changes": [change]})
                if status != 200:
                    continue
                applied += 1
                after = self.quiet_version(sid)
                worst[domain + str(options)] = max(worst.get(domain + str(options), 0),
                                                   after - before)
                self.assertLessEqual(after - before, 3, (domain, options, change))
                before = after
            self.assertGreater(applied, 0, domain)
        print("most versions after one update, per domain:", worst, file=sys.stderr)


# DWR with the cranes' beliefs tracked: every change is seen by every crane (no copresence),
# so the beliefs follow the world except for what a running action has not yet reported.
DWR_OBSERVED = example("dwr", "dwr.hatp") + """
observability {
  agents { K1; K2; };
  observable Agent.holding, Agent.carry, Agent.at, Container.pile, Container.in, Container.on,
             Pile.top, Pile.contains;
}
"""


class RunningJointAction(unittest.TestCase):
    """Issue 18, defect 3: a belief-aware replan while a joint action runs (K1 loads C1 onto
    R1) planned from the world with the Load's effects but from beliefs without them: K2,
    believing R1 empty, could not unload it, the replan answered no_plan and execution failed.
    The replan must plan from the beliefs the running action will have brought too."""

    def setUp(self):
        self.server = Server().start()
        self.server.assertions = self

    def tearDown(self):
        self.server.cleanup()

    def report(self, sid, plan, action, status):
        code, body = self.server.request("POST", "/v1/sessions/%s/updates" % sid, {
            "action_status": {"plan": plan, "action": action, "status": status}})
        self.assertEqual(code, 200, body)
        self.assertTrue(body["applied"], body)

    def test_an_update_while_a_handover_runs_replans_and_execution_goes_on(self):
        s = self.server
        code, domain = s.request("POST", "/v1/domains", {"name": "dwr_observed",
                                                         "source": DWR_OBSERVED})
        self.assertEqual(code, 201, domain)
        code, session = s.request("POST", "/v1/sessions", {
            "domain": domain["id"], "state": example("dwr", "problem.hatp")})
        self.assertEqual(code, 201, session)
        sid = session["id"]
        code, job = s.request("POST", "/v1/sessions/%s/execute" % sid, {
            "goal": "Transport(C1,P21); Transport(C2,P22)", "options": {"belief_aware": True}})
        self.assertEqual(code, 202, job)
        code, first = s.request("GET", "/v1/plans/%s?wait_ms=20000" % job["id"])
        self.assertEqual(first["status"], "succeeded", first)
        names = ["%s(%s)" % (a["name"], ",".join(a["args"])) for a in first["result"]["actions"]]
        self.assertEqual(names[:2], ["Take(K1,C1,P11)", "Load(K1,R1,C1)"])
        self.assertIn("Take(K1,C2,P12)", names)
        # K1 takes C1, then K1 and R1 start the Load (a joint action)...
        self.report(sid, first["id"], 0, "started")
        self.report(sid, first["id"], 0, "succeeded")
        self.report(sid, first["id"], 1, "started")
        # ... and meanwhile someone moves C2 from P12 onto P11: the plan's Take(K1, C2, P12)
        # no longer applies, the plan is invalidated and replanned while the Load runs.
        code, body = s.request("POST", "/v1/sessions/%s/updates" % sid, {"changes": [
            {"entity": "P12", "attribute": "contains", "remove": "C2"},
            {"entity": "P12", "attribute": "top", "value": None},
            {"entity": "P11", "attribute": "contains", "add": "C2"},
            {"entity": "P11", "attribute": "top", "value": "C2"},
            {"entity": "C2", "attribute": "pile", "value": "P11"}]})
        self.assertEqual(code, 200, body)
        deadline = time.time() + 20
        while True:
            _, sess = s.request("GET", "/v1/sessions/" + sid)
            cur = sess["current_plan"]
            if cur["id"] != first["id"] and not cur["invalid"]:
                break
            self.assertIsNone(sess["stalled"], sess)
            self.assertLess(time.time(), deadline, "no new version: %s" % sess)
            time.sleep(0.05)
        code, second = s.request("GET", "/v1/plans/%s?wait_ms=20000" % cur["id"])
        self.assertEqual(second["status"], "succeeded", second)
        self.assertEqual(second["replaces"], first["id"])
        names = ["%s(%s)" % (a["name"], ",".join(a["args"])) for a in second["result"]["actions"]]
        # Planned from where the Load will have brought the world and the beliefs: R1 carries
        # C1 (not loaded again), and K1 takes C2 from its new pile.
        self.assertNotIn("Load(K1,R1,C1)", names)
        self.assertIn("Unload(K2,R1,C1)", names)
        self.assertIn("Take(K1,C2,P11)", names)
        # Execution goes on: the Load ends (its report names the plan it belonged to), then
        # the new version runs to the goal, every action applying in its actor's beliefs.
        self.report(sid, first["id"], 1, "succeeded")
        for i in range(len(names)):
            self.report(sid, second["id"], i, "started")
            self.report(sid, second["id"], i, "succeeded")
        _, sess = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["current_plan"]["id"], second["id"], sess)
        self.assertFalse(sess["current_plan"]["invalid"], sess)
        self.assertEqual(sess["current_plan"]["actions_done"], len(names), sess)
        self.assertIsNone(sess["stalled"], sess)
        self.assertEqual(sess["world"]["C1"]["pile"], "P21")
        self.assertEqual(sess["world"]["C2"]["pile"], "P22")


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
