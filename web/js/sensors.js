// Sensors panel: each position reference, gyrocompass and anemometer with its status and its weight in the
// pool (gnc.references of the state frame, sim/dp/references.py), and the thrusters DP may use
// (gnc.thrusters). A click selects or deselects a sensor, or enables or disables a thruster for DP; the
// server answers, logs the command and the next frame shows the new status.

import { el, fmt } from './util.js';

const KINDS = [['position', 'Position'], ['heading', 'Heading'], ['wind', 'Wind']];
const THRUSTERS = [['port', 'Port'], ['starboard', 'Stbd'], ['bow', 'Bow']];
const STATUS_TEXT = {
  ok: 'in use', deselected: 'deselected', lost: 'lost', frozen: 'frozen', noisy: 'noisy', rejected: 'rejected',
};

export class SensorPanel {
  constructor(root, { link, errEl, badge, onProblem } = {}) {
    this.root = root;
    this.link = link;
    this.errEl = errEl;
    this.badge = badge;
    this.onProblem = onProblem;
    this.key = '';
    this.chips = {};
    this.thr = {};
  }

  // Rebuild the chips when the set of sensors changes (a new session), otherwise update them in place.
  build(refs) {
    this.root.textContent = '';
    this.chips = {};
    for (const [kind, title] of KINDS) {
      const list = refs[kind] || [];
      const row = el('div', { class: 'sensor-row' }, el('span', { class: 'sensor-kind', text: title }));
      for (const r of list) {
        const chip = el('button', { class: 'sensor-chip', 'data-sensor': r.name, 'aria-pressed': 'true',
          onclick: () => this.toggleSensor(r.name) });
        chip.append(el('span', { class: 'lbl', text: r.label }), el('span', { class: 'w num-out', text: '' }));
        row.append(chip);
        this.chips[r.name] = chip;
      }
      this.root.append(row);
    }
    const row = el('div', { class: 'sensor-row' }, el('span', { class: 'sensor-kind', text: 'DP thr.' }));
    this.thr = {};
    for (const [name, title] of THRUSTERS) {
      const b = el('button', { class: 'sensor-chip thr-dp', 'data-thruster': name, 'aria-pressed': 'true',
        onclick: () => this.toggleThruster(name) });
      b.append(el('span', { class: 'lbl', text: title }), el('span', { class: 'w', text: '' }));
      row.append(b);
      this.thr[name] = b;
    }
    this.root.append(row);
  }

  update(snap) {
    const g = snap?.gnc;
    if (!g || !g.references) return;
    const refs = g.references;
    const key = KINDS.map(([k]) => (refs[k] || []).map((r) => r.name).join(',')).join('|');
    if (key !== this.key) {
      this.build(refs);
      this.key = key;
    }
    this.refs = refs;
    let problems = 0;
    for (const [kind] of KINDS) {
      for (const r of refs[kind] || []) {
        const chip = this.chips[r.name];
        if (!chip) continue;
        chip.setAttribute('aria-pressed', String(r.selected));
        chip.dataset.status = r.status;
        chip.querySelector('.w').textContent = r.status === 'ok' ? fmt(100 * r.weight, 0, '%') : STATUS_TEXT[r.status] || r.status;
        chip.title = `${r.label} (${r.name}${r.kind ? `, ${r.kind}` : ''}): ${STATUS_TEXT[r.status] || r.status}` +
          `${r.detail ? ` — ${r.detail}` : ''}; weight ${fmt(100 * r.weight, 1, '%')}. Click to ${r.selected ? 'deselect' : 'select'}.`;
        if (r.selected && r.status !== 'ok') problems += 1;
      }
    }
    for (const t of g.thrusters || []) {
      const b = this.thr[t.name];
      if (!b) continue;
      b.setAttribute('aria-pressed', String(t.enabled));
      const status = !t.ready ? 'tripped' : t.fault || t.rudder_fault ? 'fault' : t.enabled ? 'ok' : 'deselected';
      b.dataset.status = status === 'tripped' || status === 'fault' ? 'rejected' : status;
      b.querySelector('.w').textContent = status === 'ok' ? 'DP' : status === 'deselected' ? 'off' : status;
      b.title = `${t.name} thruster: ${t.enabled ? 'enabled' : 'disabled'} for DP, ${t.ready ? 'ready' : 'tripped'}` +
        `${t.fault ? ` — ${t.fault} (${t.detail})` : ''}${t.rudder_fault ? ` — ${t.rudder_fault} (${t.rudder_detail})` : ''}. Click to ${t.enabled ? 'disable' : 'enable'}.`;
      if (status === 'tripped' || status === 'fault') problems += 1;
    }
    if (this.badge) {
      this.badge.hidden = problems === 0;
      this.badge.textContent = String(problems);
    }
    if (this.onProblem) this.onProblem(problems);
  }

  async toggleSensor(name) {
    const r = KINDS.flatMap(([k]) => this.refs?.[k] || []).find((x) => x.name === name);
    if (!r) return;
    await this.send('sensor', { name, selected: !r.selected });
  }

  async toggleThruster(name) {
    const b = this.thr[name];
    await this.send('thruster', { name, enabled: b.getAttribute('aria-pressed') !== 'true' });
  }

  async send(type, body) {
    try {
      await this.link.command(type, body);
      if (this.errEl) this.errEl.textContent = '';
    } catch (e) {
      if (this.errEl) this.errEl.textContent = `Refused: ${e.detail || e.message}`;
    }
  }
}

// Two tabs in one panel (Init set-points, Sensors): the operator's choice is kept for the session.
export function tabs(buttons) {
  const select = (btn) => {
    for (const b of buttons) {
      const on = b === btn;
      b.setAttribute('aria-selected', String(on));
      document.getElementById(b.getAttribute('aria-controls')).hidden = !on;
    }
  };
  for (const b of buttons) b.addEventListener('click', () => select(b));
  return select;
}
