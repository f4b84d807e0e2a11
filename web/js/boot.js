// Page start-up shared by the operator screen and the engineering pages: palette, session link,
// scenario picker, and a session from the URL (or the picker when there is none). A server that is
// down at load time is waited for, with the "disconnected" banner up meanwhile.

import { get } from './api.js';
import { SessionLink, rememberSession, sessionFromUrl } from './link.js';
import { bindLink, initPalette, message, updateNav } from './chrome.js';
import { el } from './util.js';

export function boot({ rate = 20, picker = true } = {}) {
  initPalette();
  const link = new SessionLink({ rate });
  bindLink(link);
  link.addEventListener('session', (e) => rememberSession(e.detail.id));
  updateNav(new URLSearchParams(location.search).get('session'));
  const dlg = document.getElementById('picker');
  if (dlg) setupPicker(dlg, link);
  const openBtn = document.getElementById('pick-open');
  if (openBtn && dlg) openBtn.addEventListener('click', () => openPicker(dlg, link));

  (async () => {
    for (let attempt = 0; ; attempt++) {
      try {
        const ok = await sessionFromUrl(link);
        if (!ok && picker && dlg) openPicker(dlg, link);
        else if (!ok) message('No session: pick a scenario on the operator screen', 'warn', 0);
        return;
      } catch (e) {
        if (e.status === 404 || e.status === 422 || e.status === 400 || e.status === 429) {
          message(`Could not open the session: ${e.detail}`, 'error', 0);
          if (dlg) openPicker(dlg, link);
          return;
        }
        await new Promise((r) => setTimeout(r, Math.min(2000, 300 * (attempt + 1))));   // server not up yet
      }
    }
  })();
  return link;
}

function setupPicker(dlg, link) {
  dlg.querySelector('#pick-close').addEventListener('click', () => dlg.close());
}

async function openPicker(dlg, link) {
  const scen = dlg.querySelector('#pick-scenarios');
  const sess = dlg.querySelector('#pick-sessions');
  const err = dlg.querySelector('#pick-err');
  err.textContent = '';
  if (!dlg.open) dlg.showModal();
  try {
    const [scenarios, sessions] = await Promise.all([get('/api/scenarios'), get('/api/sessions')]);
    // Grouped by vessel, each group under its vessel's name. Invalid configuration files are listed too
    // (valid: false, with the reason): shown, not startable.
    const scenarioButton = (s) => el('button', {
      'data-scenario': s.name,
      onclick: async () => {
        const seed = Number.parseInt(dlg.querySelector('#pick-seed').value, 10);
        try {
          await link.start(s.name, Number.isFinite(seed) ? seed : 1);
          dlg.close();
        } catch (e) { err.textContent = e.detail || String(e); }
      },
    }, el('b', { text: s.name }), el('small', { text: s.description || '' }));
    const valid = scenarios.filter((s) => s.valid !== false);
    const vessels = [...new Set(valid.map((s) => s.vessel_name || ''))];
    const grouped = vessels.flatMap((v) => [el('h4', { class: 'pick-vessel', text: v || 'vessel' }),
      ...valid.filter((s) => (s.vessel_name || '') === v).map(scenarioButton)]);
    scen.replaceChildren(...grouped, ...scenarios.filter((s) => s.valid === false).map((s) => el('button', {
      disabled: true, title: s.error, 'data-invalid': s.name,
    }, el('b', { text: `${s.name} (invalid ${s.kind || 'scenario'} file)` }), el('small', { text: s.error || '' }))));
    sess.replaceChildren(...(sessions.length ? sessions.map((s) => el('button', {
      'data-session': s.id,
      onclick: async () => {
        try {
          await link.join(s.id);
          dlg.close();
        } catch (e) { err.textContent = e.detail || String(e); }
      },
    }, el('b', { text: `${s.scenario} · ${s.id}` }), el('small', { text: `t = ${Number(s.t || 0).toFixed(0)} s · ${s.mode} · ${s.clients ?? 0} watching` }))) : [el('span', { class: 'muted', text: 'none running' })]));
  } catch (e) {
    err.textContent = `Server: ${e.detail || e}`;
  }
}
