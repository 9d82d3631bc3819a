// Vectormaps on screen: nearest-direction rasters (each computed direction is
// drawn as the cell of sphere points closest to it, the same rule as the
// server's figures), Mollweide / equirectangular maps centred on a chosen
// longitude, hatching, markers, and a WebGL globe with axes that rotates by
// dragging or by the arrow keys.

import { MISSING } from "./scale.js";

/** Equirectangular raster size: 1 degree cells. */
export const W = 360;
export const H = 180;

export const unit = (lat, lon) => [
  Math.cos(lat) * Math.cos(lon),
  Math.cos(lat) * Math.sin(lon),
  Math.sin(lat),
];
const DEG = Math.PI / 180;
/** Longitude wrapped into [-180, 180). */
export const wrapLon = (l) => ((((l + 180) % 360) + 360) % 360) - 180;

/** For every 1-degree cell, the index of the nearest direction (a uniform 3-D
 *  grid over the cube keeps each query near O(1)). */
export function nearestRaster(dirs) {
  const g = Math.max(1, Math.min(64, Math.ceil(Math.sqrt(dirs.length))));
  const cellOf = (x) => Math.min(g - 1, Math.max(0, Math.floor(((x + 1) / 2) * g)));
  const cells = Array.from({ length: g * g * g }, () => []);
  dirs.forEach((d, i) => {
    if (d.every(Number.isFinite))
      cells[(cellOf(d[0]) * g + cellOf(d[1])) * g + cellOf(d[2])].push(i);
  });
  const out = new Int32Array(W * H).fill(-1);
  const size = 2 / g;
  for (let r = 0; r < H; r++) {
    for (let c = 0; c < W; c++) {
      const p = unit(((90 - (r + 0.5)) * Math.PI) / 180, ((-180 + (c + 0.5)) * Math.PI) / 180);
      const ci = p.map(cellOf);
      let best = Infinity;
      let bi = -1;
      for (let ring = 0; ring <= g; ring++) {
        if (bi >= 0 && (Math.max(0, ring - 1) * size) ** 2 > best) break;
        for (let i = Math.max(0, ci[0] - ring); i <= Math.min(g - 1, ci[0] + ring); i++) {
          for (let j = Math.max(0, ci[1] - ring); j <= Math.min(g - 1, ci[1] + ring); j++) {
            for (let k = Math.max(0, ci[2] - ring); k <= Math.min(g - 1, ci[2] + ring); k++) {
              if (Math.max(Math.abs(i - ci[0]), Math.abs(j - ci[1]), Math.abs(k - ci[2])) !== ring)
                continue;
              for (const idx of cells[(i * g + j) * g + k]) {
                const d = dirs[idx];
                const d2 = (d[0] - p[0]) ** 2 + (d[1] - p[1]) ** 2 + (d[2] - p[2]) ** 2;
                if (d2 < best) {
                  best = d2;
                  bi = idx;
                }
              }
            }
          }
        }
      }
      out[r * W + c] = bi;
    }
  }
  return out;
}

/** The raster cell (index into W x H) holding latitude/longitude in degrees. */
export function cellAt(lat, lon) {
  const r = Math.min(H - 1, Math.max(0, Math.floor(90 - lat)));
  const c = Math.min(W - 1, Math.max(0, Math.floor(wrapLon(lon) + 180)));
  return r * W + c;
}

/** RGBA texture (W x H) of `values` through the raster, coloured by `sc.colour`. */
export function colourRaster(raster, values, sc) {
  const px = new Uint8Array(W * H * 4);
  for (let i = 0; i < W * H; i++) {
    const c = raster[i] >= 0 ? sc.colour(values[raster[i]]) : MISSING;
    px[i * 4] = c[0];
    px[i * 4 + 1] = c[1];
    px[i * 4 + 2] = c[2];
    px[i * 4 + 3] = 255;
  }
  return px;
}

/** Map coordinates (u, v in [-1, 1]) to latitude and longitude in degrees, or
 *  null off the map; `centre` is the longitude drawn in the middle. */
