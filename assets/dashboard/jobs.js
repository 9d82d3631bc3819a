// Jobs: a form per kind, the job list with progress bars (polled), cancel, view.

import { api, esc, say } from './api.js';
import { inputs } from './inputs.js';

const opts = (items) => items.map((m) => `<option value="${esc(m.id)}">${esc(m.name)} (${esc(m.id.slice(0, 10))})</option>`).join('');
const model = () => `<label>Model <select name="model">${opts(inputs.models)}</select></label>`;
const directions = (n) => `<label>Directions (Fibonacci) <input name="fibonacci" type="number" min="1" max="200000" value="${n}"></label>`;
const alphas = `<label>Alphas <input name="alphas" value="0.5,0.6,0.7,0.8,0.9,1.0" size="22"></label>`;
const extra = `<label>Extra parameters (JSON) <textarea name="extra" rows="2" cols="36">{}</textarea></label>`;

/** Form fields of each kind; `read` turns the form into the request body. */
const KINDS = {
  vectormap: {
    fields: () => model() + directions(2000) + alphas + `<label>Muscles (blank: all) <input name="muscles" size="18"></label>` + extra,
    read: (f) => ({ model: f.model.value, directions: { fibonacci: +f.fibonacci.value }, alphas: list(f.alphas.value).map(Number), ...(f.muscles.value.trim() ? { muscles: list(f.muscles.value) } : {}) }),
  },
  vectormap_stats: {
    fields: () => `<label>Models (two or more) <select name="models" multiple size="4">${opts(inputs.models)}</select></label>` + directions(1000) + alphas + extra,
    read: (f) => ({ models: [...f.models.selectedOptions].map((o) => o.value), directions: { fibonacci: +f.fibonacci.value }, alphas: list(f.alphas.value).map(Number) }),
  },
  fiber_velocity: {
    fields: () => model() + `<label>Motion <select name="motion">${opts(inputs.motions)}</select></label>
      <label>Monte Carlo iterations <input name="iterations" type="number" min="0" value="1000"></label>
      <label>Moment-arm spread <input name="spread" type="number" step="0.01" value="0.25"></label>
      <label>Seed <input name="seed" type="number" value="1"></label>
      <label>Threshold (lengths/s) <input name="threshold" type="number" step="0.1" value="5"></label>` + extra,
    read: (f) => ({ model: f.model.value, motion: f.motion.value, threshold: +f.threshold.value,
      ...(+f.iterations.value > 0 ? { monte_carlo: { iterations: +f.iterations.value, moment_arm_spread: +f.spread.value, seed: +f.seed.value } } : {}) }),
  },
  polytope: { fields: () => model() + extra, read: (f) => ({ model: f.model.value }) },
  force_monte_carlo: { fields: () => model() + extra, read: (f) => ({ model: f.model.value }) },
  optimum: { fields: () => model() + extra, read: (f) => ({ model: f.model.value }) },
};

const list = (s) => s.split(',').map((t) => t.trim()).filter(Boolean);

/** Builds the kind selector and the fields of the chosen kind. */
export function initForm(onSubmitted) {
  const kind = document.getElementById('job-kind');
  kind.innerHTML = Object.keys(KINDS).map((k) => `<option>${k}</option>`).join('');
  kind.onchange = renderFields;
  document.getElementById('job-form').onsubmit = async (ev) => {
    ev.preventDefault();
    const f = ev.target;
    const spec = KINDS[kind.value];
    let body;
    try {
      body = { kind: kind.value, ...spec.read(f), ...JSON.parse(f.extra.value || '{}') };
    } catch (e) { say(`extra parameters: ${e.message}`, true); return; }
    try {
      const job = await api('/v1/jobs', { json: body });
      say(job.cached ? `job ${job.id} was already computed` : `submitted ${job.id}`);
      onSubmitted(job);
    } catch (e) { say(`not submitted: ${e.message}`, true); }
  };
  renderFields();
}

/** Re-renders the fields (after the model or motion lists change). */
export function renderFields() {
  const kind = document.getElementById('job-kind').value;
  document.getElementById('job-fields').innerHTML = KINDS[kind].fields();
}

let timer = null;

/** Reloads the job list, polling while any job is queued or running. */
export async function refreshJobs(onView) {
  clearTimeout(timer);
  const { jobs } = await api('/v1/jobs?limit=50');
  const tbody = document.querySelector('#job-table tbody');
  tbody.innerHTML = '';
  for (const j of jobs) {
    const tr = document.createElement('tr');
    tr.dataset.job = j.id;
    const { done, total } = j.progress;
    const live = j.status === 'queued' || j.status === 'running';
    tr.innerHTML = `<td class="mono" title="${esc(j.id)}">${esc(j.id.slice(0, 12))}</td><td>${esc(j.kind)}</td>
      <td class="status status-${j.status}" title="${esc(j.error || '')}">${j.status}</td>
      <td><progress max="${total || 1}" value="${done}"></progress> <span class="mono">${done}/${total}</span></td><td></td>`;
    const cell = tr.lastElementChild;
    if (live) cell.appendChild(button('cancel', 'secondary', async () => { await api(`/v1/jobs/${j.id}`, { method: 'DELETE' }); refreshJobs(onView); }));
    if (j.status === 'succeeded') cell.appendChild(button('view', '', () => onView(j)));
    tbody.appendChild(tr);
  }
  if (jobs.some((j) => j.status === 'queued' || j.status === 'running')) {
    timer = setTimeout(() => refreshJobs(onView).catch((e) => say(e.message, true)), 400);
  }
}

function button(text, cls, onclick) {
  const b = document.createElement('button');
  b.type = 'button';
  b.textContent = text;
  b.className = `small ${cls}`;
  b.onclick = onclick;
  return b;
}
