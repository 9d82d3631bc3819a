// Job-form building blocks: labelled fields that carry the request path
// their errors come back under, and readers that turn fields into request
// members (blank: left out, so the server's default applies).

import { esc } from "./api.js";
import { inputs } from "./inputs.js";
import { defaultOf } from "./kinds.js";

export const opts = (items) =>
  items
    .map(
      (m) =>
        `<option value="${esc(m.id)}"${Object.values(inputs.selected).includes(m.id) ? " selected" : ""}>${esc(m.name || m.id)} (${esc(m.id.slice(0, 10))})</option>`,
    )
    .join("");

// Field builders: each is a <label> carrying the request path its errors come back under.
export const field = (path, label, control, cls = "") =>
  `<label data-path="${path}" class="${cls}">${label} ${control}<span class="field-error"></span></label>`;
export const num = (name, path, label, value, step = "any") =>
  field(path, label, `<input name="${name}" type="number" step="${step}" value="${value}">`);
export const text = (name, path, label, value = "", size = 16, ph = "") =>
  field(
    path,
    label,
    `<input name="${name}" value="${esc(value)}" size="${size}" placeholder="${esc(ph)}">`,
  );
export const select = (name, path, label, choices, value) =>
  field(
    path,
    label,
    `<select name="${name}">${choices.map((c) => `<option${c === value ? " selected" : ""}>${c}</option>`).join("")}</select>`,
  );
export const model = () =>
  field("/model", "Model", `<select name="model">${opts(inputs.models)}</select>`);
export const limits = () =>
  text(
    "limits",
    "/activation_limits",
    "Activation limits (JSON, blank: none)",
    "",
    20,
    '{"sol": [0, 0.5]}',
  );
export const solver = (kind) =>
  select("solver", "/solver", "LP solver", ["fast", "reference"], defaultOf(kind, "/solver"));
/** A direction set: Fibonacci count, a great circle (count and normal) or listed points. */
export const directions = (n) => `<fieldset class="dirs"><legend>Directions</legend>
  ${select("dir_kind", "/directions", "Set", ["fibonacci", "circle", "points"], "fibonacci")}
  <span data-when="fibonacci circle">${num("dir_count", "/directions/fibonacci", "Count", n, 1)}</span>
  <span data-when="circle">${text("dir_normal", "/directions/circle/normal", "Plane normal x,y,z", "0,1,0", 10)}</span>
  <span data-when="points">${field("/directions/points", "Points (x,y,z per line)", '<textarea name="dir_points" rows="2" cols="18">-1,0,0</textarea>')}</span>
</fieldset>`;

// Reading values: blank fields are left out (the server's default applies);
// text that is not a number is sent as is, so the server's message names it.
export const raw = (f, name) => (f[name] ? f[name].value.trim() : "");
export const number = (s) => (s === "" ? undefined : Number.isFinite(Number(s)) ? Number(s) : s);
export const numberOf = (f, name) => number(raw(f, name));
export const list = (s) =>
  s
    .split(",")
    .map((t) => t.trim())
    .filter(Boolean);
export const vector = (s) => (s === "" ? undefined : list(s).map(number));
/** Client-side error (JSON the server never saw), shown like the server's. */
export class FormError extends Error {
  constructor(path, message) {
    super(message);
    this.path = path;
  }
}
export function json(f, name, path) {
  const s = raw(f, name);
  if (!s) return undefined;
  try {
    return JSON.parse(s);
  } catch (e) {
    throw new FormError(path, `not JSON: ${e.message}`);
  }
}
export function readDirections(f) {
  const kind = f.dir_kind.value;
  if (kind === "fibonacci") return { fibonacci: numberOf(f, "dir_count") };
  if (kind === "circle")
    return { circle: { count: numberOf(f, "dir_count"), normal: vector(raw(f, "dir_normal")) } };
  return {
    points: raw(f, "dir_points")
      .split("\n")
      .map((l) => l.trim())
      .filter(Boolean)
      .map(vector),
  };
}
/** Leaves out undefined members (JSON.stringify would too; this keeps bodies readable in tests). */
export const clean = (o) =>
  Object.fromEntries(Object.entries(o).filter(([, v]) => v !== undefined));
/** The stored motions and tasks as selects (motion kinds). */
export const motion = () =>
  field("/motion", "Motion", `<select name="motion">${opts(inputs.motions)}</select>`);
export const task = () =>
  field("/task", "Task (joint moments)", `<select name="task">${opts(inputs.tasks)}</select>`);
/** Which frames: a time range and every k-th (blank: all). */
export const frames = () => `<fieldset><legend>Frames (blank: every frame)</legend>
  ${num("frames_from", "/frames/from", "From (s)", "")}
  ${num("frames_to", "/frames/to", "To (s)", "")}
  ${num("frames_every", "/frames/every", "Every k-th", "", 1)}</fieldset>`;
export function readFrames(f) {
  const fr = clean({
    from: numberOf(f, "frames_from"),
    to: numberOf(f, "frames_to"),
    every: numberOf(f, "frames_every"),
  });
  return Object.keys(fr).length ? fr : undefined;
}
