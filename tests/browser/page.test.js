// The page hatpd serves at /, in Debian's Chromium driven by playwright-core (never a browser
// download). HATPD=path/to/hatpd SCREENSHOT_DIR=dir node --test page.test.js
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import { startHatpd } from '../../clients/js/test/hatpd.js';
import { HatpClient } from '../../clients/js/src/hatp.js';

const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';
const SHOTS = process.env.SCREENSHOT_DIR ?? process.cwd();
const DWR_GOAL = 'Transport(C1,P21); Transport(C2,P22)';
const MOVE_R1 = {
  source: 'browser-test',
  changes: [
    { entity: 'R1', attribute: 'at', value: 'L2' },
    { entity: 'L1', attribute: 'occupied', value: false },
    { entity: 'L2', attribute: 'occupied', value: true },
  ],
};

const noChromium = !existsSync(CHROMIUM);
let chromium;
if (!noChromium) {
  try {
    ({ chromium } = await import('playwright-core'));
  } catch (e) {
    throw new Error(`playwright-core is not installed: run 'npm ci' in tests/browser (scripts/setup.sh test does) (${e.message})`);
  }
}

let server;
let browser;
let page;
const foreign = [];
const pageErrors = [];

before(async () => {
  if (noChromium) return;
  server = await startHatpd();
  browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: ['--no-sandbox', '--disable-gpu'] });
  page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on('request', (r) => { if (!r.url().startsWith(server.url) && !r.url().startsWith('data:')) foreign.push(r.url()); });
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
});

after(async () => {
  await browser?.close();
  await server?.stop();
});

const skip = noChromium ? `${CHROMIUM} is absent (apt-get install chromium)` : false;

// Tests after the first reuse its page; run alone, they open it.
async function ensureLoaded() {
  if (!page.url().startsWith(server.url)) {
    await page.goto(`${server.url}/`);
    await page.waitForSelector('#sessions li[data-session]');
  }
}

// The goal form's plan, once its status matches `done` and the chart shows that very plan (the
// status names it: "p12: succeeded (optimal)"); its id.
async function planShownAfterGoal(done) {
  const handle = await page.waitForFunction((source) => {
    const m = /^(p\d+): (\w+)/.exec(document.querySelector('#goal-status').textContent);
    if (!m || !new RegExp(source).test(m[2])) return null;
    return document.querySelector('#gantt').dataset.plan === m[1] ? m[1] : null;
  }, done.source, { timeout: 30000 });
  return handle.jsonValue();
}

async function laneAgents() {
  return page.$$eval('#gantt g.lane', (lanes) => lanes.map((l) => l.dataset.agent));
}

