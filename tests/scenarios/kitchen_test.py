#!/usr/bin/env python3
"""A two-human kitchen: Bob steps out, the robot tidies the key and the cup from the shelf to
the table while Alice watches, Bob comes back; Alice, who saw it all, tells Bob where the key
is (the robot telling him would cost more); she takes the cup, he takes the key.
Run by CTest: kitchen_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
from story import Story, main

GOAL = "Tidy(ALICE, BOB, ROBOT)"
THE_PLAN = ["Leave(BOB)", "MoveObject(ROBOT, KEY, SHELF, TABLE)",
            "MoveObject(ROBOT, CUP, SHELF, TABLE)", "Enter(BOB)", "Fetch(ALICE, CUP, TABLE)",
            "HumanTells(ALICE, BOB, KEY)", "Fetch(BOB, KEY, TABLE)"]
LEAVE, MOVE_KEY, MOVE_CUP, ENTER, ALICE_FETCH, TELL, BOB_FETCH = range(7)


class Kitchen(Story):
    def start(self):
        sid = self.session_of("beliefs/two_humans.hatp")
        team = self.team(sid, "ALICE", "BOB", "ROBOT")
        plan = self.execute(sid, GOAL, belief_aware=True)
        self.assertEqual(self.names(plan), THE_PLAN)
        # One inform, to the one who did not see, by the one who did.
        self.assertEqual(plan["result"]["beliefs"]["sync_actions"], [TELL])
        return sid, team, plan

    def check_the_end(self, sid, lines, plan):
        world = self.world(sid)
        self.assertEqual((world["ALICE"]["holds"], world["BOB"]["holds"]), ("CUP", "KEY"))
        # Alice saw everything; Bob missed both moves, was told about the key, and saw Alice
        # take the cup: nobody is wrong about anything at the end.
        for human in ("ALICE", "BOB"):
            self.assertEqual(self.beliefs(sid, human)["divergences"], [], human)
        s = self.session(sid)
        self.assertEqual((s["current_plan"]["id"], s["current_plan"]["version"]), (plan["id"], 1))
        # Bob was out for both moves, and back before Alice spoke to him.
        self.assertRanInOrder(lines, LEAVE, MOVE_KEY)
        self.assertRanInOrder(lines, MOVE_CUP, ENTER)
        self.assertRanInOrder(lines, ENTER, TELL)
        self.assertRanInOrder(lines, TELL, BOB_FETCH)

    def test_story(self):
        sid, team, plan = self.start()
        self.check_the_end(sid, self.finish(team), plan)

    def test_story_with_a_crash_when_bob_is_back(self):
        sid, team, plan = self.start()
        self.wait_session(sid, lambda s: s["current_plan"]["actions_done"] >= ENTER + 1,
                          what="Bob's return")
        self.crash_and_restart()
        self.check_the_end(sid, self.finish(team), plan)


if __name__ == "__main__":
    main()
