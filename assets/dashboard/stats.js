// Cross-individual views: the stats job's mean and SD maps (each on its own
// scale), every individual's map on one shared scale, the difference of two
// individuals, the mean bounds of a muscle (fetched narrowed), and the
// comparison of two vectormap jobs on the same directions (e.g. intact vs a
// lost muscle).

import { api, esc } from "./api.js";
import { MapState, SphereMap, mapFigure } from "./mapview.js";
import {
  $,
  caption,
  downloads,
  fieldCsv,
  figurePath,
  loading,
  mapControls,
  mapPng,
  mapQuery,
  modelName,
  peakLongitude,
  rendered,
  resultPath,
  wireMapControls,
} from "./panel.js";
import { differenceScale, magnitudeScale, ratioScale, scale } from "./scale.js";
import { nearestRaster } from "./sphere.js";

export async function statsView(job, body) {
  // Everything but the bounds (`?muscles=` with no muscle): they are fetched per muscle and alpha.
  const data = await api(resultPath(job.id, "?muscles="));
  const names = data.models.map(modelName);
  body.innerHTML = `<p id="st-caption" class="caption"></p>
    <div class="controls">${mapControls("st")}</div>
    <div class="maps">${mapFigure("mean", "mean max force (N)")}${mapFigure("sd", "sample SD of max force (N), own scale")}</div>
    <p class="downloads" id="downloads"></p>
    <h3>Each individual on one shared scale</h3>
    <div class="maps">${data.models.map((m, i) => mapFigure(`per-${i}`, `${esc(names[i])}: max force (N)`)).join("")}</div>
    <h3>Difference of two individuals</h3>
    <div class="controls"><label>A <select id="diff-a">${names.map((n, i) => `<option value="${i}">${esc(n)}</option>`).join("")}</select></label>
      <label>B <select id="diff-b">${names.map((n, i) => `<option value="${i}"${i === 1 ? " selected" : ""}>${esc(n)}</option>`).join("")}</select></label></div>
    <div class="maps">${mapFigure("diff", "A − B max force (N)")}</div>
    <div id="stats-bounds"></div>`;
  const state = new MapState();
  const raster = nearestRaster(data.directions);
  const dirs = data.directions;
  const cap = caption(job, dirs.length);
  $("st-caption").textContent =
    `${cap}: mean and sample SD (n − 1) of the maximal force over ${data.models.length} models (the paper's Figure 3)`;
  const mean = new SphereMap("mean", state);
  const sd = new SphereMap("sd", state);
  mean.set({
    dirs,
    raster,
    values: data.mean_max_force,
    scale: magnitudeScale(data.mean_max_force),
    unit: "N",
    label: "mean max force",
  });
  sd.set({
    dirs,
    raster,
    values: data.sd_max_force,
    scale: magnitudeScale(data.sd_max_force),
    unit: "N",
    label: "SD of max force",
  });
  const shared1 = magnitudeScale(...data.per_model.map((p) => p.max_force));
  data.per_model.forEach((p, i) =>
    new SphereMap(`per-${i}`, state).set({
      dirs,
      raster,
      values: p.max_force,
      scale: shared1,
      unit: "N",
      label: `max force of ${names[i]}`,
    }),
  );
  const diff = new SphereMap("diff", state);
  const drawDiff = () => {
    const a = data.per_model[+$("diff-a").value].max_force;
    const b = data.per_model[+$("diff-b").value].max_force;
    const d = a.map((v, i) => v - b[i]);
    diff.set({
      dirs,
      raster,
      values: d,
      scale: differenceScale(d),
      unit: "N",
      label: `max force of ${names[+$("diff-a").value]} minus ${names[+$("diff-b").value]}`,
    });
    rendered();
  };
  $("diff-a").onchange = drawDiff;
  $("diff-b").onchange = drawDiff;
  // The server's figures as the screen shows them (projection and centre).
  const links = () =>
    downloads("downloads", [
      ["mean PNG", mapPng("mean", cap), "mean_max_force.png"],
      [
        "mean SVG",
        figurePath(job.id, "mean_max_force.svg", `?${mapQuery(state)}`),
        "mean_max_force.svg",
      ],
      [
        "mean CSV",
        fieldCsv(dirs, data.mean_max_force, "mean_max_force", cap),
        "mean_max_force.csv",
      ],
      ["SD PNG", mapPng("sd", cap), "sd_max_force.png"],
      ["SD SVG", figurePath(job.id, "sd_max_force.svg", `?${mapQuery(state)}`), "sd_max_force.svg"],
      ["SD CSV", fieldCsv(dirs, data.sd_max_force, "sd_max_force", cap), "sd_max_force.csv"],
    ]);
  let boundLinks = () => {};
  wireMapControls(
    "st",
    state,
    () => peakLongitude(dirs, data.mean_max_force),
    () => {
      state.redraw();
      links();
      boundLinks();
      rendered();
    },
  );
  state.redraw();
  drawDiff();
  links();
  if (data.alphas.length && (data.shared_muscles || []).length)
    boundLinks = await meanBounds(job, data, state, raster, cap);
  rendered();
}

