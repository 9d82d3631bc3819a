// Models, motions and tasks: list, upload, inspect (dofs, muscles, moment-arm
// matrix; a task's loads).

import { api, esc, hasRoute, say } from "./api.js";
import { heatmap, legible } from "./plot.js";
import { scale } from "./scale.js";

/** The stored inputs; `selected`: the model or motion last uploaded or clicked (the forms' default). */
export const inputs = {
  models: [],
  motions: [],
  tasks: [],
  selected: { model: null, motion: null, task: null },
};

/** Reloads both lists; calls `changed` so the job form can refresh its selects. */
export async function refreshInputs(changed) {
  inputs.models = (await api("/v1/models")).models || [];
  inputs.motions = (await hasRoute("/v1/motions")) ? (await api("/v1/motions")).motions || [] : [];
  inputs.tasks = (await hasRoute("/v1/tasks")) ? (await api("/v1/tasks")).tasks || [] : [];
  fill(
    "model-list",
    inputs.models,
    (m) => `${esc(m.name)} <span class="mono">${m.n_dofs} dofs × ${m.n_muscles} muscles</span>`,
    (m) => inspectModel(m.id),
  );
  fill(
    "motion-list",
    inputs.motions,
    (m) => esc(m.name || m.id),
    (m) => inspectMotion(m.id),
  );
  fill(
    "task-list",
    inputs.tasks,
    (t) =>
      `${esc(t.name || t.id)} <span class="mono">${t.n_frames} times, ${t.time_range.map((v) => +v.toFixed(3)).join("–")} s</span>`,
    (t) => inspectTask(t.id),
  );
  changed();
}

function fill(id, items, label, onClick) {
  const ul = document.getElementById(id);
  ul.innerHTML = "";
  if (!items.length) ul.innerHTML = '<li class="mono">none yet</li>';
  for (const it of items) {
    const li = document.createElement("li");
    // A button per item: reachable and usable by keyboard.
    const b = document.createElement("button");
    b.type = "button";
    b.className = "item";
    b.innerHTML = label(it);
    b.title = it.id;
    b.setAttribute("aria-pressed", "false");
    li.appendChild(b);
    b.onclick = () => {
      for (const o of ul.children) {
        o.classList.remove("selected");
        o.firstChild?.setAttribute?.("aria-pressed", "false");
      }
      li.classList.add("selected");
      b.setAttribute("aria-pressed", "true");
      inputs.selected[id.replace("-list", "")] = it.id;
      for (const s of document.querySelectorAll(
        "#job-form select[name=model], #job-form select[name=motion], #job-form select[name=task]",
      )) {
        if ([...s.options].some((o) => o.value === it.id)) s.value = it.id;
      }
      onClick(it);
    };
    ul.appendChild(li);
  }
}

/** What an uploaded file is: JSON with muscles a model, JSON with
 *  generalized forces or an endpoint force a task, other JSON a motion; text
 *  (OpenSim .mot/.sto) a task when its columns are inverse-dynamics
 *  `<coordinate>_moment` / `_force` ones, else a motion. */
function kindOf(doc, text) {
  if (doc)
    return doc.muscles ? "model" : doc.generalized_forces || doc.endpoint_force ? "task" : "motion";
  const header = text
    .split(/\r?\n/)
    .find((l, i, all) => i > 0 && /^endheader/i.test(all[i - 1].trim()));
  return header && /(^|\s)\S+_(moment|force)(\s|$)/.test(header) ? "task" : "motion";
}

/** OpenSim text named by its file: the server names a .mot/.sto by its first
 *  header line, which OpenSim writes as a generic word ("Coordinates" for every
 *  IK result), so that line becomes the file's name without its extension. */
export function namedOpenSim(text, fileName) {
  const name = fileName.replace(/\.[^.]*$/, "").trim();
  const nl = text.indexOf("\n");
  const first = nl < 0 ? text : text.slice(0, nl);
  if (!name || first.includes("=") || /^endheader/i.test(first.trim())) return text;
  return name + (nl < 0 ? "" : text.slice(nl));
}

