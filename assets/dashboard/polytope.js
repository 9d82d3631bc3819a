// The polytope view: the feasible force set as a rotatable solid (drag or
// arrow keys), facets coloured by the force magnitude at their centre, and the
// planar slice (the paper's Figure 2) with a ring of directions coloured by the
// largest force in each, c(theta) = min over edges n.x = b with n.d > 0 of b / (n.d),
// and each muscle's line of action: the endpoint forces it produces alone over
// its activation range [lo_j, hi_j] (the job's activation_limits; 0-1 without),
// the segment from lo_j f_j to hi_j f_j with f_j = (J_v^T)^+ R_j F_j its force
// at full activation (least squares when the limb has more dofs than 3),
// projected on the slice plane.

import { api, esc } from "./api.js";
import { drawBar } from "./mapview.js";
import {
  $,
  caption,
  downloads,
  figurePath,
  mapPng,
  rendered,
  resultPath,
  tableLinks,
} from "./panel.js";
import { el } from "./plot.js";
import { css, magnitudeScale, tickLabel, ticks } from "./scale.js";

/** Largest t with t (cos a, sin a) inside the convex polygon `pts` (CCW, around the origin). */
export function rayReach(pts, a) {
  const d = [Math.cos(a), Math.sin(a)];
  let t = Infinity;
  for (let i = 0; i < pts.length; i++) {
    const p = pts[i];
    const q = pts[(i + 1) % pts.length];
    const n = [q[1] - p[1], p[0] - q[0]]; // outward normal of a CCW edge
    const b = n[0] * p[0] + n[1] * p[1];
    const nd = n[0] * d[0] + n[1] * d[1];
    if (nd > 1e-12) t = Math.min(t, b / nd);
  }
  return t;
}

/** Solves the 3 x 3 system M x = b by Cramer's rule (null when singular). */
function solve3(M, b) {
  const det = (A) =>
    A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
    A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
    A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  const d = det(M);
  if (!(Math.abs(d) > 1e-300)) return null;
  return [0, 1, 2].map((k) => det(M.map((row, i) => row.map((x, j) => (j === k ? b[i] : x)))) / d);
}

/** Each muscle's endpoint force at full activation, the least-squares f with
 *  J_v^T f = R_j F_j from the normal equations (J_v J_v^T) f = J_v R_j F_j, and
 *  its activation range [lo, hi] from `limits` ({name: [lo, hi]}; else [0, 1]). */
export function muscleForces(model, limits = {}) {
  const Jv = model.endpoint_jacobian.slice(0, 3);
  const M = Jv.map((a) => Jv.map((b) => a.reduce((s, x, i) => s + x * b[i], 0)));
  return model.muscles.map((mu, j) => {
    const F = mu.max_isometric_force * (mu.force_scale ?? 1);
    const tau = model.moment_arms.map((row) => row[j] * F);
    const [lo, hi] = limits[mu.name] ?? [0, 1];
    return {
      name: mu.name,
      f: solve3(
        M,
        Jv.map((a) => a.reduce((s, x, i) => s + x * tau[i], 0)),
      ),
      lo,
      hi,
    };
  });
}

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [
  a[1] * b[2] - a[2] * b[1],
  a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0],
];

