// REST helpers for the Server API (docs/architecture.md). Every call has a timeout, so a dead
// server never leaves a promise hanging, and errors carry the server's `detail` text.

export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;   // HTTP status, 0 when the server could not be reached
    this.detail = detail;
  }
}

function detailText(body, status) {
  // FastAPI answers {"detail": "..."} or {"detail": [{loc, msg}, ...]} for request validation.
  const d = body && body.detail !== undefined ? body.detail : body;
  if (typeof d === 'string') return d;
  if (Array.isArray(d)) {
    return d.map((e) => (e && e.msg ? `${(e.loc || []).filter((x) => x !== 'body').join('.')}: ${e.msg}` : JSON.stringify(e))).join('; ');
  }
  if (d && typeof d === 'object') return d.message || JSON.stringify(d);
  return `HTTP ${status}`;
}

export async function request(method, path, body, { token, timeout = 4000 } = {}) {
  const ctl = new AbortController();
  const timer = setTimeout(() => ctl.abort(), timeout);
  const headers = {};
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  if (token) headers['X-Control-Token'] = token;
  let res;
  try {
    res = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body), signal: ctl.signal, cache: 'no-store' });
  } catch (e) {
    throw new ApiError(0, e.name === 'AbortError' ? 'server did not answer in time' : 'server unreachable');
  } finally {
    clearTimeout(timer);
  }
  let data = null;
  const text = await res.text();
  if (text) {
    try { data = JSON.parse(text); } catch { data = text; }
  }
  if (!res.ok) throw new ApiError(res.status, detailText(data, res.status));
  return data;
}

export const get = (path, opts) => request('GET', path, undefined, opts);
export const post = (path, body, opts) => request('POST', path, body ?? {}, opts);
