// The polytope view: the feasible force set as a rotatable solid (drag or
// arrow keys), facets coloured by the force magnitude at their centre, and the
// planar slice (the paper's Figure 2) with a ring of directions coloured by the
// largest force in each, c(theta) = min over edges n.x = b with n.d > 0 of b / (n.d).

import { api, esc } from './api.js';
import { drawBar } from './mapview.js';
import { $, caption, downloads, figurePath, rendered, resultPath } from './panel.js';
import { el } from './plot.js';
import { css, magnitudeScale, tickLabel, ticks } from './scale.js';

/** Largest t with t (cos a, sin a) inside the convex polygon `pts` (CCW, around the origin). */
export function rayReach(pts, a) {
  const d = [Math.cos(a), Math.sin(a)];
  let t = Infinity;
  for (let i = 0; i < pts.length; i++) {
    const p = pts[i]; const q = pts[(i + 1) % pts.length];
    const n = [q[1] - p[1], p[0] - q[0]]; // outward normal of a CCW edge
    const b = n[0] * p[0] + n[1] * p[1]; const nd = n[0] * d[0] + n[1] * d[1];
    if (nd > 1e-12) t = Math.min(t, b / nd);
  }
  return t;
}

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];

export async function polytopeView(job, body) {
  const r = await api(resultPath(job.id));
  const cap = caption(job, r.n_vertices, 'vertices');
  body.innerHTML = `<p class="caption">${esc(cap)} · ${r.n_facets} facets, volume ${Number(r.volume).toExponential(3)} N³${r.slice ? `; slice normal to (${r.slice.normal.map((v) => v.toFixed(2)).join(', ')}): area ${Number(r.slice.area).toExponential(3)} N²` : ''}</p>
    <div class="maps"><figure class="map"><div class="canvas-box square"><canvas id="poly3d" tabindex="0" role="img" aria-label="Feasible force polytope, ${r.n_vertices} vertices; arrow keys rotate"></canvas></div>
      <canvas id="poly3d-bar" class="bar" aria-hidden="true"></canvas><figcaption id="poly3d-caption">feasible force set, coloured by |f| at each facet's centre: drag or arrow keys to rotate</figcaption></figure>
      <figure class="map"><div id="slice-plot"></div><figcaption>planar slice with the ring of directions coloured by the largest force in each</figcaption></figure></div>
    <p class="downloads" id="downloads"></p>`;
  const V = r.vertices;
  const mags = V.map((v) => Math.hypot(...v));
  const sc = magnitudeScale(mags);
  const R0 = Math.max(...mags) || 1;
  const faces = r.facets.map((f) => {
    const c = [0, 1, 2].map((k) => f.reduce((s, i) => s + V[i][k], 0) / f.length);
    return { f, colour: sc.colour(Math.hypot(...c)), c };
  });
  let yaw = 0.6; let pitch = -0.4;
  const canvas = $('poly3d');
  const draw = () => {
    if (!canvas.isConnected) return;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.round(canvas.parentElement.clientWidth * dpr);
    if (canvas.width !== w) { canvas.width = w; canvas.height = w; }
    const ctx = canvas.getContext('2d');
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, w, w);
    const cy = Math.cos(yaw); const sy = Math.sin(yaw); const cp = Math.cos(pitch); const sp = Math.sin(pitch);
    // Screen: x right, y up, z towards the viewer (yaw about z, then pitch about screen x).
    const rot = (p) => { const x = cy * p[0] - sy * p[1]; const y0 = sy * p[0] + cy * p[1]; return [x, cp * p[2] - sp * y0, sp * p[2] + cp * y0]; };
    const s = (0.45 * w) / R0;
    const scr = (q) => [w / 2 + q[0] * s, w / 2 - q[1] * s];
    const P = V.map(rot);
    const order = faces.map((f, i) => [f.f.reduce((z, k) => z + P[k][2], 0) / f.f.length, i]).sort((a, b) => a[0] - b[0]);
    for (const [, i] of order) {
      const { f, colour } = faces[i];
      const n = cross(sub(P[f[1]], P[f[0]]), sub(P[f[2]], P[f[0]]));
      const shade = 0.55 + 0.45 * Math.abs(n[2]) / (Math.hypot(...n) || 1);
      ctx.fillStyle = css(colour.map((c) => Math.round(c * shade)));
      ctx.strokeStyle = 'rgba(0,0,0,0.25)'; ctx.lineWidth = 0.5 * dpr;
      ctx.beginPath();
      f.forEach((k, j) => { const [x, y] = scr(P[k]); if (j) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
      ctx.closePath(); ctx.fill(); ctx.stroke();
    }
    ctx.font = `bold ${Math.round(13 * dpr)}px sans-serif`;
    for (const [name, d, colour] of [['+x', [1, 0, 0], '#d62728'], ['+y', [0, 1, 0], '#2ca02c'], ['+z', [0, 0, 1], '#1f77b4']]) {
      const q = rot(d.map((x) => x * R0 * 1.05));
      const [x0, y0] = scr([0, 0, 0]); const [x1, y1] = scr(q);
      ctx.strokeStyle = colour; ctx.lineWidth = 2 * dpr; ctx.setLineDash(q[2] < 0 ? [4 * dpr, 4 * dpr] : []);
      ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = colour; ctx.fillText(name, x1 + 4, y1);
    }
    drawBar($('poly3d-bar'), sc, '|f| (N)');
  };
  let drag = null;
  canvas.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); };
  canvas.onpointerup = () => { drag = null; };
  canvas.onpointermove = (e) => {
    if (!drag) return;
    yaw += (e.clientX - drag[0]) * 0.01; pitch = Math.max(-1.5, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; draw();
  };
  canvas.onkeydown = (e) => {
    const st = { ArrowLeft: [-0.1, 0], ArrowRight: [0.1, 0], ArrowUp: [0, -0.1], ArrowDown: [0, 0.1] }[e.key];
    if (st) { e.preventDefault(); yaw += st[0]; pitch = Math.max(-1.5, Math.min(1.5, pitch + st[1])); draw(); }
  };
  new ResizeObserver(() => requestAnimationFrame(draw)).observe(canvas.parentElement);
  draw();
  if (r.slice && r.slice.planar.length >= 3) $('slice-plot').replaceChildren(sliceSvg(r.slice));
  downloads('downloads', [['polytope SVG', figurePath(job.id, 'polytope.svg'), 'polytope.svg'], ['polytope PNG', figurePath(job.id, 'polytope.png'), 'polytope.png'], ['JSON', resultPath(job.id), `${job.id}.json`]]);
  rendered();
}

