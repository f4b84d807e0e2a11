// The instructor station: every session live in one grid (each watched over its own websocket at a low
// rate, with the instructor's token), and for the selected one: take or hand back control, environment
// ramps, the fault panel (from the server's catalogue, GET /api/faults), messages to the trainee, the
// timeline and the alarms with who acknowledged them. Exercises start from here too.

import { ApiError, get, post } from './api.js';
import { AlarmList } from './alarms.js';
import { initPalette, message } from './chrome.js';
import { DEG, el, fmt, fmtTime, isNum, parseNumber, setpoint, wrap360, wrapPi } from './util.js';

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = 'dp.instructor';
const RATE = 2;                         // Hz per watched session: enough for a grid
const LIMITS = { warn: 0.15, alarm: 0.3 };
const MODE_NAMES = {
  standby: 'Init', joystick: 'Joystick', joystick_heading: 'Joy + hdg', auto_heading: 'Auto hdg', auto_position: 'Auto pos',
};

let token = null;
try { token = sessionStorage.getItem(TOKEN_KEY); } catch { /* private mode */ }
const watches = new Map();              // session id -> Watch
let selected = null;
let catalogue = [];

// ------------------------------------------------------------------ one watched session
class Watch {
  constructor(summary) {
    this.id = summary.id;
    this.summary = summary;
    this.state = null;
    this.holder = summary.holder;       // who has control, by the stream or, until it catches up, by our command
    this.holderAt = -Infinity;          // simulation time of our last control command
    this.alarms = new AlarmList(el('div'));
    this.alarms.addEventListener('ack', (e) => command(this.id, 'ack', { key: e.detail.key, text: e.detail.text.slice(0, 300) }).catch(() => {}));
    this.closed = false;
    this.connect();
  }

  connect() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const q = new URLSearchParams({ rate: String(RATE), token });
    const ws = new WebSocket(`${proto}//${location.host}/ws/sessions/${encodeURIComponent(this.id)}?${q}`);
    this.ws = ws;
    ws.onmessage = (ev) => {
      let m;
      try { m = JSON.parse(ev.data); } catch { return; }
      if (m.type !== 'state') return;
      this.state = m;
      // A frame older than our own control command would show the old holder and flip the button back.
      if (!(m.t < this.holderAt)) this.holder = m.session?.holder;
      this.alarms.update(m, this.limits());
      render(this);
    };
    ws.onclose = () => {
      if (!this.closed) setTimeout(() => { if (!this.closed) this.connect(); }, 1000);
    };
  }

  limits() {
    const ex = this.state?.session?.exercise;
    const r = ex?.objectives?.find((o) => o.key === 'radius');
    return r ? { warn: r.limit / 2, alarm: r.limit } : LIMITS;
  }

  close() {
    this.closed = true;
    try { this.ws.close(); } catch { /* closed */ }
  }
}

// The whole reply ({result, step, t, mode}); command() when only the result matters.
async function commandReply(sid, type, body = {}) {
  return post(`/api/sessions/${encodeURIComponent(sid)}/commands/${type}`, body, { token });
}

async function command(sid, type, body = {}) {
  const r = await commandReply(sid, type, body);
  return r && r.result;
}

// ------------------------------------------------------------------ the grid
function deviations(s) {
  const p = s ? setpoint(s) : null;
  if (!p || !['auto_position', 'auto_heading', 'joystick_heading'].includes(s.mode)) return [NaN, NaN];
  const pos = s.mode === 'auto_position' ? Math.hypot(s.eta[0] - p[0], s.eta[1] - p[1]) : NaN;
  return [pos, Math.abs(wrapPi(s.eta[2] - p[2])) * DEG];
}

function rowOf(w) {
  let tr = document.querySelector(`#sessions tr[data-session="${w.id}"]`);
  if (!tr) {
    tr = el('tr', { 'data-session': w.id, onclick: () => select(w.id) },
      ...['trainee', 'what', 'mode', 'pos', 'hdg', 'alarms', 'last', 'holder'].map((c) => el('td', { class: c })),
      el('td', { class: 'open' }, el('a', { href: `./?session=${encodeURIComponent(w.id)}&watch=1`, target: '_blank', rel: 'noopener', text: 'watch ↗', onclick: (e) => e.stopPropagation() }),
        ' ', el('a', { href: `./?replay=${encodeURIComponent(w.id)}`, target: '_blank', rel: 'noopener', text: 'replay ↗', onclick: (e) => e.stopPropagation() }),
        ' ', el('a', { href: `debrief.html?id=${encodeURIComponent(w.id)}`, target: '_blank', rel: 'noopener', 'data-debrief': w.id, text: 'debrief ↗', onclick: (e) => e.stopPropagation() })));
    $('sessions').tBodies[0].append(tr);
  }
  return tr;
}

