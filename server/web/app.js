// The page: sessions, the current plan of the chosen one, live through its event stream.
// Uses the official JavaScript client, which hatpd serves as /hatp.js.
import { HatpClient } from '/hatp.js';
import {
  esc, ganttSvg, treeHtml, scheduleHtml, metricsHtml, socialRulesHtml, divergencesHtml, beliefStepHtml,
  explanationHtml,
} from '/gantt.js';
import { mapSvg } from '/map.js';

const $ = (id) => document.getElementById(id);
const state = {
  client: null,
  sessions: [],
  sessionId: null,
  stream: null,
  job: null, // the plan job shown
  step: 0, // beliefs report step
  highlight: null,
  loadSeq: 0,
  scene: null, // the session's geometric state (GET /v1/sessions/{id}'s `scene`), if it has one
  voxels: [], // its occupied voxels
  hit: null, // the geometry report of the latest geometric invalidation
  mapSeq: 0,
};

function makeClient() {
  const token = localStorage.getItem('hatp-token') || undefined;
  return new HatpClient(location.origin, { token, timeoutMs: 20000 });
}

function describe(e) {
  if (e && e.code) {
    const path = e.details?.path ? ` (at ${e.details.path})` : '';
    return `${e.code}: ${e.serverMessage ?? e.message}${path}`;
  }
  return String(e?.message ?? e);
}

function setLive(status) {
  const el = $('live');
  el.className = `live ${status === 'connected' ? 'on' : status === 'reconnecting' ? 'retry' : 'off'}`;
  el.textContent = status === 'connected' ? 'live' : status === 'reconnecting' ? 'reconnecting…' : 'not following';
}

function banner(text, kind = '') {
  const el = $('banner');
  el.hidden = !text;
  el.textContent = text ?? '';
  el.dataset.kind = kind;
}

async function loadSessions() {
  try {
    state.sessions = await state.client.listSessions();
  } catch (e) {
    $('sessions').innerHTML = `<li class="error">${esc(describe(e))}</li>`;
    return;
  }
  renderSessions();
  const wanted = location.hash.slice(1);
  const pick = state.sessions.find((s) => s.id === wanted) ?? state.sessions.find((s) => s.id === state.sessionId) ?? state.sessions[0];
  if (pick && pick.id !== state.sessionId) await selectSession(pick.id);
  if (!pick) $('session-title').textContent = 'No sessions';
}

function renderSessions() {
  $('sessions').innerHTML = state.sessions.map((s) => `<li data-session="${esc(s.id)}" class="${s.id === state.sessionId ? 'selected' : ''}">`
    + `${esc(s.name)}<span class="sub">${esc(s.id)} · domain ${esc(s.domain)}</span></li>`).join('')
    || '<li class="muted">none</li>';
}

async function selectSession(id) {
  state.stream?.close();
  state.sessionId = id;
  state.job = null;
  state.step = 0;
  state.scene = null;
  state.voxels = [];
  state.hit = null;
  history.replaceState(null, '', `#${id}`);
  $('events').innerHTML = '';
  banner('');
  renderSessions();
  const s = state.sessions.find((x) => x.id === id);
  $('session-title').textContent = s ? `${s.name} (${s.id})` : id;
  render();
  follow(id);
  await loadCurrentPlan();
  await refreshDivergences();
}

async function loadCurrentPlan() {
  const id = state.sessionId;
  const seq = ++state.loadSeq;
  try {
    const s = await state.client.getSession(id);
    if (seq !== state.loadSeq || id !== state.sessionId) return;
    state.scene = s.scene;
    if (s.scene) await loadVoxels();
    if (!$('goal').value && s.current_plan) $('goal').value = s.current_plan.goal;
    if (!s.current_plan) {
      state.job = null;
      $('plan-summary').textContent = 'No plan yet: post a goal.';
      render();
      return;
    }
    await showPlan(s.current_plan.id, s.current_plan, seq);
  } catch (e) {
    $('plan-summary').textContent = describe(e);
  }
}

async function showPlan(planId, current, seq = ++state.loadSeq) {
  const job = await state.client.getPlan(planId);
  if (seq !== state.loadSeq) return;
  state.job = job;
  state.step = 0;
  const r = job.result ?? {};
  const parts = [`plan ${job.id} · version ${job.version}`, `status ${job.status}${r.status ? ` (${r.status})` : ''}`,
    `cost ${r.cost ?? '–'}`];
  if (r.makespan !== undefined) parts.push(`makespan ${r.makespan}`);
  if (r.penalty) parts.push(`social penalty ${r.penalty}`);
  // The optimality gap: how much cheaper than this plan the optimum can be at most.
  const lb = r.stats?.lower_bound;
  if (typeof lb === 'number' && typeof r.cost === 'number')
    parts.push(r.cost - lb > 1e-9 ? `lower bound ${lb} (gap ${r.cost - lb})` : `lower bound ${lb} (proven)`);
  parts.push(`${(r.actions ?? []).length} actions`);
  if (current) parts.push(`${current.actions_done} done`);
  if (job.replaces) parts.push(`replaces ${job.replaces}`);
  $('plan-summary').textContent = parts.join(' · ');
  if (current?.invalid) banner(`Plan ${job.id} is invalid: waiting for a new plan.`, 'warn');
  render();
}

