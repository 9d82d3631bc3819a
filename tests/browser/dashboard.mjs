// End-to-end check of the dashboard in Debian's headless chromium, driven by
// tests/dashboard.rs, with the published cats (31 muscles), the arm and the
// throw: every view (vectormap, stats, comparison, force Monte Carlo,
// polytope, optimum, activation samples, fibre velocity) at a desktop
// (1440x900) and a phone (390x844, touch, 3x pixels) viewport, then 360 px
// wide. Checks:
// - no horizontal overflow at 390 and 360 px, no console errors; at 360 px
//   every job's status, progress and buttons inside the window (cards); on
//   the phone no SVG text of any view under 10 CSS px;
// - axe-core: no serious or critical violation on any view;
// - per map, a colour check: canvas pixels sampled on the map are converted
//   back to a direction by this script's own inverse projection, the nearest
//   server directions found by brute force, and the pixel must show one of
//   their served values through the colour table (each channel within 2),
//   among them each individual's bounds on the stats view;
// - readouts: hovering (tapping on the phone) a map, and hovering the globe
//   (its pixel turned into a direction by this script's own inverse of the
//   globe's view), show the served direction and value; across a map they
//   name the served direction nearest the pointer (brute force here) and its
//   value to the colour scale's resolution (span / 1000); they are redrawn
//   when the field or alpha changes under the pointer and cleared when it
//   leaves;
// - clicks and taps on a map choose a direction and submit no job; the
//   "exact curves here" button submits one;
// - a view that opens has its top in the window and is announced in the
//   status line; a focused button of the job list keeps its focus while the
//   list is polled;
// - the comparison's ratio B / A on a diverging scale centred on 1, its bar
//   labelled; the polytope canvas takes touch gestures (touch-action: none);
// - exports: the bounds CSV names the muscle and alpha shown and holds the
//   served numbers; the PNG is the map with its bar and caption: decoded
//   here, its pixels equal the on-screen canvases' and show the served values;
//   at 2 x the screen and at 2100 px (7 in at 300 dpi) it is that wide, the
//   map drawn again at that size (its pixels show the served values);
// - tables: force Monte Carlo, polytope (vertices), optimum (by muscle) and
//   samples offer CSV, NPY and NPZ; the NPY shapes, the Monte Carlo CSV and
//   the optimum NPY hold the served numbers;
// - wording on every view: the title names the model, not only job ids; no
//   caption states a parameter twice; no number printed with 7+ decimals; an
//   OpenSim IK file ("Coordinates" in its header) is listed by its file name;
// - the polytope's slice (a job with activation limits): one line of action
//   per muscle along the least-squares endpoint force f = (J_v^T)^+ R_j F_j
//   (QR here) projected, from lo f to hi f of its limits;
// - the comparison of intact and a cat with a muscle's strength cut to 1 mN:
//   max force, and a muscle's bounds and activation at max with the three
//   differences on one symmetric diverging scale;
// - fibre velocity: the largest-|v| instant marked as served, a time cursor
//   reading every shown trace (pointer and arrow keys);
// - activation samples with two tasks, the first at alpha 1 with muscles fixed;
// - activation samples: one marginal per served muscle, its median at the
//   served p50 inside its [lower, upper] bar; n x n correlation cells; each
//   cost histogram's bins and optimum marker (value, percentile) as served;
// - the view opens when its job succeeds, reopens from the URL after a reload;
// - the stats view downloads a narrowed result (no bounds it does not show);
// - exact bound curves for a picked direction, its helper job grouped under
//   the vectormap job (folded, expandable), the form's validation message,
//   the bearer-token prompt and header.
// Prints the render time of each view (desktop: job succeeded -> view drawn;
// phone: reopened from its URL -> view drawn). Saves
// screenshots in SHOT_DIR.
//
// A fresh profile (--user-data-dir) per run, removed afterwards.
// usage: node dashboard.mjs BASE_URL MODELS_DIR SHOT_DIR
import { chromium } from "playwright-core";
import { mkdtempSync, readFileSync, rmSync } from "node:fs";
import { inflateSync } from "node:zlib";
import { createRequire } from "node:module";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const [base, modelsDir, shotDir] = process.argv.slice(2);
const axeSource = readFileSync(
  createRequire(import.meta.url).resolve("axe-core/axe.min.js"),
  "utf8",
);
const profile = mkdtempSync(join(tmpdir(), "musclefeas-chromium-"));
const args = [
  "--headless",
  "--no-sandbox",
  "--disable-gpu",
  "--enable-unsafe-swiftshader",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
];
const browser = await chromium.launchPersistentContext(profile, {
  headless: true,
  viewport: { width: 1440, height: 900 },
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args,
  timeout: 20000,
});
const errors = [];
const step = (s) => console.log(`[dashboard] ${s}`);
const renderTimes = [];
let phoneBrowser = null;
const JOB_WAIT = 180000;

// The colour tables, as published (viridis at 9 stops; RdBu at 7), and the
// inverse projections, written here independently of the dashboard's code.
const TABLES = {
  viridis: [
    [68, 1, 84],
    [72, 40, 120],
    [62, 73, 137],
    [49, 104, 142],
    [38, 130, 142],
    [31, 158, 137],
    [53, 183, 121],
    [110, 206, 88],
    [253, 231, 37],
  ],
  diverging: [
    [33, 102, 172],
    [103, 169, 207],
    [209, 229, 240],
    [247, 247, 247],
    [253, 219, 199],
    [239, 138, 98],
    [178, 24, 43],
  ],
};
function expectedColour(kind, lo, hi, v) {
  if (v == null || !Number.isFinite(v)) return [187, 187, 187];
  const table = TABLES[kind];
  const t = Math.min(1, Math.max(0, (v - lo) / (hi - lo || 1))) * (table.length - 1);
  const i = Math.min(table.length - 2, Math.floor(t));
  return table[i].map((a, k) => Math.round(a + (table[i + 1][k] - a) * (t - i)));
}
/** Map (u, v) in [-1, 1]^2 to a unit direction, or null off the map. Mollweide:
 *  v = sin(theta), sin(lat) = (2 theta + sin 2 theta) / pi, lon = pi u / cos(theta). */
function mapDirection(projection, u, v, centreDeg) {
  let lat;
  let lon;
  if (projection === "equirectangular") {
    lat = (v * Math.PI) / 2;
    lon = u * Math.PI;
  } else {
    if (Math.abs(v) >= 1) return null;
    const th = Math.asin(v);
    lat = Math.asin((2 * th + Math.sin(2 * th)) / Math.PI);
    lon = (Math.PI * u) / Math.cos(th);
    if (Math.abs(lon) > Math.PI) return null;
  }
  lon += (centreDeg * Math.PI) / 180;
  return [Math.cos(lat) * Math.cos(lon), Math.cos(lat) * Math.sin(lon), Math.sin(lat)];
}
/** Indices of the directions within 1.5 degrees of the nearest one to `p` (the
 *  dashboard colours 1-degree cells by their centre's nearest direction). */
function nearest(dirs, p) {
  const ang = dirs.map((d) =>
    Math.acos(
      Math.max(-1, Math.min(1, (d[0] * p[0] + d[1] * p[1] + d[2] * p[2]) / Math.hypot(...d))),
    ),
  );
  const best = Math.min(...ang);
  return ang
    .map((a, i) => [a, i])
    .filter(([a]) => a <= best + (1.5 * Math.PI) / 180)
    .map(([, i]) => i);
}

/** Decodes an 8-bit, non-interlaced RGB or RGBA PNG (what canvas.toBlob
 *  writes) to { width, height, rgba }: chunks, zlib inflate of the IDAT data,
 *  then the five scanline filters of the PNG specification. */
function decodePng(buf) {
  if (buf.readUInt32BE(0) !== 0x89504e47) throw new Error("not a PNG");
  let at = 8;
  let ihdr = null;
  const idat = [];
  while (at < buf.length) {
    const len = buf.readUInt32BE(at);
    const type = buf.toString("latin1", at + 4, at + 8);
    const data = buf.subarray(at + 8, at + 8 + len);
    if (type === "IHDR")
      ihdr = {
        width: data.readUInt32BE(0),
        height: data.readUInt32BE(4),
        depth: data[8],
        colour: data[9],
        interlace: data[12],
      };
    if (type === "IDAT") idat.push(data);
    if (type === "IEND") break;
    at += 12 + len;
  }
  const { width, height, depth, colour, interlace } = ihdr;
  if (depth !== 8 || interlace !== 0 || (colour !== 6 && colour !== 2))
    throw new Error(
      `PNG depth ${depth}, colour type ${colour}, interlace ${interlace}: not decoded here`,
    );
  const bpp = colour === 6 ? 4 : 3;
  const stride = width * bpp;
  const raw = inflateSync(Buffer.concat(idat));
  const px = new Uint8Array(height * stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let i = 0; i < stride; i++) {
      const a = i >= bpp ? px[y * stride + i - bpp] : 0;
      const b = y ? px[(y - 1) * stride + i] : 0;
      const c = i >= bpp && y ? px[(y - 1) * stride + i - bpp] : 0;
      const p = a + b - c;
      const [pa, pb, pc] = [Math.abs(p - a), Math.abs(p - b), Math.abs(p - c)];
      const pred = [0, a, b, (a + b) >> 1, pa <= pb && pa <= pc ? a : pb <= pc ? b : c][filter];
      if (pred === undefined) throw new Error(`PNG filter ${filter}`);
      px[y * stride + i] = (line[i] + pred) & 255;
    }
  }
  const rgba = new Uint8Array(width * height * 4);
  for (let k = 0; k < width * height; k++)
    for (let ch = 0; ch < 4; ch++) rgba[4 * k + ch] = ch < bpp ? px[bpp * k + ch] : 255;
  return { width, height, rgba };
}

/** Samples 400 pixels of the map drawn in decoded PNG `img` at `box` ([x0, y0,
 *  w, h]) with the projection, centre and scale of `ds` (the canvas's data
 *  set): at least 90 % must show the served value of a direction nearest their
 *  own (each channel within 2). Returns [matching, tested]. */
function pngMapColours(img, [x0, y0, w, h], ds, dirs, values) {
  const { projection, centre, lo, hi, scale } = ds;
  let tested = 0;
  let ok = 0;
  let seed = 777;
  const rnd = () => {
    seed = (seed * 1103515245 + 12345) % 2147483648;
    return seed / 2147483648;
  };
  for (let k = 0; k < 400; k++) {
    const [x, y] = [Math.floor(rnd() * w), Math.floor(rnd() * h)];
    const dir = mapDirection(projection, ((x + 0.5) / w) * 2 - 1, 1 - ((y + 0.5) / h) * 2, +centre);
    if (!dir) continue;
    tested++;
    const p = 4 * (Math.round(y0 + y) * img.width + Math.round(x0 + x));
    const rgb = Array.from(img.rgba.subarray(p, p + 3));
    if (
      nearest(dirs, dir).some((i) =>
        expectedColour(scale, +lo, +hi, values[i]).every((c, ch) => Math.abs(c - rgb[ch]) <= 2),
      )
    )
      ok++;
  }
  if (tested < 100 || ok < 0.9 * tested)
    throw new Error(`PNG map: ${ok} of ${tested} pixels show the served value's colour`);
  return [ok, tested];
}

/** Samples pixels of map canvas `id` and checks each against the served values. */
async function colourCheck(page, id, dirs, values, what) {
  if (!(await page.locator(`#${id}`).count()))
    throw new Error(`${what}: no map #${id} on the view`);
  const probe = await page.evaluate((id) => {
    const c = document.getElementById(id);
    const ctx = c.getContext("2d");
    const pts = [];
    let s = 12345;
    const rnd = () => {
      s = (s * 1103515245 + 12345) % 2147483648;
      return s / 2147483648;
    };
    for (let k = 0; k < 160; k++) {
      const x = Math.floor(rnd() * c.width);
      const y = Math.floor(rnd() * c.height);
      const d = ctx.getImageData(x, y, 1, 1).data;
      pts.push([x, y, d[0], d[1], d[2]]);
    }
    return { w: c.width, h: c.height, ds: { ...c.dataset }, pts };
  }, id);
  const { projection, centre, lo, hi, scale } = probe.ds;
  let tested = 0;
  let ok = 0;
  for (const [x, y, r, g, b] of probe.pts) {
    const p = mapDirection(
      projection,
      ((x + 0.5) / probe.w) * 2 - 1,
      1 - ((y + 0.5) / probe.h) * 2,
      +centre,
    );
    if (!p) continue;
    tested++;
    const match = nearest(dirs, p).some((i) =>
      expectedColour(scale, +lo, +hi, values[i]).every((c, k) => Math.abs(c - [r, g, b][k]) <= 2),
    );
    if (match) ok++;
  }
  // Axis labels and the picked-direction ring cover a few pixels.
  if (tested < 40 || ok < 0.9 * tested)
    throw new Error(
      `#${id} (${what}): ${ok} of ${tested} sampled pixels show the served value's colour`,
    );
  step(
    `#${id} colour check (${what}): ${ok}/${tested} pixels match the served values through the ${scale} scale [${(+lo).toPrecision(4)}, ${(+hi).toPrecision(4)}]`,
  );
  return probe.ds;
}

/** Moves the pointer (or taps) on a map point and checks the readout's value. */
async function readoutCheck(page, id, dirs, values, tap = false) {
  await page.locator(`#${id}`).scrollIntoViewIfNeeded();
  const box = await page.locator(`#${id}`).boundingBox();
  const [fx, fy] = [0.5, 0.42];
  if (tap) await page.touchscreen.tap(box.x + box.width * fx, box.y + box.height * fy);
  else await page.mouse.move(box.x + box.width * fx, box.y + box.height * fy);
  await page.waitForFunction(
    (id) => document.getElementById(`${id}-readout`).textContent.includes(":"),
    id,
  );
  const ds = await page.evaluate((id) => document.getElementById(id).dataset, id);
  const text = await page.textContent(`#${id}-readout`);
  const p = mapDirection(ds.projection, fx * 2 - 1, 1 - fy * 2, +ds.centre);
  const cands = nearest(dirs, p);
  const shown = Number(/: (-?[\d.]+(?:e-?\d+)?)/.exec(text)[1]);
  if (!cands.some((i) => Math.abs(values[i] - shown) <= 0.006 * Math.max(1, Math.abs(values[i]))))
    throw new Error(`#${id} readout "${text}" is not a served value near the pointer`);
  step(`#${id} readout: ${text}`);
}

