"""Client for hatpd, the HATP planning server (API v1, docs/api.md).

Standard library only. Every route has a method on `Client`; answers are the server's JSON
objects (typed as TypedDicts below, which are plain dicts at run time). Errors the server
sends are raised as `HatpError` carrying its `{"error": {"code", "message", "details"}}`.

    from hatp_client import Client
    c = Client("http://127.0.0.1:8080")
    job = c.request_plan("s2", "Transport(C1,P21); Transport(C2,P22)")
    plan = c.wait_plan(job["id"])
    with c.events("s2") as events:
        for e in events:
            print(e.id, e.type, e.data)
"""
from __future__ import annotations

import http.client
import json
import queue
import socket
import threading
import time
import urllib.parse
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterator, List, Optional, TypedDict, Union

__all__ = [
    "Client",
    "HatpError",
    "TransportError",
    "Event",
    "EventStream",
    "FINISHED_STATUSES",
]

__version__ = "0.1.0"

FINISHED_STATUSES = ("succeeded", "failed", "cancelled")

Json = Any



_MAX_REDIRECTS = 3


def _redirect_target(status: int, headers: Dict[str, str]):
    """(host, port, path with query) of a 307/308 answer's Location, else None."""
    if status not in (307, 308) or "location" not in headers:
        return None
    url = urllib.parse.urlsplit(headers["location"])
    if url.scheme != "http" or not url.hostname:
        return None
    return url.hostname, url.port or 80, url.path + ("?" + url.query if url.query else "")


class ErrorObject(TypedDict):
    code: str
    message: str
    details: Dict[str, Json]


class DomainSummary(TypedDict):
    actions: List[str]
    entities: int
    tasks: List[str]
    types: List[str]
    warnings: List[Json]


class DomainInfo(TypedDict, total=False):
    id: str
    name: str
    source: str
    summary: DomainSummary


class SessionRef(TypedDict):
    id: str
    name: str
    domain: str


class CurrentPlan(TypedDict):
    id: str
    version: int
    goal: str
    actions: int
    actions_done: int
    invalid: bool


class SessionInfo(TypedDict, total=False):
    id: str
    name: str
    domain: str
    seq: int
    entities: int
    current_plan: Optional[CurrentPlan]
    world: Dict[str, Dict[str, Json]]


class Change(TypedDict, total=False):
    entity: str
    attribute: str
    value: Json
    add: Json
    remove: Json
    observed_by: List[str]


class Observation(TypedDict, total=False):
    agent: str
    entity: str
    attribute: str
    value: Json
    add: Json
    remove: Json


class ActionStatus(TypedDict, total=False):
    plan: str
    action: int
    status: str  # "started" | "succeeded" | "failed"
    reason: str
    apply_effects: bool


class UpdateResult(TypedDict, total=False):
    applied: bool
    seq: int
    changes: int
    action_status: Optional[Dict[str, Json]]
    last_seq: int
    reason: str


class PlanOptions(TypedDict, total=False):
    mode: str  # "optimal" | "first"
    time_limit_ms: int
    node_limit: int
    depth_limit: int
    replan: bool
    social_rules: Json
    belief_aware: Json
    geometric: Json


class PlanAction(TypedDict):
    id: int
    name: str
    args: List[str]
    agents: List[str]
    cost: float
    duration: float


class PlanResult(TypedDict, total=False):
    status: str
    cost: Optional[float]
    action_cost: float
    penalty: float
    goal: str
    actions: List[PlanAction]
    tree: Dict[str, Json]
    stats: Dict[str, Json]
    streams: Dict[str, List[int]]
    links: List[Dict[str, Json]]
    order: List[List[int]]
    schedule: List[Dict[str, Json]]
    makespan: float
    metrics: Dict[str, Dict[str, float]]
    error: Json