function render() {
  const job = state.job;
  const r = job?.result;
  renderMap();
  const gantt = $('gantt');
  gantt.dataset.plan = job?.id ?? '';
  gantt.dataset.version = job?.version ?? '';
  if (!r || !(r.actions ?? []).length) {
    gantt.innerHTML = `<p class="muted">${job ? `Plan ${esc(job.id)}: ${esc(r?.status ?? job.status)}, no actions.` : 'No plan yet.'}</p>`
      + explanationHtml(r?.explanation);
    for (const id of ['tree', 'schedule', 'metrics', 'social', 'beliefs-step']) $(id).innerHTML = '';
    return;
  }
  const width = Math.max(640, gantt.clientWidth - 2);
  gantt.innerHTML = ganttSvg(r, { width, highlight: state.highlight });
  $('tree').innerHTML = treeHtml(r);
  $('schedule').innerHTML = scheduleHtml(r);
  $('metrics').innerHTML = metricsHtml(r) + (r.makespan !== undefined ? `<p>Makespan ${esc(r.makespan)}</p>` : '');
  $('social').innerHTML = socialRulesHtml(r);
  renderBeliefStep();
}

async function loadVoxels() {
  const id = state.sessionId;
  const seq = ++state.mapSeq;
  try {
    const o = await state.client.getOccupancy(id);
    if (seq === state.mapSeq && id === state.sessionId) state.voxels = o.voxels;
  } catch (e) {
    state.voxels = [];
  }
}

// The scene and its voxels again (after a scene or occupancy update, an executed action).
async function refreshMap() {
  const id = state.sessionId;
  try {
    const s = await state.client.getSession(id);
    if (id !== state.sessionId) return;
    state.scene = s.scene;
    if (s.scene) await loadVoxels();
  } catch (e) {
    return;
  }
  renderMap();
}

function renderMap() {
  const section = $('map-section');
  const map = $('map');
  section.hidden = !state.scene;
  if (!state.scene) return;
  const width = Math.max(480, Math.min(900, map.clientWidth - 2 || 640));
  map.innerHTML = mapSvg(state.scene, state.voxels, state.job?.result, state.hit, { width });
  map.dataset.plan = state.job?.id ?? '';
  map.dataset.voxels = String(state.voxels.length);
  map.dataset.hit = state.hit ? 'yes' : '';
}

function renderBeliefStep() {
  const r = state.job?.result;
  const steps = r?.beliefs?.steps ?? [];
  if (!steps.length) {
    $('beliefs-step').innerHTML = r?.beliefs ? '' : '<p class="muted">No beliefs report in this plan.</p>';
    return;
  }
  const sync = r.beliefs.sync_actions ?? [];
  $('beliefs-step').innerHTML = `<p>Belief synchronisations: ${sync.length ? sync.map((i) => `#${i}`).join(', ') : 'none'}</p>`
    + `<label>step <input id="step" type="range" min="0" max="${steps.length - 1}" value="${state.step}"></label>`
    + `<div id="step-view">${beliefStepHtml(r, state.step)}</div>`;
  $('step').addEventListener('input', (ev) => {
    state.step = Number(ev.target.value);
    $('step-view').innerHTML = beliefStepHtml(r, state.step);
  });
}

async function refreshDivergences() {
  if (!state.sessionId) return;
  try {
    const d = await state.client.getDivergences(state.sessionId);
    $('divergences').innerHTML = divergencesHtml(d, 'Now, in the session');
  } catch (e) {
    $('divergences').innerHTML = `<p class="error">${esc(describe(e))}</p>`;
  }
}

