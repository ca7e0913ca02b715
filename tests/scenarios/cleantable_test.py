#!/usr/bin/env python3
"""Clean table: the robot and a human throw the cups away; the robot hands the book over and
the human shelves it. The robot's first grasp fails (the cup slipped): the plan is
invalidated, replanned from the world as it is (the cup still on the table, the human's
actions that ran meanwhile done), and the new version clears the table. (A failed handover
would not do: the table is already clean once the robot holds the book, which is all the
goal asks.)
Run by CTest: cleantable_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
from story import Story, example, main

GOAL = "CleanTable(TABLE1)"


class CleanTable(Story):
    def start(self):
        sid = self.session_of("cleantable/cleantable.hatp",
                              state=example("cleantable", "problem.hatp"))
        events = self.events(sid)
        team = self.team(sid, "PR2", "HUMAN1", PR2="Pick")
        plan = self.execute(sid, GOAL)
        names = self.names(plan)
        # The hard social rule PutDownForHuman makes the handover win over putting it down.
        self.assertIn("GiveObject(PR2, BOOK1, HUMAN1)", names)
        self.assertEqual(names[0], "Pick(PR2, CUP1, TABLE1)")  # the grasp that will fail
        return sid, events, team, plan

    def wait_for_the_new_version(self, sid, first):
        return self.wait_session(
            sid, lambda s: s["current_plan"]["id"] != first["id"] and not s["current_plan"]["invalid"],
            what="the replanned version")

    def check_the_end(self, sid, first):
        world = self.world(sid)
        self.assertEqual(world["TABLE1"]["supports"], [], world)
        s = self.session(sid)
        cur = s["current_plan"]
        # Exactly one replan: version 2, which picks the cup again and still hands the book
        # over (the hard rule holds in every version).
        self.assertEqual(cur["version"], 2)
        self.assertEqual(cur["actions_done"], cur["actions"])
        second = self.plan(cur["id"])
        self.assertEqual(second["replaces"], first["id"])
        names = self.names(second)
        self.assertTrue(any(n.startswith("Pick(") and "CUP1" in n for n in names), names)
        self.assertIn("GiveObject(PR2, BOOK1, HUMAN1)", names)

    def test_story(self):
        sid, events, team, first = self.start()
        self.finish(team)
        self.check_the_end(sid, first)
        invalidated = events.of("plan_invalidated")
        self.assertEqual(len(invalidated), 1, invalidated)
        self.assertIn("failed", invalidated[0]["reason"])

    def test_story_with_a_crash_after_the_replan(self):
        sid, _, team, first = self.start()
        second = self.wait_for_the_new_version(sid, first)["current_plan"]["id"]
        before = self.plan(second)
        self.crash_and_restart()
        # The plan records come back whole (issue 16, defect 7: created_ms was 0, and the
        # replan lost what it replaces).
        after = self.plan(second)
        for key in ("created_ms", "replaces", "version", "status"):
            self.assertEqual(after.get(key), before.get(key), key)
        self.assertGreater(after["created_ms"], 0)
        self.finish(team)
        self.check_the_end(sid, first)


if __name__ == "__main__":
    main()
