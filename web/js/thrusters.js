// Thruster panel: one card per thruster of the vessel's layout (GET /api/vessel), in its order. Each card has
// the shaft speed (actual bar, commanded tick, as a fraction of its limit), thrust, power and utilisation,
// coloured amber above 60 % and red above 80 % (K-Pos force-balance colours), and by type: a propeller's
// rudder inside its ±δ_max sector with the commanded angle, a tunnel's direction of push, an azimuth's
// thrust direction with its commanded angle and forbidden zones. Full-scale vessels read in kN and kW.

import { factor, showsFull } from './units.js';
import { onVessel } from './vessel.js';
import { DEG, el, fmt, fmtSigned, svg } from './util.js';

// Until the vessel has arrived: Cybership II's three actuators.
const DEFAULT = [{ name: 'port', kind: 'main', rudder: true }, { name: 'starboard', kind: 'main', rudder: true },
  { name: 'bow', kind: 'tunnel', direction_deg: 90 }];
const TITLES = { port: 'Port', starboard: 'Stbd', bow: 'Bow' };
const R = 62;                 // rudder dial radius, hanging from its stock at (84, 12)
const dial = (d, r = R) => [84 + r * Math.sin(d / DEG), 12 + r * Math.cos(d / DEG)];
const AZ = { x: 86, y: 48, r: 38 };   // azimuth dial: ahead is up, starboard to the right
const azPoint = (deg, r = AZ.r) => [AZ.x + r * Math.sin(deg / DEG), AZ.y - r * Math.cos(deg / DEG)];

export function utilClass(u) {
  return u > 0.8 ? 'util-alarm' : u > 0.6 ? 'util-warn' : 'util-ok';
}

function utilColour(u) {
  return u > 0.8 ? 'var(--alarm)' : u > 0.6 ? 'var(--warn)' : 'var(--accent)';
}

function title(name) {
  return TITLES[name] || (name.charAt(0).toUpperCase() + name.slice(1)).replace(/_/g, ' ');
}

function sectorPath(from, to) {
  const [xa, ya] = azPoint(from);
  const [xb, yb] = azPoint(to);
  return `M${AZ.x},${AZ.y} L${xa},${ya} A${AZ.r},${AZ.r} 0 ${to - from > 180 ? 1 : 0} 1 ${xb},${yb} Z`;
}

export class ThrusterPanel {
  constructor(root, totalEl) {
    this.root = root;
    this.total = totalEl;
    this.full = false;       // full scale: kN, kW, kWh
    this.deltaMax = 90;      // rudder-angle limit [deg], the vessel's once GET /api/vessel has answered
    this.build(DEFAULT);
    onVessel((v) => this.setVessel(v));
  }

  build(units) {
    this.cards = {};
    this.k = {};             // utilisation per rev/s: 1 / ω_max (learnt from the stream until the vessel is known)
    this.keys = units.map((u) => u.name);
    this.root.replaceChildren();
    this.root.style.gridTemplateColumns = `repeat(${units.length}, minmax(0, 1fr))`;
    this.root.dataset.many = String(units.length > 3);
    for (const u of units) this.root.append(this.card(u));
  }

  card(u) {
    const key = u.name;
    const flag = el('span', { class: 'flag', hidden: true });
    const s = svg('svg', { viewBox: '0 0 140 96', preserveAspectRatio: 'xMidYMid meet', 'aria-label': `${title(key)} thruster` });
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
    const parts = { flag, bar, cmd, kind: u.kind };
    const dl = el('dl');
    const row = (label) => {
      const dd = el('dd', { text: '—', title: label });
      dl.append(el('dt', { text: label }), dd);
      return dd;
    };
    parts.n = row('shaft');
    parts.T = row('thrust');
    if (u.kind === 'main' && u.rudder) {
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
      parts.d = row('rudder');
    } else if (u.kind === 'azimuth') {
      // the unit seen from above: ahead up; its thrust direction and (dashed) commanded angle; forbidden zones red
      s.append(svg('circle', { cx: AZ.x, cy: AZ.y, r: AZ.r, fill: 'var(--panel)', stroke: 'var(--line)' }));
      for (const [from, to] of u.forbidden_zones_deg || []) {
        s.append(svg('path', { d: sectorPath(from, to), fill: 'var(--alarm)', opacity: 0.25, class: 'zone' }));
      }
      const ahead = svg('text', { x: AZ.x, y: 8, 'font-size': 8, fill: 'var(--fg2)', 'text-anchor': 'middle' });
      ahead.textContent = 'AHEAD';
      parts.acmd = svg('line', { x1: AZ.x, y1: AZ.y, x2: AZ.x, y2: AZ.y - AZ.r, stroke: 'var(--setpoint)', 'stroke-width': 1.5, 'stroke-dasharray': '3 2' });
      parts.az = svg('line', { x1: AZ.x, y1: AZ.y, x2: AZ.x, y2: AZ.y - AZ.r + 6, stroke: 'var(--accent)', 'stroke-width': 4, 'stroke-linecap': 'round', class: 'azimuth-arrow' });
      s.append(ahead, parts.acmd, parts.az, svg('circle', { cx: AZ.x, cy: AZ.y, r: 3, fill: 'var(--fg)' }));
      parts.a = row('angle');
    } else if (u.kind === 'tunnel') {
      // tunnel across the hull; the arrow shows which way it pushes
      s.append(svg('rect', { x: 36, y: 38, width: 96, height: 20, rx: 3, fill: 'var(--panel)', stroke: 'var(--line)', class: 'tunnel' }));
      const lp = svg('text', { x: 40, y: 76, 'font-size': 10, fill: 'var(--fg2)' });
      lp.textContent = 'PORT';
      const ls = svg('text', { x: 128, y: 76, 'font-size': 10, fill: 'var(--fg2)', 'text-anchor': 'end' });
      ls.textContent = 'STBD';
      parts.arrow = svg('path', { d: '', fill: 'var(--accent)' });
      s.append(lp, ls, parts.arrow, svg('line', { x1: 84, x2: 84, y1: 34, y2: 62, stroke: 'var(--fg2)' }));
      parts.dir = row('direction');
    }
    parts.P = row('power');
    parts.U = row('util.');
    const card = el('div', { class: 'thr', id: `thr-${key}`, 'data-kind': u.kind },
      el('h3', {}, el('span', { text: title(key) }), flag), s, dl);
    this.cards[key] = parts;
    return card;
  }

