// Small pure helpers shared by the pages: number formatting with units, angle wrapping, and tolerant
// readers for snapshot fields whose exact shape is owned by other parts (gnc{} from sim.modes).

export const DEG = 180 / Math.PI;
export const RAD = Math.PI / 180;

export function wrapPi(a) {
  return Math.atan2(Math.sin(a), Math.cos(a));
}

export function wrap360(deg) {
  const d = deg % 360;
  return d < 0 ? d + 360 : d;
}

export function isNum(x) {
  return typeof x === 'number' && Number.isFinite(x);
}

// Fixed decimals, a typographic minus, '—' for missing values; unit appended with a thin space.
export function fmt(x, digits = 2, unit = '') {
  if (!isNum(x)) return unit ? `—\u2009${unit}` : '—';
  let s = x.toFixed(digits);
  if (/^-0(\.0+)?$/.test(s)) s = s.slice(1);
  s = s.replace('-', '\u2212');
  return unit ? `${s}\u2009${unit}` : s;
}

export function fmtSigned(x, digits = 2, unit = '') {
  if (!isNum(x)) return fmt(x, digits, unit);
  const s = fmt(x, digits, unit);
  return x > 0 && Number(x.toFixed(digits)) !== 0 ? `+${s}` : s;
}

export function fmtHeading(rad) {
  return isNum(rad) ? `${wrap360(rad * DEG).toFixed(1).padStart(5, '0')}°` : '—°';
}

export function fmtTime(t) {
  if (!isNum(t)) return '—';
  const m = Math.floor(t / 60);
  const s = t - 60 * m;
  return `${String(m).padStart(2, '0')}:${s.toFixed(1).padStart(4, '0')}`;
}

// Parse what a person typed: accepts "1,5" as 1.5 and surrounding spaces; returns NaN otherwise.
export function parseNumber(text) {
  const s = String(text).trim().replace(',', '.');
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(s)) return NaN;
  return Number(s);
}

// A pose or vector that may arrive as [n, e, psi] or {north, east, heading|psi|heading_deg}.
export function vec3(v) {
  if (v == null) return null;
  if (Array.isArray(v)) return v.length >= 3 && v.slice(0, 3).every(isNum) ? v.slice(0, 3) : null;
  if (typeof v === 'object') {
    if (Array.isArray(v.eta)) return vec3(v.eta);
    const n = v.north ?? v.n ?? v.x;
    const e = v.east ?? v.e ?? v.y;
    let h = v.heading ?? v.psi;
    if (!isNum(h) && isNum(v.heading_deg)) h = v.heading_deg * RAD;
    if (isNum(n) && isNum(e) && isNum(h)) return [n, e, h];
  }
  return null;
}

export function gnc(snap) {
  return (snap && snap.gnc) || {};
}

export function estimate(snap) {
  return vec3(gnc(snap).estimate?.eta ?? gnc(snap).estimate);
}

export function setpoint(snap) {
  return vec3(gnc(snap).setpoint);
}

export function measured(snap) {
  const p = snap?.sensors?.position;
  const h = snap?.sensors?.heading;
  if (!p || !Array.isArray(p.value)) return null;
  return [p.value[0], p.value[1], isNum(h?.value) ? h.value : NaN];
}

export function tauCmd(snap) {
  const t = gnc(snap).tau_cmd;
  return Array.isArray(t) ? t : null;
}

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else if (k.startsWith('on')) node.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) node.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c != null) node.append(c);
  return node;
}

export function svg(tag, attrs = {}) {
  const node = document.createElementNS('http://www.w3.org/2000/svg', tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  return node;
}

// Read a CSS custom property (palette colour) from the document root.
export function cssVar(name) {
  return getComputedStyle(document.documentElement).getPropertyValue(name).trim();
}

// Size a canvas's backing store to its CSS box at the device pixel ratio; null while it has no size.
export function fitCanvas(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth;
  const h = canvas.clientHeight;
  if (!w || !h) return null;
  canvas.width = Math.round(w * dpr);
  canvas.height = Math.round(h * dpr);
  return { w, h, dpr };
}