export function inverse(projection, u, v, centre = 0) {
  if (Math.abs(v) > 1) return null;
  if (projection === "equirectangular")
    return Math.abs(u) > 1 ? null : [v * 90, wrapLon(u * 180 + centre)];
  const t = Math.asin(v);
  const lon = (Math.PI * u) / Math.cos(t);
  if (Math.abs(lon) > Math.PI) return null;
  return [Math.asin((2 * t + Math.sin(2 * t)) / Math.PI) / DEG, wrapLon(lon / DEG + centre)];
}

/** Latitude and longitude (degrees) to map coordinates (u, v in [-1, 1]); for
 *  Mollweide theta solves 2 theta + sin 2 theta = pi sin(lat) (Newton). */
export function forward(projection, lat, lon, centre = 0) {
  const rel = wrapLon(lon - centre);
  if (projection === "equirectangular") return [rel / 180, lat / 90];
  const phi = lat * DEG;
  let t = phi;
  for (let k = 0; k < 30 && Math.abs(Math.abs(phi) - Math.PI / 2) > 1e-9; k++) {
    const f = 2 * t + Math.sin(2 * t) - Math.PI * Math.sin(phi);
    t -= f / (2 + 2 * Math.cos(2 * t) || 1e-12);
  }
  if (Math.abs(Math.abs(phi) - Math.PI / 2) <= 1e-9) t = phi;
  return [(rel / 180) * Math.cos(t), Math.sin(t)];
}

/** Latitude and longitude (degrees) of a direction (z up, longitude from +x towards +y). */
export function latLon(d) {
  const r = Math.hypot(d[0], d[1], d[2]) || 1;
  return [Math.asin(Math.max(-1, Math.min(1, d[2] / r))) / DEG, Math.atan2(d[1], d[0]) / DEG];
}

/** Draws a coloured raster on a 2-D canvas (2:1, its full size), hatching the
 *  cells where `hatch[cell]` is set, with the axis directions labelled. */
export function drawMap(canvas, rgba, projection, centre = 0, hatch = null) {
  const ctx = canvas.getContext("2d");
  const { width: w, height: h } = canvas;
  const img = ctx.createImageData(w, h);
  const period = Math.max(6, Math.round(w / 90));
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const ll = inverse(projection, ((x + 0.5) / w) * 2 - 1, 1 - ((y + 0.5) / h) * 2, centre);
      const o = (y * w + x) * 4;
      if (!ll) {
        img.data[o] = img.data[o + 1] = img.data[o + 2] = img.data[o + 3] = 255;
        continue;
      }
      const cell = cellAt(ll[0], ll[1]);
      if (hatch && hatch[cell] && (x + y) % period < Math.max(1, period / 5)) {
        img.data[o] = img.data[o + 1] = img.data[o + 2] = 255;
        img.data[o + 3] = 255;
        continue;
      }
      img.data.set(rgba.subarray(cell * 4, cell * 4 + 4), o);
    }
  }
  ctx.putImageData(img, 0, 0);
  const dpr = window.devicePixelRatio || 1;
  const font = Math.round(dpr * Math.max(10, Math.min(20, h / dpr / 20)));
  ctx.font = `bold ${font}px sans-serif`;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.lineJoin = "round";
  for (const [label, d] of [
    ["+x", [1, 0, 0]],
    ["−x", [-1, 0, 0]],
    ["+y", [0, 1, 0]],
    ["−y", [0, -1, 0]],
    ["+z", [0, 0, 1]],
    ["−z", [0, 0, -1]],
  ]) {
    const [lat, lon] = latLon(d);
    const [u, v] = forward(projection, lat, lon, centre);
    if (Math.abs(u) > 0.97) continue;
    const x = (w * (u + 1)) / 2;
    const y = Math.min(h - font, Math.max(font, (h * (1 - v)) / 2));
    // A dark outline under white text: readable on every colour of the scale.
    ctx.lineWidth = Math.max(3, font / 4);
    ctx.strokeStyle = "#000";
    ctx.strokeText(label, x, y);
    ctx.fillStyle = "#fff";
    ctx.fillText(label, x, y);
  }
}

/** Canvas pixel of a direction on a drawn map. */
export function mapPixel(canvas, projection, centre, d) {
  const [lat, lon] = latLon(d);
  const [u, v] = forward(projection, lat, lon, centre);
  return [((u + 1) / 2) * canvas.width, ((1 - v) / 2) * canvas.height];
}

