// Jobs: a form per kind (fields with the server's defaults; the server's
// validation messages shown next to the field they name), the job list with
// progress bars (polled), cancel, view.

import { ApiError, api, esc, say } from "./api.js";
import { inputs } from "./inputs.js";
import { defaultOf, kindNames } from "./kinds.js";
import {
  FormError,
  clean,
  directions,
  field,
  json,
  limits,
  list,
  model,
  motion,
  num,
  number,
  numberOf,
  opts,
  raw,
  readDirections,
  select,
  solver,
  text,
  vector,
} from "./form.js";

import { MOTION_KINDS, motionParameters } from "./motionform.js";

/** Form fields of each kind; `read` turns the form into the request body. */
export const KINDS = {
  vectormap: {
    fields: () =>
      model() +
      directions(2000) +
      text(
        "alphas",
        "/alphas",
        'Alphas (list, or "exact")',
        defaultOf("vectormap", "/alphas"),
        22,
      ) +
      `<span data-when-alphas="exact">${num("alpha_min", "/alpha_min", "Exact from α", defaultOf("vectormap", "/alpha_min"))}</span>` +
      text("muscles", "/muscles", "Muscles (blank: all)", "", 18, "flexor,extensor") +
      limits() +
      solver("vectormap"),
    read: (f) => {
      const a = raw(f, "alphas");
      const exact = a === "exact";
      return clean({
        model: f.model.value,
        directions: readDirections(f),
        alphas: exact ? "exact" : a ? list(a).map(number) : undefined,
        alpha_min: exact ? numberOf(f, "alpha_min") : undefined,
        muscles: raw(f, "muscles") ? list(raw(f, "muscles")) : undefined,
        activation_limits: json(f, "limits", "/activation_limits"),
        solver: f.solver.value,
      });
    },
  },
  vectormap_stats: {
    fields: () =>
      field(
        "/models",
        "Models (two or more)",
        `<select name="models" multiple size="4">${opts(inputs.models)}</select>`,
      ) +
      directions(1000) +
      text(
        "alphas",
        "/alphas",
        "Alphas for bound statistics (blank: max force only)",
        "",
        22,
        "0.9,1.0",
      ) +
      solver("vectormap_stats"),
    read: (f) =>
      clean({
        models: [...f.models.selectedOptions].map((o) => o.value),
        directions: readDirections(f),
        alphas: raw(f, "alphas") ? list(raw(f, "alphas")).map(number) : undefined,
        solver: f.solver.value,
      }),
  },
  fiber_velocity: {
    fields: () =>
      model() +
      motion() +
      num(
        "threshold",
        "/threshold",
        "Threshold (fibre lengths/s)",
        defaultOf("fiber_velocity", "/threshold"),
      ) +
      `<fieldset><legend>Monte Carlo (iterations 0: nominal only)</legend>
        ${num("iterations", "/monte_carlo/iterations", "Iterations", defaultOf("fiber_velocity", "/monte_carlo/iterations"), 1)}
        ${num("spread", "/monte_carlo/moment_arm_spread", "Moment-arm spread", defaultOf("fiber_velocity", "/monte_carlo/moment_arm_spread"))}
        ${num("length_spread", "/monte_carlo/fiber_length_spread", "Fibre-length spread", defaultOf("fiber_velocity", "/monte_carlo/fiber_length_spread"))}
        ${num("seed", "/monte_carlo/seed", "Seed", defaultOf("fiber_velocity", "/monte_carlo/seed"), 1)}</fieldset>` +
      select(
        "quantity",
        "/convergence_quantity",
        "Convergence quantity",
        ["peak_lengthening", "peak_shortening", "peak_magnitude"],
        defaultOf("fiber_velocity", "/convergence_quantity"),
      ) +
      text("conv_muscle", "/convergence_muscle", "Convergence muscle (blank: auto)", "", 12),
    read: (f) =>
      clean({
        model: f.model.value,
        motion: f.motion.value,
        threshold: numberOf(f, "threshold"),
        monte_carlo:
          numberOf(f, "iterations") === 0
            ? undefined
            : clean({
                iterations: numberOf(f, "iterations"),
                moment_arm_spread: numberOf(f, "spread"),
                fiber_length_spread: numberOf(f, "length_spread"),
                seed: numberOf(f, "seed"),
              }),
        convergence_quantity: f.quantity.value,
        convergence_muscle: raw(f, "conv_muscle") || undefined,
      }),
  },
  polytope: {
    fields: () =>
      model() +
      text(
        "slice_normal",
        "/slice_normal",
        "Slice plane normal x,y,z (blank: no slice)",
        "0,0,1",
        10,
      ) +
      num("tolerance", "/tolerance", "Relative tolerance", defaultOf("polytope", "/tolerance")) +
      limits(),
    read: (f) =>
      clean({
        model: f.model.value,
        slice_normal: vector(raw(f, "slice_normal")),
        tolerance: numberOf(f, "tolerance"),
        activation_limits: json(f, "limits", "/activation_limits"),
      }),
  },
  force_monte_carlo: {
    fields: () =>
      model() +
      directions(200) +
      num("iterations", "/iterations", "Iterations", 100, 1) +
      num("spread", "/moment_arm_spread", "Moment-arm spread", 0.25) +
      num(
        "force_spread",
        "/max_force_spread",
        "Max-force spread",
        defaultOf("force_monte_carlo", "/max_force_spread"),
      ) +
      num("seed", "/seed", "Seed", defaultOf("force_monte_carlo", "/seed"), 1) +
      limits(),
    read: (f) =>
      clean({
        model: f.model.value,
        directions: readDirections(f),
        iterations: numberOf(f, "iterations"),
        moment_arm_spread: numberOf(f, "spread"),
        max_force_spread: numberOf(f, "force_spread"),
        seed: numberOf(f, "seed"),
        activation_limits: json(f, "limits", "/activation_limits"),
      }),
  },
  optimum: {
    fields: () =>
      model() +
      text("direction", "/direction", "Direction x,y,z", "-1,0,0", 10) +
      num("alpha", "/alpha", "α (fraction of max force)", 0.9) +
      limits(),
    read: (f) =>
      clean({
        model: f.model.value,
        direction: vector(raw(f, "direction")),
        alpha: numberOf(f, "alpha"),
        activation_limits: json(f, "limits", "/activation_limits"),
      }),
  },
  activation_samples: {
    fields: () =>
      model() +
      text("direction", "/direction", "Direction x,y,z", "-1,0,0", 10) +
      num("alpha", "/alpha", "α (fraction of max force)", 0.7) +
      num("samples", "/samples", "Samples", defaultOf("activation_samples", "/samples"), 1) +
      num("chains", "/chains", "Chains", defaultOf("activation_samples", "/chains"), 1) +
      select(
        "walk",
        "/walk",
        "Walk",
        ["hit_and_run", "coordinate_hit_and_run"],
        defaultOf("activation_samples", "/walk"),
      ) +
      num("seed", "/seed", "Seed", defaultOf("activation_samples", "/seed"), 1) +
      limits(),
    read: (f) =>
      clean({
        model: f.model.value,
        direction: vector(raw(f, "direction")),
        alpha: numberOf(f, "alpha"),
        samples: numberOf(f, "samples"),
        chains: numberOf(f, "chains"),
        walk: f.walk.value,
        seed: numberOf(f, "seed"),
        activation_limits: json(f, "limits", "/activation_limits"),
      }),
  },
  ...MOTION_KINDS,
};