/** The slice polygon in its plane basis (u, v), axes, and the direction ring. */
function sliceSvg(slice) {
  const pts = slice.planar;
  const reach = Array.from({ length: 72 }, (_, k) => rayReach(pts, (k * 2 * Math.PI) / 72));
  const R = Math.max(...pts.map((p) => Math.hypot(p[0], p[1])));
  const sc = magnitudeScale(reach.filter(Number.isFinite));
  const size = 420; const c = size / 2; const s = (0.36 * size) / R;
  const svg = el('svg', { viewBox: `0 0 ${size} ${size + 40}`, class: 'slice', role: 'img' });
  const u = slice.u.map((x) => x.toFixed(2)).join(', '); const v = slice.v.map((x) => x.toFixed(2)).join(', ');
  svg.appendChild(el('title', {}, `Slice of the feasible force set: ${pts.length} vertices, area ${Number(slice.area).toExponential(3)} N²; u = (${u}), v = (${v})`));
  reach.forEach((t, k) => {
    const a0 = ((k - 0.5) * 2 * Math.PI) / 72; const a1 = ((k + 0.5) * 2 * Math.PI) / 72; const r0 = 0.4 * size; const r1 = 0.46 * size;
    const p = (a, rr) => `${c + rr * Math.cos(a)},${c - rr * Math.sin(a)}`;
    const seg = el('polygon', { points: `${p(a0, r0)} ${p(a1, r0)} ${p(a1, r1)} ${p(a0, r1)}`, fill: css(sc.colour(t)), class: 'ring' });
    seg.appendChild(el('title', {}, `${(k * 5)}°: ${Number.isFinite(t) ? t.toFixed(1) : 'n/a'} N`));
    svg.appendChild(seg);
  });
  for (const [a, name] of [[0, `u (${u})`], [Math.PI / 2, `v (${v})`]]) {
    svg.appendChild(el('line', { x1: c, y1: c, x2: c + 0.4 * size * Math.cos(a), y2: c - 0.4 * size * Math.sin(a), stroke: '#888', 'stroke-dasharray': '3 3' }));
    svg.appendChild(el('text', { x: c + 0.2 * size * Math.cos(a) + 4, y: c - 0.2 * size * Math.sin(a) - 4, 'font-size': 11 }, name));
  }
  svg.appendChild(el('polygon', { points: pts.map((p) => `${c + p[0] * s},${c - p[1] * s}`).join(' '), fill: '#9ecae1', 'fill-opacity': 0.7, stroke: '#08519c', 'stroke-width': 1.5, class: 'slice-polygon' }));
  const ts = ticks(sc.lo, sc.hi, 4);
  svg.appendChild(el('text', { x: 10, y: size + 28, 'font-size': 11 }, `ring: largest force per direction, ${ts.map((x) => tickLabel(x, ts)).join(' · ')} N (viridis, ${sc.lo.toFixed(0)}–${sc.hi.toFixed(0)} N)`));
  return svg;
}
