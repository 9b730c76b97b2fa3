// Nodus in the browser: a hash router over a few pages. Each page is a function that renders
// into <main> and may return a cleanup function, called when the route changes.

import { api, all, setCsrf, hasSession, describe, ApiError } from './api.js';
import { digitizerPage } from './digitizer.js';
import { reconstructionsSection, reconstructionPage } from './results.js';
import { calibratePage } from './calibrate.js';
import { newCameraForm, newTrialForm, recordingCell } from './setup.js';
import { el, clear, toast, crumbs, localTime, operatorName } from './ui.js';

// Uncaught errors and console errors are kept here as well as logged, so that a test (or a
// user reporting a problem) can read them: the app should never produce any.
window.nodusErrors = [];
window.addEventListener('error', (e) => window.nodusErrors.push(String(e.message || e)));
window.addEventListener('unhandledrejection', (e) => window.nodusErrors.push(String(e.reason)));
const consoleError = console.error.bind(console);
console.error = (...args) => { window.nodusErrors.push(args.map(String).join(' ')); consoleError(...args); };

let me = null;
let cleanup = null;

const routes = [
  [/^#\/login(?:\?next=(.*))?$/, loginPage],
  [/^#\/trials\/(\d+)$/, trialPage],
  [/^#\/trials\/(\d+)\/calibrate(?:\?.*)?$/, calibratePage],
  [/^#\/digitize\/(\d+)$/, digitizerPage],
  [/^#\/reconstructions\/(\d+)$/, reconstructionPage],
  [/^(?:#\/?)?$/, homePage],
];

async function route() {
  if (cleanup) { try { cleanup(); } catch (e) { console.warn(e); } cleanup = null; }
  const main = document.getElementById('main');
  main.className = '';
  clear(main);
  document.getElementById('save-state').textContent = '';
  const hash = location.hash || '#/';
  for (const [re, page] of routes) {
    const m = hash.match(re);
    if (!m) continue;
    if (page !== loginPage && !me) {
      // No session token in this browser: go to the login page without a 401 round trip.
      if (!hasSession()) { location.hash = `#/login?next=${encodeURIComponent(hash)}`; return; }
      try {
        me = (await api('GET', '/auth/me')).user;
      } catch (e) {
        if (e instanceof ApiError && e.status === 401) return; // api() moved us to #/login
        main.append(el('p', { class: 'error' }, describe(e)));
        return;
      }
    }
    showWho();
    try {
      cleanup = (await page(main, me, ...m.slice(1))) || null;
    } catch (e) {
      if (!(e instanceof ApiError && e.status === 401)) {
        main.append(el('p', { class: 'error' }, describe(e)));
      }
    }
    return;
  }
  main.append(el('p', {}, 'No such page. ', el('a', { href: '#/' }, 'Home')));
}

function showWho() {
  const who = document.getElementById('who');
  clear(who);
  if (!me) return;
  who.append(`${me.display_name || me.username} (${me.role}) `,
    el('button', { id: 'logout', onclick: logout }, 'Log out'));
}

async function logout() {
  try { await api('POST', '/auth/logout'); } catch (e) { console.warn(e); }
  setCsrf(null);
  me = null;
  location.hash = '#/login';
}

function loginPage(main, _me, next) {
  crumbs([]);
  const err = el('p', { class: 'error' });
  const user = el('input', { id: 'username', name: 'username', autocomplete: 'username', required: true });
  const pass = el('input', { id: 'password', name: 'password', type: 'password', autocomplete: 'current-password', required: true });
  const form = el('form', { class: 'login card' },
    el('h1', {}, 'Sign in to Nodus'),
    el('label', {}, 'User name', user),
    el('label', {}, 'Password', pass),
    el('button', { class: 'primary', type: 'submit', id: 'login' }, 'Sign in'), err);
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    err.textContent = '';
    try {
      const r = await api('POST', '/auth/login', { body: { username: user.value, password: pass.value } });
      setCsrf(r.csrf_token);
      me = r.user;
      location.hash = next ? decodeURIComponent(next) : '#/';
    } catch (e) {
      err.textContent = e instanceof ApiError && e.status === 401 ? 'Wrong user name or password.' : describe(e);
    }
  });
  main.append(form);
  user.focus();
}

/** Studies and trials with their state; the signed-in operator's own digitizations first. */
async function homePage(main, me) {
  crumbs([]);
  const [studies, trials] = await Promise.all([all('/studies'), all('/trials')]);
  const byStudy = new Map(studies.map((s) => [s.id, s]));
  const rows = await Promise.all(trials.map(async (t) => {
    const [digs, cals] = await Promise.all([
      all(`/trials/${t.id}/digitizations`).catch(() => []),
      api('GET', `/trials/${t.id}/calibrations?page_size=1`).catch(() => ({ count: 0 })),
    ]);
    const [recs, jobs] = await Promise.all([
      api('GET', `/trials/${t.id}/reconstructions?page_size=500`).catch(() => ({ results: [] })),
      api('GET', `/jobs?trial_id=${t.id}&state=running`).catch(() => ({ count: 0 })),
    ]);
    return { t, digs, calibrated: cals.count > 0, recs: recs.results, running: jobs.count };
  }));
  const mine = [];
  for (const r of rows) for (const d of r.digs) if (d.operator_id === me.id) mine.push({ d, t: r.t });
  main.append(el('h1', {}, 'Your digitizations'));
  if (!mine.length) main.append(el('p', { class: 'muted' }, 'None assigned to you yet: open a trial to start one.'));
  else {
    main.append(table(['Trial', 'State', 'Clicks', 'Updated', ''], mine
      .sort((a, b) => (a.d.state === 'completed') - (b.d.state === 'completed'))
      .map(({ d, t }) => [t.name, pill(d.state), d.points, localTime(d.updated_at),
        el('a', { href: `#/digitize/${d.id}`, class: 'digitize-link' }, d.state === 'completed' ? 'Open' : 'Digitize')])));
  }
  main.append(el('h2', {}, 'Trials'));
  main.append(table(['Study', 'Trial', 'Species', 'Frames', 'Calibrated', 'Digitizations', 'Reconstructions', 'Jobs running'], rows.map(({ t, digs, calibrated, recs, running }) => [
    byStudy.get(t.study_id)?.name ?? t.study_id,
    el('a', { href: `#/trials/${t.id}`, class: 'trial-link' }, t.name),
    t.species, t.frame_count, calibrated ? '✓' : '—',
    digs.length ? summarize(digs.map((d) => d.state.replace('_', ' '))) : 'none',
    recs.length ? summarize(recs.map((r) => (r.stale ? 'stale' : 'current'))) : 'none',
    running || '—',
  ])));
  if (me.role === 'admin') main.append(await newTrialForm());
}

/** `['new', 'new', 'completed']` → `'2 new, 1 completed'`. */
function summarize(words) {
  const m = new Map();
  for (const w of words) m.set(w, (m.get(w) || 0) + 1);
  return [...m].map(([k, v]) => `${v} ${k}`).join(', ');
}

/** One trial: cameras, calibrations, templates and every operator's digitization. */
async function trialPage(main, me, id) {
  const trial = await api('GET', `/trials/${id}`);
  crumbs([[trial.name, `#/trials/${id}`]]);
  const [cameras, cals, templates, digs] = await Promise.all([
    all(`/trials/${id}/cameras`), all(`/trials/${id}/calibrations`),
    all(`/trials/${id}/templates`), all(`/trials/${id}/digitizations`)]);
  main.append(el('h1', {}, trial.name),
    el('p', { class: 'muted' }, `${trial.species || 'species not set'} · ${trial.frame_count} frames at ${trial.frame_rate_hz} Hz · image convention ${trial.image_convention}`));
  const filmed = await api('GET', `/trials/${id}/recordings`);
  const recordings = cameras.map((c) => recordingCell(c, me, route,
    filmed.recordings.find((r) => r.camera_id === c.id) || null,
    filmed.uploads.find((u) => u.camera_id === c.id) || null));
  main.append(el('h2', {}, 'Cameras'), table(['Camera', 'Size (px)', 'Recording'],
    cameras.map((c, i) => [c.name, `${c.width_px} × ${c.height_px}`, recordings[i]])));
  if (me.role === 'admin') main.append(newCameraForm(id, route));
  main.append(el('h2', {}, 'Calibrations ', el('a', { href: `#/trials/${id}/calibrate`, id: 'calibrate-link', style: 'font-size: 13px; font-weight: 400' }, 'calibrate, import, report')), table(['Name', 'Source', 'Created', 'Mean residual (px)'], cals.map((c) => [
    c.name, c.source, localTime(c.created_at), c.report ? fmt(meanResidual(c.report)) : '—'])));
  main.append(el('h2', {}, 'Wing templates'), table(['Wing', 'Markers', 'Control vertices', 'Version'], templates.map((t) => [
    t.name, t.template.markers.length, t.template.vertices.length, t.version])));
  main.append(el('h2', {}, 'Digitizations'));
  const mineExists = digs.some((d) => d.operator_id === me.id);
  if (!mineExists && me.role !== 'viewer') {
    main.append(el('p', {}, el('button', {
      class: 'primary', id: 'start-digitization', onclick: async () => {
        try {
          const d = await api('POST', `/trials/${id}/digitizations`, { body: {} });
          location.hash = `#/digitize/${d.id}`;
        } catch (e) { toast(describe(e), true); }
      },
    }, 'Start my digitization')));
  }
  main.append(table(['Operator', 'State', 'Blind', 'Clicks', 'Version', 'Updated', ''], digs
    .sort((a, b) => (b.operator_id === me.id) - (a.operator_id === me.id))
    .map((d) => [operatorName(d.operator_id, d.operator_name, me), pill(d.state), d.blind ? 'yes' : '', d.points, d.version, localTime(d.updated_at),
      el('a', { href: `#/digitize/${d.id}` }, d.operator_id === me.id || me.role === 'admin' ? 'Digitize' : 'View')])));
  main.append(await reconstructionsSection(id, me, digs));
}

function meanResidual(report) {
  const cams = report.cameras || [];
  const v = cams.map((c) => c.dltdv_residual_px).filter((x) => typeof x === 'number');
  return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
}

function fmt(x, d = 3) { return typeof x === 'number' ? x.toFixed(d) : '—'; }

function pill(state) { return el('span', { class: `pill ${state}` }, state.replace('_', ' ')); }

function table(head, rows) {
  return el('table', { class: 'list' },
    el('thead', {}, el('tr', {}, ...head.map((h) => el('th', {}, h)))),
    el('tbody', {}, ...rows.map((r) => el('tr', {}, ...r.map((c) => el('td', {}, c ?? ''))))));
}

window.addEventListener('hashchange', route);
window.addEventListener('DOMContentLoaded', route);
