// Exact bound curves over alpha for one direction and muscle, drawn as SVG in
// the page: the feasible activation band between the lower and upper curves
// (piecewise linear between the parametric LP's breakpoints), the breakpoints,
// and where the band closes (redundancy lost: lower = upper).

import { el } from "./plot.js";
import { ticks } from "./scale.js";

/** A curve's value at `a` (linear between breakpoints [[alpha, value], ...]). */
export function valueAt(curve, a) {
  if (!curve.length) return NaN;
  if (a <= curve[0][0]) return curve[0][1];
  for (let i = 1; i < curve.length; i++) {
    const [a0, v0] = curve[i - 1];
    const [a1, v1] = curve[i];
    if (a <= a1) return a1 > a0 ? v0 + ((v1 - v0) * (a - a0)) / (a1 - a0) : v1;
  }
  return curve[curve.length - 1][1];
}

/** The smallest alpha from which upper - lower stays within `tol`, or null:
 *  from there on the muscle's activation is fixed. Both curves are linear
 *  between the merged breakpoints, so checking those is exact. */
export function collapseAlpha(lower, upper, tol = 1e-6) {
  const at = [...new Set([...lower, ...upper].map((p) => p[0]))].sort((x, y) => x - y);
  let from = null;
  for (let i = at.length - 1; i >= 0; i--) {
    if (valueAt(upper, at[i]) - valueAt(lower, at[i]) <= tol) from = at[i];
    else break;
  }
  return from;
}

/** An SVG element plotting `lower` and `upper` for alpha in [alphaMin, 1]. */
export function curvesSvg(lower, upper, alphaMin, title, { width = 640, height = 320 } = {}) {
  const svg = el("svg", {
    width,
    height,
    viewBox: `0 0 ${width} ${height}`,
    class: "curves",
    role: "img",
  });
  svg.appendChild(el("title", {}, title));
  const m = { l: 48, r: 14, t: 26, b: 40 };
  const pw = width - m.l - m.r;
  const ph = height - m.t - m.b;
  const a0 = Math.min(alphaMin, ...lower.map((p) => p[0]), ...upper.map((p) => p[0]));
  const x = (a) => m.l + ((a - a0) / (1 - a0 || 1)) * pw;
  const y = (v) => m.t + (1 - Math.max(0, Math.min(1, v))) * ph;
  svg.appendChild(
    el("text", { x: width / 2, y: 16, "text-anchor": "middle", "font-size": 13 }, title),
  );
  svg.appendChild(
    el("rect", { x: m.l, y: m.t, width: pw, height: ph, fill: "#fafafa", stroke: "#999" }),
  );
  for (const v of ticks(0, 1, 5)) {
    svg.appendChild(
      el("line", { x1: m.l - 4, x2: m.l + pw, y1: y(v), y2: y(v), stroke: "#e4e4e4" }),
    );
    svg.appendChild(
      el("text", { x: m.l - 6, y: y(v) + 4, "text-anchor": "end", "font-size": 11 }, String(v)),
    );
  }
  for (const a of ticks(a0, 1, 6)) {
    svg.appendChild(
      el("line", { x1: x(a), x2: x(a), y1: m.t + ph, y2: m.t + ph + 4, stroke: "#444" }),
    );
    svg.appendChild(
      el(
        "text",
        { x: x(a), y: m.t + ph + 15, "text-anchor": "middle", "font-size": 11 },
        String(a),
      ),
    );
  }
  svg.appendChild(
    el(
      "text",
      { x: m.l + pw / 2, y: height - 6, "text-anchor": "middle", "font-size": 12 },
      "α (fraction of the maximal force)",
    ),
  );
  svg.appendChild(
    el(
      "text",
      {
        x: 12,
        y: m.t + ph / 2,
        "text-anchor": "middle",
        "font-size": 12,
        transform: `rotate(-90 12 ${m.t + ph / 2})`,
      },
      "activation",
    ),
  );
  const pts = (c) => c.map(([a, v]) => `${x(a).toFixed(2)},${y(v).toFixed(2)}`).join(" ");
  // The band: along the upper curve, back along the lower one.
  svg.appendChild(
    el("polygon", {
      points: `${pts(upper)} ${pts([...lower].reverse())}`,
      fill: "#c6dbef",
      stroke: "none",
      class: "band",
    }),
  );
  for (const [c, colour, cls] of [
    [lower, "#b2182b", "lower"],
    [upper, "#2166ac", "upper"],
  ]) {
    svg.appendChild(
      el("polyline", {
        points: pts(c),
        fill: "none",
        stroke: colour,
        "stroke-width": 2,
        class: cls,
      }),
    );
    for (const [a, v] of c)
      svg.appendChild(
        el("circle", { cx: x(a), cy: y(v), r: 2.5, fill: colour, class: `${cls}-point` }),
      );
  }
  const lost = collapseAlpha(lower, upper);
  if (lost !== null && lost < 1) {
    svg.appendChild(
      el("line", {
        x1: x(lost),
        x2: x(lost),
        y1: m.t,
        y2: m.t + ph,
        stroke: "#333",
        "stroke-dasharray": "4 3",
        class: "collapse",
      }),
    );
    svg.appendChild(
      el(
        "text",
        { x: x(lost) - 4, y: m.t + 12, "text-anchor": "end", "font-size": 11 },
        `fixed from α = ${lost.toFixed(3)}`,
      ),
    );
  }
  const legend = el("g", { "font-size": 11 });
  const ly = height - 10;
  const lx = m.l + pw - 120;
  legend.appendChild(
    el("line", {
      x1: lx,
      x2: lx + 18,
      y1: ly - 4,
      y2: ly - 4,
      stroke: "#2166ac",
      "stroke-width": 2,
    }),
  );
  legend.appendChild(el("text", { x: lx + 22, y: ly }, "upper"));
  legend.appendChild(
    el("line", {
      x1: lx + 62,
      x2: lx + 80,
      y1: ly - 4,
      y2: ly - 4,
      stroke: "#b2182b",
      "stroke-width": 2,
    }),
  );
  legend.appendChild(el("text", { x: lx + 84, y: ly }, "lower"));
  svg.appendChild(legend);
  return svg;
}