/** The mean and SD across models of one shared muscle's bounds at one alpha,
 *  fetched narrowed to them; returns the redraw of their download links. */
async function meanBounds(job, data, state, raster, cap) {
  const box = $("stats-bounds");
  box.innerHTML = `<h3>Feasible activation of a muscle across models: mean and SD</h3>
    <div class="controls"><label>Muscle <select id="stats-muscle">${data.shared_muscles.map((m) => `<option>${esc(m)}</option>`).join("")}</select></label>
    <label>α <select id="stats-alpha">${data.alphas.map((a) => `<option>${a}</option>`).join("")}</select></label></div>
    <div class="maps">${mapFigure("mean-lower", "mean lower bound")}${mapFigure("mean-upper", "mean upper bound")}</div>
    <div class="maps">${mapFigure("sd-lower", "SD of the lower bound, own scale")}${mapFigure("sd-upper", "SD of the upper bound, own scale")}</div>
    <p class="downloads" id="bounds-downloads"></p>
    <div id="each-bounds"></div>`;
  const maps = Object.fromEntries(
    ["mean-lower", "mean-upper", "sd-lower", "sd-upper"].map((id) => [
      id,
      new SphereMap(id, state),
    ]),
  );
  const dirs = data.directions;
  let links = () => {};
  const draw = async () => {
    const m = $("stats-muscle").value;
    const a = $("stats-alpha").value;
    const r = await loading(
      box,
      () => api(resultPath(job.id, `?muscles=${encodeURIComponent(m)}&alphas=${a}`)),
      `loading ${m} at α = ${a}…`,
    );
    const b = r.bounds[m];
    for (const stat of ["mean", "sd"])
      for (const bound of ["lower", "upper"]) {
        const values = b[`${stat}_${bound}`][0];
        maps[`${stat}-${bound}`].set({
          dirs,
          raster,
          values,
          scale: stat === "mean" ? scale(0, 1) : magnitudeScale(values),
          unit: "activation",
          label: `${stat === "mean" ? "mean" : "sample SD of the"} ${bound} bound of ${m} at α = ${a}`,
        });
      }
    const q = `?muscle=${encodeURIComponent(m)}&alpha=${a}`;
    links = () =>
      downloads("bounds-downloads", [
        [
          `mean bounds of ${m} at α = ${a} SVG`,
          figurePath(job.id, "bounds.svg", `${q}&${mapQuery(state)}`),
          `bounds-${m}-${a}.svg`,
        ],
        [
          "PNG",
          figurePath(job.id, "bounds.png", `${q}&${mapQuery(state)}`),
          `bounds-${m}-${a}.png`,
        ],
        [
          "CSV",
          resultPath(job.id, `?format=csv&muscles=${encodeURIComponent(m)}&alphas=${a}`),
          `bounds-${m}-${a}.csv`,
        ],
        ...Object.keys(maps).map((id) => [
          `${id.replace("-", " ")} PNG`,
          mapPng(id, cap),
          `${id}-${m}-${a}.png`,
        ]),
      ]);
    eachBounds(r.model_bounds?.[m], data, state, raster, `${m} at α = ${a}`);
    links();
    rendered();
  };
  $("stats-muscle").onchange = draw;
  $("stats-alpha").onchange = draw;
  await draw();
  return () => links();
}

/** Each individual's lower and upper bound of one muscle at one alpha
 *  (`each`: {lower, upper}, per model one alpha's series), on the bounds'
 *  scale 0-1; nothing from a result stored without them. */