function render(w) {
  const s = w.state;
  const sum = w.summary;
  const tr = rowOf(w);
  const sess = s?.session || {};
  const [pos, hdg] = deviations(s);
  const c = w.alarms.counts();
  const last = sess.last_action;
  const cells = {
    trainee: sum.trainee || sess.trainee || '—',
    what: `${sum.exercise || sess.exercise?.name || sum.scenario} · ${w.id}`,
    mode: MODE_NAMES[s?.mode] || s?.mode || sum.mode || '—',
    pos: isNum(pos) ? fmt(pos, 2, 'm') : '—',
    hdg: isNum(hdg) ? fmt(hdg, 1, '°') : '—',
    alarms: c.active ? `${c.active} (${c.unacked} unack.)` : 'none',
    last: s && last ? `${fmt(s.t - last.t, 0, 's')} (${last.type})` : 'none yet',
    holder: w.holder === 'instructor' ? 'INSTRUCTOR' : 'trainee',
  };
  for (const [k, v] of Object.entries(cells)) {
    const td = tr.querySelector(`td.${k}`);
    if (td.textContent !== v) td.textContent = v;
  }
  tr.querySelector('td.alarms').dataset.sev = c.unacked ? c.worst : (c.active ? 'acked' : '');
  const lim = w.limits();
  tr.querySelector('td.pos').dataset.sev = pos > lim.alarm ? 'alarm' : pos > lim.warn ? 'warning' : '';
  tr.querySelector('td.holder').dataset.sev = w.holder === 'instructor' ? 'warning' : '';
  tr.setAttribute('aria-selected', String(w.id === selected));
  if (w.id === selected) renderSelected(w);
}

async function poll() {
  let list;
  try {
    list = await get('/api/sessions?limit=500');
    setConn(true);
  } catch {
    setConn(false);
    return;
  }
  const ids = new Set(list.map((s) => s.id));
  for (const [id, w] of watches) {
    if (!ids.has(id)) {
      w.close();
      watches.delete(id);
      document.querySelector(`#sessions tr[data-session="${id}"]`)?.remove();
      if (selected === id) select(null);
    }
  }
  for (const s of list) {
    const w = watches.get(s.id);
    if (w) w.summary = s;
    else if (token) watches.set(s.id, new Watch(s));
  }
  $('grid-count').textContent = `${list.length} running`;
  $('no-sessions').hidden = list.length > 0;
  // The header's link carries the session the console had open: select it first.
  const wanted = new URLSearchParams(location.search).get('session');
  if (!selected && list.length) select(ids.has(wanted) && watches.has(wanted) ? wanted : list[0].id);
}

function setConn(up) {
  const conn = $('conn');
  if (!conn) return;
  conn.dataset.state = up ? 'up' : 'down';
  conn.textContent = up ? 'CONNECTED' : 'DISCONNECTED';
  document.body.classList.toggle('stale', !up);
}

// ------------------------------------------------------------------ the selected session
function select(id) {
  selected = id;
  for (const tr of document.querySelectorAll('#sessions tr[data-session]')) tr.setAttribute('aria-selected', String(tr.dataset.session === id));
  const w = watches.get(id);
  for (const b of ['sel-control', 'env-apply', 'msg-send']) $(b).disabled = !w;
  for (const b of document.querySelectorAll('#faults button')) b.disabled = !w;
  loadFaults(w ? id : null).then(() => { if (w && selected === id) renderSelected(w); });
  $('sel-alarms').replaceChildren(w ? w.alarms.root : el('div', { class: 'empty', text: '—' }));
  if (w) w.alarms.render(true);
  envFilled = null;
  if (w) renderSelected(w);
  else {
    $('sel-name').textContent = '—';
    $('sel-name-2').textContent = '—';
    $('sel-info').textContent = 'Click a session in the grid.';
  }
}

