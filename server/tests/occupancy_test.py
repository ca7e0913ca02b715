#!/usr/bin/env python3
"""Occupancy updates through hatpd (issue 19): point clouds (base64 float32 x, y, z with their
sensor origin), occupied / free boxes and cleared regions in POST /v1/sessions/{id}/updates,
checked whole (a bad item is a 400 naming its JSON path, and nothing of the update is applied),
journaled, and rebuilt to the same octree after kill -9.
Usage: occupancy_test.py PATH_TO_HATPD [unittest args]."""
import base64
import json
import math
import os
import signal
import struct
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hatpd_process import Hatpd, http_json  # noqa: E402

HATPD = None
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def read(*parts):
    with open(os.path.join(ROOT, *parts)) as f:
        return f.read()


def points(xyz):
    """The wire form: base64 of little-endian float32 x, y, z per point."""
    flat = [c for p in xyz for c in p]
    return base64.b64encode(struct.pack("<%df" % len(flat), *flat)).decode()


def wall(x, y0, y1, z0=0.0, z1=1.5, step=0.05):
    """A wall of points across the corridor at x (what a sensor sees of a closed door)."""
    out = []
    ny, nz = int(round((y1 - y0) / step)), int(round((z1 - z0) / step))
    for i in range(ny + 1):
        for k in range(nz + 1):
            out.append((x, y0 + i * step, z0 + k * step))
    return out


def cloud(xyz, origin, **extra):
    item = {"type": "cloud", "origin": list(origin), "points": points(xyz)}
    item.update(extra)
    return item


class Client:
    def __init__(self, server):
        self.server = server

    def request(self, method, path, body=None):
        return http_json(self.server.port, method, path, body, timeout=60)[:2]

    def geonav_session(self):
        scene = json.loads(read("examples", "geonav", "scene.json"))
        scene.pop("$schema", None)
        scene["occupancy"].pop("boxes")  # the corridors are open until a sensor says otherwise
        st, d = self.request("POST", "/v1/domains", {"name": "geonav",
                                                     "source": read("examples", "geonav", "geonav.hatp")})
        assert st == 201, d
        st, s = self.request("POST", "/v1/sessions", {"domain": d["id"], "scene": scene,
                                                      "state": read("examples", "geonav", "problem.hatp")})
        assert st == 201, s
        return s["id"]

    def occupancy(self, sid, keys=True):
        st, o = self.request("GET", "/v1/sessions/%s/occupancy%s" % (sid, "?keys=true" if keys else ""))
        assert st == 200, o
        return o

    def update(self, sid, body):
        return self.request("POST", "/v1/sessions/%s/updates" % sid, body)


