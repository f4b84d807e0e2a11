// Alarm list after bridge alert management (BAM, MSC.302(87)): categories alarm / warning / caution;
// a new alert is active-unacknowledged (flashing) until acknowledged; a cleared alert that was never
// acknowledged stays listed (rectified-unacknowledged) until it is. Alerts come from the DP system's
// own list (gnc.alarms) and from checks on the snapshot here (sensor validity, faults, saturation,
// deviation against the limits the operator set on the plot), de-duplicated by key.
// Acknowledgement is the server's (an "ack" command, recorded in the session's log): a click sends it
// (the 'ack' event), and the acknowledgements in the state frames (session.acks {key: {t, by}}) mark the
// alarms acknowledged on every console that watches the session, the instructor's too.

import { el, estimate, fmtTime, gnc, isNum, setpoint, DEG, wrapPi } from './util.js';
import { vessel } from './vessel.js';

const ORDER = { alarm: 0, warning: 1, caution: 2 };

function severity(s) {
  const v = String(s || '').toLowerCase();
  if (['alarm', 'critical', 'error', 'emergency', 'high'].includes(v)) return 'alarm';
  if (['caution', 'info', 'low', 'notice'].includes(v)) return 'caution';
  return 'warning';
}

// The DP system's alarms, in whatever reasonable shape it sends them.
function fromGnc(list) {
  const out = [];
  if (!list) return out;
  const items = Array.isArray(list) ? list : Object.entries(list).map(([k, v]) => (typeof v === 'object' ? { key: k, ...v } : { key: k, message: String(v), active: !!v }));
  for (const a of items) {
    if (typeof a === 'string') out.push({ key: `gnc:${a}`, sev: 'warning', text: a });
    else if (a && a.active !== false) {
      const key = a.key ?? a.code ?? a.id ?? a.name ?? a.message ?? a.text;
      out.push({ key: `gnc:${key}`, sev: severity(a.severity ?? a.level ?? a.category), text: a.message ?? a.text ?? String(key) });
    }
  }
  return out;
}

// Checks made here from the snapshot; limits in metres and degrees.
export function checks(snap, { warn, alarm, headingWarn = 5, headingAlarm = 10 }) {
  const out = [];
  const s = snap.sensors || {};
  if (s.position && s.position.valid === false) out.push({ key: 'pos-ref', sev: 'alarm', text: 'Position reference lost' });
  if (s.heading && s.heading.valid === false) out.push({ key: 'hdg-ref', sev: 'alarm', text: 'Heading reference lost' });
  if (s.imu && s.imu.valid === false) out.push({ key: 'imu', sev: 'warning', text: 'IMU signal lost' });
  for (const [name, f] of Object.entries(s.faults || {})) {
    if (f && f.mode && f.mode !== 'none') out.push({ key: `fault-${name}`, sev: 'caution', text: `Sensor fault injected: ${name} ${f.mode}` });
  }
  const sat = gnc(snap).saturated;
  for (const [i, [name, a]] of Object.entries(Object.entries(snap.actuators || {}))) {
    const label = { port: 'Port', starboard: 'Stbd', bow: 'Bow' }[name] || name;
    if (a.tripped) out.push({ key: `trip-${name}`, sev: 'alarm', text: `${label} thruster tripped` });
    if (a.rudder_stuck) out.push({ key: `stuck-${name}`, sev: 'alarm', text: `${label} rudder stuck` });
    if ((a.utilisation ?? 0) >= 0.98 || (Array.isArray(sat) && sat[i])) out.push({ key: `sat-${name}`, sev: 'warning', text: `${label} thruster at saturation` });
  }
  const mode = snap.mode || gnc(snap).mode;
  const sp = setpoint(snap);
  const est = estimate(snap) || snap.eta;
  if (sp && mode === 'auto_position') {
    const dev = Math.hypot(est[0] - sp[0], est[1] - sp[1]);
    if (dev > alarm) out.push({ key: 'pos-dev', sev: 'alarm', text: `Position deviation over ${alarm} m` });
    else if (dev > warn) out.push({ key: 'pos-dev', sev: 'warning', text: `Position deviation over ${warn} m` });
  }
  if (sp && isNum(sp[2]) && ['auto_position', 'auto_heading', 'joystick_heading'].includes(mode)) {
    const e = Math.abs(wrapPi(est[2] - sp[2])) * DEG;
    if (e > headingAlarm) out.push({ key: 'hdg-dev', sev: 'alarm', text: `Heading deviation over ${headingAlarm}°` });
    else if (e > headingWarn) out.push({ key: 'hdg-dev', sev: 'warning', text: `Heading deviation over ${headingWarn}°` });
  }
  const e2 = estimate(snap);
  // 0.5 m on the 1.255 m model; Froude-scaled with the hull's length (33 m on the 82.8 m supply vessel)
  const v = vessel();
  const div = v ? Number((0.5 * v.hull.length / 1.255).toPrecision(2)) : 0.5;
  if (e2 && Math.hypot(e2[0] - snap.eta[0], e2[1] - snap.eta[1]) > div) out.push({ key: 'obs-div', sev: 'warning', text: `Observer diverging: estimate > ${div} m from the vessel` });
  return out;
}