function logEvent(e) {
  const li = document.createElement('li');
  li.dataset.type = e.type;
  const data = e.data && typeof e.data === 'object' ? JSON.stringify(e.data) : String(e.data ?? '');
  li.innerHTML = `<span class="type">${esc(e.type)}</span> ${esc(data.length > 160 ? `${data.slice(0, 160)}…` : data)}`;
  const list = $('events');
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

async function follow(id) {
  const stream = state.client.events(id, { retryMs: 1000, onStatus: (s) => { if (state.stream === stream) setLive(s); } });
  state.stream = stream;
  try {
    for (;;) {
      const e = await stream.next();
      if (!e || state.stream !== stream) break;
      logEvent(e);
      await onEvent(e);
    }
  } catch (e) {
    if (state.stream === stream) banner(`Event stream: ${describe(e)}`, 'error');
  }
}

async function onEvent(e) {
  const d = e.data ?? {};
  switch (e.type) {
    case 'plan_found':
    case 'replanned':
      if (e.type === 'replanned') banner(`Replanned: ${d.plan} replaces ${d.replaces} (version ${d.version}).`, 'info');
      else if (!$('banner').hidden && $('banner').dataset.kind === 'warn') banner('');
      await loadCurrentPlan();
      break;
    case 'plan_invalidated':
      banner(`Plan ${d.plan} invalidated: ${d.reason}. Replanning…`, 'warn');
      $('gantt').classList.add('stale');
      if (d.geometry) {
        state.hit = d.geometry;
        renderMap();
      }
      break;
    case 'plan_failed':
      banner(`Plan ${d.plan} failed: ${d.result_status ?? 'no plan'}.${d.why ? ` Why: ${d.why}` : ''}`, 'error');
      break;
    case 'replan_failed':
      banner(`Replanning failed: ${d.reason}`, 'error');
      break;
    case 'update_applied':
      await refreshDivergences();
      if (state.scene && (d.scene || d.occupancy || d.action_status?.geometry)) await refreshMap();
      break;
    case 'closed':
      banner('The session was deleted.', 'error');
      state.sessionId = null;
      await loadSessions();
      break;
    default:
  }
  if (e.type === 'plan_found' || e.type === 'replanned') $('gantt').classList.remove('stale');
}

async function submitGoal(ev) {
  ev.preventDefault();
  if (!state.sessionId) return;
  const status = $('goal-status');
  status.className = 'muted';
  try {
    const options = { mode: $('mode').value };
    if ($('belief-aware').checked) options.belief_aware = true;
    // A what-if plan unless the user chooses to make it the session's (issue 18).
    if (!$('adopt').checked) options.adopt = false;
    const job = await state.client.requestPlan(state.sessionId, $('goal').value, options);
    status.textContent = `${job.id} queued…`;
    const done = await state.client.waitPlan(job.id, 130000);
    // Drawn first, then the status: whoever reads "succeeded" finds this plan in the chart.
    await showPlan(done.id);
    status.textContent = `${done.id}: ${done.status}${done.result?.status ? ` (${done.result.status})` : ''}`;
    if (done.status !== 'succeeded') status.className = 'error';
  } catch (e) {
    status.className = 'error';
    status.textContent = describe(e);
  }
}

async function submitUpdate(ev) {
  ev.preventDefault();
  if (!state.sessionId) return;
  const status = $('update-status');
  status.className = 'muted';
  let body;
  try {
    body = JSON.parse($('update').value);
  } catch (e) {
    status.className = 'error';
    status.textContent = `not JSON: ${e.message}`;
    return;
  }
  try {
    const r = await state.client.postUpdate(state.sessionId, body);
    status.textContent = r.applied ? `applied, seq ${r.seq}` : `not applied: ${r.reason}`;
  } catch (e) {
    status.className = 'error';
    status.textContent = describe(e);
  }
}

function hover(ev) {
  const el = ev.target.closest('[data-action]');
  const id = el ? Number(el.dataset.action) : null;
  if (id === state.highlight) return;
  state.highlight = id;
  document.querySelectorAll('#gantt .bar.hl').forEach((b) => b.classList.remove('hl'));
  if (id !== null) document.querySelectorAll(`#gantt .bar[data-action="${id}"]`).forEach((b) => b.classList.add('hl'));
}

function init() {
  state.client = makeClient();
  $('token').value = localStorage.getItem('hatp-token') ?? '';
  $('token').addEventListener('change', () => {
    localStorage.setItem('hatp-token', $('token').value);
    state.client = makeClient();
    state.sessionId = null;
    loadSessions();
  });
  $('refresh').addEventListener('click', () => loadSessions());
  $('sessions').addEventListener('click', (ev) => {
    const li = ev.target.closest('[data-session]');
    if (li) selectSession(li.dataset.session);
  });
  $('goal-form').addEventListener('submit', submitGoal);
  $('update-form').addEventListener('submit', submitUpdate);
  for (const id of ['schedule', 'tree']) $(id).addEventListener('mouseover', hover);
  let resize = null;
  window.addEventListener('resize', () => { clearTimeout(resize); resize = setTimeout(render, 150); });
  loadSessions();
}

init();
