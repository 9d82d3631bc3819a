// What every result view shares: the loading state, the render counter the
// browser test waits on, captions (model, job, N), download links for server
// files, and client-side exports of exactly what is on screen (PNG with its
// colour bar and caption, CSV of the mapped field).

import { downloadLink } from "./api.js";
import { inputs } from "./inputs.js";
import { jobParameters } from "./jobs.js";
import { tableForms } from "./kinds.js";
import { legible } from "./plot.js";
import { latLon } from "./sphere.js";

export const $ = (id) => document.getElementById(id);
export const figurePath = (id, name, query = "") => `/v1/jobs/${id}/figures/${name}${query}`;
export const resultPath = (id, query = "") => `/v1/jobs/${id}/result${query}`;

/** Counts finished renders (the browser test waits on it). */
export function rendered(counter = "renders") {
  legible($("view-body"));
  document.body.dataset[counter] = String(+(document.body.dataset[counter] || 0) + 1);
}

/** Marks `el` busy while `work` runs (a spinner line, aria-busy). */
export async function loading(el, work, text = "loading…") {
  el.setAttribute("aria-busy", "true");
  el.classList.add("loading");
  const note = document.createElement("p");
  note.className = "loading-note";
  note.setAttribute("role", "status");
  note.textContent = text;
  el.prepend(note);
  try {
    return await work();
  } finally {
    note.remove();
    el.classList.remove("loading");
    el.removeAttribute("aria-busy");
  }
}

/** A model's name from the loaded list (its id when unknown). */
export const modelName = (id) => (inputs.models.find((m) => m.id === id) || {}).name || id;

/** The caption every figure of a job carries: model, job (short id), N and the
 *  key parameters (as the job list shows them; the requested count of what N
 *  counts is left out, N says it). */
export function caption(job, n, what = "directions") {
  const models = job.params.models
    ? job.params.models.map(modelName).join(" + ")
    : modelName(job.params.model);
  const rest = jobParameters(job).filter((x) => !x.endsWith(` ${what}`));
  return [models, `job ${job.id.slice(0, 12)}`, `N = ${n} ${what}`, ...rest].join(" · ");
}

/** Replaces the contents of element `id` with download links: [text, path, filename]
 *  for server files, or [text, () => Blob, filename] for client exports. */
export function downloads(id, links) {
  const box = $(id);
  box.replaceChildren(document.createTextNode("download: "));
  links.forEach(([text, what, file], i) => {
    if (i) box.append(" · ");
    box.append(
      typeof what === "function" ? blobLink(text, what, file) : downloadLink(text, what, file),
    );
  });
}

/** Download links of a job's result table in each format the server offers for
 *  its kind (`label` + CSV, NPY, NPZ), narrowed by `query` (e.g. `muscles=sol`). */
export function tableLinks(job, label = "", query = "") {
  return tableForms(job.kind).map((f) => [
    `${label}${f.toUpperCase()}`,
    resultPath(job.id, `?format=${f}${query ? `&${query}` : ""}`),
    `${job.id}${query ? `-${query.replace(/[^\w.-]+/g, "_")}` : ""}.${f}`,
  ]);
}

function blobLink(text, make, filename) {
  const a = document.createElement("a");
  a.textContent = text;
  a.href = "#";
  a.className = "download";
  a.onclick = async (ev) => {
    ev.preventDefault();
    const url = URL.createObjectURL(await make());
    const tmp = document.createElement("a");
    tmp.href = url;
    tmp.download = filename;
    tmp.click();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  };
  return a;
}

/** The factor by which a client PNG `screenW` pixels wide on screen is drawn,
 *  from the view's "PNG downloads" choice: `xK` K times the screen's pixels,
 *  `wN` N pixels wide (a print width at 300 dpi). */
export function pngFactor(screenW) {
  const v = $("png-size")?.value || "x1";
  return v[0] === "w" ? +v.slice(1) / screenW : +v.slice(1);
}

