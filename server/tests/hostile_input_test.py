#!/usr/bin/env python3
"""Hostile request bodies against a real hatpd (issue 16): each reproduction is sent as an
attacker would, without authentication (the default), and the server must answer a clear 400
and stay up. Usage: hostile_input_test.py PATH_TO_HATPD [unittest args]."""
import http.client
import json
import os
import sys
import threading
import unittest

from hatpd_process import Hatpd
from shared_domains import LOOP_DOMAIN

HATPD = None
EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples")

# Issue 16, defect 1: about 200 KB nested 100,000 levels deep where the schema lets any value
# through (the free-form `social_rules` overrides), in a body the fast parser refuses for
# another reason: a number too big for it before the nesting, or a NUL byte after it. The
# fallback parser had no depth limit and the deep value was then copied recursively: hatpd died
# of a stack overflow.
DEPTH = 100000
DEEP = b"[" * DEPTH + b"]" * DEPTH
RULES_AFTER_NUMBER = b'{"social_rules": {"n": 0e999999, "x": ' + DEEP + b"}}"
RULES_BEFORE_NUL = b'{"social_rules": {"x": ' + DEEP + b"}}"
# Defect 2: 8 MB of '[' ending in a NUL byte.
BRACKETS_THEN_NUL = b"[" * ((8 << 20) - 1) + b"\x00"
# Defect 7: a NUL byte silently ended the body; what followed it was ignored.
NUL_THEN_GARBAGE = b'{"goal": "Transport(C1,P21)"}\x00 this is not JSON'


def example(*parts):
    with open(os.path.join(EXAMPLES, *parts), "rb") as f:
        return f.read()


