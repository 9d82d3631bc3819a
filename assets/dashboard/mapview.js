// One sphere map on screen: a 2-D map (or the globe) that resizes with its
// box and stays sharp on high-density screens, a colour bar with round ticks,
// a readout of direction, latitude/longitude and value under the pointer (or
// a tap), the picked direction marked, and a text alternative for screen
// readers. Maps of one view share a `MapState` (projection, centre, pick).

import { css, tickLabel, ticks, valueText as fmt } from "./scale.js";
import {
  colourRaster,
  drawMap,
  inverse,
  latLon,
  makeGlobe,
  mapPixel,
  ring,
  unit,
} from "./sphere.js";

const DEG = Math.PI / 180;

/** HTML of a map figure: canvas `id`, its readout, its colour bar and caption. */
export function mapFigure(id, caption, { wide = false } = {}) {
  return `<figure class="map${wide ? " wide" : ""}"><div class="canvas-box"><canvas id="${id}" class="map2d pickable" tabindex="0" role="img" aria-label="${caption}"></canvas></div>
    <canvas id="${id}-bar" class="bar" aria-hidden="true"></canvas>
    <figcaption id="${id}-caption">${caption}</figcaption><output id="${id}-readout" class="readout" aria-live="polite"></output></figure>`;
}

/** HTML of the globe (WebGL canvas, an overlay for axes and input, a readout). */
export function globeFigure(id, caption) {
  return `<figure class="globe-figure"><div class="globe-box"><canvas id="${id}" class="globe" aria-hidden="true"></canvas>
    <canvas id="${id}-overlay" class="globe-overlay pickable" tabindex="0" role="img" aria-label="${caption}; arrow keys rotate"></canvas></div>
    <figcaption>${caption}: drag or arrow keys to rotate</figcaption><output id="${id}-readout" class="readout" aria-live="polite"></output></figure>`;
}

/** Shared state of a view's maps: projection, centre longitude, picked direction. */
export class MapState {
  constructor() {
    this.projection = "mollweide";
    this.centre = 0;
    this.picked = null;
    this.maps = [];
    this.onPick = null;
    this.onChoose = null;
  }
  add(m) {
    this.maps.push(m);
    return m;
  }
  redraw() {
    for (const m of this.maps) m.draw();
  }
  /** Marks direction `d` (a click or tap): `onChoose` may offer work for it. */
  choose(d) {
    this.picked = d;
    this.redraw();
    if (this.onChoose) this.onChoose(d);
  }
  /** Marks direction `d` and runs `onPick` on it (an explicit request). */
  pick(d) {
    this.picked = d;
    this.redraw();
    if (this.onPick) this.onPick(d);
  }
}

/** The served direction nearest to unit vector `d` (largest d · d_i / |d_i|),
 *  not the raster cell's: with dense sets the readout names the closest one. */
function nearestIndex(dirs, d) {
  let best = -1;
  let bd = -Infinity;
  for (let i = 0; i < dirs.length; i++) {
    const [x, y, z] = dirs[i];
    const s = (x * d[0] + y * d[1] + z * d[2]) / (Math.hypot(x, y, z) || 1);
    if (s > bd) {
      bd = s;
      best = i;
    }
  }
  return best;
}

/** Readout text of direction `i` of what a map shows (`data` as given to `set`). */
function readoutText(data, i) {
  const d = data.dirs[i];
  const [lat, lon] = latLon(d);
  return `(${d.map((x) => x.toFixed(2)).join(", ")}), lat ${lat.toFixed(1)}°, lon ${lon.toFixed(1)}°: ${fmt(data.values[i], data.unit, data.scale)}`;
}

/** Writes the readout of the direction `d` read last (null: cleared), from
 *  what the map shows now, so no number outlives the figure it was read from. */
function writeReadout(el, data, d) {
  const i = d && data ? nearestIndex(data.dirs, d) : -1;
  if (i < 0) {
    el.textContent = "";
    delete el.dataset.index;
    return;
  }
  el.textContent = readoutText(data, i);
  el.dataset.index = i;
}

/** Pointer and tap handling shared by the 2-D maps and the globe: hovering or
 *  tapping reads (`show(d)`; a mouse leaving clears), a click or tap also
 *  chooses the direction (`state.choose`), which starts nothing by itself. */
