// A top-down map of a session's scene (issue 19): the floor's bounds, furniture and objects
// (rotated boxes, discs), agents (what their links cover, a heading), locations, the occupied
// voxels of the OctoMap as a grid coloured by height, the current plan's base paths per agent,
// and the obstacle that invalidated a plan (a body outlined, its voxels marked).
import { esc } from '/gantt.js';

// No red: red marks what broke the plan.
const PATH_COLOURS = ['#1f77b4', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b'];

// Low voxels blue, through green and yellow, to red at 2 m and above.
export function heightColour(z) {
  const t = Math.max(0, Math.min(1, z / 2));
  return `hsl(${Math.round(240 * (1 - t))}, 75%, 50%)`;
}

function yawOf(q) {
  const [x, y, z, w] = q ?? [0, 0, 0, 1];
  return Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

// The base paths of the plan's actions, per agent (the first argument of canNavigate, canGive...).
export function basePaths(result) {
  const out = {};
  for (const a of result?.actions ?? []) {
    for (const att of a.attachments ?? []) {
      if (!att.base_path?.length) continue;
      const agent = att.args?.[0] ?? a.agents?.[0] ?? '?';
      (out[agent] ??= []).push({ action: a.id, points: att.base_path });
    }
  }
  return out;
}

// `scene`: GET /v1/sessions/{id}'s `scene`; `voxels`: GET .../occupancy's `voxels`;
// `hit`: the `geometry` report of the latest plan_invalidated (or null).
export function mapSvg(scene, voxels, result, hit, { width = 640 } = {}) {
  const b = scene.bounds ?? { min: [-5, -5], max: [5, 5] };
  const [x0, y0] = b.min;
  const [x1, y1] = b.max;
  const scale = width / Math.max(1e-6, x1 - x0);
  const height = Math.round((y1 - y0) * scale);
  const X = (x) => ((x - x0) * scale).toFixed(1);
  const Y = (y) => ((y1 - y) * scale).toFixed(1); // y up on the floor, down on the screen
  const out = [];
  out.push(`<svg xmlns="http://www.w3.org/2000/svg" id="map-svg" class="map" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}" role="img" aria-label="Top-down map of the scene">`);
  out.push(`<rect class="floor" x="0" y="0" width="${width}" height="${height}"/>`);
  const hitBodies = new Set();
  const hitVoxels = [];
  for (const broken of hit?.broken ?? []) {
    for (const o of broken.obstacles ?? []) {
      hitBodies.add(o.body.split('/')[0]);
      for (const v of o.voxels ?? []) hitVoxels.push(v);
    }
  }
  // Voxels: the highest per floor cell is what one sees from above.
  const cells = new Map();
  for (const [x, y, z, size] of voxels ?? []) {
    const key = `${Math.round(x / size)},${Math.round(y / size)},${size}`;
    const top = cells.get(key);
    if (!top || top[2] < z) cells.set(key, [x, y, z, size]);
  }
  out.push('<g class="voxels">');
  for (const [x, y, z, size] of cells.values()) {
    const s = (size * scale).toFixed(1);
    out.push(`<rect class="voxel" data-z="${z.toFixed(2)}" x="${X(x - size / 2)}" y="${Y(y + size / 2)}" width="${s}" height="${s}" fill="${heightColour(z)}"/>`);
  }
  out.push('</g>');
  // Locations.
  for (const [name, l] of Object.entries(scene.locations ?? {})) {
    if (l.min) {
      out.push(`<rect class="location region" data-location="${esc(name)}" x="${X(l.min[0])}" y="${Y(l.max[1])}" width="${((l.max[0] - l.min[0]) * scale).toFixed(1)}" height="${((l.max[1] - l.min[1]) * scale).toFixed(1)}"><title>${esc(name)}</title></rect>`);
    } else {
      out.push(`<circle class="location" data-location="${esc(name)}" cx="${X(l.x)}" cy="${Y(l.y)}" r="3"><title>${esc(name)}</title></circle>`);
    }
    const [lx, ly] = l.min ? [l.min[0], l.max[1]] : [l.x, l.y];
    out.push(`<text class="location-label" x="${X(lx)}" y="${Y(ly)}" dx="4" dy="-4">${esc(name)}</text>`);
  }
  // Furniture and objects: their shapes, rotated about z.
  const body = (kind, name, o) => {
    const [x, y] = o.pose.xyz;
    const deg = (-yawOf(o.pose.quaternion) * 180) / Math.PI;
    const cls = `${kind}${hitBodies.has(name) ? ' hit' : ''}`;
    const sh = o.shape ?? {};
    let shape;
    if (sh.type === 'box') {
      const w = sh.size[0] * scale;
      const h = sh.size[1] * scale;
      shape = `<rect x="${(-w / 2).toFixed(1)}" y="${(-h / 2).toFixed(1)}" width="${w.toFixed(1)}" height="${h.toFixed(1)}"/>`;
    } else {
      shape = `<circle r="${((sh.radius ?? 0.05) * scale).toFixed(1)}"/>`;
    }
    return `<g class="${cls}" data-body="${esc(name)}" transform="translate(${X(x)},${Y(y)}) rotate(${deg.toFixed(1)})">${shape}<title>${esc(name)}</title></g>`;
  };
  for (const [name, f] of Object.entries(scene.furniture ?? {})) out.push(body('furniture', name, f));
  for (const [name, o] of Object.entries(scene.objects ?? {})) if (!o.held_by) out.push(body('object', name, o));
  // The plan's base paths.
  const paths = basePaths(result);
  const agents = Object.keys(scene.agents ?? {});
  for (const [agent, list] of Object.entries(paths)) {
    const colour = PATH_COLOURS[Math.max(0, agents.indexOf(agent)) % PATH_COLOURS.length];
    for (const p of list) {
      const pts = p.points.map(([x, y]) => `${X(x)},${Y(y)}`).join(' ');
      out.push(`<polyline class="path" data-agent="${esc(agent)}" data-action="${p.action}" points="${pts}" stroke="${colour}"/>`);
    }
  }
  // Agents: what their links cover, and a heading.
  for (const [name, a] of Object.entries(scene.agents ?? {})) {
    const colour = PATH_COLOURS[agents.indexOf(name) % PATH_COLOURS.length];
    const cls = `agent ${esc(a.kind ?? '')}${hitBodies.has(name) ? ' hit' : ''}`;
    out.push(`<g class="${cls}" data-agent="${esc(name)}">`);
    if (a.footprint) {
      const [ax0, ay0, ax1, ay1] = a.footprint;
      out.push(`<rect x="${X(ax0)}" y="${Y(ay1)}" width="${((ax1 - ax0) * scale).toFixed(1)}" height="${((ay1 - ay0) * scale).toFixed(1)}" stroke="${colour}"/>`);
    }
    const { x, y, theta } = a.base;
    const hx = x + 0.4 * Math.cos(theta);
    const hy = y + 0.4 * Math.sin(theta);
    out.push(`<line class="heading" x1="${X(x)}" y1="${Y(y)}" x2="${X(hx)}" y2="${Y(hy)}" stroke="${colour}"/>`);
    out.push(`<text x="${X(x)}" y="${Y(y)}" dy="4" text-anchor="middle">${esc(name)}</text>`);
    out.push(`<title>${esc(name)}${a.holds?.length ? ` holds ${esc(a.holds.join(', '))}` : ''}</title></g>`);
  }
  // The voxels that broke the plan.
  for (const v of hitVoxels) {
    const s = (v.size * scale).toFixed(1);
    out.push(`<rect class="hit-voxel" x="${X(v.center[0] - v.size / 2)}" y="${Y(v.center[1] + v.size / 2)}" width="${s}" height="${s}"/>`);
  }
  out.push('</svg>');
  return out.join('');
}
