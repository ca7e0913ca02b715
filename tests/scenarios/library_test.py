#!/usr/bin/env python3
"""The library: the PR2 brings book1 to the member H1 at his desk. The robot has picked the
book and carries it when the member pushes his desk back into the corner where the robot was
to stand to hand it over. The tracker reports the desk's new pose (a scene update); the server
re-checks the stored geometry of what is left to do (the drive to the member and the give)
against the moved desk, invalidates the plan naming the action and the desk, and replans
geometrically: the robot stops elsewhere and hands the book over at another pose. The
execution layer is the HTTP route here (the test reports each action as a robot would), then
the robot's last two actions run and the member holds the book; a kill -9 after the replan
changes nothing of that.
Run by CTest: library_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
import json
import math
import time

from story import Story, example, main

GOAL = "BringBook(book1, H1)"
# The desk, pushed from in front of the member into the corner of the member's side where the
# robot stood to hand the book over.
DESK_PUSHED = {"object": "desk", "pose": {"xyz": [4.5, 1.9, 0.5]}}


class Library(Story):
    def report(self, sid, plan, action, *statuses):
        for status in statuses:
            self.ok("POST", "/v1/sessions/%s/updates" % sid,
                    {"action_status": {"plan": plan, "action": action, "status": status}})

    def give_of(self, plan):
        return next(att for a in plan["result"]["actions"] for att in a.get("attachments", [])
                    if att["predicate"] == "canGive")

    def story(self, crash):
        scene = json.loads(example("library", "scene.json"))
        scene.pop("$schema", None)
        sid = self.session_of("library/library.hatp", state=example("library", "problem.hatp"),
                              scene=scene)
        events = self.events(sid)
        # The plan: drive to the table, pick the book, drive to the member, hand it over.
        first = self.execute(sid, GOAL, mode="first")
        self.assertEqual(self.names(first), [
            "Navigate(PR2, entrance, table_side)", "Pick(PR2, book1, table1)",
            "Navigate(PR2, table_side, member_side)", "Give(PR2, book1, H1)"])
        handover = self.give_of(first)["object_pose"]["xyz"]

        # The robot drives to the table and picks the book up: it carries it now.
        self.report(sid, first["id"], 0, "started", "succeeded")
        self.report(sid, first["id"], 1, "started", "succeeded")
        self.assertEqual(self.session(sid)["scene"]["agents"]["PR2"]["holds"], ["book1"])

        # The member pushes his desk back; the tracker says where it is now.
        moved = self.ok("POST", "/v1/sessions/%s/updates" % sid, {"scene": [DESK_PUSHED]})
        self.assertEqual(moved["scene"], {"applied": 1})

        # Within that update the plan is invalidated, the moved desk named; the give was
        # re-checked with the drive (their swept volumes meet the desk's old and new places).
        deadline = time.time() + 30
        while not events.of("plan_invalidated"):
            self.assertLess(time.time(), deadline, "no invalidation")
            time.sleep(0.02)
        invalidated = events.of("plan_invalidated")[0]
        self.assertEqual(invalidated["plan"], first["id"])
        self.assertIn("is no longer geometrically possible", invalidated["reason"])
        self.assertIn("desk", invalidated["reason"])
        report = invalidated["geometry"]
        self.assertIn(3, report["checked"])  # the give's step (after pick, navigate)
        self.assertEqual(report["broken"][0]["obstacles"][0]["body"], "desk")

        # The new version: the drive to the member and a give at another hand-over pose.
        second = self.wait_session(
            sid, lambda s: s["current_plan"]["id"] != first["id"] and not s["current_plan"]["invalid"],
            what="the replanned version")["current_plan"]
        replanned = self.plan(second["id"])
        self.assertEqual(replanned["replaces"], first["id"])
        self.assertEqual(self.names(replanned), ["Navigate(PR2, table_side, member_side)",
                                                 "Give(PR2, book1, H1)"])
        other = self.give_of(replanned)["object_pose"]["xyz"]
        self.assertGreater(math.dist(handover, other), 0.1, (handover, other))
        if crash:
            self.crash_and_restart()
            self.assertEqual(self.session(sid)["current_plan"]["id"], second["id"])

        # The robot drives there and hands the book over: the member holds it.
        self.report(sid, second["id"], 0, "started", "succeeded")
        self.report(sid, second["id"], 1, "started", "succeeded")
        end = self.session(sid)
        self.assertEqual(end["world"]["H1"]["holds"], "book1")
        self.assertEqual(end["scene"]["agents"]["H1"]["holds"], ["book1"])
        self.assertEqual(end["current_plan"]["actions_done"], 2)
        self.assertEqual(end["current_plan"]["version"], 2)
        desk = end["scene"]["furniture"]["desk"]["pose"]["xyz"]
        self.assertLess(math.dist(desk, DESK_PUSHED["pose"]["xyz"]), 1e-6, desk)

    def test_story(self):
        self.story(crash=False)

    def test_story_with_a_crash_after_the_replan(self):
        self.story(crash=True)


if __name__ == "__main__":
    main()
