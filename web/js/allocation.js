// The allocation page (console.md §4): method (pseudo-inverse, constrained QP, rudder-assisted with
// α_max), live power per actuator, energy since a reset, and an A/B comparison that runs two copies
// of the scenario (same seed) in Auto position with different methods and compares their energy.

import { get, request } from './api.js';
import { boot } from './boot.js';
import { message } from './chrome.js';
import { SessionLink } from './link.js';
import { Trend } from './trends.js';
import { el, fmt, isNum, parseNumber } from './util.js';

const $ = (id) => document.getElementById(id);
const NAMES = [['port', 'Port'], ['starboard', 'Stbd'], ['bow', 'Bow'], ['total', 'Total']];
const link = boot({ rate: 10 });
window.dpLink = link;
let offset = null;            // energy at the last reset [J]
let alphaProp = null;

async function loadGains() {
  try {
    const g = await get(`/api/sessions/${encodeURIComponent(link.id)}/gains`);
    const a = g.values.allocation || {};
    alphaProp = g.schema.allocation?.properties?.alpha_max_deg || null;
    if (isNum(a.alpha_max_deg)) $('alpha-max').value = String(a.alpha_max_deg);
    if (alphaProp) $('alpha-range').textContent = `[${alphaProp.minimum}, ${alphaProp.maximum}] deg, default ${alphaProp.default}`;
    const r = document.querySelector(`input[name=method][value="${a.method}"]`);
    if (r) r.checked = true;
  } catch (e) {
    $('alloc-err').textContent = `Could not read the allocation settings: ${e.detail || e}`;
  }
}
link.addEventListener('session', () => { offset = null; loadGains(); });

$('alloc-apply').addEventListener('click', apply);
$('alpha-max').addEventListener('keydown', (ev) => { if (ev.key === 'Enter') apply(); });
for (const r of document.querySelectorAll('input[name=method]')) r.addEventListener('change', apply);
async function apply() {
  const method = document.querySelector('input[name=method]:checked')?.value;
  const alpha = parseNumber($('alpha-max').value);
  $('alpha-max').classList.toggle('invalid', !isNum(alpha));
  if (!method) return;
  if (!isNum(alpha)) { $('alloc-err').textContent = 'α_max must be a number (deg)'; return; }
  try {
    await link.command('allocation', { method, alpha_max_deg: alpha });
    $('alloc-err').textContent = '';
    message(`Allocation: ${method}, α_max ${alpha}°`, 'info', 2500);
  } catch (e) {
    $('alloc-err').textContent = `Refused: ${e.detail || e.message}`;
  }
}

// ------------------------------------------------------------------ power and energy
const cards = {};
for (const [key, title] of NAMES) {
  const v = el('div', { class: 'v num-out', text: '—' });
  const e = el('div', { class: 'num-out', text: '—' });
  const bar = el('span');
  cards[key] = { v, e, bar };
  $('power-cards').append(el('div', { class: 'card', id: `pw-${key}` }, el('h3', { text: title }), v, e, el('div', { class: 'hbar' }, bar)));
}
$('energy-reset').addEventListener('click', () => { offset = link.state ? { ...link.state.energy } : null; });
const powerTrend = new Trend($('trend-power'), {
  series: [{ label: 'port W', colour: '--s1' }, { label: 'stbd W', colour: '--s2' }, { label: 'bow W', colour: '--s3' }, { label: 'total W', colour: '--s4' }],
  axes: { y: 'power W' }, span: { y: 0.5 },
});
setInterval(() => powerTrend.redraw(), 300);
let lastCards = 0;
link.addEventListener('state', (e) => {
  const s = e.detail;
  const a = s.actuators || {};
  powerTrend.push(s.t, [a.port?.power, a.starboard?.power, a.bow?.power, s.power_total]);
  const now = performance.now();
  if (now - lastCards < 200) return;
  lastCards = now;
  $('alloc-active').textContent = String(s.gnc?.allocation ?? '—');
  if (!offset || s.energy.total < offset.total) offset = { port: 0, starboard: 0, bow: 0, total: 0 };
  for (const [key] of NAMES) {
    const p = key === 'total' ? s.power_total : a[key]?.power;
    const en = s.energy[key] - offset[key];
    cards[key].v.textContent = fmt(p, 3, 'W');
    cards[key].e.textContent = `${fmt(en, 2, 'J')} since reset`;
    cards[key].bar.style.width = `${Math.min(100, 100 * (key === 'total' ? s.power_total / 3 : (a[key]?.utilisation ?? 0)))}%`;
  }
});

// ------------------------------------------------------------------ A/B comparison
const ab = { links: [], methods: [], started: 0 };
const abTrend = new Trend($('trend-ab'), {
  series: [{ label: 'A energy J', colour: '--s1' }, { label: 'B energy J', colour: '--s2' }], axes: { y: 'energy J' }, window: 120, every: 0.25, span: { y: 0.5 },
});
setInterval(() => abTrend.redraw(), 500);
$('ab-start').addEventListener('click', startAB);

async function startAB() {
  $('ab-err').textContent = '';
  stopAB();
  const methods = [$('ab-a').value, $('ab-b').value];
  ab.methods = methods;
  abTrend.clear();
  try {
    for (const m of methods) {
      const l = new SessionLink({ rate: 4 });
      await l.start(link.scenario || 'training', link.seed ?? 1);
      await l.command('allocation', { method: m });
      await l.command('mode', { mode: 'auto_position' });
      ab.links.push(l);
    }
  } catch (e) {
    $('ab-err').textContent = `A/B: ${e.detail || e.message}`;
    stopAB();
    return;
  }
  const last = [null, null];
  ab.links.forEach((l, i) => l.addEventListener('state', (e) => {
    last[i] = e.detail;
    if (last[0] && last[1]) {
      const t = Math.min(last[0].t, last[1].t);
      abTrend.push(t, [last[0].energy.total, last[1].energy.total]);
      renderAB(last);
    }
  }));
  $('ab-start').textContent = 'Restart A/B';
}

function renderAB(last) {
  const [a, b] = last;
  const ratio = a.energy.total > 1e-9 ? b.energy.total / a.energy.total : NaN;
  $('ab-kv').replaceChildren(
    el('dt', { text: `A ${ab.methods[0]} power / energy` }), el('dd', { text: `${fmt(a.power_total, 3, 'W')} · ${fmt(a.energy.total, 2, 'J')}` }), el('dd', { class: 'unit', text: `t ${fmt(a.t, 0, 's')}` }),
    el('dt', { text: `B ${ab.methods[1]} power / energy` }), el('dd', { text: `${fmt(b.power_total, 3, 'W')} · ${fmt(b.energy.total, 2, 'J')}` }), el('dd', { class: 'unit', text: `t ${fmt(b.t, 0, 's')}` }),
    el('dt', { text: 'energy B / A' }), el('dd', { text: fmt(ratio, 2) }), el('dd', { class: 'unit', text: '' }),
  );
}

function stopAB() {
  for (const l of ab.links) {
    l.close();
    request('DELETE', `/api/sessions/${encodeURIComponent(l.id)}`, undefined, { token: l.token }).catch(() => {});
  }
  ab.links = [];
}
window.addEventListener('pagehide', stopAB);
