// The A/B view (ab.html): one twin session (POST /api/sessions with "twin") runs two copies of a
// scenario and seed in lock-step, differing only in the thrust allocation. Every command from this
// page goes to the twin, which hands it to both runs. Shown: both vessels, their errors, per-actuator
// power, energy since the start (Wh at model scale and, by Froude scaling, at full scale), the running
// ratio E_B / E_A in large type, exports; below, the thesis' Ch. 7 run (ab-thesis.js).
//
// URL: ?session=ID joins a twin; ?scenario=NAME&seed=N&a=pinv&b=rudder&a_alpha=32&b_alpha=32&start=1
// starts one (the allocation page's A/B button comes here that way).

import { get, request } from './api.js';
import { bindLink, initPalette, message, updateNav } from './chrome.js';
import { Joystick } from './joystick.js';
import { SessionLink, rememberSession } from './link.js';
import { TwinPlot } from './ab-plot.js';
import { ThesisPanel } from './ab-thesis.js';
import { Trend } from './trends.js';
import { DEG, el, fmt, fmtSigned, isNum, parseNumber } from './util.js';

const $ = (id) => document.getElementById(id);
const MODE_NAMES = { standby: 'Init', joystick: 'Joystick', joystick_heading: 'Joystick + auto heading',
  auto_heading: 'Auto heading', auto_position: 'Auto position' };

initPalette();
const link = new SessionLink({ rate: 10 });
window.dpLink = link;              // for tests and the browser console
bindLink(link);
link.addEventListener('session', (e) => rememberSession(e.detail.id));
updateNav(new URLSearchParams(location.search).get('session'));
const plot = new TwinPlot($('ab-plot'));
const thesis = new ThesisPanel();
window.thesisPanel = thesis;

// ------------------------------------------------------------------ starting a twin
function runSpec(which) {
  const method = $(`tw-${which}`).value;
  const alpha = parseNumber($(`tw-${which}-alpha`).value);
  $(`tw-${which}-alpha`).classList.toggle('invalid', method !== 'pinv' && !isNum(alpha));
  return method === 'pinv' ? { allocation: method } : { allocation: method, alpha_max_deg: alpha };
}

async function startTwin() {
  $('tw-err').textContent = '';
  const twin = { a: runSpec('a'), b: runSpec('b') };
  if ([twin.a, twin.b].some((r) => 'alpha_max_deg' in r && !isNum(r.alpha_max_deg))) {
    $('tw-err').textContent = 'α_max must be a number (deg)';
    return;
  }
  const seed = Number.parseInt($('tw-seed').value, 10);
  const old = link.canControl && link.state?.twin ? { id: link.id, token: link.token } : null;
  try {
    await link.start($('tw-scenario').value, Number.isFinite(seed) ? seed : 1, { twin });
  } catch (e) {
    $('tw-err').textContent = `Could not start the twin: ${e.detail || e.message}`;
    return;
  }
  plot.clear();
  energyTrend.clear();
  if (old) request('DELETE', `/api/sessions/${encodeURIComponent(old.id)}`, undefined, { token: old.token }).catch(() => {});
  $('ab-start').textContent = 'Restart A/B twin';
}
$('ab-start').addEventListener('click', startTwin);
for (const w of ['a', 'b']) {
  const sync = () => { $(`tw-${w}-alpha`).disabled = $(`tw-${w}`).value === 'pinv'; };
  $(`tw-${w}`).addEventListener('change', sync);
  sync();
}

async function loadScenarios(wanted) {
  try {
    const list = (await get('/api/scenarios')).filter((s) => s.valid !== false);   // startable ones only
    const def = wanted || list.find((s) => s.default)?.name || 'training';
    $('tw-scenario').replaceChildren(...list.map((s) => el('option', { value: s.name, title: s.description, text: s.name })));
    $('tw-scenario').value = list.some((s) => s.name === def) ? def : list[0]?.name;
  } catch (e) { /* keep the built-in option */ }
}