/** The readout of map `id` as it is now: empty, or the value the map shows at
 *  its direction (`values`, in `unit`) to the resolution of the map's colour
 *  scale (span / 1000, so 3 decimals on an activation scale of span 1: solver
 *  noise such as 2e-10 prints as 0.000). Returns { text, index, shown }. */
async function readoutIs(page, id, values, unit, what, scaleOf = id) {
  const r = await page.evaluate(
    ([id, of]) => {
      const el = document.getElementById(`${id}-readout`);
      const c = document.getElementById(of);
      return { text: el.textContent, index: el.dataset.index, lo: c.dataset.lo, hi: c.dataset.hi };
    },
    [id, scaleOf],
  );
  if (r.text === "") return r;
  const m = /: (-?\d+(?:\.(\d+))?) (.+)$/.exec(r.text);
  const decimals = Math.max(0, Math.ceil(-Math.log10(Math.abs(r.hi - r.lo) / 1000)));
  if (!m || m[3] !== unit || r.index == null)
    throw new Error(`#${id} readout "${r.text}" after ${what}: not a value in ${unit}`);
  const v = values[+r.index];
  if (
    (m[2] || "").length !== Math.min(6, decimals) ||
    Math.abs(+m[1] - v) > 0.5 * 10 ** -decimals + 1e-9
  )
    throw new Error(
      `#${id} readout "${r.text}" after ${what}: the map shows ${v} there (${decimals} decimals on its scale)`,
    );
  return { ...r, shown: +m[1] };
}

/** Every SVG text of the view is at least 10 CSS px on screen: its font size
 *  times the SVG's scale (rendered box over viewBox, the smaller of the two
 *  axes, as preserveAspectRatio "meet" draws it). */
async function textSizeCheck(page, what) {
  const small = await page.evaluate(() => {
    const out = [];
    for (const svg of document.querySelectorAll("#view-body svg[viewBox]")) {
      const r = svg.getBoundingClientRect();
      const vb = svg.viewBox.baseVal;
      if (!r.width || !vb.width) continue;
      const k = Math.min(r.width / vb.width, r.height / vb.height);
      for (const t of svg.querySelectorAll("text")) {
        const px = parseFloat(getComputedStyle(t).fontSize) * k;
        if (px < 9.99) out.push(`"${t.textContent.slice(0, 24)}" ${px.toFixed(1)} px`);
      }
    }
    return out;
  });
  if (small.length)
    throw new Error(
      `${what}: ${small.length} SVG texts under 10 CSS px (${small.slice(0, 3).join(", ")})`,
    );
}

/** The view's words: its title names what the job computed (a model), not
 *  only job ids; no caption states a parameter twice (or a part twice); no
 *  number is printed with more than 6 decimals (directions to 16 digits). */
