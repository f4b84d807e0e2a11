// The thesis' Ch. 7 run from the browser: POST /api/thesis-run starts it on the server (a background
// process, faster than real time), the page polls its progress, then shows the plot (the CLI's
// --plot), the ratio table next to the thesis' printed figures and the reference simulation's, and
// download links (PNG, CSV, JSON). The numbers are the CLI's: the same function runs.

import { get, post } from './api.js';
import { el, fmt } from './util.js';

const $ = (id) => document.getElementById(id);
const KEYS = ['peak_main', 'peak_main_sum', 'energy_main', 'peak_bow', 'energy_bow'];
const THESIS_32 = { peak_main: '15 %', peak_bow: '≈ 50 %' };

export class ThesisPanel {
  constructor() {
    this.job = null;
    this.button = $('thesis-run');
    this.button.addEventListener('click', () => this.start());
  }

  setProgress(f, text) {
    const bar = $('thesis-progress');
    const pct = Math.round(100 * Math.max(0, Math.min(1, f)));
    bar.querySelector('span').style.width = `${pct}%`;
    bar.querySelector('b').textContent = text ?? `${pct} %`;
    bar.setAttribute('aria-valuenow', String(pct));
  }

  async start() {
    $('thesis-err').textContent = '';
    this.button.disabled = true;
    this.setProgress(0, 'starting…');
    let job;
    try {
      job = await post('/api/thesis-run', { alpha_max: [0, 10, 20, 32], seed: 1, duration: 60 });
    } catch (e) {
      $('thesis-err').textContent = `Thesis run: ${e.detail || e.message}`;
      this.button.disabled = false;
      return;
    }
    this.job = job.id;
    $('thesis-cmd').textContent = `same as: ${job.command}`;
    const t0 = performance.now();
    for (;;) {
      await new Promise((r) => setTimeout(r, 250));
      let st;
      try {
        st = await get(`/api/thesis-run/${encodeURIComponent(job.id)}`);
      } catch (e) {
        if (e.status === 404) { $('thesis-err').textContent = 'Thesis run: the server forgot the job (restarted?)'; break; }
        continue;       // the server is busy or restarting: keep polling
      }
      if (st.status === 'running') {
        this.setProgress(st.progress, `${Math.round(100 * st.progress)} % · ${st.elapsed_s.toFixed(1)} s`);
        continue;
      }
      if (st.status === 'done') {
        this.setProgress(1, `done in ${st.elapsed_s.toFixed(1)} s`);
        this.show(st);
      } else {
        $('thesis-err').textContent = `Thesis run failed: ${st.error}`;
        this.setProgress(0, 'failed');
      }
      break;
    }
    this.button.disabled = false;
    this.button.textContent = 'Run again';
    return performance.now() - t0;
  }

  show(st) {
    const rat = st.result.ratios_to_alpha0;
    const body = $('thesis-table').querySelector('tbody');
    const rows = [el('tr', { 'data-alpha': '0' }, el('td', { text: '0°' }),
      ...KEYS.map(() => el('td', { class: 'muted', text: '1' })))];
    for (const run of st.result.runs) {
      const a = run.alpha_max_deg;
      const key = String(a);
      if (!rat[key]) continue;
      const ref = st.ref_sim[key];
      rows.push(el('tr', { 'data-alpha': key }, el('td', { text: `${a}°` }), ...KEYS.map((k) => el('td', { 'data-key': k },
        el('b', { text: fmt(rat[key][k], 3) }),
        ref ? el('span', { class: 'ref', text: ` ${fmt(ref[k], 3)}` }) : null))));
    }
    rows.push(el('tr', { class: 'thesis-row' }, el('td', { text: 'thesis 32°' }),
      ...KEYS.map((k) => el('td', { text: THESIS_32[k] || '–' }))));
    body.replaceChildren(...rows);
    $('thesis-table').hidden = false;
    const img = $('thesis-plot');
    img.src = `${st.links['plot.png']}?t=${Date.now()}`;
    img.hidden = false;
    $('thesis-png').href = st.links['plot.png'];
    $('thesis-csv').href = st.links['data.csv'];
    $('thesis-json').href = st.links['result.json'];
    $('thesis-downloads').hidden = false;
    const checks = st.result.acceptance || [];
    $('thesis-checks').replaceChildren(el('b', { text: `acceptance (Ch. 7 criteria): ${checks.filter((c) => c.pass).length}/${checks.length} pass` }),
      ...checks.map((c) => el('div', { class: c.pass ? 'ok-text' : 'err', text: `${c.pass ? '✓' : '✗'} ${c.check}${c.value ? `: ${c.value}` : ''}` })));
    window.thesisResult = st;    // for tests
  }
}
