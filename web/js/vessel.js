// The vessel the console draws: hull size, actuator positions and limits from GET /api/vessel (the
// scenario's config/vessels/*.toml), fetched when a session starts (chrome.js bindLink). Drawing code
// asks vessel() for it (null until it has arrived) or registers with onVessel(fn).

import { get } from './api.js';

let current = null;
let loadedFor = null;
const listeners = new Set();

export function vessel() { return current; }

export function onVessel(fn) {
  listeners.add(fn);
  if (current) fn(current);
}

export async function loadVessel(scenario) {
  if (current && loadedFor === (scenario || '')) return current;
  const v = await get(`/api/vessel${scenario ? `?scenario=${encodeURIComponent(scenario)}` : ''}`);
  v.outline = outline(v.hull.length, v.hull.beam);
  v.byName = Object.fromEntries(v.actuators.map((a) => [a.name, a]));
  current = v;
  loadedFor = scenario || '';
  for (const fn of listeners) fn(v);
  return v;
}

// Hull outline in body axes (x forward, y starboard) [m]: square transom, parallel body, bow taper.
export function outline(length, beam) {
  const L = length / 2;
  const B = beam / 2;
  const shoulder = 0.096 * length;         // where the bow taper begins, forward of midships
  const pts = [[-L, -B * 0.82], [-L + 0.032 * length, -B], [shoulder, -B]];
  const n = 8;
  for (let i = 1; i <= n; i++) {
    const s = i / n;                       // 0 at the shoulder, 1 at the stem
    pts.push([shoulder + (L - shoulder) * s, -B * Math.sqrt(1 - s * s)]);
  }
  const port = pts.slice();
  const stbd = port.slice(0, -1).reverse().map(([x, y]) => [x, -y]);
  return port.concat(stbd);
}
