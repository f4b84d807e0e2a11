// The session link: creates or joins a session, streams its state over the websocket, sends commands,
// and reconnects by itself. After a server restart the old session is gone (sessions live in memory),
// so the link starts a new one on the same scenario and seed and tells the page.
//
// Events (EventTarget): 'state' (detail = snapshot), 'status' (detail = {connected, text}),
// 'session' (detail = {id, scenario, seed, renewed}), 'reply' (detail = ws ack/error message).

import { ApiError, get, post, request } from './api.js';

const TOKENS = 'dp.tokens';

function loadTokens() {
  try { return JSON.parse(localStorage.getItem(TOKENS) || '{}'); } catch { return {}; }
}

function saveToken(id, token) {
  const all = loadTokens();
  all[id] = token;
  const keys = Object.keys(all);
  for (const k of keys.slice(0, Math.max(0, keys.length - 20))) delete all[k];   // keep it small
  try { localStorage.setItem(TOKENS, JSON.stringify(all)); } catch { /* private mode */ }
}

export class SessionLink extends EventTarget {
  constructor({ rate = 20 } = {}) {
    super();
    this.rate = rate;
    this.id = null;
    this.token = null;
    this.scenario = null;
    this.seed = 1;
    this.extra = null;          // more of the session's creation body (e.g. {twin}), kept for a restart
    this.state = null;
    this.connected = false;
    this.ws = null;
    this.lastMessage = 0;
    this.retry = 0;
    this._timer = null;
    this._closing = false;
    this._watchdog = setInterval(() => this._checkAlive(), 1000);
  }

  get canControl() {
    return !!this.token;
  }

  // Start a new session on `scenario` (seed) and connect to it; `extra` adds to the body (e.g. {twin}).
  async start(scenario, seed = 1, extra = null) {
    const r = await post('/api/sessions', { scenario, seed, ...(extra || {}) });
    this.extra = extra;
    this._adopt(r.id, r.control_token, scenario, seed, false);
    this._connect();
    return r.id;
  }

  // Join an existing session; control is possible only when this browser created it or was given its
  // token (?token=, the instructor's trainee link). watch: join read-only even so (the instructor's view).
  async join(id, { watch = false } = {}) {
    const info = await get(`/api/sessions/${encodeURIComponent(id)}`);
    this.extra = info.twin ? { twin: info.twin } : null;
    this.watchOnly = watch;
    this._adopt(id, watch ? null : (loadTokens()[id] || null), info.scenario, info.seed ?? 1, false);
    this._connect();
    return info;
  }

  _adopt(id, token, scenario, seed, renewed) {
    this.id = id;
    this.token = token;
    this.scenario = scenario;
    this.seed = seed;
    if (token) saveToken(id, token);
    this.dispatchEvent(new CustomEvent('session', { detail: { id, scenario, seed, renewed } }));
  }

  _status(connected, text) {
    const changed = connected !== this.connected || text !== this._statusText;
    this.connected = connected;
    this._statusText = text;
    if (changed) this.dispatchEvent(new CustomEvent('status', { detail: { connected, text } }));
  }

  _connect() {
    this._closeSocket();
    if (!this.id) return;
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const q = new URLSearchParams({ rate: String(this.rate) });
    if (this.token) q.set('token', this.token);
    let ws;
    try {
      ws = new WebSocket(`${proto}//${location.host}/ws/sessions/${encodeURIComponent(this.id)}?${q}`);
    } catch {
      this._scheduleReconnect();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.lastMessage = performance.now();
    };
    ws.onmessage = (ev) => {
      this.lastMessage = performance.now();
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      if (msg.type === 'state') {
        this.retry = 0;
        this.state = msg;
        if (!this.connected) this._status(true, 'connected');
        this.dispatchEvent(new CustomEvent('state', { detail: msg }));
      } else {
        this.dispatchEvent(new CustomEvent('reply', { detail: msg }));
      }
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this._status(false, 'disconnected: reconnecting');
      this._scheduleReconnect();
    };
    ws.onerror = () => { /* onclose follows */ };
  }

  _closeSocket() {
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = null;
      try { ws.close(); } catch { /* already closed */ }
    }
  }

  // A network drop may not close the socket: no state for 3 s counts as lost.
  _checkAlive() {
    if (this.ws && this.connected && performance.now() - this.lastMessage > 3000) {
      this._closeSocket();
      this._status(false, 'disconnected: no data');
      this._scheduleReconnect();
    }
  }

  _scheduleReconnect() {
    if (this._timer) return;
    const delay = Math.min(2000, 250 * 2 ** this.retry);
    this.retry = Math.min(this.retry + 1, 4);
    this._timer = setTimeout(() => {
      this._timer = null;
      this._reconnect().catch(() => this._scheduleReconnect());
    }, delay);
  }

  async _reconnect() {
    await get('/api/health', { timeout: 1500 });
    try {
      await get(`/api/sessions/${encodeURIComponent(this.id)}`, { timeout: 2000 });
    } catch (e) {
      if (!(e instanceof ApiError) || e.status !== 404) throw e;
      // The server restarted and forgot the session: start a fresh one on the same scenario.
      const r = await post('/api/sessions', { scenario: this.scenario, seed: this.seed, ...(this.extra || {}) });
      this._adopt(r.id, r.control_token, this.scenario, this.seed, true);
    }
    this._connect();
  }

  // REST command: resolves with the server's result, rejects with ApiError(detail) when refused.
  async command(type, body = {}) {
    if (!this.id) throw new ApiError(0, 'no session');
    const r = await request('POST', `/api/sessions/${encodeURIComponent(this.id)}/commands/${type}`, body, { token: this.token });
    return r && typeof r === 'object' && 'result' in r ? r.result : r;
  }

  // Fire-and-forget over the websocket (joystick), falling back to REST while the socket is down.
  send(type, body = {}) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) {
      this.ws.send(JSON.stringify({ type, ...body }));
      return true;
    }
    this.command(type, body).catch(() => {});
    return false;
  }

  close() {
    this._closing = true;
    clearInterval(this._watchdog);
    clearTimeout(this._timer);
    this._closeSocket();
  }
}

// The page's session from the URL: ?scenario=NAME[&seed=N] starts one at once (and the URL is rewritten
// to ?session=ID so a reload joins instead of starting another); ?session=ID joins (&token=T: with that
// control token, kept in this browser and taken out of the address bar; &watch=1: read-only).
export async function sessionFromUrl(link) {
  const q = new URLSearchParams(location.search);
  const scenario = q.get('scenario');
  const session = q.get('session');
  const token = q.get('token');
  if (session && token) {
    saveToken(session, token);
    q.delete('token');
    history.replaceState(null, '', `${location.pathname}?${q}`);
  }
  if (scenario) {
    const seed = Number.parseInt(q.get('seed') || '1', 10);
    await link.start(scenario, Number.isFinite(seed) ? seed : 1);
    return true;
  }
  if (session) {
    await link.join(session, { watch: q.get('watch') === '1' });
    return true;
  }
  return false;
}

// Keep ?session=ID in the address bar (other params such as view3d kept).
export function rememberSession(id) {
  const q = new URLSearchParams(location.search);
  q.delete('scenario');
  q.delete('seed');
  q.delete('token');
  q.set('session', id);
  history.replaceState(null, '', `${location.pathname}?${q}`);
}
