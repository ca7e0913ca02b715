"""POST /v1/plan with an HDDL domain and problem, against a real hatpd: the plan, its IPC text
checked by the project's verifier (`hatp verify --hddl`), and the errors a client gets.
Usage: hddl_route_test.py HATPD HATP"""
import http.client
import json
import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hatpd_process import Hatpd  # noqa: E402

HATPD, HATP = sys.argv[1], sys.argv[2]
HDDL_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "planner", "tests", "hddl")


def read(name):
    with open(os.path.join(HDDL_DIR, name)) as f:
        return f.read()


class HddlRouteTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Hatpd(HATPD, "--no-defaults").start()

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def post(self, body):
        c = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=30)
        c.request("POST", "/v1/plan", json.dumps(body), {"Content-Type": "application/json"})
        r = c.getresponse()
        out = json.loads(r.read())
        c.close()
        return r.status, out

    def verify(self, domain, problem, ipc):
        with tempfile.TemporaryDirectory() as d:
            paths = []
            for name, text in (("d.hddl", domain), ("p.hddl", problem), ("plan.txt", ipc)):
                paths.append(os.path.join(d, name))
                with open(paths[-1], "w") as f:
                    f.write(text)
            return subprocess.run([HATP, "verify", "--hddl", paths[0], paths[1], "--plan", paths[2]],
                                  capture_output=True, text=True)

    def test_plan_and_ipc_text_verify(self):
        domain, problem = read("loops-domain.hddl"), read("loops-go.hddl")
        st, r = self.post({"hddl": {"domain": domain, "problem": problem}})
        self.assertEqual(st, 200, r)
        self.assertEqual(r["status"], "first", r.get("status"))  # the first plan (mode first)
        names = [a["name"] for a in r["actions"]]
        self.assertEqual(names, ["move", "move"])
        self.assertEqual([a["args"] for a in r["actions"]], [["b", "c"], ["c", "d"]])
        self.assertIn("root", r["ipc"])
        ok = self.verify(domain, problem, r["ipc"])
        self.assertEqual(ok.returncode, 0, ok.stdout + ok.stderr)
        # The verifier is not a rubber stamp: the same text with the actions swapped fails.
        lines = r["ipc"].splitlines()
        moves = [i for i, l in enumerate(lines) if " move " in l]
        lines[moves[0]], lines[moves[1]] = lines[moves[1]], lines[moves[0]]
        lines[moves[0]] = lines[moves[0]].replace(lines[moves[0]].split()[0], "0", 1)
        bad = self.verify(domain, problem, "\n".join(lines) + "\n")
        self.assertNotEqual(bad.returncode, 0)

    def test_unsolvable_problem_fails_without_plan(self):
        st, r = self.post({"hddl": {"domain": read("loops-domain.hddl"), "problem": read("loops-nogo.hddl")}})
        self.assertEqual(st, 200, r)
        self.assertEqual(r["status"], "no_plan")
        self.assertEqual(r["actions"], [])
        self.assertNotIn("ipc", r)

    def test_malformed_hddl_names_line_and_column(self):
        broken = read("loops-domain.hddl").replace("(:task go", "(:task (go", 1)
        st, r = self.post({"hddl": {"domain": broken, "problem": read("loops-go.hddl")}})
        self.assertEqual(st, 400, r)
        self.assertEqual(r["error"]["code"], "invalid_domain")
        self.assertEqual(r["error"]["details"]["path"], "/hddl")
        d = r["error"]["details"]["diagnostics"][0]
        self.assertGreater(d["line"], 1)
        self.assertGreater(d["column"], 0)

    def test_hddl_and_hatp_fields_together_are_refused(self):
        st, r = self.post({"hddl": {"domain": "x", "problem": "y"}, "goal": "go(d)"})
        self.assertEqual(st, 400, r)
        self.assertEqual(r["error"]["code"], "invalid_request")
        st, r = self.post({"hddl": {"domain": "x"}})
        self.assertEqual(st, 400, r)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