function eachBounds(each, data, state, raster, what) {
  const box = $("each-bounds");
  if (!each) {
    box.replaceChildren();
    return;
  }
  const names = data.models.map(modelName);
  box.innerHTML = `<h3>Each individual's bounds of ${esc(what)}</h3>
    ${names.map((n, i) => `<div class="maps">${["lower", "upper"].map((b) => mapFigure(`each-${b}-${i}`, `${esc(n)}: ${b} bound`)).join("")}</div>`).join("")}`;
  // Maps of an earlier muscle or alpha leave the view's state with their canvases.
  state.maps = state.maps.filter((m) => m.canvas.isConnected);
  names.forEach((n, i) => {
    for (const b of ["lower", "upper"])
      new SphereMap(`each-${b}-${i}`, state).set({
        dirs: data.directions,
        raster,
        values: each[b][i][0],
        scale: scale(0, 1),
        unit: "activation",
        label: `${b} bound of ${what} for ${n}`,
      });
  });
}

/** Two vectormap jobs on the same directions side by side on one scale, and A − B. */
export async function compareView(a, b, body) {
  const [ra, rb] = await Promise.all([a, b].map((j) => api(resultPath(j.id, "?muscles="))));
  const same =
    ra.directions.length === rb.directions.length &&
    ra.directions.every((d, i) => d.every((x, k) => Math.abs(x - rb.directions[i][k]) < 1e-9));
  if (!same) {
    body.innerHTML = `<p class="error-text">Jobs ${esc(a.id)} and ${esc(b.id)} have different direction sets (${ra.directions.length} and ${rb.directions.length}): submit both with the same directions to compare them.</p>`;
    rendered();
    return;
  }
  const label = (j) =>
    `${modelName(j.params.model)}${Object.keys(j.params.activation_limits || {}).length ? ` with limits ${JSON.stringify(j.params.activation_limits)}` : ""} (${j.id.slice(0, 12)})`;
  body.innerHTML = `<p class="caption">A: ${esc(label(a))} · B: ${esc(label(b))} · N = ${ra.directions.length} directions</p>
    <div class="controls">${mapControls("cmp")}</div>
    <div class="maps">${mapFigure("cmp-a", "A: max force (N)")}${mapFigure("cmp-b", "B: max force (N)")}</div>
    <div class="maps">${mapFigure("cmp-diff", "A − B max force (N)")}${mapFigure("cmp-ratio", "B / A max force: 1 where equal, blue where B is weaker, red where stronger")}</div>
    <p class="downloads" id="downloads"></p>
    <section id="cmp-bounds"></section>`;
  const state = new MapState();
  const dirs = ra.directions;
  const raster = nearestRaster(dirs);
  const sc = magnitudeScale(ra.max_force, rb.max_force);
  new SphereMap("cmp-a", state).set({
    dirs,
    raster,
    values: ra.max_force,
    scale: sc,
    unit: "N",
    label: `A ${label(a)} max force`,
  });
  new SphereMap("cmp-b", state).set({
    dirs,
    raster,
    values: rb.max_force,
    scale: sc,
    unit: "N",
    label: `B ${label(b)} max force`,
  });
  const d = ra.max_force.map((v, i) => v - rb.max_force[i]);
  const ratio = ra.max_force.map((v, i) => (v > 0 ? rb.max_force[i] / v : NaN));
  new SphereMap("cmp-diff", state).set({
    dirs,
    raster,
    values: d,
    scale: differenceScale(d),
    unit: "N",
    label: "A − B max force",
  });
  new SphereMap("cmp-ratio", state).set({
    dirs,
    raster,
    values: ratio,
    scale: ratioScale(ratio),
    unit: "× A",
    barLabel: "ratio B / A (1: equal)",
    label: "B / A max force",
  });
  wireMapControls("cmp", state, () => peakLongitude(dirs, ra.max_force));
  state.redraw();
  const cap = `A ${a.id} − B ${b.id}, N = ${dirs.length}`;
  downloads("downloads", [
    ["difference PNG", mapPng("cmp-diff", cap), "difference.png"],
    ["difference CSV", fieldCsv(dirs, d, "a_minus_b_max_force", cap), "difference.csv"],
  ]);
  await compareBounds(a, b, ra, rb, body, state, raster, cap);
  rendered();
}

/** Both jobs' bounds of one muscle at one alpha and their activations at max,
 *  with the three differences A − B on one symmetric diverging scale. */
