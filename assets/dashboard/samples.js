// The activation-samples view (uniform samples of the feasible activation set
// at one direction and alpha): per muscle the sampled marginal (quantiles and
// histogram) inside its exact [lower, upper] range, the correlation heatmap,
// the sampling diagnostics (ESS, R-hat), and histograms of the costs with the
// minimum-sum-of-squares optimum marked.

import { api, esc } from "./api.js";
import { $, caption, downloads, figurePath, rendered, resultPath, tableLinks } from "./panel.js";
import { el, heatmap, histogram } from "./plot.js";
import { css, scale, viridis } from "./scale.js";

/** One muscle's marginal: the exact range as a bar, the p05-p95 and p25-p75
 *  boxes, the median, the sampled extremes, and the histogram as a strip. */
function marginal(task, i, width = 360) {
  const x = (v) => 4 + v * (width - 8);
  const g = el("svg", { viewBox: `0 0 ${width} 26`, class: "marginal", role: "img" });
  const q = task.quantiles;
  g.appendChild(
    el(
      "title",
      {},
      `${task.muscles[i]}: feasible [${task.lower[i].toFixed(3)}, ${task.upper[i].toFixed(3)}], median ${q.p50[i].toFixed(3)}, p05–p95 ${q.p05[i].toFixed(3)}–${q.p95[i].toFixed(3)}`,
    ),
  );
  g.appendChild(el("rect", { x: 4, y: 10, width: width - 8, height: 6, fill: "#eee" }));
  g.appendChild(
    el("rect", {
      x: x(task.lower[i]),
      y: 8,
      width: Math.max(1.5, x(task.upper[i]) - x(task.lower[i])),
      height: 10,
      fill: "#c6dbef",
      class: "feasible",
    }),
  );
  const edges = task.histogram.edges[i];
  const counts = task.histogram.counts[i];
  const top = Math.max(1, ...counts);
  counts.forEach((c, k) => {
    if (!c) return;
    g.appendChild(
      el("rect", {
        x: x(edges[k]),
        y: 18 - 16 * (c / top),
        width: Math.max(0.5, x(edges[k + 1]) - x(edges[k])),
        height: 16 * (c / top),
        fill: css(viridis(0.35)),
        "fill-opacity": 0.55,
      }),
    );
  });
  g.appendChild(
    el("line", {
      x1: x(q.p05[i]),
      x2: x(q.p95[i]),
      y1: 22,
      y2: 22,
      stroke: "#08306b",
      "stroke-width": 1.5,
    }),
  );
  g.appendChild(
    el("rect", {
      x: x(q.p25[i]),
      y: 20,
      width: Math.max(1, x(q.p75[i]) - x(q.p25[i])),
      height: 4,
      fill: "#08306b",
    }),
  );
  g.appendChild(
    el("line", {
      x1: x(q.p50[i]),
      x2: x(q.p50[i]),
      y1: 6,
      y2: 25,
      stroke: "#b2182b",
      "stroke-width": 2,
      class: "median",
    }),
  );
  for (const v of [task.sampled_min[i], task.sampled_max[i]])
    g.appendChild(
      el("line", { x1: x(v), x2: x(v), y1: 6, y2: 20, stroke: "#555", "stroke-dasharray": "1 1" }),
    );
  const o = task.optimum?.activation?.[i];
  if (Number.isFinite(o))
    g.appendChild(el("path", { d: `M${x(o)} 7 l-3.5 -6 h7 z`, fill: "#000", class: "optimum" }));
  return g;
}

/** The activation axis over the marginals' column (same geometry as `marginal`). */
function marginalAxis(width = 360) {
  const x = (v) => 4 + v * (width - 8);
  const g = el("svg", { viewBox: `0 0 ${width} 16`, class: "marginal", "aria-hidden": "true" });
  for (const v of [0, 0.25, 0.5, 0.75, 1]) {
    g.appendChild(el("line", { x1: x(v), x2: x(v), y1: 11, y2: 16, stroke: "#444" }));
    g.appendChild(
      el(
        "text",
        {
          x: x(v),
          y: 9,
          "text-anchor": v === 0 ? "start" : v === 1 ? "end" : "middle",
          "font-size": 10,
          "font-weight": "normal",
        },
        String(v),
      ),
    );
  }
  return g;
}

/** A cost's histogram as served (`{mean, sd, quantiles, histogram: {edges, counts},
 *  at_optimum, optimum_percentile}`), the optimum's value marked. */
function costPlot(name, cost) {
  if (
    cost &&
    cost.histogram &&
    Array.isArray(cost.histogram.edges) &&
    Array.isArray(cost.histogram.counts)
  ) {
    const markers = Number.isFinite(cost.at_optimum)
      ? [
          {
            x: cost.at_optimum,
            label: `optimum ${cost.at_optimum.toPrecision(3)} (${Number(cost.optimum_percentile).toFixed(1)} %ile)`,
          },
        ]
      : [];
    const svg = histogram({
      title: `${COST_LABEL[name] || name} over the samples`,
      xLabel: COST_LABEL[name] || name,
      edges: cost.histogram.edges,
      counts: cost.histogram.counts,
      markers,
    });
    svg.dataset.cost = name;
    return svg;
  }
  const p = document.createElement("pre");
  p.className = "mono";
  p.textContent = `${name}: ${JSON.stringify(cost)}`;
  return p;
}

const COST_LABEL = { sum: "Σ a", sum_sq: "Σ a²", sum_cube: "Σ a³", max: "max a" };
const fixed3 = (v) => (Number.isFinite(v) ? v.toFixed(3) : "–");

