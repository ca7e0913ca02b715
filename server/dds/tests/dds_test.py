#!/usr/bin/env python3
"""Execution over DDS, end to end: hatpd --dds and simulated agents (hatp-dds agent), each a
separate process, on the loopback interface. Every test runs on its own DDS domain id and in
its own partition, so tests running in parallel (or another build's) do not hear each other.

Usage: dds_test.py PATH_TO_HATPD PATH_TO_HATP_DDS [unittest args, e.g. DdsTest.test_team]"""
import http.client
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

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests"))
from hatpd_process import Hatpd, sse_blocks  # noqa: E402

HATPD = None
HATP_DDS = None
DWR_GOAL = "Transport(C1,P21); Transport(C2,P22)"
# One domain id per test (the ids 7400 + 250 * domain must be free UDP ports).
DOMAINS = {
    "test_team_executes_dwr": 181,
    "test_failed_action_replans": 182,
    "test_world_update_breaks_plan": 183,
    "test_late_joining_agent": 184,
    "test_restart_resumes": 185,
    "test_bad_samples_rejected": 186,
    "test_execute_over_http_only": 187,
    "test_cleantable_team": 188,
    "test_running_action_carried": 189,
    "test_carried_action_fails": 190,
    "test_restart_running_not_redispatched": 191,
    "test_break_and_repair_together": 192,
    "test_update_answered_by_hatpd": 193,
    "test_sockets_loopback_only": 194,
    "test_security_authenticates": 195,
}
# C2 carried to P22 by hand: the DWR plan's Take(K1,C2,P12) no longer applies.
C2_BY_HAND = {"changes": [
    {"entity": "C2", "attribute": "pile", "value": "P22"},
    {"entity": "C2", "attribute": "in", "value": "L2"},
    {"entity": "P12", "attribute": "top", "value": None},
    {"entity": "P12", "attribute": "contains", "remove": "C2"},
    {"entity": "P22", "attribute": "top", "value": "C2"},
    {"entity": "P22", "attribute": "contains", "add": "C2"}]}


class Server:
    """hatpd (server/tests/hatpd_process.py) on the test's data directory, with DDS."""

    def __init__(self, data_dir, domain, partition, dds=True):
        extra = ["--dds", "--dds-domain", str(domain), "--dds-partition", partition] if dds else []
        self.hatpd = Hatpd(HATPD, *extra, data_dir=data_dir)

    def start(self):
        self.hatpd.start()
        self.port = self.hatpd.port
        return self

    def logtext(self):
        return self.hatpd.log_text()

    def stop(self, sig=signal.SIGTERM):
        if self.hatpd.running():
            self.hatpd.stop(sig)

    def request(self, method, path, body=None):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        text = resp.read().decode()
        conn.close()
        return resp.status, (json.loads(text) if text else None)

    def session(self, sid="s2"):
        status, body = self.request("GET", "/v1/sessions/" + sid)
        assert status == 200, body
        return body

    def plan(self, pid):
        status, body = self.request("GET", "/v1/plans/%s?wait_ms=10000" % pid)
        assert status == 200, body
        return body

    def wait_session(self, predicate, timeout=15, sid="s2"):
        deadline = time.time() + timeout
        while time.time() < deadline:
            s = self.session(sid)
            if predicate(s):
                return s
            time.sleep(0.02)
        raise AssertionError("session never reached the state; last: %s" % json.dumps(s)[:2000])


class Events:
    """The session's server-sent events, read on a thread."""

    def __init__(self, server, sid="s2"):
        self.events = []
        self.lock = threading.Lock()
        self.sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
        self.sock.sendall(("GET /v1/sessions/%s/events HTTP/1.1\r\nHost: x\r\n\r\n" % sid).encode())
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        for ev, _, data in sse_blocks(self.sock):
            with self.lock:
                self.events.append((ev, data))

    def of(self, kind):
        with self.lock:
            return [d for e, d in self.events if e == kind]

    def wait(self, kind, predicate=lambda d: True, timeout=15):
        deadline = time.time() + timeout
        while time.time() < deadline:
            found = [d for d in self.of(kind) if predicate(d)]
            if found:
                return found[-1]
            time.sleep(0.02)
        raise AssertionError("no %s event matched; got %s" % (kind, json.dumps(self.of(kind))[-3000:]))

    def dispatch(self, agent, plan):
        """The last dispatch to `agent` for `plan`."""
        found = [d for d in self.of("dispatch") if d["agent"] == agent and d["plan"] == plan]
        return found[-1] if found else None

    def close(self):
        self.sock.close()


def goal_reached(s):
    w = s["world"]
    return w["C1"]["pile"] == "P21" and w["C2"]["pile"] == "P22"


