// Result views: vectormaps (globe, 2-D map, lower/upper bounds side by side,
// exact bound curves for a picked direction), cross-model mean/SD maps, the
// force polytope, Monte Carlo and optimum results, and the server's figures
// (fetched with the token, shown through blob: URLs).

import { api, downloadLink, esc, say, showFigure } from './api.js';
import { curvesSvg } from './curves.js';
import { waitJob } from './jobs.js';
import { colourRaster, directionAt, drawBar, drawMap, latLon, makeGlobe, markMap, nearestRaster } from './sphere.js';

const finiteMax = (v) => v.reduce((m, x) => (Number.isFinite(x) && x > m ? x : m), 0) || 1;
const figurePath = (id, name, query = '') => `/v1/jobs/${id}/figures/${name}${query}`;
const $ = (id) => document.getElementById(id);

/** Counts finished renders (the browser test waits on it). */
function rendered(counter = 'renders') {
  document.body.dataset[counter] = String(+(document.body.dataset[counter] || 0) + 1);
}

/** Called when the dashboard submits a job of its own (app.js refreshes the list). */
let jobsChanged = () => {};
export function onJobsChanged(f) { jobsChanged = f; }

function mapFigure(id, caption, big = false) {
  const [w, h] = big ? [520, 260] : [400, 200];
  return `<figure><canvas id="${id}" width="${w}" height="${h}"></canvas><figcaption>${caption}</figcaption></figure>`;
}
const bar = (id) => `<canvas id="${id}" class="bar" width="70" height="240"></canvas>`;

/** Replaces the contents of element `id` with download links [text, path, filename]. */
function downloads(id, links) {
  const box = $(id);
  box.replaceChildren(document.createTextNode('download: '));
  links.forEach(([text, path, file], i) => {
    if (i) box.append(' · ');
    box.append(downloadLink(text, path, file));
  });
}

/** Shows a succeeded job. */
export async function showJob(job) {
  $('view').hidden = false;
  $('view-title').textContent = `${job.kind} ${job.id}`;
  const body = $('view-body');
  body.innerHTML = '';
  try {
    const view = { vectormap: vectormapView, vectormap_stats: statsView, polytope: polytopeView, fiber_velocity: velocityView,
      force_monte_carlo: monteCarloView, optimum: optimumView }[job.kind];
    await view(job, body);
  } catch (e) {
    say(`cannot show ${job.id}: ${e.message}`, true);
  }
}