class HostileBodies(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Hatpd(HATPD).start()
        status, body = cls.request("GET", "/v1/sessions")
        assert status == 200, body
        cls.session = next(s["id"] for s in body["sessions"] if s["name"] == "dwr")
        cls.routes = ["/v1/sessions/%s/plans" % cls.session,
                      "/v1/sessions/%s/execute" % cls.session, "/v1/plan"]

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    @classmethod
    def request(cls, method, path, raw=None, timeout=60):
        conn = http.client.HTTPConnection("127.0.0.1", cls.server.port, timeout=timeout)
        conn.request(method, path, body=raw, headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        text = resp.read().decode()
        conn.close()
        return resp.status, json.loads(text) if text else None

    def assertAlive(self):
        self.assertTrue(self.server.running(), self.server.log_text()[-2000:])
        status, body = self.request("GET", "/v1/health")
        self.assertEqual(status, 200, body)

    def assertRefused(self, raw, expected_words):
        self.assertEachRefused([(route, raw) for route in self.routes], expected_words)

    def plan_bodies(self, options, tail=b""):
        """A valid request of each plan route around `options`, each followed by `tail`."""
        goal = b'"goal": "Transport(C1,P21)", "options": ' + options
        stateless = (b'{"domain": ' + json.dumps(example("dwr", "dwr.hatp").decode()).encode() +
                     b', "state": ' + json.dumps(example("dwr", "problem.hatp").decode()).encode() +
                     b", " + goal + b"}")
        session = b"{" + goal + b"}"
        return [(self.routes[0], session + tail), (self.routes[1], session + tail),
                (self.routes[2], stateless + tail)]

    def assertEachRefused(self, bodies, expected_words):
        for route, raw in bodies:
            with self.subTest(route=route):
                status, body = self.request("POST", route, raw)
                self.assertEqual(status, 400, body)
                self.assertEqual(body["error"]["code"], "invalid_json", body)
                self.assertIn(expected_words, body["error"]["message"])
                self.assertAlive()

    def test_deep_nesting_behind_a_number_the_fast_parser_refuses(self):
        self.assertEachRefused(self.plan_bodies(RULES_AFTER_NUMBER), "nested deeper than 512")

    def test_deep_nesting_followed_by_a_nul_byte(self):
        self.assertEachRefused(self.plan_bodies(RULES_BEFORE_NUL, b"\x00"), "NUL byte")

    def test_shallow_rules_still_reach_the_planner(self):
        # The same bodies, 3 levels deep instead: accepted by the parser, judged by the rules'
        # own check (an unknown key is named), so the refusals above are about depth only.
        for route, raw in self.plan_bodies(b'{"social_rules": {"x": [[[]]]}}'):
            with self.subTest(route=route):
                status, body = self.request("POST", route, raw)
                self.assertNotEqual(body.get("error", {}).get("code"), "invalid_json", body)
                self.assertAlive()

    def test_megabytes_of_brackets_ending_in_nul(self):
        self.assertRefused(BRACKETS_THEN_NUL, "NUL byte")
        # Four at once, as in the report; health is still answered afterwards.
        results = []
        threads = [threading.Thread(target=lambda: results.append(
            self.request("POST", "/v1/plan", BRACKETS_THEN_NUL)[0])) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(results, [400] * 4)
        self.assertAlive()

    def test_nul_byte_does_not_end_the_body(self):
        status, body = self.request("POST", "/v1/plan", NUL_THEN_GARBAGE)
        self.assertEqual(status, 400, body)
        self.assertIn("NUL byte", body["error"]["message"])
        self.assertEqual(body["error"]["details"]["offset"], NUL_THEN_GARBAGE.index(b"\x00"))

    def test_nesting_at_the_limit_reaches_the_schema(self):
        # 512 levels parse; the schema then refuses the value by its JSON path.
        raw = b'{"goal": ' + b"[" * 511 + b"]" * 511 + b"}"
        status, body = self.request("POST", "/v1/plan", raw)
        self.assertEqual(status, 400, body)
        self.assertNotEqual(body["error"]["code"], "invalid_json", body)
        self.assertAlive()

    def post_json(self, path, value):
        return self.request("POST", path, json.dumps(value).encode())

    def test_sequence_numbers_are_bounded(self):
        # Defect 5: seq 2^63 - 1 was accepted, and the next default (last + 1) overflowed, so
        # every later update was "duplicate" forever.
        sid = self.post_json("/v1/sessions", {"domain": self.loop_domain()})[1]["id"]
        updates = "/v1/sessions/%s/updates" % sid
        for field in ("seq", "source_seq"):
            status, body = self.post_json(updates, {field: 9223372036854775807, "source": "s",
                                                    "changes": []})
            self.assertEqual(status, 400, body)
            self.assertEqual(body["error"]["details"]["path"], "/" + field, body)
        status, body = self.post_json(updates, {"changes": []})
        self.assertEqual((status, body["applied"], body["seq"]), (200, True, 1), body)
        status, body = self.post_json(updates, {"seq": 9007199254740991, "changes": []})
        self.assertEqual((status, body["applied"]), (200, True), body)

    def test_integers_out_of_range_are_refused(self):
        # Defect 6: 18446744073709551615 for an int attribute was stored as -1.
        sid = self.post_json("/v1/sessions", {"domain": self.loop_domain()})[1]["id"]
        updates = "/v1/sessions/%s/updates" % sid
        for value in (18446744073709551615, 9223372036854775808, -9223372036854775808):
            status, body = self.post_json(updates, {"changes": [
                {"entity": "X", "attribute": "n", "value": value}]})
            self.assertEqual(status, 400, body)
            self.assertEqual(body["error"]["details"]["path"], "/changes/0", body)
            self.assertIn("out of range", body["error"]["message"])
        status, body = self.post_json(updates, {"changes": [
            {"entity": "X", "attribute": "n", "value": 9223372036854775807}]})
        self.assertEqual(status, 200, body)
        status, body = self.request("GET", "/v1/sessions/" + sid)
        self.assertEqual(body["world"]["X"]["n"], 9223372036854775807)

    def test_huge_integers_are_out_of_range(self):
        # Defect 10: -99999999999999999999 got "must be >= 1", 2^64 "type not permitted".
        for text in ("99999999999999999999", "-99999999999999999999", "18446744073709551616"):
            raw = ('{"goal": "Transport(C1,P21)", "options": {"time_limit_ms": %s}}' % text).encode()
            status, body = self.request("POST", self.routes[0], raw)
            self.assertEqual(status, 400, body)
            self.assertEqual(body["error"]["details"]["path"], "/options/time_limit_ms")
            self.assertIn("out of range", body["error"]["message"], text)

    def loop_domain(self):
        if not hasattr(self, "_loop_domain"):
            status, body = self.post_json("/v1/domains", {"name": "loop", "source": LOOP_DOMAIN})
            self.assertEqual(status, 201, body)
            type(self)._loop_domain = body["id"]
        return self._loop_domain


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
