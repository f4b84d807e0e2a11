// Thruster panel: per actuator the shaft speed (actual bar, commanded tick, as fraction of its limit),
// thrust, rudder angle inside its ±δ_max sector with the commanded angle, the bow thruster's direction,
// power and utilisation, coloured amber above 60 % and red above 80 % (K-Pos force-balance colours).

import { onVessel } from './vessel.js';
import { DEG, el, fmt, fmtSigned, svg } from './util.js';

const NAMES = [['port', 'Port'], ['starboard', 'Stbd'], ['bow', 'Bow']];
const R = 62;                 // rudder dial radius, hanging from its stock at (84, 12)
const dial = (d, r = R) => [84 + r * Math.sin(d / DEG), 12 + r * Math.cos(d / DEG)];

export function utilClass(u) {
  return u > 0.8 ? 'util-alarm' : u > 0.6 ? 'util-warn' : 'util-ok';
}

function utilColour(u) {
  return u > 0.8 ? 'var(--alarm)' : u > 0.6 ? 'var(--warn)' : 'var(--accent)';
}

export class ThrusterPanel {
  constructor(root, totalEl) {
    this.total = totalEl;
    this.cards = {};
    this.k = {};             // utilisation per rev/s: 1 / ω_max of the vessel (learnt from the stream until then)
    this.deltaMax = 90;      // rudder-angle limit [deg], the vessel's once GET /api/vessel has answered
    for (const [key, title] of NAMES) {
      const flag = el('span', { class: 'flag', hidden: true });
      const s = svg('svg', { viewBox: '0 0 140 96', preserveAspectRatio: 'xMidYMid meet', 'aria-label': `${title} thruster` });
      // shaft-speed bar: zero in the middle, full scale ±ω_max
      s.append(svg('rect', { x: 4, y: 4, width: 16, height: 88, fill: 'var(--panel)', stroke: 'var(--line)' }));
      const bar = svg('rect', { x: 5, y: 48, width: 14, height: 0, fill: 'var(--accent)' });
      const cmd = svg('line', { x1: 0, x2: 24, y1: 48, y2: 48, stroke: 'var(--fg)', 'stroke-width': 2 });
      s.append(bar, cmd, svg('line', { x1: 4, x2: 20, y1: 48, y2: 48, stroke: 'var(--fg2)' }));
      for (const [y, t] of [[10, '+'], [90, '−']]) {
        const tx = svg('text', { x: 28, y, 'font-size': 10, fill: 'var(--fg2)' });
        tx.textContent = t;
        s.append(tx);
      }
      const parts = { flag, bar, cmd };
      if (key !== 'bow') {
        // rudder dial hanging from its stock at (84, 12); δ > 0 (lift to starboard) drawn to the right
        parts.sector = svg('path', { d: '', fill: 'var(--panel)', stroke: 'var(--line)' });
        s.append(parts.sector);
        for (const d of [-30, -15, 0, 15, 30]) {
          const [x1, y1] = dial(d);
          const [x2, y2] = dial(d, R - 6);
          s.append(svg('line', { x1, y1, x2, y2, stroke: 'var(--fg2)' }));
        }
        parts.lp = svg('text', { 'font-size': 9, fill: 'var(--fg2)', 'text-anchor': 'middle' });
        parts.lp.textContent = 'P';
        parts.ls = svg('text', { 'font-size': 9, fill: 'var(--fg2)', 'text-anchor': 'middle' });
        parts.ls.textContent = 'S';
        s.append(parts.lp, parts.ls);
        parts.dcmd = svg('line', { x1: 84, y1: 12, x2: 84, y2: 12 + R, stroke: 'var(--setpoint)', 'stroke-width': 1.5, 'stroke-dasharray': '3 2' });
        parts.rudder = svg('line', { x1: 84, y1: 12, x2: 84, y2: 12 + R - 8, stroke: 'var(--fg)', 'stroke-width': 4, 'stroke-linecap': 'round' });
        s.append(parts.dcmd, parts.rudder, svg('circle', { cx: 84, cy: 12, r: 3, fill: 'var(--fg)' }));
      } else {
        // tunnel across the hull; the arrow shows which way the bow is pushed
        s.append(svg('rect', { x: 36, y: 38, width: 96, height: 20, rx: 3, fill: 'var(--panel)', stroke: 'var(--line)' }));
        const lp = svg('text', { x: 40, y: 76, 'font-size': 10, fill: 'var(--fg2)' });
        lp.textContent = 'PORT';
        const ls = svg('text', { x: 128, y: 76, 'font-size': 10, fill: 'var(--fg2)', 'text-anchor': 'end' });
        ls.textContent = 'STBD';
        parts.arrow = svg('path', { d: '', fill: 'var(--accent)' });
        s.append(lp, ls, parts.arrow, svg('line', { x1: 84, x2: 84, y1: 34, y2: 62, stroke: 'var(--fg2)' }));
      }
      const dl = el('dl');
      const row = (label) => {
        const dd = el('dd', { text: '—' });
        dl.append(el('dt', { text: label }), dd);
        return dd;
      };
      parts.n = row('shaft');
      parts.T = row('thrust');
      if (key !== 'bow') parts.d = row('rudder');
      else parts.dir = row('direction');
      parts.P = row('power');
      parts.U = row('util.');
      const card = el('div', { class: 'thr', id: `thr-${key}` }, el('h3', {}, el('span', { text: title }), flag), s, dl);
      root.append(card);
      this.cards[key] = parts;
    }
    onVessel((v) => this.setVessel(v));
  }

