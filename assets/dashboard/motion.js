// The motion_feasibility view: frame by frame along a motion, each chosen
// muscle's activation range [lower, upper] as a band over time with the
// static optimum as a line, the task's capacity over time with the line at 1,
// infeasible frames shaded on both, and a muscles x frames map of where each
// muscle is needed (lower bound > 0). Every figure has a readout of the value
// under the pointer (or a tap, or the arrow keys) with its unit, rewritten
// whenever the figure is redrawn.

import { api, esc } from "./api.js";
import { $, caption, downloads, figurePath, rendered, resultPath, tableLinks } from "./panel.js";
import { colourBar, el, linePlot, timeCursor } from "./plot.js";
import { MISSING, css, scale, tickLabel, ticks, valueText } from "./scale.js";

/** Categorical colours (Okabe-Ito), one per chosen muscle. */
export const PALETTE = [
  "#0072B2",
  "#D55E00",
  "#009E73",
  "#CC79A7",
  "#E69F00",
  "#56B4E9",
  "#000000",
];

/** A lower bound above this is "needed" (LP noise below it is not). */
export const NEEDED = 1e-6;

/** The time spans [t_a, t_b] of runs of frames where `bad(k)`, each widened
 *  by half a frame interval on either side so a single frame shows. */
export function spans(t, bad) {
  const half = (k) =>
    t.length > 1 ? (t[Math.min(k + 1, t.length - 1)] - t[Math.max(k - 1, 0)]) / 4 : 0;
  const out = [];
  for (let k = 0; k < t.length; k++) {
    if (!bad(k)) continue;
    let e = k;
    while (e + 1 < t.length && bad(e + 1)) e++;
    out.push([Math.max(t[0], t[k] - half(k)), Math.min(t[t.length - 1], t[e] + half(e))]);
    k = e;
  }
  return out;
}

const act = (v) => valueText(v, "", scale(0, 1));

