// Talking to the service: JSON requests, problem+json errors as readable messages.

/** Shows a status line in the header (errors in red). */
export function say(text, isError = false) {
  const m = document.getElementById('message');
  m.textContent = text;
  m.className = isError ? 'error' : '';
}

/** A failed request, with the problem's detail and field errors. */
export class ApiError extends Error {
  constructor(status, problem) {
    const fields = (problem.errors || []).map((e) => `${e.path}: ${e.message}`).join('; ');
    super(fields || problem.detail || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

/** Fetches JSON; throws ApiError on a non-2xx answer. */
export async function api(path, options = {}) {
  const init = { ...options, headers: { ...(options.headers || {}) } };
  if (options.json !== undefined) {
    init.method = init.method || 'POST';
    init.body = JSON.stringify(options.json);
    init.headers['content-type'] = 'application/json';
  }
  const r = await fetch(path, init);
  const text = await r.text();
  let body = {};
  try { body = text ? JSON.parse(text) : {}; } catch { body = { detail: text }; }
  if (!r.ok) throw new ApiError(r.status, body);
  return body;
}

/** The routes the server offers (from its OpenAPI document), so the dashboard
 *  never calls one it lacks. */
let spec = null;
export async function hasRoute(path) {
  if (!spec) spec = await api('/openapi.json');
  return Object.prototype.hasOwnProperty.call(spec.paths || {}, path);
}

/** Escapes text for HTML. */
export function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
}
