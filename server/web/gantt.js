// Rendering of a plan result (docs/api.md, "plans") into HTML/SVG text: the Gantt chart of the
// agents' streams, the decomposition tree and the tables. Pure functions of the JSON, so that
// they can run anywhere; app.js puts their output in the page.

export function esc(value) {
  return String(value ?? '').replace(/[&<>"']/g, (c) => ({
    '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;',
  })[c]);
}

export function fmt(x, digits = 2) {
  if (x === null || x === undefined) return '–';
  if (typeof x !== 'number') return esc(x);
  return Number.isInteger(x) ? String(x) : x.toFixed(digits).replace(/\.?0+$/, '');
}

export function actionText(a) {
  return `${a.name}(${(a.args ?? []).join(', ')})`;
}

// Action ids marked as belief synchronisation (inform) actions, by the action itself or by the
// beliefs report.
export function syncActionIds(result) {
  const ids = new Set(result?.beliefs?.sync_actions ?? []);
  for (const a of result?.actions ?? []) if (a.belief_sync) ids.add(a.id);
  return ids;
}

export function blockedActionIds(result) {
  return new Set((result?.beliefs?.blocked ?? []).map((b) => b.action));
}

function hue(name) {
  let h = 0;
  for (const ch of name) h = (h * 31 + ch.charCodeAt(0)) % 360;
  return (h * 47) % 360;
}

// Lanes: the agents that act (streams), then one lane for actions without an agent.
export function lanesOf(result) {
  const streams = result.streams ?? {};
  const lanes = Object.keys(streams).map((agent) => ({ agent, actions: streams[agent] }));
  const placed = new Set(lanes.flatMap((l) => l.actions));
  const rest = (result.actions ?? []).map((a) => a.id).filter((id) => !placed.has(id));
  if (rest.length) lanes.push({ agent: null, actions: rest });
  return lanes;
}

// Start and end of each action: the schedule, or (no team view) one unit per action in order.
export function timesOf(result) {
  const times = new Map();
  if (Array.isArray(result.schedule) && result.schedule.length) {
    for (const s of result.schedule) times.set(s.id, { start: s.start, end: s.end });
  } else {
    let t = 0;
    for (const a of result.actions ?? []) {
      const d = Math.max(0, a.duration ?? 1);
      times.set(a.id, { start: t, end: t + d });
      t += d;
    }
  }
  return times;
}

// Arrows between lanes: the causal links where one agent's stream waits for another's action
// (`synchronises`, or `cross_stream`: the two actions share no agent). From the end of `from`
// in a lane of its agents to the start of `to` in the lane of the agent that waits.
export function arrowsOf(result) {
  const actions = result.actions ?? [];
  const seen = new Map();
  for (const link of result.links ?? []) {
    if (!link.synchronises && !link.cross_stream) continue;
    const from = actions[link.from];
    const to = actions[link.to];
    if (!from || !to) continue;
    const fromAgents = from.agents ?? [];
    const toAgents = to.agents ?? [];
    const waiting = toAgents.filter((a) => !fromAgents.includes(a));
    if (!waiting.length) continue;
    const source = fromAgents.find((a) => !toAgents.includes(a)) ?? fromAgents[0] ?? null;
    for (const target of waiting) {
      const key = `${link.from}>${link.to}>${target}`;
      const arrow = seen.get(key);
      if (arrow) arrow.causes.push(link.attribute);
      else seen.set(key, { from: link.from, to: link.to, fromAgent: source, toAgent: target, causes: [link.attribute], kind: link.kind });
    }
  }
  return [...seen.values()];
}