let envFilled = null;
function renderSelected(w) {
  const s = w.state;
  const sess = s?.session || {};
  const name = w.summary.trainee || w.id;
  $('sel-name').textContent = `${name} · ${w.id}`;
  $('sel-name-2').textContent = name;
  $('session-label').textContent = `${name} · ${w.id}`;
  $('sel-watch').href = `./?session=${encodeURIComponent(w.id)}&watch=1`;
  const mine = w.holder === 'instructor';
  $('sel-control').textContent = mine ? 'Hand control back' : 'Take control';
  $('sel-control').setAttribute('aria-pressed', String(mine));
  if (!s) return;
  $('clock').textContent = `t ${fmtTime(s.t)}`;
  const ex = sess.exercise;
  const obj = ex ? ex.objectives.map((o) => `${o.ok === true ? '✓' : o.ok === false ? '✗' : '…'} ${o.text}${isNum(o.value) ? ` (${fmt(o.value, 2)})` : ''}`).join(' · ') : '';
  const env = s.environment || {};
  const ramps = env.ramps ? ` · ramping ${Object.keys(env.ramps).join(', ')} until t ${fmtTime(Math.max(...Object.values(env.ramps).map((r) => r.until_t)))}` : '';
  $('sel-info').textContent = `${w.summary.scenario}, seed ${w.summary.seed} · ${MODE_NAMES[s.mode] || s.mode} · N ${fmt(s.eta[0], 2)} E ${fmt(s.eta[1], 2)} m, ψ ${fmt(wrap360(s.eta[2] * DEG), 1)}°${ramps}${obj ? ` · ${obj}` : ''}`;
  // The environment fields show the session's present values until the instructor edits them.
  if (envFilled !== w.id) {
    envFilled = w.id;
    const c = env.current || {};
    const wi = env.wind || {};
    const wv = env.waves || {};
    const set = (id, v, d) => { $(id).value = isNum(v) ? Number(v).toFixed(d) : ''; };
    set('env-cur-speed', c.speed, 3);
    set('env-cur-dir', wrap360((c.direction ?? 0) * DEG), 0);
    set('env-wind-speed', wi.speed, 1);
    set('env-wind-dir', wrap360((wi.direction ?? 0) * DEG), 0);
    set('env-wind-gust', wi.gust_std, 1);
    set('env-hs', wv.hs, 3);
    set('env-tp', wv.tp, 2);
  }
  // Only the sensors this session's vessel has (a redundant one has up to three of a kind).
  const fitted = s.sensors?.faults;
  if (fitted) for (const tr of document.querySelectorAll('#faults tr[data-kind=sensor]')) tr.hidden = !(tr.dataset.target in fitted);
  const tl = s.timeline || [];
  $('timeline').replaceChildren(...(tl.length ? tl.map((i) => el('div', { text: `t ${fmtTime(i.at)} · ${describe(i)}` })) : [el('span', { class: 'muted', text: 'nothing scheduled' })]));
}

function describe(i) {
  if (i.kind === 'fault') return `fault ${i.target} ${i.mode}${i.magnitude ? ` ${i.magnitude}` : ''}`;
  if (i.kind === 'message') return `message “${i.text}”`;
  return `environment ${Object.keys(i.changes).join(', ')}${i.ramp_s ? ` over ${i.ramp_s} s` : ''}`;
}

$('sel-control').addEventListener('click', async () => {
  const w = watches.get(selected);
  if (!w) return;
  const holder = w.holder === 'instructor' ? 'trainee' : 'instructor';
  try {
    const r = await commandReply(w.id, 'control', { holder });
    w.holder = r?.result?.holder ?? holder;
    w.holderAt = r?.t ?? w.holderAt;
    render(w);
    message(holder === 'instructor' ? `You have control of ${w.summary.trainee || w.id}` : `Control handed back to ${w.summary.trainee || 'the trainee'}`, 'info');
  } catch (e) { message(`Control: ${e.detail || e}`, 'error'); }
});

function numberOf(id) {
  const v = parseNumber($(id).value);
  $(id).classList.toggle('invalid', $(id).value.trim() !== '' && !isNum(v));
  return $(id).value.trim() === '' ? null : v;
}

