// Small SVG plots drawn in the page (no library): line plots with bands and
// vertical markers (convergence, traces, joint angles), bar histograms and a
// matrix heatmap, all with ticks at round numbers and a <title> for screen readers.

import { css, tickLabel, ticks } from "./scale.js";

const NS = "http://www.w3.org/2000/svg";

export function el(name, attrs = {}, text = "") {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text) e.textContent = text;
  return e;
}

/** Smallest text size on screen, in CSS px, at any width. */
export const MIN_TEXT_PX = 10;

/** Keeps the text of every SVG figure under `root` at least MIN_TEXT_PX on
 *  screen: an SVG scales with its box, so its CSS min-width is its viewBox
 *  width times MIN_TEXT_PX / (its smallest font size); where the box is
 *  narrower (a phone) the figure scrolls sideways in its own focusable box
 *  rather than shrinking its text. */
export function legible(root) {
  if (!root) return;
  for (const svg of root.querySelectorAll("svg[viewBox]")) {
    const vb = svg.viewBox.baseVal.width;
    let small = Infinity;
    for (const t of svg.querySelectorAll("text"))
      small = Math.min(small, parseFloat(getComputedStyle(t).fontSize) || Infinity);
    if (!(vb > 0) || !Number.isFinite(small)) continue;
    svg.style.minWidth = `${Math.ceil((vb * MIN_TEXT_PX) / small)}px`;
    // A height cap would shrink the drawing inside its wider box again.
    svg.style.maxHeight = "none";
    let box = svg.closest(".table-box, .heatmap-box, .svg-scroll");
    if (!box) {
      box = svg.parentElement;
      box.classList.add("svg-scroll");
    }
    // A box that may scroll is reachable by keyboard.
    if (!box.hasAttribute("tabindex")) box.tabIndex = 0;
  }
}

const finite = (xs) => xs.filter((v) => v != null && Number.isFinite(v));

/** The frame of a plot: axes with ticks and labels; returns the svg and the x, y maps. */
export function frame({
  title,
  xLabel,
  yLabel,
  x: [x0, x1],
  y: [y0, y1],
  width = 640,
  height = 300,
  cls = "plot",
  right = 14,
}) {
  const svg = el("svg", {
    viewBox: `0 0 ${width} ${height}`,
    class: cls,
    role: "img",
    preserveAspectRatio: "xMidYMid meet",
  });
  svg.appendChild(el("title", {}, title));
  const m = { l: 56, r: right, t: 24, b: 42 };
  const pw = width - m.l - m.r;
  const ph = height - m.t - m.b;
  const x = (v) => m.l + ((v - x0) / (x1 - x0 || 1)) * pw;
  const y = (v) => m.t + (1 - (v - y0) / (y1 - y0 || 1)) * ph;
  svg.appendChild(
    el("text", { x: width / 2, y: 15, "text-anchor": "middle", "font-size": 13 }, title),
  );
  svg.appendChild(
    el("rect", { x: m.l, y: m.t, width: pw, height: ph, fill: "#fafafa", stroke: "#999" }),
  );
  const yt = ticks(y0, y1, 5);
  for (const v of yt) {
    svg.appendChild(
      el("line", { x1: m.l - 4, x2: m.l + pw, y1: y(v), y2: y(v), stroke: "#e4e4e4" }),
    );
    svg.appendChild(
      el(
        "text",
        { x: m.l - 6, y: y(v) + 4, "text-anchor": "end", "font-size": 11 },
        tickLabel(v, yt),
      ),
    );
  }
  const xt = ticks(x0, x1, 6);
  for (const v of xt) {
    svg.appendChild(
      el("line", { x1: x(v), x2: x(v), y1: m.t + ph, y2: m.t + ph + 4, stroke: "#444" }),
    );
    svg.appendChild(
      el(
        "text",
        { x: x(v), y: m.t + ph + 15, "text-anchor": "middle", "font-size": 11 },
        tickLabel(v, xt),
      ),
    );
  }
  svg.appendChild(
    el(
      "text",
      { x: m.l + pw / 2, y: height - 6, "text-anchor": "middle", "font-size": 12 },
      xLabel,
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
      yLabel,
    ),
  );
  return { svg, x, y, m, pw, ph };
}

