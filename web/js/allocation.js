// The allocation page (an engineering page): method (pseudo-inverse, constrained QP, rudder-assisted with
// α_max), live power per actuator, energy since a reset, and the A/B comparison: a button that starts
// a twin session (same scenario and seed, lock-step) in the A/B view (ab.html).

import { get } from './api.js';
import { boot } from './boot.js';
import { message } from './chrome.js';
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
// A twin session (sim/twin.py) on this scenario and seed, in the A/B view (ab.html), started there at once.
$('ab-start').addEventListener('click', () => {
  const alpha = parseNumber($('ab-alpha').value);
  $('ab-alpha').classList.toggle('invalid', !isNum(alpha));
  if (!isNum(alpha)) { $('ab-err').textContent = 'α_max must be a number (deg)'; return; }
  const q = new URLSearchParams({ scenario: link.scenario || 'training', seed: String(link.seed ?? 1),
    a: $('ab-a').value, b: $('ab-b').value, a_alpha: String(alpha), b_alpha: String(alpha), start: '1' });
  location.href = `ab.html?${q}`;
});