export async function motionFeasibilityView(job, body, hash, setHash) {
  const r = await api(resultPath(job.id));
  const t = r.time_s;
  const K = t.length;
  const bad = spans(t, (k) => !r.feasible[k]);
  const most = (s) => Math.max(0, ...r.lower[s].filter(Number.isFinite));
  const byNeed = r.muscles.map((_, s) => s).sort((a, b) => most(b) - most(a));
  const chosen0 = new Set(
    hash.muscles
      ? hash.muscles.split(",").filter((m) => r.muscles.includes(m))
      : byNeed.slice(0, 4).map((s) => r.muscles[s]),
  );
  const shortFrames = r.feasible.filter((f) => !f).length;
  body.innerHTML = `<p class="caption">${esc(caption(job, K, "frames"))} · ${K - shortFrames} of ${K} frames feasible${shortFrames ? " (infeasible frames shaded grey)" : ""}</p>
    <fieldset class="muscle-picks"><legend>Muscles in the range plot (most needed first)</legend>
    ${byNeed.map((s) => `<label class="inline"><input type="checkbox" class="range-pick" value="${esc(r.muscles[s])}"${chosen0.has(r.muscles[s]) ? " checked" : ""}> ${esc(r.muscles[s])}</label>`).join(" ")}</fieldset>
    <figure class="plot-figure"><div id="mf-ranges" class="plot-box"></div>
    <output id="mf-ranges-readout" class="readout mono" aria-live="polite" data-hint="move over the plot (or focus it and use ← →) to read each range at one frame"></output></figure>
    <figure class="plot-figure"><div id="mf-capacity" class="plot-box"></div>
    <output id="mf-capacity-readout" class="readout mono" aria-live="polite" data-hint="move over the plot to read the capacity at one frame"></output></figure>
    <figure class="plot-figure"><div id="mf-needed" class="heatmap-box"></div>
    <output id="mf-needed-readout" class="readout mono" aria-live="polite"></output></figure>
    <p class="downloads" id="mf-downloads"></p>`;
  let cursor = { index: -1 };
  const drawRanges = () => {
    const chosen = [...body.querySelectorAll(".range-pick:checked")].map((c) => c.value);
    const idx = chosen.map((m) => r.muscles.indexOf(m));
    const sm = r.samples;
    const series = idx.flatMap((s, i) => {
      const colour = PALETTE[i % PALETTE.length];
      const range = {
        name: r.muscles[s],
        xs: t,
        ys: r.optimum[s],
        band: [r.lower[s], r.upper[s]],
        colour,
        bandOpacity: 0.22,
      };
      // With samples: their median (dashed) and 5-95 % band inside the range.
      const sampled = sm && {
        name: `${r.muscles[s]} samples median`,
        xs: t,
        ys: sm.p50[s].map((v) => v ?? NaN),
        band: [sm.p05[s].map((v) => v ?? NaN), sm.p95[s].map((v) => v ?? NaN)],
        colour,
        dash: "4 2",
        bandOpacity: 0.3,
      };
      return sampled ? [range, sampled] : [range];
    });
    const svg = series.length
      ? linePlot({
          title:
            "Activation range over every pattern producing the task (band), static optimum (line)" +
            (sm ? ", uniform samples' median (dashed) and 5–95 % (darker band)" : ""),
          width: 900,
          height: 340,
          xLabel: "time (s)",
          yLabel: "activation",
          series,
          shade: bad,
        })
      : null;
    $("mf-ranges").replaceChildren(svg || document.createTextNode("choose muscles above"));
    const read = (k) =>
      `t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): ${
        r.feasible[k]
          ? idx
              .map(
                (s) =>
                  `${r.muscles[s]} [${act(r.lower[s][k])}, ${act(r.upper[s][k])}] optimum ${act(r.optimum[s][k])}${
                    sm && sm.p50[s][k] != null
                      ? ` samples median ${act(sm.p50[s][k])} (5–95 % ${act(sm.p05[s][k])}–${act(sm.p95[s][k])})`
                      : ""
                  }`,
              )
              .join("; ") + " (activation)"
          : `infeasible (capacity ${capacityText(r.capacity[k])}): no range`
      }`;
    cursor = timeCursor(svg, t, $("mf-ranges-readout"), read, { at: cursor.index });
    downloadLinks(chosen);
    setHash({ job: job.id, muscles: chosen.join(",") });
    rendered();
  };
  const downloadLinks = (chosen) => {
    const q = chosen.length ? `?muscles=${chosen.map(encodeURIComponent).join(",")}` : "";
    downloads("mf-downloads", [
      ["ranges SVG", figurePath(job.id, "activation_ranges.svg", q), "activation_ranges.svg"],
      ["ranges PNG", figurePath(job.id, "activation_ranges.png", q), "activation_ranges.png"],
      ["capacity SVG", figurePath(job.id, "capacity.svg"), "capacity.svg"],
      ...tableLinks(job),
      ["JSON", resultPath(job.id), `${job.id}.json`],
    ]);
  };
  body.querySelectorAll(".range-pick").forEach((c) => {
    c.onchange = drawRanges;
  });
  drawRanges();

  const cap = r.capacity.map((c) => (c == null ? NaN : c));
  const capSvg = linePlot({
    title: "Capacity: the largest multiple of the task the muscles produce (≥ 1: feasible)",
    width: 900,
    height: 260,
    xLabel: "time (s)",
    yLabel: "capacity (× task)",
    series: [{ name: "capacity", xs: t, ys: cap, colour: "#0072B2" }],
    hlines: [{ y: 1, label: "1: the task itself" }],
    shade: bad,
    legend: false,
  });
  $("mf-capacity").replaceChildren(capSvg);
  timeCursor(capSvg, t, $("mf-capacity-readout"), (k) => {
    const short =
      r.short_dofs[k] && r.short_dofs[k].length ? `; short at ${r.short_dofs[k].join(", ")}` : "";
    return `t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): capacity ${capacityText(r.capacity[k])} (${
      r.feasible[k] ? "feasible" : r.status[k]
    }${short})`;
  });

  $("mf-needed").replaceChildren(neededMap(r, $("mf-needed-readout")));
  rendered();
}

/** A capacity as text: × the task, to 3 decimals; null is unbounded. */
const capacityText = (c) => (c == null ? "unbounded" : `${c.toFixed(3)} ×`);

/** The muscles x frames map of the least activation each muscle needs
 *  (its lower bound): white where it is not needed (lower <= NEEDED), grey
 *  on infeasible frames, viridis over [0, 1] otherwise; a colour bar and a
 *  readout of the cell under the pointer (or a tap, or the arrow keys). */
