"""Session snapshots and retention (issue 16, defect 12), through a real hatpd: a restart after
kill -9 rebuilds the same session from its newest snapshot and the journal after it; the
journal and old plan versions behind the snapshot are pruned (or archived with --archive).

    python3 snapshot_test.py path/to/hatpd
"""
import json
import os
import signal
import sqlite3
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hatpd_process import Hatpd  # noqa: E402

HATPD = None

COUNTER_DOMAIN = """
factdatabase {
  define entityAttributes Agent { dynamic atom int n; dynamic set int seen; dynamic atom Agent peer; }
  X = new Agent; Y = new Agent;
}
HTN {
  action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
}
"""


class Server(Hatpd):
    def __init__(self, *extra, data_dir=None):
        super().__init__(HATPD, "--no-defaults", *extra, data_dir=data_dir,
                         prefix="hatpd-snapshot-")

    def request(self, method, path, body=None):
        return self.request_json(method, path, body)

    def wait_plan(self, plan_id):
        st, body = self.request("GET", "/v1/plans/%s?wait_ms=10000" % plan_id)
        assert st == 200, body
        return body

    def db(self, sql, *args):
        con = sqlite3.connect(os.path.join(self.data_dir, "hatpd.sqlite"))
        try:
            return con.execute(sql, args).fetchall()
        finally:
            con.close()


def session_view(server, sid):
    """What a restart must keep: the world, both agents' beliefs, seq and the current plan."""
    st, sess = server.request("GET", "/v1/sessions/" + sid)
    assert st == 200, sess
    view = {k: sess[k] for k in ("seq", "world", "current_plan")}
    for agent in ("X", "Y"):
        st, b = server.request("GET", "/v1/sessions/%s/beliefs/%s" % (sid, agent))
        assert st == 200, b
        view["beliefs_" + agent] = b["beliefs"]
    return view


def wait_for(predicate, timeout=10):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