(async () => {
  const q = new URLSearchParams(location.search);
  for (const w of ['a', 'b']) {
    if (q.get(w)) { $(`tw-${w}`).value = q.get(w); $(`tw-${w}`).dispatchEvent(new Event('change')); }
    if (q.get(`${w}_alpha`)) $(`tw-${w}-alpha`).value = q.get(`${w}_alpha`);
  }
  if (q.get('seed')) $('tw-seed').value = q.get('seed');
  await loadScenarios(q.get('scenario'));
  const sid = q.get('session');
  if (q.get('scenario') && q.get('start')) {
    await startTwin();
  } else if (sid) {
    try {
      const info = await link.join(sid);
      $('tw-scenario').value = info.scenario;
      $('tw-seed').value = String(info.seed ?? 1);
      if (!info.twin) message('This session is a single run: start an A/B twin on its scenario and seed here', 'warn', 8000);
    } catch (e) {
      message(`Could not open session ${sid}: ${e.detail || e.message}`, 'error', 8000);
    }
  } else {
    message('Pick the two allocations and start the A/B twin', 'info', 5000);
  }
})();

// ------------------------------------------------------------------ commands (to both runs)
async function send(kind, body, errBox) {
  try {
    const r = await link.command(kind, body);
    if (errBox) $(errBox).textContent = '';
    return r;
  } catch (e) {
    if (errBox) $(errBox).textContent = `${kind} refused: ${e.detail || e.message}`;
    throw e;
  }
}

for (const b of document.querySelectorAll('[data-mode]')) {
  b.addEventListener('click', () => send('mode', { mode: b.dataset.mode }, 'mode-err').catch(() => {}));
}

function readSetpoint() {
  const v = ['sp-n', 'sp-e', 'sp-h'].map((id) => parseNumber($(id).value));
  ['sp-n', 'sp-e', 'sp-h'].forEach((id, i) => $(id).classList.toggle('invalid', !isNum(v[i])));
  return v.every(isNum) ? v : null;
}

async function applySetpoint(v) {
  if (link.state?.mode !== 'auto_position') await send('mode', { mode: 'auto_position' }, 'mode-err');
  await send('setpoint', { north: v[0], east: v[1], heading_deg: v[2] }, 'sp-err');
}
$('sp-apply').addEventListener('click', () => {
  const v = readSetpoint();
  if (!v) { $('sp-err').textContent = 'setpoint: N and E in m, ψ in deg, as numbers'; return; }
  applySetpoint(v).catch(() => {});
});
for (const id of ['sp-n', 'sp-e', 'sp-h']) $(id).addEventListener('keydown', (ev) => { if (ev.key === 'Enter') $('sp-apply').click(); });
$('sway-step').addEventListener('click', () => {
  const s = link.state;
  const sp = s?.mode === 'auto_position' && Array.isArray(s.gnc?.setpoint) ? s.gnc.setpoint : (s?.eta || [0, 0, 0]);
  const k = s?.twin?.k ?? 1;            // Froude: 0.3 m on Cybership II, 0.3 k m on a vessel k times longer
  const v = [sp[0], sp[1] + 0.3 * k, sp[2] * DEG];
  $('sp-n').value = v[0].toFixed(2);
  $('sp-e').value = v[1].toFixed(2);
  $('sp-h').value = v[2].toFixed(1);
  applySetpoint(v).catch(() => {});
});
$('ab-speed').addEventListener('change', () => send('speed', { factor: Number($('ab-speed').value) }, 'mode-err').catch(() => {}));

const joy = new Joystick($('joy-pad'), $('joy-yaw'));
let lastSent = null;
let lastSendAt = 0;
let trailing = null;
function sendJoystick() {
  const key = joy.value.join(',');
  if (key === lastSent || !link.id) return;
  const now = performance.now();
  if (now - lastSendAt < 100) {          // at most 10 a second; the last value always goes
    clearTimeout(trailing);
    trailing = setTimeout(sendJoystick, 100 - (now - lastSendAt));
    return;
  }
  lastSendAt = now;
  lastSent = key;
  const [surge, sway, yaw] = joy.value;
  link.send('joystick', { surge, sway, yaw });
}
joy.addEventListener('change', (e) => {
  $('joy-val').textContent = e.detail.map((v) => fmtSigned(v, 2)).join(' ');
  sendJoystick();
});
link.addEventListener('session', () => { lastSent = null; });

