#!/usr/bin/env python3
"""The DWR team executes while a client follows the session's events through reconnections:
it hangs up at random points and resumes with Last-Event-ID. One of K1's loads fails, so the
stream carries a replan too, and the executor's events and the workers' are published from
different threads. Every event must arrive exactly once, in strictly increasing id order.
Run by CTest: event_stream_test.py HATPD HATP_DDS DDS_DOMAIN (see story.py)."""
import random

from story import EventStream, Story, example, main

GOAL = "Transport(C1,P21); Transport(C2,P22)"


class EventStreamResumes(Story):
    def test_every_event_once_across_reconnections(self):
        rng = random.Random(4)
        sid = self.session_of("dwr/dwr.hatp", state=example("dwr", "problem.hatp"))
        team = self.team(sid, "R1", "K1", "K2", K1="Load")
        self.execute(sid, GOAL)
        # The follower: a few events per connection, then a new connection resuming after the
        # last id it saw.
        seen, last = [], None
        while not all(p.poll() is not None for p in team):
            stream = EventStream(self.server.port, sid, last_event_id=last,
                                 keep=rng.randint(1, 6))
            stream.done.wait(2)
            stream.close()
            with stream.lock:
                got = [(k, i) for k, i, _ in stream.events]
            seen += got
            if got:
                last = got[-1][1]
        self.finish(team)
        # Drain what is left, then compare with the whole stream read once from the start.
        tail = EventStream(self.server.port, sid, last_event_id=last)
        whole = EventStream(self.server.port, sid, last_event_id=0)
        self.wait_session(sid, lambda s: s["current_plan"]["actions_done"] == s["current_plan"]["actions"])
        for st in (tail, whole):
            st.done.wait(1)
        with tail.lock, whole.lock:
            seen += [(k, i) for k, i, _ in tail.events]
            everything = [(k, i) for k, i, _ in whole.events]
        tail.close()
        whole.close()
        ids = [i for _, i in seen]
        self.assertEqual(ids, sorted(set(ids)), "repeated or out of order")
        self.assertEqual(seen, everything[:len(seen)])
        kinds = {k for k, _ in everything}
        for kind in ("plan_invalidated", "replanned", "dispatch", "execution"):
            self.assertIn(kind, kinds)
        # The whole stream itself is in id order with no gap.
        all_ids = [i for _, i in everything]
        self.assertEqual(all_ids, list(range(all_ids[0], all_ids[0] + len(all_ids))))


if __name__ == "__main__":
    main()
