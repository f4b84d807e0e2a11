// Scrolling trends on uPlot (small and fast; a charting library rather than hand-drawn canvas).
// Each Trend keeps its own column buffers, samples at most every `every` seconds of sim time, and
// redraws only when `redraw()` is called (the pages call it a few times a second, so a 20 Hz stream
// never turns into 20 Hz chart work).

import uPlot from 'uplot';
import { cssVar } from './util.js';

export class Trend {
  // series: [{label, colour: '--s1', scale?: 'y'|'y2', dash?}], axes: {y: 'm', y2?: 'deg'};
  // span: the smallest y span per scale, so a flat trace shows as flat, not as magnified noise.
  constructor(root, { title, series, axes, window = 60, every = 0.1, span = { y: 0.1, y2: 1 } }) {
    this.span = span;
    this.root = root;
    this.title = title;
    this.series = series;
    this.axes = axes;
    this.window = window;
    this.every = every;
    this.cols = [[], ...series.map(() => [])];
    this.dirty = false;
    this.build();
    new ResizeObserver(() => this.fit()).observe(root);
    document.addEventListener('palette', () => this.build());
  }

  // Other series (another vessel's thrusters): the buffers start again.
  setSeries(series, axes = this.axes, span = this.span) {
    this.series = series;
    this.axes = axes;
    this.span = span;
    this.cols = [[], ...series.map(() => [])];
    this.build();
  }

  build() {
    if (this.plot) this.plot.destroy();
    const fg = cssVar('--fg2');
    const grid = cssVar('--grid');
    const axis = (scale, side, label) => ({
      scale, side, label, stroke: fg, size: 42, labelSize: 14, font: '10px sans-serif', labelFont: '10px sans-serif',
      grid: { show: side === 3, stroke: grid, width: 1 }, ticks: { stroke: grid, width: 1, size: 3 },
    });
    const axes = [
      { stroke: fg, grid: { stroke: grid, width: 1 }, ticks: { stroke: grid, width: 1, size: 3 }, size: 22, font: '10px sans-serif',
        values: (u, vals) => vals.map((v) => `${Math.round(v)}`) },
      axis('y', 3, this.axes.y),
    ];
    const scales = { x: { time: false, range: () => this.xRange() }, y: { auto: true, range: rangeWith(this.span.y ?? 0.1) } };
    if (this.axes.y2) {
      axes.push(axis('y2', 1, this.axes.y2));
      scales.y2 = { auto: true, range: rangeWith(this.span.y2 ?? 1) };
    }
    const w = Math.max(120, this.root.clientWidth);
    const h = Math.max(60, this.root.clientHeight - 22);
    this.plot = new uPlot({
      width: w, height: h, title: undefined, legend: { live: false }, cursor: { show: false }, pxAlign: 1,
      scales, axes,
      series: [{ label: 's' }, ...this.series.map((s) => ({
        label: s.label, stroke: cssVar(s.colour), width: 1.5, scale: s.scale || 'y', dash: s.dash, points: { show: false }, spanGaps: false,
      }))],
    }, this.cols, this.root);
  }

  fit() {
    if (!this.plot) return;
    const legend = this.root.querySelector('.u-legend');
    const h = Math.max(60, this.root.clientHeight - (legend ? legend.offsetHeight : 20));
    const w = Math.max(120, this.root.clientWidth);
    if (w !== this.plot.width || h !== this.plot.height) this.plot.setSize({ width: w, height: h });
  }

  xRange() {
    const x = this.cols[0];
    const t1 = x.length ? x[x.length - 1] : 0;
    return [Math.max(0, t1 - this.window), Math.max(this.window, t1)];
  }

  push(t, values) {
    const x = this.cols[0];
    if (x.length && t < x[x.length - 1]) this.clear();     // sim restarted
    if (x.length && t - x[x.length - 1] < this.every - 1e-9) return;
    x.push(t);
    values.forEach((v, i) => this.cols[i + 1].push(Number.isFinite(v) ? v : null));
    // drop what scrolled out of the longest window, in chunks so it stays cheap
    if (x.length > 200 && t - x[0] > this.window + 30) {
      const cut = x.findIndex((s) => s >= t - this.window - 1);
      for (const c of this.cols) c.splice(0, cut);
    }
    this.dirty = true;
  }

  clear() {
    for (const c of this.cols) c.length = 0;
    this.dirty = true;
  }

  setWindow(s) {
    this.window = s;
    this.dirty = true;
  }

  redraw() {
    if (!this.dirty || !this.plot) return;
    this.dirty = false;
    this.plot.setData(this.cols);
  }
}

// y range padded by 10 % and at least `minSpan` wide, centred on the data.
function rangeWith(minSpan) {
  return (u, min, max) => {
    if (min == null || max == null) return [-minSpan / 2, minSpan / 2];
    const span = Math.max((max - min) * 1.2, minSpan);
    const mid = (min + max) / 2;
    return [mid - span / 2, mid + span / 2];
  };
}
