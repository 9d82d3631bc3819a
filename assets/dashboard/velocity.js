// The fibre-velocity view (the paper's Figure 7): per muscle the fraction of
// Monte Carlo iterations beyond the threshold, traces of the chosen muscles
// coloured by the joint they mostly cross (p05-p95 band, threshold lines, the
// instant of the largest |v| of the shown traces marked: motions carry no
// events, so no release instant is claimed), a time cursor reading every
// trace, the running-mean convergence, the motion's joint angles, and the
// server's heatmap.

import { api, esc, showFigure } from "./api.js";
import {
  $,
  caption,
  downloads,
  figurePath,
  loading,
  rendered,
  resultPath,
  tableLinks,
} from "./panel.js";
import { linePlot, timeCursor } from "./plot.js";

/** Categorical colours per joint (Okabe-Ito, readable on white). */
const JOINT = [
  "#0072B2",
  "#D55E00",
  "#009E73",
  "#CC79A7",
  "#E69F00",
  "#56B4E9",
  "#000000",
  "#8c564b",
];
const DASH = ["", "6 3", "2 2", "8 3 2 3"];

/** Index of the dof with the largest |moment arm| of each muscle. */
export function jointOf(model) {
  return model.muscles.map((_, j) => {
    let best = 0;
    model.moment_arms.forEach((row, i) => {
      if (Math.abs(row[j]) > Math.abs(model.moment_arms[best][j])) best = i;
    });
    return best;
  });
}