/** Shows each error next to the field whose path is its longest prefix; the rest under the form. */
function showErrors(errors) {
  const form = document.getElementById("job-form");
  for (const s of form.querySelectorAll(".field-error")) s.textContent = "";
  for (const l of form.querySelectorAll("label.invalid")) l.classList.remove("invalid");
  const rest = [];
  const labels = [...form.querySelectorAll("label[data-path]")].filter(
    (l) => l.offsetParent !== null,
  );
  for (const e of errors) {
    const p = e.path || "";
    let best = null;
    for (const l of labels) {
      const lp = l.dataset.path;
      if ((p === lp || p.startsWith(`${lp}/`)) && (!best || lp.length > best.dataset.path.length))
        best = l;
    }
    if (best) {
      best.classList.add("invalid");
      const s = best.querySelector(".field-error");
      s.textContent =
        (s.textContent ? `${s.textContent}; ` : "") +
        (p === best.dataset.path ? e.message : `${p}: ${e.message}`);
    } else rest.push(`${p || "request"}: ${e.message}`);
  }
  const box = document.getElementById("job-errors");
  box.innerHTML = rest.map((r) => `<li>${esc(r)}</li>`).join("");
  box.hidden = !rest.length;
}

/** Shows only the direction inputs of the chosen set, and alpha_min only for exact curves. */
function toggleParts() {
  const form = document.getElementById("job-form");
  const kind = form.dir_kind ? form.dir_kind.value : "";
  for (const el of form.querySelectorAll("[data-when]"))
    el.hidden = !el.dataset.when.split(" ").includes(kind);
  const exact = form.alphas && form.alphas.value.trim() === "exact";
  for (const el of form.querySelectorAll("[data-when-alphas]")) el.hidden = !exact;
}