  // The layout, the rudder sectors ±δ_max, the shaft-speed scales and the units from the vessel.
  setVessel(v) {
    const names = v.actuators.map((a) => a.name);
    if (names.join() !== this.keys.join() || v.actuators.some((a) => this.cards[a.name]?.kind !== a.kind)) {
      this.build(v.actuators);
    }
    this.full = v.scale === 1;
    this.deltaMax = v.rudder ? v.rudder.delta_max_deg : 0;
    this.vesselKnown = true;
    const [xa, ya] = dial(-this.deltaMax);
    const [xb, yb] = dial(this.deltaMax);
    for (const a of v.actuators) {
      const p = this.cards[a.name];
      this.k[a.name] = 1 / a.omega_max;
      if (!p.sector) continue;
      p.sector.setAttribute('d', `M84,12 L${xa},${ya} A${R},${R} 0 0 0 ${xb},${yb} Z`);
      p.lp.setAttribute('x', xa - 4);
      p.lp.setAttribute('y', ya + 12);
      p.ls.setAttribute('x', xb + 4);
      p.ls.setAttribute('y', yb + 12);
    }
  }

  // kN and kW on a full-scale vessel and on a model shown at full scale (units.js: Froude-scaled)
  get kilo() { return this.full || showsFull(); }

  force(x) { return this.kilo ? fmt(x * factor('force') / 1e3, 1, 'kN') : fmt(x, 2, 'N'); }

  power(x) { return this.kilo ? fmt(x * factor('power') / 1e3, 0, 'kW') : fmt(x, 2, 'W'); }

  update(snap) {
    const acts = snap.actuators || {};
    for (const key of this.keys) {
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
      const ks = factor('shaft');
      p.n.textContent = `${fmt(a.omega * ks, this.kilo ? 2 : 1)}/${fmt(a.omega_cmd * ks, this.kilo ? 2 : 1)} rev/s`;
      p.n.title = 'actual / commanded shaft speed';
      p.T.textContent = this.force(a.thrust);
      if (p.rudder) {
        const dm = this.deltaMax;
        const d = Math.max(-dm, Math.min(dm, a.delta * DEG));
        const dc = Math.max(-dm, Math.min(dm, (a.delta_cmd ?? a.delta) * DEG));
        p.rudder.setAttribute('transform', `rotate(${(-d).toFixed(2)} 84 12)`);
        p.dcmd.setAttribute('transform', `rotate(${(-dc).toFixed(2)} 84 12)`);
        p.d.textContent = `${fmtSigned(a.delta * DEG, 1)}/${fmtSigned((a.delta_cmd ?? NaN) * DEG, 1)}°`;
        p.d.title = 'actual / commanded rudder angle';
      } else if (p.az) {
        const al = (a.alpha ?? 0) * DEG;
        const ac = (a.alpha_cmd ?? a.alpha ?? 0) * DEG;
        const len = 10 + (AZ.r - 10) * Math.min(1, u);
        const [x2, y2] = azPoint(a.omega >= 0 ? al : al + 180, len);
        p.az.setAttribute('x2', x2.toFixed(1));
        p.az.setAttribute('y2', y2.toFixed(1));
        p.az.setAttribute('stroke', utilColour(u));
        const [xc, yc] = azPoint(ac);
        p.acmd.setAttribute('x2', xc.toFixed(1));
        p.acmd.setAttribute('y2', yc.toFixed(1));
        p.a.textContent = `${fmtSigned(al, 0)}/${fmtSigned(ac, 0)}°`;
        p.a.title = 'actual / commanded thrust direction, clockwise from ahead';
      } else if (p.arrow) {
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
      p.P.textContent = this.power(a.power);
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
    this.total.textContent = this.kilo ? `total ${this.power(snap.power_total)} · ${fmt(e * factor('energy') / 3.6e6, 1, 'kWh')}`
      : `total ${fmt(snap.power_total, 2, 'W')} · ${fmt(e, 1, 'J')}`;
  }
}
