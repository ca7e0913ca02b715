#!/usr/bin/env python3
"""hatpd's HTTP front end under abuse (issue 16), against a real hatpd over loopback:
descriptor exhaustion (defect 4), Last-Event-ID values that are not event ids (defect 7), and
slowloris, 1,000 concurrent connections, pipelining and 100 MB bodies, with GET /v1/health
answered throughout and the server's memory (VmRSS) bounded. Latency under this load is
measured by bench/server (abuse rows), not here. Usage: abuse_test.py PATH_TO_HATPD [unittest
args]."""
import http.client
import json
import os
import resource
import selectors
import socket
import sys
import threading
import time
import unittest

from hatpd_process import Hatpd

HATPD = None
CLK_TCK = os.sysconf("SC_CLK_TCK")
# The peak VmRSS a test may add to what hatpd used before it. Measured: at most +17 MB (the
# 100 MB bodies; slowloris +11 to +15 MB); a 100 MB body held in memory goes far above.
RSS_MARGIN_KB = 64 * 1024


def raise_own_descriptor_limit():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < hard:
        resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    return hard


def descriptor_limit(n):
    """A preexec_fn: the child runs with `ulimit -n n` (or the hard limit, if lower)."""
    n = min(n, resource.getrlimit(resource.RLIMIT_NOFILE)[1])
    return lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (n, n))


