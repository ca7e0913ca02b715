"""A real PostgreSQL server for tests, from Debian's binaries (postgresql-15): initdb on a fresh
temporary directory, pg_ctl start on a free port of 127.0.0.1, stopped (and the directory
removed) at the end. No mock: the tests talk to PostgreSQL itself.

    from pg_server import PgServer, unavailable_reason
    if unavailable_reason(): skip(...)
    with PgServer() as pg:
        url = pg.create_database("t1")        # postgresql://hatp@127.0.0.1:PORT/t1

As a command, for CTest fixtures and the C++ tests:
    pg_server.py start STATE_DIR   start a server; writes STATE_DIR/url (the server's
                                   postgresql:// URL of database `postgres`), or, when the
                                   binaries are missing, STATE_DIR/unavailable with the reason
                                   (exit 0 either way, so that tests can skip with it)
    pg_server.py start STATE_DIR --durable   the same with fsync on (PostgreSQL's default),
                                   for benchmarks
    pg_server.py stop STATE_DIR    stop it and remove its files

initdb and pg_ctl refuse to run as root: as root they run as the user `postgres` (or `nobody`)
through runuser, on a directory owned by that user. The server runs with fsync=off: a test
kills hatpd, not the database host, and an acknowledged commit is in PostgreSQL's memory either
way; the benchmark (bench/cluster) starts its own server with durable=True."""
import glob
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import time

USER = "hatp"  # the database superuser initdb creates


def bin_dir():
    """The directory of initdb and pg_ctl: $HATP_PG_BIN, the newest /usr/lib/postgresql/N/bin,
    or the PATH's; None when there is none."""
    env = os.environ.get("HATP_PG_BIN")
    if env:
        return env if os.path.exists(os.path.join(env, "pg_ctl")) else None
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"),
                   key=lambda p: int(p.split("/")[4]) if p.split("/")[4].isdigit() else 0)
    if found:
        return os.path.dirname(found[-1])
    on_path = shutil.which("pg_ctl")
    return os.path.dirname(on_path) if on_path and shutil.which("initdb") else None


def _run_as():
    """(user name, command prefix) to run the server's tools with: the current user, or as
    root an unprivileged one."""
    if os.geteuid() != 0:
        return None, []
    for name in ("postgres", "nobody"):
        try:
            pwd.getpwnam(name)
        except KeyError:
            continue
        if shutil.which("runuser"):
            return name, ["runuser", "-u", name, "--"]
        if shutil.which("setpriv"):
            entry = pwd.getpwnam(name)
            return name, ["setpriv", "--reuid=%d" % entry.pw_uid, "--regid=%d" % entry.pw_gid,
                          "--clear-groups", "--"]
    return None, None


def unavailable_reason():
    """Why no server can be started here, or None."""
    if not bin_dir():
        return ("PostgreSQL server binaries not found (install Debian's postgresql package, "
                "scripts/setup.sh does; or set HATP_PG_BIN)")
    if _run_as()[1] is None:
        return "running as root without a user postgres or nobody to run PostgreSQL as"
    if not os.path.exists(os.path.join(bin_dir(), "psql")) and not shutil.which("psql"):
        return "psql not found (Debian package postgresql-client)"
    return None


