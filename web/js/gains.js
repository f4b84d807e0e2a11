// The gains page (an engineering page): every observer, controller, reference-model and allocation parameter
// from the DP system's JSON schema, grouped, with unit, allowed range and default; a change is applied
// live on Enter / leaving the field, and a refusal shows the server's reason next to the field while the
// simulation goes on. Reset to defaults per group or for all; named presets load from and save to the
// server. The right column shows the effect: position error, thrust and power trends.

import { get, post } from './api.js';
import { boot } from './boot.js';
import { message } from './chrome.js';
import { Trend } from './trends.js';
import { DEG, el, estimate, fmt, isNum, parseNumber, setpoint, wrapPi } from './util.js';

const $ = (id) => document.getElementById(id);
const GROUP_TITLES = { observer: 'Observer', controller: 'Controller', reference: 'Reference model', joystick: 'Joystick', allocation: 'Allocation' };

const link = boot({ rate: 10 });
window.dpLink = link;
let schema = null;
let values = {};
const rows = {};      // `${group}.${name}` -> {input, status, current, prop}

link.addEventListener('session', () => load());
link.addEventListener('status', (e) => { if (e.detail.connected && !schema) load(); });

async function load() {
  try {
    const g = await get(`/api/sessions/${encodeURIComponent(link.id)}/gains`);
    schema = g.schema;
    values = g.values;
    render();
    renderPresets(g.presets || []);
  } catch (e) {
    $('groups').replaceChildren(el('p', { class: 'err', text: `Could not load the gains: ${e.detail || e}` }));
  }
}

// Pydantic schemas may wrap a field in anyOf (optional) or $ref; take the concrete part.
function prop(p) {
  if (p && Array.isArray(p.anyOf)) {
    const concrete = p.anyOf.find((x) => x.type && x.type !== 'null') || p.anyOf[0];
    return { ...concrete, ...p, type: concrete.type, enum: concrete.enum ?? p.enum };
  }
  return p || {};
}

function show(v) {
  if (Array.isArray(v)) return v.map((x) => show(x)).join(', ');
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(6)));
  return v === undefined ? '' : String(v);
}

function rangeText(p) {
  if (p.enum) return p.enum.join(' | ');
  if (p.type === 'boolean') return 'on | off';
  const lo = p.minimum ?? p.exclusiveMinimum;
  const hi = p.maximum ?? p.exclusiveMaximum;
  if (lo === undefined && hi === undefined) return '';
  return `[${lo === undefined ? '−∞' : show(lo)}, ${hi === undefined ? '∞' : show(hi)}]`;
}

function render() {
  const groups = [];
  for (const [group, gs] of Object.entries(schema)) {
    const props = gs.properties || {};
    const body = el('tbody');
    for (const [name, raw] of Object.entries(props)) body.append(row(group, name, prop(raw)));
    const reset = el('button', { onclick: () => resetGroup(group), text: 'Reset to defaults' });
    groups.push(el('div', { class: 'group', 'data-group': group },
      el('h3', {}, el('span', { text: GROUP_TITLES[group] || group }), el('span', { class: 'muted', style: 'font-weight:400;font-size:11px', text: gs.description || '' }), el('span', { class: 'right' }, reset)),
      el('table', { class: 'params' },
        el('thead', {}, el('tr', {}, ...['parameter', 'value', 'unit', 'range', 'default', 'meaning / status'].map((h) => el('th', { text: h })))),
        body)));
  }
  $('groups').replaceChildren(...groups);
}

