#!/usr/bin/env python3
"""Geonav: a sensor closes the corridor ahead. Two robots share a floor with a warehouse in the
middle; R1 is to reach the dock L3. Both corridors are open, so the plan takes the short north
one (L1 -> WA -> L3); the lidar's driver starts with a glitch, a cloud with a NaN in it
(refused, naming the field, nothing applied). While R1 drives to WA, the simulated lidar
publishes a point cloud over DDS
that shows a wall across the north corridor, between WA and the dock. The server re-checks the
plan's stored base paths against the new voxels at once (within that one update): the drive
from WA to L3 is broken, the plan is invalidated naming the action and the voxels, and the
session replans geometrically from where R1 will be (WA). The new version goes round the
warehouse by the south corridor, its path clear of the wall, and the team reaches the dock.
Run by CTest: geonav_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
import base64
import json
import math
import struct
import subprocess
import time

from story import Story, example, main
import story

GOAL = "Reach(L3)"


def the_floor():
    """examples/geonav's scene without the sensed clutter: both corridors open."""
    scene = json.loads(example("geonav", "scene.json"))
    scene.pop("$schema", None)
    scene["occupancy"].pop("boxes")
    return scene


def wall_cloud():
    """What the lidar on the wall at (4.0, 2.3, 1.2) sees: a wall across the north corridor at
    x = 5.6 (y 1.0 to 3.4, up to 1.5 m), as base64 float32 x, y, z."""
    flat = []
    for i in range(49):
        for k in range(31):
            flat += [5.6, 1.0 + 0.05 * i, 0.05 * k]
    return {"type": "cloud", "origin": [4.0, 2.3, 1.2],
            "points": base64.b64encode(struct.pack("<%df" % len(flat), *flat)).decode()}


