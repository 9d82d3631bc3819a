// The motion_vectormap view: a frame slider that redraws the max-force map
// c_k(d) of that frame on the globe and a 2-D map (the vectormap view's map
// code), the max force over time in chosen directions (those nearest +-x,
// +-y, +-z by default; a click on a map adds its direction) with the frames'
// peak, the chosen muscle's bound ranges over directions when the job has
// them, and the polytope volume when asked for. Readouts are rewritten on
// every redraw, so a number always belongs to the frame and figure shown.

import { api, esc } from "./api.js";
import { GlobeMap, MapState, SphereMap, globeFigure, mapFigure } from "./mapview.js";
import { PALETTE, spans } from "./motion.js";
import {
  $,
  caption,
  downloads,
  fieldCsv,
  figurePath,
  mapControls,
  mapPng,
  peakLongitude,
  rendered,
  resultPath,
  tableLinks,
  wireMapControls,
} from "./panel.js";
import { el, linePlot, timeCursor } from "./plot.js";
import { magnitudeScale, scale, valueText } from "./scale.js";
import { latLon, nearestRaster } from "./sphere.js";

/** Index of the direction nearest each of +-x, +-y, +-z, each once (the
 *  server figure's default). */
export function axisDirections(dirs) {
  const out = [];
  for (const axis of [0, 1, 2])
    for (const sign of [1, -1]) {
      let best = 0;
      dirs.forEach((d, i) => {
        if (sign * d[axis] > sign * dirs[best][axis]) best = i;
      });
      if (!out.includes(best)) out.push(best);
    }
  return out;
}

const dirName = (d) => {
  const [lat, lon] = latLon(d);
  return `(${d.map((v) => v.toFixed(2)).join(", ")}) lat ${lat.toFixed(0)}° lon ${lon.toFixed(0)}°`;
};

