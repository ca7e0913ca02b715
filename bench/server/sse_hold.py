#!/usr/bin/env python3
"""Holds N server-sent event streams of one hatpd session open (standard library only).

Usage: sse_hold.py --port PORT --session ID [--count 100] [--ready FILE] [--token TOKEN]

Opens the connections, writes FILE (if given) once every stream has answered 200, then reads
and discards everything on one thread until SIGTERM/SIGINT, when it prints one JSON line on
stdout: streams opened, still open, events and heartbeats received. Exits 1 if a stream could
not be opened."""
import argparse
import json
import os
import selectors
import signal
import socket
import sys
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--session", required=True)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--ready")
    ap.add_argument("--token")
    args = ap.parse_args()

    stopping = False

    def stop(*_):
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)

    head = "GET /v1/sessions/%s/events HTTP/1.1\r\nHost: %s\r\nAccept: text/event-stream\r\n" % (
        args.session, args.host)
    if args.token:
        head += "Authorization: Bearer %s\r\n" % args.token
    head = (head + "\r\n").encode()

    sel = selectors.DefaultSelector()
    state = {}  # socket -> {"buf", "ok"}
    for _ in range(args.count):
        s = socket.create_connection((args.host, args.port), timeout=10)
        s.sendall(head)
        s.setblocking(False)
        state[s] = {"buf": b"", "ok": False}
        sel.register(s, selectors.EVENT_READ)

    events = heartbeats = 0
    opened = 0
    deadline = time.time() + 10
    ready_written = False
    while not stopping:
        if not ready_written and time.time() > deadline:
            print("sse_hold: only %d of %d streams opened" % (opened, args.count), file=sys.stderr)
            sys.exit(1)
        for key, _ in sel.select(timeout=0.2):
            s = key.fileobj
            st = state[s]
            try:
                chunk = s.recv(65536)
            except BlockingIOError:
                continue
            except OSError:
                chunk = b""
            if not chunk:
                sel.unregister(s)
                s.close()
                del state[s]
                continue
            if not st["ok"]:
                st["buf"] += chunk
                if b"\r\n\r\n" not in st["buf"]:
                    continue
                status, rest = st["buf"].split(b"\r\n\r\n", 1)
                if not status.startswith(b"HTTP/1.1 200"):
                    print("sse_hold: stream refused: %r" % status[:200], file=sys.stderr)
                    sys.exit(1)
                st["ok"] = True
                opened += 1
                chunk = rest
            # Counting is approximate across chunk boundaries, which is enough here.
            events += chunk.count(b"\nevent: ") + chunk.startswith(b"event: ")
            heartbeats += chunk.count(b": heartbeat")
        if not ready_written and opened == args.count:
            ready_written = True
            if args.ready:
                with open(args.ready + ".tmp", "w") as f:
                    f.write("%d\n" % opened)
                os.replace(args.ready + ".tmp", args.ready)
    print(json.dumps({"streams_opened": opened, "streams_open_at_end": len(state),
                      "events_received": events, "heartbeats_received": heartbeats}))


if __name__ == "__main__":
    main()