export class AlarmList extends EventTarget {
  constructor(root) {
    super();
    this.root = root;
    this.items = new Map();     // key -> {key, sev, text, t, active, acked}
    this.sig = null;
  }

  update(snap, limits, extra = []) {
    const now = snap ? snap.t : 0;
    const current = snap ? [...fromGnc(gnc(snap).alarms), ...checks(snap, limits), ...extra] : extra;
    const acks = (snap && snap.session && snap.session.acks) || {};
    const seen = new Set();
    for (const a of current) {
      if (seen.has(a.key)) continue;
      seen.add(a.key);
      const it = this.items.get(a.key);
      // First seen with an acknowledgement on the server: it was acknowledged before this page saw it.
      if (!it) this.items.set(a.key, { ...a, t: now, active: true, acked: !!acks[a.key], ack: acks[a.key] || null });
      else {
        if (!it.active) { it.active = true; it.acked = false; it.ack = null; it.t = now; }
        if (ORDER[a.sev] < ORDER[it.sev]) { it.acked = false; it.ack = null; it.t = now; }  // escalation: ack again
        it.sev = a.sev;
        it.text = a.text;
      }
    }
    for (const [key, ack] of Object.entries(acks)) {
      const it = this.items.get(key);
      if (it && ack.t >= it.t - 1e-6 && (!it.acked || !it.ack)) { it.acked = true; it.ack = ack; }
    }
    for (const it of this.items.values()) {
      if (!seen.has(it.key)) {
        it.active = false;
        if (it.acked) this.items.delete(it.key);
      }
    }
    this.render();
  }

  ack(key) {
    const it = this.items.get(key);
    if (!it) return;
    it.acked = true;
    this.dispatchEvent(new CustomEvent('ack', { detail: { key, text: it.text } }));
    if (!it.active) this.items.delete(key);
    this.render(true);
  }

  counts() {
    const list = [...this.items.values()].filter((a) => a.active);
    return { active: list.length, unacked: list.filter((a) => !a.acked).length, worst: this.sorted().find((a) => a.active)?.sev || null };
  }

  ackAll() {
    for (const k of [...this.items.keys()]) this.ack(k);
  }

  sorted() {
    return [...this.items.values()].sort((a, b) => (a.acked - b.acked) || (ORDER[a.sev] - ORDER[b.sev]) || (b.t - a.t));
  }

  // Rows are kept per key and updated in place, so a message whose text changes every frame (a count of
  // seconds) never replaces the row, and its Ack button stays clickable.
  render(force = false) {
    const list = this.sorted();
    const sig = list.map((a) => `${a.key}|${a.sev}|${a.active}|${a.acked}|${a.text}|${a.ack?.by}`).join(';');
    if (!force && sig === this.sig) return;
    this.sig = sig;
    const unacked = list.filter((a) => !a.acked);
    this.dispatchEvent(new CustomEvent('count', { detail: { unacked: unacked.length, worst: unacked[0]?.sev || null } }));
    if (!list.length) {
      this.rows = new Map();
      this.root.replaceChildren(el('div', { class: 'empty', text: 'No alarms' }));
      return;
    }
    if (!this.tbody || !this.root.contains(this.tbody)) {
      this.tbody = el('tbody');
      this.rows = new Map();
      this.root.replaceChildren(el('table', {}, this.tbody));
    }
    const keep = new Set(list.map((a) => a.key));
    for (const [k, tr] of this.rows) if (!keep.has(k)) { tr.remove(); this.rows.delete(k); }
    list.forEach((a, i) => {
      let tr = this.rows.get(a.key);
      if (!tr) {
        tr = el('tr', { 'data-key': a.key },
          el('td', { class: 't' }), el('td', { class: 'sev' }), el('td', { class: 'msg' }), el('td', { class: 'ack' }));
        this.rows.set(a.key, tr);
      }
      tr.dataset.sev = a.sev;
      tr.className = `${a.acked ? 'acked' : 'unacked'}${a.active ? '' : ' cleared'}`;
      const [t, sev, msg, ack] = tr.children;
      setText(t, fmtTime(a.t));
      setText(sev, a.sev.toUpperCase());
      setText(msg, a.active ? a.text : `${a.text} (cleared)`);
      const want = a.acked ? `ack${a.ack ? `|${a.ack.by}|${a.ack.t}` : ''}` : 'button';
      if (ack.dataset.kind !== want) {
        ack.dataset.kind = want;
        const who = a.ack ? `ack ${a.ack.by} ${fmtTime(a.ack.t)}` : 'ack';
        ack.replaceChildren(a.acked ? el('span', { class: 'muted', text: who, title: a.ack ? `acknowledged by the ${a.ack.by} at t = ${fmtTime(a.ack.t)}` : 'acknowledged' }) : el('button', { onclick: () => this.ack(a.key), title: 'acknowledge', text: 'Ack' }));
      }
      if (this.tbody.children[i] !== tr) this.tbody.insertBefore(tr, this.tbody.children[i] || null);
    });
  }
}

function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}
