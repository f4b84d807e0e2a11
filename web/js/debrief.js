// The debrief of one recorded session (debrief.html?id=ID): GET /api/recordings/{id}/debrief, computed on the
// server by one replay of the whole session (server/recording.py): time in each mode, the largest deviations
// and the time beyond the warning and alarm limits, every alarm with the operator's reaction time, the
// energy at model and full scale, the exercise's objectives; plots, CSV and a printable page (print CSS).

import { get } from './api.js';
import { initPalette } from './chrome.js';
import { recordingToken } from './replay.js';
import { el, fmt, fmtTime, svg } from './util.js';

const $ = (id) => document.getElementById(id);
const id = new URLSearchParams(location.search).get('id') || '';
const token = recordingToken(id);
const MODE_NAMES = {
  standby: 'Init', joystick: 'Joystick', joystick_heading: 'Joystick + auto heading',
  auto_heading: 'Auto heading', auto_position: 'Auto position',
};
const MODE_COLOURS = { standby: '--fg2', joystick: '--s1', joystick_heading: '--s4', auto_heading: '--s3', auto_position: '--accent' };
const opt = (v, f) => (v === null || v === undefined ? '—' : f(v));

function rows(tbody, list) {
  tbody.replaceChildren(...list.map(([k, v, attrs]) => el('tr', attrs || {}, el('th', { text: k }), el('td', { class: 'n', text: v }))));
}

// A time series as an SVG polyline, with horizontal limit lines (warning, alarm).
function plot(root, t, ys, { limits = [], unit = '', colour = '--s1' } = {}) {
  const W = 1000, H = 170, pad = 18;
  const pts = t.map((x, i) => [x, ys[i]]).filter(([, y]) => y !== null && Number.isFinite(y));
  const tmax = Math.max(1, t[t.length - 1] || 1);
  const ymax = Math.max(1e-9, ...pts.map(([, y]) => y), ...limits.map((l) => l.v * 1.1));
  const X = (x) => pad + (W - 2 * pad) * (x / tmax);
  const Y = (y) => H - pad - (H - 2 * pad) * (y / ymax);
  const kids = [svg('rect', { x: 0, y: 0, width: W, height: H, fill: 'none' })];
  for (const l of limits) {
    kids.push(svg('line', { x1: pad, x2: W - pad, y1: Y(l.v), y2: Y(l.v), stroke: `var(${l.colour})`, 'stroke-dasharray': '6 4' }));
    const tx = svg('text', { x: W - pad - 4, y: Y(l.v) - 3, 'text-anchor': 'end' });
    tx.textContent = `${l.label} ${fmt(l.v, 2, unit)}`;
    kids.push(tx);
  }
  if (pts.length) {
    kids.push(svg('polyline', { points: pts.map(([x, y]) => `${X(x).toFixed(1)},${Y(y).toFixed(1)}`).join(' '), fill: 'none', stroke: `var(${colour})`, 'stroke-width': 1.5 }));
  }
  const top = svg('text', { x: pad, y: 12 });
  top.textContent = `max ${fmt(ymax, 3, unit)}`;
  const right = svg('text', { x: W - pad, y: H - 4, 'text-anchor': 'end' });
  right.textContent = fmtTime(tmax);
  kids.push(top, right);
  root.replaceChildren(...kids);
}

async function download(path, name) {
  const res = await fetch(path, { headers: token ? { 'X-Control-Token': token } : {} });
  if (!res.ok) throw new Error((await res.json().catch(() => ({}))).detail || `HTTP ${res.status}`);
  const a = el('a', { href: URL.createObjectURL(await res.blob()), download: name });
  document.body.append(a);
  a.click();
  a.remove();
}