class Occupancy(unittest.TestCase):
    def setUp(self):
        self.server = Hatpd(HATPD, "--no-defaults", "--workers", "2", prefix="hatpd-occ-").start()
        self.c = Client(self.server)
        self.sid = self.c.geonav_session()

    def tearDown(self):
        self.server.cleanup()

    def test_a_cloud_marks_its_ends_occupied_and_its_rays_free(self):
        self.assertEqual(self.c.occupancy(self.sid)["occupied"], 0)
        st, r = self.c.update(self.sid, {"occupancy": [cloud(wall(5.6, 1.0, 3.4), (4.0, 2.3, 1.2))]})
        self.assertEqual(st, 200, r)
        self.assertEqual(r["occupancy"], {"points": 49 * 31, "boxes": 0})
        occ = self.c.occupancy(self.sid)
        self.assertGreater(len(occ["keys"]), 100)
        for x, y, z, size in occ["voxels"]:
            self.assertLess(abs(x - 5.6), 0.1 + size, (x, y, z))
        # Seen through: a free box then a ray through it leaves it free; an occupied box
        # elsewhere shows up; "clear" forgets it again.
        st, r = self.c.update(self.sid, {"occupancy": [
            {"type": "occupied", "min": [1.0, -3.0, 0.0], "max": [1.5, -2.5, 0.5]}]})
        self.assertEqual(st, 200, r)
        inside = [v for v in self.c.occupancy(self.sid, keys=False)["voxels"] if v[0] < 2]
        self.assertTrue(inside)
        st, r = self.c.update(self.sid, {"occupancy": [
            {"type": "clear", "min": [0.9, -3.1, -0.1], "max": [1.6, -2.4, 0.6]}]})
        self.assertEqual(st, 200, r)
        self.assertEqual([v for v in self.c.occupancy(self.sid, keys=False)["voxels"] if v[0] < 2], [])
        st, s = self.c.request("GET", "/v1/sessions/" + self.sid)
        self.assertEqual(s["scene"]["occupancy"]["points_inserted"], 49 * 31)

    def test_invalid_clouds_get_a_400_naming_the_field_and_nothing_is_applied(self):
        good = cloud(wall(5.6, 1.0, 1.5), (4.0, 2.3, 1.2))
        nan = wall(5.6, 1.0, 1.2)
        nan[3] = (5.6, float("nan"), 0.1)
        cases = [
            ("NaN", cloud(nan, (4.0, 2.3, 1.2)), "/occupancy/1/points", "points[3].y"),
            ("empty", {"type": "cloud", "origin": [4, 2.3, 1.2], "points": ""},
             "/occupancy/1/points", "no points"),
            ("out of bounds", cloud([(5.6, 1.0, 0.2), (55.0, 1.0, 0.2)], (4.0, 2.3, 1.2)),
             "/occupancy/1/points", "points[1].x"),
            ("wrong length", {"type": "cloud", "origin": [4, 2.3, 1.2],
                              "points": base64.b64encode(b"\0" * 13).decode()},
             "/occupancy/1/points", "13"),
            ("not base64", {"type": "cloud", "origin": [4, 2.3, 1.2], "points": "**"},
             "/occupancy/1/points", "base64"),
            ("origin out of bounds", cloud(wall(5.6, 1.0, 1.2), (4.0, 2.3, 99.0)),
             "/occupancy/1/origin", "origin"),
            ("no origin", {"type": "cloud", "points": points([(5.6, 1.0, 0.2)])},
             "/occupancy/1", "origin"),
            ("inverted box", {"type": "occupied", "min": [1, 1, 1], "max": [0, 2, 2]},
             "/occupancy/1/max", "greater"),
            ("box out of bounds", {"type": "free", "min": [1, 1, 1], "max": [2, 2, 200]},
             "/occupancy/1/max", "limits"),
        ]
        world_before = self.c.request("GET", "/v1/sessions/" + self.sid)[1]
        for name, bad, path, said in cases:
            with self.subTest(name):
                # The good cloud first and a world change: the whole update is refused.
                st, r = self.c.update(self.sid, {
                    "changes": [{"entity": "R1", "attribute": "at", "value": "WA"}],
                    "occupancy": [good, bad]})
                self.assertEqual(st, 400, r)
                self.assertEqual(r["error"]["details"]["path"], path, r)
                self.assertIn(said, r["error"]["message"], r)
        # The schema's own checks (an unknown type, a property of nothing) name the path too.
        st, r = self.c.update(self.sid, {"occupancy": [{"type": "sphere"}]})
        self.assertEqual(st, 400, r)
        self.assertEqual(r["error"]["details"]["path"], "/occupancy/0/type", r)
        st, r = self.c.update(self.sid, {"occupancy": [dict(good, colour="red")]})
        self.assertEqual(st, 400, r)
        self.assertIn("/occupancy/0", r["error"]["details"]["path"], r)
        after = self.c.request("GET", "/v1/sessions/" + self.sid)[1]
        self.assertEqual(after["seq"], world_before["seq"])
        self.assertEqual(after["world"], world_before["world"])
        occ = self.c.occupancy(self.sid)
        self.assertEqual(occ["keys"], [])
        self.assertEqual(occ["points_inserted"], 0)

    def test_a_session_without_a_scene_has_no_occupancy(self):
        st, d = self.c.request("POST", "/v1/domains", {"name": "g2", "source": read("examples", "geonav", "geonav.hatp")})
        st, s = self.c.request("POST", "/v1/sessions", {"domain": d["id"],
                                                        "state": read("examples", "geonav", "problem.hatp")})
        self.assertEqual(st, 201, s)
        st, r = self.c.update(s["id"], {"occupancy": [cloud([(1, 1, 1)], (0, 0, 1))]})
        self.assertEqual(st, 400, r)
        self.assertEqual(r["error"]["details"]["path"], "/occupancy")
        st, r = self.c.request("GET", "/v1/sessions/%s/occupancy" % s["id"])
        self.assertEqual(st, 404, r)


class Restart(unittest.TestCase):
    """kill -9 between clouds: the journal's clouds rebuild the same octree, and later clouds
    change it exactly as they change a server that never stopped (log-odds included)."""

    def test_kill_9_between_clouds_rebuilds_the_same_octree(self):
        crashing = Hatpd(HATPD, "--no-defaults", prefix="hatpd-occ-crash-").start()
        steady = Hatpd(HATPD, "--no-defaults", prefix="hatpd-occ-steady-").start()
        try:
            a, b = Client(crashing), Client(steady)
            sa, sb = a.geonav_session(), b.geonav_session()
            # Three views of the corridor from different places, a box, and a ray through a
            # part of the first wall (it stops being occupied after enough misses).
            clouds = [
                [cloud(wall(5.6, 1.0, 3.4), (4.0, 2.3, 1.2))],
                [cloud(wall(5.6, 1.5, 2.5, 0.0, 0.6), (3.0, 1.0, 0.5), max_range=6.0),
                 {"type": "occupied", "min": [1.0, -3.0, 0.0], "max": [1.5, -2.5, 0.5]}],
                [cloud(wall(7.0, 1.0, 3.0), (4.0, 2.3, 1.2))] * 3,
                [{"type": "clear", "min": [5.4, 1.0, 0.0], "max": [5.8, 1.6, 1.6]},
                 cloud(wall(5.6, 2.0, 2.4, 0.5, 0.9), (4.5, 2.2, 0.7))],
            ]
            for i, items in enumerate(clouds[:2]):
                for c, s in ((a, sa), (b, sb)):
                    st, r = c.update(s, {"occupancy": items})
                    self.assertEqual(st, 200, r)
            before = a.occupancy(sa)
            self.assertEqual(before["keys"], b.occupancy(sb)["keys"])
            self.assertGreater(len(before["keys"]), 500)
            crashing.stop(signal.SIGKILL)
            crashing.start()
            after = a.occupancy(sa)
            self.assertEqual(after["keys"], before["keys"])
            self.assertEqual(after["voxels"], before["voxels"])
            for items in clouds[2:]:
                for c, s in ((a, sa), (b, sb)):
                    st, r = c.update(s, {"occupancy": items})
                    self.assertEqual(st, 200, r)
                crashing.stop(signal.SIGKILL)
                crashing.start()
                self.assertEqual(a.occupancy(sa)["keys"], b.occupancy(sb)["keys"])
            final = b.occupancy(sb)
            self.assertNotEqual(final["keys"], before["keys"])
        finally:
            crashing.cleanup()
            steady.cleanup()


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