// ------------------------------------------------------------------ rendering
// A model's energy in mWh over 3 min; a full-scale vessel's in kWh over 20 min (its manoeuvres take √k longer).
const TREND = {
  model: { unit: 'mWh', perWh: 1e3, window: 180, span: 0.01, title: 'model scale, mWh' },
  full: { unit: 'kWh', perWh: 1e-3, window: 1200, span: 1, title: 'kWh' },
};
let trendKind = null;
let energyTrend = null;
function trendFor(kind) {
  if (kind === trendKind) return;
  const c = TREND[kind];
  trendKind = kind;
  $('trend-energy').replaceChildren();
  energyTrend = new Trend($('trend-energy'), {
    series: [{ label: `A ${c.unit}`, colour: '--ab-a' }, { label: `B ${c.unit}`, colour: '--ab-b' }, { label: 'B/A', colour: '--fg2', scale: 'y2', dash: [4, 3] }],
    axes: { y: c.unit, y2: 'B/A' }, window: c.window, every: 0.25, span: { y: c.span, y2: 0.2 },
  });
  $('energy-unit').textContent = c.title;
}
trendFor('model');
setInterval(() => energyTrend.redraw(), 500);
const isFull = (tw) => tw?.froude?.scale === 1;

// Energy with a unit that keeps 3-4 significant digits: mWh, Wh, kWh, MWh.
function fmtWh(wh) {
  if (!isNum(wh)) return '—';
  const a = Math.abs(wh);
  if (a < 1) return fmt(wh * 1e3, a < 0.01 ? 4 : 3, 'mWh');
  if (a < 1e3) return fmt(wh, 2, 'Wh');
  if (a < 1e6) return fmt(wh / 1e3, 2, 'kWh');
  return fmt(wh / 1e6, 3, 'MWh');
}

function shortLabel(run) {
  const name = { pinv: 'pseudo-inverse', qp: 'QP', rudder: 'rudder' }[run.allocation] || run.allocation;
  return run.allocation === 'pinv' ? name : `${name} α ${run.alpha_max_deg}°`;
}

function fmtW(w) {
  if (!isNum(w)) return '—';
  const a = Math.abs(w);
  if (a < 1e3) return fmt(w, 3, 'W');
  if (a < 1e6) return fmt(w / 1e3, 1, 'kW');
  return fmt(w / 1e6, 2, 'MW');
}

// One bar pair per thruster of the session's vessel (the twin's frames name them, in the layout's order).
const SHORT = { starboard: 'Stbd' };
let bars = {};
let barsFor = '';
function buildBars(names) {
  const key = names.join(',');
  if (key === barsFor) return;
  barsFor = key;
  bars = {};
  $('ab-bars').replaceChildren();
  for (const name of names) {
    const row = {};
    const title = SHORT[name] || name.replace('_', ' ').replace(/^./, (c) => c.toUpperCase());
    const cells = [el('span', { class: 'lbl', text: title })];
    for (const r of ['a', 'b']) {
      const fill = el('span', { class: `run-${r}` });
      const val = el('span', { class: 'val num-out', text: '—' });
      row[r] = { fill, val };
      cells.push(el('span', { class: 'tag', text: r.toUpperCase() }), el('div', { class: 'hbar' }, fill), val);
    }
    bars[name] = row;
    $('ab-bars').append(el('div', { class: 'ab-bar', id: `bar-${name}` }, ...cells));
  }
}
buildBars(['port', 'starboard', 'bow']);

let latest = null;
let drawn = null;
let lastText = 0;
let runsShown = '';
link.addEventListener('state', (e) => {
  const s = e.detail;
  latest = s;
  if (!s.twin) return;
  plot.update(s);
  const w = s.twin.energy_wh;
  trendFor(isFull(s.twin) ? 'full' : 'model');
  const c = TREND[trendKind];
  energyTrend.push(s.t, [w.a.total * c.perWh, w.b.total * c.perWh, s.twin.ratio.total ?? NaN]);
  requestAnimationFrame(render);
});

