// The force Monte Carlo view: mean, p05 and p95 of the maximal force on one
// scale, the SD on its own scale (it is a few newtons where the mean is tens),
// and the running mean of the peak force over iterations (convergence).

import { api } from "./api.js";
import { MapState, SphereMap, mapFigure } from "./mapview.js";
import {
  $,
  caption,
  downloads,
  fieldCsv,
  mapControls,
  mapPng,
  peakLongitude,
  rendered,
  resultPath,
  tableLinks,
  wireMapControls,
} from "./panel.js";
import { linePlot } from "./plot.js";
import { magnitudeScale } from "./scale.js";
import { nearestRaster } from "./sphere.js";

const num = (v) => (v == null ? NaN : +v);

export async function monteCarloView(job, body) {
  const r = await api(resultPath(job.id));
  const failures = [].concat(r.failures ?? []).reduce((a, b) => a + (+b || 0), 0);
  const dirs = r.directions;
  const cap = caption(job, dirs.length);
  body.innerHTML = `<p class="caption">${cap} (moment arms scaled by U[1 − ${r.moment_arm_spread}, 1 + ${r.moment_arm_spread})), seed ${r.seed}; ${failures} failed LPs.</p>
    <div class="controls">${mapControls("mc")}</div>
    <div class="maps">${mapFigure("mc-mean", "Monte Carlo mean max force (N)")}${mapFigure("mc-sd", "SD of max force (N), own scale")}</div>
    <div class="maps">${mapFigure("mc-p05", "p05 of max force (N), mean scale")}${mapFigure("mc-p95", "p95 of max force (N), mean scale")}</div>
    <p class="downloads" id="downloads"></p>
    <div id="mc-convergence" class="plot-box"></div>`;
  const state = new MapState();
  const raster = nearestRaster(dirs);
  const [mean, sd, p05, p95] = [r.mean, r.sd, r.p05, r.p95].map((v) => v.map(num));
  const shared = magnitudeScale(mean, p05, p95);
  const maps = [
    ["mc-mean", mean, shared, "mean max force"],
    ["mc-sd", sd, magnitudeScale(sd), "SD of max force"],
    ["mc-p05", p05, shared, "p05 of max force"],
    ["mc-p95", p95, shared, "p95 of max force"],
  ];
  for (const [id, values, sc, label] of maps)
    new SphereMap(id, state).set({ dirs, raster, values, scale: sc, unit: "N", label });
  wireMapControls("mc", state, () => peakLongitude(dirs, mean));
  state.redraw();
  const running = (r.running_mean_peak || []).map(num);
  if (running.length) {
    const last = running[running.length - 1];
    $("mc-convergence").replaceChildren(
      linePlot({
        title: "Running mean of the peak max force over iterations",
        xLabel: "iteration",
        yLabel: "running mean of peak (N)",
        series: [
          {
            name: "running mean",
            xs: running.map((_, i) => i + 1),
            ys: running,
            colour: "#2166ac",
          },
        ],
        hlines: [
          { y: last * 1.01, label: "+1 %" },
          { y: last * 0.99, label: "−1 %" },
        ],
        markers:
          r.convergence_last_10 == null
            ? []
            : [
                {
                  x: running.length,
                  label: `last-10 change ${Number(r.convergence_last_10).toPrecision(2)}`,
                },
              ],
      }),
    );
  }
  downloads("downloads", [
    ...maps.map(([id, values, , label]) => [
      `${label} CSV`,
      fieldCsv(dirs, values, id.slice(3), cap),
      `${id}.csv`,
    ]),
    ["mean PNG", mapPng("mc-mean", cap), "mc-mean.png"],
    ["SD PNG", mapPng("mc-sd", cap), "mc-sd.png"],
    ["p05 PNG", mapPng("mc-p05", cap), "mc-p05.png"],
    ["p95 PNG", mapPng("mc-p95", cap), "mc-p95.png"],
    ...tableLinks(job, "table "),
    ["JSON", resultPath(job.id), `${job.id}.json`],
  ]);
  rendered();
}
