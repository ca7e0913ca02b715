// Tests of the JavaScript client against a real hatpd (HATPD=path/to/hatpd node --test).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { HatpClient, HatpError, TransportError, SseParser } from '../src/hatp.js';
import { startHatpd } from './hatpd.js';

const DWR_GOAL = 'Transport(C1,P21); Transport(C2,P22)';
const DWR_STATE = readFileSync(fileURLToPath(new URL('../../../examples/dwr/problem.hatp', import.meta.url)), 'utf8');
const MOVE_R1 = [
  { entity: 'R1', attribute: 'at', value: 'L2' },
  { entity: 'L1', attribute: 'occupied', value: false },
  { entity: 'L2', attribute: 'occupied', value: true },
];
const COUNTER = 'factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }\n'
  + 'HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } }';

let server;
let c;

before(async () => {
  server = await startHatpd();
  c = new HatpClient(server.url, { timeoutMs: 20000 });
});

after(async () => { await server?.stop(); });

async function newDwrSession(name) {
  const dwr = await c.findSession('dwr');
  return c.createSession(dwr.domain, { name, state: DWR_STATE });
}

test('health, version and the default sessions', async () => {
  assert.equal((await c.health()).status, 'ok');
  assert.deepEqual(await c.version(), { api: 'v1', name: 'hatpd', version: (await c.version()).version });
  const names = (await c.listSessions()).map((s) => s.name);
  assert.ok(names.includes('dwr') && names.includes('cleantable'), names.join());
  const dwr = await c.getSession((await c.findSession('dwr')).id);
  assert.equal(dwr.world.R1['@type'], 'Agent');
});

test('domains: create, in use, delete; compiler diagnostics in the error', async () => {
  const d = await c.createDomain(COUNTER, 'counter-js');
  assert.deepEqual(d.summary.actions, ['step']);
  assert.equal((await c.getDomain(d.id)).source, COUNTER);
  const s = await c.createSession(d.id, { name: 'counter-js' });
  await assert.rejects(c.deleteDomain(d.id), (e) => e instanceof HatpError && e.status === 409
    && e.code === 'in_use' && e.details.session === s.id);
  assert.deepEqual(await c.deleteSession(s.id), { deleted: s.id });
  assert.deepEqual(await c.deleteDomain(d.id), { deleted: d.id });
  await assert.rejects(c.createDomain('factdatabase {\n  define entityType A\n}', 'bad'), (e) => {
    assert.equal(e.code, 'invalid_domain');
    assert.equal(e.details.diagnostics[0].line, 3);
    return true;
  });
});

test('schema errors carry the JSON path; an unreachable server is a TransportError', async () => {
  await assert.rejects(c.requestPlan('s2', DWR_GOAL, { mode: 'fastest' }),
    (e) => e.code === 'invalid_request' && e.details.path === '/options/mode');
  await assert.rejects(new HatpClient('http://127.0.0.1:1', { timeoutMs: 2000 }).health(),
    (e) => e instanceof TransportError);
});

test('beliefs and divergences', async () => {
  const dwr = await c.findSession('dwr');
  const s = await c.createSession(dwr.domain, {
    name: 'k2-confused', state: DWR_STATE, beliefs: { K2: [{ entity: 'C1', attribute: 'in', value: 'L2' }] },
  });
  assert.equal((await c.getBeliefs(s.id, 'K2')).beliefs.C1.in, 'L2');
  assert.deepEqual(await c.getDivergences(s.id),
    { K2: [{ attribute: 'in', belief: 'L2', entity: 'C1', known: true, world: 'L1' }] });
  await assert.rejects(c.getBeliefs(s.id, 'NOPE'), (e) => e.status === 404);
  await c.deleteSession(s.id);
});

test('plan: queued, long-polled, with the team view', async () => {
  const s = await newDwrSession('plan-js');
  const job = await c.requestPlan(s.id, DWR_GOAL);
  const done = await c.waitPlan(job.id, 30000);
  assert.equal(done.status, 'succeeded');
  assert.equal(done.result.cost, 21);
  assert.deepEqual(Object.keys(done.result.streams).sort(), ['K1', 'K2', 'R1']);
  assert.equal(done.result.schedule.length, done.result.actions.length);
  assert.equal((await c.getSession(s.id)).current_plan.id, job.id);
  await c.deleteSession(s.id);
});

test('stateless planning and sequence numbers', async () => {
  const dwr = await c.findSession('dwr');
  const source = (await c.getDomain(dwr.domain)).source;
  const r = await c.plan({ domain: source, state: DWR_STATE, goal: DWR_GOAL, functions: { costToMove: 0 }, options: { mode: 'first' } });
  assert.equal(r.status, 'first');
  assert.equal(r.cost, 12);
  const s = await newDwrSession('seq-js');
  const change = [{ entity: 'L2', attribute: 'occupied', value: true }];
  assert.equal((await c.postUpdate(s.id, { changes: change, seq: 7 })).seq, 7);
  const again = await c.postUpdate(s.id, { changes: change, seq: 7 });
  assert.equal(again.applied, false);
  assert.equal(again.last_seq, 7);
  await c.deleteSession(s.id);
});