/** Builds the kind selector and the fields of the chosen kind. */
export function initForm(onSubmitted) {
  const kind = document.getElementById("job-kind");
  kind.onchange = renderFields;
  const form = document.getElementById("job-form");
  form.oninput = toggleParts;
  form.onsubmit = async (ev) => {
    ev.preventDefault();
    let body;
    try {
      body = { kind: kind.value, ...KINDS[kind.value].read(form) };
    } catch (e) {
      if (e instanceof FormError) {
        showErrors([{ path: e.path, message: e.message }]);
        say("not submitted: see the form", true);
        return;
      }
      throw e;
    }
    try {
      const job = await api("/v1/jobs", { json: body });
      showErrors([]);
      say(job.cached ? `job ${job.id} was already computed` : `submitted ${job.id}`);
      watch(job.id);
      onSubmitted(job);
    } catch (e) {
      if (e instanceof ApiError && e.problem.errors && e.problem.errors.length)
        showErrors(e.problem.errors);
      else showErrors([{ path: "", message: e.message }]);
      say(`not submitted (HTTP ${e.status || "?"}): see the form`, true);
    }
  };
  renderFields();
}

/** Re-renders the fields (after the model or motion lists change). */
export function renderFields() {
  const select = document.getElementById("job-kind");
  // The kinds the server runs that have a form here (every form until they load).
  const served = kindNames().filter((k) => KINDS[k]);
  const names = served.length ? served : Object.keys(KINDS);
  if ([...select.options].map((o) => o.value).join() !== names.join()) {
    const was = select.value;
    select.innerHTML = names.map((k) => `<option>${k}</option>`).join("");
    if (names.includes(was)) select.value = was;
  }
  const kind = select.value;
  document.getElementById("job-fields").innerHTML = KINDS[kind].fields();
  showErrors([]);
  toggleParts();
}

let timer = null;
const live = (j) => j.status === "queued" || j.status === "running";

const LABELS = "musclefeas.labels";
const labels = () => {
  try {
    return JSON.parse(localStorage.getItem(LABELS) || "{}");
  } catch {
    return {};
  }
};
function setLabel(id, text) {
  const all = labels();
  if (text) all[id] = text;
  else delete all[id];
  localStorage.setItem(LABELS, JSON.stringify(all));
}

/** The one-direction exact jobs the vectormap view submits for its curves. */
export const isHelper = (j) =>
  j.kind === "vectormap" &&
  j.params.alphas === "exact" &&
  (j.params.directions?.points || []).length === 1;

