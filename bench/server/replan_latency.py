#!/usr/bin/env python3
"""Time from an invalidating update to the `replanned` event (standard library only).

Usage: replan_latency.py --port PORT --session ID [--fresh --state FILE] [--trials 200]
                         [--warmup 5] [--token TOKEN] [--execute]

The session must be a DWR session (examples/dwr) whose robot R1 stands at L1. With --fresh, a
new session of the same domain is created from FILE (examples/dwr/problem.hatp) and used
instead, so that no other client listens to its events.

It plans `Transport(C1,P21); Transport(C2,P22)`, then alternates two updates, each of which
breaks the current plan: A moves R1 to L2 (the plan's Load(K1,R1,C1) needs R1 at L1), B moves
it back (the replanned plan starts with Move(R1,L2,L1,..), which needs R1 at L2). Each trial
sends one update on a keep-alive connection and waits, on an event stream opened before,
for the `replanned` event that replaces the current plan. Prints one JSON line: percentiles in
milliseconds of update -> replanned, update -> plan_invalidated and of the update's own HTTP
round trip. If the `replanned` event does not come (hatpd can lose it: see README.md), the
arrival of the replacement plan's `plan_found` event, which the server publishes just before,
counts instead, and `replanned_missing` says how often that happened. With --execute the plan
is requested in execute mode and each trial also waits for the first `dispatch` event of the
new version (its `execution` event or a `dispatch`, whichever comes first: update -> dispatch,
what the agents wait for), reported as `dispatch_*`."""
import argparse
import http.client
import json
import queue
import socket
import sys
import threading
import time

GOAL = "Transport(C1,P21); Transport(C2,P22)"


def robot_at(loc, other):
    return {"changes": [
        {"entity": "R1", "attribute": "at", "value": loc},
        {"entity": loc, "attribute": "occupied", "value": True},
        {"entity": other, "attribute": "occupied", "value": False},
    ]}


UPDATES = [robot_at("L2", "L1"), robot_at("L1", "L2")]


class Events:
    """Reads a session's event stream on a thread: (arrival time, type, data) into a queue."""

    def __init__(self, host, port, session, token):
        self.q = queue.Queue()
        self.sock = socket.create_connection((host, port), timeout=30)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        head = "GET /v1/sessions/%s/events HTTP/1.1\r\nHost: %s\r\n" % (session, host)
        if token:
            head += "Authorization: Bearer %s\r\n" % token
        self.sock.sendall((head + "\r\n").encode())
        self.connected = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        if not self.connected.wait(10):
            raise RuntimeError("event stream did not open")

    def _run(self):
        buf = b""
        head_done = False
        while True:
            try:
                chunk = self.sock.recv(65536)
            except OSError:
                return
            now = time.perf_counter()
            if not chunk:
                self.q.put((now, "__eof__", None))
                return
            buf += chunk
            if not head_done:
                if b"\r\n\r\n" not in buf:
                    continue
                status, buf = buf.split(b"\r\n\r\n", 1)
                if not status.startswith(b"HTTP/1.1 200"):
                    raise SystemExit("event stream refused: %r" % status[:200])
                head_done = True
                self.connected.set()
            while b"\n\n" in buf:
                block, buf = buf.split(b"\n\n", 1)
                etype, data = None, None
                for line in block.decode().split("\n"):
                    if line.startswith("event: "):
                        etype = line[7:]
                    elif line.startswith("data: "):
                        data = json.loads(line[6:])
                if etype:
                    self.q.put((now, etype, data))

    def close(self):
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


