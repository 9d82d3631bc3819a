// Colour scales and axis ticks shared by every map, bar and plot: viridis for
// magnitudes, a blue-white-red diverging scale for differences, ticks at round
// numbers, and a text colour readable on any fill.

const VIRIDIS = [
  [68, 1, 84],
  [72, 40, 120],
  [62, 73, 137],
  [49, 104, 142],
  [38, 130, 142],
  [31, 158, 137],
  [53, 183, 121],
  [110, 206, 88],
  [253, 231, 37],
];
const RDBU = [
  [33, 102, 172],
  [103, 169, 207],
  [209, 229, 240],
  [247, 247, 247],
  [253, 219, 199],
  [239, 138, 98],
  [178, 24, 43],
];
export const MISSING = [187, 187, 187];

/** Piecewise-linear interpolation of a colour table at t in [0, 1]. */
function lerp(table, t) {
  const x = Math.min(1, Math.max(0, t)) * (table.length - 1);
  const i = Math.min(table.length - 2, Math.floor(x));
  const f = x - i;
  return table[i].map((a, k) => Math.round(a + (table[i + 1][k] - a) * f));
}

/** Viridis at t in [0, 1]; non-finite values are grey. */
export function viridis(t) {
  return Number.isFinite(t) ? lerp(VIRIDIS, t) : MISSING;
}

/** A colour scale over [lo, hi]: `colour(v)` is RGB, `kind` names the table. */
export function scale(lo, hi, kind = "viridis") {
  const span = hi - lo || 1;
  const table = kind === "diverging" ? RDBU : VIRIDIS;
  return {
    lo,
    hi,
    kind,
    colour: (v) => (v == null || !Number.isFinite(v) ? MISSING : lerp(table, (v - lo) / span)),
  };
}

/** A scale from 0 to the largest finite value (1 when there is none). */
export function magnitudeScale(...series) {
  let hi = 0;
  for (const s of series) for (const v of s) if (Number.isFinite(v) && v > hi) hi = v;
  return scale(0, hi || 1);
}

/** A diverging scale symmetric about 0 covering every finite |value| of every series. */
export function differenceScale(...series) {
  let m = 0;
  for (const s of series) for (const v of s) if (Number.isFinite(v)) m = Math.max(m, Math.abs(v));
  return scale(-(m || 1), m || 1, "diverging");
}

/** A diverging scale centred on 1 for ratios: [1 - m, 1 + m] with m the largest
 *  finite |r - 1|, so 1 (no change) is the neutral middle colour. */
export function ratioScale(...series) {
  let m = 0;
  for (const s of series)
    for (const v of s) if (Number.isFinite(v)) m = Math.max(m, Math.abs(v - 1));
  return scale(1 - (m || 1), 1 + (m || 1), "diverging");
}

/** About `n` ticks in [lo, hi] at 1, 2 or 5 times a power of ten. */
export function ticks(lo, hi, n = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= raw * 0.999);
  const out = [];
  for (let k = Math.ceil(lo / step - 1e-9); k * step <= hi + 1e-9 * step; k++)
    out.push(+(k * step).toPrecision(12));
  return out;
}

/** A tick label: as few digits as the tick spacing needs. */
export function tickLabel(v, ts) {
  const step = ts.length > 1 ? Math.abs(ts[1] - ts[0]) : Math.abs(v) || 1;
  const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return v.toFixed(Math.min(6, digits));
}

/** A value to the resolution of its colour scale: decimals = ceil(-log10(span / 1000)),
 *  so solver noise (2e-10 on an activation scale of span 1) prints as 0.000. */
export function valueText(v, unitLabel, sc) {
  if (v == null || !Number.isFinite(v)) return "no value";
  const span = sc ? Math.abs(sc.hi - sc.lo) : Math.abs(v);
  const decimals = span > 0 ? Math.min(6, Math.max(0, Math.ceil(-Math.log10(span / 1000)))) : 3;
  const text = v.toFixed(decimals);
  // No "-0.000": a value that rounds to zero is printed as zero.
  return `${Number(text) === 0 ? (0).toFixed(decimals) : text} ${unitLabel}`.trim();
}

/** WCAG relative luminance of an sRGB colour. */
function luminance([r, g, b]) {
  const c = (x) => {
    const s = x / 255;
    return s <= 0.03928 ? s / 12.92 : ((s + 0.055) / 1.055) ** 2.4;
  };
  return 0.2126 * c(r) + 0.7152 * c(g) + 0.0722 * c(b);
}

/** Black or white, whichever contrasts more with `rgb` (WCAG contrast ratio). */
export function textOn(rgb) {
  const l = luminance(rgb);
  return (l + 0.05) / 0.05 > 1.05 / (l + 0.05) ? "#000" : "#fff";
}

/** CSS colour of an RGB triple. */
export const css = (c) => `rgb(${c[0]},${c[1]},${c[2]})`;