/** Helper id -> the vectormap job it was submitted for (kept in localStorage). */
const HELPERS = "musclefeas.helpers";
const helperParents = () => {
  try {
    return JSON.parse(localStorage.getItem(HELPERS) || "{}");
  } catch {
    return {};
  }
};
export function recordHelper(helper, parent) {
  const all = helperParents();
  all[helper] = parent;
  localStorage.setItem(HELPERS, JSON.stringify(all));
}
/** The job `h` serves: the one recorded when it was submitted, else the newest
 *  vectormap job on the same model, muscles, limits and solver (null if none). */
function parentOf(h, jobs) {
  const recorded = jobs.find((j) => j.id === helperParents()[h.id]);
  if (recorded) return recorded;
  const key = (p) => JSON.stringify([p.model, p.muscles, p.activation_limits, p.solver]);
  return (
    jobs.find((j) => j.kind === "vectormap" && !isHelper(j) && key(j.params) === key(h.params)) ||
    null
  );
}
/** Job ids whose helper rows are expanded. */
const expanded = new Set();

const nameOf = (id) =>
  (
    inputs.models.find((m) => m.id === id) ||
    inputs.motions.find((m) => m.id === id) ||
    (inputs.tasks || []).find((m) => m.id === id) ||
    {}
  ).name || (id ? id.slice(0, 10) : "");
function dirs(d) {
  if (!d) return "";
  if (d.fibonacci) return `${d.fibonacci} directions`;
  if (d.circle) return `circle of ${d.circle.count}`;
  return `${(d.points || []).length} direction${(d.points || []).length === 1 ? "" : "s"}`;
}
/** A direction to 3 decimals (the server keeps it normalised to 16 digits). */
const dir3 = (d) => (d || []).map((v) => +Number(v).toFixed(3)).join(", ");
/** The parameters that tell jobs of a kind apart (inputs' names left out). */
export function jobParameters(j) {
  const p = j.params || {};
  const limits =
    p.activation_limits && Object.keys(p.activation_limits).length
      ? `limits ${Object.entries(p.activation_limits)
          .map(([m, v]) => `${m} [${v}]`)
          .join(", ")}`
      : "";
  const parts = (
    {
      vectormap: () => [
        dirs(p.directions),
        p.alphas === "exact"
          ? "exact curves"
          : p.alphas
            ? `α ${[].concat(p.alphas).join(",")}`
            : "",
        p.muscles ? `${p.muscles.length} muscles` : "",
        limits,
      ],
      vectormap_stats: () => [dirs(p.directions), p.alphas ? `α ${p.alphas.join(",")}` : ""],
      fiber_velocity: () => [
        nameOf(p.motion),
        p.monte_carlo ? `${p.monte_carlo.iterations} iterations` : "nominal",
      ],
      force_monte_carlo: () => [
        dirs(p.directions),
        `${p.iterations} iterations`,
        `spread ${p.moment_arm_spread}`,
        limits,
      ],
      optimum: () => [`d (${dir3(p.direction)})`, `α ${p.alpha}`, limits],
      activation_samples: () => [
        p.tasks ? `${p.tasks.length} tasks` : `d (${dir3(p.direction)}) α ${p.alpha}`,
        `${p.samples} samples`,
        limits,
      ],
      polytope: () => [p.slice_normal ? `slice ⊥ (${dir3(p.slice_normal)})` : "", limits],
      ...motionParameters(p, { nameOf, dirs, limits }),
    }[j.kind] || (() => [])
  )();
  return parts.filter(Boolean);
}

/** Model name and the parameters that tell jobs apart. */
export function describeJob(j) {
  const p = j.params || {};
  const models = p.models ? p.models.map(nameOf).join(" + ") : nameOf(p.model);
  return [models, ...jobParameters(j)].filter(Boolean).join(" · ");
}

/** Jobs the form submitted: their view opens when they succeed. */
const watched = new Set();
export const watch = (id) => watched.add(id);

