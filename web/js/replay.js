// The replay view: the operator screen (index.html?replay=ID) fed by a recorded session's frames instead of
// the live stream. The frames are recomputed on the server from the seed and the recorded commands
// (GET /api/recordings/{id}/frames, server/recording.py), so they are the live run's, bit for bit.
// A bar at the bottom: play/pause, the time slider (seek), the speed (1-50x), and the debrief link.
//
// ReplayLink stands in for SessionLink (link.js): the same events ('state', 'status', 'session'), read-only.

import { ApiError, get } from './api.js';
import { bindLink, initPalette, message } from './chrome.js';
import { el, fmtTime } from './util.js';

export const SPEEDS = [1, 2, 5, 10, 20, 50];
const TICK_MS = 100;          // a frame shown every 100 ms of wall time
const CHUNK = 10;             // frames fetched at once (1 s of playing)

// The token that reads a recording: the session's own (this browser started it) or the instructor's.
export function recordingToken(id) {
  try {
    const own = JSON.parse(localStorage.getItem('dp.tokens') || '{}')[id];
    if (own) return own;
  } catch { /* private mode */ }
  try { return sessionStorage.getItem('dp.instructor'); } catch { return null; }
}

export class ReplayLink extends EventTarget {
  constructor(id) {
    super();
    this.id = id;
    this.token = null;
    this.connected = true;
    this.canControl = false;
    this.watchOnly = true;
    this.step = 0;
    this.lastStep = 0;
    this.dt = 0.02;
    this.speed = 1;
    this.playing = false;
    this.buffer = [];
    this.fetching = null;
    this.gen = 0;             // a seek makes frames of an older request stale
    this.lastSeekMs = null;
    this._timer = null;
  }

  get readToken() { return recordingToken(this.id); }

  async open() {
    this.info = await get(`/api/recordings/${encodeURIComponent(this.id)}`, { token: this.readToken, timeout: 10000 });
    this.lastStep = this.info.last_step;
    this.dt = this.info.dt;
    this.dispatchEvent(new CustomEvent('session', { detail: { id: this.id, scenario: this.info.scenario, seed: this.info.seed, renewed: false } }));
    this.dispatchEvent(new CustomEvent('status', { detail: { connected: true, text: 'replay' } }));
    const q = Number(new URLSearchParams(location.search).get('t'));
    await this.seek(Number.isFinite(q) && q > 0 ? Math.round(q / this.dt) : 0);
    return this.info;
  }

  send() { /* read-only */ }

  async command(type) { throw new ApiError(409, `${type}: a replay is read-only`); }

  _show(f) {
    this.step = f.step;
    this.dispatchEvent(new CustomEvent('state', { detail: f }));
    this.dispatchEvent(new CustomEvent('position', { detail: { step: f.step, t: f.t } }));
  }

  async seek(step) {
    step = Math.max(0, Math.min(this.lastStep, Math.round(step)));
    this.gen += 1;
    this.buffer = [];
    const t0 = performance.now();
    const f = await get(`/api/recordings/${encodeURIComponent(this.id)}/frame?step=${step}`, { token: this.readToken, timeout: 30000 });
    this.lastSeekMs = performance.now() - t0;
    this._show(f);
    return f;
  }

  stride() { return Math.max(1, Math.min(250, Math.round((this.speed * TICK_MS / 1000) / this.dt))); }

  async _fill() {
    if (this.fetching) return this.fetching;
    const gen = this.gen;
    const stride = this.stride();
    const from = (this.buffer.length ? this.buffer[this.buffer.length - 1].step : this.step) + stride;
    if (from > this.lastStep) return null;
    this.fetching = get(`/api/recordings/${encodeURIComponent(this.id)}/frames?step=${from}&count=${CHUNK}&stride=${stride}`,
      { token: this.readToken, timeout: 30000 })
      .then((r) => {
        this.lastStep = Math.max(this.lastStep, r.last_step);
        if (gen === this.gen) this.buffer.push(...r.frames);
      })
      .catch((e) => message(`Replay: ${e.detail || e}`, 'error'))
      .finally(() => { this.fetching = null; });
    return this.fetching;
  }

  play() {
    if (this.playing) return;
    this.playing = true;
    this._timer = setInterval(() => this._tick(), TICK_MS);
    this.dispatchEvent(new CustomEvent('play', { detail: true }));
  }

  pause() {
    this.playing = false;
    clearInterval(this._timer);
    this.dispatchEvent(new CustomEvent('play', { detail: false }));
  }

  setSpeed(s) {
    this.speed = s;
    this.gen += 1;            // frames of the old stride are dropped
    this.buffer = [];
  }

  _tick() {
    if (this.buffer.length < CHUNK / 2) this._fill();
    const f = this.buffer.shift();
    if (f) this._show(f);
    else if (this.step >= this.lastStep && !this.fetching) this.pause();
  }
}

// The bar under the operator screen.
export function replayBar(link) {
  const play = el('button', { id: 'rp-play', title: 'play / pause (space)', text: '▶ Play' });
  const slider = el('input', { id: 'rp-slider', type: 'range', min: '0', max: '0', step: '1', value: '0', 'aria-label': 'replay time' });
  const time = el('span', { id: 'rp-time', class: 'num-out', text: '—' });
  const speed = el('select', { id: 'rp-speed', 'aria-label': 'replay speed' },
    ...SPEEDS.map((s) => el('option', { value: String(s), text: `${s}×` })));
  const seekMs = el('span', { id: 'rp-seek', class: 'muted' });
  const debrief = el('a', { id: 'rp-debrief', href: `debrief.html?id=${encodeURIComponent(link.id)}`, text: 'Debrief ↗', target: '_blank', rel: 'noopener' });
  const bar = el('div', { id: 'replay-bar', class: 'replay-bar' },
    el('b', { text: 'REPLAY' }), play, slider, time, el('label', {}, 'speed ', speed), seekMs, debrief);
  document.body.append(bar);
  document.body.classList.add('replaying');
  const total = () => fmtTime(link.lastStep * link.dt);
  let dragging = false;
  link.addEventListener('position', (e) => {
    slider.max = String(link.lastStep);
    if (!dragging) slider.value = String(e.detail.step);
    time.textContent = `${fmtTime(e.detail.t)} / ${total()}`;
    if (link.lastSeekMs !== null) seekMs.textContent = `seek ${Math.round(link.lastSeekMs)} ms`;
  });
  link.addEventListener('play', (e) => { play.textContent = e.detail ? '❚❚ Pause' : '▶ Play'; });
  play.addEventListener('click', () => (link.playing ? link.pause() : link.play()));
  slider.addEventListener('input', () => { dragging = true; time.textContent = `${fmtTime(Number(slider.value) * link.dt)} / ${total()}`; });
  slider.addEventListener('change', async () => {
    dragging = false;
    try { await link.seek(Number(slider.value)); } catch (err) { message(`Replay: ${err.detail || err}`, 'error'); }
  });
  speed.addEventListener('change', () => link.setSpeed(Number(speed.value)));
  document.addEventListener('keydown', (e) => {
    if (e.key === ' ' && e.target === document.body) { e.preventDefault(); play.click(); }
  });
}

// index.html?replay=ID: the link, the page chrome and the bar; the recording opens at once.
export function bootReplay(id) {
  initPalette();
  const link = new ReplayLink(id);
  bindLink(link);
  replayBar(link);
  window.dpReplay = link;            // for tests and the browser console
  link.open().catch((e) => message(`Could not open the recording ${id}: ${e.detail || e}`, 'error', 0));
  return link;
}
