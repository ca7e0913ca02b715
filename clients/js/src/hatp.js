// Client for hatpd, the HATP planning server (API v1, docs/api.md).
//
// Plain ES module with no dependencies and no Node-only imports: it runs on Node 20 (global
// fetch) and in browsers (hatpd serves this very file to its web page at /hatp.js).

export const FINISHED_STATUSES = Object.freeze(['succeeded', 'failed', 'cancelled']);

/** An error answer of the server: HTTP status and its {code, message, details}. */
export class HatpError extends Error {
  constructor(status, code, message, details = {}, headers = {}) {
    super(`${status} ${code}: ${message}`);
    this.name = 'HatpError';
    this.status = status;
    this.code = code;
    this.details = details ?? {};
    this.headers = headers;
    this.serverMessage = message;
  }

  /** Seconds from Retry-After (429, 503), or null. */
  get retryAfter() {
    const v = this.headers['retry-after'];
    return v === undefined ? null : Number(v);
  }
}

/** The server could not be reached, or did not answer JSON. */
export class TransportError extends Error {
  constructor(message, cause) {
    super(message, { cause });
    this.name = 'TransportError';
  }
}

const enc = encodeURIComponent;

function sleep(ms, signal) {
  return new Promise((resolve) => {
    if (signal?.aborted) return resolve();
    const t = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => { clearTimeout(t); resolve(); }, { once: true });
  });
}

function headersObject(h) {
  const out = {};
  h.forEach((v, k) => { out[k.toLowerCase()] = v; });
  return out;
}

async function errorFrom(res) {
  const text = await res.text();
  let err = null;
  try { err = JSON.parse(text).error; } catch { /* not JSON */ }
  if (!err || typeof err !== 'object') {
    return new HatpError(res.status, `http_${res.status}`, text.slice(0, 200), {}, headersObject(res.headers));
  }
  return new HatpError(res.status, err.code ?? '', err.message ?? '', err.details ?? {}, headersObject(res.headers));
}

/** Splits a server-sent event stream into events; keeps state across chunks. */
export class SseParser {
  constructor() {
    this.buffer = '';
    this.reset();
  }

  reset() {
    this.id = null;
    this.type = 'message';
    this.data = [];
  }

  /** Feeds text; returns the complete events as {id, type, data (parsed JSON)}. */
  push(text) {
    this.buffer += text;
    const events = [];
    let nl;
    while ((nl = this.buffer.search(/\r\n|\n|\r/)) >= 0) {
      const sep = this.buffer.startsWith('\r\n', nl) ? 2 : 1;
      // A lone '\r' at the end may be the first half of '\r\n': wait for more.
      if (sep === 1 && this.buffer[nl] === '\r' && nl === this.buffer.length - 1) break;
      const line = this.buffer.slice(0, nl);
      this.buffer = this.buffer.slice(nl + sep);
      if (line === '') {
        if (this.data.length > 0 || this.type !== 'message') {
          const raw = this.data.join('\n');
          let data = raw;
          try { data = raw === '' ? null : JSON.parse(raw); } catch { /* keep the text */ }
          const id = this.id !== null && /^\d+$/.test(this.id) ? Number(this.id) : null;
          events.push({ id, type: this.type, data });
        }
        this.reset();
        continue;
      }
      if (line.startsWith(':')) continue;
      const colon = line.indexOf(':');
      const field = colon < 0 ? line : line.slice(0, colon);
      let value = colon < 0 ? '' : line.slice(colon + 1);
      if (value.startsWith(' ')) value = value.slice(1);
      if (field === 'id') this.id = value;
      else if (field === 'event') this.type = value;
      else if (field === 'data') this.data.push(value);
    }
    return events;
  }
}

export class HatpClient {
  /**
   * @param {string} baseUrl e.g. 'http://127.0.0.1:8080' ('' in a page served by hatpd)
   * @param {{token?: string, timeoutMs?: number, fetch?: typeof fetch}} [options]
   */
  constructor(baseUrl = 'http://127.0.0.1:8080', options = {}) {
    this.baseUrl = baseUrl.replace(/\/+$/, '');
    this.token = options.token ?? null;
    this.timeoutMs = options.timeoutMs ?? 30000;
    this.fetch = options.fetch ?? globalThis.fetch.bind(globalThis);
  }

  headers(extra = {}) {
    const h = { Accept: 'application/json', ...extra };
    if (this.token) h.Authorization = `Bearer ${this.token}`;
    return h;
  }