function row(group, name, p) {
  const key = `${group}.${name}`;
  const v = values[group]?.[name];
  let input;
  if (p.type === 'boolean') {
    input = el('input', { type: 'checkbox', 'data-key': key });
    input.checked = !!v;
    input.addEventListener('change', () => apply(group, name));
  } else if (p.enum) {
    input = el('select', { 'data-key': key }, ...p.enum.map((o) => el('option', { value: o, text: o })));
    input.value = v;
    input.addEventListener('change', () => apply(group, name));
  } else {
    input = el('input', { class: 'num', inputmode: 'decimal', 'data-key': key, value: show(v), style: Array.isArray(v) ? 'width:9em' : '' });
    input.addEventListener('keydown', (ev) => {
      if (ev.key === 'Enter') apply(group, name);
      if (ev.key === 'Escape') { input.value = show(values[group]?.[name]); setStatus(key, ''); }
    });
    input.addEventListener('change', () => apply(group, name));
  }
  const status = el('span', { class: 'muted', text: p.description || '' });
  rows[key] = { input, status, p };
  const tr = el('tr', { 'data-row': key },
    el('td', { class: 'name', text: name, title: p.title || name }),
    el('td', {}, input),
    el('td', { class: 'unit', text: p.unit && p.unit !== '-' ? p.unit : p.type === 'number' ? '–' : '' }),
    el('td', { class: 'range', text: rangeText(p) }),
    el('td', { class: 'def', text: show(p.default) }),
    el('td', { class: 'status' }, status));
  markChanged(tr, group, name);
  return tr;
}

function markChanged(tr, group, name) {
  const p = rows[`${group}.${name}`]?.p;
  if (!p) return;
  tr.classList.toggle('changed', show(values[group]?.[name]) !== show(p.default));
}

function setStatus(key, text, kind = '') {
  const r = rows[key];
  if (!r) return;
  r.status.className = kind === 'error' ? 'err' : kind === 'ok' ? 'ok-text' : 'muted';
  r.status.textContent = text || r.p.description || '';
  if (r.input.classList) r.input.classList.toggle('invalid', kind === 'error');
}

// Read what was typed; a number field accepts "1,5"; list-valued gains take comma or space separated numbers.
function readInput(group, name) {
  const r = rows[`${group}.${name}`];
  const cur = values[group]?.[name];
  if (r.p.type === 'boolean') return { value: r.input.checked };
  if (r.p.enum) return { value: r.input.value };
  if (Array.isArray(cur)) {
    const parts = r.input.value.split(/[\s;]+|,(?=\s)|,(?=[^\d])/).filter(Boolean).map(parseNumber);
    if (!parts.length || parts.some((x) => !isNum(x))) return { error: `${name}: enter ${cur.length} numbers separated by spaces` };
    return { value: parts };
  }
  const x = parseNumber(r.input.value);
  if (!isNum(x)) return { error: `${name}: "${r.input.value}" is not a number` };
  if (r.p.type === 'integer' && !Number.isInteger(x)) return { error: `${name}: must be a whole number` };
  return { value: x };
}

async function apply(group, name) {
  const key = `${group}.${name}`;
  const { value, error } = readInput(group, name);
  if (error) { setStatus(key, error, 'error'); return; }
  if (show(value) === show(values[group]?.[name]) && !rows[key].input.classList.contains('invalid')) return;
  await send(group, { [name]: value }, [key]);
}

async function send(group, vals, keys) {
  keys.forEach((k) => setStatus(k, 'applying…'));
  try {
    const applied = await link.command('gains', { group, values: vals });
    if (applied && typeof applied === 'object') values[group] = { ...values[group], ...applied };
    for (const k of keys) {
      const name = k.split('.')[1];
      const r = rows[k];
      if (r.p.type === 'boolean') r.input.checked = !!values[group][name];
      else r.input.value = show(values[group][name]);
      setStatus(k, 'applied', 'ok');
      markChanged(r.input.closest('tr'), group, name);
    }
    setTimeout(() => keys.forEach((k) => { if (rows[k]?.status.textContent === 'applied') setStatus(k, ''); }), 2500);
    return true;
  } catch (e) {
    const detail = e.detail || e.message;
    keys.forEach((k) => setStatus(k, `refused: ${detail}`, 'error'));
    if (keys.length > 1) message(`${GROUP_TITLES[group]}: ${detail}`, 'error');
    return false;
  }
}

async function resetGroup(group) {
  const props = schema[group]?.properties || {};
  const defaults = {};
  for (const [name, raw] of Object.entries(props)) {
    const p = prop(raw);
    if (p.default !== undefined) defaults[name] = p.default;
  }
  const keys = Object.keys(defaults).map((n) => `${group}.${n}`);
  if (await send(group, defaults, keys)) message(`${GROUP_TITLES[group] || group}: reset to defaults`, 'info', 3000);
}
$('reset-all').addEventListener('click', async () => {
  for (const g of Object.keys(schema || {})) await resetGroup(g);
});

