// Reconstructions: start one (POST /digitizations/{id}/reconstructions → 202 + job), follow its
// progress live (GET /jobs/{id}/events, Server-Sent Events), and show what it made: the
// metric figures, downloads and the 3D viewer.

import { api, all, describe } from './api.js';
import { el, toast, crumbs, localTime, operatorName } from './ui.js';
import { WingViewer } from './viewer3d.js';

/** A progress bar that follows a job through its SSE stream until it ends. */
export function jobProgress(job, onDone) {
  const bar = el('progress', { max: 1, value: job.progress || 0, class: 'job-progress', 'data-job': job.id });
  const label = el('span', { class: 'muted job-message' }, job.message || job.state);
  const box = el('span', { class: 'job' }, bar, ' ', label);
  const terminal = (s) => ['succeeded', 'failed', 'cancelled'].includes(s);
  const show = (j) => {
    bar.value = j.progress || 0;
    label.textContent = j.state === 'failed' ? `failed: ${j.error || j.message}` : `${j.state}: ${j.message || ''}`;
    box.dataset.state = j.state;
    if (terminal(j.state)) { if (source) source.close(); if (onDone) onDone(j); }
  };
  let source = null;
  if (!terminal(job.state)) {
    source = new EventSource(`/api/v1/jobs/${job.id}/events`);
    source.addEventListener('job', (e) => show(JSON.parse(e.data)));
    source.onerror = async () => {
      // The stream ended or broke: read the job once, and reconnect only if it still runs.
      source.close();
      try {
        const j = await api('GET', `/jobs/${job.id}`);
        show(j);
        if (!terminal(j.state)) setTimeout(() => { box.replaceWith(jobProgress(j, onDone)); }, 1000);
      } catch (err) { label.textContent = describe(err); }
    };
  } else {
    show(job);
  }
  return box;
}

/** A reconstruction's fit verdict: sufficient or insufficient (why), and its warnings. */
function verdict(r) {
  const out = [r.insufficient
    ? el('span', { class: 'pill failed insufficient', title: r.insufficient_reasons.join('; ') }, 'insufficient')
    : el('span', { class: 'pill succeeded' }, 'sufficient')];
  if (r.warnings?.length) out.push(' ', el('span', { class: 'pill in_progress warning', title: r.warnings.join('; ') }, `⚠ ${r.warnings.length}`));
  return el('span', {}, ...out);
}

/** Starts (or finds, with unchanged inputs) the reconstruction of a digitization. */
export async function reconstruct(digitizationId) {
  return api('POST', `/digitizations/${digitizationId}/reconstructions`, { body: {} });
}

