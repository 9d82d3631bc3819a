// The vectormap view: a field (max force, one maximising activation of a
// muscle hatched where it is not unique, its alpha = 1 range) on the globe and
// a 2-D map, the muscle's lower and upper bounds at a chosen alpha, readouts
// and a picked direction on every map, and that direction's exact bound curves.

import { api, esc, say } from "./api.js";
import { curvesSvg } from "./curves.js";
import { recordHelper, waitJob } from "./jobs.js";
import { GlobeMap, MapState, SphereMap, globeFigure, mapFigure } from "./mapview.js";
import {
  $,
  caption,
  downloads,
  fieldCsv,
  figurePath,
  loading,
  mapControls,
  mapPng,
  mapQuery,
  peakLongitude,
  rendered,
  resultPath,
  tableLinks,
  wireMapControls,
} from "./panel.js";
import { magnitudeScale, scale } from "./scale.js";
import { latLon, nearestRaster } from "./sphere.js";

/** Where a muscle's alpha = 1 range (upper - lower) exceeds `tol`: the maximising
 *  activation is not unique there. Per direction, 1 or 0; null without alpha 1. */
export function notUnique(bounds, alphas, tol) {
  const k = alphas.findIndex((a) => Math.abs(a - 1) < 1e-9);
  if (!bounds || k < 0) return null;
  return bounds.upper[k].map((u, i) => (u - bounds.lower[k][i] > tol ? 1 : 0));
}

/** Per raster cell, the flag of its direction. */
const cellFlags = (raster, flags) =>
  flags ? Uint8Array.from(raster, (i) => (i >= 0 ? flags[i] : 0)) : null;