export async function motionVectormapView(job, body, hash, setHash) {
  const r = await api(resultPath(job.id));
  const t = r.time_s;
  const K = t.length;
  const dirs = r.directions;
  const raster = nearestRaster(dirs);
  const num = (v) => (v == null ? NaN : v);
  const forces = r.max_force.map((row) => row.map(num));
  const allScale = magnitudeScale(...forces);
  const muscles = r.muscles || [];
  body.innerHTML = `<p class="caption">${esc(caption(job, K, "frames"))}, the same directions at every frame</p>
    <div class="controls">
      <label>Frame <input id="mvm-frame" type="range" min="0" max="${K - 1}" step="1" value="0"></label>
      <output id="mvm-frame-label" class="mono" for="mvm-frame"></output>
      <label>Colour scale <select id="mvm-scale"><option value="all">0 to the largest force of every frame</option><option value="frame">0 to this frame's peak</option></select></label>
      ${mapControls("mvm")}</div>
    <div class="maps">${globeFigure("mvm-globe", "globe")}${mapFigure("mvm-map", "max force (N)", { wide: true })}</div>
    <p class="downloads" id="mvm-downloads"></p>
    <h3>Max force over time in chosen directions</h3>
    <p class="muted">Directions nearest ±x, ±y, ±z to start; a click or tap on a map adds its direction (at most ${PALETTE.length}); "reset" goes back.
      A click on the plot moves the frame slider there. <button type="button" class="small secondary" id="mvm-reset">reset directions</button></p>
    <figure class="plot-figure"><div id="mvm-time" class="plot-box"></div>
    <output id="mvm-time-readout" class="readout mono" aria-live="polite" data-hint="move over the plot to read each direction's force at one frame"></output></figure>
    <p class="downloads" id="mvm-time-downloads"></p>
    <section id="mvm-bounds" ${muscles.length ? "" : "hidden"}><h3>Activation bounds over the directions</h3>
      <div class="controls"><label>Muscle <select id="mvm-muscle">${muscles.map((m) => `<option>${esc(m)}</option>`).join("")}</select></label>
      <label>α <select id="mvm-alpha">${(r.alphas || []).map((a, i) => `<option value="${i}">${a}</option>`).join("")}</select></label></div>
      <figure class="plot-figure"><div id="mvm-bounds-plot" class="plot-box"></div>
      <output id="mvm-bounds-readout" class="readout mono" aria-live="polite"></output></figure></section>
    <section id="mvm-volume" ${r.volume ? "" : "hidden"}><figure class="plot-figure"><div id="mvm-volume-plot" class="plot-box"></div>
      <output id="mvm-volume-readout" class="readout mono" aria-live="polite"></output></figure></section>`;
  const state = new MapState();
  const globe = new GlobeMap("mvm-globe", state);
  const map = new SphereMap("mvm-map", state);
  const slider = $("mvm-frame");
  if (hash.frame != null && +hash.frame >= 0 && +hash.frame < K) slider.value = hash.frame;
  if (hash.scale) $("mvm-scale").value = hash.scale;
  let chosen = axisDirections(dirs);
  const drawMap = () => {
    const k = +slider.value;
    const values = forces[k];
    const sc = $("mvm-scale").value === "frame" ? magnitudeScale(values) : allScale;
    const peak = r.peak_index[k];
    $("mvm-frame-label").textContent =
      `t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): peak ${valueText(r.peak_force[k], "N", sc)}${peak != null ? ` along ${dirName(dirs[peak])}` : ""}${r.not_ok[k] ? `, ${r.not_ok[k]} directions without a value` : ""}`;
    const label = `maximal endpoint force c(d) at t = ${t[k].toFixed(3)} s (frame ${r.frames[k]})`;
    const shown = { dirs, raster, values, scale: sc, unit: "N", label };
    globe.set(shown);
    map.set(shown);
    $("mvm-map-caption").textContent = label;
    const cap = `${caption(job, K, "frames")} · frame ${r.frames[k]}, t = ${t[k].toFixed(3)} s`;
    downloads("mvm-downloads", [
      ["map PNG", mapPng("mvm-map", cap), `max_force-frame-${r.frames[k]}.png`],
      [
        "map CSV",
        fieldCsv(dirs, values, "max_force", `${cap} · ${label}`),
        `max_force-frame-${r.frames[k]}.csv`,
      ],
      ...tableLinks(job, "table "),
      ["JSON", resultPath(job.id), `${job.id}.json`],
    ]);
    setHash({ job: job.id, frame: k, scale: $("mvm-scale").value });
    markFrame(k);
    rendered();
  };
  // The slider's frame as a dashed line on every over-time plot.
  const markFrame = (k) => {
    for (const line of body.querySelectorAll("line.frame-line")) {
      const { x0, x1, left, width } = line.ownerSVGElement.dataset;
      const x = +left + ((t[k] - x0) / (x1 - x0 || 1)) * width;
      line.setAttribute("x1", x);
      line.setAttribute("x2", x);
    }
  };
  const frameLine = (svg) => {
    const { top, height } = svg.dataset;
    const line = el("line", {
      y1: top,
      y2: +top + +height,
      stroke: "#b2182b",
      "stroke-dasharray": "4 3",
      class: "frame-line",
    });
    svg.appendChild(line);
  };
  const toFrame = (k) => {
    slider.value = k;
    drawMap();
  };
  let cursor = { index: -1 };
  const drawTime = () => {
    const series = chosen.map((i, c) => ({
      short: `d${i}`,
      name: `d${i} (${dirs[i].map((v) => v.toFixed(2)).join(", ")})`,
      xs: t,
      ys: forces.map((row) => row[i]),
      colour: PALETTE[c % PALETTE.length],
    }));
    series.push({
      short: "peak",
      name: "peak over directions",
      xs: t,
      ys: r.peak_force.map(num),
      colour: "#555",
      dash: "6 3",
    });
    const svg = linePlot({
      title: "Maximal endpoint force c_k(d) over time",
      width: 900,
      height: 320,
      xLabel: "time (s)",
      yLabel: "max force (N)",
      series,
      shade: spans(t, (k) => r.peak_force[k] == null),
    });
    $("mvm-time").replaceChildren(svg);
    const read = (k) =>
      `t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): ${series.map((s) => `${s.short} ${valueText(s.ys[k], "", allScale)}`).join(", ")} (N)`;
    cursor = timeCursor(svg, t, $("mvm-time-readout"), read, { at: cursor.index, onPick: toFrame });
    frameLine(svg);
    $("mvm-time").dataset.directions = chosen.join(",");
    downloads("mvm-time-downloads", [
      [
        "SVG (server figure, these directions)",
        figurePath(job.id, "max_force_over_time.svg", `?direction=${chosen.join(",")}`),
        "max_force_over_time.svg",
      ],
      [
        "PNG",
        figurePath(job.id, "max_force_over_time.png", `?direction=${chosen.join(",")}`),
        "max_force_over_time.png",
      ],
    ]);
    markFrame(+slider.value);
    rendered();
  };
  /** A direction chosen on a map: its nearest served direction joins the plot. */
  state.onChoose = (d) => {
    let best = 0;
    let bd = -Infinity;
    dirs.forEach((q, i) => {
      const s = q[0] * d[0] + q[1] * d[1] + q[2] * d[2];
      if (s > bd) {
        bd = s;
        best = i;
      }
    });
    if (!chosen.includes(best)) chosen = [...chosen, best].slice(-PALETTE.length);
    drawTime();
  };
  $("mvm-reset").onclick = () => {
    chosen = axisDirections(dirs);
    drawTime();
  };
  const drawBounds = () => {
    const m = $("mvm-muscle").value;
    const a = +$("mvm-alpha").value;
    const b = r.bounds[m];
    const row = (key) => b[key][a].map(num);
    const series = [
      {
        name: "lower bound",
        xs: t,
        ys: row("lower_max"),
        band: [row("lower_min"), row("lower_max")],
        colour: "#0072B2",
      },
      {
        name: "upper bound",
        xs: t,
        ys: row("upper_min"),
        band: [row("upper_min"), row("upper_max")],
        colour: "#D55E00",
      },
    ];
    const svg = linePlot({
      title: `${m} at α = ${r.alphas[a]}: range over directions of its lower and upper bounds`,
      width: 900,
      height: 280,
      xLabel: "time (s)",
      yLabel: "activation",
      series,
    });
    $("mvm-bounds-plot").replaceChildren(svg);
    const act = (v) => valueText(v, "", scale(0, 1));
    timeCursor(
      svg,
      t,
      $("mvm-bounds-readout"),
      (k) =>
        `${m} at α = ${r.alphas[a]}, t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): lower bound ${act(row("lower_min")[k])} to ${act(row("lower_max")[k])}, upper bound ${act(row("upper_min")[k])} to ${act(row("upper_max")[k])} over the directions (activation)`,
      { onPick: toFrame },
    );
    frameLine(svg);
    markFrame(+slider.value);
    rendered();
  };
  if (r.volume) {
    const vol = r.volume.map(num);
    const svg = linePlot({
      title: "Feasible force polytope volume",
      width: 900,
      height: 240,
      xLabel: "time (s)",
      yLabel: "volume (N³)",
      series: [{ name: "volume", xs: t, ys: vol, colour: "#009E73" }],
      legend: false,
    });
    $("mvm-volume-plot").replaceChildren(svg);
    timeCursor(
      svg,
      t,
      $("mvm-volume-readout"),
      (k) =>
        `t = ${t[k].toFixed(3)} s (frame ${r.frames[k]}): volume ${Number.isFinite(vol[k]) ? vol[k].toPrecision(4) : "no value"} N³`,
      { onPick: toFrame },
    );
    frameLine(svg);
  }
  wireMapControls("mvm", state, () => peakLongitude(dirs, forces[+slider.value]));
  slider.oninput = drawMap;
  $("mvm-scale").onchange = drawMap;
  drawTime();
  if (muscles.length) {
    $("mvm-muscle").onchange = drawBounds;
    $("mvm-alpha").onchange = drawBounds;
    drawBounds();
  }
  drawMap();
}
