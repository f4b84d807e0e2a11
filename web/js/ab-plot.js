// The A/B view's position plot: both runs of a twin at true scale, north up, their trails and the
// setpoint. Canvas 2D, drawn from one twin frame (run A at the top level, run B under "b"); the view
// re-centres only when something nears its edge, so the picture holds still while the vessels hold.

import { vessel } from './vessel.js';
import { cssVar, fitCanvas, isNum } from './util.js';

const TRAIL_S = 90;
// Lengths scale with the hull: k = L / 1.255 m (1 for Cybership II), Froude-style, so a supply vessel's
// 20 m sway step fills the view as Cybership II's 0.3 m does.
const k = () => (vessel()?.hull?.length ?? 1.255) / 1.255;
// Grid spacing near range/6 from 1-2-5 steps; every 5th line bold and labelled.
function gridStep(range) {
  const raw = range / 6;
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((v) => v >= raw);
}

export class TwinPlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.trails = { a: [], b: [] };
    this.centre = null;
    this.range = 0.6;          // m from the centre to the nearest edge
    this.frame = null;
    this.readColours();
    new ResizeObserver(() => this.resize()).observe(canvas);
    document.addEventListener('palette', () => { this.readColours(); this.draw(); });
  }

  readColours() {
    this.c = {};
    for (const k of ['fg', 'fg2', 'grid', 'line', 'setpoint', 'panel', 'ab-a', 'ab-b']) this.c[k] = cssVar(`--${k}`);
  }

  resize() {
    const size = fitCanvas(this.canvas);
    if (!size) return;
    this.ctx.setTransform(size.dpr, 0, 0, size.dpr, 0, 0);
    this.draw();
  }

  clear() {
    this.trails = { a: [], b: [] };
    this.centre = null;
    this.range = 0.6 * k();
  }

  update(frame) {
    this.frame = frame;
    const runs = { a: frame, b: frame.b };
    for (const k of ['a', 'b']) {
      const eta = runs[k]?.eta;
      if (!eta) continue;
      const tr = this.trails[k];
      if (tr.length && frame.t < tr[tr.length - 1][0]) tr.length = 0;       // a new twin
      if (!tr.length || frame.t - tr[tr.length - 1][0] >= 0.2) tr.push([frame.t, eta[0], eta[1]]);
      while (tr.length && tr[0][0] < frame.t - TRAIL_S) tr.shift();
    }
    this.fitView(runs);
  }

  fitView(runs) {
    const pts = [];
    for (const k of ['a', 'b']) if (runs[k]?.eta) pts.push(runs[k].eta);
    const sp = runs.a?.gnc?.setpoint;
    if (Array.isArray(sp) && runs.a?.mode !== 'standby') pts.push(sp);
    if (!pts.length) return;
    const ns = pts.map((p) => p[0]);
    const es = pts.map((p) => p[1]);
    const mid = [(Math.min(...ns) + Math.max(...ns)) / 2, (Math.min(...es) + Math.max(...es)) / 2];
    const need = Math.max(Math.max(...ns) - Math.min(...ns), Math.max(...es) - Math.min(...es)) / 2 + 0.8 * k();
    if (!this.centre) this.centre = mid;
    const off = Math.max(Math.abs(mid[0] - this.centre[0]), Math.abs(mid[1] - this.centre[1]));
    if (need > this.range || off + need > 1.25 * this.range || need < 0.5 * this.range) {
      this.centre = mid;
      this.range = Math.max(0.6 * k(), need * 1.15);
    }
  }

  // (north, east) → canvas pixels
  toXY(n, e) {
    const w = this.canvas.clientWidth;
    const h = this.canvas.clientHeight;
    const s = Math.min(w, h) / (2 * this.range);
    return [w / 2 + (e - this.centre[1]) * s, h / 2 - (n - this.centre[0]) * s, s];
  }

  draw() {
    const ctx = this.ctx;
    const w = this.canvas.clientWidth;
    const h = this.canvas.clientHeight;
    ctx.clearRect(0, 0, w, h);
    if (!this.frame || !this.centre) return;
    const c = this.c;
    const [, , s] = this.toXY(0, 0);
    // grid lines, every 5th bold; labelled in metres (every line once they are metres apart)
    const step = gridStep(this.range);
    const bold = 5 * step;
    const digits = Math.max(0, -Math.floor(Math.log10(bold) + 1e-9));
    const span = Math.max(w, h) / s / 2 + step;
    ctx.lineWidth = 1;
    ctx.font = '10px sans-serif';
    ctx.fillStyle = c.fg2;
    for (let k = Math.floor((this.centre[1] - span) / step); k <= Math.ceil((this.centre[1] + span) / step); k++) {
      const e = k * step;
      const [x] = this.toXY(0, e);
      const major = k % 5 === 0;
      ctx.strokeStyle = major ? c.line : c.grid;
      ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, h); ctx.stroke();
      if (major || step >= 1) ctx.fillText(`E ${e.toFixed(digits)}`, x + 2, h - 4);
    }
    for (let k = Math.floor((this.centre[0] - span) / step); k <= Math.ceil((this.centre[0] + span) / step); k++) {
      const n = k * step;
      const [, y] = this.toXY(n, 0);
      const major = k % 5 === 0;
      ctx.strokeStyle = major ? c.line : c.grid;
      ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(w, y); ctx.stroke();
      if (major || step >= 1) ctx.fillText(`N ${n.toFixed(digits)}`, 2, y - 2);
    }
    // setpoint
    const f = this.frame;
    const sp = f.gnc?.setpoint;
    if (Array.isArray(sp) && f.mode !== 'standby' && sp.every(isNum)) {
      const [x, y] = this.toXY(sp[0], sp[1]);
      ctx.strokeStyle = c.setpoint;
      ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(x, y, 7, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(x - 11, y); ctx.lineTo(x + 11, y); ctx.moveTo(x, y - 11); ctx.lineTo(x, y + 11); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(x, y);
      ctx.lineTo(x + 22 * Math.sin(sp[2]), y - 22 * Math.cos(sp[2])); ctx.stroke();
    }
    // trails and hulls: B first, A on top, A drawn as an outline so B shows through where they overlap
    for (const [k, col, fill] of [['b', c['ab-b'], true], ['a', c['ab-a'], false]]) {
      const tr = this.trails[k];
      ctx.strokeStyle = col;
      ctx.globalAlpha = 0.55;
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      tr.forEach(([, n, e], i) => { const [x, y] = this.toXY(n, e); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
      ctx.stroke();
      ctx.globalAlpha = 1;
      const eta = k === 'a' ? f.eta : f.b?.eta;
      const hull = vessel()?.outline;
      if (!eta || !hull) continue;
      const [cx, cy] = this.toXY(eta[0], eta[1]);
      const cs = Math.cos(eta[2]);
      const sn = Math.sin(eta[2]);
      ctx.beginPath();
      hull.forEach(([bx, by], i) => {
        const x = cx + (bx * sn + by * cs) * s;     // east = x sin ψ + y cos ψ
        const y = cy - (bx * cs - by * sn) * s;     // north = x cos ψ − y sin ψ
        if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      });
      ctx.closePath();
      if (fill) {
        ctx.globalAlpha = 0.35;
        ctx.fillStyle = col;
        ctx.fill();
        ctx.globalAlpha = 1;
      }
      ctx.strokeStyle = col;
      ctx.lineWidth = 2;
      ctx.stroke();
      ctx.fillStyle = col;
      ctx.font = 'bold 12px sans-serif';
      ctx.fillText(k.toUpperCase(), cx + 8, cy + (k === 'a' ? -8 : 16));
    }
  }
}