async function vectormapView(job, body) {
  const muscles = job.params.muscles || [];
  body.innerHTML = `<div class="controls">
      <label>Map <select id="field"><option value="max_force">max force (N)</option>
        <option value="activation_at_max">activation at max force</option><option value="width_at_max">activation range at max</option></select></label>
      <label>Muscle <select id="muscle">${muscles.map((m) => `<option>${esc(m)}</option>`).join('')}</select></label>
      <label>α <span id="alpha-label"></span><input id="alpha" type="range" min="0" max="0" step="1" value="0"></label>
      <label>Projection <select id="projection"><option>mollweide</option><option>equirectangular</option></select></label>
      <span id="downloads"></span></div>
    <div class="maps"><figure><canvas id="globe" class="globe" width="300" height="300"></canvas><figcaption>drag to rotate</figcaption></figure>
      ${mapFigure('map2d', '2-D projection: click a direction for its exact bound curves', true)}${bar('bar-main')}</div>
    <h3 id="bounds-title"></h3>
    <div class="maps">${mapFigure('lower', 'lower bound')}${mapFigure('upper', 'upper bound')}${bar('bar-bounds')}</div>
    <section id="curves-panel"><h3>Exact bound curves over α for one direction</h3>
      <div class="controls">
        <label>Latitude (°) <input id="pick-lat" type="number" step="any" value="0" size="6"></label>
        <label>Longitude (°) <input id="pick-lon" type="number" step="any" value="180" size="6"></label>
        <label>From α <input id="pick-alpha-min" type="number" step="any" value="0.5" min="0.01" max="0.99"></label>
        <button type="button" id="pick-go">exact curves</button>
        <span id="curves-status" class="mono"></span><span id="curves-downloads"></span>
      </div>
      <div id="curves-plot"></div></section>`;
  const globe = makeGlobe($('globe'));
  let raster = null;
  let data = null;
  let picked = null; // { dir, curves: {muscle: {lower, upper}}, alphaMin, job }
  const load = async () => {
    const m = $('muscle').value;
    data = await api(`/v1/jobs/${job.id}/result${m ? `?muscles=${encodeURIComponent(m)}` : ''}`);
    raster = raster || nearestRaster(data.directions);
    const a = $('alpha');
    if (+a.max !== Math.max(0, data.alphas.length - 1)) { a.max = Math.max(0, data.alphas.length - 1); a.value = a.max; }
    a.disabled = !data.alphas.length;
  };
  const draw = () => {
    const field = $('field').value;
    const m = $('muscle').value;
    const proj = $('projection').value;
    const alphas = data.alphas;
    let values; let lo = 0; let hi = 1; let unit = 'activation';
    if (field === 'max_force') { values = data.max_force; hi = finiteMax(values); unit = 'max force (N)'; }
    else if (field === 'width_at_max') values = data.width_at_max;
    else values = data.activation_at_max.map((row) => row[0]);
    const rgba = colourRaster(raster, values, lo, hi);
    if (globe) globe.setTexture(rgba);
    drawMap($('map2d'), rgba, proj);
    drawBar($('bar-main'), lo, hi, unit);
    const k = +$('alpha').value;
    const b = data.bounds && data.bounds[m];
    if (b && alphas.length) {
      $('alpha-label').textContent = alphas[k];
      $('bounds-title').textContent = `Feasible activation of ${m} at α = ${alphas[k]} of maximal force: lower and upper bounds`;
      drawMap($('lower'), colourRaster(raster, b.lower[k], 0, 1), proj);
      drawMap($('upper'), colourRaster(raster, b.upper[k], 0, 1), proj);
      drawBar($('bar-bounds'), 0, 1, 'activation');
    }
    if (picked) for (const id of ['map2d', 'lower', 'upper']) markMap($(id), proj, picked.dir);
    const q = `?muscle=${encodeURIComponent(m)}&projection=${proj}`;
    downloads('downloads', [
      ['max force PNG', figurePath(job.id, 'max_force.png', `?projection=${proj}`), 'max_force.png'],
      ...(alphas.length ? [['bounds SVG', figurePath(job.id, 'bounds.svg', `${q}&alpha=${alphas[k]}`), `bounds-${m}-${alphas[k]}.svg`],
        ['bounds, all α PNG', figurePath(job.id, 'bounds.png', q), `bounds-${m}.png`]] : []),
      ['CSV', `/v1/jobs/${job.id}/result?format=csv`, `${job.id}.csv`],
    ]);
    rendered();
  };
  const drawCurves = () => {
    if (!picked) return;
    const m = $('muscle').value;
    const c = picked.curves[m];
    const plot = $('curves-plot');
    if (!c) { plot.textContent = `no curves for ${m}`; return; }
    const [lat, lon] = latLon(picked.dir);
    const title = `${m}: feasible activation over α at (${picked.dir.map((v) => v.toFixed(2)).join(', ')}), lat ${lat.toFixed(0)}° lon ${lon.toFixed(0)}°`;
    plot.replaceChildren(curvesSvg(c.lower, c.upper, picked.alphaMin, title));
    plot.dataset.job = picked.job;
    plot.dataset.direction = picked.index;
    const file = `bound_curves-${m}`;
    downloads('curves-downloads', [
      ['SVG', figurePath(picked.job, 'bound_curves.svg', `?muscle=${encodeURIComponent(m)}&direction=${picked.index}`), `${file}.svg`],
      ['PNG', figurePath(picked.job, 'bound_curves.png', `?muscle=${encodeURIComponent(m)}&direction=${picked.index}`), `${file}.png`],
    ]);
    rendered('curves');
  };
  /** Exact curves of `dir`: from this job when it computed them, else from a
   *  one-direction exact job on the same model, muscles, limits and solver. */
  const pick = async (dir) => {
    const status = $('curves-status');
    const [lat, lon] = latLon(dir);
    $('pick-lat').value = lat.toFixed(2);
    $('pick-lon').value = lon.toFixed(2);
    if (job.params.alphas === 'exact') {
      let best = 0; let bd = -Infinity;
      data.directions.forEach((d, i) => { const s = d[0] * dir[0] + d[1] * dir[1] + d[2] * dir[2]; if (s > bd) { bd = s; best = i; } });
      const all = await api(`/v1/jobs/${job.id}/result`);
      const curves = Object.fromEntries(Object.entries(all.bounds).map(([m, b]) => [m, { lower: b.lower_curve[best], upper: b.upper_curve[best] }]));
      picked = { dir: all.directions[best], curves, alphaMin: all.alpha_min, job: job.id, index: best };
      status.textContent = `nearest computed direction #${best}`;
    } else {
      const alphaMin = Number($('pick-alpha-min').value) || 0.5;
      const p = job.params;
      const req = { kind: 'vectormap', model: p.model, directions: { points: [dir] }, alphas: 'exact', alpha_min: alphaMin,
        muscles: p.muscles, activation_limits: p.activation_limits, solver: p.solver };
      status.textContent = 'submitting…';
      const sub = await api('/v1/jobs', { json: req });
      jobsChanged();
      const done = await waitJob(sub.id, (j) => { status.textContent = `${j.id.slice(0, 12)} ${j.status} ${j.progress.done}/${j.progress.total}`; });
      if (done.status !== 'succeeded') throw new Error(`exact curves job ${done.status}: ${done.error || ''}`);
      const r = await api(`/v1/jobs/${sub.id}/result`);
      const curves = Object.fromEntries(Object.entries(r.bounds).map(([m, b]) => [m, { lower: b.lower_curve[0], upper: b.upper_curve[0] }]));
      picked = { dir: r.directions[0], curves, alphaMin: r.alpha_min, job: sub.id, index: 0 };
      status.textContent = `job ${sub.id.slice(0, 12)} done`;
      jobsChanged();
    }
    draw();
    drawCurves();
  };
  const fail = (e) => { $('curves-status').textContent = ''; say(`exact curves: ${e.message}`, true); };
  for (const id of ['map2d', 'lower', 'upper']) {
    const c = $(id);
    c.classList.add('pickable');
    c.onclick = (ev) => {
      const r = c.getBoundingClientRect();
      const d = directionAt($('projection').value, c, ((ev.clientX - r.left) * c.width) / r.width, ((ev.clientY - r.top) * c.height) / r.height);
      if (d) pick(d).catch(fail);
    };
  }
  $('pick-go').onclick = () => {
    const lat = (Number($('pick-lat').value) * Math.PI) / 180; const lon = (Number($('pick-lon').value) * Math.PI) / 180;
    if (!Number.isFinite(lat) || !Number.isFinite(lon)) { say('latitude and longitude must be numbers', true); return; }
    pick([Math.cos(lat) * Math.cos(lon), Math.cos(lat) * Math.sin(lon), Math.sin(lat)]).catch(fail);
  };
  await load();
  draw();
  $('muscle').onchange = async () => { await load(); draw(); drawCurves(); };
  for (const id of ['field', 'alpha', 'projection']) $(id).oninput = draw;
}