def udp_sockets(pid):
    """{inode: (local address, port)} of the UDP sockets process `pid` holds, from its fds and
    /proc/net/udp{,6}."""
    inodes = set()
    for fd in os.listdir("/proc/%d/fd" % pid):
        try:
            target = os.readlink("/proc/%d/fd/%s" % (pid, fd))
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = {}
    for table, family in (("/proc/net/udp", socket.AF_INET), ("/proc/net/udp6", socket.AF_INET6)):
        with open(table) as f:
            for line in f.readlines()[1:]:
                fields = line.split()
                if fields[9] not in inodes:
                    continue
                hexaddr, hexport = fields[1].split(":")
                raw = bytes.fromhex(hexaddr)
                # The kernel prints each 32-bit word in host (little-endian) order.
                raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                found[fields[9]] = (socket.inet_ntop(family, raw), int(hexport, 16))
    return found


def ss_udp(pid):
    """{inode: "local address:port" as `ss` prints it (with %DEVICE when bound to one)}."""
    out = subprocess.run(["ss", "-ulpne"], capture_output=True, text=True, check=True).stdout
    found = {}
    for line in out.splitlines()[1:]:
        if "pid=%d," % pid not in line:
            continue
        fields = line.split()
        inode = next(f[4:] for f in fields if f.startswith("ino:"))
        found[inode] = fields[3]
    return found


GOVERNANCE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules><domain_rule>
    <domains><id>%(domain)d</id></domains>
    <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
    <enable_join_access_control>true</enable_join_access_control>
    <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
    <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
    <rtps_protection_kind>SIGN</rtps_protection_kind>
    <topic_access_rules><topic_rule>
      <topic_expression>*</topic_expression>
      <enable_discovery_protection>true</enable_discovery_protection>
      <enable_liveliness_protection>true</enable_liveliness_protection>
      <enable_read_access_control>true</enable_read_access_control>
      <enable_write_access_control>true</enable_write_access_control>
      <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
      <data_protection_kind>ENCRYPT</data_protection_kind>
    </topic_rule></topic_access_rules>
  </domain_rule></domain_access_rules>
</dds>
"""

PERMISSIONS = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions><grant name="%(name)s">
    <subject_name>CN=%(name)s</subject_name>
    <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2100-01-01T00:00:00</not_after></validity>
    <allow_rule>
      <domains><id>%(domain)d</id></domains>
      <publish><topics>%(publish)s</topics><partitions><partition>*</partition></partitions></publish>
      <subscribe><topics><topic>*</topic></topics><partitions><partition>*</partition></partitions></subscribe>
    </allow_rule>
    <default>DENY</default>
  </grant></permissions>
</dds>
"""


def openssl(*args, cwd):
    subprocess.run(["openssl"] + list(args), cwd=cwd, check=True, capture_output=True)


def make_ca(root, name):
    """A certificate authority (EC P-256) in root/name-ca.pem, root/name-ca-key.pem."""
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", name + "-ca-key.pem", "-out", name + "-ca.pem", "-days", "2",
            "-subj", "/CN=%s test CA" % name, cwd=root)
    return os.path.join(root, name + "-ca.pem"), os.path.join(root, name + "-ca-key.pem")


def make_identity(root, name, ca, domain, publish=("*",)):
    """Directory root/name for --dds-security / --security: an identity signed by `ca`, the
    test CA's governance and this identity's permissions (publishing `publish`), signed by the
    test CA (identity and permissions CA at once)."""
    d = os.path.join(root, name)
    os.makedirs(d)
    ca_cert, ca_key = ca
    shutil.copy(ca_cert, os.path.join(d, "identity_ca.pem"))
    shutil.copy(TEST_CA[0], os.path.join(d, "permissions_ca.pem"))
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", "identity_key.pem", "-out", "identity.csr", "-subj", "/CN=" + name, cwd=d)
    openssl("x509", "-req", "-in", "identity.csr", "-CA", ca_cert, "-CAkey", ca_key,
            "-CAcreateserial", "-out", "identity.pem", "-days", "2", cwd=d)
    with open(os.path.join(d, "governance.xml"), "w") as f:
        f.write(GOVERNANCE % {"domain": domain})
    topics = "".join("<topic>%s</topic>" % t for t in publish)
    with open(os.path.join(d, "permissions.xml"), "w") as f:
        f.write(PERMISSIONS % {"name": name, "domain": domain, "publish": topics})
    for doc in ("governance", "permissions"):
        openssl("smime", "-sign", "-in", doc + ".xml", "-text", "-out", doc + ".p7s",
                "-signer", TEST_CA[0], "-inkey", TEST_CA[1], cwd=d)
    return d


TEST_CA = None


class DdsTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="hatp-dds-test-")
        self.domain = DOMAINS[self._testMethodName]
        self.partition = "hatp-test-" + uuid.uuid4().hex[:12]
        self.procs = []

    def tearDown(self):
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
            if hasattr(p, "out"):
                p.out.close()
            for f in (p.stdout, p.stderr):
                if f:
                    f.close()
        if not os.environ.get("HATP_DDS_KEEP"):
            shutil.rmtree(self.dir, ignore_errors=True)

    def server(self, dds=True):
        return Server(self.dir, self.domain, self.partition, dds).start()

    def tool(self, *args):
        return [HATP_DDS, "--domain", str(self.domain), "--partition", self.partition] + list(args)

    def agent(self, name, *extra, action_ms=15, timeout_ms=20000, session="s2"):
        out = open(os.path.join(self.dir, "agent-%s-%d.log" % (name, len(self.procs))), "w+")
        p = subprocess.Popen(self.tool("--timeout-ms", str(timeout_ms), "agent", "--session", session,
                                       "--agent", name, "--action-ms", str(action_ms), *extra),
                             stdout=out, stderr=subprocess.STDOUT)
        p.out = out
        self.procs.append(p)
        return p

    def run_tool(self, *args, timeout=20):
        r = subprocess.run(self.tool(*args), capture_output=True, text=True, timeout=timeout)
        return r

    def finish(self, agents, timeout=20):
        """Waits for the agents to exit; returns their JSON lines."""
        lines = {}
        for p in agents:
            p.wait(timeout=timeout)
            p.out.seek(0)
            text = p.out.read()
            self.assertEqual(p.returncode, 0, text)
            lines[p] = [json.loads(l) for l in text.splitlines() if l.startswith("{")]
        return lines

    def execute(self, srv, goal=DWR_GOAL, session="s2"):
        status, body = srv.request("POST", "/v1/sessions/%s/execute" % session, {"goal": goal})
        self.assertEqual(status, 202, body)
        return body["id"]

    def test_team_executes_dwr(self):
        srv = self.server()
        try:
            events = Events(srv)
            team = [self.agent(a) for a in ("R1", "K1", "K2")]
            plan = self.execute(srv)
            lines = self.finish(team)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            n = s["current_plan"]["actions"]
            self.assertEqual(s["current_plan"]["id"], plan)
            self.assertEqual(s["current_plan"]["actions_done"], n)
            # Every action started and succeeded once, each report journaled once.
            self.assertEqual(s["seq"], 2 * n)
            executed = [l for ls in lines.values() for l in ls if l["event"] == "succeeded"]
            self.assertEqual(sorted(l["action"] for l in executed), list(range(n)))
            # Each action was executed by its actor, and started after every action ordered
            # before it had succeeded (the agents' clocks are the machine's).
            result = srv.plan(plan)["result"]
            started = {l["action"]: l["t_ns"] for ls in lines.values() for l in ls if l["event"] == "started"}
            ended = {l["action"]: l["t_ns"] for l in executed}
            for l in executed:
                self.assertEqual(result["actions"][l["action"]]["agents"][0], l["agent"])
            self.assertTrue(result["order"])
            for before, after in result["order"]:
                self.assertLessEqual(ended[before], started[after], (before, after))
            time.sleep(0.1)
            self.assertTrue(any(d["state"] == "completed" for d in events.of("execution")))
            self.assertTrue(events.of("dispatch"))
            events.close()
        finally:
            srv.stop()

    def test_failed_action_replans(self):
        srv = self.server()
        try:
            team = [self.agent("R1"), self.agent("K1", "--fail", "Load", "--fail-reason", "gripper slipped"),
                    self.agent("K2")]
            first = self.execute(srv)
            lines = self.finish(team)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            cur = s["current_plan"]
            self.assertNotEqual(cur["id"], first)
            self.assertGreaterEqual(cur["version"], 2)
            self.assertEqual(cur["actions_done"], cur["actions"])
            rec = srv.plan(cur["id"])
            self.assertTrue(rec.get("replaces"))
            failed = [l for ls in lines.values() for l in ls if l["event"] == "failed"]
            self.assertEqual(len(failed), 1)
            self.assertEqual(failed[0]["plan"], first)
            # The agents followed the new version to the end.
            done_new = [l for ls in lines.values() for l in ls
                        if l["event"] == "succeeded" and l["plan"] == cur["id"]]
            self.assertEqual(len(done_new), cur["actions"])
        finally:
            srv.stop()

    def test_world_update_breaks_plan(self):
        srv = self.server()
        try:
            # K1 is slow: its Take(K1,C2,P12) is still ahead when the update comes.
            team = [self.agent("R1"), self.agent("K1", action_ms=400), self.agent("K2")]
            first = self.execute(srv)
            srv.wait_session(lambda s: s["current_plan"] and s["current_plan"]["actions_done"] >= 1)
            # Someone carries C2 to P22 by hand: the plan's Take(K1,C2,P12) no longer applies.
            change = {"changes": [
                {"entity": "C2", "attribute": "pile", "value": "P22"},
                {"entity": "C2", "attribute": "in", "value": "L2"},
                {"entity": "P12", "attribute": "top", "value": None},
                {"entity": "P12", "attribute": "contains", "remove": "C2"},
                {"entity": "P22", "attribute": "top", "value": "C2"},
                {"entity": "P22", "attribute": "contains", "add": "C2"}]}
            r = self.run_tool("update", "--session", "s2", "--source", "tracker", "--source-seq", "1",
                              "--json", json.dumps(change))
            self.assertEqual(r.returncode, 0, r.stderr)
            lines = self.finish(team)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            cur = s["current_plan"]
            self.assertNotEqual(cur["id"], first)
            self.assertEqual(cur["actions_done"], cur["actions"])
            names = [a["name"] + str(a["args"]) for a in srv.plan(cur["id"])["result"]["actions"]]
            self.assertFalse(any("C2" in n for n in names), names)  # only C1 is left to carry
            self.assertTrue(any(l["plan"] == cur["id"] for ls in lines.values() for l in ls))
        finally:
            srv.stop()

    def test_late_joining_agent(self):
        srv = self.server()
        try:
            early = [self.agent("R1"), self.agent("K1")]
            plan = self.execute(srv)
            # K2's first action (Unload) waits for K2 itself: execution stalls there.
            srv.wait_session(lambda s: s["current_plan"] and s["current_plan"]["actions_done"] >= 3)
            time.sleep(0.3)
            stalled = srv.session()["current_plan"]["actions_done"]
            self.assertLess(stalled, srv.session()["current_plan"]["actions"])
            # A late watcher gets the current plan and K2's dispatch at once (transient-local).
            r = self.run_tool("--timeout-ms", "5000", "watch", "--session", "s2", "--agent", "K2",
                              "--count", "2")
            self.assertEqual(r.returncode, 0, r.stderr)
            samples = [json.loads(l) for l in r.stdout.splitlines()]
            version = next(x for x in samples if x["topic"] == "PlanVersion")
            self.assertEqual(version["plan"], plan)
            self.assertEqual(version["state"], "executing")
            dispatch = next(x for x in samples if x["topic"] == "PlanDispatch")
            self.assertEqual(dispatch["agent"], "K2")
            self.assertEqual([a["name"] for a in dispatch["ready"]], ["Unload"])
            late = self.agent("K2")
            self.finish(early + [late])
            s = srv.session()
            self.assertTrue(goal_reached(s))
            self.assertEqual(s["current_plan"]["id"], plan)
        finally:
            srv.stop()

    def test_restart_resumes(self):
        srv = self.server()
        try:
            team = [self.agent(a, action_ms=120, timeout_ms=30000) for a in ("R1", "K1", "K2")]
            plan = self.execute(srv)
            srv.wait_session(lambda s: s["current_plan"] and s["current_plan"]["actions_done"] >= 2)
            srv.stop(signal.SIGKILL)
            # Published while no server runs: the tool keeps it until a subscriber acknowledges.
            pending = subprocess.Popen(
                self.tool("--timeout-ms", "20000", "update", "--session", "s2", "--source", "tracker",
                          "--source-seq", "1", "--add", "R1.path=L2"),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            self.procs.append(pending)
            time.sleep(0.4)  # the agents finish (and report) their current actions meanwhile
            srv = self.server()
            self.assertEqual(pending.wait(timeout=20), 0, pending.stderr.read())
            self.finish(team, timeout=30)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            cur = s["current_plan"]
            self.assertEqual(cur["id"], plan)
            self.assertEqual(cur["actions_done"], cur["actions"])
            # Nothing lost, nothing twice: two reports per action and the tracker's update.
            self.assertEqual(s["seq"], 2 * cur["actions"] + 1)
        finally:
            srv.stop()

    def test_bad_samples_rejected(self):
        srv = self.server()
        try:
            events = Events(srv)
            self.execute(srv)
            srv.wait_session(lambda s: s["current_plan"] is not None)
            # Unknown entity, a value that is not JSON (raw sample), an unknown session.
            # hatpd answers each rejection: the tool exits 4 with the reason.
            r = self.run_tool("update", "--session", "s2", "--source", "t", "--source-seq", "1",
                              "--set", "NOPE.at=L2")
            self.assertEqual(r.returncode, 4, r.stderr)
            self.assertIn("unknown entity 'NOPE'", r.stderr)
            r = self.run_tool("update", "--session", "s9", "--source", "t", "--source-seq", "1",
                              "--set", "R1.at=L2")
            self.assertEqual(r.returncode, 4, r.stderr)
            self.assertIn("no session s9", r.stderr)
            r = self.run_tool("status", "--session", "s2", "--plan", "p5", "--action", "99",
                              "--status", "succeeded")
            self.assertEqual(r.returncode, 4, r.stderr)
            self.assertIn("hatpd rejected ActionStatus(plan p5, action 99, outcome)", r.stderr)
            # The tool itself refuses malformed input with the JSON path.
            r = self.run_tool("update", "--session", "s2", "--json", '{"changes": [{"entity": 3}]}')
            self.assertEqual(r.returncode, 2)
            self.assertIn("/changes/0/entity", r.stderr)
            deadline = time.time() + 5
            while time.time() < deadline and len(events.of("update_rejected")) < 2:
                time.sleep(0.02)
            rejected = events.of("update_rejected")
            self.assertEqual(len(rejected), 2, rejected)
            self.assertIn("unknown entity 'NOPE'", json.dumps(rejected[0]))
            self.assertIn("action_status/action", json.dumps(rejected[1]))
            self.assertIn("no session s9", srv.logtext())
            self.assertEqual(srv.session()["seq"], 0)
            status, _ = srv.request("GET", "/v1/health")
            self.assertEqual(status, 200)
            events.close()
        finally:
            srv.stop()

    def test_execute_over_http_only(self):
        """Without --dds: dispatches are events, reports go through the updates route."""
        srv = self.server(dds=False)
        try:
            events = Events(srv)
            plan = self.execute(srv)
            busy = set()
            deadline = time.time() + 15
            while time.time() < deadline:
                if any(d["state"] == "completed" for d in events.of("execution")):
                    break
                for d in events.of("dispatch"):
                    if d["plan"] != plan:
                        continue
                    for a in d["ready"]:
                        if a["actor"] and a["id"] not in busy:
                            busy.add(a["id"])
                            for st in ("started", "succeeded"):
                                status, body = srv.request("POST", "/v1/sessions/s2/updates", {
                                    "action_status": {"plan": plan, "action": a["id"], "status": st}})
                                self.assertEqual(status, 200, body)
                time.sleep(0.01)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            self.assertEqual(s["current_plan"]["actions_done"], s["current_plan"]["actions"])
            self.assertEqual(len(busy), s["current_plan"]["actions"])
            events.close()
        finally:
            srv.stop()

    def test_cleantable_team(self):
        """The human-robot scenario: a joint handover is executed by its actor only."""
        srv = self.server()
        try:
            team = [self.agent(a, session="s4") for a in ("PR2", "HUMAN1")]
            plan = self.execute(srv, goal="CleanTable(TABLE1)", session="s4")
            self.finish(team)
            s = srv.session("s4")
            self.assertEqual(s["world"]["TABLE1"]["supports"], [])
            self.assertEqual(s["current_plan"]["id"], plan)
            self.assertEqual(s["current_plan"]["actions_done"], s["current_plan"]["actions"])
            self.assertEqual(s["seq"], 2 * s["current_plan"]["actions"])
        finally:
            srv.stop()

    # ---- an action still running when its plan is replaced

    def status(self, plan, action, status, *extra):
        r = self.run_tool("status", "--session", "s2", "--plan", plan, "--action", str(action),
                          "--status", status, *extra)
        self.assertEqual(r.returncode, 0, r.stderr)

    def replace_while_take_runs(self, srv, events):
        """Executes DWR; K1 starts Take(K1,C1,P11) (action 0, reported over DDS); C2 is carried
        by hand meanwhile, which breaks the plan. Returns (first plan, new plan)."""
        first = self.execute(srv)
        events.wait("dispatch", lambda d: d["agent"] == "K1" and d["plan"] == first and d["ready"])
        self.status(first, 0, "started")
        events.wait("dispatch", lambda d: d["agent"] == "K1" and d["running"] == [0])
        r = self.run_tool("update", "--session", "s2", "--source", "tracker", "--source-seq", "1",
                          "--json", json.dumps(C2_BY_HAND))
        self.assertEqual(r.returncode, 0, r.stderr)
        s = srv.wait_session(lambda s: s["current_plan"]["id"] != first and not s["current_plan"]["invalid"])
        new = s["current_plan"]["id"]
        # Planned from the world with the running Take done: it is not planned again.
        actions = [a["name"] + json.dumps(a["args"], separators=(",", ":")) for a in srv.plan(new)["result"]["actions"]]
        self.assertEqual(actions[0], 'Load["K1","R1","C1"]', actions)
        self.assertNotIn('Take["K1","C1","P11"]', actions)
        # Nothing of the new plan starts before the running action ends.
        for agent in ("R1", "K1", "K2"):
            d = events.wait("dispatch", lambda d: d["agent"] == agent and d["plan"] == new)
            self.assertEqual(d["ready"], [], d)
            self.assertEqual(d["waiting_for"], [{"plan": first, "action": 0}], d)
        self.assertEqual(s["world"]["K1"]["holding"], None)  # not done yet
        return first, new

    def test_running_action_carried(self):
        srv = self.server()
        try:
            events = Events(srv)
            first, new = self.replace_while_take_runs(srv, events)
            # The state of the running action survives a crash (journal).
            events.close()
            srv.stop(signal.SIGKILL)
            srv = self.server()
            events = Events(srv)
            self.assertEqual(srv.session()["current_plan"]["id"], new)
            d = events.wait("dispatch", lambda d: d["agent"] == "K1" and d["plan"] == new)
            self.assertEqual((d["ready"], d["waiting_for"]), ([], [{"plan": first, "action": 0}]), d)
            # Its success (over DDS, naming the replaced plan) is applied to the world once and
            # the new plan, checked against it, stays current and goes on.
            self.status(first, 0, "succeeded")
            applied = events.wait("update_applied", lambda d: (d["action_status"] or {}).get("plan") == first)
            self.assertEqual(applied["action_status"]["effects_applied"], True, applied)
            self.assertEqual(applied["action_status"]["carried"], True, applied)
            s = srv.session()
            self.assertEqual((s["world"]["K1"]["holding"], s["world"]["P11"]["top"]), ("C1", None))
            self.assertEqual(s["current_plan"]["id"], new)
            self.assertFalse(s["current_plan"]["invalid"])
            d = events.wait("dispatch", lambda d: d["agent"] == "K1" and d["plan"] == new and d["ready"])
            self.assertEqual([a["name"] for a in d["ready"]], ["Load"])
            self.assertEqual(d["waiting_for"], [])
            # Reported again (HTTP): journaled, not applied.
            status, body = srv.request("POST", "/v1/sessions/s2/updates", {
                "action_status": {"plan": first, "action": 0, "status": "succeeded"}})
            self.assertEqual(status, 200, body)
            self.assertEqual(body["action_status"]["effects_applied"], False, body)
            self.assertEqual(body["action_status"]["ignored"], "not the current plan")
            self.assertEqual(events.of("plan_invalidated")[-1:], [], events.of("plan_invalidated"))
            team = [self.agent(a) for a in ("R1", "K1", "K2")]
            self.finish(team)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            self.assertEqual(s["current_plan"]["id"], new)
            events.close()
        finally:
            srv.stop()

    def test_carried_action_fails(self):
        srv = self.server()
        try:
            events = Events(srv)
            first, new = self.replace_while_take_runs(srv, events)
            # The new plan assumed the Take: its failure invalidates it and a new version is
            # planned from the world as it is (C1 still on P11).
            self.status(first, 0, "failed", "--reason", "gripper slipped")
            inv = events.wait("plan_invalidated", lambda d: d["plan"] == new)
            self.assertEqual(inv["reason"], "an action failed")
            s = srv.wait_session(lambda s: s["current_plan"]["id"] not in (first, new)
                                 and not s["current_plan"]["invalid"])
            third = s["current_plan"]["id"]
            self.assertEqual(srv.plan(third)["replaces"], new)
            actions = [a["name"] + json.dumps(a["args"], separators=(",", ":")) for a in srv.plan(third)["result"]["actions"]]
            self.assertEqual(actions[0], 'Take["K1","C1","P11"]', actions)
            self.assertEqual(s["world"]["P11"]["top"], "C1")
            team = [self.agent(a) for a in ("R1", "K1", "K2")]
            self.finish(team)
            s = srv.session()
            self.assertTrue(goal_reached(s), s["world"])
            self.assertEqual(s["current_plan"]["id"], third)
            events.close()
        finally:
            srv.stop()

    def test_restart_running_not_redispatched(self):
        srv = self.server()
        try:
            events = Events(srv)
            plan = self.execute(srv)
            events.wait("dispatch", lambda d: d["agent"] == "K1" and d["plan"] == plan and d["ready"])
            self.status(plan, 0, "started")
            events.wait("dispatch", lambda d: d["agent"] == "K1" and d["running"] == [0])
            events.close()
            srv.stop(signal.SIGKILL)
            srv = self.server()
            # A late watcher gets K1's dispatch after the restart: Take is running, not ready.
            r = self.run_tool("--timeout-ms", "5000", "watch", "--session", "s2", "--agent", "K1",
                              "--topics", "dispatch", "--count", "1")
            self.assertEqual(r.returncode, 0, r.stderr)
            d = json.loads(r.stdout.splitlines()[0])
            self.assertEqual((d["plan"], d["ready"], d["running"]), (plan, [], [0]), d)
            events = Events(srv)
            self.status(plan, 0, "succeeded")
            s = srv.wait_session(lambda s: s["current_plan"]["actions_done"] == 1)
            self.assertEqual(s["world"]["K1"]["holding"], "C1")
            self.assertEqual(s["seq"], 2)
            d = events.wait("dispatch", lambda d: d["agent"] == "K1" and d["ready"])
            self.assertEqual([a["name"] for a in d["ready"]], ["Load"])
            # No dispatch after the restart offered Take again.
            self.assertFalse([d for d in events.of("dispatch") if 0 in [a["id"] for a in d["ready"]]])
            team = [self.agent(a) for a in ("R1", "K1", "K2")]
            self.finish(team)
            self.assertTrue(goal_reached(srv.session()))
            events.close()
        finally:
            srv.stop()

    def test_break_and_repair_together(self):
        """An update that breaks the plan and one that repairs it, published together (one
        group, or not): the plan is replanned either way, as when they come one by one."""
        srv = self.server()
        try:
            events = Events(srv)
            first = self.execute(srv)
            srv.wait_session(lambda s: s["current_plan"] is not None)
            lines = [{"topic": "update", "session": "s2", "source": "tracker", "source_seq": 1,
                      "changes": [{"entity": "R1", "attribute": "at", "value": "L2"},
                                  {"entity": "L1", "attribute": "occupied", "value": False},
                                  {"entity": "L2", "attribute": "occupied", "value": True}]},
                     {"topic": "update", "session": "s2", "source": "tracker", "source_seq": 2,
                      "changes": [{"entity": "R1", "attribute": "at", "value": "L1"},
                                  {"entity": "L1", "attribute": "occupied", "value": True},
                                  {"entity": "L2", "attribute": "occupied", "value": False}]}]
            r = subprocess.run(self.tool("publish"), input="\n".join(json.dumps(l) for l in lines),
                               capture_output=True, text=True, timeout=20)
            self.assertEqual(r.returncode, 0, r.stderr)
            inv = events.wait("plan_invalidated", lambda d: d["plan"] == first)
            self.assertIn("no longer applicable", inv["reason"])
            s = srv.wait_session(lambda s: s["current_plan"]["id"] != first and not s["current_plan"]["invalid"])
            self.assertEqual(s["seq"], 2)
            self.assertEqual(s["world"]["R1"]["at"], "L1")
            # The new version was planned from the broken world (R1 at L2) or, if it arrived
            # after the repair, invalidated in turn: the current one fits the repaired world.
            self.assertGreaterEqual(len(events.of("plan_invalidated")), 1)
            events.close()
        finally:
            srv.stop()

    def test_update_answered_by_hatpd(self):
        """Issue 16, defect 3: another WorldUpdate subscriber (a watcher) must not stand in for
        hatpd. The tool waits for hatpd's own answer (UpdateAck) to each sample."""
        watcher = subprocess.Popen(self.tool("--timeout-ms", "60000", "watch", "--topics", "update"),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.procs.append(watcher)
        lines = [{"topic": "update", "session": "s2", "source": "tracker", "source_seq": n,
                  "changes": [{"entity": "R1", "attribute": "at", "value": "L%d" % (1 + n % 2)}]}
                 for n in range(1, 21)]
        stdin = "\n".join(json.dumps(l) for l in lines)
        # No hatpd: the watcher matches and acknowledges at the DDS level, nobody answers.
        r = subprocess.run(self.tool("--timeout-ms", "1500", "--wait-readers", "1", "publish"),
                           input=stdin, capture_output=True, text=True, timeout=20)
        self.assertEqual(r.returncode, 3, r.stderr)
        self.assertIn("no answer from hatpd", r.stderr)
        self.assertIn("20 of 20 samples", r.stderr)
        self.assertIn("WorldUpdate(session s2, source tracker, source_seq 7)", r.stderr)
        srv = self.server()
        try:
            # With hatpd (and the watcher still there): every sample answered, all journaled.
            r = subprocess.run(self.tool("--timeout-ms", "10000", "--wait-readers", "2", "publish"),
                               input=stdin, capture_output=True, text=True, timeout=20)
            self.assertEqual(r.returncode, 0, r.stderr)
            acks = [json.loads(l) for l in r.stdout.splitlines()]
            self.assertEqual(sorted(a["source_seq"] for a in acks), list(range(1, 21)))
            self.assertEqual({a["outcome"] for a in acks}, {"applied"})
            self.assertEqual(sorted(a["seq"] for a in acks), list(range(1, 21)))
            self.assertEqual(srv.session()["seq"], 20)
            # The same number again: answered as a duplicate, exit 0, nothing journaled.
            r = self.run_tool("update", "--session", "s2", "--source", "tracker", "--source-seq", "20",
                              "--set", "R1.at=L2")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(json.loads(r.stdout)["outcome"], "duplicate")
            self.assertIn("already applied or superseded", r.stderr)
            # Refused by hatpd: exit 4 with the sample and the reason.
            r = self.run_tool("update", "--session", "s2", "--source", "tracker", "--source-seq", "21",
                              "--set", "NOPE.at=L2")
            self.assertEqual(r.returncode, 4, r.stderr)
            self.assertIn("hatpd rejected WorldUpdate(session s2, source tracker, source_seq 21)", r.stderr)
            self.assertIn("unknown entity 'NOPE'", r.stderr)
            self.assertEqual(srv.session()["seq"], 20)
            # --no-ack keeps the old behaviour: any reader's DDS acknowledgement suffices.
            r = self.run_tool("--no-ack", "update", "--session", "s2", "--source", "tracker",
                              "--source-seq", "22", "--set", "R1.at=L1")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(r.stdout, "")
        finally:
            srv.stop()

    def test_sockets_loopback_only(self):
        """Issue 16, defect 8: with the default (loopback) configuration, no UDP socket of hatpd
        takes packets from another interface: each is bound to 127.0.0.1 or to the device lo."""
        srv = self.server()
        try:
            pid = srv.hatpd.proc.pid
            sockets = udp_sockets(pid)
            low = 7400 + 250 * self.domain
            domain_ports = [port for addr, port in sockets.values() if low <= port < low + 250]
            # Discovery and data, unicast (and Cyclone's transmit socket).
            self.assertGreaterEqual(len(domain_ports), 2, sockets)
            listed = ss_udp(pid)
            self.assertEqual(sorted(listed), sorted(sockets), (listed, sockets))
            for inode, local in listed.items():
                addr, port = sockets[inode]
                on_loopback = addr in ("127.0.0.1", "::1") or "%lo:" in local
                self.assertTrue(on_loopback, "UDP socket %s (%s:%d) of hatpd accepts other "
                                "interfaces: %s" % (inode, addr, port, local))
            # Pinned, they still work: hatpd answers an update over loopback.
            r = self.run_tool("update", "--session", "s2", "--source", "t", "--source-seq", "1",
                              "--set", "R1.at=L2")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(json.loads(r.stdout)["outcome"], "applied")
        finally:
            srv.stop()

    def test_security_authenticates(self):
        """Issue 16, defect 8: --dds-security (Cyclone's plugins): only participants with an
        identity of the lab's CA and permissions it signed talk to hatpd; the permissions
        decide what each may publish."""
        global TEST_CA
        pki = os.path.join(self.dir, "pki")
        os.makedirs(pki)
        TEST_CA = make_ca(pki, "lab")
        rogue_ca = make_ca(pki, "rogue")
        server_dir = make_identity(pki, "hatpd", TEST_CA, self.domain)
        robot_dir = make_identity(pki, "robot", TEST_CA, self.domain)
        monitor_dir = make_identity(pki, "monitor", TEST_CA, self.domain, publish=("hatp_PlanVersion",))
        intruder_dir = make_identity(pki, "intruder", rogue_ca, self.domain)
        srv = Server(self.dir, self.domain, self.partition)
        srv.hatpd.extra = list(srv.hatpd.extra) + ["--dds-security", server_dir]
        srv.start()
        try:
            # The log line may follow the port file: waited for, not read at once.
            deadline = time.time() + 10
            while "security " + server_dir not in srv.logtext() and time.time() < deadline:
                time.sleep(0.05)
            self.assertIn("security " + server_dir, srv.logtext())
            # An authenticated robot allowed to publish: answered by hatpd (the handshake can
            # take seconds on a loaded machine: a long timeout, the answer ends the wait).
            r = self.run_tool("--timeout-ms", "20000", "--security", robot_dir, "update",
                              "--session", "s2", "--source", "t", "--source-seq", "1",
                              "--set", "R1.at=L2", timeout=30)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(json.loads(r.stdout)["outcome"], "applied")
            # Without security, or with an identity of another CA: never matched.
            r = self.run_tool("--timeout-ms", "2500", "update", "--session", "s2", "--source", "t",
                              "--source-seq", "2", "--set", "R1.at=L1")
            self.assertEqual(r.returncode, 3, r.stderr)
            r = self.run_tool("--timeout-ms", "2500", "--security", intruder_dir, "update", "--session",
                              "s2", "--source", "t", "--source-seq", "3", "--set", "R1.at=L1")
            self.assertEqual(r.returncode, 3, r.stderr)
            # Authenticated but not permitted to publish WorldUpdate: its writer is refused.
            r = self.run_tool("--timeout-ms", "2500", "--security", monitor_dir, "update", "--session",
                              "s2", "--source", "t", "--source-seq", "4", "--set", "R1.at=L1")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("Not Allowed By Security", r.stderr)
            s = srv.session()
            self.assertEqual(s["seq"], 1)
            self.assertEqual(s["world"]["R1"]["at"], "L2")
        finally:
            srv.stop()


if __name__ == "__main__":
    HATPD = os.path.abspath(sys.argv[1])
    HATP_DDS = os.path.abspath(sys.argv[2])
    unittest.main(argv=[sys.argv[0]] + sys.argv[3:], verbosity=2)