/** Marks a point of a canvas with a black-and-white ring (visible on any colour). */
export function ring(ctx, x, y, scale = 1) {
  ctx.lineWidth = 2 * scale;
  for (const [colour, r] of [
    ["#000", 7],
    ["#fff", 5],
  ]) {
    ctx.strokeStyle = colour;
    ctx.beginPath();
    ctx.arc(x, y, r * scale, 0, 2 * Math.PI);
    ctx.stroke();
  }
}

const VS = `attribute vec3 p; attribute vec2 uv; uniform mat3 R; varying vec2 t; varying float shade;
void main() { vec3 q = R * vec3(p.y, p.z, p.x); t = uv; shade = 0.55 + 0.45 * max(q.z, 0.0);
  gl_Position = vec4(q.x * 0.8, q.y * 0.8, -q.z * 0.5, 1.0); }`;
const FS = `precision mediump float; uniform sampler2D tex; varying vec2 t; varying float shade;
void main() { gl_FragColor = vec4(texture2D(tex, t).rgb * shade, 1.0); }`;

/** A WebGL globe on `canvas` with a 2-D `overlay` canvas on top (the x, y, z
 *  axes and the picked direction). `setTexture(rgba)` recolours it, `mark(d)`
 *  marks a direction, `directionAt(x, y)` inverts a canvas point (CSS pixels).
 *  Returns null (and says so in the canvas's place) when the browser has no WebGL. */