def cpu_seconds(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def rss_kb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS for pid %d" % pid)


def request(port, method, path, body=None, headers=None, timeout=10):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        resp = conn.getresponse()
        text = resp.read()
        return resp.status, json.loads(text) if text else None, dict(resp.getheaders())
    finally:
        conn.close()


def read_responses(sock, count, timeout=10):
    """Reads `count` HTTP/1.1 responses (Content-Length bodies) from one socket, in order:
    [(status, headers, body bytes)], and whether the server then closed the connection."""
    sock.settimeout(timeout)
    data = b""
    out = []
    while len(out) < count:
        head_end = data.find(b"\r\n\r\n")
        if head_end >= 0:
            lines = data[:head_end].decode("latin-1").split("\r\n")
            headers = {}
            for line in lines[1:]:
                k, _, v = line.partition(":")
                headers[k.strip().lower()] = v.strip()
            length = int(headers.get("content-length", "0"))
            if len(data) >= head_end + 4 + length:
                out.append((int(lines[0].split()[1]), headers,
                            data[head_end + 4:head_end + 4 + length]))
                data = data[head_end + 4 + length:]
                continue
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    return out


def closed_by_peer(sock):
    """True when the server has closed a non-blocking socket (EOF or reset), False while it is
    open; discards whatever was sent."""
    try:
        while True:
            chunk = sock.recv(4096)
            if not chunk:
                return True
    except (BlockingIOError, InterruptedError):
        return False
    except OSError:
        return True


def open_connections(port, count):
    socks = []
    for _ in range(count):
        s = socket.create_connection(("127.0.0.1", port), timeout=10)
        s.setblocking(False)
        socks.append(s)
    return socks


class HealthProbe:
    """On a thread, while the `with` block runs: GET /v1/health on a fresh connection every
    20 ms (timeout 10 s each) and hatpd's VmRSS every 20 ms. Afterwards: ok, failures (their
    exceptions or statuses), peak_rss_kb."""

    def __init__(self, server):
        self.server = server
        self.ok = 0
        self.failures = []
        self.peak_rss_kb = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.peak_rss_kb = max(self.peak_rss_kb, rss_kb(self.server.proc.pid))
            try:
                status, body, _ = request(self.server.port, "GET", "/v1/health")
                if status == 200 and body.get("status") == "ok":
                    self.ok += 1
                else:
                    self.failures.append((status, body))
            except OSError as e:
                self.failures.append(repr(e))
            self._stop.wait(0.02)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak_rss_kb = max(self.peak_rss_kb, rss_kb(self.server.proc.pid))
        return False


class DescriptorExhaustion(unittest.TestCase):
    """Defect 4: with its descriptors used up, hatpd spun in its accept loop (65% of a core in
    the report, 0.5 s of CPU per second here) and new connections timed out."""

    LIMIT = 128  # ulimit -n of the server: it takes 64 connections by default

    def start(self, *flags):
        raise_own_descriptor_limit()
        server = Hatpd(HATPD, "--no-defaults", *flags, preexec_fn=descriptor_limit(self.LIMIT))
        self.addCleanup(server.cleanup)
        return server.start()

    def assertIdle(self, server, what):
        """hatpd uses (almost) no CPU over a second while nothing is asked of it."""
        before = cpu_seconds(server.proc.pid)
        time.sleep(1.0)
        used = cpu_seconds(server.proc.pid) - before
        self.assertLess(used, 0.15, "hatpd used %.2f s of CPU in 1 s %s" % (used, what))

    def test_connections_beyond_the_limit_get_503_and_close(self):
        server = self.start()
        held = open_connections(server.port, 90)
        time.sleep(0.5)
        self.assertIdle(server, "holding 90 idle connections")
        # The connections the server could not take were answered 503 and closed; the others
        # wait for a request.
        answers = {}
        with selectors.DefaultSelector() as sel:
            for s in held:
                sel.register(s, selectors.EVENT_READ)
            deadline = time.time() + 2
            while time.time() < deadline:
                for key, _ in sel.select(timeout=0.2):
                    try:
                        chunk = key.fileobj.recv(65536)
                    except OSError:
                        chunk = b""
                    answers[key.fileobj] = answers.get(key.fileobj, b"") + chunk
                    if not chunk:
                        sel.unregister(key.fileobj)
        waiting = [s for s in held if s not in answers]
        refused = [answers[s] for s in held if s in answers]
        self.assertEqual(len(waiting), 64, "connections taken (the default limit is half "
                         "of ulimit -n %d)" % self.LIMIT)
        self.assertEqual(len(refused), 26)  # each answered (32 refusals at a time)
        for raw in refused:
            head, _, body = raw.partition(b"\r\n\r\n")
            self.assertTrue(head.startswith(b"HTTP/1.1 503 "), raw)
            self.assertIn(b"\r\nRetry-After: 1", head)
            self.assertEqual(json.loads(body)["error"]["code"], "too_many_connections", body)
        # So is a new one, promptly, not left to time out.
        status, body, headers = request(server.port, "GET", "/v1/health", timeout=5)
        self.assertEqual(status, 503, body)
        self.assertEqual(body["error"]["code"], "too_many_connections")
        self.assertIn("max_connections", body["error"]["details"])
        for s in held:
            s.close()
        self.assertHealthyWithin(server, 5)

    def test_out_of_descriptors_the_accept_loop_backs_off(self):
        # A connection limit above what the descriptors allow: accept itself fails (EMFILE).
        server = self.start("--max-connections", "1000")
        held = open_connections(server.port, 150)
        time.sleep(0.5)
        self.assertIdle(server, "out of descriptors")
        # A client waiting in the listen backlog is served once descriptors free up.
        waiting = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        waiting.sendall(b"GET /v1/health HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
        for s in held:
            s.close()
        responses = read_responses(waiting, 1, timeout=5)
        waiting.close()
        self.assertEqual([r[0] for r in responses], [200], responses)
        self.assertIn("Too many open files", server.log_text())

    def assertHealthyWithin(self, server, seconds):
        deadline = time.time() + seconds
        while True:
            try:
                status, body, _ = request(server.port, "GET", "/v1/health", timeout=2)
                if status == 200:
                    return
            except OSError as e:
                status, body = None, repr(e)
            if time.time() > deadline:
                self.fail("health not answered %g s after descriptors freed up: %s %s"
                          % (seconds, status, body))
            time.sleep(0.05)


class LastEventIdHeader(unittest.TestCase):
    """Defect 7 (header part): `Last-Event-ID: 12abc` and `-1` were accepted (read as 12 and
    2^64 - 1), and so were ids past 2^63."""

    @classmethod
    def setUpClass(cls):
        cls.server = Hatpd(HATPD).start()
        status, body, _ = request(cls.server.port, "GET", "/v1/sessions")
        assert status == 200, body
        cls.events = "/v1/sessions/%s/events" % next(
            s["id"] for s in body["sessions"] if s["name"] == "dwr")

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def open_stream(self, path, last_event_id=None):
        """(status, first bytes or the error body) of an event-stream request."""
        s = socket.create_connection(("127.0.0.1", self.server.port), timeout=10)
        head = "GET %s HTTP/1.1\r\nHost: t\r\n" % path
        if last_event_id is not None:
            head += "Last-Event-ID: %s\r\n" % last_event_id
        s.sendall((head + "\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data or (data.startswith(b"HTTP/1.1 200")
                                          and b": connected" not in data):
            chunk = s.recv(4096)
            if not chunk:
                break
            data += chunk
        if not data.startswith(b"HTTP/1.1 200"):
            while True:  # an error answer, then the server closes
                chunk = s.recv(4096)
                if not chunk:
                    break
                data += chunk
        s.close()
        head, _, body = data.partition(b"\r\n\r\n")
        return int(head.split()[1]), body

    BAD = ["12abc", "-1", "+5", "1.5", "0x10", "1 2", "9223372036854775808",
           "18446744073709551615", "18446744073709551616", "99999999999999999999999"]
    GOOD = ["0", "7", "9223372036854775807"]

    def test_bad_header_values_are_400_naming_the_header(self):
        for value in self.BAD:
            with self.subTest(value=value):
                status, body = self.open_stream(self.events, value)
                self.assertEqual(status, 400, body)
                error = json.loads(body)["error"]
                self.assertEqual(error["code"], "invalid_header")
                self.assertEqual(error["details"]["path"], "Last-Event-ID")
                self.assertIn("Last-Event-ID", error["message"])

    def test_bad_query_values_are_400_naming_the_parameter(self):
        for value in self.BAD:
            with self.subTest(value=value):
                status, body = self.open_stream(
                    self.events + "?last_event_id=" + value.replace(" ", "%20").replace(
                        "+", "%2B"))
                self.assertEqual(status, 400, body)
                error = json.loads(body)["error"]
                self.assertEqual(error["code"], "invalid_query")
                self.assertEqual(error["details"]["path"], "?last_event_id")

    def test_event_ids_from_0_to_2_63_minus_1_open_the_stream(self):
        for value in self.GOOD:
            with self.subTest(value=value):
                self.assertEqual(self.open_stream(self.events, value)[0], 200)
                self.assertEqual(self.open_stream(self.events + "?last_event_id=" + value)[0],
                                 200)


class Abuse(unittest.TestCase):
    """Hostile clients against one hatpd (ulimit -n 8192, header timeout 2 s): it must keep
    answering GET /v1/health, free what they hold, and keep its memory bounded."""

    HEADER_TIMEOUT_S = 2

    @classmethod
    def setUpClass(cls):
        # Where the hard limit is low, fewer connections (the test's and the server's
        # descriptors both come under it, and the server keeps a reserve).
        cls.at_most = max(100, (raise_own_descriptor_limit() - 200) // 2)
        cls.server = Hatpd(HATPD, "--header-timeout-s", cls.HEADER_TIMEOUT_S,
                           preexec_fn=descriptor_limit(8192)).start()
        # Warm up (the first requests pay for lazy initialisation), then the baseline.
        for _ in range(20):
            assert request(cls.server.port, "GET", "/v1/health")[0] == 200

    @classmethod
    def tearDownClass(cls):
        cls.server.cleanup()

    def setUp(self):
        self.baseline_kb = rss_kb(self.server.proc.pid)

    def assertHealthyThroughout(self, probe):
        print("  %s: %d health answers, VmRSS %d -> peak %d KB" % (
            self._testMethodName, probe.ok, self.baseline_kb, probe.peak_rss_kb),
            file=sys.stderr)
        self.assertEqual(probe.failures, [], "GET /v1/health failed during the test")
        self.assertGreater(probe.ok, 0)
        self.assertLess(probe.peak_rss_kb - self.baseline_kb, RSS_MARGIN_KB,
                        "VmRSS grew from %d to %d KB" % (self.baseline_kb, probe.peak_rss_kb))
        self.assertTrue(self.server.running())

    def test_slowloris_half_open_connections_are_timed_out(self):
        count = min(2000, self.at_most)
        with HealthProbe(self.server) as probe:
            socks = open_connections(self.server.port, count)
            request_line = b"GET /v1/health HTTP/1.1\r\nHost: t\r\nX-Slow: " + b"a" * 1000
            start = time.time()
            open_socks = list(socks)
            sent = 0
            # One byte per connection every 0.2 s, until the server has closed all of them
            # (a timer that restarted on every byte would never fire).
            while open_socks and time.time() - start < self.HEADER_TIMEOUT_S + 6:
                still = []
                for s in open_socks:
                    if closed_by_peer(s):
                        continue
                    try:
                        s.send(request_line[sent:sent + 1])
                        still.append(s)
                    except OSError:
                        pass  # closed by the server
                open_socks = still
                sent += 1
                time.sleep(0.2)
            elapsed = time.time() - start
            for s in socks:
                s.close()
        print("  slowloris: %d connections, all closed by the server after %.1f s"
              % (count, elapsed), file=sys.stderr)
        self.assertEqual(len(open_socks), 0, "%d of %d slow connections still open after %.1f s"
                         % (len(open_socks), count, elapsed))
        self.assertHealthyThroughout(probe)

    def test_thousand_concurrent_connections(self):
        count = min(1000, self.at_most)
        with HealthProbe(self.server) as probe:
            socks = open_connections(self.server.port, count)
            for _ in range(3):  # three rounds of keep-alive requests, all in flight at once
                for s in socks:
                    s.setblocking(True)
                    s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: t\r\n\r\n")
                sel = selectors.DefaultSelector()
                buffers = {}
                for s in socks:
                    s.setblocking(False)
                    sel.register(s, selectors.EVENT_READ)
                    buffers[s] = b""
                done = 0
                deadline = time.time() + 30
                while done < count and time.time() < deadline:
                    for key, _ in sel.select(timeout=1):
                        data = key.fileobj.recv(65536)
                        self.assertTrue(data, "the server closed a connection")
                        buffers[key.fileobj] += data
                        head, sep, body = buffers[key.fileobj].partition(b"\r\n\r\n")
                        if sep and b'"status":"ok"' in body:
                            self.assertTrue(head.startswith(b"HTTP/1.1 200"), head)
                            sel.unregister(key.fileobj)
                            done += 1
                sel.close()
                self.assertEqual(done, count, "answers on %d of %d connections" % (done, count))
            for s in socks:
                s.close()
        self.assertHealthyThroughout(probe)

    def test_pipelined_requests_are_answered_in_order(self):
        sessions = request(self.server.port, "GET", "/v1/sessions")[1]["sessions"]
        session = sessions[0]["id"]
        with HealthProbe(self.server) as probe:
            s = socket.create_connection(("127.0.0.1", self.server.port), timeout=10)
            body = b'{"goal": 5}'
            s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: t\r\n\r\n"
                      b"GET /v1/sessions/" + session.encode() + b" HTTP/1.1\r\nHost: t\r\n\r\n"
                      b"GET /v1/no-such-route HTTP/1.1\r\nHost: t\r\n\r\n"
                      b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                      b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body +
                      b"GET /v1/version HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
            responses = read_responses(s, 6, timeout=10)
            s.close()
        self.assertEqual([r[0] for r in responses], [200, 200, 404, 400, 200])
        self.assertEqual(json.loads(responses[1][2])["id"], session)
        self.assertIn("version", json.loads(responses[4][2]))
        self.assertHealthyThroughout(probe)

    def send_huge_body(self, head, chunks):
        """Sends `head`, then the chunks on a thread, while reading the answer here: (status,
        error body, bytes the thread managed to send before the server closed)."""
        s = socket.create_connection(("127.0.0.1", self.server.port), timeout=30)
        s.sendall(head)
        sent = [0]

        def pump():
            try:
                for chunk in chunks:
                    s.sendall(chunk)
                    sent[0] += len(chunk)
            except OSError:
                pass  # the server closed: expected once it has answered

        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        responses = read_responses(s, 1, timeout=30)
        thread.join(timeout=30)
        s.close()
        self.assertEqual(len(responses), 1)
        status, _, body = responses[0]
        return status, json.loads(body), sent[0]

    def test_hundred_megabyte_bodies_get_413(self):
        size = 100 << 20
        block = b"[" * (1 << 20)
        with HealthProbe(self.server) as probe:
            status, body, _ = self.send_huge_body(
                b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                b"Content-Length: %d\r\n\r\n" % size, (block for _ in range(size >> 20)))
            self.assertEqual(status, 413, body)
            self.assertEqual(body["error"]["code"], "too_large")
            # Without a length: refused once the limit is passed, not read to the end.
            chunk = b"%x\r\n%s\r\n" % (len(block), block)
            status, body, _ = self.send_huge_body(
                b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                b"Transfer-Encoding: chunked\r\n\r\n", (chunk for _ in range(size >> 20)))
            self.assertEqual(status, 413, body)
            self.assertEqual(body["error"]["code"], "too_large")
        self.assertHealthyThroughout(probe)

    def test_expect_100_continue(self):
        # What curl does with a large body: it waits for "100 Continue" before sending it.
        s = socket.create_connection(("127.0.0.1", self.server.port), timeout=10)
        body = b'{"goal": 5}'
        s.sendall(b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nExpect: 100-continue\r\n"
                  b"Content-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(body))
        interim = s.recv(4096)
        self.assertTrue(interim.startswith(b"HTTP/1.1 100 Continue\r\n\r\n"), interim)
        s.sendall(body)
        responses = read_responses(s, 1)
        self.assertEqual(responses[0][0], 400, responses)
        s.sendall(b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nExpect: 100-continue\r\n"
                  b"Content-Length: %d\r\n\r\n" % (100 << 20))
        responses = read_responses(s, 1)  # refused at once, without a 100 first
        s.close()
        self.assertEqual(responses[0][0], 413, responses)


class BodyMemoryBudget(unittest.TestCase):
    """Bodies of many connections at once: each within --max-body-bytes, together they would
    hold their sum in memory. With a 16 MiB budget, two 6 MiB bodies being sent are admitted,
    a third is answered 503 before it is read, and once the two are answered the budget is
    free again."""

    def setUp(self):
        self.server = Hatpd(HATPD, "--no-defaults", "--max-body-memory-mb", "16")
        self.addCleanup(self.server.cleanup)
        self.server.start()

    def start_body(self, size):
        s = socket.create_connection(("127.0.0.1", self.server.port), timeout=10)
        s.sendall(b"POST /v1/plan HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                  b"Content-Length: %d\r\n\r\n[" % size)
        return s

    def test_bodies_beyond_the_budget_get_503_until_it_is_free(self):
        size = 6 << 20
        with HealthProbe(self.server) as probe:
            held = [self.start_body(size), self.start_body(size)]
            time.sleep(0.3)  # both read their headers and took their share
            third = self.start_body(size)
            status, headers, body = read_responses(third, 1)[0][:3]
            third.close()
            self.assertEqual(status, 503, body)
            self.assertEqual(json.loads(body)["error"]["code"], "server_busy")
            self.assertEqual(headers.get("retry-after"), "1")
            # The two admitted bodies finish: each is a JSON error (an unclosed array), not a
            # refusal.
            for s in held:
                s.sendall(b" " * (size - 1))
                status = read_responses(s, 1, timeout=30)[0][0]
                s.close()
                self.assertEqual(status, 400)
            # Their shares are returned: a body of the same size is admitted again.
            again = self.start_body(size)
            again.sendall(b" " * (size - 1))
            status = read_responses(again, 1, timeout=30)[0][0]
            again.close()
            self.assertEqual(status, 400)
        self.assertEqual(probe.failures, [])
        self.assertGreater(probe.ok, 0)


if __name__ == "__main__":
    HATPD = sys.argv[1]
    unittest.main(argv=[sys.argv[0]] + sys.argv[2:], verbosity=2)
