// Vectormaps on screen: nearest-direction rasters (each computed direction is
// drawn as the cell of sphere points closest to it, the same rule as the
// server's figures), viridis colours, a Mollweide / equirectangular 2-D map, a
// colour bar, and a WebGL globe that rotates by dragging.

const VIRIDIS = [[68, 1, 84], [72, 40, 120], [62, 73, 137], [49, 104, 142], [38, 130, 142], [31, 158, 137], [53, 183, 121], [110, 206, 88], [253, 231, 37]];
const MISSING = [187, 187, 187];

/** Viridis at t in [0, 1]; non-finite values are grey. */
export function viridis(t) {
  if (!Number.isFinite(t)) return MISSING;
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const f = x - i;
  return VIRIDIS[i].map((a, k) => Math.round(a + (VIRIDIS[i + 1][k] - a) * f));
}

/** Equirectangular raster size: 1 degree cells. */
export const W = 360;
export const H = 180;

const unit = (lat, lon) => [Math.cos(lat) * Math.cos(lon), Math.cos(lat) * Math.sin(lon), Math.sin(lat)];

/** For every 1-degree cell, the index of the nearest direction (a uniform 3-D
 *  grid over the cube keeps each query near O(1)). */
export function nearestRaster(dirs) {
  const g = Math.max(1, Math.min(64, Math.ceil(Math.sqrt(dirs.length))));
  const cellOf = (x) => Math.min(g - 1, Math.max(0, Math.floor(((x + 1) / 2) * g)));
  const cells = Array.from({ length: g * g * g }, () => []);
  dirs.forEach((d, i) => { if (d.every(Number.isFinite)) cells[(cellOf(d[0]) * g + cellOf(d[1])) * g + cellOf(d[2])].push(i); });
  const out = new Int32Array(W * H).fill(-1);
  const size = 2 / g;
  for (let r = 0; r < H; r++) {
    for (let c = 0; c < W; c++) {
      const p = unit((90 - (r + 0.5)) * Math.PI / 180, (-180 + (c + 0.5)) * Math.PI / 180);
      const ci = p.map(cellOf);
      let best = Infinity; let bi = -1;
      for (let ring = 0; ring <= g; ring++) {
        if (bi >= 0 && (Math.max(0, ring - 1) * size) ** 2 > best) break;
        for (let i = Math.max(0, ci[0] - ring); i <= Math.min(g - 1, ci[0] + ring); i++) {
          for (let j = Math.max(0, ci[1] - ring); j <= Math.min(g - 1, ci[1] + ring); j++) {
            for (let k = Math.max(0, ci[2] - ring); k <= Math.min(g - 1, ci[2] + ring); k++) {
              if (Math.max(Math.abs(i - ci[0]), Math.abs(j - ci[1]), Math.abs(k - ci[2])) !== ring) continue;
              for (const idx of cells[(i * g + j) * g + k]) {
                const d = dirs[idx];
                const d2 = (d[0] - p[0]) ** 2 + (d[1] - p[1]) ** 2 + (d[2] - p[2]) ** 2;
                if (d2 < best) { best = d2; bi = idx; }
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

/** RGBA texture (W x H) of `values` through the raster, scaled to [lo, hi]. */
export function colourRaster(raster, values, lo, hi) {
  const px = new Uint8Array(W * H * 4);
  const span = hi - lo || 1;
  for (let i = 0; i < W * H; i++) {
    const v = raster[i] >= 0 ? values[raster[i]] : NaN;
    const c = viridis(v == null ? NaN : (v - lo) / span);
    px.set([c[0], c[1], c[2], 255], i * 4);
  }
  return px;
}

/** Map coordinates (u, v in [-1, 1]) to latitude and longitude in degrees, or null. */
export function inverse(projection, u, v) {
  if (projection === 'equirectangular') return [v * 90, u * 180];
  const t = Math.asin(v);
  const lon = Math.PI * u / Math.cos(t);
  if (Math.abs(lon) > Math.PI) return null;
  return [Math.asin((2 * t + Math.sin(2 * t)) / Math.PI) * 180 / Math.PI, lon * 180 / Math.PI];
}

/** Latitude and longitude (degrees) to map coordinates (u, v in [-1, 1]); for
 *  Mollweide theta solves 2 theta + sin 2 theta = pi sin(lat) (Newton). */
export function forward(projection, lat, lon) {
  if (projection === 'equirectangular') return [lon / 180, lat / 90];
  const phi = lat * Math.PI / 180;
  let t = phi;
  for (let k = 0; k < 30 && Math.abs(Math.abs(phi) - Math.PI / 2) > 1e-9; k++) {
    const f = 2 * t + Math.sin(2 * t) - Math.PI * Math.sin(phi);
    t -= f / (2 + 2 * Math.cos(2 * t) || 1e-12);
  }
  if (Math.abs(Math.abs(phi) - Math.PI / 2) <= 1e-9) t = phi;
  return [(lon / 180) * Math.cos(t), Math.sin(t)];
}

/** The unit direction under a point of a drawn map (canvas pixels), or null off the map. */
export function directionAt(projection, canvas, x, y) {
  const ll = inverse(projection, (x / canvas.width) * 2 - 1, 1 - (y / canvas.height) * 2);
  return ll && unit(ll[0] * Math.PI / 180, ll[1] * Math.PI / 180);
}

/** Latitude and longitude (degrees) of a direction (z up, longitude from +x towards +y). */
export function latLon(d) {
  const r = Math.hypot(d[0], d[1], d[2]) || 1;
  return [Math.asin(Math.max(-1, Math.min(1, d[2] / r))) * 180 / Math.PI, Math.atan2(d[1], d[0]) * 180 / Math.PI];
}

/** Marks a direction on a drawn map with a ring. */
export function markMap(canvas, projection, d) {
  const [lat, lon] = latLon(d);
  const [u, v] = forward(projection, lat, lon);
  const x = ((u + 1) / 2) * canvas.width; const y = ((1 - v) / 2) * canvas.height;
  const ctx = canvas.getContext('2d');
  ctx.lineWidth = 2;
  for (const [colour, r] of [['#000', 7], ['#fff', 5]]) {
    ctx.strokeStyle = colour;
    ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.stroke();
  }
}

/** Draws a coloured raster as a 2:1 map on a 2-D canvas. */
export function drawMap(canvas, rgba, projection) {
  const ctx = canvas.getContext('2d');
  const { width: w, height: h } = canvas;
  const img = ctx.createImageData(w, h);
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const ll = inverse(projection, ((x + 0.5) / w) * 2 - 1, 1 - ((y + 0.5) / h) * 2);
      const o = (y * w + x) * 4;
      if (!ll) { img.data.set([255, 255, 255, 255], o); continue; }
      const r = Math.min(H - 1, Math.floor(90 - ll[0]));
      const c = Math.min(W - 1, Math.floor(ll[1] + 180));
      img.data.set(rgba.subarray((r * W + c) * 4, (r * W + c) * 4 + 4), o);
    }
  }
  ctx.putImageData(img, 0, 0);
  ctx.fillStyle = '#fff';
  ctx.font = `${Math.max(9, h / 16)}px sans-serif`;
  ctx.textAlign = 'center';
  for (const [label, u] of [['+x', 0], ['+y', 0.5], ['−y', -0.5]]) ctx.fillText(label, w * (u + 1) / 2, h / 2 + 4);
}

/** A vertical colour bar with ticks and a unit label. */
export function drawBar(canvas, lo, hi, label) {
  const ctx = canvas.getContext('2d');
  const { width: w, height: h } = canvas;
  ctx.clearRect(0, 0, w, h);
  const top = 10; const bh = h - 20; const bw = 16;
  for (let y = 0; y < bh; y++) {
    const c = viridis(1 - y / bh);
    ctx.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
    ctx.fillRect(4, top + y, bw, 1);
  }
  ctx.strokeStyle = '#444';
  ctx.strokeRect(4, top, bw, bh);
  ctx.fillStyle = '#222';
  ctx.font = '11px sans-serif';
  ctx.textAlign = 'left';
  for (let k = 0; k <= 4; k++) {
    const v = lo + ((hi - lo) * k) / 4;
    ctx.fillText(Math.abs(hi - lo) >= 10 ? v.toFixed(0) : v.toFixed(2), bw + 8, top + bh - (bh * k) / 4 + 4);
  }
  ctx.save();
  ctx.translate(w - 6, top + bh / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.textAlign = 'center';
  ctx.fillText(label, 0, 0);
  ctx.restore();
}

const VS = `attribute vec3 p; attribute vec2 uv; uniform mat3 R; varying vec2 t; varying float shade;
void main() { vec3 q = R * vec3(p.y, p.z, p.x); t = uv; shade = 0.55 + 0.45 * max(q.z, 0.0);
  gl_Position = vec4(q.x * 0.95, q.y * 0.95, -q.z * 0.5, 1.0); }`;
const FS = `precision mediump float; uniform sampler2D tex; varying vec2 t; varying float shade;
void main() { gl_FragColor = vec4(texture2D(tex, t).rgb * shade, 1.0); }`;

/** A WebGL globe on `canvas`; `setTexture(rgba)` recolours it. Returns null
 *  (and says so in the canvas's place) when the browser has no WebGL. */
export function makeGlobe(canvas) {
  const gl = canvas.getContext('webgl', { preserveDrawingBuffer: true, antialias: true });
  if (!gl) {
    const note = document.createElement('p');
    note.textContent = 'This browser has no WebGL: the globe is not shown (the 2-D map is).';
    canvas.replaceWith(note);
    return null;
  }
  const sh = (type, src) => { const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); return s; };
  const prog = gl.createProgram();
  gl.attachShader(prog, sh(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  gl.useProgram(prog);
  // A latitude-longitude mesh: 2-degree quads, texture coordinates = the raster's.
  const pos = []; const uv = []; const idx = [];
  const NLAT = 90; const NLON = 180;
  for (let i = 0; i <= NLAT; i++) {
    for (let j = 0; j <= NLON; j++) {
      const lat = Math.PI / 2 - (i / NLAT) * Math.PI; const lon = -Math.PI + (j / NLON) * 2 * Math.PI;
      pos.push(...unit(lat, lon)); uv.push(j / NLON, i / NLAT);
    }
  }
  for (let i = 0; i < NLAT; i++) for (let j = 0; j < NLON; j++) {
    const a = i * (NLON + 1) + j; const b = a + NLON + 1;
    idx.push(a, b, a + 1, a + 1, b, b + 1);
  }
  const buffer = (data, name, size) => {
    gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(data), gl.STATIC_DRAW);
    const loc = gl.getAttribLocation(prog, name);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
  };
  buffer(pos, 'p', 3); buffer(uv, 'uv', 2);
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, gl.createBuffer());
  gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint16Array(idx), gl.STATIC_DRAW);
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, tex);
  for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.NEAREST], [gl.TEXTURE_MAG_FILTER, gl.NEAREST], [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]]) gl.texParameteri(gl.TEXTURE_2D, k, v);
  gl.enable(gl.DEPTH_TEST);
  let yaw = 0.4; let pitch = 0.3;
  const draw = () => {
    const cy = Math.cos(yaw); const sy = Math.sin(yaw); const cp = Math.cos(pitch); const sp = Math.sin(pitch);
    // Column-major: rotate about screen-up by yaw, then about screen-right by pitch.
    const R = [cy, sp * sy, -cp * sy, 0, cp, sp, sy, -sp * cy, cp * cy];
    gl.uniformMatrix3fv(gl.getUniformLocation(prog, 'R'), false, new Float32Array(R));
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.drawElements(gl.TRIANGLES, idx.length, gl.UNSIGNED_SHORT, 0);
  };
  let drag = null;
  canvas.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointerup', () => { drag = null; });
  canvas.addEventListener('pointermove', (e) => {
    if (!drag) return;
    yaw += (e.clientX - drag[0]) * 0.01;
    pitch = Math.max(-1.5, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw();
  });
  return {
    setTexture(rgba) {
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, W, H, 0, gl.RGBA, gl.UNSIGNED_BYTE, rgba);
      draw();
    },
  };
}