function render(d) {
  $('db-title').textContent = `${d.trainee || 'no trainee'} · ${d.exercise || d.scenario} · ${d.id}`;
  document.title = `DP console · debrief ${d.trainee || d.id}`;
  $('session-label').textContent = `debrief · ${d.id}`;
  $('clock').textContent = `t ${fmtTime(d.duration_s)}`;
  $('db-info').textContent = `scenario ${d.scenario}, seed ${d.seed} · ${fmtTime(d.duration_s)} simulated (${d.last_step} steps) · `
    + `${d.commands} commands · started ${d.started_at ? new Date(d.started_at * 1000).toLocaleString() : '—'}`
    + `${d.ended_at ? `, ended ${new Date(d.ended_at * 1000).toLocaleString()}` : ' (still running)'}`;
  $('db-replay').href = `./?replay=${encodeURIComponent(d.id)}`;
  const ob = $('db-objectives').tBodies[0];
  ob.replaceChildren(...(d.objectives.length ? d.objectives.map((o) => el('tr', { 'data-objective': o.key },
    el('td', { text: o.text }), el('td', { class: 'n', text: o.value === null ? '—' : fmt(o.value, 3) }),
    el('td', { class: o.ok ? 'ok' : o.ok === false ? 'missed' : 'muted', text: o.ok ? 'MET' : o.ok === false ? 'MISSED' : 'pending' })))
    : [el('tr', {}, el('td', { class: 'muted', text: 'No exercise: no objectives.' }))]));
  const total = Object.values(d.mode_time_s).reduce((a, b) => a + b, 0) || 1;
  $('db-mode-bar').replaceChildren(...Object.entries(d.mode_time_s).map(([m, s]) => el('span', {
    title: `${MODE_NAMES[m] || m} ${fmtTime(s)}`, style: `width:${(100 * s / total).toFixed(2)}%;background:var(${MODE_COLOURS[m] || '--fg2'})`,
  })));
  rows($('db-modes').tBodies[0], Object.entries(d.mode_time_s).map(([m, s]) => [MODE_NAMES[m] || m, `${fmtTime(s)} (${(100 * s / total).toFixed(1)} %)`, { 'data-mode': m }]));
  const L = d.limits;
  $('db-limits').textContent = `limits: warning ${L.warn_m} m / ${L.heading_warn_deg}°, alarm ${L.alarm_m} m / ${L.heading_alarm_deg}°`;
  const b = d.time_beyond_s;
  rows($('db-keeping').tBodies[0], [
    ['Largest position deviation', `${fmt(d.max_position_dev_m, 3, 'm')}${d.t_max_position_dev !== null ? ` at ${fmtTime(d.t_max_position_dev)}` : ''}`],
    ['Largest heading deviation', `${fmt(d.max_heading_dev_deg, 2, '°')}${d.t_max_heading_dev !== null ? ` at ${fmtTime(d.t_max_heading_dev)}` : ''}`],
    ['Time beyond the position warning / alarm limit', `${fmtTime(b.position_warning)} / ${fmtTime(b.position_alarm)}`],
    ['Time beyond the heading warning / alarm limit', `${fmtTime(b.heading_warning)} / ${fmtTime(b.heading_alarm)}`],
  ]);
  const tr = d.trace.rows;
  const t = tr.map((r) => r[0]);
  plot($('db-plot-pos'), t, tr.map((r) => r[1]), { unit: 'm', limits: [{ v: L.warn_m, label: 'warning', colour: '--warn' }, { v: L.alarm_m, label: 'alarm', colour: '--alarm' }] });
  plot($('db-plot-hdg'), t, tr.map((r) => r[2]), { unit: '°', colour: '--s3', limits: [{ v: L.heading_warn_deg, label: 'warning', colour: '--warn' }, { v: L.heading_alarm_deg, label: 'alarm', colour: '--alarm' }] });
  plot($('db-plot-energy'), t, tr.map((r) => r[3]), { unit: 'J', colour: '--s4' });
  $('db-alarms').tBodies[0].replaceChildren(...(d.alarms.length ? d.alarms.map((a) => el('tr', { 'data-key': a.key, 'data-sev': a.severity },
    el('td', { text: a.text }), el('td', { text: a.severity }), el('td', { class: 'n', text: fmtTime(a.t_on) }),
    el('td', { class: 'n', text: opt(a.t_off, fmtTime) }), el('td', { class: 'n', text: opt(a.ack_t, (v) => `${fmtTime(v)} (+${fmt(v - a.t_on, 1, 's')})`) }),
    el('td', { class: 'n reaction', text: opt(a.reaction_s, (v) => fmt(v, 2, 's')) }), el('td', { text: a.reaction || '—' })))
    : [el('tr', {}, el('td', { class: 'muted', text: 'No alarms.' }))]));
  const e = d.energy;
  rows($('db-energy').tBodies[0], [
    ['Model scale', `${fmt(e.model_Wh * 1000, 3, 'mWh')} (${fmt(e.model_J, 2, 'J')}) over ${fmtTime(d.duration_s)}`],
    [`Full scale (λ = ${e.scale})`, `${fmt(e.full_scale_kWh, 2, 'kWh')} over ${fmtTime(e.full_scale_duration_s)}`],
  ]);
}

async function main() {
  initPalette();
  const conn = $('conn');
  if (!id) { $('db-err').textContent = 'No recording: debrief.html?id=ID'; return; }
  $('db-csv').addEventListener('click', () => download(`/api/recordings/${encodeURIComponent(id)}/debrief.csv`, `debrief-${id}.csv`).catch((e) => { $('db-err').textContent = String(e.message || e); }));
  $('db-export').addEventListener('click', () => download(`/api/recordings/${encodeURIComponent(id)}/export`, `recording-${id}.json`).catch((e) => { $('db-err').textContent = String(e.message || e); }));
  $('db-print').addEventListener('click', () => window.print());
  try {
    let d = await get(`/api/recordings/${encodeURIComponent(id)}/debrief`, { token, timeout: 60000 });
    while (!d.complete) {            // a long session: the server computes a few seconds per request
      $('db-info').textContent = `Computing the debrief: ${Math.round(100 * d.progress)} % of the session replayed…`;
      d = await get(`/api/recordings/${encodeURIComponent(id)}/debrief`, { token, timeout: 60000 });
    }
    render(d);
    if (conn) { conn.dataset.state = 'up'; conn.textContent = 'RECORDED'; }
    document.body.dataset.ready = '1';
  } catch (e) {
    $('db-err').textContent = `Could not compute the debrief: ${e.detail || e}`;
    $('db-info').textContent = '';
  }
}

window.dpDebrief = { id };
main();