export async function samplesView(job, body) {
  const r = await api(resultPath(job.id));
  const tasks = r.tasks || [r];
  body.innerHTML = `<p class="caption" id="sa-caption"></p>
    ${tasks.length > 1 ? `<label>Task <select id="sa-task">${tasks.map((t, k) => `<option value="${k}">${k}: (${t.direction.map((v) => v.toFixed(2)).join(", ")}), α = ${t.alpha}</option>`).join("")}</select></label>` : ""}
    <div id="sa-body"></div><p class="downloads" id="downloads"></p>`;
  const show = (k) => {
    const t = tasks[k];
    $("sa-caption").textContent =
      // One task's direction and α are in the caption already; a task of several is named here.
      `${caption(job, t.n_samples, "samples")}${tasks.length > 1 ? ` · task ${k}: d (${t.direction.map((v) => +v.toFixed(3)).join(", ")}), α ${t.alpha}` : ""} · status ${t.status}` +
      (t.status === "ok" ? ` · ${t.chains} chains · set dimension ${t.dimension}` : "");
    const box = $("sa-body");
    if (t.status !== "ok") {
      // empty, point or unbounded: nothing was sampled.
      box.innerHTML =
        `<p class="warn">Not sampled: ${esc(t.status)}${t.reason ? ` (${esc(t.reason)})` : ""}.</p>` +
        (t.point
          ? `<pre class="mono">${esc(t.muscles.map((m, i) => `${m} ${fixed3(t.point[i])}`).join("\n"))}</pre>`
          : "");
      downloads("downloads", [["JSON", resultPath(job.id), `${job.id}.json`]]);
      rendered();
      return;
    }
    const opt = t.optimum || {};
    const fixed = new Set(t.fixed_muscles || []);
    box.innerHTML = `<h3>Marginals inside each muscle's exact feasible range</h3>
      <p class="caption">Pale bar: [lower, upper] from the LP; strip: histogram of the samples; dark box: p25–p75, line p05–p95; red: median; dotted: sampled extremes; black triangle: the min-sum-of-squares optimum.</p>
      <div class="table-box" tabindex="0"><table id="sa-table"><tr><th scope="col">muscle</th><th scope="col" id="sa-axis">marginal (activation)</th><th scope="col">mean ± SD</th><th scope="col">optimum (percentile)</th><th scope="col">ESS</th><th scope="col">R̂</th></tr>
      ${t.muscles
        .map(
          (
            m,
            i,
          ) => `<tr data-muscle="${esc(m)}"><th scope="row">${esc(m)}${fixed.has(m) ? " (fixed)" : ""}</th><td class="marginal-cell"></td><td class="mono">${fixed3(t.mean[i])} ± ${fixed3(t.sd[i])}</td>
        <td class="mono">${opt.activation ? `${fixed3(opt.activation[i])} (${Number.isFinite(opt.marginal_percentile?.[i]) ? opt.marginal_percentile[i].toFixed(0) : "–"})` : "–"}</td>
        <td class="mono">${Number.isFinite(t.ess[i]) ? Math.round(t.ess[i]) : "–"}</td><td class="mono${t.rhat[i] > 1.01 ? " warn" : ""}">${fixed3(t.rhat[i])}</td></tr>`,
        )
        .join("")}</table></div>
      <h3>Correlation of the sampled activations</h3>
      <p class="caption">Pearson correlation over all samples: blue −1, white 0, red +1; grey: a fixed muscle.</p>
      <div id="sa-corr" class="heatmap-box"></div>
      <p><output id="sa-corr-readout" class="readout mono" aria-live="polite"></output></p>
      <h3>Costs over the samples (red: the min-sum-of-squares optimum)</h3>
      <p id="sa-optimum"></p>
      <div id="sa-costs" class="plots"></div>`;
    $("sa-axis").append(document.createElement("br"), marginalAxis());
    box.querySelectorAll(".marginal-cell").forEach((td, i) => td.appendChild(marginal(t, i)));
    $("sa-corr").appendChild(
      heatmap({
        title: "Correlation of the sampled activations (blue −1, white 0, red +1)",
        rows: t.muscles,
        cols: t.muscles,
        values: t.correlation.map((row) => row.map((v) => (v == null ? NaN : v))),
        sc: scale(-1, 1, "diverging"),
        barLabel: "Pearson correlation",
        out: $("sa-corr-readout"),
        label: 60,
        cell: Math.max(10, Math.min(24, Math.floor(560 / t.muscles.length))),
      }),
    );
    const costs = t.costs || {};
    for (const name of ["sum", "sum_sq", "sum_cube", "max"])
      if (costs[name] !== undefined) $("sa-costs").appendChild(costPlot(name, costs[name]));
    if (Number.isFinite(costs.optimum_percentile)) {
      // optimum_percentile is served in percent (0-100).
      $("sa-optimum").textContent =
        `The min-sum-of-squares optimum (Σ a² = ${Number(costs.optimum_sum_sq).toPrecision(4)}) lies at percentile ${Number(costs.optimum_percentile).toFixed(1)} of the sampled sums of squares.`;
    }
    // The samples table and the server's figures of this task, beside the JSON.
    const q = `?task=${k}`;
    downloads("downloads", [
      ...["sample_marginals", "sample_correlation", "sample_costs"].map((f) => [
        `${f.slice(7)} SVG`,
        figurePath(job.id, `${f}.svg`, q),
        `${f}-task-${k}.svg`,
      ]),
      ...tableLinks(job, "samples "),
      ["JSON", resultPath(job.id), `${job.id}.json`],
    ]);
    rendered();
  };
  if ($("sa-task")) $("sa-task").onchange = (e) => show(+e.target.value);
  show(0);
}