/** The Gantt chart as SVG text. `width` is the drawing width in pixels. */
export function ganttSvg(result, { width = 900, highlight = null } = {}) {
  const actions = result.actions ?? [];
  const lanes = lanesOf(result);
  const times = timesOf(result);
  const sync = syncActionIds(result);
  const blocked = blockedActionIds(result);
  const makespan = Math.max(1e-9, result.makespan ?? Math.max(0, ...[...times.values()].map((t) => t.end)));
  const labelW = 70;
  const laneH = 46;
  const barH = 30;
  const top = 26;
  const right = 16;
  const plotW = Math.max(200, width - labelW - right);
  const x = (t) => labelW + (t / makespan) * plotW;
  const laneY = new Map(lanes.map((l, i) => [l.agent, top + i * laneH]));
  const height = top + lanes.length * laneH + 8;
  const out = [];
  out.push(`<svg xmlns="http://www.w3.org/2000/svg" id="gantt-svg" class="gantt" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}" role="img" aria-label="Gantt chart of the agents' streams">`);
  out.push('<defs><marker id="arrowhead" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" class="arrowhead"/></marker>'
    + '<pattern id="sync-hatch" width="6" height="6" patternUnits="userSpaceOnUse" patternTransform="rotate(45)"><rect width="6" height="6" class="sync-bg"/><line x1="0" y1="0" x2="0" y2="6" class="sync-line"/></pattern></defs>');
  // Time axis.
  const step = niceStep(makespan, plotW / 70);
  out.push('<g class="axis">');
  for (let t = 0; t <= makespan + 1e-9; t += step) {
    out.push(`<line x1="${x(t)}" y1="${top - 6}" x2="${x(t)}" y2="${height - 8}" class="grid"/>`);
    out.push(`<text x="${x(t)}" y="${top - 10}" class="tick">${fmt(t)}</text>`);
  }
  out.push('</g>');
  // Lanes and bars.
  lanes.forEach((lane, i) => {
    const y = top + i * laneH;
    const name = lane.agent ?? '(none)';
    out.push(`<g class="lane" data-agent="${esc(name)}">`);
    out.push(`<rect x="0" y="${y}" width="${width}" height="${laneH}" class="lane-bg ${i % 2 ? 'odd' : 'even'}"/>`);
    out.push(`<text x="8" y="${y + laneH / 2 + 5}" class="lane-label">${esc(name)}</text>`);
    for (const id of lane.actions) {
      const a = actions[id];
      const t = times.get(id);
      if (!a || !t) continue;
      const x0 = x(t.start);
      const w = Math.max(3, x(t.end) - x0);
      const by = y + (laneH - barH) / 2;
      const classes = ['bar'];
      if (sync.has(id)) classes.push('sync');
      if (blocked.has(id)) classes.push('blocked');
      if ((a.agents ?? []).length > 1) classes.push('joint');
      if (highlight !== null && highlight === id) classes.push('hl');
      const fill = sync.has(id) ? 'url(#sync-hatch)' : `hsl(${hue(a.name)} 55% 80%)`;
      const title = `#${id} ${actionText(a)}\n${fmt(t.start)} → ${fmt(t.end)}, cost ${fmt(a.cost)}`
        + `${(a.agents ?? []).length > 1 ? `\njoint: ${a.agents.join(', ')}` : ''}`
        + `${sync.has(id) ? '\nbelief synchronisation' : ''}${blocked.has(id) ? '\nblocked: the actor believes otherwise' : ''}`;
      out.push(`<g class="${classes.join(' ')}" data-action="${id}"><title>${esc(title)}</title>`
        + `<rect x="${x0}" y="${by}" width="${w}" height="${barH}" rx="4" fill="${fill}"/>`);
      const label = fitLabel(a, lane.agent, w);
      if (label) out.push(`<text x="${x0 + 5}" y="${by + barH / 2 + 4}" class="bar-label">${esc(label)}</text>`);
      out.push('</g>');
    }
    out.push('</g>');
  });
  // Arrows for the synchronisations between streams.
  out.push('<g class="links">');
  for (const arrow of arrowsOf(result)) {
    const tf = times.get(arrow.from);
    const tt = times.get(arrow.to);
    if (!tf || !tt || !laneY.has(arrow.fromAgent) || !laneY.has(arrow.toAgent)) continue;
    const fy = laneY.get(arrow.fromAgent) + laneH / 2;
    const ty = laneY.get(arrow.toAgent) + laneH / 2;
    const x1 = x(tf.end);
    const x2 = x(tt.start);
    const y1 = fy + (ty > fy ? barH / 2 : -barH / 2);
    const y2 = ty + (ty > fy ? -barH / 2 : barH / 2);
    const mid = (y1 + y2) / 2;
    // An observation arrow keeps who sees what: the belief reasoning relied on this order.
    const observation = arrow.kind === 'observation';
    const why = observation ? `observation: ${arrow.causes.join(', ')} decides who sees it` : arrow.causes.join(', ');
    out.push(`<path class="link${observation ? ' observation' : ''}" data-from="${arrow.from}" data-to="${arrow.to}" data-kind="${esc(arrow.kind ?? '')}" d="M${x1},${y1} C${x1},${mid} ${x2},${mid} ${x2},${y2}" marker-end="url(#arrowhead)">`
      + `<title>${esc(`${arrow.toAgent} waits for #${arrow.from} (${why})`)}</title></path>`);
  }
  out.push('</g></svg>');
  return out.join('');
}

function fitLabel(a, laneAgent, w) {
  const args = (a.args ?? []).filter((x) => x !== laneAgent);
  for (const text of [`${a.name}(${args.join(',')})`, a.name, a.name.slice(0, 3)]) {
    if (text.length * 6.6 + 8 <= w) return text;
  }
  return '';
}

function niceStep(span, maxTicks) {
  const raw = span / Math.max(1, maxTicks);
  const p = 10 ** Math.floor(Math.log10(raw || 1));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return Math.max(m * p, 1e-9);
  return 10 * p;
}

/** The decomposition tree as nested lists; leaves name their action. */
export function treeHtml(result) {
  const tree = result.tree ?? { roots: [], nodes: [] };
  const nodes = new Map((tree.nodes ?? []).map((n) => [n.id, n]));
  const sync = syncActionIds(result);
  const render = (id, depth) => {
    const n = nodes.get(id);
    if (!n) return '';
    const label = `${esc(n.task)}(${esc((n.args ?? []).join(', '))})`;
    if (n.action !== undefined) {
      return `<li class="leaf${sync.has(n.action) ? ' sync' : ''}" data-action="${n.action}"><span class="aid">#${n.action}</span> ${label}</li>`;
    }
    const method = n.method ? ` <span class="method">${esc(n.method)}${n.method_index !== undefined ? ` [${n.method_index}]` : ''}</span>` : '';
    const kids = (n.children ?? []).map((c) => render(c, depth + 1)).join('');
    return `<li class="task"><details${depth < 2 ? ' open' : ''}><summary>${label}${method}</summary><ul>${kids}</ul></details></li>`;
  };
  return `<ul class="tree">${(tree.roots ?? []).map((r) => render(r, 0)).join('')}</ul>`;
}

export function scheduleHtml(result) {
  const times = timesOf(result);
  const sync = syncActionIds(result);
  const blocked = blockedActionIds(result);
  const rows = (result.actions ?? []).map((a) => {
    const t = times.get(a.id) ?? {};
    const cls = [sync.has(a.id) ? 'sync' : '', blocked.has(a.id) ? 'blocked' : ''].join(' ').trim();
    const note = [sync.has(a.id) ? 'belief sync' : '', a.inserted ? 'inserted' : '', blocked.has(a.id) ? 'blocked' : ''].filter(Boolean).join(', ');
    return `<tr data-action="${a.id}"${cls ? ` class="${cls}"` : ''}><td>${a.id}</td><td>${esc(actionText(a))}</td><td>${esc((a.agents ?? []).join(', '))}</td>`
      + `<td class="num">${fmt(t.start)}</td><td class="num">${fmt(t.end)}</td><td class="num">${fmt(a.cost)}</td><td>${esc(note)}</td></tr>`;
  });
  return '<table class="schedule"><thead><tr><th>#</th><th>action</th><th>agents</th><th>start</th><th>end</th><th>cost</th><th></th></tr></thead>'
    + `<tbody>${rows.join('')}</tbody></table>`;
}

export function metricsHtml(result) {
  const m = result.metrics ?? {};
  const agents = Object.keys(m);
  if (!agents.length) return '<p class="muted">No per-agent metrics in this result.</p>';
  const rows = agents.map((a) => {
    const v = m[a];
    return `<tr data-agent="${esc(a)}"><td>${esc(a)}</td><td class="num">${fmt(v.busy)}</td><td class="num">${fmt(v.idle)}</td>`
      + `<td class="num">${fmt(v.waiting_on_others)}</td><td class="num">${fmt(v.start)}</td><td class="num">${fmt(v.end)}</td><td class="num">${fmt(v.effort)}</td></tr>`;
  });
  return '<table class="metrics"><thead><tr><th>agent</th><th>busy</th><th>idle</th><th>waiting on others</th><th>start</th><th>end</th><th>effort</th></tr></thead>'
    + `<tbody>${rows.join('')}</tbody></table>`;
}

export function socialRulesHtml(result) {
  const sr = result.social_rules;
  if (result.social_rules_error) return `<p class="error">${esc(result.social_rules_error)}</p>`;
  if (!sr || !Array.isArray(sr.rules) || !sr.rules.length) return '<p class="muted">The domain has no social rules.</p>';
  const rows = sr.rules.map((r) => {
    const s = r.score ?? {};
    const ok = r.satisfied === null || r.satisfied === undefined ? '–' : r.satisfied ? '✓' : '✗';
    return `<tr data-rule="${esc(r.name)}" class="${r.satisfied === false ? 'violated' : ''}${r.enabled === false ? ' disabled' : ''}"><td>${esc(r.name)}</td><td>${esc(r.kind)}</td>`
      + `<td>${esc(r.mode ?? (r.hard ? 'hard' : 'soft'))}</td><td class="num">${fmt(r.weight)}</td><td class="num">${fmt(s.value)}</td>`
      + `<td class="num">${fmt(s.bound)}</td><td class="num">${fmt(s.violations)}</td><td class="num">${fmt(r.penalty)}</td><td class="ok">${ok}</td></tr>`;
  });
  return `<p>Penalty ${fmt(sr.penalty)}${sr.humans?.length ? ` · humans: ${esc(sr.humans.join(', '))}` : ''}</p>`
    + '<table class="rules"><thead><tr><th>rule</th><th>kind</th><th>mode</th><th>weight</th><th>value</th><th>bound</th><th>violations</th><th>penalty</th><th>ok</th></tr></thead>'
    + `<tbody>${rows.join('')}</tbody></table>`;
}

function divergenceRows(list) {
  return list.map((d) => `<tr${d.matters ? ' class="matters"' : ''}><td>${esc(d.entity)}.${esc(d.attribute)}</td>`
    + `<td>${esc(JSON.stringify(d.belief ?? null))}${d.known === false ? ' (unknown)' : ''}</td><td>${esc(JSON.stringify(d.world ?? null))}</td>`
    + `<td>${d.needed_by ?? d.needed_by === 0 ? `#${d.needed_by}` : ''}</td><td>${d.synced_by ?? d.synced_by === 0 ? `#${d.synced_by}` : ''}</td></tr>`).join('');
}

/** Per agent: where its beliefs differ from the world, `divergences`: {agent: [...]}. */
export function divergencesHtml(divergences, caption) {
  const agents = Object.keys(divergences ?? {}).filter((a) => (divergences[a] ?? []).length);
  if (!agents.length) return `<p class="muted">${esc(caption)}: every agent's beliefs match the world.</p>`;
  return `<p>${esc(caption)}</p>` + agents.map((a) => `<div class="divergence" data-agent="${esc(a)}"><h4>${esc(a)}</h4>`
    + '<table><thead><tr><th>fact</th><th>believes</th><th>world</th><th>needed by</th><th>synced by</th></tr></thead>'
    + `<tbody>${divergenceRows(divergences[a])}</tbody></table></div>`).join('');
}

/** The beliefs report of a plan (when the planner tracked beliefs), at step `step`. */
export function beliefStepHtml(result, step) {
  const b = result.beliefs;
  if (!b || !Array.isArray(b.steps) || !b.steps.length) return '';
  const s = b.steps[Math.max(0, Math.min(step, b.steps.length - 1))];
  const where = s.after === null || s.after === undefined ? 'before the first action'
    : `after #${s.after} ${actionText((result.actions ?? [])[s.after] ?? { name: '?', args: [] })}`;
  return divergencesHtml(s.divergences, `Divergences ${where}`);
}

// Where the search failed deepest, for a result without a plan (result.explanation).
export function explanationHtml(e) {
  if (!e) return '';
  const row = (label, value, cls = '') => (value === undefined || value === ''
    ? '' : `<tr data-field="${esc(label)}"><th>${esc(label)}</th><td class="${cls}">${esc(value)}</td></tr>`);
  const depth = e.depth ? `${e.depth.actions} action${e.depth.actions === 1 ? '' : 's'} applied` : '';
  const method = e.method ? `${e.method}, decomposition ${e.decomposition}${e.decomposition_name ? ` (${e.decomposition_name})` : ''}` : '';
  const fact = e.fact ? `${e.fact}: ${e.believed === 'unknown' ? 'unknown' : `believed ${e.believed ?? '(wrong)'}`}${e.actual ? `, the world: ${e.actual}` : ''}` : '';
  const others = (e.also_failed ?? []).map((o) => `<li><code>${esc(o.condition)}</code> <span class="muted">${esc(o.method)} ${esc(o.decomposition)} · ${esc(o.location)}</span></li>`).join('');
  return `<div id="explanation" class="explanation" data-kind="${esc(e.kind)}">`
    + `<p><strong>Why no plan:</strong> <span class="message">${esc(e.message)}</span></p>`
    + '<table class="explanation-fields"><tbody>'
    + row('kind', e.kind) + row('depth', depth) + row('task', e.task) + row('method', method)
    + row('action', e.action) + row('condition', e.condition, 'code') + row('location', e.location)
    + row('rule', e.rule) + row('beliefs of', e.agent) + row('fact', fact)
    + row('within', (e.within ?? []).slice(1).join(' ‹ '))
    + '</tbody></table>'
    + (others ? `<p>Other decompositions that failed there:</p><ul class="also-failed">${others}</ul>` : '')
    + '</div>';
}
