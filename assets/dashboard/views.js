// Result views: vectormaps (globe, 2-D map, lower/upper bounds side by side),
// cross-model mean/SD maps, and the server's figures for the other kinds.

import { api, esc, say } from './api.js';
import { colourRaster, drawBar, drawMap, makeGlobe, nearestRaster } from './sphere.js';

const finiteMax = (v) => v.reduce((m, x) => (Number.isFinite(x) && x > m ? x : m), 0) || 1;
const figureUrl = (job, name) => `/v1/jobs/${job.id}/figures/${name}`;

/** Counts finished renders (the browser test waits on it). */
function rendered() {
  document.body.dataset.renders = String(+(document.body.dataset.renders || 0) + 1);
}

function mapFigure(id, caption, big = false) {
  const [w, h] = big ? [520, 260] : [400, 200];
  return `<figure><canvas id="${id}" width="${w}" height="${h}"></canvas><figcaption>${caption}</figcaption></figure>`;
}
const bar = (id) => `<canvas id="${id}" class="bar" width="70" height="240"></canvas>`;

/** Shows a succeeded job. */
export async function showJob(job) {
  document.getElementById('view').hidden = false;
  document.getElementById('view-title').textContent = `${job.kind} ${job.id}`;
  const body = document.getElementById('view-body');
  try {
    if (job.kind === 'vectormap') await vectormapView(job, body);
    else if (job.kind === 'vectormap_stats') await statsView(job, body);
    else figuresView(job, body);
  } catch (e) {
    say(`cannot show ${job.id}: ${e.message}`, true);
  }
}

async function vectormapView(job, body) {
  const muscles = job.params.muscles || [];
  const alphas = job.params.alphas || [];
  body.innerHTML = `<div class="controls">
      <label>Map <select id="field"><option value="max_force">max force (N)</option>
        <option value="activation_at_max">activation at max force</option><option value="width_at_max">activation range at max</option></select></label>
      <label>Muscle <select id="muscle">${muscles.map((m) => `<option>${esc(m)}</option>`).join('')}</select></label>
      <label>α <span id="alpha-label"></span><input id="alpha" type="range" min="0" max="${Math.max(0, alphas.length - 1)}" step="1" value="${Math.max(0, alphas.length - 1)}" ${alphas.length ? '' : 'disabled'}></label>
      <label>Projection <select id="projection"><option>mollweide</option><option>equirectangular</option></select></label>
      <span id="downloads"></span></div>
    <div class="maps"><figure><canvas id="globe" class="globe" width="300" height="300"></canvas><figcaption>drag to rotate</figcaption></figure>
      ${mapFigure('map2d', '2-D projection', true)}${bar('bar-main')}</div>
    <h3 id="bounds-title"></h3>
    <div class="maps">${mapFigure('lower', 'lower bound')}${mapFigure('upper', 'upper bound')}${bar('bar-bounds')}</div>`;
  const $ = (id) => document.getElementById(id);
  const globe = makeGlobe($('globe'));
  let raster = null;
  let data = null;
  const load = async () => {
    const m = $('muscle').value;
    data = await api(`/v1/jobs/${job.id}/result${m ? `?muscles=${encodeURIComponent(m)}` : ''}`);
    raster = raster || nearestRaster(data.directions);
  };
  const draw = () => {
    const field = $('field').value;
    const m = $('muscle').value;
    const proj = $('projection').value;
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
    const q = `?muscle=${encodeURIComponent(m)}&projection=${proj}`;
    $('downloads').innerHTML = `figures: <a href="${figureUrl(job, 'max_force.png')}?projection=${proj}">max force PNG</a>
      · <a href="${figureUrl(job, 'bounds.svg')}${q}${alphas.length ? `&alpha=${alphas[k]}` : ''}">bounds SVG</a>
      · <a href="${figureUrl(job, 'bounds.png')}${q}">bounds, all α PNG</a> · <a href="/v1/jobs/${job.id}/result?format=csv">CSV</a>`;
    rendered();
  };
  await load();
  draw();
  $('muscle').onchange = async () => { await load(); draw(); };
  for (const id of ['field', 'alpha', 'projection']) $(id).oninput = draw;
}

async function statsView(job, body) {
  const data = await api(`/v1/jobs/${job.id}/result?alphas=${(job.params.alphas || []).slice(-1).join(',')}`);
  body.innerHTML = `<p>${data.models.length} models: mean and sample SD of the maximal force in every direction (the paper's Figure 3).</p>
    <div class="maps">${mapFigure('mean', 'mean max force (N)', true)}${bar('bar-mean')}</div>
    <div class="maps">${mapFigure('sd', 'SD of max force (N)', true)}${bar('bar-sd')}</div>`;
  const raster = nearestRaster(data.directions);
  for (const [id, values] of [['mean', data.mean_max_force], ['sd', data.sd_max_force]]) {
    const hi = finiteMax(values);
    drawMap(document.getElementById(id), colourRaster(raster, values, 0, hi), 'mollweide');
    drawBar(document.getElementById(`bar-${id}`), 0, hi, 'N');
  }
  rendered();
}

const FIGURES = { fiber_velocity: ['velocity_heatmap', 'velocity_traces'], polytope: ['polytope'] };

function figuresView(job, body) {
  const names = FIGURES[job.kind] || [];
  body.innerHTML = names.map((n) => `<p><img class="figure" alt="${n}" src="${figureUrl(job, `${n}.svg`)}"></p>`).join('')
    + `<p><a href="/v1/jobs/${job.id}/result">result JSON</a></p>`;
  rendered();
}

