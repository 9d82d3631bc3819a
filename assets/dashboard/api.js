// Talking to the service: JSON requests, problem+json errors as readable
// messages, and the optional bearer token (sent on every request when set).

/** Shows a status line in the header (errors in red). */
export function say(text, isError = false) {
  const m = document.getElementById("message");
  m.textContent = text;
  m.className = isError ? "error" : "";
}

/** Escapes text for HTML. */
export function esc(s) {
  return String(s).replace(
    /[&<>"']/g,
    (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c],
  );
}

const TOKEN_KEY = "musclefeas.token";

/** The stored bearer token, or '' (anonymous). */
export const token = () => localStorage.getItem(TOKEN_KEY) || "";

/** Stores (or with '' forgets) the bearer token. */
export function setToken(t) {
  if (t) localStorage.setItem(TOKEN_KEY, t);
  else localStorage.removeItem(TOKEN_KEY);
}

/** A failed request, with the problem's detail and field errors. */
export class ApiError extends Error {
  constructor(status, problem) {
    const fields = (problem.errors || []).map((e) => `${e.path}: ${e.message}`).join("; ");
    super(fields || problem.detail || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

/** Shows why the server refused us and asks for a token (401), or says the
 *  token may not do this (403). */
function authProblem(status, problem) {
  const box = document.getElementById("auth-prompt");
  if (!box) return;
  box.hidden = false;
  box.textContent =
    status === 401
      ? `Token needed${token() ? " (the stored one was refused)" : ""}: ${problem.detail || "unauthorized"}. Enter a token in the field above.`
      : `This token may not do that: ${problem.detail || "forbidden"}.`;
  if (status === 401) document.getElementById("token")?.focus();
}

/** fetch() with the bearer token when one is set; 401/403 raise the prompt. A
 *  GET refused for the request rate (429) is retried after its Retry-After
 *  (at most 10 s, three times). */
export async function authFetch(path, init = {}) {
  const headers = { ...(init.headers || {}) };
  const t = token();
  if (t) headers.authorization = `Bearer ${t}`;
  let r = await fetch(path, { ...init, headers });
  for (let k = 0; k < 3 && r.status === 429 && (init.method || "GET") === "GET"; k++) {
    const wait = Math.min(10, Math.max(1, +r.headers.get("retry-after") || 1));
    await new Promise((ok) => setTimeout(ok, wait * 1000));
    r = await fetch(path, { ...init, headers });
  }
  if (r.status === 401 || r.status === 403) {
    const body = await r
      .clone()
      .json()
      .catch(() => ({}));
    authProblem(r.status, body);
  }
  return r;
}

/** Fetches JSON; throws ApiError on a non-2xx answer. */
export async function api(path, options = {}) {
  const init = { ...options, headers: { ...(options.headers || {}) } };
  if (options.json !== undefined) {
    init.method = init.method || "POST";
    init.body = JSON.stringify(options.json);
    init.headers["content-type"] = "application/json";
    delete init.json;
  }
  const r = await authFetch(path, init);
  const text = await r.text();
  let body = {};
  try {
    body = text ? JSON.parse(text) : {};
  } catch {
    body = { detail: text };
  }
  if (!r.ok) throw new ApiError(r.status, body);
  return body;
}

/** A blob: URL of a server resource (figures), fetched with the token: an
 *  <img src> cannot send the Authorization header. */
export async function blobUrl(path) {
  const r = await authFetch(path);
  if (!r.ok) {
    const body = await r.json().catch(() => ({}));
    throw new ApiError(r.status, body);
  }
  return URL.createObjectURL(await r.blob());
}

/** Shows a server figure in `img` (through a blob: URL); resolves when drawn. */
export async function showFigure(img, path) {
  const url = await blobUrl(path);
  await new Promise((ok, fail) => {
    img.onload = ok;
    img.onerror = () => fail(new Error(`figure ${path} did not decode`));
    img.src = url;
  });
}

/** A link that downloads `path` with the token (figures, CSV, JSON). */
export function downloadLink(text, path, filename) {
  const a = document.createElement("a");
  a.textContent = text;
  a.href = "#";
  a.className = "download";
  // The server path, readable for what the link exports.
  a.dataset.path = path;
  a.onclick = async (ev) => {
    ev.preventDefault();
    try {
      const url = await blobUrl(path);
      const tmp = document.createElement("a");
      tmp.href = url;
      tmp.download = filename;
      tmp.click();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    } catch (e) {
      say(`${filename}: ${e.message}`, true);
    }
  };
  return a;
}

/** The routes the server offers (from its OpenAPI document), so the dashboard
 *  never calls one it lacks. */
let spec = null;
export async function hasRoute(path) {
  if (!spec) spec = await api("/openapi.json");
  return Object.prototype.hasOwnProperty.call(spec.paths || {}, path);
}
