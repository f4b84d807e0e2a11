// The joystick: surge/sway pad and yaw strip driven by pointer (mouse, touch, pen), keyboard
// (arrows/WASD surge-sway, Q/E yaw, space = zero) and a real gamepad (Gamepad API). Every source
// springs back to zero when released. Values are in [-1, 1] per axis (the server scales them to
// the thrust capacity). Sources are combined per axis: pointer, then keys, then gamepad.

const KEY_RATE = 1.5;       // 1/s: a held key drives its axis to full in ~0.7 s
const DEADZONE = 0.12;      // gamepad stick dead zone

const KEYS = {
  ArrowUp: [0, 1], KeyW: [0, 1], ArrowDown: [0, -1], KeyS: [0, -1],
  ArrowRight: [1, 1], KeyD: [1, 1], ArrowLeft: [1, -1], KeyA: [1, -1],
  KeyE: [2, 1], KeyQ: [2, -1],
};

const clamp = (x) => Math.max(-1, Math.min(1, x));

function typing(target) {
  const t = target && target.tagName;
  return t === 'INPUT' || t === 'SELECT' || t === 'TEXTAREA' || (target && target.isContentEditable);
}

export class Joystick extends EventTarget {
  constructor(pad, yawStrip) {
    super();
    this.pad = pad;
    this.yawStrip = yawStrip;
    this.pointer = [null, null, null];     // per axis, null = not held
    this.keys = [0, 0, 0];                 // ramped key values
    this.held = new Set();
    this.pad_ = [0, 0, 0];                 // gamepad
    this.value = [0, 0, 0];
    this.source = '—';
    this._last = performance.now();
    this._bindPad();
    this._bindYaw();
    this._bindKeys();
    const loop = () => {
      this.tick();
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
    // rAF stops in hidden tabs; a slow timer still releases keys and the gamepad there
    setInterval(() => { if (document.hidden) this.tick(); }, 100);
  }

  _bindPad() {
    const p = this.pad;
    const set = (ev) => {
      const r = p.getBoundingClientRect();
      const x = clamp(((ev.clientX - r.left) / r.width - 0.5) * 2);
      const y = clamp(-((ev.clientY - r.top) / r.height - 0.5) * 2);
      const m = Math.hypot(x, y);
      const s = m > 1 ? 1 / m : 1;
      this.pointer[0] = y * s;    // up = surge ahead
      this.pointer[1] = x * s;    // right = sway to starboard
    };
    p.addEventListener('pointerdown', (ev) => {
      p.setPointerCapture(ev.pointerId);
      p.focus();
      set(ev);
      ev.preventDefault();
    });
    p.addEventListener('pointermove', (ev) => { if (p.hasPointerCapture(ev.pointerId)) set(ev); });
    const release = () => { this.pointer[0] = null; this.pointer[1] = null; };
    p.addEventListener('pointerup', release);
    p.addEventListener('pointercancel', release);
    p.addEventListener('lostpointercapture', release);
  }

  _bindYaw() {
    const p = this.yawStrip;
    const set = (ev) => {
      const r = p.getBoundingClientRect();
      this.pointer[2] = clamp(((ev.clientX - r.left) / r.width - 0.5) * 2);
    };
    p.addEventListener('pointerdown', (ev) => {
      p.setPointerCapture(ev.pointerId);
      set(ev);
      ev.preventDefault();
    });
    p.addEventListener('pointermove', (ev) => { if (p.hasPointerCapture(ev.pointerId)) set(ev); });
    const release = () => { this.pointer[2] = null; };
    p.addEventListener('pointerup', release);
    p.addEventListener('pointercancel', release);
    p.addEventListener('lostpointercapture', release);
  }

  _bindKeys() {
    window.addEventListener('keydown', (ev) => {
      if (typing(ev.target) || ev.ctrlKey || ev.metaKey || ev.altKey || document.querySelector('dialog[open]')) return;
      if (ev.code === 'Space') {
        this.zero();
        ev.preventDefault();
        return;
      }
      if (KEYS[ev.code]) {
        this.held.add(ev.code);
        ev.preventDefault();
      }
    });
    window.addEventListener('keyup', (ev) => {
      if (this.held.delete(ev.code)) {
        const [axis] = KEYS[ev.code];
        if (![...this.held].some((k) => KEYS[k][0] === axis)) this.keys[axis] = 0;   // spring back
      }
    });
    window.addEventListener('blur', () => { this.held.clear(); this.keys = [0, 0, 0]; });
  }

  zero() {
    this.held.clear();
    this.keys = [0, 0, 0];
    this.pointer = [null, null, null];
    this.tick(true);
  }

  _readGamepad() {
    const pads = navigator.getGamepads ? navigator.getGamepads() : [];
    for (const gp of pads) {
      if (!gp || !gp.connected || gp.axes.length < 2) continue;
      const dz = (v) => (Math.abs(v) < DEADZONE ? 0 : (v - Math.sign(v) * DEADZONE) / (1 - DEADZONE));
      // left stick: x = sway, y = surge (up is negative on gamepads); right stick x = yaw
      this.pad_ = [clamp(-dz(gp.axes[1])), clamp(dz(gp.axes[0])), clamp(dz(gp.axes[2] ?? 0))];
      if (gp.buttons[0]?.pressed) this.zero();
      return;
    }
    this.pad_ = [0, 0, 0];
  }

  tick(force = false) {
    const now = performance.now();
    const dt = Math.min(0.1, (now - this._last) / 1000);
    this._last = now;
    for (const code of this.held) {
      const [axis, sign] = KEYS[code];
      this.keys[axis] = clamp(this.keys[axis] + sign * KEY_RATE * dt);
    }
    this._readGamepad();
    const v = [0, 0, 0];
    let src = '—';
    for (let i = 0; i < 3; i++) {
      if (this.pointer[i] !== null) { v[i] = this.pointer[i]; src = 'pointer'; }
      else if (this.keys[i] !== 0) { v[i] = this.keys[i]; src = src === 'pointer' ? src : 'keys'; }
      else if (this.pad_[i] !== 0) { v[i] = this.pad_[i]; src = src === '—' ? 'gamepad' : src; }
    }
    const q = v.map((x) => Math.round(x * 100) / 100);
    const changed = force || q.some((x, i) => x !== this.value[i]);
    this.value = q;
    this.source = src;
    if (changed) {
      this._render();
      this.dispatchEvent(new CustomEvent('change', { detail: q }));
    }
  }

  _render() {
    const [x, y, n] = this.value;
    const knob = this.pad.querySelector('.joy-knob');
    knob.style.left = `${50 + 50 * y}%`;
    knob.style.top = `${50 - 50 * x}%`;
    this.yawStrip.querySelector('.joy-knob').style.left = `${50 + 50 * n}%`;
  }
}
