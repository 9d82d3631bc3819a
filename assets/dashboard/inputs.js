// Models and motions: list, upload, inspect (dofs, muscles, moment-arm matrix).

import { api, esc, hasRoute, say } from "./api.js";
import { heatmap, legible } from "./plot.js";
import { scale } from "./scale.js";

/** The stored inputs; `selected`: the model or motion last uploaded or clicked (the forms' default). */
export const inputs = { models: [], motions: [], selected: { model: null, motion: null } };

/** Reloads both lists; calls `changed` so the job form can refresh its selects. */
export async function refreshInputs(changed) {
  inputs.models = (await api("/v1/models")).models || [];
  inputs.motions = (await hasRoute("/v1/motions")) ? (await api("/v1/motions")).motions || [] : [];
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
      inputs.selected[id === "model-list" ? "model" : "motion"] = it.id;
      for (const s of document.querySelectorAll(
        "#job-form select[name=model], #job-form select[name=motion]",
      )) {
        if ([...s.options].some((o) => o.value === it.id)) s.value = it.id;
      }
      onClick(it);
    };
    ul.appendChild(li);
  }
}

/** Posts the chosen file: JSON with muscles as a model, other JSON as a motion,
 *  anything else (OpenSim .mot/.sto) as a text/plain motion. */
export async function upload(file, changed) {
  const text = await file.text();
  let doc = null;
  try {
    doc = JSON.parse(text);
  } catch {
    doc = null;
  }
  const motion = !(doc && doc.muscles) && (await hasRoute("/v1/motions"));
  if (!doc && !motion) {
    say(`${file.name} is not JSON`, true);
    return;
  }
  const path = motion ? "/v1/motions" : "/v1/models";
  try {
    const r = await api(path, {
      method: "POST",
      body: text,
      headers: { "content-type": doc ? "application/json" : "text/plain" },
    });
    say(`stored ${motion ? "motion" : "model"} ${r.name || ""} (${r.id})`);
    inputs.selected[motion ? "motion" : "model"] = r.id;
    await refreshInputs(changed);
    if (motion) inspectMotion(r.id);
    else inspectModel(r.id);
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
    <p>Moment arms (cm), red positive, blue negative (hover a cell for its value):</p><div class="heatmap-box" tabindex="0"></div>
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
