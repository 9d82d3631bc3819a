// The activation-samples view (uniform samples of the feasible activation set
// at one direction and alpha): per muscle the sampled marginal (quantiles and
// histogram) inside its exact [lower, upper] range, the correlation heatmap,
// the sampling diagnostics (ESS, R-hat), and histograms of the costs with the
// minimum-sum-of-squares optimum marked.

import { api, esc } from './api.js';
import { $, caption, downloads, rendered, resultPath } from './panel.js';
import { el, heatmap, histogram } from './plot.js';
import { css, scale, viridis } from './scale.js';

/** One muscle's marginal: the exact range as a bar, the p05-p95 and p25-p75
 *  boxes, the median, the sampled extremes, and the histogram as a strip. */
function marginal(task, i, width = 360) {
  const x = (v) => 4 + v * (width - 8);
  const g = el('svg', { viewBox: `0 0 ${width} 26`, class: 'marginal', role: 'img' });
  const q = task.quantiles;
  g.appendChild(el('title', {}, `${task.muscles[i]}: feasible [${task.lower[i].toFixed(3)}, ${task.upper[i].toFixed(3)}], median ${q.p50[i].toFixed(3)}, p05–p95 ${q.p05[i].toFixed(3)}–${q.p95[i].toFixed(3)}`));
  g.appendChild(el('rect', { x: 4, y: 10, width: width - 8, height: 6, fill: '#eee' }));
  g.appendChild(el('rect', { x: x(task.lower[i]), y: 8, width: Math.max(1.5, x(task.upper[i]) - x(task.lower[i])), height: 10, fill: '#c6dbef', class: 'feasible' }));
  const edges = task.histogram.edges[i]; const counts = task.histogram.counts[i];
  const top = Math.max(1, ...counts);
  counts.forEach((c, k) => {
    if (!c) return;
    g.appendChild(el('rect', { x: x(edges[k]), y: 18 - 16 * (c / top), width: Math.max(0.5, x(edges[k + 1]) - x(edges[k])), height: 16 * (c / top), fill: css(viridis(0.35)), 'fill-opacity': 0.55 }));
  });
  g.appendChild(el('line', { x1: x(q.p05[i]), x2: x(q.p95[i]), y1: 22, y2: 22, stroke: '#08306b', 'stroke-width': 1.5 }));
  g.appendChild(el('rect', { x: x(q.p25[i]), y: 20, width: Math.max(1, x(q.p75[i]) - x(q.p25[i])), height: 4, fill: '#08306b' }));
  g.appendChild(el('line', { x1: x(q.p50[i]), x2: x(q.p50[i]), y1: 6, y2: 25, stroke: '#b2182b', 'stroke-width': 2, class: 'median' }));
  for (const v of [task.sampled_min[i], task.sampled_max[i]]) g.appendChild(el('line', { x1: x(v), x2: x(v), y1: 6, y2: 20, stroke: '#555', 'stroke-dasharray': '1 1' }));
  return g;
}

/** A cost's histogram: `{edges, counts}` (other shapes are listed as numbers). */
function costPlot(name, cost, optimum) {
  if (cost && Array.isArray(cost.edges) && Array.isArray(cost.counts)) {
    return histogram({ title: `cost ${name} over the samples`, xLabel: name, edges: cost.edges, counts: cost.counts,
      markers: name === 'sum_sq' && Number.isFinite(optimum) ? [{ x: optimum, label: `optimum ${optimum.toPrecision(3)}` }] : [] });
  }
  const p = document.createElement('pre');
  p.className = 'mono';
  p.textContent = `${name}: ${JSON.stringify(cost)}`;
  return p;
}

export async function samplesView(job, body) {
  const r = await api(resultPath(job.id));
  const tasks = r.tasks || [r];
  body.innerHTML = `<p class="caption" id="sa-caption"></p>
    ${tasks.length > 1 ? `<label>Task <select id="sa-task">${tasks.map((t, k) => `<option value="${k}">${k}: (${t.direction.map((v) => v.toFixed(2)).join(', ')}), α = ${t.alpha}</option>`).join('')}</select></label>` : ''}
    <div id="sa-body"></div><p class="downloads" id="downloads"></p>`;
  const show = (k) => {
    const t = tasks[k];
    $('sa-caption').textContent = `${caption(job, t.n_samples, 'samples')} · direction (${t.direction.map((v) => v.toFixed(3)).join(', ')}), α = ${t.alpha}, status ${t.status}`;
    const box = $('sa-body');
    box.innerHTML = `<h3>Marginals inside each muscle's exact feasible range (bar: [lower, upper]; strip: histogram; box: p25–p75, line p05–p95; red: median; dotted: sampled extremes)</h3>
      <div class="table-box" tabindex="0"><table id="sa-table"><tr><th scope="col">muscle</th><th scope="col">marginal</th><th scope="col">mean ± SD</th><th scope="col">ESS</th><th scope="col">R̂</th></tr>
      ${t.muscles.map((m, i) => `<tr><th scope="row">${esc(m)}</th><td class="marginal-cell"></td><td class="mono">${t.mean[i].toFixed(3)} ± ${t.sd[i].toFixed(3)}</td>
        <td class="mono">${Math.round(t.ess[i])}</td><td class="mono${t.rhat[i] > 1.01 ? ' warn' : ''}">${t.rhat[i].toFixed(3)}</td></tr>`).join('')}</table></div>
      <div class="plots"><div id="sa-corr" class="plot-box"></div><div id="sa-costs" class="plots"></div></div>`;
    box.querySelectorAll('.marginal-cell').forEach((td, i) => td.appendChild(marginal(t, i)));
    $('sa-corr').appendChild(heatmap({ title: 'Correlation of the sampled activations (blue −1, white 0, red +1)', rows: t.muscles, cols: t.muscles, values: t.correlation, sc: scale(-1, 1, 'diverging'), cell: Math.max(10, Math.min(24, Math.floor(560 / t.muscles.length))) }));
    const costs = t.costs || {};
    for (const name of ['sum', 'sum_sq', 'sum_cube', 'max']) if (costs[name] !== undefined) $('sa-costs').appendChild(costPlot(name, costs[name], costs.optimum_sum_sq));
    if (Number.isFinite(costs.optimum_percentile)) {
      const p = document.createElement('p');
      p.textContent = `The min-sum-of-squares optimum (${Number(costs.optimum_sum_sq).toPrecision(4)}) lies at percentile ${(100 * costs.optimum_percentile).toFixed(1)} of the sampled sums of squares.`;
      $('sa-costs').appendChild(p);
    }
    downloads('downloads', [['JSON', resultPath(job.id), `${job.id}.json`]]);
    rendered();
  };
  if ($('sa-task')) $('sa-task').onchange = (e) => show(+e.target.value);
  show(0);
}