test('the page shows the DWR streams, follows the events and redraws on replan', { skip }, async () => {
  mkdirSync(SHOTS, { recursive: true });
  const api = new HatpClient(server.url);
  const dwr = await api.findSession('dwr');

  await page.goto(`${server.url}/#${dwr.id}`);
  await page.waitForSelector(`#sessions li[data-session="${dwr.id}"].selected`);
  const listed = await page.$$eval('#sessions li', (lis) => lis.map((li) => li.textContent));
  assert.ok(listed.some((t) => t.startsWith('dwr')) && listed.some((t) => t.startsWith('cleantable')), listed.join(' | '));
  await page.waitForSelector('#live.on');
  await page.evaluate(() => { window.notReloaded = true; });

  // Post the goal with the form, as the session's plan ("execute it"): updates replan it.
  await page.fill('#goal', DWR_GOAL);
  await page.check('#adopt');
  await page.click('#plan-button');
  const first = await planShownAfterGoal(/succeeded/);
  const job = await api.getPlan(first);
  assert.equal(job.status, 'succeeded');
  assert.deepEqual((await laneAgents()).sort(), Object.keys(job.result.streams).sort());
  assert.deepEqual((await laneAgents()).sort(), ['K1', 'K2', 'R1']);
  // One bar per (agent, action) of the streams, placed by the schedule.
  const bars = await page.$$eval('#gantt g.lane[data-agent="R1"] g.bar', (gs) => gs.map((g) => Number(g.dataset.action)));
  assert.deepEqual(bars, job.result.streams.R1);
  const totalBars = await page.$$eval('#gantt g.bar', (gs) => gs.length);
  assert.equal(totalBars, Object.values(job.result.streams).reduce((n, s) => n + s.length, 0));
  const arrows = await page.$$eval('#gantt path.link', (ps) => ps.length);
  assert.ok(arrows > 0, 'no arrow between streams');
  assert.equal(await page.$$eval('.schedule tbody tr', (rs) => rs.length), job.result.actions.length);
  assert.equal(await page.$$eval('.metrics tbody tr', (rs) => rs.length), 3);
  assert.ok((await page.$$eval('ul.tree li.leaf', (ls) => ls.length)) === job.result.actions.length);
  await page.screenshot({ path: join(SHOTS, 'page-plan.png'), fullPage: true });

  // An update from the page's form breaks the plan; the replan arrives through the events.
  await page.click('#update-box summary');
  await page.fill('#update', JSON.stringify(MOVE_R1));
  await page.click('#update-button');
  await page.waitForFunction((p) => {
    const g = document.querySelector('#gantt');
    return g.dataset.plan && g.dataset.plan !== p && !g.classList.contains('stale');
  }, first, { timeout: 30000 });
  assert.equal(await page.evaluate(() => window.notReloaded), true, 'the page was reloaded');
  const second = await page.$eval('#gantt', (g) => g.dataset.plan);
  const replan = await api.getPlan(second);
  assert.equal(replan.replaces, first);
  assert.match(await page.textContent('#banner'), new RegExp(`Replanned: ${second} replaces ${first}`));
  const types = await page.$$eval('#events li', (lis) => lis.map((li) => li.dataset.type));
  for (const t of ['update_applied', 'plan_invalidated', 'replanned']) assert.ok(types.includes(t), `no ${t} in ${types}`);
  // The new chart: R1's stream starts by coming back to L1.
  const r1 = await page.$$eval('#gantt g.lane[data-agent="R1"] g.bar', (gs) => gs.map((g) => Number(g.dataset.action)));
  assert.deepEqual(r1, replan.result.streams.R1);
  assert.match(await page.$eval(`#gantt g.lane[data-agent="R1"] g.bar[data-action="${r1[0]}"] title`, (t) => t.textContent), /Move\(R1, L2, L1/);
  assert.match(await page.textContent('#plan-summary'), new RegExp(`cost ${replan.result.cost}`));
  // The optimality gap next to the cost: the replan's lower bound, as the result says.
  assert.equal(typeof replan.result.stats.lower_bound, 'number');
  assert.match(await page.textContent('#plan-summary'), new RegExp(`lower bound ${replan.result.stats.lower_bound} \\((proven|gap )`));
  await page.screenshot({ path: join(SHOTS, 'page-replanned.png'), fullPage: true });
});

test('social rule scores of the clean-table plan', { skip }, async () => {
  const api = new HatpClient(server.url);
  await ensureLoaded();
  const ct = await api.findSession('cleantable');
  await page.click(`#sessions li[data-session="${ct.id}"]`);
  await page.waitForSelector(`#sessions li[data-session="${ct.id}"].selected`);
  await page.fill('#goal', 'CleanTable(TABLE1)');
  await page.selectOption('#mode', 'first');
  await page.uncheck('#adopt');  // a what-if plan: shown, but not the session's plan
  const before = (await api.getSession(ct.id)).current_plan?.id ?? null;
  await page.click('#plan-button');
  const planId = await planShownAfterGoal(/succeeded/);
  const job = await api.getPlan(planId);
  assert.equal(job.session, ct.id);
  assert.equal(job.options.adopt, false);
  assert.equal((await api.getSession(ct.id)).current_plan?.id ?? null, before);
  assert.deepEqual((await laneAgents()).sort(), Object.keys(job.result.streams).sort());
  const rules = job.result.social_rules?.rules ?? [];
  const shown = await page.$$eval('#social tr[data-rule]', (rs) => rs.map((r) => r.dataset.rule));
  assert.deepEqual(shown, rules.map((r) => r.name));
  await page.screenshot({ path: join(SHOTS, 'page-cleantable.png'), fullPage: true });
});

test('belief-aware plan: the inform action highlighted, divergences per step', { skip }, async (t) => {
  const api = new HatpClient(server.url);
  const source = readFileSync(new URL('../../examples/beliefs/sally_anne.hatp', import.meta.url), 'utf8');
  const d = await api.createDomain(source, 'sally_anne');
  const s = await api.createSession(d.id, { name: 'sally-anne' });
  await ensureLoaded();
  await page.click('#refresh');
  await page.click(`#sessions li[data-session="${s.id}"]`);
  await page.waitForSelector(`#sessions li[data-session="${s.id}"].selected`);
  await page.waitForSelector('#live.on');
  await page.fill('#goal', 'SallyAnne(SALLY, ROBOT, MARBLE, BOX)');
  await page.selectOption('#mode', 'optimal');
  await page.check('#belief-aware');
  await page.click('#plan-button');
  const planId = await planShownAfterGoal(/succeeded|failed/);
  const job = await api.getPlan(planId);
  assert.equal(job.session, s.id);
  if (!job.result.beliefs) {
    t.skip('this hatpd does not report beliefs yet');
    return;
  }
  const sync = job.result.beliefs.sync_actions;
  assert.ok(sync.length > 0, 'no belief synchronisation in the plan');
  const shownSync = await page.$$eval('#gantt g.bar.sync', (gs) => [...new Set(gs.map((g) => Number(g.dataset.action)))]);
  assert.deepEqual(shownSync.sort(), [...sync].sort());
  assert.deepEqual(await page.$$eval('.schedule tr.sync', (rs) => rs.map((r) => Number(r.dataset.action))), sync);
  // The step where Sally's false belief is largest: after the robot moved the marble.
  const steps = job.result.beliefs.steps;
  const k = steps.findIndex((st) => Object.values(st.divergences).some((l) => l.length));
  assert.ok(k >= 0, 'no divergence in the beliefs report');
  await page.$eval('#step', (el, v) => { el.value = String(v); el.dispatchEvent(new Event('input')); }, k);
  const [agent, list] = Object.entries(steps[k].divergences).find(([, l]) => l.length);
  const rows = await page.$$eval(`#step-view .divergence[data-agent="${agent}"] tbody tr`, (rs) => rs.map((r) => r.cells[0].textContent));
  assert.deepEqual(rows, list.map((x) => `${x.entity}.${x.attribute}`));
  await page.screenshot({ path: join(SHOTS, 'page-beliefs.png'), fullPage: true });
});

// Geonav with both corridors open: the plan drives north; a wall of points across the north
// corridor (a lidar's cloud) breaks it; the map shows the voxels, the broken path's voxels, and
// then the replanned path round the south.
function wallCloud() {
  const flat = [];
  for (let i = 0; i <= 48; i += 1) for (let k = 0; k <= 30; k += 1) flat.push(5.6, 1.0 + 0.05 * i, 0.05 * k);
  return { type: 'cloud', origin: [4.0, 2.3, 1.2], points: Buffer.from(new Float32Array(flat).buffer).toString('base64') };
}

test('the map: scene, voxels by height, base paths, the obstacle that broke the plan', { skip }, async () => {
  const api = new HatpClient(server.url);
  const read = (f) => readFileSync(new URL(`../../examples/geonav/${f}`, import.meta.url), 'utf8');
  const scene = JSON.parse(read('scene.json'));
  delete scene.$schema;
  delete scene.occupancy.boxes;
  const d = await api.createDomain(read('geonav.hatp'), 'geonav');
  const s = await api.createSession(d.id, { name: 'geonav', state: read('problem.hatp'), scene });
  const job = await api.requestPlan(s.id, 'Reach(L3)', { mode: 'optimal' });
  const first = await api.waitPlan(job.id, 60000);
  assert.equal(first.status, 'succeeded');
  await ensureLoaded();
  await page.click('#refresh');
  await page.click(`#sessions li[data-session="${s.id}"]`);
  await page.waitForSelector(`#sessions li[data-session="${s.id}"].selected`);
  await page.waitForSelector('#live.on');
  await page.waitForFunction((p) => document.querySelector('#map')?.dataset.plan === p, first.id, { timeout: 30000 });
  assert.equal(await page.$eval('#map-section', (e) => e.hidden), false);
  assert.deepEqual(await page.$$eval('#map g.furniture', (gs) => gs.map((g) => g.dataset.body)), ['warehouse']);
  assert.deepEqual((await page.$$eval('#map g.agent', (gs) => gs.map((g) => g.dataset.agent))).sort(), ['R1', 'R2']);
  assert.equal(await page.$$eval('#map rect.voxel', (rs) => rs.length), 0);
  const pathsBefore = await page.$$eval('#map polyline.path[data-agent="R1"]', (ps) => ps.length);
  assert.equal(pathsBefore, 2); // L1 -> WA -> L3
  await page.screenshot({ path: join(SHOTS, 'page-map.png'), fullPage: true });

  // The cloud: voxels appear, the plan is invalidated, the voxels that broke it are outlined.
  // (and a low crate west of L1: another colour)
  const crate = { type: 'occupied', min: [-1.0, 1.0, 0.0], max: [-0.5, 1.5, 0.3] };
  const r = await api.postUpdate(s.id, { source: 'browser-test', occupancy: [wallCloud(), crate] });
  assert.equal(r.applied, true);
  await page.waitForFunction(() => document.querySelector('#map')?.dataset.hit === 'yes', null, { timeout: 30000 });
  assert.ok(await page.$$eval('#map rect.hit-voxel', (rs) => rs.length) > 0);
  // The replan: the map draws the new plan's path, round the south.
  await page.waitForFunction((p) => {
    const m = document.querySelector('#map');
    return m.dataset.plan && m.dataset.plan !== p && Number(m.dataset.voxels) > 0;
  }, first.id, { timeout: 30000 });
  const second = await page.$eval('#map', (m) => m.dataset.plan);
  const replan = await api.getPlan(second);
  assert.equal(replan.replaces, first.id);
  const voxelsShown = await page.$$eval('#map rect.voxel', (rs) => rs.map((x) => Number(x.dataset.z)));
  assert.ok(voxelsShown.length > 10, `${voxelsShown.length} voxels drawn`);
  assert.ok(Math.max(...voxelsShown) > 1.0, 'the wall is 1.5 m high');
  const fills = await page.$$eval('#map rect.voxel', (rs) => new Set(rs.map((x) => x.getAttribute('fill'))).size);
  assert.ok(fills > 1, 'one colour for every height');
  assert.ok(Math.min(...voxelsShown) < 0.4, 'the crate is low');
  // y grows downwards on the screen: south of the warehouse is below its bottom edge.
  const south = await page.$eval('#map g.furniture[data-body="warehouse"] rect', (rect) => rect.getBoundingClientRect().bottom);
  const lowest = await page.$$eval('#map polyline.path[data-agent="R1"]', (ps) => Math.max(...ps.map((p) => p.getBoundingClientRect().bottom)));
  assert.ok(lowest > south, `the path (bottom ${lowest}) passes south of the warehouse (${south})`);
  await page.screenshot({ path: join(SHOTS, 'page-map-replanned.png'), fullPage: true });
});

test('no plan: the page says where the search failed deepest', { skip }, async () => {
  const api = new HatpClient(server.url);
  await ensureLoaded();
  const dwr = await api.findSession('dwr');
  await page.click(`#sessions li[data-session="${dwr.id}"]`);
  await page.waitForSelector(`#sessions li[data-session="${dwr.id}"].selected`);
  // K1 holds nothing: it cannot put C1 down anywhere.
  await page.fill('#goal', 'Put(K1,C1,P21)');
  await page.selectOption('#mode', 'optimal');
  await page.uncheck('#belief-aware');
  await page.uncheck('#adopt');
  await page.click('#plan-button');
  const planId = await planShownAfterGoal(/failed/);
  const job = await api.getPlan(planId);
  assert.equal(job.result.status, 'no_plan');
  const e = job.result.explanation;
  assert.equal(e.kind, 'action_precondition');
  await page.waitForSelector('#gantt #explanation');
  assert.equal(await page.$eval('#explanation', (el) => el.dataset.kind), 'action_precondition');
  assert.equal(await page.textContent('#explanation .message'), e.message);
  assert.equal(await page.textContent('#explanation tr[data-field="condition"] td'), 'K.holding == C');
  assert.equal(await page.textContent('#explanation tr[data-field="location"] td'), e.location);
  assert.match(e.location, /:\d+:7$/);
  assert.equal(await page.textContent('#explanation tr[data-field="action"] td'), 'Put(K1, C1, P21)');
  await page.screenshot({ path: join(SHOTS, 'page-no-plan.png'), fullPage: true });
});

test('no request left the server, no script error', { skip }, () => {
  assert.deepEqual(foreign, []);
  assert.deepEqual(pageErrors, []);
});