  // The rudder sector ±δ_max and the shaft-speed scale from the vessel's limits.
  setVessel(v) {
    this.deltaMax = v.rudder.delta_max_deg;
    this.vesselKnown = true;
    const [xa, ya] = dial(-this.deltaMax);
    const [xb, yb] = dial(this.deltaMax);
    for (const [key] of NAMES) {
      const p = this.cards[key];
      const a = v.byName[key];
      if (a) this.k[key] = 1 / a.omega_max;
      if (!p.sector) continue;
      p.sector.setAttribute('d', `M84,12 L${xa},${ya} A${R},${R} 0 0 0 ${xb},${yb} Z`);
      p.lp.setAttribute('x', xa - 4);
      p.lp.setAttribute('y', ya + 12);
      p.ls.setAttribute('x', xb + 4);
      p.ls.setAttribute('y', yb + 12);
    }
  }

  update(snap) {
    const acts = snap.actuators || {};
    for (const [key] of NAMES) {
      const a = acts[key];
      const p = this.cards[key];
      if (!a) continue;
      const u = a.utilisation ?? 0;
      if (!this.vesselKnown && Math.abs(a.omega) > 1e-3 && u > 0) this.k[key] = u / Math.abs(a.omega);
      const k = this.k[key];
      const frac = Math.max(-1, Math.min(1, Math.sign(a.omega) * u));
      const h = 44 * Math.abs(frac);
      p.bar.setAttribute('y', frac >= 0 ? 48 - h : 48);
      p.bar.setAttribute('height', h);
      p.bar.setAttribute('fill', utilColour(u));
      const fc = k ? Math.max(-1, Math.min(1, a.omega_cmd * k)) : 0;
      p.cmd.setAttribute('y1', 48 - 44 * fc);
      p.cmd.setAttribute('y2', 48 - 44 * fc);
      p.n.textContent = `${fmt(a.omega, 1)}/${fmt(a.omega_cmd, 1)} rev/s`;
      p.n.title = 'actual / commanded shaft speed';
      p.T.textContent = fmt(a.thrust, 2, 'N');
      if (p.rudder) {
        const dm = this.deltaMax;
        const d = Math.max(-dm, Math.min(dm, a.delta * DEG));
        const dc = Math.max(-dm, Math.min(dm, (a.delta_cmd ?? a.delta) * DEG));
        p.rudder.setAttribute('transform', `rotate(${(-d).toFixed(2)} 84 12)`);
        p.dcmd.setAttribute('transform', `rotate(${(-dc).toFixed(2)} 84 12)`);
        p.d.textContent = `${fmtSigned(a.delta * DEG, 1)}/${fmtSigned((a.delta_cmd ?? NaN) * DEG, 1)}°`;
        p.d.title = 'actual / commanded rudder angle';
      } else {
        const fy = a.force ? a.force[1] : Math.sign(a.omega) * a.thrust;
        const len = 44 * Math.min(1, u);
        const sgn = fy >= 0 ? 1 : -1;
        if (len > 2) {
          const x1 = 84 + sgn * len;
          p.arrow.setAttribute('d', `M84,44 L${x1 - sgn * 8},44 L${x1 - sgn * 8},39 L${x1},48 L${x1 - sgn * 8},57 L${x1 - sgn * 8},52 L84,52 Z`);
        } else p.arrow.setAttribute('d', '');
        p.arrow.setAttribute('fill', utilColour(u));
        p.dir.textContent = len > 2 ? (fy >= 0 ? 'to stbd →' : '← to port') : '—';
      }
      p.P.textContent = fmt(a.power, 2, 'W');
      p.U.textContent = fmt(100 * u, 0, '%');
      p.U.className = utilClass(u);
      // the plant's own flags, then what the DP system knows (gnc.thrusters: disabled, a fault found)
      const dp = (snap.gnc?.thrusters || []).find((t) => t.name === key);
      const flag = a.tripped ? 'TRIP' : a.rudder_stuck ? 'RUDDER STUCK' : dp?.fault || dp?.rudder_fault ? 'FAULT'
        : dp && !dp.enabled ? 'DP OFF' : '';
      p.flag.hidden = !flag;
      p.flag.textContent = flag;
    }
    const e = snap.energy?.total;
    this.total.textContent = `total ${fmt(snap.power_total, 2, 'W')} · ${fmt(e, 1, 'J')}`;
  }
}
