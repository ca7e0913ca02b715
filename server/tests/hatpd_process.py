"""A real hatpd for tests, as a process: started on an ephemeral port (--listen 127.0.0.1:0)
with a data directory (a fresh temporary one unless given), ready once it has written its port
file, stopped by its PID with SIGTERM (SIGKILL when it has not exited after `grace` seconds).
Its output goes to <data_dir>/log.txt, appended across restarts.

    from hatpd_process import Hatpd
    server = Hatpd(path_to_hatpd, "--no-defaults").start()
    server.port, server.url, server.log_text()
    status, answer = server.request_json("GET", "/v1/health")
    server.stop(signal.SIGKILL); server.start()   # a crash, then a restart on the same data
    server.stop()                                 # the exit code (0: a clean SIGTERM exit)
    server.cleanup()                              # stops it, removes a temporary data dir

`preexec_fn=` runs in the child before exec (limits: `resource.setrlimit`).
With HATP_TEST_STORE=postgres in the environment (and HATP_TEST_PG_STATE naming a running
pg_server.py, as the CTest fixture hatp_pg does), every Hatpd keeps its data in a PostgreSQL
database of its own (`--store`), named after its data directory: the same suites run on both
stores. `postgres_unavailable()` says why that mode cannot run, or None.
`with Hatpd(...) as server:` starts it and cleans up. A process left running when the test
program ends is killed."""
import atexit
import http.client
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time

_running = set()


def postgres_unavailable():
    """In HATP_TEST_STORE=postgres mode, why no PostgreSQL server is there, else None."""
    if os.environ.get("HATP_TEST_STORE") != "postgres":
        return None
    state = os.environ.get("HATP_TEST_PG_STATE", "")
    if os.path.exists(os.path.join(state, "url")):
        return None
    try:
        with open(os.path.join(state, "unavailable")) as f:
            return f.read().strip()
    except OSError:
        return "no PostgreSQL server state in HATP_TEST_PG_STATE=%r" % state


def _postgres_store(data_dir):
    """The --store URL of a fresh database for data_dir (created on first use), or None."""
    if os.environ.get("HATP_TEST_STORE") != "postgres":
        return None
    reason = postgres_unavailable()
    if reason:
        raise RuntimeError("HATP_TEST_STORE=postgres: " + reason)
    with open(os.path.join(os.environ["HATP_TEST_PG_STATE"], "url")) as f:
        server = f.read().strip()
    name = "h_" + "".join(c if c.isalnum() else "_" for c in os.path.basename(data_dir)).lower()
    marker = os.path.join(data_dir, "postgres-database")
    if not os.path.exists(marker):
        subprocess.run(["psql", "-X", "-q", "-v", "ON_ERROR_STOP=1", "-d", server, "-c",
                        'CREATE DATABASE "%s"' % name], check=True, capture_output=True)
        with open(marker, "w") as f:
            f.write(name + "\n")
    return server.rsplit("/", 1)[0] + "/" + name


@atexit.register
def _kill_leftovers():
    for server in list(_running):
        server._signal(signal.SIGKILL)


class Hatpd:
    def __init__(self, binary, *extra, data_dir=None, env=None, prefix="hatpd-test-",
                 start_timeout=20, preexec_fn=None):
        if not binary:
            raise ValueError("no hatpd binary given")
        self.binary = binary
        self.extra = [str(a) for a in extra]
        self.env = env
        self.preexec_fn = preexec_fn  # run in the child before exec (e.g. resource.setrlimit)
        self.temporary = data_dir is None
        self.data_dir = data_dir if data_dir is not None else tempfile.mkdtemp(prefix=prefix)
        self.port_file = os.path.join(self.data_dir, "port")
        self.log_path = os.path.join(self.data_dir, "log.txt")
        self.start_timeout = start_timeout
        self.proc = None
        self.port = None
        self.url = None
        self._log = None

    def start(self):
        """Starts it and waits for its port; raises RuntimeError (with the log) if it exits
        first or does not answer within start_timeout seconds."""
        if self.running():
            raise RuntimeError("hatpd is already running (pid %d)" % self.proc.pid)
        if os.path.exists(self.port_file):
            os.unlink(self.port_file)
        self.port = self.url = None
        self._log = open(self.log_path, "a")
        store = _postgres_store(self.data_dir)
        self.proc = subprocess.Popen(
            [self.binary, "--listen", "127.0.0.1:0", "--data-dir", self.data_dir,
             "--port-file", self.port_file] + (["--store", store] if store else []) + self.extra,
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=self.env,
            preexec_fn=self.preexec_fn)
        _running.add(self)
        deadline = time.time() + self.start_timeout
        while time.time() < deadline:
            port = self._read_port()
            if port:
                self.port = port
                self.url = "http://127.0.0.1:%d" % port
                return self
            if self.proc.poll() is not None:
                self._closed()
                raise RuntimeError("hatpd exited with %s before listening: %s"
                                   % (self.proc.returncode, self.log_text()))
            time.sleep(0.02)
        self.stop(signal.SIGKILL)
        raise RuntimeError("hatpd did not write its port within %g s: %s"
                           % (self.start_timeout, self.log_text()))

    def _read_port(self):
        try:
            with open(self.port_file) as f:
                text = f.read().strip()
        except FileNotFoundError:
            return None
        return int(text) if text.isdigit() else None  # not yet written in full

    def running(self):
        return self.proc is not None and self.proc.poll() is None

    def _signal(self, sig):
        if self.running():
            try:
                os.kill(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, sig=signal.SIGTERM, grace=20):
        """Sends `sig` to the process and waits for it; SIGKILL after `grace` seconds. Returns
        the exit code (negative: the signal that ended it), None if it was not running."""
        if self.proc is None:
            return None
        code = self.proc.returncode
        if self.running():
            self._signal(sig)
            try:
                code = self.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                code = self.proc.wait()
        self._closed()
        return code

    def _closed(self):
        _running.discard(self)
        if self._log:
            self._log.close()
            self._log = None

    def request_json(self, method, path, body=None, timeout=30):
        """One request on a new connection: (status, the parsed JSON answer or None)."""
        return http_json(self.port, method, path, body, timeout)[:2]

    def log_text(self):
        try:
            with open(self.log_path) as f:
                return f.read()
        except FileNotFoundError:
            return ""

    def cleanup(self):
        """Stops it (SIGTERM) and removes the data directory if it made it."""
        self.stop()
        if self.temporary:
            shutil.rmtree(self.data_dir, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.cleanup()
        return False


def sse_blocks(sock):
    """The server-sent events read from `sock` (a stream whose request was sent), as
    (type, id, data) tuples; id is None where the block has none, data the parsed JSON. Ends
    when the connection closes or fails. Comment blocks (heartbeats) are skipped."""
    buf = b""
    while True:
        try:
            chunk = sock.recv(65536)
        except OSError:
            return
        if not chunk:
            return
        buf += chunk
        while b"\n\n" in buf:
            block, buf = buf.split(b"\n\n", 1)
            kind, ident, data = None, None, None
            for line in block.decode().split("\n"):
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("id: "):
                    ident = int(line[4:])
                elif line.startswith("data: "):
                    data = json.loads(line[6:])
            if kind:
                yield kind, ident, data


def http_json(port, method, path, body=None, timeout=30):
    """One request to 127.0.0.1:port with a JSON body: (status, parsed answer, headers)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request(method, path, body=json.dumps(body) if body is not None else None,
                     headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        text = resp.read().decode()
    finally:
        conn.close()
    return resp.status, (json.loads(text) if text else None), dict(resp.getheaders())