function attachPointer(el, state, locate, show) {
  const at = (ev) => {
    const r = el.getBoundingClientRect();
    return locate(ev.clientX - r.left, ev.clientY - r.top, r);
  };
  el.addEventListener("pointermove", (ev) => {
    const d = at(ev);
    if (d) show(d);
  });
  el.addEventListener("pointerdown", (ev) => {
    if (ev.pointerType !== "mouse") {
      const d = at(ev);
      if (d) show(d);
    }
  });
  let down = null;
  el.addEventListener("pointerdown", (ev) => {
    down = [ev.clientX, ev.clientY];
  });
  el.addEventListener("click", (ev) => {
    // A drag (globe rotation) is not a pick.
    if (down && Math.hypot(ev.clientX - down[0], ev.clientY - down[1]) > 4) return;
    const d = at(ev);
    if (d) state.choose(d);
  });
  el.addEventListener("pointerleave", (ev) => {
    if (ev.pointerType === "mouse") show(null);
  });
}

/** A 2-D sphere map of per-direction values. */
export class SphereMap {
  /** `id`: the canvas (from mapFigure); `state`: the view's MapState. */
  constructor(id, state) {
    this.canvas = document.getElementById(id);
    this.bar = document.getElementById(`${id}-bar`);
    this.readout = document.getElementById(`${id}-readout`);
    this.state = state;
    this.data = null;
    this.read = null;
    state.add(this);
    attachPointer(
      this.canvas,
      state,
      (x, y, r) => {
        const ll = inverse(
          state.projection,
          (x / r.width) * 2 - 1,
          1 - (y / r.height) * 2,
          state.centre,
        );
        return ll && unit(ll[0] * DEG, ll[1] * DEG);
      },
      (d) => this.show(d),
    );
    new ResizeObserver(() => this.schedule()).observe(this.canvas.parentElement);
  }

  /** Sets what the map shows: `{dirs, raster, values, scale, unit, label, hatch}`. */
  set(data) {
    this.data = data;
    this.rgba = colourRaster(data.raster, data.values, data.scale);
    this.draw();
    writeReadout(this.readout, this.data, this.read);
  }

  schedule() {
    if (!this.pending)
      this.pending = requestAnimationFrame(() => {
        this.pending = 0;
        this.draw();
      });
  }

  /** Shows the value at direction `d` in the readout (null clears it). */
  show(d) {
    this.read = d;
    writeReadout(this.readout, this.data, d);
  }

  draw() {
    // A map of a view since replaced draws nothing.
    if (!this.data || !this.canvas.isConnected) return;
    const { canvas, state } = this;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(120, Math.round(canvas.parentElement.clientWidth * dpr));
    // The picked direction's ring: 1 CSS px wide up to 500 px, then wider.
    this.ringCss = Math.max(1, w / dpr / 500);
    this.paint(canvas, w, dpr);
    Object.assign(canvas.dataset, {
      projection: state.projection,
      centre: state.centre,
      lo: this.data.scale.lo,
      hi: this.data.scale.hi,
      scale: this.data.scale.kind,
    });
    canvas.setAttribute("aria-label", describe(this.data));
    drawBar(this.bar, this.data.scale, this.data.barLabel || this.data.unit);
    // Exports draw the same map at k times its pixels (panel.js, mapPng).
    canvas.paintAt = (target, k) => this.paint(target, Math.round(w * k), dpr * k);
  }

  /** Draws the map on `target`, `w` pixels wide (2:1), at `px` pixels per CSS pixel. */
  paint(target, w, px) {
    const { state } = this;
    if (target.width !== w) {
      target.width = w;
      target.height = Math.round(w / 2);
    }
    drawMap(target, this.rgba, state.projection, state.centre, this.data.hatch);
    if (state.picked) {
      const [x, y] = mapPixel(target, state.projection, state.centre, state.picked);
      ring(target.getContext("2d"), x, y, px * this.ringCss);
    }
  }
}