$('env-apply').addEventListener('click', async () => {
  const err = $('env-err');
  err.textContent = '';
  const ramp = numberOf('env-ramp');
  if (!isNum(ramp) || ramp < 1) {
    err.textContent = 'ramp: at least 1 s (the instructor station never steps the environment)';
    return;
  }
  const current = {};
  const wind = {};
  const waves = {};
  const put = (obj, key, id) => { const v = numberOf(id); if (isNum(v)) obj[key] = v; };
  put(current, 'speed', 'env-cur-speed');
  put(current, 'direction_deg', 'env-cur-dir');
  put(wind, 'speed', 'env-wind-speed');
  put(wind, 'direction_deg', 'env-wind-dir');
  put(wind, 'gust_std', 'env-wind-gust');
  put(waves, 'hs', 'env-hs');
  put(waves, 'tp', 'env-tp');
  const body = { ramp_s: ramp };
  const s = watches.get(selected)?.state;
  const env = s?.environment || {};
  // Only what differs from now is sent, so a sea state left alone does not block a current ramp.
  const differs = (a, b, tol) => !isNum(b) || Math.abs(a - b) > tol;
  const dirDiff = (a, b) => !isNum(b) || Math.abs(wrapPi((a - b) / DEG)) * DEG > 0.5;
  if ((isNum(current.speed) && differs(current.speed, env.current?.speed, 5e-4)) || (isNum(current.direction_deg) && dirDiff(current.direction_deg, (env.current?.direction ?? NaN) * DEG))) body.current = current;
  if ((isNum(wind.speed) && differs(wind.speed, env.wind?.speed, 0.05)) || (isNum(wind.direction_deg) && dirDiff(wind.direction_deg, (env.wind?.direction ?? NaN) * DEG)) || (isNum(wind.gust_std) && differs(wind.gust_std, env.wind?.gust_std, 0.05))) body.wind = wind;
  if ((isNum(waves.hs) && differs(waves.hs, env.waves?.hs, 5e-4)) || (isNum(waves.tp) && differs(waves.tp, env.waves?.tp, 5e-3))) body.waves = waves;
  if (!body.current && !body.wind && !body.waves) {
    err.textContent = 'nothing to change';
    return;
  }
  try {
    await command(selected, 'environment', body);
    message(`Environment ramping over ${ramp} s`, 'info');
  } catch (e) { err.textContent = e.detail || String(e); }
});

// ------------------------------------------------------------------ the fault panel (the server's catalogue)
// The thrusters and rudders are those of the selected session's vessel, by their layout names (?session=).
let faultsFor;
async function loadFaults(id) {
  if (faultsFor === id) return;
  faultsFor = id;
  let list;
  try {
    list = await get(`/api/faults${id ? `?session=${encodeURIComponent(id)}` : ''}`);
  } catch (e) {
    if (faultsFor === id) faultsFor = undefined;
    $('fault-err').textContent = `faults: ${e.detail || e}`;
    return;
  }
  if (faultsFor !== id) return;          // another session was selected meanwhile
  catalogue = list;
  const rows = catalogue.map((f) => {
    const mode = el('select', { 'aria-label': `${f.target} fault mode` }, ...f.modes.map((m) => el('option', { value: m, text: m })));
    if (f.modes.length > 1) mode.value = f.modes[1];
    const mag = el('input', { class: 'num', inputmode: 'decimal', value: '0', title: f.magnitude || 'not used', 'aria-label': `${f.target} magnitude`, disabled: !f.magnitude });
    const at = el('input', { class: 'num', inputmode: 'decimal', placeholder: 'now', 'aria-label': `${f.target} at`, style: 'width:4.2em' });
    const go = el('button', { 'data-target': f.target, text: 'Inject', disabled: !selected, onclick: () => inject(f.target, mode.value, mag, at) });
    return el('tr', { 'data-target': f.target, 'data-kind': f.kind }, el('td', { class: 'kind', text: f.kind }), el('td', { text: f.target.replace(/_/g, ' ') }), el('td', {}, mode), el('td', {}, mag), el('td', {}, at), el('td', {}, go));
  });
  $('faults').tBodies[0].replaceChildren(...rows);
  $('faults').dataset.session = id || '';
}

async function inject(target, mode, magEl, atEl) {
  const err = $('fault-err');
  err.textContent = '';
  const body = { target, mode, magnitude: parseNumber(magEl.value) || 0 };
  if (atEl.value.trim() !== '') {
    const at = parseNumber(atEl.value);
    if (!isNum(at)) { err.textContent = 'at: a simulation time in seconds'; return; }
    body.at = at;
  }
  try {
    const r = await command(selected, 'fault', body);
    message(r && r.scheduled ? `Fault ${target} ${mode} scheduled at t ${fmtTime(r.scheduled.at)}` : `Fault ${target} ${mode} injected`, 'info');
  } catch (e) { err.textContent = e.detail || String(e); }
}

$('msg-send').addEventListener('click', async () => {
  const err = $('msg-err');
  err.textContent = '';
  const text = $('msg-text').value.trim();
  if (!text) { err.textContent = 'text: write the message first'; return; }
  const body = { text };
  const at = numberOf('msg-at');
  if (at !== null) body.at = at;
  try {
    await command(selected, 'message', body);
    $('msg-text').value = '';
  } catch (e) { err.textContent = e.detail || String(e); }
});