def pct(values, p):
    s = sorted(values)
    if not s:
        return None
    k = min(len(s) - 1, max(0, int(round(p / 100.0 * len(s) + 0.5)) - 1))
    return s[k]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--session", required=True)
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--state")
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--token")
    ap.add_argument("--execute", action="store_true")
    args = ap.parse_args()

    conn = http.client.HTTPConnection(args.host, args.port, timeout=30)
    headers = {"Content-Type": "application/json"}
    if args.token:
        headers["Authorization"] = "Bearer " + args.token

    def call(method, path, body=None):
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers=headers)
        r = conn.getresponse()
        text = r.read()
        return r.status, json.loads(text) if text else None

    session = args.session
    if args.fresh:
        st, sess = call("GET", "/v1/sessions/" + session)
        if st != 200:
            sys.exit("replan_latency: no session %s: %s" % (session, sess))
        with open(args.state) as f:
            state = f.read()
        st, body = call("POST", "/v1/sessions",
                        {"domain": sess["domain"], "name": "replan-bench", "state": state})
        if st != 201:
            sys.exit("replan_latency: cannot create a session: %s" % body)
        session = body["id"]

    events = Events(args.host, args.port, session, args.token)
    route = "execute" if args.execute else "plans"
    st, job = call("POST", "/v1/sessions/%s/%s" % (session, route), {"goal": GOAL})
    if st != 202:
        sys.exit("replan_latency: plan refused: %s %s" % (st, job))
    st, plan = call("GET", "/v1/plans/%s?wait_ms=10000" % job["id"])
    if plan.get("status") != "succeeded":
        sys.exit("replan_latency: the first plan did not succeed: %s" % plan)
    current = job["id"]

    total, invalidated, round_trip, dispatched = [], [], [], []
    missing = 0
    for i in range(args.warmup + args.trials):
        while not events.q.empty():
            events.q.get_nowait()
        body = UPDATES[i % 2]
        t0 = time.perf_counter()
        st, res = call("POST", "/v1/sessions/%s/updates" % session, body)
        t_resp = time.perf_counter()
        if st != 200 or not res.get("applied"):
            sys.exit("replan_latency: update refused: %s %s" % (st, res))
        t_inv = t_found = t_rep = None
        new_plan = None
        executed = {}  # plan -> when the executor first spoke of it (may precede `replanned`)
        while t_rep is None:
            try:
                t, etype, data = events.q.get(timeout=10 if t_found is None else 0.05)
            except queue.Empty:
                if t_found is None:
                    sys.exit("replan_latency: trial %d: no new plan within 10 s" % i)
                break  # the plan is there but no `replanned` event came: counted as missing
            if etype in ("dispatch", "execution"):
                executed.setdefault(data.get("plan"), t)
            if etype == "plan_invalidated" and data.get("plan") == current:
                t_inv = t
            elif etype == "plan_found" and t_inv is not None and data.get("plan") != current:
                t_found, new_plan = t, data["plan"]
            elif etype == "replanned" and data.get("replaces") == current:
                t_rep, new_plan = t, data["plan"]
                t_found = t_found or t
            elif etype in ("replan_failed", "plan_failed", "plan_cancelled", "__eof__", "closed"):
                sys.exit("replan_latency: trial %d: %s %s" % (i, etype, data))
        t_disp = executed.get(new_plan)
        while args.execute and t_disp is None:
            try:
                t, etype, data = events.q.get(timeout=10)
            except queue.Empty:
                sys.exit("replan_latency: trial %d: no dispatch of %s within 10 s" % (i, new_plan))
            # The executor's first word on the new version: its `execution` event (a `dispatch`
            # to an agent follows only when that agent's work changed).
            if etype in ("dispatch", "execution") and data.get("plan") == new_plan:
                t_disp = t
        current = new_plan
        if i >= args.warmup:
            if t_disp is not None:
                dispatched.append((t_disp - t0) * 1e3)
            # The replanned event follows plan_found at once (same server call); when it is
            # missing, the time of the replacement's plan_found stands in for it.
            total.append(((t_rep or t_found) - t0) * 1e3)
            round_trip.append((t_resp - t0) * 1e3)
            invalidated.append((t_inv - t0) * 1e3)
            if t_rep is None:
                missing += 1
    events.close()
    out = {"session": session, "trials": len(total), "warmup": args.warmup, "replanned_missing": missing}
    for name, vals in (("replanned", total), ("invalidated", invalidated),
                       ("update_rtt", round_trip), ("dispatch", dispatched)):
        if not vals:
            continue
        out[name + "_p50_ms"] = pct(vals, 50)
        out[name + "_p99_ms"] = pct(vals, 99)
        out[name + "_max_ms"] = max(vals) if vals else None
    print("HATP_BENCH " + json.dumps(out))


if __name__ == "__main__":
    main()
