#!/usr/bin/env python3
"""Latency of GET /v1/health while hostile clients load hatpd (standard library only).

Usage: abuse_latency.py --port PORT --pid PID [--duration 5] [--phases slowloris,...]
                        [--slowloris 2000] [--trickle 1] [--connections 1000]
                        [--interval 0.5]

For each phase, a load runs in processes of its own while a probe sends GET /v1/health
every 5 ms on one keep-alive connection (reconnecting if the server closes it) and times each
answer (perf_counter). Phases:
  slowloris    N connections trickling a never-ending header, a byte per connection every
               --trickle seconds; each one the server closes (its header timeout) is opened
               again
  connections  N keep-alive connections, each sending GET /v1/health every --interval
               seconds (2000 requests/s by default)
  pipelining   8 connections each sending 16 pipelined requests every 50 ms (2560/s)
  bodies       2 clients each sending a 100 MB body (Content-Length), reading the 413, then
               pausing 0.5 s
The loads are paced, not floods: the question is whether ordinary clients still get fast
answers while these are connected, not the server's throughput (the wrk rows).
  all          all of the above at once
Prints one JSON line per phase (prefix HATP_BENCH): the probe's p50/p99/max in ms, its
samples and errors, the load's completed requests, and hatpd's peak VmRSS (from /proc)."""
import argparse
import json
import multiprocessing
import resource
import selectors
import socket
import sys
import threading
import time

HEALTH = b"GET /v1/health HTTP/1.1\r\nHost: bench\r\n\r\n"


def rss_kb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def percentile(values, q):
    values = sorted(values)
    if not values:
        return float("nan")
    return values[min(len(values) - 1, int(q * len(values)))]


def connect(port):
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def count_answers(buffer):
    """Complete responses at the start of `buffer` (Content-Length bodies): (count, rest)."""
    n = 0
    while True:
        end = buffer.find(b"\r\n\r\n")
        if end < 0:
            return n, buffer
        head = buffer[:end].lower()
        at = head.find(b"content-length:")
        length = int(head[at + 15:].split(b"\r\n")[0]) if at >= 0 else 0
        if len(buffer) < end + 4 + length:
            return n, buffer
        buffer = buffer[end + 4 + length:]
        n += 1


class Load:
    """Shared by the load's processes (not threads: the probe must not wait for their GIL)."""

    def __init__(self, port, stop):
        self.port = port
        self.stop = stop
        self.counter = multiprocessing.Value("q", 0)

    @property
    def requests(self):
        return self.counter.value

    def add(self, n):
        with self.counter.get_lock():
            self.counter.value += n


def slowloris(load, count, trickle):
    line = b"GET /v1/health HTTP/1.1\r\nHost: bench\r\nX-Slow: "
    socks = {}

    def opened():
        s = connect(load.port)
        s.setblocking(False)
        return s

    for _ in range(count):
        socks[opened()] = 0
    while not load.stop.is_set():
        for s, sent in list(socks.items()):
            try:
                s.send(line[sent:sent + 1] if sent < len(line) else b"a")
                socks[s] = sent + 1
            except OSError:  # closed by the server (header timeout): open another
                s.close()
                del socks[s]
                try:
                    socks[opened()] = 0
                except OSError:
                    pass
        load.stop.wait(trickle)
    for s in socks:
        s.close()


def busy_connections(load, count, batch, interval):
    """`count` keep-alive connections, each sending `batch` pipelined GET /v1/health every
    `interval` seconds (once it has the previous batch's answers)."""
    sel = selectors.DefaultSelector()
    state = {}  # socket -> [unparsed bytes, answers still due, next send time]
    now = time.time()
    for i in range(count):
        s = connect(load.port)
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        state[s] = [b"", 0, now + interval * i / count]  # spread over one interval
    while not load.stop.is_set():
        now = time.time()
        for s, st in state.items():
            if st[1] == 0 and st[2] <= now:
                s.setblocking(True)
                s.sendall(HEALTH * batch)
                s.setblocking(False)
                st[1] = batch
                st[2] = max(st[2] + interval, now)
        for key, _ in sel.select(timeout=0.005):
            s = key.fileobj
            try:
                data = s.recv(262144)
            except OSError:
                data = b""
            if not data:
                raise SystemExit("abuse_latency: the server closed a busy connection")
            st = state[s]
            n, st[0] = count_answers(st[0] + data)
            st[1] -= n
            load.add(n)
    for s in state:
        s.close()
    sel.close()