  /** One request; resolves to the parsed JSON answer, rejects with HatpError/TransportError. */
  async request(method, path, body, { query, timeoutMs } = {}) {
    let url = this.baseUrl + path;
    if (query) {
      const q = new URLSearchParams();
      for (const [k, v] of Object.entries(query)) if (v !== undefined && v !== null) q.set(k, String(v));
      if ([...q].length) url += `?${q}`;
    }
    const init = { method, headers: this.headers() };
    if (body !== undefined) {
      init.body = JSON.stringify(body);
      init.headers['Content-Type'] = 'application/json';
    }
    init.signal = AbortSignal.timeout(timeoutMs ?? this.timeoutMs);
    let res;
    try {
      res = await this.fetch(url, init);
    } catch (e) {
      throw new TransportError(`${method} ${url}: ${e.message}`, e);
    }
    if (!res.ok) throw await errorFrom(res);
    const text = await res.text();
    try {
      return text ? JSON.parse(text) : null;
    } catch (e) {
      throw new TransportError(`${method} ${url}: answer is not JSON`, e);
    }
  }

  // ---- server
  health() { return this.request('GET', '/v1/health'); }
  version() { return this.request('GET', '/v1/version'); }

  // ---- domains
  createDomain(source, name) {
    return this.request('POST', '/v1/domains', name === undefined ? { source } : { source, name });
  }
  async listDomains() { return (await this.request('GET', '/v1/domains')).domains; }
  getDomain(id) { return this.request('GET', `/v1/domains/${enc(id)}`); }
  deleteDomain(id) { return this.request('DELETE', `/v1/domains/${enc(id)}`); }

  // ---- sessions
  createSession(domain, { state, name, beliefs, agents, scene } = {}) {
    const body = { domain };
    for (const [k, v] of Object.entries({ state, name, beliefs, agents, scene })) if (v !== undefined) body[k] = v;
    return this.request('POST', '/v1/sessions', body);
  }
  async listSessions() { return (await this.request('GET', '/v1/sessions')).sessions; }
  async findSession(name) {
    const s = (await this.listSessions()).find((x) => x.name === name);
    if (!s) throw new HatpError(404, 'not_found', `no session named '${name}'`);
    return s;
  }
  getSession(id) { return this.request('GET', `/v1/sessions/${enc(id)}`); }
  deleteSession(id) { return this.request('DELETE', `/v1/sessions/${enc(id)}`); }
  getBeliefs(id, agent) { return this.request('GET', `/v1/sessions/${enc(id)}/beliefs/${enc(agent)}`); }
  async getDivergences(id) { return (await this.request('GET', `/v1/sessions/${enc(id)}/divergences`)).divergences; }
  postUpdate(id, update) { return this.request('POST', `/v1/sessions/${enc(id)}/updates`, update); }
  // The occupied voxels of a session with a scene ({resolution, occupied, voxels: [[x, y, z,
  // size]…]}; `keys`: also the finest-resolution key set).
  getOccupancy(id, { keys = false } = {}) {
    return this.request('GET', `/v1/sessions/${enc(id)}/occupancy`, undefined, { query: keys ? { keys: 'true' } : undefined });
  }

  // ---- plans
  requestPlan(sessionId, goal, options) {
    return this.request('POST', `/v1/sessions/${enc(sessionId)}/plans`, options === undefined ? { goal } : { goal, options });
  }
  getPlan(id, waitMs) {
    return this.request('GET', `/v1/plans/${enc(id)}`, undefined, {
      query: waitMs === undefined ? undefined : { wait_ms: waitMs },
      timeoutMs: this.timeoutMs + (waitMs ?? 0),
    });
  }
  /** Long-polls until the job has finished; rejects with an Error after timeoutMs. */
  async waitPlan(id, timeoutMs = 60000) {
    const deadline = Date.now() + timeoutMs;
    for (;;) {
      const left = deadline - Date.now();
      const job = await this.getPlan(id, Math.max(0, Math.min(60000, left)));
      if (FINISHED_STATUSES.includes(job.status)) return job;
      if (Date.now() >= deadline) throw new Error(`plan ${id} still ${job.status} after ${timeoutMs} ms`);
    }
  }
  cancelPlan(id) { return this.request('DELETE', `/v1/plans/${enc(id)}`); }
  /** Stateless, synchronous planning: the result object. */
  plan(request, { timeoutMs } = {}) {
    return this.request('POST', '/v1/plan', request, { timeoutMs: timeoutMs ?? Math.max(this.timeoutMs, 130000) });
  }

  /**
   * Follows a session's events: an async iterable of {id, type, data}. After a dropped
   * connection (or idleTimeoutMs without a heartbeat) it reconnects with Last-Event-ID set to
   * the last event received. Ends on the `closed` event or close() / the given signal.
   */
  events(sessionId, options = {}) {
    return new EventStream(this, sessionId, options);
  }
}