async function statsView(job, body) {
  const data = await api(`/v1/jobs/${job.id}/result`);
  const shared = Object.keys(data.bounds || {});
  body.innerHTML = `<p>${data.models.length} models: mean and sample SD of the maximal force in every direction (the paper's Figure 3).
    <span id="downloads"></span></p>
    <div class="maps">${mapFigure('mean', 'mean max force (N)', true)}${bar('bar-mean')}</div>
    <div class="maps">${mapFigure('sd', 'SD of max force (N)', true)}${bar('bar-sd')}</div>
    ${data.alphas.length && shared.length ? `<div class="controls"><label>Muscle <select id="stats-muscle">${shared.map((m) => `<option>${esc(m)}</option>`).join('')}</select></label>
      <label>α <select id="stats-alpha">${data.alphas.map((a, k) => `<option value="${k}">${a}</option>`).join('')}</select></label></div>
      <div class="maps">${mapFigure('mean-lower', 'mean lower bound')}${mapFigure('mean-upper', 'mean upper bound')}${bar('bar-mean-bounds')}</div>` : ''}`;
  const raster = nearestRaster(data.directions);
  for (const [id, values] of [['mean', data.mean_max_force], ['sd', data.sd_max_force]]) {
    const hi = finiteMax(values);
    drawMap($(id), colourRaster(raster, values, 0, hi), 'mollweide');
    drawBar($(`bar-${id}`), 0, hi, 'N');
  }
  const drawBounds = () => {
    const b = data.bounds[$('stats-muscle').value];
    const k = +$('stats-alpha').value;
    drawMap($('mean-lower'), colourRaster(raster, b.mean_lower[k], 0, 1), 'mollweide');
    drawMap($('mean-upper'), colourRaster(raster, b.mean_upper[k], 0, 1), 'mollweide');
    drawBar($('bar-mean-bounds'), 0, 1, 'activation');
  };
  if ($('stats-muscle')) {
    drawBounds();
    $('stats-muscle').onchange = drawBounds;
    $('stats-alpha').onchange = drawBounds;
  }
  downloads('downloads', [
    ['mean PNG', figurePath(job.id, 'mean_max_force.png'), 'mean_max_force.png'],
    ['SD PNG', figurePath(job.id, 'sd_max_force.png'), 'sd_max_force.png'],
    ...(data.alphas.length && shared.length ? [[`mean bounds of ${shared[0]} PNG`, figurePath(job.id, 'bounds.png', `?muscle=${encodeURIComponent(shared[0])}`), `bounds-${shared[0]}.png`]] : []),
    ['JSON', `/v1/jobs/${job.id}/result`, `${job.id}.json`],
  ]);
  rendered();
}