// ------------------------------------------------------------------ exercises
async function loadExercises() {
  const list = await get('/api/exercises');
  const sel = $('ex-name');
  sel.replaceChildren(...list.map((e) => el('option', { value: e.name, disabled: !e.valid, title: e.error || e.description, text: e.valid ? `${e.title || e.name}` : `${e.name} (invalid file)` })));
  const desc = () => {
    const e = list.find((x) => x.name === sel.value);
    $('ex-desc').textContent = e ? (e.valid ? `${e.description} Scenario ${e.scenario}, seed ${e.seed}.` : e.error) : '';
  };
  sel.addEventListener('change', desc);
  const firstValid = list.find((e) => e.valid);
  if (firstValid) sel.value = firstValid.name;
  desc();
}

$('ex-start').addEventListener('click', async () => {
  const err = $('ex-err');
  err.textContent = '';
  const body = { exercise: $('ex-name').value };
  const trainee = $('ex-trainee').value.trim();
  if (trainee) body.trainee = trainee;
  const seed = $('ex-seed').value.trim();
  if (seed) body.seed = Number.parseInt(seed, 10);
  try {
    const r = await post('/api/sessions', body);
    const url = `${location.origin}/?session=${r.id}&token=${encodeURIComponent(r.control_token)}`;
    $('ex-link').replaceChildren(el('span', { class: 'muted', text: 'Trainee link (gives control): ' }), el('a', { href: url, target: '_blank', rel: 'noopener', id: 'ex-url', text: url }));
    await poll();
    select(r.id);
  } catch (e) { err.textContent = e.detail || String(e); }
});

// ------------------------------------------------------------------ recorded sessions (server/store.py)
async function loadRecordings() {
  const body = $('recordings')?.tBodies[0];
  if (!body) return;
  let list;
  try { list = await get('/api/recordings?limit=50', { token }); } catch (e) {
    $('rec-err').textContent = e.detail || String(e);
    return;
  }
  $('rec-err').textContent = '';
  body.replaceChildren(...list.map((r) => el('tr', { 'data-recording': r.id },
    el('td', { text: r.trainee || '—' }), el('td', { text: r.exercise || r.scenario }),
    el('td', { class: 'num-out', text: fmtTime(r.duration_s) }),
    el('td', { text: r.running ? 'running' : (r.origin && r.origin.startsWith('import') ? 'imported' : 'ended') }),
    el('td', {}, el('a', { href: `./?replay=${encodeURIComponent(r.id)}`, target: '_blank', rel: 'noopener', text: 'replay ↗' }), ' ',
      el('a', { href: `debrief.html?id=${encodeURIComponent(r.id)}`, target: '_blank', rel: 'noopener', text: 'debrief ↗' })))));
}

// ------------------------------------------------------------------ sign in
async function signIn(t) {
  try {
    await get('/api/instructor', { token: t });
  } catch (e) {
    return e instanceof ApiError ? e.detail : String(e);
  }
  token = t;
  try { sessionStorage.setItem(TOKEN_KEY, t); } catch { /* private mode */ }
  return null;
}

async function start() {
  initPalette();
  $('session-label').textContent = 'instructor';
  const dlg = $('token-dlg');
  const params = new URLSearchParams(location.search);
  const q = params.get('token');
  if (q) {                              // out of the address bar (and so of the history)
    params.delete('token');
    history.replaceState(null, '', `${location.pathname}${params.toString() ? `?${params}` : ''}`);
  }
  const given = q || token;
  if (!given || (await signIn(given))) {
    dlg.showModal();
    await new Promise((resolve) => {
      const go = async () => {
        const why = await signIn($('token-in').value.trim());
        if (why) $('token-err').textContent = why;
        else { dlg.close(); resolve(); }
      };
      $('token-ok').addEventListener('click', go);
      $('token-in').addEventListener('keydown', (e) => { if (e.key === 'Enter') go(); });
    });
  }
  await Promise.all([loadFaults(selected), loadExercises()]);
  await poll();
  setInterval(poll, 1000);
  loadRecordings();
  setInterval(loadRecordings, 10000);
}

window.dpInstructor = { watches, select: (id) => select(id), faultsFor: () => faultsFor };   // for tests and the browser console
start().catch((e) => message(`Instructor page: ${e.detail || e}`, 'error', 0));
