"""What a scenario needs: a real hatpd (SQLite data directory, Cyclone DDS on loopback), the
team's simulated agents (`hatp-dds agent`, one process each), the session's event stream, and a
few words to tell the story with. A scenario is a unittest.TestCase that subclasses Story:

    class SallyAnne(Story):
        def test_story(self):
            sid = self.session_of("beliefs/sally_anne.hatp")   # the domain, a session
            team = self.team(sid, "SALLY", "ROBOT")            # the agents start listening
            plan = self.execute(sid, GOAL, belief_aware=True)  # the plan, dispatched
            self.finish(team)                                  # the agents reach the goal
            self.assertEqual(self.world(sid)["SALLY"]["holds"], "MARBLE")

Usage of a scenario file: SCENARIO.py PATH_TO_HATPD PATH_TO_HATP_DDS DDS_DOMAIN [unittest args].
Each file runs on its own DDS domain id and a random partition, so scenarios run side by side."""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import uuid

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(ROOT, "server", "tests"))
from hatpd_process import Hatpd, http_json, sse_blocks  # noqa: E402

HATPD = HATP_DDS = None
DDS_DOMAIN = None


def main():
    """The scenario file's entry point: takes the binaries and the DDS domain from argv."""
    global HATPD, HATP_DDS, DDS_DOMAIN
    HATPD, HATP_DDS, DDS_DOMAIN = sys.argv[1], sys.argv[2], int(sys.argv[3])
    del sys.argv[1:4]
    unittest.main(module="__main__")


def example(*parts):
    with open(os.path.join(ROOT, "examples", *parts)) as f:
        return f.read()


class EventStream:
    """A session's server-sent events (type, id, data), read on a thread."""

    def __init__(self, port, session, last_event_id=None, keep=None):
        """`last_event_id`: resume after that event; `keep`: hang up after that many events."""
        self.events = []
        self.lock = threading.Lock()
        self.keep = keep
        self.done = threading.Event()
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=60)
        head = "GET /v1/sessions/%s/events HTTP/1.1\r\nHost: x\r\n" % session
        if last_event_id is not None:
            head += "Last-Event-ID: %d\r\n" % last_event_id
        self.sock.sendall((head + "\r\n").encode())
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        try:
            for event in sse_blocks(self.sock):
                with self.lock:
                    self.events.append(event)
                    if self.keep is not None and len(self.events) >= self.keep:
                        return
        finally:
            self.done.set()

    def of(self, kind):
        with self.lock:
            return [d for k, _, d in self.events if k == kind]

    def close(self):
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


class Story(unittest.TestCase):
    """One scenario: its server, agents and event streams, cleaned up after the test."""

    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="hatp-scenario-")
        self.partition = "hatp-scenario-" + uuid.uuid4().hex[:12]
        self.procs, self.streams = [], []
        self.server = Hatpd(HATPD, "--no-defaults", "--dds", "--dds-domain", str(DDS_DOMAIN),
                            "--dds-partition", self.partition, data_dir=self.dir).start()

    def tearDown(self):
        for st in self.streams:
            st.close()
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
            p.out.close()
        self.server.stop()
        if not os.environ.get("HATP_SCENARIO_KEEP"):
            shutil.rmtree(self.dir, ignore_errors=True)

    # ---- HTTP

    def request(self, method, path, body=None):
        return http_json(self.server.port, method, path, body, timeout=60)[:2]

    def ok(self, method, path, body=None, expect=(200, 201, 202)):
        status, answer = self.request(method, path, body)
        self.assertIn(status, expect, answer)
        return answer

    def session_of(self, domain_file, **spec):
        """A new session on the example domain `domain_file` (under examples/)."""
        domain = self.ok("POST", "/v1/domains", {"name": os.path.basename(domain_file),
                                                 "source": example(*domain_file.split("/"))})
        spec["domain"] = domain["id"]
        return self.ok("POST", "/v1/sessions", spec)["id"]

    def session(self, sid):
        return self.ok("GET", "/v1/sessions/" + sid)

    def world(self, sid):
        return self.session(sid)["world"]

    def beliefs(self, sid, agent):
        return self.ok("GET", "/v1/sessions/%s/beliefs/%s" % (sid, agent))

    def plan(self, plan_id):
        return self.ok("GET", "/v1/plans/%s?wait_ms=20000" % plan_id)

    def execute(self, sid, goal, **options):
        """The plan requested in execute mode, once found (its job record)."""
        job = self.ok("POST", "/v1/sessions/%s/execute" % sid, {"goal": goal, "options": options})
        done = self.plan(job["id"])
        self.assertEqual(done["status"], "succeeded", done)
        return done

    def wait_session(self, sid, predicate, timeout=30, what="the session's state"):
        deadline = time.time() + timeout
        while True:
            s = self.session(sid)
            if predicate(s):
                return s
            if time.time() > deadline:
                self.fail("never reached %s; last: %s" % (what, json.dumps(s)[:1500]))
            time.sleep(0.02)

    def events(self, sid):
        st = EventStream(self.server.port, sid)
        self.streams.append(st)
        return st

    # ---- the team

    def team(self, sid, *agents, action_ms=40, **failing):
        """One simulated agent per name (`hatp-dds agent`); failing={"AGENT": "ActionName"}
        makes that agent report the first such action failed."""
        return [self.agent(sid, a, action_ms, failing.get(a)) for a in agents]

    def agent(self, sid, name, action_ms=40, fail=None):
        out = open(os.path.join(self.dir, "agent-%s-%d.log" % (name, len(self.procs))), "w+")
        cmd = [HATP_DDS, "--domain", str(DDS_DOMAIN), "--partition", self.partition,
               "--timeout-ms", "40000", "agent", "--session", sid, "--agent", name,
               "--action-ms", str(action_ms)]
        if fail:
            cmd += ["--fail", fail, "--fail-reason", "simulated failure of " + fail]
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        p.out = out
        p.name = name
        self.procs.append(p)
        return p

    def finish(self, team, timeout=60):
        """Waits for every agent to end (the goal reached); their JSON lines, all agents."""
        lines = []
        for p in team:
            p.wait(timeout=timeout)
            p.out.seek(0)
            text = p.out.read()
            self.assertEqual(p.returncode, 0, "%s: %s" % (p.name, text[-3000:]))
            lines += [json.loads(l) for l in text.splitlines() if l.startswith("{")]
        return lines

    def crash_and_restart(self):
        """kill -9, then a restart on the same data directory."""
        self.server.stop(signal.SIGKILL)
        self.server.start()

    # ---- what a story asserts

    def assertRanInOrder(self, lines, before, after):
        """Action `after` started once `before` had ended (the agents' own reports)."""
        ended = [l["t_ns"] for l in lines if l["event"] == "succeeded" and l["action"] == before]
        started = [l["t_ns"] for l in lines if l["event"] == "started" and l["action"] == after]
        self.assertTrue(ended and started, (before, after, lines))
        self.assertLessEqual(max(ended), min(started), "action %d started before %d ended"
                             % (after, before))

    def names(self, plan):
        return ["%s(%s)" % (a["name"], ", ".join(a["args"])) for a in plan["result"]["actions"]]