/** A line plot. `series`: [{name, xs, ys, colour, band: [lo[], hi[]], dash}];
 *  `markers`: [{x, label}] vertical lines; `hlines`: [{y, label}]. */
export function linePlot({
  title,
  xLabel,
  yLabel,
  series,
  markers = [],
  hlines = [],
  width,
  height,
  legend = true,
}) {
  const xs = series.flatMap((s) => finite(s.xs));
  const ys = series
    .flatMap((s) => finite([...s.ys, ...(s.band ? [...s.band[0], ...s.band[1]] : [])]))
    .concat(hlines.map((h) => h.y));
  let [y0, y1] = [Math.min(...ys), Math.max(...ys)];
  if (!(y1 > y0)) {
    y0 -= 1;
    y1 += 1;
  }
  const pad = (y1 - y0) * 0.05;
  const showLegend = legend && series.length > 1 && series.length <= 16;
  const f = frame({
    title,
    xLabel,
    yLabel,
    x: [Math.min(...xs), Math.max(...xs)],
    y: [y0 - pad, y1 + pad],
    width,
    height,
    right: showLegend ? 150 : 14,
  });
  const { svg, x, y, m, ph } = f;
  // The x axis in viewBox units, for cursors: data x0..x1 across left..left + width.
  Object.assign(svg.dataset, {
    x0: Math.min(...xs),
    x1: Math.max(...xs),
    left: m.l,
    width: f.pw,
    top: m.t,
    height: ph,
  });
  const pts = (a, b) =>
    a
      .map((v, i) => (Number.isFinite(b[i]) ? `${x(v).toFixed(1)},${y(b[i]).toFixed(1)}` : ""))
      .filter(Boolean)
      .join(" ");
  for (const s of series) {
    if (s.band)
      svg.appendChild(
        el("polygon", {
          points: `${pts(s.xs, s.band[1])} ${pts([...s.xs].reverse(), [...s.band[0]].reverse())}`,
          fill: s.colour,
          "fill-opacity": 0.18,
          stroke: "none",
          class: "band",
        }),
      );
  }
  for (const s of series) {
    const line = el("polyline", {
      points: pts(s.xs, s.ys),
      fill: "none",
      stroke: s.colour,
      "stroke-width": s.width || 1.6,
      class: "series",
      "data-name": s.name,
    });
    if (s.dash) line.setAttribute("stroke-dasharray", s.dash);
    line.appendChild(el("title", {}, s.name));
    svg.appendChild(line);
  }
  for (const h of hlines) {
    svg.appendChild(
      el("line", {
        x1: m.l,
        x2: f.m.l + f.pw,
        y1: y(h.y),
        y2: y(h.y),
        stroke: "#555",
        "stroke-dasharray": "2 3",
      }),
    );
    svg.appendChild(el("text", { x: m.l + 4, y: y(h.y) - 3, "font-size": 10 }, h.label));
  }
  for (const mk of markers) {
    svg.appendChild(
      el("line", {
        x1: x(mk.x),
        x2: x(mk.x),
        y1: m.t,
        y2: m.t + ph,
        stroke: "#222",
        "stroke-dasharray": "5 3",
        class: "marker",
      }),
    );
    // Right of the line in the left half, left of it in the right half, so the label stays inside.
    const right = x(mk.x) > m.l + f.pw / 2;
    svg.appendChild(
      el(
        "text",
        {
          x: x(mk.x) + (right ? -4 : 4),
          y: m.t + 12,
          "text-anchor": right ? "end" : "start",
          "font-size": 11,
        },
        mk.label,
      ),
    );
  }
  if (showLegend) {
    series.forEach((s, i) => {
      const ly = m.t + 12 + i * 14;
      const lx = f.m.l + f.pw + 8;
      const key = el("line", {
        x1: lx,
        x2: lx + 14,
        y1: ly - 4,
        y2: ly - 4,
        stroke: s.colour,
        "stroke-width": 2,
      });
      if (s.dash) key.setAttribute("stroke-dasharray", s.dash);
      svg.appendChild(key);
      svg.appendChild(el("text", { x: lx + 18, y: ly, "font-size": 10 }, s.name));
    });
  }
  return svg;
}