def big_bodies(load, interval):
    size = 100 << 20
    block = b"[" * (1 << 20)
    head = (b"POST /v1/plan HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\n"
            b"Content-Length: %d\r\n\r\n" % size)
    while not load.stop.is_set():
        s = connect(load.port)
        try:
            s.sendall(head)
            for _ in range(size >> 20):
                s.sendall(block)
        except OSError:
            pass  # closed after the 413
        try:
            if s.recv(4096).startswith(b"HTTP/1.1 413"):
                load.add(1)
        except OSError:
            pass
        s.close()
        load.stop.wait(interval)


def probe(port, stop, latencies, errors):
    s = None
    buffer = b""
    while not stop.is_set():
        try:
            if s is None:
                s = connect(port)
            t = time.perf_counter()
            s.sendall(HEALTH)
            n = 0
            while n == 0:
                data = s.recv(65536)
                if not data:
                    raise ConnectionError("closed")
                n, buffer = count_answers(buffer + data)
            latencies.append((time.perf_counter() - t) * 1000.0)
        except OSError:
            errors[0] += 1
            if s:
                s.close()
            s, buffer = None, b""
        stop.wait(0.005)
    if s:
        s.close()


def run_phase(args, name):
    stop = multiprocessing.Event()
    load = Load(args.port, stop)
    workers, what, conns = [], [], 0
    if name in ("slowloris", "all"):
        workers.append(multiprocessing.Process(
            target=slowloris, args=(load, args.slowloris, args.trickle)))
        what.append("%d slowloris (a byte each per %g s)" % (args.slowloris, args.trickle))
        conns += args.slowloris
    if name in ("connections", "all"):
        workers.append(multiprocessing.Process(
            target=busy_connections, args=(load, args.connections, 1, args.interval)))
        what.append("%d connections (a request each per %g s)" % (args.connections,
                                                                  args.interval))
        conns += args.connections
    if name in ("pipelining", "all"):
        workers.append(multiprocessing.Process(
            target=busy_connections, args=(load, 8, 16, 0.05)))
        what.append("8 connections pipelining 16 requests per 50 ms")
        conns += 8
    if name in ("bodies", "all"):
        workers += [multiprocessing.Process(target=big_bodies, args=(load, 0.5))
                    for _ in range(2)]
        what.append("2 clients sending 100 MB bodies")
        conns += 2
    for w in workers:
        w.start()
    time.sleep(1.0)  # let the load build up before measuring
    latencies, errors = [], [0]
    probe_stop = threading.Event()
    p = threading.Thread(target=probe, args=(args.port, probe_stop, latencies, errors))
    p.start()
    peak = 0
    start = load.requests
    end_at = time.time() + args.duration
    while time.time() < end_at:
        peak = max(peak, rss_kb(args.pid))
        time.sleep(0.05)
    done = load.requests - start
    probe_stop.set()
    p.join()
    stop.set()
    for w in workers:
        w.join()
    return {"phase": name, "samples": len(latencies), "errors": errors[0],
            "p50_ms": percentile(latencies, 0.5), "p99_ms": percentile(latencies, 0.99),
            "max_ms": max(latencies) if latencies else float("nan"),
            "load_requests": done, "duration_s": args.duration, "peak_rss_kb": peak,
            "load": ", ".join(what), "load_connections": conns}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--pid", type=int, required=True)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--phases", default="slowloris,connections,pipelining,bodies,all")
    ap.add_argument("--slowloris", type=int, default=2000)
    ap.add_argument("--trickle", type=float, default=1.0,
                    help="seconds between the bytes of each slowloris connection")
    ap.add_argument("--connections", type=int, default=1000)
    ap.add_argument("--interval", type=float, default=0.5,
                    help="seconds between the requests of each busy connection")
    args = ap.parse_args()
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    for name in args.phases.split(","):
        row = run_phase(args, name)
        print("HATP_BENCH " + json.dumps(row), flush=True)
        print("  abuse phase %s: done" % name, file=sys.stderr)


if __name__ == "__main__":
    main()