test('events: plan found, update, invalidated, replanned; resume by Last-Event-ID', async () => {
  const s = await newDwrSession('events-js');
  const events = c.events(s.id);
  await events.connected;
  const job = await c.requestPlan(s.id, DWR_GOAL);
  const found = await events.waitFor((e) => e.type === 'plan_found', 30000);
  assert.equal(found.data.plan, job.id);
  assert.equal(found.data.cost, 21);
  await c.postUpdate(s.id, { source: 'tracker', changes: MOVE_R1 });
  const invalid = await events.waitFor((e) => e.type === 'plan_invalidated');
  assert.equal(invalid.data.plan, job.id);
  const replanned = await events.waitFor((e) => e.type === 'replanned');
  assert.equal(replanned.data.replaces, job.id);
  const fresh = await c.waitPlan(replanned.data.plan);
  assert.equal(fresh.result.cost, 24);
  assert.deepEqual([fresh.result.actions[0].name, ...fresh.result.actions[0].args.slice(0, 3)], ['Move', 'R1', 'L2', 'L1']);
  const last = events.lastEventId;
  events.close();
  assert.equal(await events.next(), null);

  const again = c.events(s.id, { lastEventId: last - 2 });
  const replayed = [await again.next(10000), await again.next(10000)];
  assert.deepEqual(replayed.map((e) => e.id), [last - 1, last]);
  assert.equal(replayed[1].type, 'replanned');
  await c.postUpdate(s.id, { changes: [{ entity: 'L2', attribute: 'occupied', value: true }] });
  const e = await again.next(10000);
  assert.deepEqual([e.id, e.type], [last + 1, 'update_applied']);
  again.close();
  await c.deleteSession(s.id);
});

test('events: a dropped connection resumes without loss or repeat', async () => {
  const s = await newDwrSession('reconnect-js');
  const events = c.events(s.id, { retryMs: 50 });
  await events.connected;
  const seen = [];
  for (let i = 0; i < 6; i += 1) {
    await c.postUpdate(s.id, { changes: [{ entity: 'L2', attribute: 'occupied', value: i % 2 === 0 }] });
    if (i === 2) {
      seen.push(await events.next(10000));
      events.dropConnection();
    }
  }
  while (seen.length < 6) seen.push(await events.next(10000));
  events.close();
  assert.deepEqual(seen.map((e) => e.data.seq), [1, 2, 3, 4, 5, 6]);
  assert.equal(new Set(seen.map((e) => e.id)).size, 6);
  assert.ok(events.connections >= 2, `connections ${events.connections}`);
  await c.deleteSession(s.id);
});

test('events: the stream ends with closed when the session is deleted; 404 after', async () => {
  const s = await newDwrSession('closing-js');
  const types = [];
  const events = c.events(s.id);
  await events.connected;
  await c.deleteSession(s.id);
  for await (const e of events) types.push(e.type);
  assert.deepEqual(types, ['closed']);
  await assert.rejects(c.events(s.id).next(5000), (e) => e instanceof HatpError && e.status === 404);
});

test('next() times out and keeps the event on its way', async () => {
  const s = await newDwrSession('timeout-js');
  const events = c.events(s.id);
  await events.connected;
  await assert.rejects(events.next(300), (e) => e.name === 'TimeoutError');
  await c.postUpdate(s.id, { changes: [{ entity: 'L2', attribute: 'occupied', value: true }] });
  assert.equal((await events.next(10000)).type, 'update_applied');
  events.close();
  await c.deleteSession(s.id);
});

test('SSE parser: split chunks, CRLF, comments, multi-line data', () => {
  const p = new SseParser();
  assert.deepEqual(p.push(': connected\n\nid: 4\r\nevent: x\r'), []);
  assert.deepEqual(p.push('\ndata: {"a":\ndata: 1}\r\n\r\n'), [{ id: 4, type: 'x', data: { a: 1 } }]);
  assert.deepEqual(p.push('event: closed\ndata: {}\n\n'), [{ id: null, type: 'closed', data: {} }]);
});

test('bearer token: 401 without it, routes and events with it', async () => {
  const secured = await startHatpd(['--no-defaults'], { ...process.env, HATPD_TOKEN: 's3cret' });
  try {
    await assert.rejects(new HatpClient(secured.url).listSessions(), (e) => e.status === 401 && e.code === 'unauthorized');
    const a = new HatpClient(secured.url, { token: 's3cret' });
    assert.deepEqual(await a.listSessions(), []);
    const d = await a.createDomain(COUNTER);
    const s = await a.createSession(d.id);
    const events = a.events(s.id);
    await events.connected;
    await a.postUpdate(s.id, { changes: [{ entity: 'X', attribute: 'n', value: 3 }] });
    assert.equal((await events.next(10000)).type, 'update_applied');
    events.close();
    await assert.rejects(new HatpClient(secured.url).events(s.id).next(5000), (e) => e.status === 401);
  } finally {
    await secured.stop();
  }
});
