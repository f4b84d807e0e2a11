// Compass rose, north up (like the position plot): heading needle with a ship symbol, heading setpoint
// marker on the rim, rate-of-turn arc from the heading (operator screen, obc-compass conventions).

import { factor, showsFull } from './units.js';
import { DEG, fmt, fmtHeading, fmtSigned, isNum, setpoint, svg, wrapPi } from './util.js';

const ROT_DEG_PER_DEGS = 6;   // arc degrees per deg/s of turn, capped at 90°

export class Compass {
  constructor(root, readouts) {
    this.root = root;
    this.read = readouts;   // {hdg, set, rot, err} elements
    root.append(svg('circle', { r: 94, class: 'c-ring', fill: 'var(--panel2)', stroke: 'var(--line)' }));
    const ticks = svg('g', { stroke: 'var(--fg2)' });
    for (let d = 0; d < 360; d += 5) {
      const major = d % 30 === 0;
      const r0 = major ? 80 : d % 10 === 0 ? 85 : 89;
      const a = d / DEG;
      ticks.append(svg('line', { x1: r0 * Math.sin(a), y1: -r0 * Math.cos(a), x2: 94 * Math.sin(a), y2: -94 * Math.cos(a), 'stroke-width': major ? 1.5 : 0.8 }));
    }
    root.append(ticks);
    const labels = svg('g', { fill: 'var(--fg)', 'font-size': 12, 'text-anchor': 'middle', 'dominant-baseline': 'central' });
    for (let d = 0; d < 360; d += 30) {
      const a = d / DEG;
      const t = svg('text', { x: 68 * Math.sin(a), y: -68 * Math.cos(a), 'font-weight': d % 90 === 0 ? 700 : 400, 'font-size': d % 90 === 0 ? 13 : 10 });
      t.textContent = { 0: 'N', 90: 'E', 180: 'S', 270: 'W' }[d] ?? String(d / 10).padStart(2, '0');
      labels.append(t);
    }
    root.append(labels);
    this.rot = svg('path', { fill: 'none', stroke: 'var(--accent)', 'stroke-width': 5, 'stroke-linecap': 'round', opacity: 0.8 });
    root.append(this.rot);
    this.sp = svg('path', { d: 'M0,-94 L-7,-106 L7,-106 Z', fill: 'var(--setpoint)', transform: 'rotate(0)' });
    this.sp.setAttribute('d', 'M0,-80 L-8,-95 L8,-95 Z');
    root.append(this.sp);
    this.needle = svg('g', {});
    this.needle.append(svg('line', { x1: 0, y1: 20, x2: 0, y2: -78, stroke: 'var(--fg)', 'stroke-width': 2 }));
    // ship symbol to scale-ish: 1.255 x 0.29 m drawn 40 x 10 px
    this.needle.append(svg('path', { d: 'M0,-22 C4,-16 5,-10 5,-4 L5,18 L-5,18 L-5,-4 C-5,-10 -4,-16 0,-22 Z', fill: 'var(--vessel-fill)', stroke: 'var(--vessel)', 'stroke-width': 1.5 }));
    root.append(this.needle);
    this.root.append(svg('circle', { r: 2.5, fill: 'var(--fg)' }));
  }

  update(snap) {
    const psi = snap.eta[2];
    const r = snap.nu[2];
    const sp = setpoint(snap);
    const hdgDeg = psi * DEG;
    this.needle.setAttribute('transform', `rotate(${hdgDeg.toFixed(2)})`);
    if (sp && isNum(sp[2])) {
      this.sp.style.display = '';
      this.sp.setAttribute('transform', `rotate(${(sp[2] * DEG).toFixed(2)})`);
    } else this.sp.style.display = 'none';
    // rate-of-turn arc on radius 50 from the heading, clockwise for starboard turns
    const sweep = Math.max(-90, Math.min(90, r * DEG * ROT_DEG_PER_DEGS));
    if (Math.abs(sweep) > 0.5) {
      const a0 = psi;
      const a1 = psi + sweep / DEG;
      const R = 50;
      const p = (a) => `${(R * Math.sin(a)).toFixed(2)},${(-R * Math.cos(a)).toFixed(2)}`;
      this.rot.setAttribute('d', `M${p(a0)} A${R},${R} 0 0 ${sweep > 0 ? 1 : 0} ${p(a1)}`);
    } else this.rot.setAttribute('d', '');
    const rd = this.read;
    rd.hdg.textContent = fmtHeading(psi);
    rd.set.textContent = sp && isNum(sp[2]) ? fmtHeading(sp[2]) : '—';
    rd.rot.textContent = fmtSigned(r * DEG * factor('rate'), showsFull() ? 2 : 1, '°/s');   // full scale: ×1/√λ
    rd.err.textContent = sp && isNum(sp[2]) ? fmtSigned(wrapPi(psi - sp[2]) * DEG, 1, '°') : '—';
  }
}

export { fmt };