/** A histogram from bin edges and counts, with vertical markers [{x, label}]. */
export function histogram({
  title,
  xLabel,
  edges,
  counts,
  markers = [],
  width = 360,
  height = 220,
  colour = "#3b75af",
}) {
  const top = Math.max(1, ...counts);
  const f = frame({
    title,
    xLabel,
    yLabel: "count",
    x: [edges[0], edges[edges.length - 1]],
    y: [0, top],
    width,
    height,
  });
  counts.forEach((c, i) => {
    const x0 = f.x(edges[i]);
    const x1 = f.x(edges[i + 1]);
    f.svg.appendChild(
      el("rect", {
        x: x0,
        y: f.y(c),
        width: Math.max(0.5, x1 - x0 - 0.5),
        height: f.y(0) - f.y(c),
        fill: colour,
        class: "bin",
      }),
    );
  });
  for (const mk of markers) {
    f.svg.appendChild(
      el("line", {
        x1: f.x(mk.x),
        x2: f.x(mk.x),
        y1: f.m.t,
        y2: f.m.t + f.ph,
        stroke: "#b2182b",
        "stroke-width": 2,
        class: "marker",
      }),
    );
    // Right of the line in the left half, left of it in the right half, so the label stays inside.
    const right = f.x(mk.x) > f.m.l + f.pw / 2;
    f.svg.appendChild(
      el(
        "text",
        {
          x: f.x(mk.x) + (right ? -3 : 3),
          y: f.m.t + 12,
          "text-anchor": right ? "end" : "start",
          "font-size": 11,
          fill: "#7a1010",
        },
        mk.label,
      ),
    );
  }
  return f.svg;
}

/** A matrix heatmap (rows x cols) with labels; each cell has a tooltip title.
 *  `sc`: a scale (scale.js); `fmt`: a cell's value as text. */
export function heatmap({
  title,
  rows,
  cols,
  values,
  sc,
  fmt = (v) => v.toFixed(2),
  cell = 24,
  label = 110,
}) {
  const width = label + cols.length * cell + 10;
  const height = label + rows.length * cell + 10;
  const svg = el("svg", { viewBox: `0 0 ${width} ${height}`, class: "heatmap", role: "img" });
  svg.appendChild(el("title", {}, title));
  rows.forEach((r, i) => {
    svg.appendChild(
      el(
        "text",
        { x: label - 4, y: label + i * cell + cell * 0.65, "text-anchor": "end", "font-size": 11 },
        r,
      ),
    );
    cols.forEach((c, j) => {
      const v = values[i][j];
      const rect = el("rect", {
        x: label + j * cell,
        y: label + i * cell,
        width: cell - 1,
        height: cell - 1,
        fill: css(sc.colour(v)),
      });
      rect.appendChild(el("title", {}, `${r} / ${c}: ${Number.isFinite(v) ? fmt(v) : "n/a"}`));
      svg.appendChild(rect);
    });
  });
  cols.forEach((c, j) => {
    const x = label + j * cell + cell * 0.65;
    const y = label - 4;
    svg.appendChild(el("text", { x, y, "font-size": 11, transform: `rotate(-60 ${x} ${y})` }, c));
  });
  return svg;
}