async function compareBounds(a, b, ra, rb, body, state, raster, cap) {
  const box = $("cmp-bounds");
  const muscles = (a.params.muscles || []).filter((m) => (b.params.muscles || []).includes(m));
  const alphas = ra.alphas.filter((x) => rb.alphas.some((y) => Math.abs(x - y) < 1e-9));
  if (!muscles.length || !alphas.length) {
    box.innerHTML =
      '<p class="caption">No muscle and α in both jobs: their bounds cannot be compared.</p>';
    return;
  }
  box.innerHTML = `<h3>Bounds and the activation at max of one muscle in both jobs</h3>
    <div class="controls"><label>Muscle <select id="cmp-muscle">${muscles.map((m) => `<option>${esc(m)}</option>`).join("")}</select></label>
    <label>α <select id="cmp-alpha">${alphas.map((x) => `<option>${x}</option>`).join("")}</select></label></div>
    <p id="cmp-bounds-caption" class="caption"></p>
    <div class="maps">${["lower", "upper", "act"].map((k) => ["a", "b", "d"].map((w) => mapFigure(`cmp-${w}${k}`, `${w === "d" ? "A − B" : w.toUpperCase()}: ${{ lower: "lower bound", upper: "upper bound", act: "one maximising activation" }[k]}`)).join("")).join("")}</div>
    <p class="downloads" id="cmp-bounds-downloads"></p>`;
  const maps = Object.fromEntries(
    ["lower", "upper", "act"].flatMap((k) =>
      ["a", "b", "d"].map((w) => [`${w}${k}`, new SphereMap(`cmp-${w}${k}`, state)]),
    ),
  );
  const dirs = ra.directions;
  $("cmp-alpha").value = alphas[alphas.length - 1];
  const draw = async () => {
    const m = $("cmp-muscle").value;
    const x = $("cmp-alpha").value;
    const q = `?muscles=${encodeURIComponent(m)}&alphas=${x}`;
    const [ba, bb] = await loading(
      box,
      () => Promise.all([a, b].map((j) => api(resultPath(j.id, q)))),
      `loading ${m} at α = ${x}…`,
    );
    const act = (r) => r.activation_at_max.map((row) => row[r.activation_muscles.indexOf(m)]);
    const fields = {
      lower: [ba.bounds[m].lower[0], bb.bounds[m].lower[0], `lower bound of ${m} at α = ${x}`],
      upper: [ba.bounds[m].upper[0], bb.bounds[m].upper[0], `upper bound of ${m} at α = ${x}`],
      act: [act(ba), act(bb), `one maximising activation of ${m}`],
    };
    const diffs = Object.fromEntries(
      Object.entries(fields).map(([k, [va, vb]]) => [k, va.map((v, i) => v - vb[i])]),
    );
    const ds = differenceScale(...Object.values(diffs));
    const unit = scale(0, 1);
    for (const [k, [va, vb, what]] of Object.entries(fields)) {
      maps[`a${k}`].set({
        dirs,
        raster,
        values: va,
        scale: unit,
        unit: "activation",
        label: `A: ${what}`,
      });
      maps[`b${k}`].set({
        dirs,
        raster,
        values: vb,
        scale: unit,
        unit: "activation",
        label: `B: ${what}`,
      });
      maps[`d${k}`].set({
        dirs,
        raster,
        values: diffs[k],
        scale: ds,
        unit: "activation",
        label: `A − B: ${what}`,
      });
    }
    $("cmp-bounds-caption").textContent =
      `${m} at α = ${x}: A and B on the 0–1 activation scale; the three differences A − B share one diverging scale ±${ds.hi.toFixed(3)}`;
    const file = `${m}-${x}`;
    downloads("cmp-bounds-downloads", [
      ...Object.entries(diffs).map(([k, v]) => [
        `A − B ${k} CSV`,
        fieldCsv(dirs, v, `a_minus_b_${k}_${m}_alpha_${x}`, cap),
        `difference-${k}-${file}.csv`,
      ]),
      [
        "A − B upper PNG",
        mapPng("cmp-dupper", `${cap}; ${m}, α = ${x}`),
        `difference-upper-${file}.png`,
      ],
    ]);
    rendered();
  };
  $("cmp-muscle").onchange = draw;
  $("cmp-alpha").onchange = draw;
  await draw();
}