/** Reloads the job list, polling while any job is queued or running. Rows are
 *  kept and updated in place (see `jobRow`), so focus and scroll survive polls. */
export async function refreshJobs(onView, onCompare) {
  clearTimeout(timer);
  const { jobs } = await api("/v1/jobs?limit=100");
  const tbody = document.querySelector("#job-table tbody");
  const names = labels();
  // Helpers are listed under the job they serve, folded until expanded.
  const served = new Map();
  for (const h of jobs.filter(isHelper)) {
    const p = parentOf(h, jobs);
    if (p) served.set(p.id, [...(served.get(p.id) || []), h]);
  }
  const grouped = new Set([...served.values()].flat().map((h) => h.id));
  const rows = jobs
    .filter((j) => !grouped.has(j.id))
    .flatMap((j) => [[j, null], ...(served.get(j.id) || []).map((h) => [h, j])]);
  const reload = () => refreshJobs(onView, onCompare).catch((e) => say(e.message, true));
  const ctx = { names, served, onView, reload };
  // A button rebuilt with its row (its job's status changed) gets the focus back.
  const focused = document.activeElement;
  const refocus = tbody.contains(focused) &&
    focused.dataset.action && [focused.closest("tr").dataset.job, focused.dataset.action];
  const old = new Map([...tbody.children].map((tr) => [tr.dataset.job, tr]));
  let at = tbody.firstElementChild;
  for (const [j, parent] of rows) {
    const tr = jobRow(old.get(j.id), j, parent, ctx);
    old.delete(j.id);
    if (tr === at) at = at.nextElementSibling;
    else tbody.insertBefore(tr, at);
    if (j.status === "succeeded" && watched.delete(j.id)) onView(j);
    if (j.status !== "succeeded" && !live(j)) watched.delete(j.id);
  }
  for (const tr of old.values()) tr.remove();
  if (refocus && !tbody.contains(document.activeElement))
    tbody
      .querySelector(`tr[data-job="${CSS.escape(refocus[0])}"] button[data-action="${refocus[1]}"]`)
      ?.focus();
  fillCompare(
    jobs.filter((j) => j.kind === "vectormap" && j.status === "succeeded" && !isHelper(j)),
    names,
    onCompare,
  );
  if (jobs.some(live)) timer = setTimeout(reload, 400);
}

/** Job `j`'s row (`tr`, or a new one when null): its cells and buttons are
 *  rebuilt only when what they show changes (status, label, helpers, error);
 *  status text and progress are updated in place on every poll. */
function jobRow(tr, j, parent, { names, served, onView, reload }) {
  if (!tr) {
    tr = document.createElement("tr");
    tr.dataset.job = j.id;
  }
  const mine = served.get(j.id);
  const key = JSON.stringify([
    j.status,
    names[j.id] || "",
    parent?.id || "",
    mine?.length || 0,
    expanded.has(j.id),
    j.error || "",
    describeJob(j),
  ]);
  if (tr.dataset.key !== key) {
    tr.dataset.key = key;
    buildRow(tr, j, parent, mine, { names, onView, reload });
  }
  if (parent) tr.hidden = !expanded.has(parent.id);
  const { done, total } = j.progress;
  // After the solving a running job merges its chunks (split sweeps) and stores its result.
  const after = { merging: "merging chunks…", storing: "storing results…" }[
    j.status === "running" && j.phase
  ];
  tr.querySelector("td.status").textContent = after || j.status;
  // No total yet (polytope, velocity before their first pass): an indeterminate bar.
  const bar = tr.querySelector("progress");
  if (total > 0 || !live(j)) {
    bar.max = total || 1;
    bar.value = total ? done : +(j.status === "succeeded");
  } else bar.removeAttribute("value");
  tr.querySelector(".count").textContent = `${done}/${total}`;
  return tr;
}