export function neededMap(r, out) {
  const t = r.time_s;
  const K = t.length;
  const n = r.muscles.length;
  const label = 110;
  const cw = Math.max(3, Math.min(16, Math.floor(780 / Math.max(1, K))));
  const ch = 14;
  const width = label + K * cw + 20;
  const height = 40 + n * ch + 70;
  const sc = scale(0, 1);
  const svg = el("svg", {
    viewBox: `0 0 ${width} ${height}`,
    class: "needed",
    role: "img",
    tabindex: "0",
  });
  const needed = r.lower.map((row) => row.filter((v) => v > NEEDED).length);
  svg.appendChild(
    el(
      "title",
      {},
      `Where each muscle is needed (lower bound of its activation > 0) over ${K} frames: ${r.muscles
        .map((m, s) => `${m} on ${needed[s]}`)
        .join(", ")}`,
    ),
  );
  svg.appendChild(
    el(
      "text",
      { x: width / 2, y: 15, "text-anchor": "middle", "font-size": 13 },
      "Needed: the least activation each muscle must have (lower bound)",
    ),
  );
  const top = 24;
  const fill = (s, k) => {
    const v = r.lower[s][k];
    if (!r.feasible[k] || v == null) return css(MISSING);
    return v > NEEDED ? css(sc.colour(v)) : "#ffffff";
  };
  const cells = el("g", { class: "cells" });
  r.muscles.forEach((m, s) => {
    svg.appendChild(
      el(
        "text",
        { x: label - 4, y: top + s * ch + ch * 0.75, "text-anchor": "end", "font-size": 11 },
        m,
      ),
    );
    for (let k = 0; k < K; k++)
      cells.appendChild(
        el("rect", {
          x: label + k * cw,
          y: top + s * ch,
          width: cw,
          height: ch,
          fill: fill(s, k),
          "data-s": s,
          "data-k": k,
        }),
      );
  });
  svg.appendChild(cells);
  svg.appendChild(
    el("rect", { x: label, y: top, width: K * cw, height: n * ch, fill: "none", stroke: "#999" }),
  );
  // Time ticks under the map.
  const yAxis = top + n * ch;
  const xt = ticks(t[0], t[K - 1], 6);
  const xOf = (v) => label + ((v - t[0]) / (t[K - 1] - t[0] || 1)) * (K - 1) * cw + cw / 2;
  for (const v of xt) {
    svg.appendChild(
      el("line", { x1: xOf(v), x2: xOf(v), y1: yAxis, y2: yAxis + 4, stroke: "#444" }),
    );
    svg.appendChild(
      el(
        "text",
        { x: xOf(v), y: yAxis + 15, "text-anchor": "middle", "font-size": 11 },
        tickLabel(v, xt),
      ),
    );
  }
  svg.appendChild(
    el(
      "text",
      { x: label + (K * cw) / 2, y: yAxis + 29, "text-anchor": "middle", "font-size": 12 },
      "time (s)",
    ),
  );
  // The colour bar and the two keys.
  const barY = yAxis + 40;
  const barW = Math.min(300, K * cw);
  colourBar(svg, { x: label, y: barY, width: barW, sc, label: "lower bound (activation)" });
  const keyX = label + barW + 150;
  svg.appendChild(
    el("rect", { x: keyX, y: barY, width: 10, height: 10, fill: "#fff", stroke: "#444" }),
  );
  svg.appendChild(el("text", { x: keyX + 14, y: barY + 9, "font-size": 11 }, "not needed"));
  svg.appendChild(
    el("rect", {
      x: keyX + 90,
      y: barY,
      width: 10,
      height: 10,
      fill: css(MISSING),
      stroke: "#444",
    }),
  );
  svg.appendChild(el("text", { x: keyX + 104, y: barY + 9, "font-size": 11 }, "infeasible frame"));
  const ring = svg.appendChild(
    el("rect", {
      width: cw,
      height: ch,
      fill: "none",
      stroke: "#d00",
      "stroke-width": 1.5,
      visibility: "hidden",
      class: "cursor",
    }),
  );
  let at = [-1, -1];
  const show = (s, k) => {
    at = [Math.max(0, Math.min(n - 1, s)), Math.max(0, Math.min(K - 1, k))];
    [s, k] = at;
    ring.setAttribute("x", label + k * cw);
    ring.setAttribute("y", top + s * ch);
    ring.setAttribute("visibility", "visible");
    const v = r.lower[s][k];
    out.dataset.muscle = r.muscles[s];
    out.dataset.index = k;
    out.textContent = `${r.muscles[s]} at t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): ${
      !r.feasible[k] || v == null
        ? "infeasible frame, no range"
        : v > NEEDED
          ? `needed, lower bound ${act(v)} activation`
          : `not needed (lower bound ${act(v)} activation)`
    }`;
  };
  const cell = (e) => {
    const p = new DOMPoint(e.clientX, e.clientY).matrixTransform(svg.getScreenCTM().inverse());
    const s = Math.floor((p.y - top) / ch);
    const k = Math.floor((p.x - label) / cw);
    return s >= 0 && s < n && k >= 0 && k < K ? [s, k] : null;
  };
  for (const ev of ["pointermove", "pointerdown"])
    svg.addEventListener(ev, (e) => {
      const c = cell(e);
      if (c) show(...c);
    });
  svg.addEventListener("pointerleave", (e) => {
    if (e.pointerType !== "mouse") return;
    ring.setAttribute("visibility", "hidden");
    out.textContent = "";
    delete out.dataset.index;
  });
  svg.addEventListener("keydown", (e) => {
    const d = { ArrowLeft: [0, -1], ArrowRight: [0, 1], ArrowUp: [-1, 0], ArrowDown: [1, 0] }[
      e.key
    ];
    if (!d) return;
    e.preventDefault();
    show(Math.max(0, at[0]) + d[0], Math.max(0, at[1]) + d[1]);
  });
  out.textContent = "";
  return svg;
}