function render() {
  const s = latest;
  if (!s || s === drawn) return;
  drawn = s;
  plot.draw();
  for (const b of document.querySelectorAll('[data-mode]')) b.setAttribute('aria-pressed', String(b.dataset.mode === s.mode));
  $('mode-label').textContent = MODE_NAMES[s.mode] || s.mode || '';
  const tw = s.twin;
  const now = performance.now();
  if (!tw) {
    $('ratio-total').textContent = '—';
    $('tw-note').textContent = 'not a twin session';
    return;
  }
  // The big ratio follows every frame; the rest of the text a few times a second.
  const r = tw.ratio;
  $('ratio-total').textContent = isNum(r.total) ? fmt(r.total, 3) : '—';
  $('ratio-total').dataset.value = isNum(r.total) ? String(r.total) : '';
  $('ratio-total').dataset.t = String(s.t);
  if (now - lastText < 200 && s.session?.paused !== true) return;
  lastText = now;
  const key = JSON.stringify(tw.runs);
  if (key !== runsShown) {
    runsShown = key;
    $('th-a').textContent = `A: ${shortLabel(tw.runs.a)}`;
    $('th-b').textContent = `B: ${shortLabel(tw.runs.b)}`;
    $('tw-runs').replaceChildren(el('div', { class: 'run-a', text: `A: ${tw.runs.a.label}` }), el('div', { class: 'run-b', text: `B: ${tw.runs.b.label}` }));
    $('tw-note').textContent = '';
    $('export-csv').href = `/api/sessions/${encodeURIComponent(link.id)}/twin.csv`;
    $('export-png').href = `/api/sessions/${encodeURIComponent(link.id)}/twin.png`;
  }
  const names = tw.thrusters || ['port', 'starboard', 'bow'];
  buildBars(names);
  const parts = ['mains', ...names.filter((n) => !(tw.mains || []).includes(n)), ...(tw.mains || [])];
  $('ratio-parts').replaceChildren(...parts.map((k) =>
    el('span', {}, `${SHORT[k]?.toLowerCase() || k.replace('_', ' ')} `, el('b', { 'data-ratio': k, text: isNum(r[k]) ? fmt(r[k], 3) : '—' }))));
  const f = tw.froude;
  const full = isFull(tw);
  for (const row of document.querySelectorAll('.model-only')) row.hidden = full;
  $('e-label').textContent = full ? 'energy' : 'energy, model';
  $('p-label').textContent = full ? 'power now' : 'power now, model';
  $('power-scale').textContent = full ? '' : 'model scale';
  const stepM = 0.3 * (tw.k ?? 1);
  $('sway-step').textContent = `Sway step +${stepM < 1 ? stepM.toFixed(2) : stepM.toFixed(1)} m`;
  for (const k of ['a', 'b']) {
    $(`e-${k}`).textContent = fmtWh(tw.energy_wh[k].total);
    $(`ef-${k}`).textContent = fmtWh(tw.energy_wh_full[k].total);
    $(`p-${k}`).textContent = fmtW(tw.power_w[k].total);
    $(`pf-${k}`).textContent = fmtW(tw.power_w_full[k].total);
  }
  $('froude').replaceChildren(full ? `full-scale vessel; t = ${fmt(s.t / 60, 1, 'min')}`
    : `Froude scaling, λ = ${f.scale}: energy ×λ⁴ = ${f.energy.toExponential(4).replace('e+', '·10^')}, `
    + `power ×λ^3.5 = ${f.power.toExponential(3).replace('e+', '·10^')}, time ×√λ = ${f.time.toFixed(3)}; `
    + `t = ${fmt(s.t, 1, 's')} model = ${fmt(f.t_full / 60, 1, 'min')} full scale`);
  const pw = tw.power_w;
  const top = Math.max(0.05, ...names.flatMap((k) => [pw.a[k], pw.b[k]]));
  for (const k of names) {
    for (const run of ['a', 'b']) {
      bars[k][run].fill.style.width = `${Math.min(100, (100 * pw[run][k]) / top)}%`;
      bars[k][run].val.textContent = fmtW(pw[run][k]);
    }
  }
  const err = tw.error;
  const apart = s.b?.eta ? Math.hypot(s.eta[0] - s.b.eta[0], s.eta[1] - s.b.eta[1]) : NaN;
  const dist = (m) => (full ? fmt(m, 2, 'm') : fmt(m * 1e3, 1, 'mm'));
  $('ab-err').replaceChildren(el('div', { class: 'muted', text: 'error from the setpoint' }), ...['a', 'b'].map((k) => el('div', { class: `run-${k}`, 'data-run': k },
    `${k.toUpperCase()}: ${dist(err[k].position)} · ψ ${fmtSigned(err[k].heading_deg, 2, '°')}`)),
  el('div', { class: 'muted', text: `A to B: ${dist(apart)}` }));
}

document.addEventListener('palette', () => { drawn = null; render(); });