/** Server figures of a job, one <img> each, loaded through blob: URLs. */
async function figures(job, body, names, query = '') {
  for (const n of names) {
    const p = document.createElement('p');
    const img = document.createElement('img');
    img.className = 'figure';
    img.alt = n;
    img.dataset.figure = n;
    p.append(img, ' ', downloadLink('PNG', figurePath(job.id, `${n}.png`, query), `${n}.png`), ' · ',
      downloadLink('SVG', figurePath(job.id, `${n}.svg`, query), `${n}.svg`));
    body.appendChild(p);
    await showFigure(img, figurePath(job.id, `${n}.svg`, query));
  }
}

async function polytopeView(job, body) {
  const r = await api(`/v1/jobs/${job.id}/result`);
  body.innerHTML = `<p>Feasible force set: ${r.n_vertices} vertices, ${r.n_facets} facets, volume ${Number(r.volume).toExponential(3)} N³
    ${r.slice ? `; slice normal to (${r.slice.normal.map((v) => v.toFixed(2)).join(', ')}): area ${Number(r.slice.area).toExponential(3)} N²` : ''}
    (the paper's Figure 2).</p>`;
  await figures(job, body, ['polytope']);
  rendered();
}

async function velocityView(job, body) {
  const r = await api(`/v1/jobs/${job.id}/result`);
  const ex = r.exceeding || [];
  body.innerHTML = `<p>${r.muscles.length} muscles, ${(r.time_s || []).length} intervals; ${ex.length} beyond ±${r.threshold} fibre lengths/s
    ${ex.length ? `: ${ex.slice(0, 12).map((e) => `${esc(e.muscle)} (${Number(e.peak).toFixed(2)})`).join(', ')}${ex.length > 12 ? ', …' : ''}` : ''}.
    ${esc(r.sign_convention || '')}</p>`;
  await figures(job, body, ['velocity_heatmap', 'velocity_traces']);
  rendered();
}

async function monteCarloView(job, body) {
  const r = await api(`/v1/jobs/${job.id}/result`);
  const failures = [].concat(r.failures ?? []).reduce((a, b) => a + (+b || 0), 0);
  const conv = r.convergence_last_10 == null ? 'n/a' : Number(r.convergence_last_10).toPrecision(3);
  body.innerHTML = `<p>Maximal force under uncertain moment arms (spread ±${r.moment_arm_spread}), ${r.iterations} iterations, seed ${r.seed};
    ${failures} failed LPs. Running-mean convergence over the last 10 iterations: ${conv}.</p>
    <div class="maps">${mapFigure('mc-mean', 'Monte Carlo mean max force (N)')}${mapFigure('mc-sd', 'SD of max force (N)')}${bar('bar-mc')}</div>
    <p id="downloads"></p>`;
  const raster = nearestRaster(r.directions);
  const hi = Math.max(finiteMax(r.mean.map(Number)), finiteMax(r.sd.map(Number)));
  for (const [id, values] of [['mc-mean', r.mean], ['mc-sd', r.sd]]) drawMap($(id), colourRaster(raster, values.map((v) => (v == null ? NaN : v)), 0, hi), 'mollweide');
  drawBar($('bar-mc'), 0, hi, 'N');
  downloads('downloads', [['JSON', `/v1/jobs/${job.id}/result`, `${job.id}.json`]]);
  rendered();
}

/** The optimum (min sum of squares) activation of each muscle inside its feasible range. */
async function optimumView(job, body) {
  const r = await api(`/v1/jobs/${job.id}/result`);
  body.innerHTML = `<p>Direction (${r.direction.map((v) => v.toFixed(3)).join(', ')}), α = ${r.alpha}: force ${Number(r.force).toFixed(1)} N of
    ${Number(r.max_force).toFixed(1)} N; sum of squares ${Number(r.sum_squares).toFixed(4)}. Bars: the feasible activation range; dot: the optimum.</p>
    <table id="optimum-table" class="optimum"><tr><th>muscle</th><th>activation range and optimum</th><th>lower</th><th>optimum</th><th>upper</th></tr>
    ${r.muscles.map((m, i) => `<tr><th>${esc(m)}</th><td><div class="range"><div class="feasible" style="left:${100 * r.lower[i]}%;width:${100 * Math.max(0, r.upper[i] - r.lower[i])}%"></div>
      <div class="dot" style="left:${100 * r.activation[i]}%"></div></div></td>
      <td class="mono">${r.lower[i].toFixed(3)}</td><td class="mono">${r.activation[i].toFixed(3)}</td><td class="mono">${r.upper[i].toFixed(3)}</td></tr>`).join('')}</table>
    <p id="downloads"></p>`;
  downloads('downloads', [['JSON', `/v1/jobs/${job.id}/result`, `${job.id}.json`]]);
  rendered();
}