export async function polytopeView(job, body) {
  const [r, model] = await Promise.all([
    api(resultPath(job.id)),
    api(`/v1/models/${job.params.model}`),
  ]);
  const cap = caption(job, r.n_vertices, "vertices");
  body.innerHTML = `<p class="caption">${esc(cap)} · ${r.n_facets} facets, volume ${Number(r.volume).toExponential(3)} N³${r.slice ? `, area of the cut ${Number(r.slice.area).toExponential(3)} N²` : ""}</p>
    <div class="maps"><figure class="map"><div class="canvas-box square"><canvas id="poly3d" tabindex="0" role="img" aria-label="Feasible force polytope, ${r.n_vertices} vertices; arrow keys rotate"></canvas></div>
      <canvas id="poly3d-bar" class="bar" aria-hidden="true"></canvas><figcaption id="poly3d-caption">feasible force set, coloured by |f| at each facet's centre: drag or arrow keys to rotate</figcaption></figure>
      <figure class="map"><div id="slice-plot"></div><figcaption>planar slice with the ring of directions coloured by the largest force in each, and each muscle's line of action (the endpoint forces it produces alone over its activation range${Object.keys(job.params.activation_limits || {}).length ? ", within the job's activation limits" : ", 0 to full activation"}, projected; the longest labelled)</figcaption></figure></div>
    <p class="downloads" id="downloads"></p>`;
  const V = r.vertices;
  const mags = V.map((v) => Math.hypot(...v));
  const sc = magnitudeScale(mags);
  const R0 = Math.max(...mags) || 1;
  const faces = r.facets.map((f) => {
    const c = [0, 1, 2].map((k) => f.reduce((s, i) => s + V[i][k], 0) / f.length);
    return { f, colour: sc.colour(Math.hypot(...c)), c };
  });
  let yaw = 0.6;
  let pitch = -0.4;
  const canvas = $("poly3d");
  /** Draws the solid on `target`, `w` pixels square, at `dpr` pixels per CSS pixel. */
  const paint = (target, w, dpr) => {
    if (target.width !== w) {
      target.width = w;
      target.height = w;
    }
    const ctx = target.getContext("2d");
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, w, w);
    const cy = Math.cos(yaw);
    const sy = Math.sin(yaw);
    const cp = Math.cos(pitch);
    const sp = Math.sin(pitch);
    // Screen: x right, y up, z towards the viewer (yaw about z, then pitch about screen x).
    const rot = (p) => {
      const x = cy * p[0] - sy * p[1];
      const y0 = sy * p[0] + cy * p[1];
      return [x, cp * p[2] - sp * y0, sp * p[2] + cp * y0];
    };
    const s = (0.45 * w) / R0;
    const scr = (q) => [w / 2 + q[0] * s, w / 2 - q[1] * s];
    const P = V.map(rot);
    const order = faces
      .map((f, i) => [f.f.reduce((z, k) => z + P[k][2], 0) / f.f.length, i])
      .sort((a, b) => a[0] - b[0]);
    for (const [, i] of order) {
      const { f, colour } = faces[i];
      const n = cross(sub(P[f[1]], P[f[0]]), sub(P[f[2]], P[f[0]]));
      const shade = 0.55 + (0.45 * Math.abs(n[2])) / (Math.hypot(...n) || 1);
      ctx.fillStyle = css(colour.map((c) => Math.round(c * shade)));
      ctx.strokeStyle = "rgba(0,0,0,0.25)";
      ctx.lineWidth = 0.5 * dpr;
      ctx.beginPath();
      f.forEach((k, j) => {
        const [x, y] = scr(P[k]);
        if (j) ctx.lineTo(x, y);
        else ctx.moveTo(x, y);
      });
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
    ctx.font = `bold ${Math.round(13 * dpr)}px sans-serif`;
    for (const [name, d, colour] of [
      ["+x", [1, 0, 0], "#d62728"],
      ["+y", [0, 1, 0], "#2ca02c"],
      ["+z", [0, 0, 1], "#1f77b4"],
    ]) {
      const q = rot(d.map((x) => x * R0 * 1.05));
      const [x0, y0] = scr([0, 0, 0]);
      const [x1, y1] = scr(q);
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2 * dpr;
      ctx.setLineDash(q[2] < 0 ? [4 * dpr, 4 * dpr] : []);
      ctx.beginPath();
      ctx.moveTo(x0, y0);
      ctx.lineTo(x1, y1);
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = colour;
      ctx.fillText(name, x1 + 4, y1);
    }
  };
  const draw = () => {
    if (!canvas.isConnected) return;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.round(canvas.parentElement.clientWidth * dpr);
    paint(canvas, w, dpr);
    drawBar($("poly3d-bar"), sc, "|f| (N)");
    // Exports draw the solid as rotated now at k times its pixels (panel.js, mapPng).
    canvas.paintAt = (target, k) => paint(target, Math.round(w * k), dpr * k);
  };
  let drag = null;
  canvas.onpointerdown = (e) => {
    drag = [e.clientX, e.clientY];
    canvas.setPointerCapture(e.pointerId);
  };
  canvas.onpointerup = () => {
    drag = null;
  };
  canvas.onpointermove = (e) => {
    if (!drag) return;
    yaw += (e.clientX - drag[0]) * 0.01;
    pitch = Math.max(-1.5, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw();
  };
  canvas.onkeydown = (e) => {
    const st = {
      ArrowLeft: [-0.1, 0],
      ArrowRight: [0.1, 0],
      ArrowUp: [0, -0.1],
      ArrowDown: [0, 0.1],
    }[e.key];
    if (st) {
      e.preventDefault();
      yaw += st[0];
      pitch = Math.max(-1.5, Math.min(1.5, pitch + st[1]));
      draw();
    }
  };
  new ResizeObserver(() => requestAnimationFrame(draw)).observe(canvas.parentElement);
  draw();
  if (r.slice && r.slice.planar.length >= 3)
    $("slice-plot").replaceChildren(
      sliceSvg(r.slice, muscleForces(model, job.params.activation_limits || {})),
    );
  downloads("downloads", [
    // The solid as rotated on screen, coloured by |f|, with its bar and caption.
    ["view PNG", mapPng("poly3d", cap), "polytope-view.png"],
    ["polytope SVG", figurePath(job.id, "polytope.svg"), "polytope.svg"],
    ["polytope PNG", figurePath(job.id, "polytope.png"), "polytope.png"],
    ...tableLinks(job, "vertices "),
    ["JSON", resultPath(job.id), `${job.id}.json`],
  ]);
  rendered();
}

/** The slice polygon in its plane basis (u, v), axes, the direction ring and
 *  the muscles' lines of action `forces` ([{name, f}], f in N). */
function sliceSvg(slice, forces) {
  const pts = slice.planar;
  const reach = Array.from({ length: 72 }, (_, k) => rayReach(pts, (k * 2 * Math.PI) / 72));
  const R = Math.max(...pts.map((p) => Math.hypot(p[0], p[1])));
  const sc = magnitudeScale(reach.filter(Number.isFinite));
  const size = 420;
  const c = size / 2;
  const s = (0.36 * size) / R;
  const svg = el("svg", { viewBox: `0 0 ${size} ${size + 40}`, class: "slice", role: "img" });
  const u = slice.u.map((x) => x.toFixed(2)).join(", ");
  const v = slice.v.map((x) => x.toFixed(2)).join(", ");
  svg.appendChild(
    el(
      "title",
      {},
      `Slice of the feasible force set: ${pts.length} vertices, area ${Number(slice.area).toExponential(3)} N²; u = (${u}), v = (${v})`,
    ),
  );
  reach.forEach((t, k) => {
    const a0 = ((k - 0.5) * 2 * Math.PI) / 72;
    const a1 = ((k + 0.5) * 2 * Math.PI) / 72;
    const r0 = 0.4 * size;
    const r1 = 0.46 * size;
    const p = (a, rr) => `${c + rr * Math.cos(a)},${c - rr * Math.sin(a)}`;
    const seg = el("polygon", {
      points: `${p(a0, r0)} ${p(a1, r0)} ${p(a1, r1)} ${p(a0, r1)}`,
      fill: css(sc.colour(t)),
      class: "ring",
    });
    seg.appendChild(el("title", {}, `${k * 5}°: ${Number.isFinite(t) ? t.toFixed(1) : "n/a"} N`));
    svg.appendChild(seg);
  });
  svg.appendChild(
    el("polygon", {
      points: pts.map((p) => `${c + p[0] * s},${c - p[1] * s}`).join(" "),
      fill: "#9ecae1",
      "fill-opacity": 0.7,
      stroke: "#08519c",
      "stroke-width": 1.5,
      class: "slice-polygon",
    }),
  );
  sliceAxes(svg, c, s, 0.38 * size);
  svg.appendChild(actionLines(slice, forces, c, s, 0.4 * size));
  svg.appendChild(
    el(
      "text",
      { x: 10, y: size + 12, "font-size": 11 },
      `axes: u = (${u}), v = (${v}) in ground, N`,
    ),
  );
  const ts = ticks(sc.lo, sc.hi, 4);
  svg.appendChild(
    el(
      "text",
      { x: 10, y: size + 28, "font-size": 11 },
      `ring: largest force per direction, ${ts.map((x) => tickLabel(x, ts)).join(" · ")} N (viridis, ${sc.lo.toFixed(0)}–${sc.hi.toFixed(0)} N)`,
    ),
  );
  return svg;
}

/** The slice plane's force axes through the centre (c, c): u across, v up,
 *  `half` px each way at `s` px per N, ticks at round forces labelled in N. */
function sliceAxes(svg, c, s, half) {
  const ts = ticks(-half / s, half / s, 4);
  const axis = (x1, y1, x2, y2) =>
    svg.appendChild(el("line", { x1, y1, x2, y2, stroke: "#555", class: "slice-axis" }));
  axis(c - half, c, c + half, c);
  axis(c, c + half, c, c - half);
  for (const t of ts) {
    const label = tickLabel(t, ts);
    svg.appendChild(el("line", { x1: c + t * s, x2: c + t * s, y1: c, y2: c + 4, stroke: "#555" }));
    svg.appendChild(
      el(
        "text",
        { x: c + t * s, y: c + 15, "text-anchor": "middle", "font-size": 11, class: "axis-tick" },
        label,
      ),
    );
    if (t === 0) continue;
    svg.appendChild(el("line", { x1: c - 4, x2: c, y1: c - t * s, y2: c - t * s, stroke: "#555" }));
    svg.appendChild(
      el(
        "text",
        { x: c - 6, y: c - t * s + 4, "text-anchor": "end", "font-size": 11, class: "axis-tick" },
        label,
      ),
    );
  }
  svg.appendChild(
    el("text", { x: c + half, y: c - 5, "text-anchor": "end", "font-size": 11 }, "u (N)"),
  );
  svg.appendChild(el("text", { x: c + 5, y: c - half + 10, "font-size": 11 }, "v (N)"));
}

/** Lines of action in the slice: each muscle's full-activation force f
 *  projected on (u, v), drawn from lo f to hi f (its activation range) at the
 *  polygon's scale `s` (clipped at radius `rMax`, dashed there). The
 *  `LABELLED` longest reaches are named just inside the ring along their
 *  direction (a dotted leader from the tip), skipping a name within 7° of one
 *  already placed. */
const LABELLED = 10;
function actionLines(slice, forces, c, s, rMax) {
  const g = el("g", { class: "lines-of-action", "data-r-max": rMax });
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const proj = forces
    .filter((m) => m.f)
    .map((m) => ({ ...m, fu: dot(m.f, slice.u), fv: dot(m.f, slice.v) }))
    .map((m) => ({ ...m, len: Math.hypot(m.fu, m.fv) }))
    .sort((a, b) => b.hi * b.len - a.hi * a.len);
  const placed = [];
  const rLabel = rMax * 0.93;
  proj.forEach((m, k) => {
    const r1 = Math.min(m.lo * m.len * s, rMax);
    const r = Math.min(m.hi * m.len * s, rMax);
    const clipped = m.hi * m.len * s > rMax;
    const [ux, uy] = m.len > 0 ? [m.fu / m.len, m.fv / m.len] : [0, 0];
    const x2 = c + r * ux;
    const y2 = c - r * uy;
    const strong = k < LABELLED;
    const line = el("line", {
      x1: c + r1 * ux,
      y1: c - r1 * uy,
      x2,
      y2,
      stroke: strong ? "#b2182b" : "#d6604d",
      "stroke-width": strong ? 1.6 : 0.8,
      class: "action",
      "data-muscle": m.name,
      "data-fu": m.fu,
      "data-fv": m.fv,
      "data-lo": m.lo,
      "data-hi": m.hi,
      ...(clipped ? { "stroke-dasharray": "4 2" } : {}),
    });
    const range = m.lo === 0 && m.hi === 1 ? "full activation" : `activation ${m.lo}–${m.hi}`;
    line.appendChild(
      el(
        "title",
        {},
        `${m.name}: (${(m.lo * m.fu).toFixed(1)}, ${(m.lo * m.fv).toFixed(1)}) to (${(m.hi * m.fu).toFixed(1)}, ${(m.hi * m.fv).toFixed(1)}) N in (u, v) over ${range}`,
      ),
    );
    g.appendChild(line);
    const angle = Math.atan2(uy, ux);
    const near = placed.some(
      (a) => Math.abs(Math.atan2(Math.sin(a - angle), Math.cos(a - angle))) < (7 * Math.PI) / 180,
    );
    if (!strong || near || m.hi * m.len === 0) return;
    placed.push(angle);
    const lx = c + rLabel * ux;
    const ly = c - rLabel * uy;
    if (r < rLabel - 4)
      g.appendChild(
        el("line", {
          x1: x2,
          y1: y2,
          x2: lx,
          y2: ly,
          stroke: "#b2182b",
          "stroke-width": 0.6,
          "stroke-dasharray": "1 2",
        }),
      );
    g.appendChild(
      el(
        "text",
        {
          x: lx - 3 * ux,
          y: ly + 3 * uy + 3.5,
          "text-anchor": ux > 0.3 ? "end" : ux < -0.3 ? "start" : "middle",
          "font-size": 10,
          fill: "#67000d",
          class: "action-label",
          stroke: "#fff",
          "stroke-width": 3,
          "paint-order": "stroke",
        },
        m.name,
      ),
    );
  });
  return g;
}
