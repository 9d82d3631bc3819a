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

/** A line plot. `series`: [{name, xs, ys, colour, band: [lo[], hi[]], dash}]
 *  (non-finite values break the line and band); `markers`: [{x, label}]
 *  vertical lines; `hlines`: [{y, label}]; `shade`: [[x0, x1]] grey spans. */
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
  shade = [],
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
  // Runs of consecutive points where every series `b` is finite: nulls
  // (e.g. infeasible frames) break lines and bands instead of bridging them.
  const runs = (n, ...bs) => {
    const out = [];
    let run = [];
    for (let i = 0; i < n; i++) {
      if (bs.every((b) => Number.isFinite(b[i]))) run.push(i);
      else if (run.length) {
        out.push(run);
        run = [];
      }
    }
    if (run.length) out.push(run);
    return out;
  };
  const xy = (xv, yv) => `${x(xv).toFixed(1)},${y(yv).toFixed(1)}`;
  for (const [x0, x1] of shade)
    svg.appendChild(
      el("rect", {
        x: x(x0),
        y: m.t,
        width: Math.max(1, x(x1) - x(x0)),
        height: ph,
        fill: "#d0d0d0",
        "fill-opacity": 0.6,
        class: "shade",
      }),
    );
  for (const s of series) {
    if (!s.band) continue;
    const [lo, hi] = s.band;
    for (const r of runs(s.xs.length, lo, hi))
      svg.appendChild(
        el("polygon", {
          points: [
            ...r.map((i) => xy(s.xs[i], hi[i])),
            ...[...r].reverse().map((i) => xy(s.xs[i], lo[i])),
          ].join(" "),
          fill: s.colour,
          "fill-opacity": s.bandOpacity ?? 0.18,
          stroke: "none",
          class: "band",
          "data-name": s.name,
        }),
      );
  }
  for (const s of series) {
    const d = runs(s.xs.length, s.ys)
      .map((r) => `M${r.map((i) => xy(s.xs[i], s.ys[i])).join("L")}`)
      .join("");
    const line = el("path", {
      d,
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

/** A horizontal colour bar of scale `sc` in `svg` at (x, y), `width` wide,
 *  with ticks at round numbers and `label` (with its unit) to its right. */
export function colourBar(svg, { x, y, width, sc, label }) {
  const steps = 60;
  for (let i = 0; i < steps; i++)
    svg.appendChild(
      el("rect", {
        x: x + (i * width) / steps,
        y,
        width: width / steps + 0.5,
        height: 10,
        fill: css(sc.colour(sc.lo + ((sc.hi - sc.lo) * (i + 0.5)) / steps)),
      }),
    );
  svg.appendChild(
    el("rect", { x, y, width, height: 10, fill: "none", stroke: "#444", class: "bar" }),
  );
  const ts = ticks(sc.lo, sc.hi, 4);
  for (const v of ts) {
    const tx = x + ((v - sc.lo) / (sc.hi - sc.lo || 1)) * width;
    svg.appendChild(el("line", { x1: tx, x2: tx, y1: y + 10, y2: y + 13, stroke: "#444" }));
    svg.appendChild(
      el("text", { x: tx, y: y + 24, "text-anchor": "middle", "font-size": 11 }, tickLabel(v, ts)),
    );
  }
  svg.appendChild(el("text", { x: x + width + 8, y: y + 9, "font-size": 11 }, label));
}

/** A matrix heatmap (rows x cols) with labels; each cell has a tooltip title.
 *  `sc`: a scale (scale.js); `fmt`: a cell's value as text; `barLabel`: a
 *  colour bar under the cells with that label; `out`: an <output> that reads
 *  the cell under the pointer (or a tap, or the arrow keys once focused). */
export function heatmap({
  title,
  rows,
  cols,
  values,
  sc,
  fmt = (v) => v.toFixed(2),
  cell = 24,
  label = 110,
  barLabel = null,
  out = null,
}) {
  const width = Math.max(label + cols.length * cell + 10, barLabel ? label + 360 : 0);
  const height = label + rows.length * cell + 10 + (barLabel ? 36 : 0);
  const svg = el("svg", { viewBox: `0 0 ${width} ${height}`, class: "heatmap", role: "img" });
  svg.appendChild(el("title", {}, title));
  const text = (i, j) =>
    `${rows[i]} / ${cols[j]}: ${Number.isFinite(values[i][j]) ? fmt(values[i][j]) : "n/a"}`;
  rows.forEach((r, i) => {
    svg.appendChild(
      el(
        "text",
        { x: label - 4, y: label + i * cell + cell * 0.65, "text-anchor": "end", "font-size": 11 },
        r,
      ),
    );
    cols.forEach((c, j) => {
      const rect = el("rect", {
        x: label + j * cell,
        y: label + i * cell,
        width: cell - 1,
        height: cell - 1,
        fill: css(sc.colour(values[i][j])),
        class: "cell",
        "data-i": i,
        "data-j": j,
      });
      rect.appendChild(el("title", {}, text(i, j)));
      svg.appendChild(rect);
    });
  });
  cols.forEach((c, j) => {
    const x = label + j * cell + cell * 0.65;
    const y = label - 4;
    svg.appendChild(el("text", { x, y, "font-size": 11, transform: `rotate(-60 ${x} ${y})` }, c));
  });
  if (barLabel)
    colourBar(svg, {
      x: label,
      y: label + rows.length * cell + 8,
      width: Math.min(300, Math.max(120, cols.length * cell)),
      sc,
      label: barLabel,
    });
  if (out) {
    let at = [0, 0];
    const show = (i, j) => {
      at = [Math.max(0, Math.min(rows.length - 1, i)), Math.max(0, Math.min(cols.length - 1, j))];
      out.textContent = text(...at);
      out.dataset.row = at[0];
      out.dataset.col = at[1];
    };
    for (const ev of ["pointermove", "pointerdown"])
      svg.addEventListener(ev, (e) => {
        const c = e.target.closest && e.target.closest("rect.cell");
        if (c) show(+c.dataset.i, +c.dataset.j);
      });
    svg.setAttribute("tabindex", "0");
    svg.addEventListener("keydown", (e) => {
      const d = { ArrowLeft: [0, -1], ArrowRight: [0, 1], ArrowUp: [-1, 0], ArrowDown: [1, 0] }[
        e.key
      ];
      if (!d) return;
      e.preventDefault();
      show(at[0] + d[0], at[1] + d[1]);
    });
  }
  return svg;
}

/** A vertical time cursor on line plot `svg` (from linePlot) over times `t`:
 *  the pointer, a tap or the arrow keys move it to the nearest time, and the
 *  readout `out` shows `text(k)` there; `at` (an index, or -1) is shown at
 *  once, so a redrawn figure's readout belongs to it; `onPick(k)` runs on a
 *  click or tap. With no `svg` the readout is cleared. Returns `{index}`, a
 *  live view of the cursor's index. */
export function timeCursor(svg, t, out, text, { at = -1, onPick = null } = {}) {
  const state = { index: -1 };
  if (!svg) {
    out.textContent = "";
    delete out.dataset.index;
    return state;
  }
  const { x0, x1, left, width, top, height } = Object.fromEntries(
    Object.entries(svg.dataset).map(([k, v]) => [k, +v]),
  );
  const xOf = (time) => left + ((time - x0) / (x1 - x0 || 1)) * width;
  const line = svg.appendChild(
    el("line", {
      y1: top,
      y2: top + height,
      stroke: "#555",
      "stroke-width": 1,
      class: "cursor",
      visibility: "hidden",
    }),
  );
  svg.setAttribute("tabindex", "0");
  if (out.id) svg.setAttribute("aria-describedby", out.id);
  const show = (i) => {
    const k = Math.max(0, Math.min(t.length - 1, i));
    state.index = k;
    line.setAttribute("x1", xOf(t[k]));
    line.setAttribute("x2", xOf(t[k]));
    line.setAttribute("visibility", "visible");
    out.dataset.index = k;
    out.textContent = text(k);
  };
  const nearest = (e) => {
    const p = new DOMPoint(e.clientX, e.clientY).matrixTransform(svg.getScreenCTM().inverse());
    const time = x0 + ((p.x - left) / width) * (x1 - x0);
    let best = 0;
    t.forEach((v, i) => {
      if (Math.abs(v - time) < Math.abs(t[best] - time)) best = i;
    });
    return best;
  };
  svg.addEventListener("pointermove", (e) => show(nearest(e)));
  // A tap (no hover on touch screens) reads too.
  svg.addEventListener("pointerdown", (e) => show(nearest(e)));
  if (onPick) svg.addEventListener("click", (e) => onPick(nearest(e)));
  svg.addEventListener("keydown", (e) => {
    const step = { ArrowLeft: -1, ArrowRight: 1 }[e.key];
    if (step) {
      e.preventDefault();
      show(state.index < 0 ? 0 : state.index + step);
      if (onPick) onPick(state.index);
    }
  });
  if (at >= 0) show(at);
  else {
    out.textContent = out.dataset.hint || "";
    delete out.dataset.index;
  }
  return state;
}