export async function velocityView(job, body) {
  const [r, model, motion] = await Promise.all([
    api(resultPath(job.id)),
    api(`/v1/models/${job.params.model}`),
    api(`/v1/motions/${job.params.motion}`),
  ]);
  const mc = r.monte_carlo || {};
  const t = r.time_s;
  const joints = jointOf(model);
  const jointOfMuscle = Object.fromEntries(model.muscles.map((m, j) => [m.name, joints[j]]));
  const peak = (m) => Math.max(...r.nominal[m].map(Math.abs));
  const frac = (m) => (mc[m] ? mc[m].exceed_fraction : NaN);
  const byRisk = [...r.muscles].sort((a, b) => frac(b) - frac(a) || peak(b) - peak(a));
  const defaults = new Set(byRisk.slice(0, 6));
  const cap = caption(job, t.length, "intervals");
  body.innerHTML = `<p class="caption">${esc(cap)} · threshold ±${r.threshold} fibre lengths/s${r.monte_carlo_info ? ` · Monte Carlo moment-arm spread ${r.monte_carlo_info.moment_arm_spread}` : ""}. ${esc(r.sign_convention || "")}</p>
    <h3>Fraction of iterations beyond the threshold</h3>
    <div class="table-box" tabindex="0"><table id="exceed-table"><tr><th scope="col">muscle</th><th scope="col">joint</th><th scope="col">nominal peak |v|</th><th scope="col">fraction of iterations beyond ±${r.threshold}</th></tr>
    ${byRisk
      .map(
        (
          m,
        ) => `<tr><th scope="row"><label class="inline"><input type="checkbox" class="trace-pick" value="${esc(m)}"${defaults.has(m) ? " checked" : ""}> ${esc(m)}</label></th>
      <td>${esc(model.dofs[jointOfMuscle[m]] || "")}</td><td class="mono">${peak(m).toFixed(2)}</td>
      <td>${Number.isFinite(frac(m)) ? `<span class="fraction" style="--f:${frac(m)}"></span> <span class="mono">${(100 * frac(m)).toFixed(1)} %</span>` : "no Monte Carlo"}</td></tr>`,
      )
      .join("")}</table></div>
    <div id="vel-traces" class="plot-box"></div>
    <p class="readout-line"><output id="vel-cursor" class="readout mono" aria-live="polite" data-hint="move over the traces (or focus them and use ← →) to read every trace at one instant">move over the traces (or focus them and use ← →) to read every trace at one instant</output></p>
    <div class="plots"><div id="vel-convergence" class="plot-box"></div><div id="vel-angles" class="plot-box"></div></div>
    <p class="downloads" id="downloads"></p>
    <p><img class="figure" data-figure="velocity_heatmap" alt="Heatmap of every muscle's fibre velocity over the motion (server figure)"></p>`;
  let cur = { index: -1 };
  const drawTraces = () => {
    const chosen = [...body.querySelectorAll(".trace-pick:checked")].map((c) => c.value);
    const perJoint = {};
    const series = chosen.map((m) => {
      const j = jointOfMuscle[m] ?? 0;
      const k = (perJoint[j] = (perJoint[j] ?? -1) + 1);
      return {
        name: `${m} (${model.dofs[j]})`,
        xs: t,
        ys: r.nominal[m],
        colour: JOINT[j % JOINT.length],
        dash: DASH[k % DASH.length],
        band: mc[m] ? [mc[m].p05, mc[m].p95] : null,
      };
    });
    let peakAt = 0;
    let top = -1;
    for (const m of chosen)
      r.nominal[m].forEach((v, i) => {
        if (Math.abs(v) > top) {
          top = Math.abs(v);
          peakAt = i;
        }
      });
    $("vel-traces").replaceChildren(
      series.length
        ? linePlot({
            title: "Fibre velocity: nominal, with the Monte Carlo p05–p95 band",
            width: 900,
            xLabel: "time (s)",
            yLabel: "fibre velocity (l_o/s)",
            series,
            hlines: [
              { y: r.threshold, label: `+${r.threshold}` },
              { y: -r.threshold, label: `−${r.threshold}` },
            ],
            markers: [
              {
                x: t[peakAt],
                label: `largest |v| of the shown traces: ${top.toFixed(1)} at t = ${t[peakAt].toFixed(3)} s`,
              },
            ],
            height: 360,
          })
        : document.createTextNode("choose muscles in the table"),
    );
    const svg = $("vel-traces").querySelector("svg");
    // The cursor's readout is rewritten from the traces now shown (or cleared).
    const read = (k) =>
      `t = ${t[k].toFixed(3)} s: ${series.map((s) => `${s.name} ${Number.isFinite(s.ys[k]) ? s.ys[k].toFixed(2) : "n/a"}`).join(", ")} (l_o/s)`;
    cur = timeCursor(svg, t, $("vel-cursor"), read, { at: cur.index });
    // The traces export holds the muscles shown, not every muscle.
    const q = chosen.length ? `?muscles=${chosen.map(encodeURIComponent).join(",")}` : "";
    downloads("downloads", [
      ["traces SVG", figurePath(job.id, "velocity_traces.svg", q), "velocity_traces.svg"],
      ["traces PNG", figurePath(job.id, "velocity_traces.png", q), "velocity_traces.png"],
      ["heatmap PNG", figurePath(job.id, "velocity_heatmap.png"), "velocity_heatmap.png"],
      ...tableLinks(job),
      ["JSON", resultPath(job.id), `${job.id}.json`],
    ]);
    rendered();
  };
  body.querySelectorAll(".trace-pick").forEach((c) => {
    c.onchange = drawTraces;
  });
  drawTraces();
  const conv = r.monte_carlo_info && r.monte_carlo_info.convergence;
  if (conv) {
    $("vel-convergence").replaceChildren(
      linePlot({
        title: `Running mean: ${conv.muscle}, ${conv.quantity}`,
        xLabel: "iteration",
        yLabel: "running mean (l_o/s)",
        series: [
          {
            name: "running mean",
            xs: conv.running_mean.iterations,
            ys: conv.running_mean.mean,
            colour: "#2166ac",
          },
        ],
        hlines: [
          { y: conv.final_mean * (1 + conv.tolerance), label: `+${conv.tolerance * 100} %` },
          { y: conv.final_mean * (1 - conv.tolerance), label: `−${conv.tolerance * 100} %` },
        ],
        markers: conv.iterations_to_converge
          ? [
              {
                x: conv.iterations_to_converge,
                label: `within tolerance from ${conv.iterations_to_converge}`,
              },
            ]
          : [],
        height: 260,
        legend: false,
      }),
    );
  }
  // Degrees either way; time from `times` (an OpenSim .mot) or `dt`.
  const angles =
    motion.angles_deg ||
    (motion.angles_rad || []).map((row) => row.map((v) => (v * 180) / Math.PI));
  const timed = Boolean(motion.times || motion.dt);
  if (angles.length) {
    const time = angles.map((_, k) => (motion.times ? motion.times[k] : k * (motion.dt || 1)));
    $("vel-angles").replaceChildren(
      linePlot({
        title: `Joint angles of ${motion.name || motion.id}`,
        xLabel: timed ? "time (s)" : "posture",
        yLabel: "angle (°)",
        height: 260,
        series: motion.dofs.map((d, i) => ({
          name: d,
          xs: time,
          ys: angles.map((row) => row[i]),
          colour:
            JOINT[
              model.dofs.indexOf(d) >= 0 ? model.dofs.indexOf(d) % JOINT.length : i % JOINT.length
            ],
        })),
      }),
    );
  }
  await loading(
    body,
    () =>
      showFigure(
        body.querySelector("img[data-figure=velocity_heatmap]"),
        figurePath(job.id, "velocity_heatmap.svg"),
      ),
    "loading the heatmap…",
  );
  rendered();
}