def start_or_skip():
    """A started server for a test module's setUpModule; unittest.SkipTest when there can be
    none here."""
    import unittest
    reason = unavailable_reason()
    if reason:
        raise unittest.SkipTest("no PostgreSQL: " + reason)
    return PgServer().start()


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PgServer:
    def __init__(self, durable=False, base_dir=None):
        self.durable = durable
        self.base = base_dir or tempfile.mkdtemp(prefix="hatp-pg-")
        self.data = os.path.join(self.base, "data")
        self.log = os.path.join(self.base, "log.txt")
        self.port = None
        self.bin = bin_dir()
        self.user, self.prefix = _run_as()

    def _tool(self, name, *args, check=True):
        cmd = self.prefix + [os.path.join(self.bin, name)] + list(args)
        return subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, check=False, timeout=120)

    def start(self):
        reason = unavailable_reason()
        if reason:
            raise RuntimeError(reason)
        if self.user:
            entry = pwd.getpwnam(self.user)
            os.chown(self.base, entry.pw_uid, entry.pw_gid)
        r = self._tool("initdb", "-D", self.data, "-A", "trust", "-U", USER, "-E", "UTF8",
                       "--locale=C", "--no-sync")
        if r.returncode != 0:
            raise RuntimeError("initdb failed: " + r.stdout)
        settings = "-c listen_addresses=127.0.0.1 -c max_connections=200"
        if not self.durable:
            settings += " -c fsync=off -c full_page_writes=off"
        for attempt in range(5):  # the free port may be taken between the probe and the start
            self.port = free_port()
            r = self._tool("pg_ctl", "-D", self.data, "-l", self.log, "-w", "-t", "60", "-o",
                           "-p %d -k %s %s" % (self.port, self.base, settings), "start")
            if r.returncode == 0:
                return self
            time.sleep(0.2 * (attempt + 1))
        raise RuntimeError("pg_ctl start failed: %s\n%s" % (r.stdout, self.log_text()))

    def log_text(self):
        try:
            with open(self.log) as f:
                return f.read()
        except OSError:
            return ""

    def url(self, database="postgres", **params):
        url = "postgresql://%s@127.0.0.1:%d/%s" % (USER, self.port, database)
        if params:
            url += "?" + "&".join("%s=%s" % kv for kv in params.items())
        return url

    def psql(self, sql, database="postgres"):
        """Runs SQL with psql; returns its output (unaligned, tuples only)."""
        psql = os.path.join(self.bin, "psql")
        if not os.path.exists(psql):
            psql = shutil.which("psql")
        r = subprocess.run([psql, "-X", "-q", "-A", "-t", "-v", "ON_ERROR_STOP=1", "-d",
                            self.url(database), "-c", sql], stdin=subprocess.DEVNULL,
                           capture_output=True, text=True, timeout=60)
        if r.returncode != 0:
            raise RuntimeError("psql %r: %s" % (sql, r.stderr.strip()))
        return r.stdout.strip()

    def create_database(self, name):
        self.psql('CREATE DATABASE "%s"' % name)
        return self.url(name)

    def stop(self):
        if self.port is not None and os.path.exists(os.path.join(self.data, "postmaster.pid")):
            self._tool("pg_ctl", "-D", self.data, "-m", "immediate", "-w", "stop")
        shutil.rmtree(self.base, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False


def main(argv):
    durable = "--durable" in argv
    argv = [a for a in argv if a != "--durable"]
    if len(argv) != 3 or argv[1] not in ("start", "stop"):
        print("usage: pg_server.py start|stop STATE_DIR [--durable]", file=sys.stderr)
        return 2
    state = argv[2]
    if argv[1] == "start":
        main([argv[0], "stop", state])  # a server left by an interrupted run
        shutil.rmtree(state, ignore_errors=True)
        os.makedirs(state)
        reason = unavailable_reason()
        if reason:
            with open(os.path.join(state, "unavailable"), "w") as f:
                f.write(reason + "\n")
            print("pg_server: " + reason)
            return 0
        server = PgServer(durable=durable, base_dir=tempfile.mkdtemp(prefix="hatp-pg-")).start()
        with open(os.path.join(state, "base"), "w") as f:
            f.write(server.base + "\n")
        with open(os.path.join(state, "url.tmp"), "w") as f:
            f.write(server.url() + "\n")
        os.rename(os.path.join(state, "url.tmp"), os.path.join(state, "url"))
        print("pg_server: " + server.url())
        return 0
    try:
        with open(os.path.join(state, "base")) as f:
            base = f.read().strip()
    except OSError:
        shutil.rmtree(state, ignore_errors=True)
        return 0
    server = PgServer(base_dir=base)
    server.port = 0
    server.stop()
    shutil.rmtree(state, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