/** Posts the chosen file to the list `kindOf` names. */
export async function upload(file, changed) {
  const text = await file.text();
  let doc = null;
  try {
    doc = JSON.parse(text);
  } catch {
    doc = null;
  }
  const kind = kindOf(doc, text);
  if (!doc && !(await hasRoute(`/v1/${kind}s`))) {
    say(`${file.name} is not JSON`, true);
    return;
  }
  try {
    const r = await api(`/v1/${kind}s`, {
      method: "POST",
      body: doc ? text : namedOpenSim(text, file.name),
      headers: { "content-type": doc ? "application/json" : "text/plain" },
    });
    say(`stored ${kind} ${r.name || ""} (${r.id})`);
    inputs.selected[kind] = r.id;
    await refreshInputs(changed);
    ({ model: inspectModel, motion: inspectMotion, task: inspectTask })[kind](r.id);
  } catch (e) {
    say(`${file.name}: ${e.message}`, true);
  }
}

/** The moment-arm matrix as a full-width heatmap: red positive, blue negative
 *  (the paper's Figures 1 and 5), values in cm in each cell's tooltip and text. */
function armsHeatmap(m) {
  const arms = m.moment_arms || [];
  const max = Math.max(...arms.flat().map(Math.abs)) || 1;
  const names = m.muscles.map((x) => x.name);
  const sc = scale(-max * 100, max * 100, "diverging");
  const svg = heatmap({
    title: `Moment arms of ${m.name} (cm): ${m.dofs.length} dofs × ${names.length} muscles`,
    rows: m.dofs,
    cols: names,
    values: arms.map((row) => row.map((v) => v * 100)),
    sc,
    cell: 22,
    label: 96,
    barLabel: "moment arm (cm)",
    out: document.getElementById("arm-readout"),
  });
  svg.id = "moment-arms";
  return svg;
}

async function inspectModel(id) {
  const m = await api(`/v1/models/${id}`);
  document.getElementById("inspect").innerHTML = `
    <h3>${esc(m.name)} <span class="mono">${esc(id)}</span></h3>
    <p>${esc(m.description || "")}</p>
    <p><b>dofs</b> ${m.dofs.map(esc).join(", ")}<br><b>muscles</b> ${m.muscles
      .map((x) => `${esc(x.name)} (${x.max_isometric_force} N)`)
      .join(", ")}</p>
    <p>Moment arms (cm), red positive, blue negative (point at or tap a cell for its value):</p><div class="heatmap-box" tabindex="0"></div>
    <p><output id="arm-readout" class="readout mono" aria-live="polite"></output></p>
    <details><summary>as a table</summary><div class="table-box" tabindex="0"><table class="ma"><tr><th></th>${m.muscles.map((x) => `<th scope="col">${esc(x.name)}</th>`).join("")}</tr>
    ${(m.moment_arms || []).map((row, i) => `<tr><th scope="row">${esc(m.dofs[i])}</th>${row.map((v) => `<td>${(v * 100).toFixed(2)}</td>`).join("")}</tr>`).join("")}</table></div></details>`;
  document.querySelector("#inspect .heatmap-box").appendChild(armsHeatmap(m));
  legible(document.getElementById("inspect"));
}

async function inspectMotion(id) {
  const m = await api(`/v1/motions/${id}`);
  const rows = m.angles_deg || [];
  document.getElementById("inspect").innerHTML =
    `<h3>${esc(m.name || id)} <span class="mono">${esc(id)}</span></h3>
    <p>${esc(m.source || "")}</p>
    <p><b>dofs</b> ${(m.dofs || []).map(esc).join(", ")}<br><b>postures</b> ${rows.length}${m.dt ? `, dt ${m.dt} s (${((rows.length - 1) * m.dt).toFixed(3)} s)` : ""}</p>
    <details><summary>JSON</summary><pre class="mono">${esc(JSON.stringify(m, null, 1).slice(0, 4000))}</pre></details>`;
}

async function inspectTask(id) {
  const t = await api(`/v1/tasks/${id}`);
  const cols = t.dofs || [];
  document.getElementById("inspect").innerHTML =
    `<h3>${esc(t.name || id)} <span class="mono">${esc(id)}</span></h3>
    <p>${esc(t.source || "")}</p>
    <p><b>load</b> ${t.endpoint_force ? "endpoint force (N, ground)" : `generalized forces at ${cols.map(esc).join(", ")} (N m, N for translations)`}<br><b>times</b> ${t.times.length}, ${t.times[0]}–${t.times[t.times.length - 1]} s</p>
    <details><summary>JSON</summary><pre class="mono">${esc(JSON.stringify(t, null, 1).slice(0, 4000))}</pre></details>`;
}