export async function vectormapView(job, body, hash, setHash, jobsChanged) {
  const muscles = job.params.muscles || [];
  body.innerHTML = `<div class="controls">
      <label>Map <select id="field"><option value="max_force">max force (N)</option>
        <option value="activation_at_max">one maximising activation of the muscle</option>
        <option value="range_at_max">the muscle's α = 1 activation range</option>
        <option value="width_at_max">widest α = 1 range over muscles</option></select></label>
      <label>Muscle <select id="muscle">${muscles.map((m) => `<option>${esc(m)}</option>`).join("")}</select></label>
      <label>α <output id="alpha-label"></output><input id="alpha" type="range" min="0" max="0" step="1" value="0" aria-label="alpha index"></label>
      <label>Not unique above <input id="hatch-tol" type="number" min="0" max="1" step="0.01" value="0.05" size="4"></label>
      ${mapControls("vm")}</div>
    <p id="vm-caption" class="caption"></p>
    <div class="maps">${globeFigure("globe", "globe")}${mapFigure("map2d", "max force (N)", { wide: true })}</div>
    <p class="downloads" id="downloads"></p>
    <section id="bounds-section"><h3 id="bounds-title"></h3>
    <div class="maps">${mapFigure("lower", "lower bound")}${mapFigure("upper", "upper bound")}</div>
    <p class="downloads" id="bounds-downloads"></p></section>
    <section id="curves-panel"><h3>Exact bound curves over α for one direction</h3>
      <p class="muted" id="pick-hint">Click or tap a map to read a value there and choose its direction; then "exact curves here" computes its curves (a small job).</p>
      <div class="controls">
        <label>Latitude (°) <input id="pick-lat" type="number" step="any" value="0" size="6"></label>
        <label>Longitude (°) <input id="pick-lon" type="number" step="any" value="180" size="6"></label>
        <label>From α <input id="pick-alpha-min" type="number" step="any" value="0.5" min="0.01" max="0.99"></label>
        <button type="button" id="pick-go">exact curves here</button>
        <span id="curves-status" class="mono" role="status"></span><span id="curves-downloads"></span>
      </div>
      <div id="curves-plot"></div></section>`;
  if (hash.field) $("field").value = hash.field;
  if (hash.muscle && muscles.includes(hash.muscle)) $("muscle").value = hash.muscle;
  const state = new MapState();
  const globe = new GlobeMap("globe", state);
  const main = new SphereMap("map2d", state);
  const lower = new SphereMap("lower", state);
  const upper = new SphereMap("upper", state);
  let raster = null;
  let data = null;
  let picked = null;
  const load = async () => {
    const m = $("muscle").value;
    data = await api(resultPath(job.id, m ? `?muscles=${encodeURIComponent(m)}` : ""));
    raster = raster || nearestRaster(data.directions);
    const a = $("alpha");
    const last = Math.max(0, data.alphas.length - 1);
    if (+a.max !== last) {
      a.max = last;
      a.value = hash.alpha != null && +hash.alpha <= last ? hash.alpha : last;
    }
    a.disabled = !data.alphas.length;
    // A job without alphas has no bounds to map.
    $("bounds-section").hidden = !data.alphas.length;
  };
  const draw = () => {
    const field = $("field").value;
    const m = $("muscle").value;
    const k = +$("alpha").value;
    const b = data.bounds && data.bounds[m];
    const dirs = data.directions;
    const n = dirs.length;
    const tol = Math.max(0, Number($("hatch-tol").value) || 0);
    const cap = caption(job, n);
    $("vm-caption").textContent = cap;
    let values;
    let sc;
    let unitLabel = "activation";
    let label;
    let hatch = null;
    let file;
    if (field === "max_force") {
      values = data.max_force;
      sc = magnitudeScale(values);
      unitLabel = "N";
      label = "maximal endpoint force c(d)";
      file = "max_force";
    } else if (field === "width_at_max") {
      values = data.width_at_max;
      sc = scale(0, 1);
      label = "widest α = 1 activation range over the bounded muscles";
      file = "width_at_max";
    } else if (field === "range_at_max") {
      const k1 = data.alphas.findIndex((a) => Math.abs(a - 1) < 1e-9);
      values =
        b && k1 >= 0 ? b.upper[k1].map((u, i) => u - b.lower[k1][i]) : new Array(n).fill(NaN);
      sc = scale(0, 1);
      label = `α = 1 activation range of ${m}${k1 < 0 ? " (the job has no α = 1)" : ""}`;
      file = `range_at_max-${m}`;
    } else {
      const col = data.activation_muscles.indexOf(m);
      values = data.activation_at_max.map((row) => row[col]);
      sc = scale(0, 1);
      const flags = notUnique(b, data.alphas, tol);
      hatch = cellFlags(raster, flags);
      const count = flags ? flags.reduce((s, f) => s + f, 0) : 0;
      label = `one maximising activation of ${m}: ${flags ? `hatched where its α = 1 range exceeds ${tol}: not unique (${((100 * count) / n).toFixed(0)} %, ${count} of ${n} directions)` : "uniqueness unknown (the job has no α = 1)"}`;
      file = `activation_at_max-${m}`;
    }
    const shown = { dirs, raster, values, scale: sc, unit: unitLabel, label, hatch };
    globe.set(shown);
    main.set(shown);
    $("map2d-caption").textContent = label;
    // The server's figure as the screen shows it: projection, centre, muscle, hatching.
    const q = `?muscle=${encodeURIComponent(m)}&${mapQuery(state)}`;
    const serverFig =
      field === "max_force" || field === "width_at_max"
        ? figurePath(job.id, `${file}.svg`, `?${mapQuery(state)}`)
        : field === "activation_at_max"
          ? figurePath(job.id, "activation_at_max.svg", `${q}&hatch_tol=${tol}`)
          : null;
    downloads("downloads", [
      ["map PNG", mapPng("map2d", cap), `${file}.png`],
      ...(serverFig ? [["map SVG", serverFig, `${file}.svg`]] : []),
      ["map CSV", fieldCsv(dirs, values, file, `${cap} · ${label}`), `${file}.csv`],
      ...tableLinks(job, "all results "),
      ["all results JSON", resultPath(job.id), `${job.id}.json`],
    ]);
    if (b && data.alphas.length) {
      const alpha = data.alphas[k];
      $("alpha-label").textContent = alpha;
      $("bounds-title").textContent =
        `Feasible activation of ${m} at α = ${alpha} of maximal force: lower and upper bounds`;
      const bs = scale(0, 1);
      lower.set({
        dirs,
        raster,
        values: b.lower[k],
        scale: bs,
        unit: "activation",
        label: `lower bound of ${m} at α = ${alpha}`,
      });
      upper.set({
        dirs,
        raster,
        values: b.upper[k],
        scale: bs,
        unit: "activation",
        label: `upper bound of ${m} at α = ${alpha}`,
      });
      downloads("bounds-downloads", [
        ["lower PNG", mapPng("lower", cap), `lower-${m}-${alpha}.png`],
        ["upper PNG", mapPng("upper", cap), `upper-${m}-${alpha}.png`],
        ...[
          ["lower", b.lower[k]],
          ["upper", b.upper[k]],
        ].map(([w, v]) => [
          `${w} CSV`,
          fieldCsv(
            dirs,
            v,
            `${w}_${m}_alpha_${alpha}`,
            `${cap} · ${w} bound of ${m} at α = ${alpha}`,
          ),
          `${w}-${m}-${alpha}.csv`,
        ]),
        [
          "bounds SVG",
          figurePath(job.id, "bounds.svg", `${q}&alpha=${alpha}`),
          `bounds-${m}-${alpha}.svg`,
        ],
        [
          "bounds CSV",
          resultPath(job.id, `?format=csv&muscles=${encodeURIComponent(m)}&alphas=${alpha}`),
          `bounds-${m}-${alpha}.csv`,
        ],
      ]);
    }
    setHash({ job: job.id, field, muscle: m, alpha: k });
    rendered();
  };
  const drawCurves = () => {
    if (!picked) return;
    const m = $("muscle").value;
    const c = picked.curves[m];
    const plot = $("curves-plot");
    if (!c) {
      plot.textContent = `no curves for ${m}`;
      return;
    }
    const [lat, lon] = latLon(picked.dir);
    const title = `${m}: feasible activation over α at (${picked.dir.map((v) => v.toFixed(2)).join(", ")}), lat ${lat.toFixed(0)}° lon ${lon.toFixed(0)}°`;
    plot.replaceChildren(curvesSvg(c.lower, c.upper, picked.alphaMin, title));
    plot.dataset.job = picked.job;
    plot.dataset.direction = picked.index;
    const file = `bound_curves-${m}`;
    const q = `?muscle=${encodeURIComponent(m)}&direction=${picked.index}`;
    downloads("curves-downloads", [
      ["SVG", figurePath(picked.job, "bound_curves.svg", q), `${file}.svg`],
      ["PNG", figurePath(picked.job, "bound_curves.png", q), `${file}.png`],
    ]);
    rendered("curves");
  };
  /** Exact curves of `dir`: from this job when it computed them, else from a
   *  one-direction exact job on the same model, muscles, limits and solver. */
  const pick = async (dir) => {
    const status = $("curves-status");
    const [lat, lon] = latLon(dir);
    $("pick-lat").value = lat.toFixed(2);
    $("pick-lon").value = lon.toFixed(2);
    if (job.params.alphas === "exact") {
      let best = 0;
      let bd = -Infinity;
      data.directions.forEach((d, i) => {
        const s = d[0] * dir[0] + d[1] * dir[1] + d[2] * dir[2];
        if (s > bd) {
          bd = s;
          best = i;
        }
      });
      const all = await api(resultPath(job.id));
      const curves = Object.fromEntries(
        Object.entries(all.bounds).map(([m, b]) => [
          m,
          { lower: b.lower_curve[best], upper: b.upper_curve[best] },
        ]),
      );
      picked = {
        dir: all.directions[best],
        curves,
        alphaMin: all.alpha_min,
        job: job.id,
        index: best,
      };
      status.textContent = `nearest computed direction #${best}`;
    } else {
      const alphaMin = Number($("pick-alpha-min").value) || 0.5;
      const p = job.params;
      const req = {
        kind: "vectormap",
        model: p.model,
        directions: { points: [dir] },
        alphas: "exact",
        alpha_min: alphaMin,
        muscles: p.muscles,
        activation_limits: p.activation_limits,
        solver: p.solver,
      };
      status.textContent = "submitting…";
      const sub = await api("/v1/jobs", { json: req });
      recordHelper(sub.id, job.id);
      jobsChanged();
      const done = await waitJob(sub.id, (j) => {
        status.textContent = `${j.id.slice(0, 12)} ${j.status} ${j.progress.done}/${j.progress.total}`;
      });
      if (done.status !== "succeeded")
        throw new Error(`exact curves job ${done.status}: ${done.error || ""}`);
      const r = await api(resultPath(sub.id));
      const curves = Object.fromEntries(
        Object.entries(r.bounds).map(([m, b]) => [
          m,
          { lower: b.lower_curve[0], upper: b.upper_curve[0] },
        ]),
      );
      picked = { dir: r.directions[0], curves, alphaMin: r.alpha_min, job: sub.id, index: 0 };
      status.textContent = `job ${sub.id.slice(0, 12)} done`;
      jobsChanged();
    }
    drawCurves();
  };
  const fail = (e) => {
    $("curves-status").textContent = "";
    say(`exact curves: ${e.message}`, true);
  };
  state.onPick = (d) => pick(d).catch(fail);
  // Choosing (a click or tap) only fills the direction: the button computes.
  state.onChoose = (d) => {
    const [lat, lon] = latLon(d);
    $("pick-lat").value = lat.toFixed(2);
    $("pick-lon").value = lon.toFixed(2);
    $("curves-status").textContent =
      `chosen: lat ${lat.toFixed(1)}°, lon ${lon.toFixed(1)}°; "exact curves here" computes them`;
  };
  $("pick-go").onclick = () => {
    const lat = (Number($("pick-lat").value) * Math.PI) / 180;
    const lon = (Number($("pick-lon").value) * Math.PI) / 180;
    if (!Number.isFinite(lat) || !Number.isFinite(lon)) {
      say("latitude and longitude must be numbers", true);
      return;
    }
    state.pick([Math.cos(lat) * Math.cos(lon), Math.cos(lat) * Math.sin(lon), Math.sin(lat)]);
  };
  await load();
  wireMapControls(
    "vm",
    state,
    () => peakLongitude(data.directions, data.max_force),
    () => draw(),
  );
  draw();
  $("muscle").onchange = async () => {
    await loading(body, load, `loading ${$("muscle").value}…`);
    draw();
    drawCurves();
  };
  for (const id of ["field", "alpha", "hatch-tol"]) $(id).oninput = draw;
}