/** A text alternative: what is mapped, its range and where its extremes are. */
export function describe({ label, dirs, values, unit: u, scale: sc }) {
  let lo = -1;
  let hi = -1;
  values.forEach((v, i) => {
    if (!Number.isFinite(v)) return;
    if (lo < 0 || v < values[lo]) lo = i;
    if (hi < 0 || v > values[hi]) hi = i;
  });
  if (hi < 0) return `${label}: no values`;
  const at = (i) => {
    const [a, b] = latLon(dirs[i]);
    return `lat ${a.toFixed(0)}°, lon ${b.toFixed(0)}°`;
  };
  return `${label} over ${dirs.length} directions: from ${fmt(values[lo], u, sc)} at ${at(lo)} to ${fmt(values[hi], u, sc)} at ${at(hi)}`;
}

/** A horizontal colour bar (full width of its box) with ticks at round numbers;
 *  `canvas.paintAt(target, k)` draws it again at k times its pixels (exports). */
export function drawBar(canvas, sc, label) {
  const dpr = window.devicePixelRatio || 1;
  const cssW = Math.max(120, canvas.parentElement.clientWidth);
  canvas.style.width = `${cssW}px`;
  canvas.style.height = "40px";
  paintBar(canvas, sc, label, cssW, dpr);
  canvas.dataset.label = label;
  canvas.paintAt = (target, k) => paintBar(target, sc, label, cssW, dpr * k);
}

/** Draws a colour bar `cssW` CSS pixels wide and 40 high at `px` pixels per CSS pixel. */
function paintBar(canvas, sc, label, cssW, px) {
  canvas.width = Math.round(cssW * px);
  canvas.height = Math.round(40 * px);
  const ctx = canvas.getContext("2d");
  ctx.scale(px, px);
  const l = 10;
  const r = cssW - 10;
  const bw = r - l;
  for (let x = 0; x < bw; x++) {
    ctx.fillStyle = css(sc.colour(sc.lo + ((sc.hi - sc.lo) * (x + 0.5)) / bw));
    ctx.fillRect(l + x, 2, 1.5, 12);
  }
  ctx.strokeStyle = "#444";
  ctx.strokeRect(l, 2, bw, 12);
  ctx.fillStyle = "#222";
  ctx.font = "11px sans-serif";
  ctx.textAlign = "center";
  const ts = ticks(sc.lo, sc.hi, Math.max(2, Math.min(6, Math.floor(bw / 70))));
  for (const t of ts) {
    const x = l + ((t - sc.lo) / (sc.hi - sc.lo || 1)) * bw;
    ctx.fillRect(x - 0.5, 14, 1, 4);
    ctx.fillText(tickLabel(t, ts), x, 28);
  }
  ctx.textAlign = "right";
  ctx.fillText(label, r, 39);
}

/** The globe of a view: shows `set()` data like a SphereMap, rotates, picks. */
export class GlobeMap {
  constructor(id, state) {
    this.canvas = document.getElementById(id);
    this.overlay = document.getElementById(`${id}-overlay`);
    this.readout = document.getElementById(`${id}-readout`);
    this.state = state;
    this.read = null;
    this.globe = makeGlobe(this.canvas, this.overlay);
    if (!this.globe) return;
    state.add(this);
    attachPointer(
      this.overlay,
      state,
      (x, y, r) => this.globe.directionAt(x, y, r.width),
      (d) => this.show(d),
    );
    new ResizeObserver(() => this.resize()).observe(this.overlay.parentElement);
    this.resize();
  }

  resize() {
    if (!this.overlay.isConnected) return;
    const px = Math.round(this.overlay.parentElement.clientWidth * (window.devicePixelRatio || 1));
    if (px > 0 && px !== this.canvas.width) this.globe.resize(px);
  }

  set(data) {
    this.data = data;
    if (!this.globe) return;
    if (this.faced !== this.state.centre) {
      this.faced = this.state.centre;
      this.globe.face(this.state.centre);
    }
    this.globe.setTexture(colourRaster(data.raster, data.values, data.scale));
    this.draw();
    writeReadout(this.readout, this.data, this.read);
  }

  show(d) {
    this.read = d;
    writeReadout(this.readout, this.data, d);
  }

  draw() {
    if (this.globe) this.globe.mark(this.state.picked);
    if (this.data)
      this.overlay.setAttribute("aria-label", `${describe(this.data)}; globe, arrow keys rotate`);
  }
}
