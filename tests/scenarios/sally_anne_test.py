#!/usr/bin/env python3
"""Sally-Anne, executed: Sally leaves, the robot moves the marble from the basket to the box
while she is out, she comes back, the robot tells her where the marble is, she takes it.
Run by CTest: sally_anne_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
from story import Story, main

GOAL = "SallyAnne(SALLY, ROBOT, MARBLE, BOX)"
THE_PLAN = ["Leave(SALLY)", "MoveObject(ROBOT, MARBLE, BASKET, BOX)", "Enter(SALLY)",
            "Tell(ROBOT, SALLY, MARBLE)", "Fetch(SALLY, MARBLE, BOX)"]
LEAVE, MOVE, ENTER, TELL, FETCH = range(5)


class SallyAnne(Story):
    def start(self):
        # The lab loads the domain, opens a session, and starts Sally and the robot.
        sid = self.session_of("beliefs/sally_anne.hatp")
        events = self.events(sid)
        team = self.team(sid, "SALLY", "ROBOT")
        # A belief-aware plan: the move is unseen, so the robot must tell her.
        plan = self.execute(sid, GOAL, belief_aware=True, mode="optimal")
        self.assertEqual(self.names(plan), THE_PLAN)
        self.assertEqual(plan["result"]["beliefs"]["sync_actions"], [TELL])
        # The reasoning needs her out during the move and back only after it: both orders are
        # in the plan the team executes, though no action reads the other's effects.
        kinds = {(l["from"], l["to"]): l["kind"] for l in plan["result"]["links"]}
        self.assertEqual(kinds.get((LEAVE, MOVE)), "observation")
        self.assertEqual(kinds.get((MOVE, ENTER)), "observation")
        return sid, events, team, plan

    def check_the_end(self, sid, lines, plan):
        # The marble is in Sally's hand, and she knows it; one plan version did it all.
        world = self.world(sid)
        self.assertEqual(world["SALLY"]["holds"], "MARBLE")
        self.assertIsNone(world["MARBLE"]["on"])
        sally = self.beliefs(sid, "SALLY")
        self.assertEqual(sally["divergences"], [])
        self.assertEqual(sally["beliefs"]["SALLY"]["holds"], "MARBLE")
        s = self.session(sid)
        self.assertEqual(s["current_plan"]["id"], plan["id"])
        self.assertEqual(s["current_plan"]["version"], 1)
        self.assertEqual(s["current_plan"]["actions_done"], len(THE_PLAN))
        # Executed in the order the belief reasoning relied on.
        self.assertRanInOrder(lines, LEAVE, MOVE)
        self.assertRanInOrder(lines, MOVE, ENTER)
        self.assertRanInOrder(lines, TELL, FETCH)

    def test_story(self):
        sid, events, team, plan = self.start()
        # The agents execute; Sally's false belief is repaired by the Tell before her Fetch.
        lines = self.finish(team)
        self.check_the_end(sid, lines, plan)
        self.assertTrue(any(e["state"] == "completed" for e in events.of("execution")))
        self.assertEqual(events.of("plan_invalidated"), [])

    def test_story_with_a_crash_after_the_move(self):
        sid, _, team, plan = self.start()
        # hatpd is killed once the robot's unseen move is done, and restarted on its data.
        self.wait_session(sid, lambda s: s["current_plan"]["actions_done"] >= 2, what="the move")
        self.crash_and_restart()
        # The agents keep going against the restarted server: same plan, same end.
        lines = self.finish(team)
        self.check_the_end(sid, lines, plan)


if __name__ == "__main__":
    main()