class SnapshotTest(unittest.TestCase):
    def fill(self, server, sid, first, count):
        for i in range(first, first + count):
            changes = [{"entity": "X", "attribute": "seen", "add": i},
                       {"entity": "Y", "attribute": "n", "value": i, "observed_by": ["Y"]}]
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid,
                                      {"changes": changes, "source": "w", "source_seq": i})
            self.assertEqual(st, 200, body)
            self.assertTrue(body["applied"], body)

    def test_restart_from_snapshot_and_tail_equals_the_session(self):
        server = Server("--snapshot-every-updates", "5", "--journal-keep", "2", "--plan-keep", "1")
        server.start()
        try:
            st, dom = server.request("POST", "/v1/domains", {"name": "c", "source": COUNTER_DOMAIN})
            self.assertEqual(st, 201, dom)
            st, sess = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            sid = sess["id"]
            self.fill(server, sid, 1, 12)
            # Plan versions: the first is reported on; two more replace it (--plan-keep 1).
            st, job = server.request("POST", "/v1/sessions/%s/plans" % sid,
                                     {"goal": "step(X); step(X)"})
            server.wait_plan(job["id"])
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "action_status": {"plan": job["id"], "action": 0, "status": "succeeded"}})
            self.assertTrue(body["action_status"]["effects_applied"], body)
            versions = [job["id"]]
            for _ in range(3):
                st, j = server.request("POST", "/v1/sessions/%s/plans" % sid,
                                       {"goal": "step(X); step(X); step(X)"})
                server.wait_plan(j["id"])
                versions.append(j["id"])
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "action_status": {"plan": versions[-1], "action": 0, "status": "succeeded"}})
            self.assertEqual(st, 200, body)
            self.fill(server, sid, 13, 10)  # seq 24..33: snapshots at 5-update steps
            # The snapshotter runs within a second of the 5th update after the last snapshot, so
            # the last one is at seq 20 or later.
            self.assertTrue(wait_for(lambda: server.db(
                "SELECT seq FROM snapshots WHERE session_id = ?", sid)[0][0] >= 20),
                server.db("SELECT seq FROM snapshots"))
            before = session_view(server, sid)
            self.assertEqual(before["seq"], 24)
            self.assertEqual(before["world"]["X"]["n"], 2)  # one step of each reported plan
            self.assertEqual(before["current_plan"]["id"], versions[-1])
            self.assertEqual(before["current_plan"]["actions_done"], 1)
            server.stop(signal.SIGKILL)

            # The journal behind the snapshot is pruned to 2 entries; older plans are gone.
            snap_seq = server.db("SELECT seq FROM snapshots WHERE session_id = ?", sid)[0][0]
            seqs = [r[0] for r in server.db("SELECT seq FROM updates WHERE session_id = ? "
                                            "ORDER BY seq", sid)]
            self.assertEqual(seqs[0], snap_seq - 1, seqs)
            self.assertEqual(seqs[-1], 24)
            plans = {r[0] for r in server.db("SELECT id FROM plans WHERE session_id = ?", sid)}
            self.assertIn(versions[-1], plans)
            self.assertNotIn(versions[0], plans)

            server.start()
            after = session_view(server, sid)
            self.assertEqual(after, before)
            # A pruned plan is gone from the API too; a report on it is refused, not ignored.
            st, _ = server.request("GET", "/v1/plans/" + versions[0])
            self.assertEqual(st, 404)
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "action_status": {"plan": versions[0], "action": 1, "status": "succeeded"}})
            self.assertEqual(st, 400, body)
            # Sequence numbers survive the pruning: an old seq or source_seq is not reapplied.
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "seq": 3, "changes": [{"entity": "X", "attribute": "n", "value": 99}]})
            self.assertFalse(body["applied"], body)
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "source": "w", "source_seq": 7,
                "changes": [{"entity": "X", "attribute": "n", "value": 99}]})
            self.assertFalse(body["applied"], body)
            st, body = server.request("POST", "/v1/sessions/%s/updates" % sid, {
                "action_status": {"plan": versions[-1], "action": 1, "status": "succeeded"}})
            self.assertTrue(body["action_status"]["effects_applied"], body)
            self.assertEqual(session_view(server, sid)["world"]["X"]["n"], 3)
        finally:
            server.cleanup()

    def test_clean_stop_snapshots_and_archive_keeps_what_is_pruned(self):
        server = Server("--snapshot-every-updates", "0", "--snapshot-every-s", "0",
                        "--journal-keep", "0", "--plan-keep", "0", "--archive")
        server.start()
        try:
            st, dom = server.request("POST", "/v1/domains", {"name": "c", "source": COUNTER_DOMAIN})
            st, sess = server.request("POST", "/v1/sessions", {"domain": dom["id"]})
            sid = sess["id"]
            self.fill(server, sid, 1, 8)
            st, job = server.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(X)"})
            server.wait_plan(job["id"])
            st, job2 = server.request("POST", "/v1/sessions/%s/plans" % sid, {"goal": "step(Y)"})
            server.wait_plan(job2["id"])
            before = session_view(server, sid)
            self.assertEqual(server.stop(signal.SIGTERM), 0)
            # The clean stop wrote one and pruned everything behind it, archived.
            self.assertEqual(server.db("SELECT seq FROM snapshots"), [(8,)])
            self.assertEqual(server.db("SELECT count(*) FROM updates"), [(0,)])
            with open(os.path.join(server.data_dir, "archive", sid + ".updates.jsonl")) as f:
                archived = [json.loads(line) for line in f]
            self.assertEqual([a["seq"] for a in archived], list(range(1, 9)))
            self.assertEqual(archived[2]["body"]["changes"][0]["add"], 3)
            with open(os.path.join(server.data_dir, "archive", sid + ".plans.jsonl")) as f:
                plans = [json.loads(line)["plan"] for line in f]
            self.assertEqual([p["id"] for p in plans], [job["id"]])
            self.assertEqual(plans[0]["status"], "succeeded")
            server.start()
            self.assertEqual(session_view(server, sid), before)
        finally:
            server.cleanup()


if __name__ == "__main__":
    HATPD = sys.argv.pop(1)
    unittest.main()