export function makeGlobe(canvas, overlay) {
  const gl = canvas.getContext("webgl", { preserveDrawingBuffer: true, antialias: true });
  if (!gl) {
    const note = document.createElement("p");
    note.textContent = "This browser has no WebGL: the globe is not shown (the 2-D map is).";
    canvas.replaceWith(note);
    overlay.remove();
    return null;
  }
  const sh = (type, src) => {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    return s;
  };
  const prog = gl.createProgram();
  gl.attachShader(prog, sh(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  gl.useProgram(prog);
  // A latitude-longitude mesh: 2-degree quads, texture coordinates = the raster's.
  const pos = [];
  const uv = [];
  const idx = [];
  const NLAT = 90;
  const NLON = 180;
  for (let i = 0; i <= NLAT; i++) {
    for (let j = 0; j <= NLON; j++) {
      const lat = Math.PI / 2 - (i / NLAT) * Math.PI;
      const lon = -Math.PI + (j / NLON) * 2 * Math.PI;
      pos.push(...unit(lat, lon));
      uv.push(j / NLON, i / NLAT);
    }
  }
  for (let i = 0; i < NLAT; i++)
    for (let j = 0; j < NLON; j++) {
      const a = i * (NLON + 1) + j;
      const b = a + NLON + 1;
      idx.push(a, b, a + 1, a + 1, b, b + 1);
    }
  const buffer = (data, name, size) => {
    gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(data), gl.STATIC_DRAW);
    const loc = gl.getAttribLocation(prog, name);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
  };
  buffer(pos, "p", 3);
  buffer(uv, "uv", 2);
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, gl.createBuffer());
  gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint16Array(idx), gl.STATIC_DRAW);
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, tex);
  for (const [k, v] of [
    [gl.TEXTURE_MIN_FILTER, gl.NEAREST],
    [gl.TEXTURE_MAG_FILTER, gl.NEAREST],
    [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE],
    [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE],
  ])
    gl.texParameteri(gl.TEXTURE_2D, k, v);
  gl.enable(gl.DEPTH_TEST);
  let yaw = 0.4;
  let pitch = 0.3;
  let marked = null;
  // Column-major: rotate about screen-up by yaw, then about screen-right by pitch.
  const rotation = () => {
    const cy = Math.cos(yaw);
    const sy = Math.sin(yaw);
    const cp = Math.cos(pitch);
    const sp = Math.sin(pitch);
    return [cy, sp * sy, -cp * sy, 0, cp, sp, sy, -sp * cy, cp * cy];
  };
  /** Screen coordinates (q.x, q.y in [-1, 1], q.z > 0 in front) of a direction: q = R (d_y, d_z, d_x). */
  const project = (d) => {
    const R = rotation();
    const p = [d[1], d[2], d[0]];
    return [0, 1, 2].map((r) => R[r] * p[0] + R[3 + r] * p[1] + R[6 + r] * p[2]);
  };
  const drawOverlay = () => {
    const ctx = overlay.getContext("2d");
    const { width: w, height: h } = overlay;
    const s = w / 2;
    ctx.clearRect(0, 0, w, h);
    ctx.font = `bold ${Math.round(w / 22)}px sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.lineJoin = "round";
    for (const [name, d, colour] of [
      ["x", [1, 0, 0], "#d62728"],
      ["y", [0, 1, 0], "#2ca02c"],
      ["z", [0, 0, 1], "#1f77b4"],
    ]) {
      const q = project(d);
      const px = (f) => [s + q[0] * 0.8 * s * f, s - q[1] * 0.8 * s * f];
      const [x0, y0] = px(q[2] > 0 ? 1 : 0.2);
      const [x1, y1] = px(1.12);
      ctx.strokeStyle = colour;
      ctx.lineWidth = Math.max(2, w / 150);
      ctx.setLineDash(q[2] > 0 ? [] : [4, 4]);
      ctx.beginPath();
      ctx.moveTo(x0, y0);
      ctx.lineTo(x1, y1);
      ctx.stroke();
      ctx.setLineDash([]);
      const [tx, ty] = px(1.2);
      ctx.lineWidth = 3;
      ctx.strokeStyle = "#fff";
      ctx.strokeText(`+${name}`, tx, ty);
      ctx.fillStyle = colour;
      ctx.fillText(`+${name}`, tx, ty);
    }
    if (marked) {
      const q = project(marked);
      if (q[2] > 0) ring(ctx, s + q[0] * 0.8 * s, s - q[1] * 0.8 * s, w / 300);
    }
  };
  const draw = () => {
    gl.uniformMatrix3fv(gl.getUniformLocation(prog, "R"), false, new Float32Array(rotation()));
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.drawElements(gl.TRIANGLES, idx.length, gl.UNSIGNED_SHORT, 0);
    drawOverlay();
    Object.assign(canvas.dataset, { yaw, pitch });
  };
  let drag = null;
  const turn = (dy, dp) => {
    yaw += dy;
    pitch = Math.max(-1.5, Math.min(1.5, pitch + dp));
    draw();
  };
  overlay.addEventListener("pointerdown", (e) => {
    drag = [e.clientX, e.clientY];
    overlay.setPointerCapture(e.pointerId);
  });
  overlay.addEventListener("pointerup", () => {
    drag = null;
  });
  overlay.addEventListener("pointermove", (e) => {
    if (!drag) return;
    turn((e.clientX - drag[0]) * 0.01, (e.clientY - drag[1]) * 0.01);
    drag = [e.clientX, e.clientY];
  });
  overlay.addEventListener("keydown", (e) => {
    const step = {
      ArrowLeft: [-0.1, 0],
      ArrowRight: [0.1, 0],
      ArrowUp: [0, -0.1],
      ArrowDown: [0, 0.1],
    }[e.key];
    if (step) {
      e.preventDefault();
      turn(...step);
    }
  });
  return {
    setTexture(rgba) {
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, W, H, 0, gl.RGBA, gl.UNSIGNED_BYTE, rgba);
      draw();
    },
    mark(d) {
      marked = d;
      drawOverlay();
    },
    /** Turns the globe so longitude `lon` (degrees) faces the viewer: q_z = cos(lon + yaw). */
    face(lon) {
      yaw = (-lon * Math.PI) / 180;
      draw();
    },
    resize(px) {
      canvas.width = canvas.height = overlay.width = overlay.height = px;
      draw();
    },
    /** The direction under a point (CSS pixels from the canvas's corner), or null off the globe. */
    directionAt(x, y, cssSize) {
      const qx = ((2 * x) / cssSize - 1) / 0.8;
      const qy = (1 - (2 * y) / cssSize) / 0.8;
      const r2 = qx * qx + qy * qy;
      if (r2 > 1) return null;
      const q = [qx, qy, Math.sqrt(1 - r2)];
      const R = rotation();
      // p = R^T q (R is orthogonal); d = (p_z, p_x, p_y).
      const p = [0, 1, 2].map((c) => R[3 * c] * q[0] + R[3 * c + 1] * q[1] + R[3 * c + 2] * q[2]);
      return [p[2], p[0], p[1]];
    },
  };
}