async function wordingCheck(page, what) {
  const { title, captions, text } = await page.evaluate(() => ({
    title: document.getElementById("view-title").textContent,
    captions: [...document.querySelectorAll("#view-body .caption")].map((p) => p.textContent),
    text: document.getElementById("view").innerText,
  }));
  if (!/cat-|human-arm|demo-leg/.test(title.replace(/j_\w+/g, "")))
    throw new Error(`${what}: view title "${title}" names no model`);
  const facts = {
    iterations: /\biterations\b/g,
    slice: /\bslice\b/g,
    direction: /\bd \(|\bdirection \(/g,
    alpha: /α/g,
    "N samples": /\d samples\b/g,
    "N directions": /\d directions\b/g,
  };
  for (const c of captions) {
    for (const [fact, re] of Object.entries(facts))
      if ((c.match(re) || []).length > 1)
        throw new Error(`${what}: caption "${c}" states ${fact} twice`);
    const parts = c.split(" · ");
    if (new Set(parts).size !== parts.length)
      throw new Error(`${what}: caption "${c}" repeats a part`);
  }
  const long = /-?\d+\.\d{7,}/.exec(text);
  if (long)
    throw new Error(`${what}: "${long[0]}" printed with ${long[0].split(".")[1].length} decimals`);
}

/** The view panel's top is in the window and the status line announces it. */
async function viewInSight(page, id, what) {
  const v = await page.evaluate(() => ({
    top: document.getElementById("view").getBoundingClientRect().top,
    h: window.innerHeight,
    msg: document.getElementById("message").textContent,
  }));
  if (v.top < -1 || v.top > v.h / 2)
    throw new Error(`${what}: the view's top is at ${Math.round(v.top)} px in a ${v.h} px window`);
  if (!v.msg.includes(id) || !v.msg.includes("view opened"))
    throw new Error(`${what}: the status line says "${v.msg}", not that ${id}'s view opened`);
}

/** axe-core on the page as it is: no serious or critical violation. */
async function axeCheck(page, what) {
  if (!(await page.evaluate(() => typeof window.axe !== "undefined")))
    await page.evaluate(axeSource); // through the debugger: the page's CSP (script-src 'self') stays on
  const found = await page.evaluate(async () =>
    (await window.axe.run(document, { resultTypes: ["violations"] })).violations
      .filter((v) => v.impact === "serious" || v.impact === "critical")
      .map(
        (v) =>
          `${v.id} (${v.impact}): ${v.nodes
            .slice(0, 3)
            .map((n) => n.target.join(" "))
            .join(", ")}`,
      ),
  );
  if (found.length) throw new Error(`axe on ${what}: ${found.join("; ")}`);
  step(`axe: no serious or critical violation on ${what}`);
}

/** No horizontal scrolling at the current viewport width. */
async function overflowCheck(page, what) {
  const [sw, w] = await page.evaluate(() => [
    document.documentElement.scrollWidth,
    window.innerWidth,
  ]);
  if (sw > w) throw new Error(`${what}: the page is ${sw} px wide at a ${w} px viewport`);
}

const examplesDir = join(dirname(fileURLToPath(import.meta.url)), "..", "..", "examples");
/** An activation as the motion views print it: 3 decimals, no "-0.000". */
const act3 = (v) => (Math.abs(v) < 5e-4 ? "0.000" : v.toFixed(3));

/** Moves the pointer over line plot `sel svg` (from linePlot, drawn with
 *  preserveAspectRatio meet) at time `time`, half-way up its axes. */
async function pointAt(page, sel, time, click = false) {
  const svgSel = `${sel} svg`;
  await page.locator(svgSel).scrollIntoViewIfNeeded();
  const b = await page.locator(svgSel).boundingBox();
  const d = await page.evaluate((q) => {
    const e = document.querySelector(q);
    return { ...e.dataset, vw: e.viewBox.baseVal.width, vh: e.viewBox.baseVal.height };
  }, svgSel);
  const k = Math.min(b.width / d.vw, b.height / d.vh);
  const ox = b.x + (b.width - d.vw * k) / 2;
  const oy = b.y + (b.height - d.vh * k) / 2;
  const x = ox + (+d.left + ((time - d.x0) / (d.x1 - d.x0)) * d.width) * k;
  const y = oy + (+d.top + d.height / 2) * k;
  if (click) await page.mouse.click(x, y);
  else await page.mouse.move(x, y);
}

const inPage = (page, path) => page.evaluate(async (p) => (await fetch(p)).json(), path);

/** Clicks the download link `text` of `box` and returns the file's bytes. */
async function downloaded(page, text, box = "#downloads") {
  const [dl] = await Promise.all([
    page.waitForEvent("download"),
    page.click(`${box} a:text-is("${text}")`),
  ]);
  return readFileSync(await dl.path());
}

/** The view offers its result's table as `label` + CSV, NPY and NPZ (in `box`);
 *  the NPY decoded here is a float64 table of `rows` rows and `cols` columns. */
async function tableOffered(page, label, rows, cols, box = "#downloads") {
  const texts = await page.$$eval(`${box} a`, (as) => as.map((a) => a.textContent));
  for (const f of ["CSV", "NPY", "NPZ"])
    if (!texts.includes(`${label}${f}`))
      throw new Error(`downloads ${texts.join(", ")}: no "${label}${f}"`);
  const npy = await downloaded(page, `${label}NPY`, box);
  const head = npy.toString("latin1", 10, 10 + npy.readUInt16LE(8));
  if (!head.includes("'<f8'") || !head.includes(`'shape': (${rows}, ${cols})`))
    throw new Error(`${label}NPY header ${head}, expected (${rows}, ${cols}) float64`);
  const npz = await downloaded(page, `${label}NPZ`, box);
  if (npz.toString("latin1", 0, 2) !== "PK") throw new Error(`${label}NPZ is not a zip`);
  return texts;
}

/** The view's table `label` + CSV, NPY and NPZ (in `box`) are one table of
 *  `rows` rows: the NPY has the CSV's shape, and its first and last rows are the
 *  CSV's numbers (NaN where the CSV has none). Returns the column count. */
async function tableAsCsv(page, label, rows, box = "#downloads") {
  const csv = (await downloaded(page, `${label}CSV`, box)).toString("utf8").trim().split("\n");
  const cols = csv[0].split(",").length;
  if (csv.length - 1 !== rows)
    throw new Error(`${label}CSV has ${csv.length - 1} rows, expected ${rows}`);
  await tableOffered(page, label, rows, cols, box);
  const npy = await downloaded(page, `${label}NPY`, box);
  const body = npy.subarray(10 + npy.readUInt16LE(8));
  for (const r of [0, rows - 1]) {
    const text = csv[r + 1].split(",");
    for (let j = 0; j < cols; j++) {
      const [x, t] = [body.readDoubleLE(8 * (r * cols + j)), text[j]];
      const same = Number.isNaN(x) ? t === "" || t === "NaN" : Number(t) === x;
      if (!same) throw new Error(`${label}NPY row ${r} column ${j} is ${x}, its CSV ${t}`);
    }
  }
  return cols;
}

try {
  const page = browser.pages()[0] || (await browser.newPage());
  page.setDefaultTimeout(20000);
  // The browser logs each 4xx answer as a console error; only the statuses a
  // step provokes on purpose are let through, while that step runs.
  let expectedStatus = [];
  const watchConsole = (p) => {
    p.on("console", (m) => {
      if (m.type() !== "error") return;
      const status = /the server responded with a status of (\d+)/.exec(m.text());
      if (status && expectedStatus.includes(+status[1])) return;
      errors.push(`console: ${m.text()}`);
    });
    p.on("pageerror", (e) => errors.push(`page: ${e.message}`));
    p.on("requestfailed", (r) => {
      if (!r.url().startsWith("blob:")) errors.push(`request failed: ${r.url()}`);
    });
  };
  watchConsole(page);
  // Nothing may leave loopback.
  await page.route("**/*", (route) =>
    route.request().url().startsWith(base) || route.request().url().startsWith("data:")
      ? route.continue()
      : (errors.push(`external request: ${route.request().url()}`), route.abort()),
  );

  /** Submits the job form; returns the new job's id (from the status line). */
  const submit = async () => {
    const before = await page.textContent("#message");
    await page.click("#job-submit");
    await page.waitForFunction((prev) => {
      const t = document.getElementById("message").textContent;
      return t !== prev && /^(submitted|job) j_/.test(t);
    }, before);
    return /j_\w+/.exec(await page.textContent("#message"))[0];
  };
  /** Waits for job `id`'s view to open by itself and finish drawing; records its render time. */
  const opened = async (id, kind) => {
    await page.waitForFunction(
      (id) =>
        document.getElementById("view-title").textContent.endsWith(id) &&
        document.getElementById("view").dataset.renderMs,
      id,
      { timeout: JOB_WAIT },
    );
    const ms = +(await page.evaluate(() => document.getElementById("view").dataset.renderMs));
    await viewInSight(page, id, `${kind} job ${id}`);
    renderTimes.push(`${kind} ${ms} ms`);
    step(`${kind} job ${id} succeeded; its view opened by itself and drew in ${ms} ms`);
  };
  const shot = (name) => page.screenshot({ path: join(shotDir, `${name}.png`), fullPage: true });

  await page.goto(base + "/");
  await page.waitForSelector('#message:text("ready")');
  step("loaded");
  const upload = async (file, selector) => {
    await page.setInputFiles("#input-file", join(modelsDir, file));
    await page.waitForSelector(selector);
  };
  for (const f of ["human-arm-17", "cat-nikey", "cat-russl", "cat-birdy"])
    await upload(`${f}.json`, `#model-list button:has-text("${f}")`);
  await upload("disc-throw.json", '#motion-list button:has-text("disc-throw")');
  const cat = JSON.parse(readFileSync(join(modelsDir, "cat-birdy.json"), "utf8"));
  await page.click('#model-list button:has-text("cat-birdy")');
  await page.waitForFunction(() =>
    document.querySelector("#inspect h3")?.textContent.startsWith("cat-birdy"),
  );
  const cells = await page.locator("#moment-arms rect.cell").count();
  if (cells !== cat.dofs.length * cat.muscles.length)
    throw new Error(`moment-arm heatmap has ${cells} cells`);
  // Its readout (pointer or tap: the <title> tooltips are out of a touch
  // screen's reach) names the cell's dof and muscle and its moment arm in cm,
  // and a colour bar labels the scale.
  {
    const [i, j] = [1, 3];
    const cellAt = page.locator(`#moment-arms rect.cell[data-i="${i}"][data-j="${j}"]`);
    await cellAt.scrollIntoViewIfNeeded();
    const box = await cellAt.boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    const text = await page.textContent("#arm-readout");
    const want = `${cat.dofs[i]} / ${cat.muscles[j].name}: ${(cat.moment_arms[i][j] * 100).toFixed(2)}`;
    if (text !== want) throw new Error(`moment-arm readout "${text}", served ${want}`);
    const bar = await page.textContent("#moment-arms");
    if (!bar.includes("moment arm (cm)"))
      throw new Error("the moment-arm heatmap has no colour bar");
    step(`moment-arm heatmap readout: ${text} (cm), colour bar labelled`);
  }
  const heatW = await page.evaluate(
    () => document.getElementById("moment-arms").getBoundingClientRect().width,
  );
  step(
    `cat-birdy inspected: moment-arm heatmap ${cat.dofs.length} x ${cat.muscles.length} cells, ${Math.round(heatW)} px wide`,
  );
  await page.keyboard.press("Tab");
  const modelId = await page.evaluate(
    () =>
      [...document.querySelectorAll("#model-list li")].find((li) =>
        li.textContent.includes("cat-birdy"),
      ).firstChild.title,
  );

  // The vectormap: 3000 directions of a 31-muscle model.
  await page.selectOption("#job-kind", "vectormap");
  await page.selectOption("select[name=model]", modelId);
  await page.fill("input[name=dir_count]", "3000");
  await page.fill("input[name=alphas]", "0.5,0.9,1.0");
  const vm = await submit();
  await opened(vm, "vectormap");
  const m0 = await page.inputValue("#muscle");
  let served = await inPage(page, `/v1/jobs/${vm}/result?muscles=${m0}`);
  {
    const cols = await tableAsCsv(page, "all results ", served.directions.length);
    step(
      `vectormap: all results CSV, NPY and NPZ offered, one table of ${served.directions.length} directions x ${cols} columns`,
    );
  }
  const dirs = served.directions;
  let ds = await colourCheck(page, "map2d", dirs, served.max_force, "max force");
  const peak = served.max_force.indexOf(Math.max(...served.max_force));
  const peakLon = Math.round((Math.atan2(dirs[peak][1], dirs[peak][0]) * 180) / Math.PI);
  if (+ds.centre !== peakLon || +ds.hi !== Math.max(...served.max_force))
    throw new Error(`map centre ${ds.centre} (peak at ${peakLon}), top ${ds.hi}`);
  step(`map centred on the peak's longitude ${peakLon}°, scale up to the largest served force`);
  await readoutCheck(page, "map2d", dirs, served.max_force);
  const k = +(await page.inputValue("#alpha"));
  await colourCheck(
    page,
    "lower",
    dirs,
    served.bounds[m0].lower[k],
    `lower bound of ${m0} at α ${served.alphas[k]}`,
  );
  await colourCheck(
    page,
    "upper",
    dirs,
    served.bounds[m0].upper[k],
    `upper bound of ${m0} at α ${served.alphas[k]}`,
  );
  const g0 = await page.evaluate(() => document.getElementById("globe").toDataURL());
  await page.focus("#globe-overlay");
  await page.keyboard.press("ArrowRight");
  await page.locator("#globe-overlay").scrollIntoViewIfNeeded();
  const b = await page.locator("#globe-overlay").boundingBox();
  await page.mouse.move(b.x + b.width / 2, b.y + b.height / 2);
  await page.mouse.down();
  await page.mouse.move(b.x + b.width / 2 + 60, b.y + b.height / 2 + 20, { steps: 5 });
  await page.mouse.up();
  if (g0 === (await page.evaluate(() => document.getElementById("globe").toDataURL())))
    throw new Error("globe did not rotate");
  step("globe rotates by key and drag");
  // The globe's readout at a pixel: the direction there by this script's own
  // inverse of the globe's view (yaw about screen-up, then pitch about
  // screen-right; radius 0.8 of the half-width), and the served value there.
  {
    const [fx, fy] = [0.58, 0.4];
    await page.mouse.move(b.x + b.width * fx, b.y + b.height * fy);
    await page.waitForFunction(() =>
      document.getElementById("globe-readout").textContent.includes(":"),
    );
    const { yaw, pitch } = await page.evaluate(() => ({
      ...document.getElementById("globe").dataset,
    }));
    const qx = (2 * fx - 1) / 0.8;
    const qy = (1 - 2 * fy) / 0.8;
    const q = [qx, qy, Math.sqrt(1 - qx * qx - qy * qy)];
    // q = Rp(pitch) Ry(yaw) (d_y, d_z, d_x): undo the pitch, then the yaw.
    const [cp, sp, cy, sy] = [Math.cos(+pitch), Math.sin(+pitch), Math.cos(+yaw), Math.sin(+yaw)];
    const r1 = [q[0], cp * q[1] + sp * q[2], -sp * q[1] + cp * q[2]];
    const p = [cy * r1[0] - sy * r1[2], r1[1], sy * r1[0] + cy * r1[2]];
    const d = [p[2], p[0], p[1]];
    const text = await page.textContent("#globe-readout");
    const [, sx, sy2, sz, sv] =
      /^\((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\).*: (-?[\d.]+(?:e-?\d+)?)/.exec(text);
    const ok = nearest(dirs, d).some(
      (i) =>
        dirs[i].every((x, k) => Math.abs(x - [+sx, +sy2, +sz][k]) <= 0.006) &&
        Math.abs(served.max_force[i] - +sv) <= 0.006 * Math.max(1, served.max_force[i]),
    );
    if (!ok)
      throw new Error(
        `globe readout "${text}" is not the served direction and value near (${d.map((x) => x.toFixed(3))})`,
      );
    step(`globe readout at (${d.map((x) => x.toFixed(2)).join(", ")}): ${text}`);
  }
  // Where the maximising activation is not unique: hatched, and the share told.
  let renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.selectOption("#field", "activation_at_max");
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  const k1 = served.alphas.indexOf(1);
  const share =
    served.bounds[m0].upper[k1].filter((u, i) => u - served.bounds[m0].lower[k1][i] > 0.05).length /
    dirs.length;
  // Every readout is redrawn or cleared with its map: the globe's, under the
  // pointer, now reads the activation there; the 2-D map's, which the pointer
  // left, is empty.
  {
    const col = served.activation_muscles.indexOf(m0);
    const act = served.activation_at_max.map((row) => row[col]);
    const g = await readoutIs(page, "globe", act, "activation", "the field switch", "map2d");
    if (g.text === "") throw new Error("the globe's readout was cleared under the pointer");
    const left = await page.textContent("#map2d-readout");
    if (left !== "")
      throw new Error(`#map2d readout "${left}" stays after the pointer left the map`);
    // Across the map: the served direction nearest the pointer (not a raster
    // cell's), its value to the scale's resolution.
    await page.locator("#map2d").scrollIntoViewIfNeeded();
    const mb = await page.locator("#map2d").boundingBox();
    const mds = await page.evaluate(() => ({ ...document.getElementById("map2d").dataset }));
    const angle = (d, p) =>
      Math.acos(
        Math.max(-1, Math.min(1, (d[0] * p[0] + d[1] * p[1] + d[2] * p[2]) / Math.hypot(...d))),
      );
    let worst = 0;
    let read = 0;
    const values = new Set();
    for (const fx of [0.3, 0.4, 0.5, 0.6, 0.7])
      for (const fy of [0.3, 0.5, 0.7]) {
        const p = mapDirection(mds.projection, fx * 2 - 1, 1 - fy * 2, +mds.centre);
        await page.mouse.move(mb.x + mb.width * fx, mb.y + mb.height * fy);
        const r = await readoutIs(page, "map2d", act, "activation", `pointer at (${fx}, ${fy})`);
        if (!p || r.text === "") continue;
        const best = Math.min(...dirs.map((d) => angle(d, p)));
        worst = Math.max(worst, angle(dirs[+r.index], p) - best);
        values.add(r.shown);
        read++;
      }
    if (read < 12 || worst > (0.5 * Math.PI) / 180)
      throw new Error(
        `${read} map readouts; one names a direction ${((worst * 180) / Math.PI).toFixed(2)}° farther than the nearest`,
      );
    await page.mouse.move(2, 2);
    if ((await page.textContent("#map2d-readout")) !== "")
      throw new Error("#map2d readout stays after the pointer left the map");
    step(
      `readouts follow the field (globe redrawn, 2-D map cleared); ${read} readouts across the map name the nearest served direction (within ${((worst * 180) / Math.PI).toFixed(2)}°) and its activation to 3 decimals (${[...values].join(", ")})`,
    );
  }
  const cap = await page.textContent("#map2d-caption");
  const hatchedCount = Math.round(share * dirs.length);
  const shareText = `not unique (${(100 * share).toFixed(0)} %, ${hatchedCount} of ${dirs.length} directions)`;
  if (!cap.includes(`one maximising activation of ${m0}`) || !cap.includes(shareText))
    throw new Error(`caption "${cap}", expected "${shareText}"`);
  step(`hatching: ${cap}`);
  // The map SVG export is the screen's map: its link carries the shown
  // projection, centre, muscle and tolerance, the server's figure is hatched
  // and states the same share, and the link follows the centre control.
  {
    const mapLink = async () => {
      const path = await page.getAttribute('#downloads a:has-text("map SVG")', "data-path");
      return new URL(path, page.url());
    };
    const shown = await page.evaluate(() => ({ ...document.getElementById("map2d").dataset }));
    const u = await mapLink();
    const q = Object.fromEntries(u.searchParams);
    const want = {
      muscle: m0,
      projection: shown.projection,
      centre: shown.centre,
      hatch_tol: "0.05",
    };
    for (const [k, v] of Object.entries(want))
      if (q[k] !== v) throw new Error(`map SVG link ${u.search}: ${k} is ${q[k]}, the screen ${v}`);
    if (+shown.centre === 0) throw new Error("the peak-centred map is centred on 0°");
    const [dl] = await Promise.all([
      page.waitForEvent("download"),
      page.click('#downloads a:has-text("map SVG")'),
    ]);
    const svg = readFileSync(await dl.path()).toString("utf8");
    if (!svg.includes(`>One maximising activation of ${m0} at maximal force<`))
      throw new Error("map SVG title does not name the maximising activation");
    if (!svg.includes(`: ${shareText}</text>`))
      throw new Error(`map SVG legend does not say "${shareText}"`);
    if (hatchedCount > 0 && !svg.includes('class="hatch"'))
      throw new Error("map SVG is not hatched");
    renders = await page.evaluate(() => +document.body.dataset.renders);
    await page.selectOption("#vm-centre", "90");
    await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
    const moved = (await mapLink()).searchParams.get("centre");
    if (moved !== "90") throw new Error(`map SVG link centre ${moved} after choosing 90°`);
    renders = await page.evaluate(() => +document.body.dataset.renders);
    await page.selectOption("#vm-centre", "peak");
    await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
    step(
      `map SVG export: ${u.search} (centre ${shown.centre}°, follows the centre control), legend "${shareText}"`,
    );
  }
  await shot("desktop-vectormap");
  await axeCheck(page, "the vectormap view");
  await page.selectOption("#field", "max_force");

  // Muscle and alpha switches redraw; the CSV link follows them.
  const snapshot = () => page.evaluate(() => document.getElementById("upper").toDataURL());
  const before = await snapshot();
  renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.selectOption("#muscle", { index: 1 });
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  const m1 = await page.inputValue("#muscle");
  const afterMuscle = await snapshot();
  renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.locator("#alpha").fill("0");
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  if ((await page.textContent("#alpha-label")) !== "0.5") throw new Error("alpha label");
  if (before === afterMuscle || afterMuscle === (await snapshot()))
    throw new Error("bound maps did not change with muscle and alpha");
  const csv = await page.getAttribute('#bounds-downloads a:has-text("bounds CSV")', "href");
  void csv;
  if (!(await page.textContent("#bounds-title")).includes(m1))
    throw new Error("bounds title does not follow the muscle");
  served = await inPage(page, `/v1/jobs/${vm}/result?muscles=${m1}`);
  await colourCheck(
    page,
    "upper",
    dirs,
    served.bounds[m1].upper[0],
    `upper bound of ${m1} at α 0.5`,
  );
  // A readout under the pointer follows α: the upper bound there at the new α.
  {
    await page.locator("#upper").scrollIntoViewIfNeeded();
    const ub = await page.locator("#upper").boundingBox();
    await page.mouse.move(ub.x + ub.width * 0.45, ub.y + ub.height * 0.45);
    const setAlpha = async (k) => {
      const n = await page.evaluate(() => +document.body.dataset.renders);
      await page.evaluate((k) => {
        const a = document.getElementById("alpha");
        a.value = String(k);
        a.dispatchEvent(new Event("input"));
      }, k);
      await page.waitForFunction((n) => +document.body.dataset.renders > n, n);
    };
    const top = served.alphas.length - 1;
    await setAlpha(top);
    const r = await readoutIs(
      page,
      "upper",
      served.bounds[m1].upper[top],
      "activation",
      `the α switch to ${served.alphas[top]}`,
    );
    if (r.text === "") throw new Error("the upper map's readout was cleared under the pointer");
    await setAlpha(0);
    await readoutIs(page, "upper", served.bounds[m1].upper[0], "activation", "the α switch back");
    await page.mouse.move(2, 2);
    step(`the upper map's readout follows α: ${r.text}`);
  }
  step("muscle and alpha switched, maps redrawn");
  // The exports follow the screen: the upper-bound CSV names the muscle and
  // alpha shown and holds the served numbers; the PNG is the map with its bar.
  const fetchDownload = async (text) => {
    const [dl] = await Promise.all([
      page.waitForEvent("download"),
      page.click(`#bounds-downloads a:text-is("${text}")`),
    ]);
    return { name: dl.suggestedFilename(), body: readFileSync(await dl.path()) };
  };
  const up = await fetchDownload("upper CSV");
  const csvLines = up.body.toString("utf8").trim().split("\n");
  const col = `upper_${m1}_alpha_${served.alphas[0]}`;
  if (
    !csvLines[0].includes(`job ${vm.slice(0, 12)}`) ||
    !csvLines[0].includes("N = 3000 directions") ||
    !csvLines[0].includes(`upper bound of ${m1} at α = ${served.alphas[0]}`) ||
    !csvLines[0].includes("cat-birdy")
  )
    throw new Error(`CSV header "${csvLines[0]}"`);
  if (csvLines[1] !== `x,y,z,lat_deg,lon_deg,${col}` || csvLines.length !== dirs.length + 2)
    throw new Error(`CSV columns "${csvLines[1]}", ${csvLines.length} lines`);
  csvLines.slice(2).forEach((l, i) => {
    const c = l.split(",").map(Number);
    if (c.slice(0, 3).some((x, k) => x !== dirs[i][k]) || c[5] !== served.bounds[m1].upper[0][i])
      throw new Error(`CSV row ${i} "${l}" is not the served direction and upper bound`);
  });
  const png = await fetchDownload("upper PNG");
  const [pw, ph] = [png.body.readUInt32BE(16), png.body.readUInt32BE(20)];
  const [cw, chh] = await page.evaluate(() => {
    const m = document.getElementById("upper");
    const b = document.getElementById("upper-bar");
    return [Math.max(m.width, b.width) + 16, m.height + b.height + 60];
  });
  if (png.body.subarray(1, 4).toString() !== "PNG" || pw !== cw || ph !== chh)
    throw new Error(`PNG ${pw}x${ph}, the map with bar and caption is ${cw}x${chh}`);
  // Its pixels, decoded here: the map at (8, 8) and the bar under it are the
  // on-screen canvases' pixels (composited on white), and the map's pixels
  // show the served upper bounds through the colour table, as on screen.
  {
    const img = decodePng(png.body);
    const at = (x, y) =>
      Array.from(img.rgba.subarray(4 * (y * img.width + x), 4 * (y * img.width + x) + 3));
    const screen = await page.evaluate(() => {
      const read = (id) => {
        const c = document.getElementById(id);
        return {
          w: c.width,
          h: c.height,
          px: Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data),
          ds: { ...c.dataset },
        };
      };
      return { map: read("upper"), bar: read("upper-bar") };
    });
    const pad = 8;
    let compared = 0;
    let differ = 0;
    let coloured = 0;
    for (const [canvas, y0] of [
      [screen.map, pad],
      [screen.bar, pad + screen.map.h],
    ]) {
      for (let y = 0; y < canvas.h; y += 3) {
        for (let x = 0; x < canvas.w; x += 3) {
          const k = 4 * (y * canvas.w + x);
          const alpha = canvas.px[k + 3] / 255;
          const want = [0, 1, 2].map((ch) => canvas.px[k + ch] * alpha + 255 * (1 - alpha));
          const got = at(pad + x, y0 + y);
          compared++;
          if (want.some((v, ch) => Math.abs(v - got[ch]) > 2)) differ++;
          if (canvas === screen.map && got.some((v) => v < 235)) coloured++;
        }
      }
    }
    const mapSamples = Math.ceil(screen.map.w / 3) * Math.ceil(screen.map.h / 3);
    if (differ || coloured < 0.5 * mapSamples)
      throw new Error(
        `PNG pixels: ${differ} of ${compared} differ from the canvases on screen; ${coloured} of ${mapSamples} map samples coloured`,
      );
    const values = served.bounds[m1].upper[0];
    const [ok, tested] = pngMapColours(
      img,
      [pad, pad, screen.map.w, screen.map.h],
      screen.map.ds,
      dirs,
      values,
    );
    step(
      `exports: ${png.name} decoded: ${compared} sampled pixels equal the on-screen map and bar, ${coloured} of ${mapSamples} map samples coloured; ${ok}/${tested} map pixels show the served upper bound of ${m1}`,
    );
    // Publication sizes: the PNG follows the "PNG downloads" choice (2 x the
    // screen's pixels, or 2100 px: 7 in at 300 dpi), the map drawn again at
    // that size (its pixels still show the served values), the layout scaled.
    for (const [choice, width] of [
      ["x2", 2 * pw],
      ["x4", 4 * pw],
      ["w1050", 1050],
      ["w2100", 2100],
    ]) {
      await page.selectOption("#png-size", choice);
      const big = await fetchDownload("upper PNG");
      const k = width / pw;
      const [bw, bh] = [big.body.readUInt32BE(16), big.body.readUInt32BE(20)];
      const mapW = Math.round(screen.map.w * k);
      const mapH = Math.round(mapW / 2);
      const wantH = mapH + Math.round(screen.bar.h * k) + Math.round(60 * k);
      if (bw !== width || Math.abs(bh - wantH) > 1)
        throw new Error(`PNG at ${choice}: ${bw}x${bh}, expected ${width}x${wantH}`);
      const [good, all] = pngMapColours(
        decodePng(big.body),
        [8 * k, 8 * k, mapW, mapH],
        screen.map.ds,
        dirs,
        values,
      );
      step(
        `PNG at ${choice}: ${bw}x${bh} (the screen's ${pw}x${ph} scaled ${k.toFixed(3)}); ${good}/${all} map pixels show the served upper bound`,
      );
    }
    await page.selectOption("#png-size", "x1");
  }
  step(
    `exports: ${up.name} names ${col} and holds the ${dirs.length} served values; ${png.name} is the map with its bar and caption (${pw}x${ph})`,
  );

  // Clicks on the 2-D map read and choose a direction but submit nothing; the
  // button then runs one one-direction exact job, and its curves are drawn.
  const jobPosts = [];
  const onPost = (r) => {
    if (r.method() === "POST" && new URL(r.url()).pathname === "/v1/jobs") jobPosts.push(r.url());
  };
  page.on("request", onPost);
  await page.locator("#map2d").scrollIntoViewIfNeeded();
  for (const x of [250, 290, 330]) await page.locator("#map2d").click({ position: { x, y: 150 } });
  await page.waitForTimeout(500);
  if (jobPosts.length) throw new Error(`${jobPosts.length} jobs submitted by clicks on the map`);
  {
    const mb = await page.locator("#map2d").boundingBox();
    const mds = await page.evaluate(() => ({ ...document.getElementById("map2d").dataset }));
    const d = mapDirection(
      mds.projection,
      (330 / mb.width) * 2 - 1,
      1 - (150 / mb.height) * 2,
      +mds.centre,
    );
    const [lat, lon] = [Math.asin(d[2]), Math.atan2(d[1], d[0])].map((x) => (x * 180) / Math.PI);
    const [plat, plon] = [
      +(await page.inputValue("#pick-lat")),
      +(await page.inputValue("#pick-lon")),
    ];
    if (Math.abs(plat - lat) > 0.5 || Math.abs(((plon - lon + 540) % 360) - 180) > 0.5)
      throw new Error(`chosen lat ${plat}, lon ${plon}; the last click was at ${lat}, ${lon}`);
  }
  await page.click("#pick-go");
  await page.waitForFunction(() => +(document.body.dataset.curves || 0) >= 1, null, {
    timeout: 60000,
  });
  page.off("request", onPost);
  if (jobPosts.length !== 1) throw new Error(`${jobPosts.length} jobs for one "exact curves here"`);
  step("3 clicks on the map chose a direction and submitted nothing; the button submitted one job");
  const plot = () =>
    page.evaluate(() => {
      const svg = document.querySelector("#curves-plot svg");
      const n = (sel) =>
        (svg.querySelector(sel)?.getAttribute("points") || "").trim().split(/\s+/).filter(Boolean)
          .length;
      return {
        lower: n("polyline.lower"),
        upper: n("polyline.upper"),
        band: n("polygon.band"),
        title: svg.querySelector("title").textContent,
      };
    });
  const p = await plot();
  if (p.lower < 2 || p.upper < 2 || p.band < 4 || !p.title.startsWith(`${m1}:`))
    throw new Error(`exact curves not drawn: ${JSON.stringify(p)}`);
  const exact = await page.evaluate(async (m) => {
    const el = document.getElementById("curves-plot");
    const r = await (await fetch(`/v1/jobs/${el.dataset.job}/result?muscles=${m}`)).json();
    return { lower: r.bounds[m].lower_curve[0].length, upper: r.bounds[m].upper_curve[0].length };
  }, m1);
  if (exact.lower !== p.lower || exact.upper !== p.upper)
    throw new Error(`plotted ${JSON.stringify(p)}, served ${JSON.stringify(exact)}`);
  step(`exact curves of ${m1}: ${p.lower} lower and ${p.upper} upper breakpoints, as served`);
  // The helper job is listed under the vectormap job it serves, folded.
  const helper = await page.getAttribute("#curves-plot", "data-job");
  const helperRow = `#job-table tbody tr[data-job="${helper}"]`;
  await page.waitForSelector(helperRow, { state: "attached" });
  const placed = await page.evaluate(
    ([h, p]) => {
      const row = document.querySelector(`#job-table tbody tr[data-job="${h}"]`);
      let prev = row.previousElementSibling;
      while (prev && prev.classList.contains("helper-row")) prev = prev.previousElementSibling;
      return { parent: row.dataset.parent, above: prev?.dataset.job, hidden: row.hidden, p };
    },
    [helper, vm],
  );
  if (placed.parent !== vm || placed.above !== vm || !placed.hidden)
    throw new Error(`helper row ${JSON.stringify(placed)}: expected folded under ${vm}`);
  const toggle = page.locator(`#job-table tbody tr[data-job="${vm}"] button.helpers-toggle`);
  await toggle.click();
  await page.waitForSelector(`${helperRow}:visible`);
  if (
    (await page.getAttribute(
      `#job-table tbody tr[data-job="${vm}"] button.helpers-toggle`,
      "aria-expanded",
    )) !== "true"
  )
    throw new Error("toggle not expanded");
  await page.locator(`#job-table tbody tr[data-job="${vm}"] button.helpers-toggle`).click();
  await page.waitForSelector(helperRow, { state: "hidden" });
  step(
    `the exact-curve helper job ${helper.slice(0, 12)} is grouped under ${vm.slice(0, 12)}: folded, expands and folds`,
  );

  // A long job (cancelled here) keeps the job list polled: a focused button in
  // the list keeps its focus over the polls; the row's cancel button then works.
  {
    await page.selectOption("#job-kind", "force_monte_carlo");
    await page.selectOption("select[name=model]", modelId);
    await page.fill("input[name=dir_count]", "3000");
    await page.fill("input[name=iterations]", "2000");
    const long = await submit();
    let polls = 0;
    const onList = (r) => {
      if (new URL(r.url()).pathname === "/v1/jobs" && r.method() === "GET") polls++;
    };
    await page.focus(`#job-table tbody tr[data-job="${vm}"] button:text-is("view")`);
    await page.evaluate(() => {
      document.activeElement.dataset.probe = "focused";
    });
    page.on("request", onList);
    for (const t0 = Date.now(); polls < 4 && Date.now() - t0 < 15000;)
      await page.waitForTimeout(50);
    await page.waitForTimeout(100);
    page.off("request", onList);
    const kept = await page.evaluate(() => document.activeElement?.dataset?.probe === "focused");
    const state = (await inPage(page, `/v1/jobs/${long}`)).status;
    if (polls < 4 || state !== "running")
      throw new Error(`${polls} job-list polls while ${long} is ${state}`);
    if (!kept)
      throw new Error(`the focused "view" button lost its focus over ${polls} job-list polls`);
    await page.click(`#job-table tbody tr[data-job="${long}"] button:text-is("cancel")`);
    await page.waitForSelector(
      `#job-table tbody tr[data-job="${long}"] td.status:text-is("cancelled")`,
      {
        timeout: JOB_WAIT,
      },
    );
    step(
      `the focused "view" button kept its focus over ${polls} job-list polls; the running job was cancelled from its row`,
    );
  }

  // Stats over the three cats; the view fetches narrowed results only.
  const resultBytes = [];
  const onResponse = async (r) => {
    if (r.url().includes("/result"))
      resultBytes.push((await r.body().catch(() => Buffer.alloc(0))).length);
  };
  await page.selectOption("#job-kind", "vectormap_stats");
  const cats = await page.evaluate(() =>
    [...document.querySelectorAll("select[name=models] option")]
      .filter((o) => o.textContent.startsWith("cat-"))
      .map((o) => o.value),
  );
  await page.selectOption("select[name=models]", cats);
  await page.fill("input[name=dir_count]", "3000");
  await page.fill("input[name=alphas]", "1.0");
  page.on("response", onResponse);
  const st = await submit();
  await opened(st, "vectormap_stats");
  await page.waitForFunction(() => document.getElementById("mean-upper")?.dataset.hi);
  page.off("response", onResponse);
  const mb = resultBytes.reduce((a, x) => a + x, 0) / 1e6;
  const full =
    (await page.evaluate(
      async (id) => (await (await fetch(`/v1/jobs/${id}/result`)).arrayBuffer()).byteLength,
      st,
    )) / 1e6;
  if (mb > full / 3)
    throw new Error(`the stats view fetched ${mb.toFixed(2)} MB of a ${full.toFixed(2)} MB result`);
  step(`stats view fetched ${mb.toFixed(2)} MB (the whole result is ${full.toFixed(2)} MB)`);
  const stats = await inPage(page, `/v1/jobs/${st}/result?muscles=`);
  ds = await colourCheck(
    page,
    "per-0",
    stats.directions,
    stats.per_model[0].max_force,
    "first cat, shared scale",
  );
  const top = Math.max(...stats.per_model.flatMap((x) => x.max_force));
  if (+ds.hi !== top)
    throw new Error(`per-model scale tops at ${ds.hi}, not the largest force ${top}`);
  await colourCheck(page, "sd", stats.directions, stats.sd_max_force, "SD, own scale");
  const diff = stats.per_model[0].max_force.map((v, i) => v - stats.per_model[1].max_force[i]);
  await colourCheck(page, "diff", stats.directions, diff, "cat 1 − cat 2");
  renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.selectOption("#stats-muscle", { index: 2 });
  await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
  const sm = await page.inputValue("#stats-muscle");
  const link = await page.textContent("#bounds-downloads a");
  if (!link.includes(sm))
    throw new Error(`mean-bounds link "${link}" does not follow the muscle ${sm}`);
  const sb = await inPage(page, `/v1/jobs/${st}/result?muscles=${sm}&alphas=1`);
  await colourCheck(
    page,
    "mean-upper",
    stats.directions,
    sb.bounds[sm].mean_upper[0],
    `mean upper bound of ${sm}`,
  );
  // The SD of the bounds the view receives is mapped too, each on its own
  // scale, and every bound map has its PNG; server figures follow the centre.
  for (const bound of ["lower", "upper"])
    await colourCheck(
      page,
      `sd-${bound}`,
      stats.directions,
      sb.bounds[sm][`sd_${bound}`][0],
      `SD of the ${bound} bound of ${sm}`,
    );
  // Each individual's bounds of that muscle, as served per model.
  for (const [i, bound] of [
    [0, "lower"],
    [stats.models.length - 1, "upper"],
  ])
    await colourCheck(
      page,
      `each-${bound}-${i}`,
      stats.directions,
      sb.model_bounds[sm][bound][i][0],
      `${bound} bound of ${sm} for model ${i}`,
    );
  {
    const texts = await page.$$eval("#bounds-downloads a", (as) => as.map((a) => a.textContent));
    for (const want of ["mean lower PNG", "mean upper PNG", "sd lower PNG", "sd upper PNG"])
      if (!texts.includes(want)) throw new Error(`stats bounds downloads ${texts}: no "${want}"`);
    const centre = await page.evaluate(() => document.getElementById("mean").dataset.centre);
    for (const [sel, what] of [
      ['#downloads a:has-text("mean SVG")', "mean SVG"],
      ['#bounds-downloads a:has-text("SVG")', "bounds SVG"],
    ]) {
      const path = await page.getAttribute(sel, "data-path");
      if (new URL(path, page.url()).searchParams.get("centre") !== centre)
        throw new Error(`stats ${what} link ${path} is not centred on the screen's ${centre}°`);
    }
    step(
      `stats: SD of ${sm}'s bounds mapped; downloads ${texts.join(", ")}; SVGs centred on ${centre}°`,
    );
  }
  await shot("desktop-stats");
  await axeCheck(page, "the stats view");

  // Compare intact with a lost muscle: a second model, the cat with its
  // strongest muscle's strength cut to 1 mN (the format needs a force > 0).
  const lost = cat.muscles.reduce((a, x) =>
    x.max_isometric_force > a.max_isometric_force ? x : a,
  ).name;
  const lostName = `cat-birdy-without-${lost}`;
  const lostCat = {
    ...cat,
    name: lostName,
    muscles: cat.muscles.map((x) => (x.name === lost ? { ...x, max_isometric_force: 0.001 } : x)),
  };
  await page.setInputFiles("#input-file", {
    name: `${lostName}.json`,
    mimeType: "application/json",
    buffer: Buffer.from(JSON.stringify(lostCat)),
  });
  await page.waitForSelector(`#model-list button:has-text("${lostName}")`);
  const lostId = await page.evaluate(
    (n) =>
      [...document.querySelectorAll("#model-list li")].find((li) => li.textContent.includes(n))
        .firstChild.title,
    lostName,
  );
  await page.selectOption("#job-kind", "vectormap");
  await page.selectOption("select[name=model]", lostId);
  await page.fill("input[name=dir_count]", "3000");
  await page.fill("input[name=alphas]", "1.0");
  const vmLost = await submit();
  await opened(vmLost, "vectormap");
  await page.selectOption("#compare-a", vm);
  await page.selectOption("#compare-b", vmLost);
  renders = await page.evaluate(() => +document.body.dataset.renders);
  await page.click("#compare-go");
  await page.waitForFunction(
    (n) => +document.body.dataset.renders > n && document.getElementById("cmp-diff")?.dataset.hi,
    renders,
  );
  const lostRes = await inPage(page, `/v1/jobs/${vmLost}/result?muscles=`);
  const intact = await inPage(page, `/v1/jobs/${vm}/result?muscles=`);
  await colourCheck(
    page,
    "cmp-diff",
    dirs,
    intact.max_force.map((v, i) => v - lostRes.max_force[i]),
    `intact − without ${lost}`,
  );
  await colourCheck(page, "cmp-b", dirs, lostRes.max_force, `without ${lost}, shared scale`);
  // The ratio B / A on a diverging scale centred on 1, its bar labelled.
  {
    const ratio = intact.max_force.map((v, i) => (v > 0 ? lostRes.max_force[i] / v : NaN));
    const rd = await colourCheck(page, "cmp-ratio", dirs, ratio, "B / A");
    const m = Math.max(...ratio.filter(Number.isFinite).map((r) => Math.abs(r - 1)));
    if (
      rd.scale !== "diverging" ||
      Math.abs(+rd.lo - (1 - m)) > 1e-12 ||
      Math.abs(+rd.hi - (1 + m)) > 1e-12
    )
      throw new Error(
        `#cmp-ratio scale [${rd.lo}, ${rd.hi}] ${rd.scale}, expected 1 ± ${m} diverging`,
      );
    const barLabel = await page.getAttribute("#cmp-ratio-bar", "data-label");
    if (!/ratio B \/ A/.test(barLabel || ""))
      throw new Error(`#cmp-ratio bar labelled "${barLabel}"`);
    step(`compare: B / A on a diverging scale 1 ± ${m.toFixed(3)}, bar "${barLabel}"`);
  }
  // Bounds and the activation at max of a muscle in both, the differences on one symmetric scale.
  await page.waitForFunction(() => document.getElementById("cmp-dact")?.dataset.hi);
  const cm = await page.inputValue("#cmp-muscle");
  const ca = await page.inputValue("#cmp-alpha");
  const [ba, bb] = await Promise.all(
    [vm, vmLost].map((j) => inPage(page, `/v1/jobs/${j}/result?muscles=${cm}&alphas=${ca}`)),
  );
  const actOf = (r) => r.activation_at_max.map((row) => row[r.activation_muscles.indexOf(cm)]);
  const dl = ba.bounds[cm].lower[0].map((v, i) => v - bb.bounds[cm].lower[0][i]);
  const du = ba.bounds[cm].upper[0].map((v, i) => v - bb.bounds[cm].upper[0][i]);
  const [actA, actB] = [actOf(ba), actOf(bb)];
  if (
    actA.filter(Number.isFinite).length < 0.9 * dirs.length ||
    actB.filter(Number.isFinite).length < 0.9 * dirs.length
  )
    throw new Error(`activation at max of ${cm} is missing in the served results`);
  const dact = actA.map((v, i) => v - actB[i]);
  const dmax = Math.max(...[...dl, ...du, ...dact].filter(Number.isFinite).map(Math.abs));
  for (const [id, values, what] of [
    ["cmp-dlower", dl, "lower"],
    ["cmp-dupper", du, "upper"],
    ["cmp-dact", dact, "activation at max"],
  ]) {
    const d = await colourCheck(
      page,
      id,
      dirs,
      values,
      `intact − without ${lost}: ${what} of ${cm} at α ${ca}`,
    );
    if (Math.abs(+d.hi - dmax) > 1e-12 || Math.abs(+d.lo + dmax) > 1e-12 || d.scale !== "diverging")
      throw new Error(`#${id} scale [${d.lo}, ${d.hi}] ${d.scale}, expected ±${dmax} diverging`);
  }
  await colourCheck(
    page,
    "cmp-bupper",
    dirs,
    bb.bounds[cm].upper[0],
    `without ${lost}: upper of ${cm}`,
  );
  step(
    `compare: lower, upper and activation-at-max differences of ${cm} at α ${ca} on one diverging scale ±${dmax.toFixed(3)}`,
  );
  await shot("desktop-compare");
  await axeCheck(page, "the comparison view");

  // Force Monte Carlo: the SD on its own scale.
  await page.selectOption("#job-kind", "force_monte_carlo");
  await page.selectOption("select[name=model]", modelId);
  await page.fill("input[name=dir_count]", "1000");
  await page.fill("input[name=iterations]", "30");
  const mc = await submit();
  await opened(mc, "force_monte_carlo");
  const mcr = await inPage(page, `/v1/jobs/${mc}/result`);
  ds = await colourCheck(page, "mc-sd", mcr.directions, mcr.sd, "SD");
  if (+ds.hi !== Math.max(...mcr.sd.filter(Number.isFinite)))
    throw new Error(`SD scale tops at ${ds.hi}`);
  await colourCheck(page, "mc-p05", mcr.directions, mcr.p05, "p05");
  // Its table: one row per direction, the served numbers (NaN where null).
  {
    await tableOffered(page, "table ", mcr.directions.length, 13);
    const lines = (await downloaded(page, "table CSV")).toString("utf8").trim().split("\n");
    const head = lines[0].split(",");
    const [im, isd] = [head.indexOf("mean"), head.indexOf("sd")];
    const bad = lines
      .slice(1)
      .map((l) => l.split(","))
      .filter((c, i) =>
        [
          [c[im], mcr.mean[i]],
          [c[isd], mcr.sd[i]],
        ].some(([cell, v]) => (cell === "" ? null : +cell) !== v),
      );
    if (lines.length !== mcr.directions.length + 1 || im < 0 || bad.length)
      throw new Error(`force Monte Carlo table CSV: ${head}, ${bad.length} rows unlike the served`);
    step(`force Monte Carlo table CSV, NPY and NPZ: ${lines.length - 1} directions as served`);
  }
  if (!(await page.locator("#mc-convergence path.series").count()))
    throw new Error("no convergence curve");
  await shot("desktop-force-monte-carlo");
  await axeCheck(page, "the force Monte Carlo view");

  // The polytope: rotatable, coloured; its slice with the direction ring.
  await page.selectOption("#job-kind", "polytope");
  await page.selectOption("select[name=model]", modelId);
  const polyLimits = { sol: [0.2, 0.6], vl: [0, 0.4], mg: [0.1, 1] };
  // An oblique plane: its normal is stored normalised, to 16 digits.
  await page.fill("input[name=slice_normal]", "0,1,1");
  await page.fill("input[name=limits]", JSON.stringify(polyLimits));
  const po = await submit();
  await opened(po, "polytope");
  const p0 = await page.evaluate(() => document.getElementById("poly3d").toDataURL());
  await page.focus("#poly3d");
  await page.keyboard.press("ArrowLeft");
  if (p0 === (await page.evaluate(() => document.getElementById("poly3d").toDataURL())))
    throw new Error("polytope did not rotate");
  if ((await page.locator("#slice-plot polygon.ring").count()) !== 72)
    throw new Error("slice ring missing");
  // Lines of action: each muscle's least-squares endpoint force at full
  // activation, J_v^T f = R_j F_j, solved here by Gram-Schmidt QR of J_v^T
  // (R x = Q^T tau), projected on the served slice axes; drawn from lo f to
  // hi f with [lo, hi] the limits this test submitted (0-1 for the others), at
  // the scale and centre that map the served slice vertices onto the drawn polygon.
  const por = await inPage(page, `/v1/jobs/${po}/result`);
  const Jt = cat.endpoint_jacobian[0].map((_, i) =>
    [0, 1, 2].map((k) => cat.endpoint_jacobian[k][i]),
  );
  const Q = [];
  const Rq = [
    [0, 0, 0],
    [0, 0, 0],
    [0, 0, 0],
  ];
  for (let k = 0; k < 3; k++) {
    let v = Jt.map((row) => row[k]);
    for (let i = 0; i < k; i++) {
      Rq[i][k] = Q[i].reduce((a, q, r) => a + q * v[r], 0);
      v = v.map((x, r) => x - Rq[i][k] * Q[i][r]);
    }
    Rq[k][k] = Math.hypot(...v);
    Q.push(v.map((x) => x / Rq[k][k]));
  }
  const lines = await page.evaluate(() =>
    [...document.querySelectorAll("#slice-plot line.action")].map((l) => ({
      m: l.dataset.muscle,
      fu: +l.dataset.fu,
      fv: +l.dataset.fv,
      x1: +l.getAttribute("x1"),
      y1: +l.getAttribute("y1"),
      x2: +l.getAttribute("x2"),
      y2: +l.getAttribute("y2"),
      a: Math.atan2(
        +l.getAttribute("y1") - +l.getAttribute("y2"),
        +l.getAttribute("x2") - +l.getAttribute("x1"),
      ),
    })),
  );
  const { drawn, rMax } = await page.evaluate(() => ({
    drawn: document
      .querySelector("#slice-plot polygon.slice-polygon")
      .getAttribute("points")
      .trim()
      .split(/\s+/)
      .map((p) => p.split(",").map(Number)),
    rMax: +document.querySelector("#slice-plot g.lines-of-action").dataset.rMax,
  }));
  const planar = por.slice.planar;
  const [ia, ib] = [
    0,
    planar.findIndex((p) => Math.abs(p[0] - planar[0][0]) > 1e-6 * Math.abs(planar[0][0]) + 1e-9),
  ];
  const sPx = (drawn[ia][0] - drawn[ib][0]) / (planar[ia][0] - planar[ib][0]);
  const [cx, cy] = [drawn[ia][0] - sPx * planar[ia][0], drawn[ia][1] + sPx * planar[ia][1]];
  planar.forEach((p, i) => {
    if (
      Math.abs(cx + sPx * p[0] - drawn[i][0]) > 0.01 ||
      Math.abs(cy - sPx * p[1] - drawn[i][1]) > 0.01
    )
      throw new Error(
        `slice vertex ${i} drawn at ${drawn[i]}, not at scale ${sPx} about (${cx}, ${cy})`,
      );
  });
  // The slice's force axes: each tick labelled with the force (N) at its
  // place on the scale the polygon is drawn at (u across, v up).
  {
    const tickTexts = await page.evaluate(() =>
      [...document.querySelectorAll("#slice-plot text.axis-tick")].map((e) => [
        +e.getAttribute("x"),
        +e.getAttribute("y"),
        e.getAttribute("text-anchor"),
        e.textContent,
      ]),
    );
    const onU = tickTexts.filter(([, , a]) => a === "middle");
    const onV = tickTexts.filter(([, , a]) => a === "end");
    if (onU.length < 3 || onV.length < 2)
      throw new Error(`slice axes: ticks ${JSON.stringify(tickTexts)}`);
    for (const [x, , , label] of onU)
      if (Math.abs(cx + sPx * Number(label) - x) > 0.01)
        throw new Error(
          `u tick "${label}" N at x ${x}, the polygon's scale puts it at ${cx + sPx * Number(label)}`,
        );
    for (const [, y, , label] of onV)
      if (Math.abs(cy - sPx * Number(label) + 4 - y) > 0.01)
        throw new Error(
          `v tick "${label}" N at y ${y}, the polygon's scale puts it at ${cy - sPx * Number(label)}`,
        );
    step(`slice axes: ${onU.length} u and ${onV.length} v ticks in N on the polygon's scale`);
  }
  let worstEnd = 0;
  if (lines.length !== cat.muscles.length)
    throw new Error(`${lines.length} lines of action for ${cat.muscles.length} muscles`);
  let worstAngle = 0;
  for (const [j, mu] of cat.muscles.entries()) {
    const tau = cat.moment_arms.map(
      (row) => row[j] * mu.max_isometric_force * (mu.force_scale ?? 1),
    );
    const qt = Q.map((q) => q.reduce((a, x, r) => a + x * tau[r], 0));
    const f = [0, 0, 0];
    for (let k = 2; k >= 0; k--)
      f[k] = (qt[k] - Rq[k].slice(k + 1).reduce((a, x, i) => a + x * f[k + 1 + i], 0)) / Rq[k][k];
    const [fu, fv] = [por.slice.u, por.slice.v].map((e) => e.reduce((a, x, k) => a + x * f[k], 0));
    const l = lines.find((x) => x.m === mu.name);
    const tol = 1e-6 * Math.max(1, Math.hypot(...f));
    if (!l || Math.abs(l.fu - fu) > tol || Math.abs(l.fv - fv) > tol)
      throw new Error(`${mu.name}: line of action ${JSON.stringify(l)}, expected (${fu}, ${fv})`);
    if (Math.hypot(fu, fv) > 1e-9 && l.x1 !== l.x2)
      worstAngle = Math.max(
        worstAngle,
        Math.abs(
          Math.atan2(Math.sin(l.a - Math.atan2(fv, fu)), Math.cos(l.a - Math.atan2(fv, fu))),
        ),
      );
    const [lo, hi] = polyLimits[mu.name] ?? [0, 1];
    const len = Math.hypot(fu, fv);
    for (const [t, x, y] of [
      [lo, l.x1, l.y1],
      [hi, l.x2, l.y2],
    ]) {
      const r = Math.min(t * len * sPx, rMax);
      const [ex, ey] = len > 0 ? [cx + (r * fu) / len, cy - (r * fv) / len] : [cx, cy];
      worstEnd = Math.max(worstEnd, Math.hypot(x - ex, y - ey));
      if (Math.hypot(x - ex, y - ey) > 0.01)
        throw new Error(
          `${mu.name}: line of action ends at (${x}, ${y}), expected ${t} f at (${ex}, ${ey})`,
        );
    }
  }
  if (worstAngle > 0.01)
    throw new Error(`a line of action is drawn ${worstAngle} rad off its force`);
  const labelled = await page.locator("#slice-plot text.action-label").count();
  step(
    `slice: ${lines.length} lines of action equal (J_vᵀ)⁺ R_j F_j projected (QR here, 1e-6 N), drawn within ${((worstAngle * 180) / Math.PI).toFixed(2)}°, from lo f to hi f within the limits ${JSON.stringify(polyLimits)} (ends within ${worstEnd.toExponential(1)} px); ${labelled} labelled`,
  );
  // The view PNG is the solid as rotated on screen: the canvas's pixels at its top left.
  {
    const [dl] = await Promise.all([
      page.waitForEvent("download"),
      page.click('#downloads a:text-is("view PNG")'),
    ]);
    const png = readFileSync(await dl.path());
    const same = await page.evaluate(async (b64) => {
      const img = new Image();
      img.src = `data:image/png;base64,${b64}`;
      await img.decode();
      const c = document.getElementById("poly3d");
      const out = document.createElement("canvas");
      out.width = c.width;
      out.height = c.height;
      const ctx = out.getContext("2d");
      ctx.drawImage(img, -8, -8);
      const a = ctx.getImageData(0, 0, c.width, c.height).data;
      const b = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let diff = 0;
      for (let i = 0; i < a.length; i++) diff = Math.max(diff, Math.abs(a[i] - b[i]));
      return { diff, w: img.width, cw: c.width };
    }, png.toString("base64"));
    if (same.diff > 2 || same.w < same.cw)
      throw new Error(`polytope view PNG is not the rotated canvas: ${JSON.stringify(same)}`);
    step(
      `polytope view PNG: the rotated solid as on screen (${same.w} px wide, max pixel difference ${same.diff})`,
    );
  }
  await tableOffered(page, "vertices ", por.n_vertices, 3);
  step(`polytope: vertices CSV, NPY (${por.n_vertices} x 3) and NPZ offered`);
  await shot("desktop-polytope");
  await axeCheck(page, "the polytope view");

  // The optimum form: the server's validation message next to its field, then a valid job.
  await page.selectOption("#job-kind", "optimum");
  await page.selectOption("select[name=model]", modelId);
  await page.fill("input[name=alpha]", "1.5");
  expectedStatus = [422];
  await page.click("#job-submit");
  await page.waitForFunction(
    () => document.querySelector('label[data-path="/alpha"] .field-error').textContent !== "",
  );
  expectedStatus = [];
  const text = await page.textContent('label[data-path="/alpha"] .field-error');
  if (!/\[0, 1\]/.test(text)) throw new Error(`alpha message: ${text}`);
  step(`optimum form shows the server's message: ${text}`);
  await page.fill("input[name=alpha]", "0.9");
  const op = await submit();
  await opened(op, "optimum");
  if ((await page.locator("#optimum-table tr").count()) !== cat.muscles.length + 1)
    throw new Error("optimum table is not one row per muscle");
  // The table's CSV holds the served numbers, one row per muscle.
  {
    const opr = await inPage(page, `/v1/jobs/${op}/result`);
    const [dl] = await Promise.all([
      page.waitForEvent("download"),
      page.click('#downloads a:text-is("table CSV")'),
    ]);
    const lines = readFileSync(await dl.path())
      .toString("utf8")
      .trim()
      .split("\n");
    if (!lines[0].includes(`job ${op.slice(0, 12)}`) || lines[1] !== "muscle,lower,optimum,upper")
      throw new Error(`optimum CSV header ${lines.slice(0, 2)}`);
    const want = opr.muscles.map(
      (m, i) => `${m},${opr.lower[i]},${opr.activation[i]},${opr.upper[i]}`,
    );
    if (lines.slice(2).join("\n") !== want.join("\n"))
      throw new Error("optimum CSV rows are not the served numbers");
    step(`optimum: table CSV of ${want.length} muscles offered besides JSON`);
    // And the server's table, a column per muscle, in each of its forms.
    await tableOffered(page, "by muscle ", 4, opr.muscles.length);
    const npy = await downloaded(page, "by muscle NPY");
    const head = npy.toString("latin1", 10, 10 + npy.readUInt16LE(8));
    const body = npy.subarray(10 + npy.readUInt16LE(8));
    const m = opr.muscles.length;
    const row = (r) => Array.from({ length: m }, (_, j) => body.readDoubleLE(8 * (r * m + j)));
    if (
      !head.includes(`'shape': (4, ${m})`) ||
      [opr.lower, opr.activation, opr.upper].some((v, r) => row(r).some((x, j) => x !== v[j]))
    )
      throw new Error(`optimum NPY ${head} is not lower, activation, upper per muscle as served`);
    step(
      `optimum: by muscle CSV, NPY and NPZ offered; the NPY (4 x ${m}) holds the served lower, optimum and upper`,
    );
  }
  await axeCheck(page, "the optimum view");

  // Activation samples at one direction: per muscle the marginal drawn inside
  // its served [lower, upper] at the served median, the correlation heatmap,
  // the cost histograms with the optimum marked at its served value.
  await page.selectOption("#job-kind", "activation_samples");
  await page.selectOption("select[name=model]", modelId);
  await page.fill("input[name=direction]", "-1,0,0");
  await page.fill("input[name=alpha]", "0.7");
  await page.fill("input[name=samples]", "2000");
  const sa = await submit();
  await opened(sa, "activation_samples");
  const sar = await inPage(page, `/v1/jobs/${sa}/result`);
  if (sar.status !== "ok") throw new Error(`activation_samples status ${sar.status}`);
  const marg = await page.evaluate(() =>
    [...document.querySelectorAll("#sa-table td.marginal-cell svg.marginal")].map((g) => {
      const bar = g.querySelector("rect.feasible");
      return {
        median: +g.querySelector("line.median").getAttribute("x1"),
        x: +bar.getAttribute("x"),
        w: +bar.getAttribute("width"),
        width: g.viewBox.baseVal.width,
      };
    }),
  );
  if (marg.length !== sar.muscles.length)
    throw new Error(`${marg.length} marginals drawn for ${sar.muscles.length} muscles`);
  marg.forEach((g, i) => {
    const at = (v) => 4 + v * (g.width - 8); // the marginal's activation axis, [0, 1] inside a 4 px margin
    const m = sar.muscles[i];
    if (Math.abs(g.median - at(sar.quantiles.p50[i])) > 0.01)
      throw new Error(`${m}: median drawn at ${g.median}, served p50 ${sar.quantiles.p50[i]}`);
    if (
      Math.abs(g.x - at(sar.lower[i])) > 0.01 ||
      g.median < g.x - 0.01 ||
      g.median > g.x + g.w + 0.01
    )
      throw new Error(`${m}: median outside its bar [${sar.lower[i]}, ${sar.upper[i]}]`);
  });
  const corr = await page.locator("#sa-corr svg.heatmap > rect.cell").count();
  if (corr !== sar.muscles.length ** 2) throw new Error(`correlation heatmap has ${corr} cells`);
  const costs = await page.evaluate(() =>
    [...document.querySelectorAll("#sa-costs svg[data-cost]")].map((g) => ({
      name: g.dataset.cost,
      bins: g.querySelectorAll("rect.bin").length,
      marker: g.querySelector("line.marker + text")?.textContent || "",
    })),
  );
  for (const name of ["sum", "sum_sq", "sum_cube", "max"]) {
    const c = costs.find((x) => x.name === name);
    const served = sar.costs[name];
    if (
      !c ||
      c.bins !== served.histogram.counts.length ||
      !c.marker.includes(served.at_optimum.toPrecision(3)) ||
      !c.marker.includes(`${served.optimum_percentile.toFixed(1)} %ile`)
    )
      throw new Error(
        `cost ${name}: ${JSON.stringify(c)}, served optimum ${served.at_optimum} at ${served.optimum_percentile} %`,
      );
  }
  const optText = await page.textContent("#sa-optimum");
  if (!optText.includes(`percentile ${sar.costs.optimum_percentile.toFixed(1)} `))
    throw new Error(`optimum line "${optText}", served percentile ${sar.costs.optimum_percentile}`);
  step(
    `activation samples: ${marg.length} marginals at their served medians inside [lower, upper], ${corr} correlation cells, 4 cost histograms; optimum at percentile ${sar.costs.optimum_percentile.toFixed(1)} of Σ a²`,
  );
  await tableOffered(page, "samples ", sar.n_samples, sar.muscles.length);
  step(
    `activation samples: samples CSV, NPY (${sar.n_samples} x ${sar.muscles.length}) and NPZ offered`,
  );
  await shot("desktop-activation-samples");
  await axeCheck(page, "the activation-samples view");
  // Two tasks, the first at alpha 1 where muscles are fixed: the task picker,
  // the fixed muscles named, each task's medians as served.
  const saMulti = await page.evaluate(
    async (model) =>
      (
        await (
          await fetch("/v1/jobs", {
            method: "POST",
            headers: { "content-type": "application/json" },
            body: JSON.stringify({
              kind: "activation_samples",
              model,
              samples: 1000,
              tasks: [
                { direction: [-1, 0, 0], alpha: 1 },
                { direction: [0, 0, -1], alpha: 0.7 },
              ],
            }),
          })
        ).json()
      ).id,
    modelId,
  );
  for (const t0 = Date.now(); ; await page.waitForTimeout(300)) {
    const j = await inPage(page, `/v1/jobs/${saMulti}`);
    if (j.status === "succeeded") break;
    if (!["queued", "running"].includes(j.status) || Date.now() - t0 > JOB_WAIT)
      throw new Error(`multi-task job ${saMulti}: ${j.status} ${j.error || ""}`);
  }
  await page.evaluate((id) => {
    location.hash = `job=${id}`;
  }, saMulti);
  await page.waitForFunction(
    (id) =>
      document.getElementById("view-title").textContent.endsWith(id) &&
      document.getElementById("view").dataset.renderMs &&
      document.getElementById("sa-task"),
    saMulti,
  );
  const multi = (await inPage(page, `/v1/jobs/${saMulti}/result`)).tasks;
  if ((await page.locator("#sa-task option").count()) !== 2) throw new Error("task picker missing");
  const medians = () =>
    page.evaluate(() =>
      [...document.querySelectorAll("#sa-table tr[data-muscle]")].map((tr) => ({
        m: tr.dataset.muscle,
        fixed: tr.querySelector("th").textContent.endsWith("(fixed)"),
        median: +tr.querySelector("line.median").getAttribute("x1"),
      })),
    );
  for (const k of [0, 1]) {
    if (k) {
      renders = await page.evaluate(() => +document.body.dataset.renders);
      await page.selectOption("#sa-task", "1");
      await page.waitForFunction((n) => +document.body.dataset.renders > n, renders);
    }
    const tk = multi[k];
    if (tk.status !== "ok") throw new Error(`task ${k} status ${tk.status}`);
    const rowsK = await medians();
    const fixedShown = rowsK
      .filter((x) => x.fixed)
      .map((x) => x.m)
      .sort();
    if (JSON.stringify(fixedShown) !== JSON.stringify([...(tk.fixed_muscles || [])].sort()))
      throw new Error(`task ${k}: fixed shown ${fixedShown}, served ${tk.fixed_muscles}`);
    rowsK.forEach((x, i) => {
      if (Math.abs(x.median - (4 + tk.quantiles.p50[i] * 352)) > 0.01)
        throw new Error(`task ${k} ${x.m}: median at ${x.median}, served ${tk.quantiles.p50[i]}`);
    });
    step(
      `activation samples task ${k} (α ${tk.alpha}): ${fixedShown.length} fixed muscles named as served, ${rowsK.length} medians as served`,
    );
  }
  if (!(multi[0].fixed_muscles || []).length)
    throw new Error("the cat at α = 1 has no fixed muscle");
  await axeCheck(page, "the multi-task activation-samples view");

  // Fibre velocity of the arm over the throw, with a Monte Carlo.
  await page.selectOption("#job-kind", "fiber_velocity");
  const arm = await page.evaluate(
    () =>
      [...document.querySelectorAll("select[name=model] option")].find((o) =>
        o.textContent.startsWith("human-arm"),
      ).value,
  );
  await page.selectOption("select[name=model]", arm);
  await page.fill("input[name=iterations]", "500");
  const fv = await submit();
  await opened(fv, "fiber_velocity");
  const fvr = await inPage(page, `/v1/jobs/${fv}/result`);
  {
    const cols = await tableAsCsv(page, "", fvr.time_s.length);
    step(
      `fiber_velocity: CSV, NPY and NPZ offered, one table of ${fvr.time_s.length} intervals x ${cols} columns`,
    );
  }
  const rows = await page.locator("#exceed-table tr").count();
  if (rows !== fvr.muscles.length + 1) throw new Error(`exceed table has ${rows - 1} muscles`);
  const firstRow = await page.locator("#exceed-table tr").nth(1).textContent();
  const worst = [...fvr.muscles].sort(
    (a, c) => fvr.monte_carlo[c].exceed_fraction - fvr.monte_carlo[a].exceed_fraction,
  )[0];
  if (
    !firstRow.includes(worst) ||
    !firstRow.includes(`${(100 * fvr.monte_carlo[worst].exceed_fraction).toFixed(1)} %`)
  )
    throw new Error(`first row "${firstRow}", worst ${worst}`);
  const checked = await page.locator(".trace-pick:checked").count();
  if (
    (await page.locator("#vel-traces path.series").count()) !== checked ||
    !(await page.locator("#vel-traces line.marker").count())
  )
    throw new Error("traces not drawn");
  if (
    (await page.locator("#vel-angles path.series").count()) !== 5 ||
    !(await page.locator("#vel-convergence path.series").count())
  )
    throw new Error("joint angles or convergence missing");
  // The marked instant: the largest |v| of the shown traces, as served (the
  // motion names no release event); the cursor reads every trace there.
  const shownM = await page.evaluate(() =>
    [...document.querySelectorAll(".trace-pick:checked")].map((c) => c.value),
  );
  let atK = 0;
  let topV = -1;
  for (const m of shownM)
    fvr.nominal[m].forEach((v, i) => {
      if (Math.abs(v) > topV) {
        topV = Math.abs(v);
        atK = i;
      }
    });
  const mark = await page.textContent("#vel-traces line.marker + text");
  if (
    !mark.includes(
      `largest |v| of the shown traces: ${topV.toFixed(1)} at t = ${fvr.time_s[atK].toFixed(3)} s`,
    )
  )
    throw new Error(`peak marker "${mark}", served ${topV} at ${fvr.time_s[atK]}`);
  await page.locator("#vel-traces svg").scrollIntoViewIfNeeded();
  const tb = await page.locator("#vel-traces svg").boundingBox();
  await page.mouse.move(tb.x + tb.width * 0.45, tb.y + tb.height * 0.5);
  await page.waitForFunction(() => document.getElementById("vel-cursor").dataset.index);
  const ck = +(await page.getAttribute("#vel-cursor", "data-index"));
  const read = await page.textContent("#vel-cursor");
  for (const m of shownM) {
    const v = fvr.nominal[m][ck];
    const want = `${m.replace(/[.*+?^${}()|[\]\\]/g, "\\$&")} \\([^)]*\\) ${Number.isFinite(v) ? v.toFixed(2) : "n/a"}(,|$| )`;
    if (!new RegExp(want).test(read))
      throw new Error(`cursor "${read}" lacks ${m} = ${v} at interval ${ck}`);
  }
  if (!read.startsWith(`t = ${fvr.time_s[ck].toFixed(3)} s`))
    throw new Error(`cursor time "${read}" at interval ${ck}`);
  await page.focus("#vel-traces svg");
  await page.keyboard.press("ArrowRight");
  if (
    +(await page.getAttribute("#vel-cursor", "data-index")) !==
    Math.min(ck + 1, fvr.time_s.length - 1)
  )
    throw new Error("cursor did not step by key");
  step(
    `velocity cursor at t = ${fvr.time_s[ck].toFixed(3)} s reads ${shownM.length} served traces; marked: ${mark}`,
  );
  step(
    `velocity: ${worst} beyond the threshold in ${(100 * fvr.monte_carlo[worst].exceed_fraction).toFixed(1)} % of iterations; ${checked} traces, joint angles, convergence`,
  );
  // The traces export is the traces shown: the server figure of the checked muscles only.
  {
    const download = async (text) => {
      const [dl] = await Promise.all([
        page.waitForEvent("download"),
        page.click(`#downloads a:text-is("${text}")`),
      ]);
      return readFileSync(await dl.path());
    };
    const svg = (await download("traces SVG")).toString("utf8");
    const unshown = fvr.muscles.filter((m) => !shownM.includes(m));
    const missing = shownM.filter((m) => !svg.includes(`>${m}<`));
    const extra = unshown.filter((m) => svg.includes(`>${m}<`));
    if (missing.length || extra.length)
      throw new Error(`traces SVG: lacks ${missing}, has the unshown ${extra}`);
    const npz = [...(await download("NPZ")).subarray(0, 2)];
    if (String.fromCharCode(...npz) !== "PK") throw new Error("the velocity NPZ is not a zip");
    step(`velocity exports: traces SVG of the ${shownM.length} shown muscles only; NPZ offered`);
  }
  await page.waitForSelector("img[data-figure=velocity_heatmap]");
  await shot("desktop-velocity");
  await axeCheck(page, "the fibre-velocity view");

  // Muscle redundancy along the demo kick: the demo leg, its kick (.mot) and
  // a task (JSON, uploaded through the same file input) whose moments grow
  // to 40 times the demo task's by the end, so the last frames are infeasible.
  const demo = JSON.parse(readFileSync(join(examplesDir, "demo-task.json"), "utf8"));
  await page.setInputFiles("#input-file", join(examplesDir, "demo-leg.json"));
  await page.waitForSelector('#model-list button:has-text("demo-leg")');
  await page.setInputFiles("#input-file", join(examplesDir, "demo-kick.mot"));
  await page.waitForSelector('#motion-list button:has-text("demo-kick")');
  // An OpenSim IK result: its first header line is "Coordinates", whatever the
  // trial; it is listed by its file name.
  {
    const mot = readFileSync(join(examplesDir, "demo-kick.mot"), "utf8");
    const before = await page.locator("#motion-list button").count();
    await page.setInputFiles("#input-file", {
      name: "kick-trial-3_ik.mot",
      mimeType: "text/plain",
      buffer: Buffer.from(`Coordinates${mot.slice(mot.indexOf("\n"))}`),
    });
    await page.waitForFunction(
      (n) => document.querySelectorAll("#motion-list button").length > n,
      before,
    );
    const listed = await page.$$eval("#motion-list button", (bs) => bs.map((b) => b.textContent));
    if (
      listed.some((t) => t.includes("Coordinates")) ||
      !listed.some((t) => t.includes("kick-trial-3_ik"))
    )
      throw new Error(
        `motions listed as ${listed.join(", ")}, not by the file name kick-trial-3_ik`,
      );
    step(`an OpenSim IK file is listed by its file name: ${listed.join(", ")}`);
  }
  const heavy = {
    name: "demo-kick-heavy",
    times: demo.times,
    dofs: demo.dofs,
    generalized_forces: demo.generalized_forces.map((row, i) =>
      row.map((v) => v * (1 + (39 * i * i) / 4)),
    ),
  };
  await page.setInputFiles("#input-file", {
    name: "demo-kick-heavy.json",
    mimeType: "application/json",
    buffer: Buffer.from(JSON.stringify(heavy)),
  });
  await page.waitForSelector('#task-list button:has-text("demo-kick-heavy")');
  step("the demo leg, its kick and a task uploaded through the file input");
  const optionOf = (select, name) =>
    page.evaluate(
      ([sel, name]) =>
        [...document.querySelectorAll(`${sel} option`)].find((o) => o.textContent.startsWith(name))
          .value,
      [select, name],
    );
  await page.selectOption("#job-kind", "motion_feasibility");
  const leg = await optionOf("select[name=model]", "demo-leg");
  await page.selectOption("select[name=model]", leg);
  await page.selectOption(
    "select[name=motion]",
    await optionOf("select[name=motion]", "demo-kick"),
  );
  await page.selectOption(
    "select[name=task]",
    await optionOf("select[name=task]", "demo-kick-heavy"),
  );
  // The frames fields: the server's message on a reversed range next to its field.
  await page.fill("input[name=frames_from]", "0.4");
  await page.fill("input[name=frames_to]", "0.1");
  expectedStatus = [422];
  await page.click("#job-submit");
  await page.waitForFunction(
    () => document.querySelector('label[data-path="/frames/to"] .field-error').textContent !== "",
  );
  expectedStatus = [];
  {
    const text = await page.textContent('label[data-path="/frames/to"] .field-error');
    if (!/to >= from/.test(text)) throw new Error(`frames message: ${text}`);
    step(`motion_feasibility form shows the server's message on /frames/to: ${text}`);
  }
  await page.fill("input[name=frames_from]", "");
  await page.fill("input[name=frames_to]", "");
  const mf = await submit();
  await opened(mf, "motion_feasibility");
  const mfr = await inPage(page, `/v1/jobs/${mf}/result`);
  {
    const cols = await tableAsCsv(page, "", mfr.time_s.length, "#mf-downloads");
    step(
      `motion_feasibility: CSV, NPY and NPZ offered, one table of ${mfr.time_s.length} frames x ${cols} columns`,
    );
  }
  {
    // The view is titled by what the job computed, not only its id.
    const title = await page.textContent("#view-title");
    if (!title.startsWith("motion_feasibility: ") || !title.includes("task demo-kick-heavy"))
      throw new Error(`view title "${title}"`);
    step(`view title: ${title}`);
  }

  const K = mfr.time_s.length;
  const feasibleK = mfr.feasible.map((f, k) => (f ? k : -1)).filter((k) => k >= 0);
  const infeasibleK = mfr.feasible.map((f, k) => (f ? -1 : k)).filter((k) => k >= 0);
  if (!feasibleK.length || !infeasibleK.length)
    throw new Error(
      `the heavy task: ${feasibleK.length} feasible, ${infeasibleK.length} infeasible frames`,
    );
  const runsOf = (ks) => ks.filter((k, i) => i === 0 || ks[i - 1] !== k - 1).length;
  const picked = await page.evaluate(() =>
    [...document.querySelectorAll(".range-pick:checked")].map((c) => c.value),
  );
  const counts = await page.evaluate(() => ({
    series: document.querySelectorAll("#mf-ranges path.series").length,
    bands: document.querySelectorAll("#mf-ranges polygon.band").length,
    shade: document.querySelectorAll("#mf-ranges rect.shade").length,
    capShade: document.querySelectorAll("#mf-capacity rect.shade").length,
    capLine: document.querySelectorAll("#mf-capacity path.series").length,
  }));
  if (
    counts.series !== picked.length ||
    counts.bands < picked.length ||
    counts.shade !== runsOf(infeasibleK) ||
    counts.capShade !== runsOf(infeasibleK) ||
    counts.capLine !== 1
  )
    throw new Error(
      `motion ranges: ${JSON.stringify(counts)} for ${picked.length} muscles, infeasible ${infeasibleK}`,
    );
  // The readouts at a pointed feasible and infeasible frame: as served.
  const colOf = (m) => mfr.muscles.indexOf(m);
  for (const k of [
    feasibleK[Math.floor(feasibleK.length / 2)],
    infeasibleK[infeasibleK.length - 1],
  ]) {
    await pointAt(page, "#mf-ranges", mfr.time_s[k]);
    await page.waitForFunction(
      (k) => document.getElementById("mf-ranges-readout").dataset.index === String(k),
      k,
    );
    const text = await page.textContent("#mf-ranges-readout");
    const want = mfr.feasible[k]
      ? picked.map(
          (m) =>
            `${m} [${act3(mfr.lower[colOf(m)][k])}, ${act3(mfr.upper[colOf(m)][k])}] optimum ${act3(mfr.optimum[colOf(m)][k])}`,
        )
      : [`infeasible (capacity ${mfr.capacity[k].toFixed(3)} ×): no range`];
    if (
      !text.startsWith(`t = ${mfr.time_s[k].toFixed(3)} s`) ||
      want.some((w) => !text.includes(w))
    )
      throw new Error(`ranges readout at frame ${k}: "${text}", served ${want.join("; ")}`);
    step(`motion ranges readout at frame ${k}: ${text}`);
  }
  // Unchecking a muscle redraws the plot and its readout, at the same frame.
  {
    const k = +(await page.getAttribute("#mf-ranges-readout", "data-index"));
    await pointAt(page, "#mf-ranges", mfr.time_s[feasibleK[0]]);
    const gone = picked[0];
    await page.uncheck(`.range-pick[value="${gone}"]`);
    const text = await page.textContent("#mf-ranges-readout");
    if (
      text.includes(`${gone} [`) ||
      (await page.locator("#mf-ranges path.series").count()) !== picked.length - 1
    )
      throw new Error(`after unchecking ${gone} (frame ${k}): "${text}"`);
    step(`unchecking ${gone} redraws the range plot and its readout: ${text}`);
  }
  for (const k of [feasibleK[0], infeasibleK[0]]) {
    await pointAt(page, "#mf-capacity", mfr.time_s[k]);
    await page.waitForFunction(
      (k) => document.getElementById("mf-capacity-readout").dataset.index === String(k),
      k,
    );
    const text = await page.textContent("#mf-capacity-readout");
    const want = `capacity ${mfr.capacity[k].toFixed(3)} × (${mfr.feasible[k] ? "feasible" : mfr.status[k]}`;
    if (!text.includes(want)) throw new Error(`capacity readout "${text}", served ${want}`);
    step(`capacity readout at frame ${k}: ${text}`);
  }
  // The needed map: every cell's colour from the served lower bound, through
  // viridis over [0, 1] (white: not needed; grey: infeasible frame).
  const fills = await page.evaluate(() =>
    [...document.querySelectorAll("#mf-needed g.cells rect")].map((r) => [
      +r.dataset.s,
      +r.dataset.k,
      r.getAttribute("fill"),
    ]),
  );
  if (fills.length !== K * mfr.muscles.length)
    throw new Error(`needed map has ${fills.length} cells`);
  let neededCells = 0;
  for (const [s, k, fill] of fills) {
    const v = mfr.lower[s][k];
    const want =
      !mfr.feasible[k] || v == null
        ? "rgb(187,187,187)"
        : v > 1e-6
          ? `rgb(${expectedColour("viridis", 0, 1, v).join(",")})`
          : "#ffffff";
    if (want !== fill)
      throw new Error(`needed map cell ${mfr.muscles[s]} frame ${k}: ${fill}, served lower ${v}`);
    if (v > 1e-6) neededCells++;
  }
  {
    const s = mfr.lower.findIndex((row) => row.some((v, k) => mfr.feasible[k] && v > 1e-6));
    const k = mfr.lower[s].findIndex((v, k) => mfr.feasible[k] && v > 1e-6);
    const cell = page.locator(`#mf-needed rect[data-s="${s}"][data-k="${k}"]`);
    await cell.scrollIntoViewIfNeeded();
    const box = await cell.boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    const text = await page.textContent("#mf-needed-readout");
    if (
      !text.startsWith(`${mfr.muscles[s]} at t = ${mfr.time_s[k].toFixed(3)} s`) ||
      !text.includes(`needed, lower bound ${act3(mfr.lower[s][k])} activation`)
    )
      throw new Error(`needed readout "${text}", served ${mfr.lower[s][k]}`);
    step(`needed map: ${fills.length} cells as served (${neededCells} needed); readout ${text}`);
  }
  await shot("desktop-motion-feasibility");
  await axeCheck(page, "the motion_feasibility view");

  // The force set along a motion: the demo push with per-frame endpoint
  // Jacobians (the demo leg's, each entry scaled by 1 + 0.3 sin(k / 3 + r +
  // 2 i) at frame k), uploaded as JSON.
  const push = JSON.parse(readFileSync(join(examplesDir, "demo-motion.json"), "utf8"));
  const legModel = JSON.parse(readFileSync(join(examplesDir, "demo-leg.json"), "utf8"));
  push.name = "demo-push-jacobians";
  push.endpoint_jacobians = push.angles_deg.map((_, k) =>
    legModel.endpoint_jacobian.map((row, r) =>
      row.map((v, i) => v * (1 + 0.3 * Math.sin(k / 3 + r + 2 * i))),
    ),
  );
  await page.setInputFiles("#input-file", {
    name: "demo-push-jacobians.json",
    mimeType: "application/json",
    buffer: Buffer.from(JSON.stringify(push)),
  });
  await page.waitForSelector('#motion-list button:has-text("demo-push-jacobians")');
  await page.selectOption("#job-kind", "motion_vectormap");
  await page.selectOption("select[name=model]", leg);
  await page.selectOption(
    "select[name=motion]",
    await optionOf("select[name=motion]", "demo-push-jacobians"),
  );
  await page.fill("input[name=dir_count]", "400");
  await page.fill("input[name=muscles]", "flexor,knee_extensor");
  await page.fill("input[name=alphas]", "0.5,1");
  const mv = await submit();
  await opened(mv, "motion_vectormap");
  const mvr = await inPage(page, `/v1/jobs/${mv}/result`);
  {
    const n = mvr.time_s.length * mvr.directions.length;
    const cols = await tableAsCsv(page, "table ", n, "#mvm-downloads");
    step(
      `motion_vectormap: table CSV, NPY and NPZ offered, one table of ${n} frame-directions x ${cols} columns`,
    );
  }
  const KV = mvr.time_s.length;
  const vdirs = mvr.directions;
  await colourCheck(page, "mvm-map", vdirs, mvr.max_force[0], "max force at frame 0");
  const map0 = await page.evaluate(() => document.getElementById("mvm-map").toDataURL());
  await page.fill("#mvm-frame", String(KV - 1));
  await page.waitForFunction(
    (f) => document.getElementById("mvm-frame-label").textContent.includes(`(frame ${f})`),
    mvr.frames[KV - 1],
  );
  if (map0 === (await page.evaluate(() => document.getElementById("mvm-map").toDataURL())))
    throw new Error("the frame slider did not redraw the map");
  await colourCheck(page, "mvm-map", vdirs, mvr.max_force[KV - 1], `max force at frame ${KV - 1}`);
  await readoutCheck(page, "mvm-map", vdirs, mvr.max_force[KV - 1]);
  // The slider moved under the pointer: the readout is the new frame's.
  await page.evaluate(() => {
    const s = document.getElementById("mvm-frame");
    s.value = "0";
    s.dispatchEvent(new Event("input"));
  });
  const after0 = await readoutIs(
    page,
    "mvm-map",
    mvr.max_force[0],
    "N",
    "the slider moved to frame 0",
  );
  if (after0.text === "") throw new Error("the map readout was cleared by the slider");
  step(
    `frame slider redraws the map (colours as served at frames 0 and ${KV - 1}); readout follows it: ${after0.text}`,
  );
  // Max force over time in the directions nearest +-x, +-y, +-z (found here by brute force).
  const axes = [];
  for (const axis of [0, 1, 2])
    for (const sign of [1, -1]) {
      const best = vdirs.reduce((b, d, i) => (sign * d[axis] > sign * vdirs[b][axis] ? i : b), 0);
      if (!axes.includes(best)) axes.push(best);
    }
  const shownDirs = (await page.getAttribute("#mvm-time", "data-directions"))
    .split(",")
    .map(Number);
  if (
    shownDirs.join() !== axes.join() ||
    (await page.locator("#mvm-time path.series").count()) !== axes.length + 1
  )
    throw new Error(`over-time plot directions ${shownDirs}, nearest the axes ${axes}`);
  const topForce = Math.max(...mvr.max_force.flat().filter(Number.isFinite));
  const dec = Math.max(0, Math.ceil(-Math.log10(topForce / 1000)));
  {
    const k = Math.floor(KV / 2);
    await pointAt(page, "#mvm-time", mvr.time_s[k]);
    await page.waitForFunction(
      (k) => document.getElementById("mvm-time-readout").dataset.index === String(k),
      k,
    );
    const text = await page.textContent("#mvm-time-readout");
    const want = [
      ...axes.map((i) => `d${i} ${mvr.max_force[k][i].toFixed(dec)}`),
      `peak ${mvr.peak_force[k].toFixed(dec)}`,
    ];
    if (want.some((w) => !text.includes(w)))
      throw new Error(`over-time readout "${text}", served ${want}`);
    await pointAt(page, "#mvm-time", mvr.time_s[k], true);
    if (+(await page.inputValue("#mvm-frame")) !== k)
      throw new Error("a click on the plot did not move the slider");
    step(
      `max force over time: ${axes.length} directions and the peak; readout ${text}; a click moved the slider to frame ${k}`,
    );
  }
  {
    await page.locator("#mvm-map").scrollIntoViewIfNeeded();
    const box = await page.locator("#mvm-map").boundingBox();
    await page.mouse.click(box.x + box.width * 0.3, box.y + box.height * 0.6);
    const now = (await page.getAttribute("#mvm-time", "data-directions")).split(",");
    if (now.length !== axes.length + 1) throw new Error(`a click on the map: directions ${now}`);
    const k = 2;
    await pointAt(page, "#mvm-bounds-plot", mvr.time_s[k]);
    await page.waitForFunction(
      (k) => document.getElementById("mvm-bounds-readout").dataset.index === String(k),
      k,
    );
    const text = await page.textContent("#mvm-bounds-readout");
    const b = mvr.bounds.flexor;
    if (
      !text.includes(
        `lower bound ${act3(b.lower_min[0][k])} to ${act3(b.lower_max[0][k])}, upper bound ${act3(b.upper_min[0][k])} to ${act3(b.upper_max[0][k])}`,
      )
    )
      throw new Error(`bounds readout "${text}"`);
    step(`a click on the map adds its direction; bounds readout: ${text}`);
  }
  await shot("desktop-motion-vectormap");
  await axeCheck(page, "the motion_vectormap view");

  // A phone: reopen each view from its URL, tap for readouts, no sideways scroll.
  phoneBrowser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    args,
    timeout: 20000,
  });
  const phone = await phoneBrowser.newContext({
    viewport: { width: 390, height: 844 },
    deviceScaleFactor: 3,
    isMobile: true,
    hasTouch: true,
  });
  const mobile = await phone.newPage();
  watchConsole(mobile);
  mobile.setDefaultTimeout(30000);
  for (const [id, kind, hash] of [
    [vm, "vectormap"],
    [st, "vectormap_stats"],
    [vmLost, "comparison", `compare=${vm},${vmLost}`],
    [mc, "force_monte_carlo"],
    [po, "polytope"],
    [fv, "fiber_velocity"],
    [op, "optimum"],
    [sa, "activation_samples"],
    [saMulti, "activation_samples-tasks"],
    [mf, "motion_feasibility"],
    [mv, "motion_vectormap"],
  ]) {
    await mobile.setViewportSize({ width: 390, height: 844 });
    await mobile.goto(`${base}/#${hash || `job=${id}`}`);
    await mobile.waitForFunction(
      (id) =>
        document.getElementById("view-title").textContent.endsWith(id) &&
        document.getElementById("view").dataset.renderMs,
      id,
    );
    await viewInSight(mobile, id, `${kind} reopened on the phone`);
    renderTimes.push(
      `phone ${kind} ${await mobile.evaluate(() => document.getElementById("view").dataset.renderMs)} ms`,
    );
    await wordingCheck(mobile, kind);
    await textSizeCheck(mobile, `${kind} at 390 px`);
    await overflowCheck(mobile, `${kind} at 390 px`);
    if (kind === "vectormap") {
      const r = await inPage(mobile, `/v1/jobs/${vm}/result?muscles=`);
      await colourCheck(mobile, "map2d", r.directions, r.max_force, "max force on the phone");
      await readoutCheck(mobile, "map2d", r.directions, r.max_force, true);
      // Taps read (and choose) only: no job.
      const posts = [];
      const onPost = (q) => {
        if (q.method() === "POST" && new URL(q.url()).pathname === "/v1/jobs") posts.push(q.url());
      };
      mobile.on("request", onPost);
      const box = await mobile.locator("#map2d").boundingBox();
      let last = "";
      for (const fx of [0.3, 0.45, 0.6, 0.75]) {
        await mobile.touchscreen.tap(box.x + box.width * fx, box.y + box.height * 0.5);
        const t = await mobile.textContent("#map2d-readout");
        if (!t.includes(":") || t === last) throw new Error(`tap at ${fx}: readout "${t}"`);
        last = t;
      }
      await mobile.waitForTimeout(500);
      mobile.off("request", onPost);
      if (posts.length) throw new Error(`${posts.length} jobs submitted by 4 taps on the map`);
      step("phone: 4 taps on the map read 4 values and submitted no job");
    }
    if (kind === "polytope") {
      const ta = await mobile.evaluate(
        () => getComputedStyle(document.getElementById("poly3d")).touchAction,
      );
      if (ta !== "none") throw new Error(`the polytope canvas has touch-action ${ta}`);
    }
    await mobile.screenshot({ path: join(shotDir, `phone-${kind}.png`), fullPage: true });
    await axeCheck(mobile, `the ${kind} view on the phone`);
    await mobile.setViewportSize({ width: 360, height: 740 });
    await mobile.waitForTimeout(200);
    await overflowCheck(mobile, `${kind} at 360 px`);
    await textSizeCheck(mobile, `${kind} at 360 px`);
    if (kind === "vectormap") {
      // The job list at 360 px: every shown job's status, progress and
      // buttons inside the window, no sideways-scrolling box.
      const list = await mobile.evaluate(() => {
        const box = document.querySelector("#job-table").closest(".table-box");
        const out = [];
        for (const tr of document.querySelectorAll("#job-table tbody tr:not([hidden])"))
          for (const e of tr.querySelectorAll("td.status, progress, button")) {
            const r = e.getBoundingClientRect();
            out.push({ what: e.textContent || e.tagName, left: r.left, right: r.right });
          }
        return { cut: box.scrollWidth - box.clientWidth, w: window.innerWidth, out };
      });
      const outside = list.out.filter((e) => e.left < 0 || e.right > list.w + 0.5);
      if (list.cut > 1 || outside.length || !list.out.length)
        throw new Error(
          `job list at 360 px: ${list.cut} px scrolled sideways; ${outside.length} of ${list.out.length} status, progress and button elements outside the window (${outside
            .slice(0, 3)
            .map((e) => `${e.what} at ${Math.round(e.left)}-${Math.round(e.right)}`)
            .join(", ")})`,
        );
      step(
        `phone: the job list at 360 px shows ${list.out.length} status, progress and button elements inside the window`,
      );
    }
  }
  step("every view reopened from its URL at 390 and 360 px: no horizontal overflow");
  await phoneBrowser.close();
  phoneBrowser = null;

  // Tokens: a server that wants one (simulated here: 401 without it, the
  // header stripped before the request reaches the anonymous test server).
  const seen = [];
  await page.route(`${base}/**`, (route) => {
    const req = route.request();
    const path = new URL(req.url()).pathname;
    if (!path.startsWith("/v1/") && path !== "/openapi.json") return route.continue();
    const auth = req.headers().authorization;
    seen.push([path, auth]);
    if (auth !== "Bearer lab-token") {
      return route.fulfill({
        status: 401,
        headers: {
          "content-type": "application/problem+json",
          "www-authenticate": 'Bearer realm="musclefeas"',
        },
        body: JSON.stringify({
          type: "/problems/unauthorized",
          title: "Unauthorized",
          status: 401,
          detail: "a bearer token is required",
        }),
      });
    }
    const headers = { ...req.headers() };
    delete headers.authorization;
    return route.continue({ headers });
  });
  expectedStatus = [401];
  await page.goto(`${base}/`);
  await page.waitForSelector("#auth-prompt:visible");
  const prompt = await page.textContent("#auth-prompt");
  if (!prompt.startsWith("Token needed")) throw new Error(`auth prompt: ${prompt}`);
  step(`401 prompts: ${prompt}`);
  expectedStatus = [];
  await page.fill("#token", "lab-token");
  await page.click("#token-form button");
  await page.waitForSelector('#message:text("ready")');
  if (await page.isVisible("#auth-prompt"))
    throw new Error("auth prompt still shown with a good token");
  const from = seen.length;
  await page.locator(`#job-table tbody tr[data-job="${fv}"] button:text("view")`).click();
  await page.waitForFunction(() => {
    const img = document.querySelector("img[data-figure=velocity_heatmap]");
    return img && img.complete && img.naturalWidth > 0;
  });
  const after = seen.slice(from);
  if (!after.some(([path]) => path.includes("/figures/")))
    throw new Error("figure not fetched through fetch()");
  const bare = after.filter(([, auth]) => auth !== "Bearer lab-token");
  if (bare.length) throw new Error(`requests without the token: ${JSON.stringify(bare)}`);
  step(`token sent on ${after.length} requests, figure included`);
  await page.unroute(`${base}/**`);
} catch (e) {
  errors.push(`failed: ${e.message}`);
} finally {
  if (phoneBrowser) await phoneBrowser.close();
  await browser.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(
  `[dashboard] render times (headless chromium, software GL; desktop: job succeeded -> view drawn, phone: reopened from its URL -> view drawn): ${renderTimes.join(", ")}`,
);
if (errors.length) {
  console.error(errors.join("\n"));
  process.exit(1);
}
console.log("[dashboard] ok");