class PlanJob(TypedDict, total=False):
    id: str
    session: str
    version: int
    goal: str
    options: PlanOptions
    created_ms: int
    status: str  # "queued" | "running" | "succeeded" | "failed" | "cancelled"
    replaces: str
    result: PlanResult


class HatpError(Exception):
    """An error answer of the server: HTTP `status` and its error object."""

    def __init__(self, status: int, code: str, message: str, details: Optional[Dict[str, Json]] = None,
                 headers: Optional[Dict[str, str]] = None):
        super().__init__("%d %s: %s" % (status, code, message))
        self.status = status
        self.code = code
        self.message = message
        self.details: Dict[str, Json] = details or {}
        self.headers: Dict[str, str] = headers or {}

    @property
    def retry_after(self) -> Optional[float]:
        """Seconds from the Retry-After header (429, 503), if any."""
        v = self.headers.get("retry-after")
        try:
            return float(v) if v is not None else None
        except ValueError:
            return None


class TransportError(Exception):
    """The server could not be reached, or its answer was not HTTP/JSON."""


@dataclass(frozen=True)
class Event:
    """One server-sent event. `id` is None only for `closed`."""

    id: Optional[int]
    type: str
    data: Json


def _quote(part: str) -> str:
    return urllib.parse.quote(part, safe="")