/** A PNG of a drawn map (or the polytope) with its colour bar and a caption
 *  line under it, at the size chosen for PNG downloads: at the screen's size
 *  the canvases as shown; larger, both drawn again at that size
 *  (`canvas.paintAt`, mapview.js), not magnified. */
export function mapPng(canvasId, text) {
  return () =>
    new Promise((ok) => {
      const shown = [$(canvasId), $(`${canvasId}-bar`)];
      const pad = 8;
      const screenW = Math.max(shown[0].width, shown[1].width) + 2 * pad;
      const k = pngFactor(screenW);
      const [map, bar] =
        k === 1
          ? shown
          : shown.map((c) => {
              const t = document.createElement("canvas");
              c.paintAt(t, k);
              return t;
            });
      const out = document.createElement("canvas");
      const lines = [text, $(`${canvasId}-caption`)?.textContent || ""];
      out.width = Math.round(screenW * k);
      out.height = map.height + bar.height + Math.round((44 + 2 * pad) * k);
      const ctx = out.getContext("2d");
      ctx.fillStyle = "#fff";
      ctx.fillRect(0, 0, out.width, out.height);
      ctx.drawImage(map, pad * k, pad * k);
      ctx.drawImage(bar, pad * k, pad * k + map.height);
      ctx.fillStyle = "#222";
      ctx.font = `${14 * k}px sans-serif`;
      lines.forEach((l, i) =>
        ctx.fillText(l, pad * k, pad * k + map.height + bar.height + (18 + 18 * i) * k),
      );
      out.toBlob(ok, "image/png");
    });
}

/** A CSV of one mapped field: direction, latitude, longitude, value. */
export function fieldCsv(dirs, values, column, header = "") {
  return () => {
    const rows = dirs.map((d, i) => {
      const [lat, lon] = latLon(d);
      return `${d.join(",")},${lat.toFixed(4)},${lon.toFixed(4)},${values[i] ?? ""}`;
    });
    const text = `${header ? `# ${header}\n` : ""}x,y,z,lat_deg,lon_deg,${column}\n${rows.join("\n")}\n`;
    return new Blob([text], { type: "text/csv" });
  };
}

/** Longitude (degrees) of the largest value: the default map centre, so the peak
 *  is not split across the ±180° edge. */
export function peakLongitude(dirs, values) {
  let best = -1;
  values.forEach((v, i) => {
    if (Number.isFinite(v) && (best < 0 || v > values[best])) best = i;
  });
  return best < 0 ? 0 : Math.round(latLon(dirs[best])[1]);
}

/** HTML of the projection and centre controls shared by the map views. */
export const mapControls = (
  prefix,
) => `<label>Projection <select id="${prefix}-projection"><option>mollweide</option><option>equirectangular</option></select></label>
  <label>Centre longitude <select id="${prefix}-centre"><option value="peak">peak</option><option value="0">0° (+x)</option><option value="90">90° (+y)</option><option value="180">180° (−x)</option><option value="-90">−90° (−y)</option></select></label>`;

/** Wires the projection and centre controls to a MapState (`peak`: its longitude).
 *  Each change redraws the maps, or runs `redraw` when given (a view whose
 *  download links follow the projection and centre redraws them too). */
export function wireMapControls(prefix, state, peak, redraw = null) {
  const centre = () => {
    const v = $(`${prefix}-centre`).value;
    state.centre = v === "peak" ? peak() : +v;
  };
  centre();
  const changed = () => {
    if (redraw) return redraw();
    state.redraw();
    rendered();
  };
  $(`${prefix}-projection`).onchange = () => {
    state.projection = $(`${prefix}-projection`).value;
    changed();
  };
  $(`${prefix}-centre`).onchange = () => {
    centre();
    changed();
  };
}

/** The query of a server map figure drawn as `state` shows it: projection and centre. */
export const mapQuery = (state) => `projection=${state.projection}&centre=${state.centre}`;
