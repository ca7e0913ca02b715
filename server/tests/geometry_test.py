#!/usr/bin/env python3
"""Sessions with a scene (the GTP through the server): start hatpd on an ephemeral port with a
temporary data directory and drive it over HTTP with examples/library and examples/geonav.
Usage: geometry_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

HATPD = None
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def read(*parts):
    with open(os.path.join(ROOT, *parts)) as f:
        return f.read()


def scene(name):
    s = json.loads(read("examples", name, "scene.json"))
    s.pop("$schema", None)
    return s


class Server:
    def __init__(self):
        self.data_dir = tempfile.mkdtemp(prefix="hatpd-geo-")
        self.proc = None

    def start(self):
        port_file = os.path.join(self.data_dir, "port")
        if os.path.exists(port_file):
            os.unlink(port_file)
        self.log = open(os.path.join(self.data_dir, "log.txt"), "a")
        self.proc = subprocess.Popen(
            [HATPD, "--listen", "127.0.0.1:0", "--data-dir", self.data_dir, "--port-file", port_file,
             "--no-defaults", "--workers", "2"],
            stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.time() + 20
        while time.time() < deadline:
            if os.path.exists(port_file):
                text = open(port_file).read().strip()
                if text:
                    self.port = int(text)
                    return self
            if self.proc.poll() is not None:
                raise RuntimeError("hatpd exited: " + open(os.path.join(self.data_dir, "log.txt")).read())
            time.sleep(0.02)
        raise RuntimeError("hatpd did not start")

    def stop(self, sig=signal.SIGTERM):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(sig)
            self.proc.wait(timeout=20)
        self.log.close()

    def request(self, method, path, body=None, timeout=60):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        text = resp.read().decode()
        conn.close()
        return resp.status, (json.loads(text) if text else None)

    def plan(self, session, goal, **options):
        options.setdefault("time_limit_ms", 30000)
        st, job = self.request("POST", "/v1/sessions/%s/plans" % session, {"goal": goal, "options": options})
        assert st == 202, job
        st, body = self.request("GET", "/v1/plans/%s?wait_ms=55000" % job["id"])
        assert st == 200 and body["status"] in ("succeeded", "failed"), body
        return body

    def session(self, example, domain_file, **extra):
        st, dom = self.request("POST", "/v1/domains",
                               {"name": example, "source": read("examples", example, domain_file)})
        assert st == 201, dom
        body = {"domain": dom["id"], "state": read("examples", example, "problem.hatp")}
        body.update(extra)
        return self.request("POST", "/v1/sessions", body)


def names(result):
    return ["%s(%s)" % (a["name"], ", ".join(a["args"])) for a in result.get("actions", [])]


class GeometryTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server().start()

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        shutil.rmtree(cls.server.data_dir, ignore_errors=True)

    def library(self):
        st, body = self.server.session("library", "library.hatp", scene=scene("library"))
        self.assertEqual(st, 201, body)
        return body["id"]

    def test_library_plan_carries_geometry_and_false_plans_symbolically(self):
        sid = self.library()
        job = self.server.plan(sid, "BringBook(book2, H1)")
        self.assertEqual(job["status"], "succeeded", job)
        r = job["result"]
        # book2 is out of the PR2's reach on the shelf: the librarian picks it and hands it over.
        self.assertIn("Pick(H2, book2, shelf)", names(r))
        geo = r["geometry"]
        self.assertEqual(geo["scene"], "library")
        self.assertEqual(geo["strategy"], 2)
        self.assertGreater(geo["stats"]["calls"], 0)
        preds = [att["predicate"] for a in r["actions"] for att in a.get("attachments", [])]
        self.assertIn("canNavigate", preds)
        self.assertIn("canPick", preds)
        nav = next(att for a in r["actions"] for att in a.get("attachments", [])
                   if att["predicate"] == "canNavigate")
        self.assertTrue(nav["ok"])
        # Symbolically the robot fetches it itself; no geometry in the result.
        sym = self.server.plan(sid, "BringBook(book2, H1)", geometric=False)
        self.assertEqual(sym["status"], "succeeded", sym)
        self.assertIn("Pick(PR2, book2, shelf)", names(sym["result"]))
        self.assertNotIn("geometry", sym["result"])
        self.assertFalse(any(a.get("attachments") for a in sym["result"]["actions"]))
        # Strategy 1 on request.
        s1 = self.server.plan(sid, "BringBook(book1, H1)", geometric_strategy=1, alternatives=2)
        self.assertEqual(s1["status"], "succeeded", s1)
        self.assertEqual(s1["result"]["geometry"]["strategy"], 1)
        self.assertEqual(s1["result"]["geometry"]["alternatives"], 2)

    def test_executed_actions_move_the_world_and_the_state_shows_it(self):
        sid = self.library()
        st, sess = self.server.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["scene"]["agents"]["PR2"]["base"], {"x": 0, "y": 0, "theta": 0})
        job = self.server.plan(sid, "BringBook(book1, H1)")
        self.assertEqual(job["status"], "succeeded", job)
        acts = names(job["result"])
        self.assertEqual(acts[:2], ["Navigate(PR2, entrance, table_side)", "Pick(PR2, book1, table1)"], acts)
        for i in range(2):
            st, body = self.server.request("POST", "/v1/sessions/%s/updates" % sid,
                                           {"action_status": {"plan": job["id"], "action": i, "status": "succeeded"}})
            self.assertEqual(st, 200, body)
            self.assertEqual(body["action_status"]["geometry"], {"applied": True}, body)
        st, sess = self.server.request("GET", "/v1/sessions/" + sid)
        base = sess["scene"]["agents"]["PR2"]["base"]
        self.assertAlmostEqual(base["x"], 2.4, places=6)
        self.assertAlmostEqual(base["y"], -0.75, places=6)
        self.assertEqual(sess["scene"]["objects"]["book1"]["held_by"], "PR2")
        self.assertEqual(sess["scene"]["agents"]["PR2"]["holds"], ["book1"])
        # The next plan starts from there: the robot holds the book by the table.
        st, body = self.server.request("POST", "/v1/sessions/%s/updates" % sid,
                                       {"scene": [{"object": "book1", "pose": {"xyz": [2.3, -1.45, 0.77]}}]})
        self.assertEqual(st, 200, body)
        self.assertEqual(body["scene"], {"applied": 1})
        st, sess = self.server.request("GET", "/v1/sessions/" + sid)
        self.assertIsNone(sess["scene"]["objects"]["book1"]["held_by"])
        self.assertEqual(sess["scene"]["objects"]["book1"]["pose"]["xyz"], [2.3, -1.45, 0.77])

    def test_malformed_scenes_and_updates_name_the_path(self):
        s = self.server
        bad = scene("library")
        bad["agents"][0]["base"]["theta"] = "north"
        st, body = s.session("library", "library.hatp", scene=bad)
        self.assertEqual(st, 400, body)
        self.assertEqual(body["error"]["code"], "invalid_scene")
        self.assertEqual(body["error"]["details"]["path"], "/scene/agents/0/base/theta")
        for name in ("../../../etc/passwd", "/etc/passwd", "models/../../secret.urdf"):
            bad = scene("library")
            bad["agents"][1]["urdf"] = name
            st, body = s.session("library", "library.hatp", scene=bad)
            self.assertEqual(st, 400, body)
            self.assertEqual(body["error"]["code"], "invalid_scene")
            self.assertEqual(body["error"]["details"]["path"], "/scene/agents/1/urdf")
        bad = scene("library")
        bad["objects"][0]["colour"] = "red"
        st, body = s.session("library", "library.hatp", scene=bad)
        self.assertEqual(body["error"]["details"]["path"], "/scene/objects/0/colour")
        sid = self.library()
        for change, path in (({"object": "book1", "pose": {"xyz": [1, 2]}}, "/scene/1/pose/xyz"),
                             ({"object": "teapot", "pose": {"xyz": [1, 2, 3]}}, "/scene/1/object"),
                             ({"agent": "PR2", "joints": {"elbow": 1}}, "/scene/1/joints/elbow"),
                             ({"agent": "PR2", "base": {"x": 1, "z": 0}}, "/scene/1/base/z")):
            st, body = s.request("POST", "/v1/sessions/%s/updates" % sid,
                                 {"scene": [{"agent": "PR2", "base": {"x": 1, "y": 0}}, change]})
            self.assertEqual(st, 400, body)
            self.assertEqual(body["error"]["code"], "invalid_update")
            self.assertEqual(body["error"]["details"]["path"], path)
        # Nothing of a refused update is applied.
        st, sess = s.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(sess["scene"]["agents"]["PR2"]["base"]["x"], 0)
        # Geometry without a scene.
        st, sess = s.request("GET", "/v1/sessions/" + sid)
        st, plain = s.request("POST", "/v1/sessions", {"domain": sess["domain"], "state": read("examples", "library", "problem.hatp")})
        # Without a scene the predicates are symbolic; asking for geometry is an error.
        self.assertEqual(st, 201, plain)
        st, body = s.request("POST", "/v1/sessions/%s/plans" % plain["id"],
                             {"goal": "BringBook(book2, H1)", "options": {"geometric": True}})
        self.assertEqual(st, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/options/geometric")
        sym = s.plan(plain["id"], "BringBook(book2, H1)")
        self.assertIn("Pick(PR2, book2, shelf)", names(sym["result"]))
        st, body = s.request("POST", "/v1/plan", {"domain": read("examples", "library", "library.hatp"),
                                                  "state": read("examples", "library", "problem.hatp"),
                                                  "goal": "BringBook(book1, H1)", "options": {"geometric": True}})
        self.assertEqual(st, 400, body)
        self.assertEqual(body["error"]["details"]["path"], "/options/geometric")

    def test_moved_furniture_blocks_a_route_and_the_next_plan_goes_round(self):
        s = self.server
        st, body = s.session("geonav", "geonav.hatp", scene=scene("geonav"))
        self.assertEqual(st, 201, body)
        sid = body["id"]
        first = s.plan(sid, "Reach(L3)")
        self.assertEqual(first["status"], "succeeded", first)
        self.assertEqual(names(first["result"]), ["Navigate(R1, L1, WB)", "Navigate(R1, WB, L3)"])
        # The warehouse moves south onto WB: the south route is closed, the north one (between
        # the warehouse and the sensed clutter) opens.
        st, body = s.request("POST", "/v1/sessions/%s/updates" % sid,
                             {"scene": [{"object": "warehouse", "pose": {"xyz": [4.0, -1.9, 1.25]}}]})
        self.assertEqual(st, 200, body)
        second = s.plan(sid, "Reach(L3)")
        self.assertEqual(second["status"], "succeeded", second)
        self.assertNotIn("Navigate(R1, L1, WB)", names(second["result"]))
        self.assertIn("WA", " ".join(names(second["result"])))
        self.assertGreater(second["result"]["geometry"]["stats"]["failures"], 0)
        # Symbolically the plan ignores the warehouse.
        sym = s.plan(sid, "Reach(L3)", geometric=False)
        self.assertEqual(names(sym["result"])[0].split(",")[0], "Navigate(R1")
        # Boxed in: nothing reaches L3 any more but R2 by the north; with R2 walled in too, the
        # plan fails for a geometric reason.
        st, body = s.request("POST", "/v1/sessions/%s/updates" % sid, {"scene": [
            {"object": "warehouse", "pose": {"xyz": [1.5, -1.0, 1.25]}}]})
        self.assertEqual(st, 200, body)
        third = s.plan(sid, "Reach(L3)", time_limit_ms=20000)
        if third["status"] == "failed":
            self.assertIn("canNavigate", third["result"]["geometry"].get("last_failure", ""), third)
        else:
            self.assertNotEqual(names(third["result"]), names(second["result"]))

    def test_jobs_of_one_session_queue_on_its_geometry(self):
        s = self.server
        sid = self.library()
        jobs = []
        for _ in range(3):
            st, job = s.request("POST", "/v1/sessions/%s/plans" % sid,
                                {"goal": "BringBook(book1, H1)", "options": {"time_limit_ms": 30000}})
            self.assertEqual(st, 202, job)
            jobs.append(job["id"])
        results = []
        for j in jobs:
            st, body = s.request("GET", "/v1/plans/%s?wait_ms=55000" % j)
            self.assertEqual(body["status"], "succeeded", body)
            results.append(names(body["result"]))
        self.assertEqual(results[0], results[1])
        self.assertEqual(results[0], results[2])


class RestartTest(unittest.TestCase):
    def test_kill_keeps_the_scene_its_changes_and_executed_effects(self):
        server = Server().start()
        try:
            st, body = server.session("geonav", "geonav.hatp", scene=scene("geonav"))
            sid = body["id"]
            job = server.plan(sid, "Reach(L3)")
            self.assertEqual(names(job["result"])[0], "Navigate(R1, L1, WB)")
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid,
                                      {"action_status": {"plan": job["id"], "action": 0, "status": "succeeded"}})
            self.assertEqual(body["action_status"]["geometry"], {"applied": True}, body)
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid,
                                      {"scene": [{"object": "warehouse", "pose": {"xyz": [4.0, 0.5, 1.25]}},
                                                 {"agent": "R2", "base": {"x": -1.0, "y": -2.5, "theta": 1.0}}]})
            self.assertEqual(st, 200, body)
            st, before = server.request("GET", "/v1/sessions/" + sid)
            server.stop(signal.SIGKILL)
            server.start()
            st, after = server.request("GET", "/v1/sessions/" + sid)
            self.assertEqual(st, 200, after)
            for agent in ("R1", "R2"):
                for k in ("x", "y", "theta"):
                    self.assertAlmostEqual(after["scene"]["agents"][agent]["base"][k],
                                           before["scene"]["agents"][agent]["base"][k], places=9)
            self.assertAlmostEqual(after["scene"]["agents"]["R1"]["base"]["y"], -2.75, places=6)
            self.assertEqual(after["scene"]["furniture"]["warehouse"]["pose"]["xyz"], [4.0, 0.5, 1.25])
            self.assertEqual(after["world"]["R1"]["at"], "WB")
            # Planning goes on from the restored geometry.
            again = server.plan(sid, "Reach(L3)")
            self.assertEqual(again["status"], "succeeded", again)
            self.assertEqual(names(again["result"]), ["Navigate(R1, WB, L3)"])
        finally:
            server.stop()
            shutil.rmtree(server.data_dir, ignore_errors=True)


if __name__ == "__main__":
    HATPD = os.path.abspath(sys.argv.pop(1))
    unittest.main()