/** The cells and buttons of job `j`'s row (`mine`: its helper jobs, if any). */
function buildRow(tr, j, parent, mine, { names, onView, reload }) {
  tr.className = parent ? "helper-row" : "";
  if (parent) tr.dataset.parent = parent.id;
  // data-label names each cell where the phone layout shows rows as cards.
  tr.innerHTML = `<td data-label="job">${parent ? '<span aria-hidden="true">└ </span>' : ""}<span class="job-label">${esc(names[j.id] || "")}</span> <span class="mono" title="${esc(j.id)}">${esc(j.id.slice(0, 12))}</span></td><td data-label="kind">${esc(j.kind)}${isHelper(j) ? ` (curve helper${parent ? ` of ${esc(parent.id.slice(0, 12))}` : ""})` : ""}</td>
      <td class="context">${esc(describeJob(j))}</td>
      <td class="status status-${esc(j.status)}" data-label="status" title="${esc(j.error || "")}"></td>
      <td data-label="progress"><progress aria-label="progress of ${esc(j.id)}"></progress> <span class="mono count"></span></td><td class="actions"></td>`;
  const cell = tr.lastElementChild;
  const add = (action, text, cls, label, onclick) => {
    const b = button(text, cls, label, onclick);
    b.dataset.action = action;
    cell.appendChild(b);
    return b;
  };
  if (live(j))
    add("cancel", "cancel", "secondary", `cancel job ${j.id}`, async () => {
      try {
        await api(`/v1/jobs/${j.id}`, { method: "DELETE" });
      } catch (e) {
        say(`cancel: ${e.message}`, true);
      }
      reload();
    });
  if (j.status === "succeeded") add("view", "view", "", `view job ${j.id}`, () => onView(j));
  if (mine) {
    const open = expanded.has(j.id);
    const text = `${open ? "hide" : "show"} curves (${mine.length})`;
    const t = add("helpers", text, "secondary helpers-toggle", `${text} of job ${j.id}`, () => {
      if (expanded.has(j.id)) expanded.delete(j.id);
      else expanded.add(j.id);
      reload();
    });
    t.setAttribute("aria-expanded", String(open));
  }
  add("label", "label", "secondary", `label job ${j.id}`, () => {
    const t = prompt(`Label for ${j.id}`, names[j.id] || "");
    if (t !== null) {
      setLabel(j.id, t.trim());
      reload();
    }
  });
  if (j.status === "failed" && j.error)
    cell.insertAdjacentHTML("beforeend", `<span class="error-text">${esc(j.error)}</span>`);
}

/** The "compare two vectormap jobs" selectors. */
function fillCompare(jobs, names, onCompare) {
  const box = document.getElementById("compare");
  box.hidden = jobs.length < 2;
  const opts2 = (k) =>
    jobs
      .map(
        (j, i) =>
          `<option value="${esc(j.id)}"${i === k ? " selected" : ""}>${esc(names[j.id] || j.id.slice(0, 12))}: ${esc(describeJob(j))}</option>`,
      )
      .join("");
  const a = document.getElementById("compare-a");
  const b = document.getElementById("compare-b");
  const keep = [a.value, b.value];
  a.innerHTML = opts2(0);
  b.innerHTML = opts2(1);
  if (keep[0] && jobs.some((j) => j.id === keep[0])) a.value = keep[0];
  if (keep[1] && jobs.some((j) => j.id === keep[1])) b.value = keep[1];
  document.getElementById("compare-go").onclick = () =>
    onCompare(
      jobs.find((j) => j.id === a.value),
      jobs.find((j) => j.id === b.value),
    );
}

/** Waits for one job to finish (for the dashboard's own small jobs): long
 * polls that answer as soon as it ends, or after 0.25 s with its progress. */
export async function waitJob(id, onProgress = () => {}) {
  for (;;) {
    const j = await api(`/v1/jobs/${id}?wait=0.25`);
    onProgress(j);
    if (!live(j)) return j;
  }
}

function button(text, cls, label, onclick) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = text;
  b.setAttribute("aria-label", label);
  b.className = `small ${cls}`;
  b.onclick = onclick;
  return b;
}
