// The job kinds as the server describes them (GET /v1/kinds, and the request
// schemas of /openapi.json): which kinds it runs and the defaults of their
// fields, so the forms offer exactly those with the server's own defaults.

import { api } from "./api.js";

let kinds = [];
let schemas = {};

/** Loads the kinds and their request schemas (again after a new token). */
export async function loadKinds() {
  const [list, spec] = await Promise.all([api("/v1/kinds"), api("/openapi.json")]);
  kinds = list.kinds;
  schemas = (spec.components && spec.components.schemas) || {};
}

/** The names of the kinds the server runs, in its order (empty until loaded). */
export const kindNames = () => kinds.map((k) => k.name);

/** The table formats (`?format=`) the server serves for results of `kind`, e.g.
 *  ["csv", "npy", "npz"]; none for a kind without a table form. */
export const tableForms = (kind) => (kinds.find((k) => k.name === kind) || {}).tables || [];

/** A schema with references and nullable wrappers (`oneOf` [T, null]) resolved. */
function resolve(s) {
  while (s && s.$ref) s = schemas[s.$ref.split("/").pop()];
  if (s && s.oneOf) {
    const others = s.oneOf.filter((o) => o.type !== "null");
    if (others.length === 1) return resolve(others[0]);
  }
  return s;
}

/** The server's default of the request field at JSON path `path` (e.g.
 *  `/monte_carlo/iterations`) of `kind`; '' when it has none (a blank field
 *  is left out of the request, so the server's default applies). */
export function defaultOf(kind, path) {
  const k = kinds.find((x) => x.name === kind);
  if (!k) return "";
  const keys = path.split("/").filter(Boolean);
  const top = k.defaults[keys[0]];
  if (keys.length === 1 && top !== undefined && top !== null)
    return Array.isArray(top) ? top.join(",") : top;
  let s = resolve(k.request);
  for (const key of keys) s = resolve(s && s.properties ? s.properties[key] : undefined);
  return s && s.default !== undefined && s.default !== null ? s.default : "";
}