// ------------------------------------------------------------------ presets
function renderPresets(names) {
  const sel = $('preset-list');
  const cur = sel.value;
  sel.replaceChildren(...names.map((n) => el('option', { value: n, text: n })));
  if (names.includes(cur)) sel.value = cur;
}
$('preset-load').addEventListener('click', async () => {
  const name = $('preset-list').value;
  $('preset-err').textContent = '';
  if (!name) return;
  try {
    await link.command('preset', { name });
    message(`Preset ${name} loaded`, 'info', 3000);
    await load();
  } catch (e) { $('preset-err').textContent = `Preset ${name}: ${e.detail || e.message}`; }
});
$('preset-save').addEventListener('click', async () => {
  const name = $('preset-name').value.trim();
  $('preset-err').textContent = '';
  try {
    await post('/api/presets', { name, gains: values }, { token: link.token });   // needs a control token
    message(`Preset "${name}" saved on the server`, 'info', 3000);
    await load();
    $('preset-list').value = name;
  } catch (e) { $('preset-err').textContent = `Save: ${e.detail || e.message}`; }
});
$('preset-name').addEventListener('keydown', (ev) => { if (ev.key === 'Enter') $('preset-save').click(); });

// ------------------------------------------------------------------ effect of the gains
const trends = [
  new Trend($('trend-err'), { series: [{ label: 'N err m', colour: '--s1' }, { label: 'E err m', colour: '--s2' }, { label: 'ψ err °', colour: '--s3', scale: 'y2' }], axes: { y: 'm', y2: 'deg' }, span: { y: 0.05, y2: 2 } }),
  new Trend($('trend-thrust'), { series: [{ label: 'port N', colour: '--s1' }, { label: 'stbd N', colour: '--s2' }, { label: 'bow N', colour: '--s3' }], axes: { y: 'thrust N' }, span: { y: 0.5 } }),
  new Trend($('trend-power'), { series: [{ label: 'total W', colour: '--s4' }], axes: { y: 'power W' }, span: { y: 0.5 } }),
];
setInterval(() => trends.forEach((t) => t.redraw()), 300);
let lastKv = 0;
link.addEventListener('state', (e) => {
  const s = e.detail;
  const sp = setpoint(s);
  const est = estimate(s) || s.eta;
  const err = sp ? [est[0] - sp[0], est[1] - sp[1], wrapPi(est[2] - sp[2]) * DEG] : [NaN, NaN, NaN];
  trends[0].push(s.t, err);
  const a = s.actuators || {};
  trends[1].push(s.t, ['port', 'starboard', 'bow'].map((k) => (a[k]?.force ? Math.hypot(...a[k].force) * Math.sign(a[k].omega || 1) : NaN)));
  trends[2].push(s.t, [s.power_total]);
  const now = performance.now();
  if (now - lastKv < 250) return;
  lastKv = now;
  $('eff-mode').textContent = `${s.mode} · t ${fmt(s.t, 1, 's')}`;
  const v = s.gnc?.gains_version;
  $('gains-version').textContent = isNum(v) ? `gains version ${v}` : '';
  const dev = sp ? Math.hypot(err[0], err[1]) : NaN;
  $('eff-kv').replaceChildren(
    el('dt', { text: 'position deviation' }), el('dd', { text: fmt(dev, 3) }), el('dd', { class: 'unit', text: 'm' }),
    el('dt', { text: 'heading error' }), el('dd', { text: fmt(err[2], 2) }), el('dd', { class: 'unit', text: 'deg' }),
    el('dt', { text: 'total power' }), el('dd', { text: fmt(s.power_total, 3) }), el('dd', { class: 'unit', text: 'W' }),
    el('dt', { text: 'energy since start' }), el('dd', { text: fmt(s.energy?.total, 2) }), el('dd', { class: 'unit', text: 'J' }),
  );
});