class Geonav(Story):
    def base_paths(self, plan):
        return [p for a in plan["result"]["actions"] for att in a.get("attachments", [])
                for p in att.get("base_path", [])]

    def test_story(self):
        sid = self.session_of("geonav/geonav.hatp", state=example("geonav", "problem.hatp"),
                              scene=the_floor())
        events = self.events(sid)
        # The lidar's driver starts with a glitch, a cloud with a NaN in it: hatpd refuses the
        # sample, naming the field, and nothing changes (hatp-dds exits 4: rejected).
        glitch = {"topic": "update", "session": sid, "source": "lidar-glitch", "source_seq": 1,
                  "occupancy": [{"type": "cloud", "origin": [4.0, 2.3, 1.2], "points": base64.b64encode(
                      struct.pack("<6f", 5.6, 1.0, 0.1, 5.6, float("nan"), 0.2)).decode()}]}
        refused = self.publish(json.dumps(glitch))
        self.assertEqual(refused.returncode, 4, refused.stdout + refused.stderr)
        self.assertIn("/occupancy/0/points", refused.stderr)
        self.assertIn("points[1].y: not a finite number", refused.stderr)
        self.assertEqual(self.ok("GET", "/v1/sessions/%s/occupancy" % sid)["occupied"], 0)

        # The robots start listening; each action takes 5 s, time for the sensor to speak.
        team = self.team(sid, "R1", "R2", action_ms=5000)
        first = self.execute(sid, GOAL)
        self.assertEqual(self.names(first), ["Navigate(R1, L1, WA)", "Navigate(R1, WA, L3)"])
        self.assertTrue(all(y > -0.5 for _, y, _ in self.base_paths(first)), "north of the warehouse")

        # R1 sets off towards WA.
        self.wait_for(events, lambda: any(
            (e.get("action_status") or {}).get("status") == "started"
            for e in events.of("update_applied")), "R1 starting")

        # The lidar publishes its cloud over DDS (the tool waits for hatpd's acknowledgement).
        update = {"topic": "update", "session": sid, "source": "lidar", "source_seq": 1,
                  "occupancy": [wall_cloud()]}
        sent = self.publish(json.dumps(update))
        self.assertEqual(sent.returncode, 0, sent.stdout + sent.stderr)

        # Within that one update the plan is invalidated: the drive WA -> L3 meets the wall.
        self.wait_for(events, lambda: events.of("plan_invalidated"), "the invalidation")
        invalidated = events.of("plan_invalidated")[0]
        self.assertEqual(invalidated["plan"], first["id"])
        self.assertIn("action 1 (Navigate(R1, WA, L3))", invalidated["reason"])
        self.assertIn("occupancy map", invalidated["reason"])
        broken = invalidated["geometry"]["broken"][0]
        self.assertEqual(broken["part"], "base path")
        voxels = broken["obstacles"][0]["voxels"]
        self.assertTrue(voxels and all(abs(v["center"][0] - 5.6) < 0.11 for v in voxels), voxels)
        with events.lock:
            kinds = [(k, d) for k, _, d in events.events]
        at_cloud = next(i for i, (k, d) in enumerate(kinds)
                        if k == "update_applied" and "occupancy" in d)
        at_invalid = next(i for i, (k, d) in enumerate(kinds) if k == "plan_invalidated")
        self.assertGreater(at_invalid, at_cloud)
        self.assertFalse([d for k, d in kinds[at_cloud + 1:at_invalid] if k == "update_applied"
                          and "occupancy" in d], "a second cloud was needed")

        # The new version goes from WA (where R1 is driving) round the warehouse, south.
        second = self.wait_session(
            sid, lambda s: s["current_plan"]["id"] != first["id"] and not s["current_plan"]["invalid"],
            what="the replanned version")["current_plan"]
        replanned = self.plan(second["id"])
        self.assertEqual(replanned["replaces"], first["id"])
        self.assertEqual(self.names(replanned), ["Navigate(R1, WA, L3)"])
        path = self.base_paths(replanned)
        self.assertTrue(any(y < -2.0 for _, y, _ in path), "by the south corridor: %s" % path)
        # Clear of the new voxels: no pose of the path within the robot's half width of one.
        occupied = self.ok("GET", "/v1/sessions/%s/occupancy" % sid)["voxels"]
        self.assertGreater(len(occupied), 100)
        for x, y, _ in path:
            nearest = min(math.hypot(x - vx, y - vy) for vx, vy, _, _ in occupied)
            self.assertGreater(nearest, 0.33, (x, y))
        for a, b in zip(path, path[1:]):  # and between the poses
            for t in (0.25, 0.5, 0.75):
                x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
                self.assertFalse(5.2 < x < 6.0 and y > 0.9, (x, y))

        # The team reaches the dock.
        self.finish(team, timeout=90)
        end = self.session(sid)
        self.assertEqual(end["world"]["R1"]["at"], "L3")
        self.assertEqual(end["current_plan"]["version"], 2)
        self.assertEqual(end["current_plan"]["actions_done"], end["current_plan"]["actions"])
        self.assertEqual(len(events.of("plan_invalidated")), 1, events.of("plan_invalidated"))
        base = end["scene"]["agents"]["R1"]["base"]
        self.assertLess(math.hypot(base["x"] - 8.0, base["y"]), 0.05, base)

    def publish(self, line):
        """One JSON line through `hatp-dds publish` (a simulated sensor on DDS)."""
        return subprocess.run(
            [story.HATP_DDS, "--domain", str(story.DDS_DOMAIN), "--partition", self.partition,
             "--timeout-ms", "20000", "publish"],
            input=line + "\n", capture_output=True, text=True, timeout=60)

    def wait_for(self, events, predicate, what, timeout=30):
        deadline = time.time() + timeout
        while not predicate():
            if time.time() > deadline:
                with events.lock:
                    self.fail("no %s; events: %s" % (what, json.dumps(events.events)[-3000:]))
            time.sleep(0.02)


if __name__ == "__main__":
    main()
