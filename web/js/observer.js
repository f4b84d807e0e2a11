// The observer page (an engineering page): measured versus estimated position and heading (with the true
// low-frequency position the simulator knows), true versus estimated wave-frequency motion, bias
// estimates, and the IMU bias page of the Cybership II station (App. E): estimate the accelerometer and
// gyro biases while the vessel lies still, then freeze them.

import { boot } from './boot.js';
import { Trend } from './trends.js';
import { DEG, el, fmt, gnc, isNum, measured } from './util.js';

const $ = (id) => document.getElementById(id);
const link = boot({ rate: 10 });
window.dpLink = link;

const mk = (id, unit, span) => new Trend($(id), {
  series: [{ label: `measured ${unit}`, colour: '--s2' }, { label: `estimate ${unit}`, colour: '--s1' }, { label: `true LF ${unit}`, colour: '--s3', dash: [4, 3] }],
  axes: { y: unit }, span: { y: span },
});
const tN = mk('trend-n', 'N m', 0.05);
const tE = mk('trend-e', 'E m', 0.05);
const tPsi = mk('trend-psi', 'ψ deg', 1);
const tWf = new Trend($('trend-wf'), {
  series: [{ label: 'true N m', colour: '--s2' }, { label: 'est N m', colour: '--s1' }, { label: 'true E m', colour: '--s4', dash: [4, 3] }, { label: 'est E m', colour: '--s3', dash: [4, 3] }],
  axes: { y: 'WF m' }, span: { y: 0.01 }, every: 0.05, window: 30,
});
const tBias = new Trend($('trend-bias'), {
  series: [{ label: 'b_X N', colour: '--s1' }, { label: 'b_Y N', colour: '--s2' }, { label: 'b_N N·m', colour: '--s3', scale: 'y2' }],
  axes: { y: 'N', y2: 'N·m' }, span: { y: 0.05, y2: 0.01 },
});
const all = [tN, tE, tPsi, tWf, tBias];
setInterval(() => all.forEach((t) => t.redraw()), 300);

// IMU bias estimation: running mean of the gravity-compensated accelerations and the gyro rates.
const imu = { on: false, frozen: null, n: 0, sum: [0, 0, 0, 0, 0, 0] };
$('imu-start').addEventListener('click', () => {
  Object.assign(imu, { on: true, frozen: null, n: 0, sum: [0, 0, 0, 0, 0, 0] });
  $('imu-start').setAttribute('aria-pressed', 'true');
});
$('imu-freeze').addEventListener('click', () => {
  imu.on = false;
  imu.frozen = imu.n ? imu.sum.map((x) => x / imu.n) : null;
  $('imu-start').setAttribute('aria-pressed', 'false');
});

let lastKv = 0;
link.addEventListener('state', (e) => {
  const s = e.detail;
  const g = gnc(s);
  const est = g.estimate || {};
  const m = measured(s) || [NaN, NaN, NaN];
  const eta = est.eta || [NaN, NaN, NaN];
  tN.push(s.t, [m[0], eta[0], s.eta[0]]);
  tE.push(s.t, [m[1], eta[1], s.eta[1]]);
  tPsi.push(s.t, [m[2] * DEG, eta[2] * DEG, s.eta[2] * DEG]);
  const wf = s.eta_wf || [NaN, NaN];
  const ewf = est.eta_wf || [NaN, NaN];
  tWf.push(s.t, [wf[0], ewf[0], wf[1], ewf[1]]);
  const b = est.bias || [NaN, NaN, NaN];
  tBias.push(s.t, b);
  const i = s.sensors?.imu;
  if (imu.on && i && i.valid !== false) {
    const v = [...(i.accel_comp || i.accel), ...i.gyro];
    v.forEach((x, k) => { imu.sum[k] += x; });
    imu.n += 1;
  }
  const now = performance.now();
  if (now - lastKv < 250) return;
  lastKv = now;
  const o = g.observer || {};
  $('obs-kind').textContent = o.kind ? `observer ${o.kind}` : '';
  const pos = s.sensors?.position || {};
  kv($('obs-kv'), [
    ['mode', s.mode, ''],
    ['estimate valid', est.valid === undefined ? '—' : est.valid ? 'yes' : 'NO', ''],
    ['position reference', pos.valid === false ? 'LOST' : 'valid', isNum(pos.age) ? `age ${fmt(pos.age, 2, 's')}` : ''],
    ['dead reckoning', fmt(est.dead_reckoning_s, 1), 's'],
    ['error estimate − true LF', fmt(Math.hypot(eta[0] - s.eta[0], eta[1] - s.eta[1]), 4), 'm'],
    ['observer stable (Hurwitz)', o.hurwitz === undefined ? '—' : o.hurwitz ? 'yes' : 'NO', isNum(o.max_real) ? `max Re ${fmt(o.max_real, 4)}` : ''],
  ]);
  kv($('bias-kv'), [['b_X', fmt(b[0], 4), 'N'], ['b_Y', fmt(b[1], 4), 'N'], ['b_N', fmt(b[2], 5), 'N·m']]);
  const cur = imu.frozen || (imu.n ? imu.sum.map((x) => x / imu.n) : null);
  const f = s.sensors?.faults?.imu;
  const label = ['accel x', 'accel y', 'accel z', 'gyro p', 'gyro q', 'gyro r'];
  const units = ['m/s²', 'm/s²', 'm/s²', 'rad/s', 'rad/s', 'rad/s'];
  kv($('imu-kv'), [
    ['state', imu.on ? `estimating (${imu.n} samples)` : imu.frozen ? 'frozen' : 'idle', ''],
    ...label.map((l, k) => [`${l} bias`, cur ? fmt(cur[k], 5) : '—', units[k]]),
    ['injected IMU fault', f ? `${f.mode}${f.mode !== 'none' ? ` ${fmt(f.magnitude, 3)}` : ''}` : '—', ''],
  ]);
});

function kv(root, rows) {
  root.replaceChildren(...rows.flatMap(([k, v, u]) => [el('dt', { text: k }), el('dd', { text: String(v) }), el('dd', { class: 'unit', text: u })]));
}