class Client:
    """A connection to one hatpd. Thread-safe: each request uses its own HTTP connection."""

    def __init__(self, base_url: str = "http://127.0.0.1:8080", token: Optional[str] = None,
                 timeout: float = 30.0):
        u = urllib.parse.urlsplit(base_url)
        if u.scheme != "http" or not u.hostname:
            raise ValueError("base_url must be http://HOST[:PORT], got %r" % base_url)
        self.host = u.hostname
        self.port = u.port or 80
        self.prefix = u.path.rstrip("/")
        self.token = token
        self.timeout = timeout

    # ------------------------------------------------------------------ plumbing

    def _headers(self, extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
        h = {"Accept": "application/json"}
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        h.update(extra or {})
        return h

    def request(self, method: str, path: str, body: Optional[Json] = None,
                query: Optional[Dict[str, Any]] = None, timeout: Optional[float] = None) -> Json:
        """Sends one request; returns the parsed JSON answer or raises HatpError."""
        target = self.prefix + path
        if query:
            target += "?" + urllib.parse.urlencode({k: v for k, v in query.items() if v is not None})
        data = None
        headers = self._headers()
        if body is not None:
            data = json.dumps(body).encode()
            headers["Content-Type"] = "application/json"
        host, port = self.host, self.port
        # Several hatpd on one database answer for a session another node owns with a 307 to
        # that node (docs/api.md#several-nodes): followed with the same method and body.
        for hop in range(_MAX_REDIRECTS + 1):
            conn = http.client.HTTPConnection(host, port, timeout=timeout or self.timeout)
            try:
                conn.request(method, target, body=data, headers=headers)
                resp = conn.getresponse()
                raw = resp.read()
                resp_headers = {k.lower(): v for k, v in resp.getheaders()}
            except (OSError, http.client.HTTPException) as e:
                raise TransportError("%s %s: %s" % (method, target, e)) from e
            finally:
                conn.close()
            moved = _redirect_target(resp.status, resp_headers)
            if moved is None or hop == _MAX_REDIRECTS:
                break
            host, port, target = moved
        try:
            parsed = json.loads(raw) if raw else None
        except ValueError as e:
            raise TransportError("%s %s: answer %d is not JSON: %r" % (method, target, resp.status, raw[:200])) from e
        if resp.status >= 400:
            err = parsed.get("error") if isinstance(parsed, dict) else None
            if not isinstance(err, dict):
                raise HatpError(resp.status, "http_%d" % resp.status, str(parsed), {}, resp_headers)
            raise HatpError(resp.status, err.get("code", ""), err.get("message", ""),
                            err.get("details") or {}, resp_headers)
        return parsed

    # ------------------------------------------------------------------ server

    def health(self) -> Dict[str, Json]:
        return self.request("GET", "/v1/health")

    def version(self) -> Dict[str, str]:
        return self.request("GET", "/v1/version")

    # ------------------------------------------------------------------ domains

    def create_domain(self, source: str, name: Optional[str] = None) -> DomainInfo:
        body: Dict[str, Json] = {"source": source}
        if name is not None:
            body["name"] = name
        return self.request("POST", "/v1/domains", body)

    def list_domains(self) -> List[DomainInfo]:
        return self.request("GET", "/v1/domains")["domains"]

    def get_domain(self, domain_id: str) -> DomainInfo:
        return self.request("GET", "/v1/domains/" + _quote(domain_id))

    def delete_domain(self, domain_id: str) -> Dict[str, str]:
        return self.request("DELETE", "/v1/domains/" + _quote(domain_id))

    # ------------------------------------------------------------------ sessions

    def create_session(self, domain: str, state: Optional[str] = None, name: Optional[str] = None,
                       beliefs: Optional[Dict[str, List[Change]]] = None,
                       agents: Optional[List[str]] = None, scene: Optional[Json] = None) -> SessionInfo:
        body: Dict[str, Json] = {"domain": domain}
        for k, v in (("state", state), ("name", name), ("beliefs", beliefs), ("agents", agents),
                     ("scene", scene)):
            if v is not None:
                body[k] = v
        return self.request("POST", "/v1/sessions", body)

    def list_sessions(self) -> List[SessionRef]:
        return self.request("GET", "/v1/sessions")["sessions"]

    def find_session(self, name: str) -> SessionRef:
        """The session called `name` (raises HatpError not_found if none)."""
        for s in self.list_sessions():
            if s["name"] == name:
                return s
        raise HatpError(404, "not_found", "no session named %r" % name)

    def get_session(self, session_id: str) -> SessionInfo:
        return self.request("GET", "/v1/sessions/" + _quote(session_id))

    def delete_session(self, session_id: str) -> Dict[str, str]:
        return self.request("DELETE", "/v1/sessions/" + _quote(session_id))

    def get_beliefs(self, session_id: str, agent: str) -> Dict[str, Json]:
        return self.request("GET", "/v1/sessions/%s/beliefs/%s" % (_quote(session_id), _quote(agent)))

    def get_divergences(self, session_id: str) -> Dict[str, List[Dict[str, Json]]]:
        return self.request("GET", "/v1/sessions/%s/divergences" % _quote(session_id))["divergences"]

    def post_update(self, session_id: str, changes: Optional[List[Change]] = None,
                    observations: Optional[List[Observation]] = None,
                    action_status: Optional[ActionStatus] = None, seq: Optional[int] = None,
                    source: Optional[str] = None) -> UpdateResult:
        body: Dict[str, Json] = {}
        for k, v in (("changes", changes), ("observations", observations),
                     ("action_status", action_status), ("seq", seq), ("source", source)):
            if v is not None:
                body[k] = v
        return self.request("POST", "/v1/sessions/%s/updates" % _quote(session_id), body)

    # ------------------------------------------------------------------ plans

    def request_plan(self, session_id: str, goal: str, options: Optional[PlanOptions] = None) -> PlanJob:
        """Queues a plan job (202); returns {"id", "session", "status", "version"}."""
        body: Dict[str, Json] = {"goal": goal}
        if options is not None:
            body["options"] = options
        return self.request("POST", "/v1/sessions/%s/plans" % _quote(session_id), body)

    def get_plan(self, plan_id: str, wait_ms: Optional[int] = None) -> PlanJob:
        """The job; with `wait_ms`, long-polls until it finishes or that many ms pass."""
        timeout = None if wait_ms is None else self.timeout + wait_ms / 1000.0
        return self.request("GET", "/v1/plans/" + _quote(plan_id),
                            query={"wait_ms": wait_ms} if wait_ms is not None else None, timeout=timeout)

    def wait_plan(self, plan_id: str, timeout_s: float = 60.0) -> PlanJob:
        """Long-polls until the job is finished; raises TimeoutError after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            job = self.get_plan(plan_id, wait_ms=max(0, min(60000, int(left * 1000))))
            if job["status"] in FINISHED_STATUSES:
                return job
            if time.monotonic() >= deadline:
                raise TimeoutError("plan %s still %s after %.1f s" % (plan_id, job["status"], timeout_s))

    def cancel_plan(self, plan_id: str) -> Dict[str, str]:
        return self.request("DELETE", "/v1/plans/" + _quote(plan_id))

    def plan(self, domain: str, goal: str, state: Optional[str] = None,
             functions: Optional[Dict[str, Union[float, str]]] = None,
             options: Optional[PlanOptions] = None, timeout: Optional[float] = None) -> PlanResult:
        """Stateless, synchronous planning (POST /v1/plan): the result object."""
        body: Dict[str, Json] = {"domain": domain, "goal": goal}
        for k, v in (("state", state), ("functions", functions), ("options", options)):
            if v is not None:
                body[k] = v
        return self.request("POST", "/v1/plan", body, timeout=timeout or max(self.timeout, 130.0))

    # ------------------------------------------------------------------ events

    def events(self, session_id: str, last_event_id: Optional[int] = None, reconnect: bool = True,
               retry_s: float = 0.5, idle_timeout_s: float = 60.0) -> "EventStream":
        """Follows the session's event stream (started at once). See EventStream."""
        return EventStream(self, session_id, last_event_id, reconnect, retry_s, idle_timeout_s)


_END = object()


class EventStream:
    """The events of a session, read on a background thread.

    Iterate it, or call `next(timeout)`. After a dropped connection (or `idle_timeout_s`
    without even a heartbeat) it reconnects with `Last-Event-ID` set to the last event
    received, so no event kept by the server is lost or repeated. `last_event_id` is that id.
    Iteration ends on the server's `closed` event (the session was deleted) or `close()`; an
    error answer (404: no such session, 401) is raised from the iterator as HatpError.
    """

    def __init__(self, client: Client, session_id: str, last_event_id: Optional[int], reconnect: bool,
                 retry_s: float, idle_timeout_s: float):
        self.client = client
        self.session_id = session_id
        self.last_event_id = last_event_id
        self.reconnect = reconnect
        self.retry_s = retry_s
        self.idle_timeout_s = idle_timeout_s
        self.connections = 0  # how many times the stream was opened
        self._queue: "queue.Queue[Any]" = queue.Queue()
        self._stop = threading.Event()
        self._sock: Optional[socket.socket] = None
        self._lock = threading.Lock()
        self._connected = threading.Event()
        self._done = False
        self._target = None  # (host, port, path) a 307 sent the stream to
        self._redirects = 0  # in a row, without an answer that is not a redirect
        self._thread = threading.Thread(target=self._run, name="hatp-events", daemon=True)
        self._thread.start()

    def wait_connected(self, timeout: float = 10.0) -> bool:
        """True once the first connection has been answered (events from then on are seen)."""
        return self._connected.wait(timeout)

    def __enter__(self) -> "EventStream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __iter__(self) -> Iterator[Event]:
        while True:
            try:
                yield self.next()
            except StopIteration:
                return

    def next(self, timeout: Optional[float] = None) -> Event:
        """The next event; TimeoutError after `timeout` s, StopIteration at the end."""
        if self._done:
            raise StopIteration
        try:
            item = self._queue.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError("no event within %.1f s" % timeout) from None
        if item is _END:
            self._done = True
            raise StopIteration
        if isinstance(item, BaseException):
            self._done = True
            raise item
        return item

    def wait_for(self, predicate: Callable[[Event], bool], timeout: float = 30.0) -> Event:
        """Reads events until one satisfies `predicate`; TimeoutError after `timeout` s."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no matching event within %.1f s" % timeout)
            e = self.next(timeout=left)
            if predicate(e):
                return e

    def close(self) -> None:
        self._stop.set()
        self.drop_connection()
        self._thread.join(timeout=5)

    def drop_connection(self) -> None:
        """Ends the current connection; unless closed, the stream reconnects and resumes."""
        with self._lock:
            sock = self._sock
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    # The reader thread.
    def _run(self) -> None:
        delay = self.retry_s
        try:
            while not self._stop.is_set():
                outcome = self._read_once()
                if outcome == "closed" or self._stop.is_set():
                    break
                if not self.reconnect:
                    break
                if outcome == "redirected":
                    continue
                if outcome == "read":
                    delay = self.retry_s
                self._stop.wait(delay)
                delay = min(delay * 2, 10.0)
        except BaseException as e:  # handed to the consumer
            self._queue.put(e)
            return
        self._queue.put(_END)

    def _read_once(self) -> str:
        c = self.client
        headers = c._headers({"Accept": "text/event-stream", "Cache-Control": "no-cache"})
        if self.last_event_id is not None:
            headers["Last-Event-ID"] = str(self.last_event_id)
        host, port, path = self._target or (
            c.host, c.port, "%s/v1/sessions/%s/events" % (c.prefix, _quote(self.session_id)))
        conn = http.client.HTTPConnection(host, port, timeout=self.idle_timeout_s)
        try:
            try:
                conn.connect()
                # http.client lets go of the socket of a read-until-close answer: keep it so
                # that close() can interrupt a blocking read.
                with self._lock:
                    self._sock = conn.sock
                if self._stop.is_set():
                    return "closed"
                conn.request("GET", path, headers=headers)
                resp = conn.getresponse()
            except (OSError, http.client.HTTPException):
                self._target = None  # the node redirected to is gone: ask the first one again
                return "failed"
            moved = _redirect_target(resp.status, {k.lower(): v for k, v in resp.getheaders()})
            if moved is not None and self._redirects < _MAX_REDIRECTS:
                resp.read()
                self._target = moved
                self._redirects += 1
                return "redirected"
            self._redirects = 0
            if resp.status != 200:
                raw = resp.read()
                try:
                    err = json.loads(raw)["error"]
                except (ValueError, KeyError, TypeError):
                    err = {"code": "http_%d" % resp.status, "message": raw.decode(errors="replace")}
                raise HatpError(resp.status, err.get("code", ""), err.get("message", ""), err.get("details") or {},
                                {k.lower(): v for k, v in resp.getheaders()})
            self.connections += 1
            self._connected.set()
            event_id: Optional[str] = None
            event_type = "message"
            data: List[str] = []
            while True:
                try:
                    line = resp.fp.readline()
                except (OSError, ValueError):
                    return "read"
                if not line:
                    return "read"
                text = line.decode("utf-8", errors="replace").rstrip("\r\n")
                if text == "":
                    if data or event_type != "message":
                        payload = "\n".join(data)
                        try:
                            value = json.loads(payload) if payload else None
                        except ValueError:
                            value = payload
                        eid = int(event_id) if event_id is not None and event_id.isdigit() else None
                        if eid is not None:
                            self.last_event_id = eid
                        self._queue.put(Event(eid, event_type, value))
                        if event_type == "closed":
                            return "closed"
                    event_id, event_type, data = None, "message", []
                    continue
                if text.startswith(":"):
                    continue  # comment: connected, heartbeat
                field, _, value = text.partition(":")
                if value.startswith(" "):
                    value = value[1:]
                if field == "id":
                    event_id = value
                elif field == "event":
                    event_type = value
                elif field == "data":
                    data.append(value)
        finally:
            with self._lock:
                sock, self._sock = self._sock, None
            conn.close()
            if sock is not None:
                sock.close()
