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


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