export class EventStream {
  constructor(client, sessionId, { lastEventId = null, reconnect = true, retryMs = 500, idleTimeoutMs = 60000, signal, onStatus } = {}) {
    this.client = client;
    this.onStatus = onStatus ?? (() => {});
    this.sessionId = sessionId;
    this.lastEventId = lastEventId;
    this.reconnect = reconnect;
    this.retryMs = retryMs;
    this.idleTimeoutMs = idleTimeoutMs;
    this.connections = 0;
    this.controller = new AbortController();
    if (signal) signal.addEventListener('abort', () => this.close(), { once: true });
    this.closed = false;
    let resolveConnected;
    /** Resolves when the first connection is answered. */
    this.connected = new Promise((r) => { resolveConnected = r; });
    this.resolveConnected = resolveConnected;
    this.currentAbort = null;
    // Connect at once, so that what happens after events() returns is seen.
    this._it = this._generate();
    this._startNext();
  }

  _startNext() {
    this._pending = this._it.next();
    this._pending.catch(() => {}); // handled by whoever awaits next(); never "unhandled"
  }

  close() {
    this.closed = true;
    clearTimeout(this._idle);
    this.controller.abort();
    this.currentAbort?.abort();
  }

  /** Ends the current connection (a test hook: the stream reconnects and resumes). */
  dropConnection() { this.currentAbort?.abort(); }

  async *_generate() {
    let delay = this.retryMs;
    try {
      while (!this.closed) {
        const conn = new AbortController();
        this.currentAbort = conn;
        const headers = this.client.headers({ Accept: 'text/event-stream' });
        if (this.lastEventId !== null) headers['Last-Event-ID'] = String(this.lastEventId);
        let res = null;
        try {
          res = await this.client.fetch(`${this.client.baseUrl}/v1/sessions/${enc(this.sessionId)}/events`, {
            headers, signal: conn.signal, cache: 'no-store',
          });
        } catch (e) {
          if (this.closed) return;
          if (!this.reconnect) throw new TransportError(`event stream: ${e.message}`, e);
        }
        if (res && !res.ok) throw await errorFrom(res);
        if (res) {
          this.connections += 1;
          this.resolveConnected();
          this.onStatus('connected');
          delay = this.retryMs;
          const parser = new SseParser();
          const decoder = new TextDecoder();
          const reader = res.body.getReader();
          const arm = () => {
            clearTimeout(this._idle);
            this._idle = setTimeout(() => conn.abort(), this.idleTimeoutMs);
          };
          arm();
          try {
            for (;;) {
              const { value, done } = await reader.read();
              if (done) break;
              arm();
              for (const e of parser.push(decoder.decode(value, { stream: true }))) {
                if (e.id !== null) this.lastEventId = e.id;
                yield e;
                if (e.type === 'closed') return;
                if (this.closed) return;
              }
            }
          } catch (e) {
            if (this.closed) return;
            // dropped or idle: reconnect below
          } finally {
            clearTimeout(this._idle);
            reader.releaseLock?.();
            conn.abort();
          }
        }
        if (!this.reconnect || this.closed) return;
        this.onStatus('reconnecting');
        await sleep(delay, this.controller.signal);
        delay = Math.min(delay * 2, 10000);
      }
    } finally {
      this.resolveConnected();
      this.onStatus('ended');
    }
  }

  /**
   * The next event, or null once the stream has ended (closed event, close()). Rejects with a
   * TimeoutError after timeoutMs; the event still on its way is then kept for the next call.
   */
  async next(timeoutMs) {
    if (!this._pending) this._startNext();
    let timer;
    const race = [this._pending];
    if (timeoutMs !== undefined) {
      race.push(new Promise((_, reject) => {
        timer = setTimeout(() => {
          const e = new Error(`no event within ${timeoutMs} ms`);
          e.name = 'TimeoutError';
          reject(e);
        }, timeoutMs);
      }));
    }
    try {
      const r = await Promise.race(race);
      this._pending = null;
      return r.done ? null : r.value;
    } finally {
      clearTimeout(timer);
    }
  }

  /** for await (const e of stream): leaving the loop closes the stream. */
  async *[Symbol.asyncIterator]() {
    try {
      for (;;) {
        const e = await this.next();
        if (e === null) return;
        yield e;
      }
    } finally {
      this.close();
    }
  }

  /** Reads events until one satisfies the predicate; rejects with a TimeoutError after timeoutMs. */
  async waitFor(predicate, timeoutMs = 30000) {
    const deadline = Date.now() + timeoutMs;
    for (;;) {
      const e = await this.next(Math.max(0, deadline - Date.now()));
      if (e === null) throw new Error('the event stream ended');
      if (predicate(e)) return e;
    }
  }
}