/** The trial page's "Reconstructions" section. */
export async function reconstructionsSection(trialId, me, digs) {
  const section = el('div', { id: 'reconstructions' });
  const recs = await all(`/trials/${trialId}/reconstructions`).catch(() => []);
  const running = await all(`/jobs?trial_id=${trialId}`).catch(() => []);
  const byDig = new Map();
  const nameOf = new Map(digs.map((d) => [d.operator_id, d.operator_name]));
  for (const r of recs) if (!byDig.has(r.digitization_id) || byDig.get(r.digitization_id).id < r.id) byDig.set(r.digitization_id, r);
  section.append(el('h2', {}, 'Reconstructions'));
  const rows = digs.map((d) => {
    const r = byDig.get(d.id);
    const job = running.find((j) => j.kind === 'reconstruct' && j.payload?.digitization_id === d.id && !['succeeded', 'failed', 'cancelled'].includes(j.state));
    const cell = el('span', {});
    const canRun = me.role === 'admin' || (me.role === 'operator' && d.operator_id === me.id);
    const start = el('button', {
      class: 'reconstruct', 'data-digitization': d.id, disabled: !canRun || d.points === 0,
      title: d.points === 0 ? 'no clicks yet' : canRun ? 'triangulate, fit every wing and frame, measure' : 'only its operator or an admin can',
      onclick: async () => {
        try {
          const j = await reconstruct(d.id);
          cell.replaceChildren(jobProgress(j, (done) => { if (done.state === 'succeeded') location.hash = `#/reconstructions/${done.result.reconstruction_id}`; }));
        } catch (e) { toast(describe(e), true); }
      },
    }, r ? 'Reconstruct again' : 'Reconstruct');
    if (job) cell.append(jobProgress(job, () => {}));
    return el('tr', {},
      el('td', {}, operatorName(d.operator_id, d.operator_name, me)),
      el('td', {}, r ? el('a', { href: `#/reconstructions/${r.id}`, class: 'reconstruction-link' }, `#${r.id}`) : '—'),
      el('td', {}, r ? (r.stale ? el('span', { class: 'pill failed', title: r.stale_reasons.join('; ') }, 'stale') : el('span', { class: 'pill succeeded' }, 'current')) : ''),
      el('td', {}, r ? verdict(r) : ''),
      el('td', {}, r ? localTime(r.created_at) : ''),
      el('td', {}, start, ' ', cell));
  });
  section.append(el('table', { class: 'list' },
    el('thead', {}, el('tr', {}, ...['Operator', 'Reconstruction', 'Inputs', 'Fit', 'Made', ''].map((h) => el('th', {}, h)))),
    el('tbody', {}, ...rows)));
  // Error bars across operators: one reconstruction per operator, each current, sufficient
  // and of a completed digitization. The checkboxes start at what the server pools by default
  // (each operator's newest such one); the others say why they cannot be pooled.
  const aggBox = el('div', { id: 'aggregate' });
  const digState = new Map(digs.map((d) => [d.id, d.state]));
  const whyNot = (r) => {
    const why = [];
    if (digState.get(r.digitization_id) !== 'completed') why.push(`digitization ${digState.get(r.digitization_id) || 'deleted'}`);
    if (r.stale) why.push(`stale: ${r.stale_reasons.join('; ')}`);
    if (r.insufficient) why.push(`insufficient: ${r.insufficient_reasons.join('; ')}`);
    return why;
  };
  const poolable = recs.filter((r) => whyNot(r).length === 0);
  const newestOf = new Map();
  for (const r of poolable) if (!newestOf.has(r.operator_id) || newestOf.get(r.operator_id).id < r.id) newestOf.set(r.operator_id, r);
  const current = recs.filter((r) => !r.stale);
  const wings = [...new Set(recs.flatMap((r) => (r.inputs.templates || []).map((t) => t.name)))];
  const showAggregate = (aggregateId, agg) => {
    const wingSel = el('select', { id: 'aggregate-wing' }, ...wings.map((w) => el('option', { value: w }, w)));
    const figs = el('div', { class: 'figures' });
    const draw = () => figs.replaceChildren(...['fig7', 'fig8'].map((f) => el('figure', { class: 'figure' },
      el('figcaption', {}, f === 'fig7' ? 'Camber ratio, mean ± s.d. across operators' : 'Twist, mean ± s.d. across operators', ' ',
        el('a', { href: `/api/v1/aggregates/${aggregateId}/figures/${f}.png?wing=${encodeURIComponent(wingSel.value)}` }, 'PNG')),
      el('img', { src: `/api/v1/aggregates/${aggregateId}/figures/${f}.svg?wing=${encodeURIComponent(wingSel.value)}`, alt: f, 'data-aggregate-figure': f }))));
    wingSel.addEventListener('change', draw);
    const pill = agg?.stale
      ? el('span', { class: 'pill failed', title: agg.stale_reasons.join('; ') }, 'stale')
      : el('span', { class: 'pill succeeded' }, 'current');
    const who = agg && agg.members?.length ? [el('p', { class: 'muted', id: 'aggregate-members' },
      'Pooled: ', agg.members.map((m) => `${m.operator} (#${m.reconstruction_id})`).join(', '),
      ...(agg.left_out.length ? ['. Left out: ', agg.left_out.map((l) => `${l.operator}${l.reconstruction_id ? ` (#${l.reconstruction_id})` : ''}: ${l.reason} — ${l.detail}`).join('; ')] : []))] : [];
    aggBox.replaceChildren(el('p', {}, `Aggregate ${aggregateId} `, ...(agg ? [pill] : []), ': ', el('a', { href: `/api/v1/aggregates/${aggregateId}/metrics.csv` }, 'metrics.csv'), ' · ',
      el('a', { href: `/api/v1/aggregates/${aggregateId}/markers.csv` }, 'markers.csv'), ' · wing ', wingSel), ...who, figs);
    draw();
  };
  const boxes = recs.map((r) => {
    const why = whyNot(r);
    const box = el('input', { type: 'checkbox', class: 'aggregate-member', 'data-reconstruction': r.id, disabled: why.length > 0 || me.role === 'viewer' });
    box.checked = newestOf.get(r.operator_id) === r;
    return el('label', { class: 'member', title: why.join('; ') || 'can be pooled' }, box,
      ` #${r.id} ${operatorName(r.operator_id, nameOf.get(r.operator_id), me)}`, why.length ? el('span', { class: 'muted' }, ` (${why.join('; ')})`) : '');
  });
  const chosen = () => boxes.map((b) => b.querySelector('input')).filter((b) => b.checked).map((b) => Number(b.dataset.reconstruction));
  const startBtn = el('button', {
    id: 'aggregate-start', disabled: poolable.length < 2 || me.role === 'viewer',
    title: poolable.length < 2 ? 'needs at least two current, sufficient reconstructions of completed digitizations' : 'mean ± s.d. per wing, metric, cut and frame',
    onclick: async () => {
      try {
        const j = await api('POST', `/trials/${trialId}/aggregates`, { body: { reconstruction_ids: chosen() } });
        aggBox.replaceChildren(jobProgress(j, async (done) => {
          if (done.state !== 'succeeded') return;
          const agg = await api('GET', `/aggregates/${done.result.aggregate_id}`).catch(() => null);
          showAggregate(done.result.aggregate_id, agg);
        }));
      } catch (e) { toast(describe(e), true); }
    },
  }, 'Aggregate the chosen reconstructions');
  section.append(el('h2', {}, 'Across operators'),
    el('p', { class: 'muted' }, `${current.length} current reconstruction${current.length === 1 ? '' : 's'}, ${poolable.length} poolable; one per operator.`),
    el('div', { id: 'aggregate-members-choice' }, ...boxes.map((b) => el('div', {}, b))),
    el('p', {}, startBtn), aggBox);
  // The newest aggregate made before, and whether its members are still current.
  const aggs = await all(`/trials/${trialId}/aggregates`).catch(() => []);
  if (aggs.length) showAggregate(aggs[aggs.length - 1].id, aggs[aggs.length - 1]);
  return section;
}

const FIGURES = [
  ['fig7', 'Camber ratio through the stroke (Fig 7)'],
  ['fig8', 'Twist through the stroke (Fig 8)'],
  ['fig6', 'Camber lines per cut (Fig 6)'],
  ['fig9', 'Distance to the least-squares plane (Fig 9)'],
];

/** One reconstruction: summary, figures per wing, downloads and the 3D viewer. */
export async function reconstructionPage(main, me, id) {
  const r = await api('GET', `/reconstructions/${id}`);
  const trial = await api('GET', `/trials/${r.trial_id}`);
  const dig = await api('GET', `/digitizations/${r.inputs.digitization_id}`).catch(() => null);
  crumbs([[trial.name, `#/trials/${trial.id}`], [`reconstruction ${id}`, null]]);
  const base = `/api/v1/reconstructions/${id}`;
  main.append(el('h1', {}, `Reconstruction ${id}`),
    el('p', { class: 'muted' }, `${operatorName(r.operator_id, dig?.operator_name, me)} · digitization ${r.inputs.digitization_id} v${r.inputs.digitization_version} · calibration ${r.inputs.calibration_id} v${r.inputs.calibration_version} · made ${localTime(r.created_at)}`),
    ...(r.stale ? [el('p', { class: 'error' }, `Stale: ${r.stale_reasons.join('; ')}. Reconstruct again for current results.`)] : []),
    ...(r.insufficient ? [el('p', { class: 'error', id: 'insufficient' }, `Insufficient: ${r.insufficient_reasons.join('; ')}. These results are shown for inspection and are never pooled into an aggregate.`)] : []),
    ...(r.warnings || []).map((w) => el('p', { class: 'warning', id: 'warning' }, `Warning: ${w}`)));
  const summary = Object.fromEntries(Object.entries(r.summary || {}).filter(([k]) => !['insufficient', 'insufficient_reasons', 'warnings'].includes(k)));
  const wingRows = Array.isArray(summary.wings) ? summary.wings : [];
  main.append(el('div', { class: 'card summary' },
    ...Object.entries(summary).filter(([k]) => k !== 'wings').map(([k, v]) => el('div', {}, el('span', { class: 'muted' }, `${k.replaceAll('_', ' ')}: `),
      typeof v === 'number' && !Number.isInteger(v) ? v.toFixed(3) : typeof v === 'object' ? JSON.stringify(v) : String(v)))));
  if (wingRows.length) {
    const keys = Object.keys(wingRows[0]).filter((k) => k !== 'name');
    main.append(el('table', { class: 'list', id: 'wing-summary' },
      el('thead', {}, el('tr', {}, el('th', {}, 'Wing'), ...keys.map((k) => el('th', {}, k.replaceAll('_', ' '))))),
      el('tbody', {}, ...wingRows.map((w) => el('tr', {}, el('td', {}, w.name), ...keys.map((k) => el('td', {}, String(w[k]))))))));
  }
  main.append(el('h2', {}, 'Downloads'), el('p', { class: 'downloads' },
    el('a', { href: `${base}/metrics.csv`, download: `reconstruction-${id}-metrics.csv` }, 'metrics.csv'), ' · ',
    el('a', { href: `${base}/reconstruction.json`, download: `reconstruction-${id}.json` }, 'reconstruction.json'), ' · ',
    el('a', { href: `${base}/wings.glb`, download: `reconstruction-${id}.glb` }, 'wings.glb (glTF, animated)'), ' · ',
    el('a', { href: `${base}/mesosurface.glb`, download: `reconstruction-${id}-mesosurface.glb` }, 'mesosurface.glb (corrugation + venation, when the templates have them)')));
  // Everything as one zip (POST /reconstructions/{id}/exports → 202 + job; the same request
  // for an unchanged reconstruction returns the stored archive at once).
  const exportCell = el('span', { id: 'export' });
  const exportButton = el('button', {
    class: 'export', disabled: !me || me.role === 'viewer',
    title: 'tables, JSON, meshes (OBJ, PLY, VTK per frame; glTF), figures and accuracy as one zip',
    onclick: async () => {
      try {
        const j = await api('POST', `/reconstructions/${id}/exports`, { body: {} });
        exportCell.replaceChildren(jobProgress(j, async (done) => {
          if (done.state !== 'succeeded') return;
          const x = await api('GET', done.result_url);
          exportCell.replaceChildren(el('a', { href: x.download_url, class: 'export-download' },
            `export-${x.id}.zip (${(x.size_bytes / 1e6).toFixed(1)} MB, ${x.files.length} files)`));
        }));
      } catch (e) { toast(describe(e), true); }
    },
  }, 'Export everything (zip)');
  main.append(el('p', {}, exportButton, ' ', exportCell));
  const wings = (r.inputs.templates || []).map((t) => t.name);
  main.append(el('h2', {}, '3D'));
  const viewerBox = el('div', { class: 'viewer', id: 'viewer' });
  main.append(viewerBox);
  let viewer = null;
  try {
    viewer = new WingViewer(viewerBox, base, trial.frame_rate_hz);
    viewer.load().catch((e) => { viewerBox.append(el('p', { class: 'error' }, `3D view unavailable: ${e.message || describe(e)}`)); });
  } catch (e) {
    viewerBox.append(el('p', { class: 'muted' }, `The 3D view needs WebGL, which this browser does not offer (${e.message}).`));
  }
  main.append(el('h2', {}, 'Accuracy against expert masks (Table 2)'));
  const accBox = el('div', { id: 'accuracy' }, el('p', { class: 'muted' }, 'scoring every expert mask…'));
  main.append(accBox);
  api('GET', `/reconstructions/${id}/accuracy`).then((a) => {
    if (!a.masks) { accBox.replaceChildren(el('p', { class: 'muted' }, 'This trial has no expert masks yet (trace some in the digitizer with t).')); return; }
    const f = (x) => (typeof x === 'number' ? x.toFixed(3) : '—');
    accBox.replaceChildren(
      el('table', { class: 'list', id: 'table2' },
        el('thead', {}, el('tr', {}, ...['Wing', 'Method', 'a_t mean ± s.d. (per frame)', 'Frames', 'Views counted', 'Edge-on views'].map((h) => el('th', {}, h)))),
        el('tbody', {}, ...a.table2.map((r) => el('tr', {}, el('td', {}, r.wing), el('td', {}, r.method), el('td', {}, `${f(r.mean)} ± ${f(r.sd)}`), el('td', {}, r.frames), el('td', {}, r.views_counted), el('td', {}, r.views_flagged))))),
      el('p', { class: 'muted' }, `${a.masks} masks; views whose projected area is below 30 % of face-on are reported but not counted. `,
        el('a', { href: `${base}/accuracy.csv`, download: `reconstruction-${id}-accuracy.csv` }, 'per-view CSV')));
  }).catch((e) => accBox.replaceChildren(el('p', { class: 'muted' }, `Accuracy unavailable: ${describe(e)}`)));
  main.append(el('h2', {}, 'Figures'));
  const wingSelect = el('select', { id: 'figure-wing' }, ...wings.map((w) => el('option', { value: w }, w)));
  const figs = el('div', { class: 'figures' });
  const mesoLinks = el('p', { class: 'muted', id: 'meso-links' });
  const showFigs = () => {
    const wq = encodeURIComponent(wingSelect.value);
    mesoLinks.replaceChildren('Mesosurface (needs a height map or venation on the template): ',
      el('a', { href: `${base}/figures/fig10e.svg?wing=${wq}` }, 'Fig 10E sections'), ' · ',
      el('a', { href: `${base}/render.png?frame=0&wing=${wq}` }, 'rendered frame 1 (Fig 10F–G)'), ' · ',
      el('a', { href: `${base}/mesosurface/${wq}.zip?frame=0` }, 'OBJ + MTL of frame 1'));
    figs.replaceChildren(...FIGURES.map(([name, title]) => el('figure', { class: 'figure' },
      el('figcaption', {}, title, ' ', el('a', { href: `${base}/figures/${name}.svg?wing=${encodeURIComponent(wingSelect.value)}` }, 'SVG'), ' ',
        el('a', { href: `${base}/figures/${name}.png?wing=${encodeURIComponent(wingSelect.value)}` }, 'PNG')),
      el('img', { src: `${base}/figures/${name}.svg?wing=${encodeURIComponent(wingSelect.value)}`, alt: title, 'data-figure': name }))));
  };
  wingSelect.addEventListener('change', showFigs);
  main.append(el('p', {}, 'Wing ', wingSelect), figs, mesoLinks);
  showFigs();
  return () => { if (viewer) viewer.dispose(); };
}
