// The header every page shares, rendered into the page's placeholder, which only says which page it is:
//   <header class="top" data-current="gains"></header>
// Title, navigation (the links carry the session along: chrome.js updateNav), the scenario picker
// button (operator screen), session label, mode, sim clock, alarm badge, connection lamp, palette
// buttons; then the "disconnected" banner and the message line. Loaded as the first module script,
// so the elements exist before any page script looks them up.

import { el } from './util.js';

const AB_TITLE = 'A/B twin: rudder-assisted allocation power savings';

// id, link, label, and what the page's header carries besides the common parts.
export const PAGES = [
  { id: 'operator', href: './', label: 'Operator', picker: true, alarms: true },
  { id: 'gains', href: 'gains.html', label: 'Gains', alarms: true },
  { id: 'allocation', href: 'allocation.html', label: 'Allocation', alarms: true },
  { id: 'observer', href: 'observer.html', label: 'Observer', alarms: true },
  { id: 'ab', href: 'ab.html', label: 'A/B', title: AB_TITLE },
  { id: 'instructor', href: 'instructor.html', label: 'Instructor', title: 'Instructor station: every session, environment, faults, exercises' },
];

export function renderHeader(root) {
  const here = PAGES.find((p) => p.id === root.dataset.current);
  if (!here) throw new Error(`header: data-current must be one of ${PAGES.map((p) => p.id).join(', ')}`);
  const nav = el('nav', {}, ...PAGES.map((p) => el('a', {
    'data-page': p.href, href: p.href, title: p.title, 'aria-current': p === here ? 'page' : null, text: p.label,
  })));
  const palette = el('span', { class: 'palette', role: 'group', 'aria-label': 'palette' },
    ...['day', 'dusk', 'night'].map((p) => el('button', { 'data-palette': p, text: p[0].toUpperCase() + p.slice(1) })));
  root.replaceChildren(...[
    el('span', { class: 'title', text: 'DP console' }),
    nav,
    here.picker ? el('button', { id: 'pick-open', title: 'Start or join a session', text: 'Scenario…' }) : null,
    el('span', { id: 'session-label', text: 'no session' }),
    el('span', { class: 'spacer' }),
    // model / full-scale units of a scale model's readouts (units.js; hidden for a full-scale vessel)
    here.picker ? el('span', { id: 'units', class: 'palette', role: 'group', 'aria-label': 'units', hidden: true },
      el('button', { 'data-units': 'model', text: 'Model' }), el('button', { 'data-units': 'full', text: 'Full scale' })) : null,
    el('span', { id: 'mode-label', class: 'muted' }),
    el('span', { id: 'clock', text: 't —' }),
    here.alarms ? el('span', { id: 'alarm-badge', title: 'unacknowledged alarms', text: '0' }) : null,
    el('span', { id: 'conn', 'data-state': 'down', text: 'DISCONNECTED' }),
    palette,
  ].filter(Boolean));
  root.after(el('div', { id: 'disconnected', text: 'DISCONNECTED from the server: reconnecting…' }),
    el('div', { id: 'message', hidden: true }));
}

const placeholder = document.querySelector('header.top[data-current]');
if (placeholder) renderHeader(placeholder);
