// Calibration: import DLT coefficients (DLTdv / easyWand / Argus CSV, optional profile.txt), or
// calibrate from a rig — its known points (CSV X,Y,Z mm) clicked in each camera on a frame of
// the trial, or DLTcal's points CSV — then read the report: residual per camera and rig point,
// the rig's 3D reconstruction error, and the cameras' positions drawn in 3D with the rig.
// Every step is one POST /trials/{id}/calibrations a script can make.

import * as THREE from '../vendor/three/three.module.min.js';
import { OrbitControls } from '../vendor/three/OrbitControls.js';
import { api, all, describe } from './api.js';
import { el, toast, crumbs } from './ui.js';
import { frameUrl } from './digitizer.js';
import { centreAndAxis, convert } from './camera.js';

const fmt = (x, d = 3) => (typeof x === 'number' ? x.toFixed(d) : '—');

function readFile(input) {
  return new Promise((resolve, reject) => {
    const f = input.files && input.files[0];
    if (!f) { resolve(null); return; }
    const r = new FileReader();
    r.onload = () => resolve(String(r.result));
    r.onerror = () => reject(r.error);
    r.readAsText(f);
  });
}

/** `X,Y,Z` rows after a header → [[x, y, z], …] mm. */
function parseRig(text) {
  const rows = text.trim().split(/\r?\n/).slice(1).map((l) => l.split(/[,\t ]+/).map(Number));
  const bad = rows.findIndex((r) => r.length < 3 || r.slice(0, 3).some((x) => !Number.isFinite(x)));
  if (bad >= 0) throw new Error(`rig file line ${bad + 2}: expected X,Y,Z numbers`);
  return rows.map((r) => r.slice(0, 3));
}

export async function calibratePage(main, me, trialId) {
  const trial = await api('GET', `/trials/${trialId}`);
  crumbs([[trial.name, `#/trials/${trialId}`], ['calibration', null]]);
  const [cameras, cals] = await Promise.all([all(`/trials/${trialId}/cameras`), all(`/trials/${trialId}/calibrations`)]);
  main.append(el('h1', {}, 'Calibration'));
  const canWrite = me.role !== 'viewer';
  const name = el('input', { id: 'cal-name', value: `calibration ${cals.length + 1}`, size: 30 });
  const convention = el('select', { id: 'cal-convention' }, ...['upper-left-1', 'upper-left-0', 'lower-left-1', 'lower-left-0'].map((c) => el('option', { value: c, selected: c === trial.image_convention }, c)));
  const camOrder = el('span', { class: 'muted' }, `columns in camera order: ${cameras.map((c) => c.name).join(', ')}`);
  const create = async (body) => {
    try {
      const c = await api('POST', `/trials/${trialId}/calibrations`, { body: { name: name.value, convention: convention.value, ...body } });
      toast(`Calibration “${c.name}” stored.`);
      location.hash = `#/trials/${trialId}/calibrate?show=${c.id}`;
      window.dispatchEvent(new HashChangeEvent('hashchange'));
    } catch (e) { toast(describe(e), true); }
  };
  if (canWrite) {
    const coefs = el('input', { type: 'file', id: 'coefs-file', accept: '.csv,.txt' });
    const profiles = el('input', { type: 'file', id: 'profiles-file', accept: '.txt,.csv' });
    const rigFile = el('input', { type: 'file', id: 'rig-file', accept: '.csv,.txt' });
    const ptsFile = el('input', { type: 'file', id: 'rig-points-file', accept: '.csv,.txt' });
    main.append(el('div', { class: 'card', style: 'max-width: 1200px; display: grid; gap: 10px' },
      el('div', {}, 'Name ', name, ' · clicks/coefficients in ', convention, ' · ', camOrder),
      el('div', {}, el('b', {}, 'Import coefficients: '), 'DLT CSV (11 rows × one column per camera) ', coefs, ' lens profiles (optional) ', profiles, ' ',
        el('button', { id: 'import-coefs', onclick: async () => {
          const csv = await readFile(coefs);
          if (!csv) { toast('Choose a coefficients file.', true); return; }
          const txt = await readFile(profiles);
          create({ coefficients_csv: { csv, camera_ids: cameras.map((c) => c.id) }, profiles_txt: txt || null });
        } }, 'Import')),
      el('div', {}, el('b', {}, 'Calibrate from a rig: '), 'rig points CSV (header, then X,Y,Z mm) ', rigFile,
        ' then either DLTcal clicks CSV ', ptsFile, ' ',
        el('button', { id: 'rig-from-csv', onclick: async () => {
          const rig = await readFile(rigFile), pts = await readFile(ptsFile);
          if (!rig || !pts) { toast('Choose both the rig file and the clicks file.', true); return; }
          create({ rig_csv: { rig_csv: rig, points_csv: pts, camera_ids: cameras.map((c) => c.id) } });
        } }, 'Calibrate'), ' or ',
        el('button', { id: 'rig-click', onclick: async () => {
          const rig = await readFile(rigFile);
          if (!rig) { toast('Choose the rig file first.', true); return; }
          try { clickRig(clickBox, trial, cameras, parseRig(rig), (views) => create({ rig: { points_mm: parseRig(rig), views } })); } catch (e) { toast(e.message, true); }
        } }, 'click its points in the views'))));
  }
  const clickBox = el('div', { id: 'rig-clicker' });
  main.append(clickBox);
  const shown = Number(new URLSearchParams(location.hash.split('?')[1] || '').get('show')) || (cals[0] && cals[0].id);
  main.append(el('h2', {}, 'Calibrations'));
  main.append(el('p', {}, ...cals.map((c) => [el('a', { href: `#/trials/${trialId}/calibrate?show=${c.id}`, class: c.id === shown ? 'current' : '' }, c.name), ' · '])));
  const cal = cals.find((c) => c.id === shown);
  if (cal) main.append(report(cal, cameras));
}

/** Click each rig point in each view on a chosen frame; `done(views)` gets the RigView list. */
function clickRig(box, trial, cameras, rig, done) {
  box.replaceChildren();
  const clicks = cameras.map(() => rig.map(() => null));
  let current = 0;
  let frame = 0;
  const list = el('div', { class: 'rig-list' });
  const frameInput = el('input', { type: 'number', min: 0, max: Math.max(0, trial.frame_count - 1), value: 0, style: 'width: 70px' });
  const views = cameras.map((cam, ci) => {
    const canvas = el('canvas', { width: 480, height: Math.round(480 * cam.height_px / cam.width_px), 'data-camera': cam.id, class: 'rig-view' });
    const img = new Image();
    const v = { cam, canvas, img, zoom: 480 / cam.width_px };
    img.onload = () => draw(v, ci);
    img.onerror = () => draw(v, ci);
    canvas.addEventListener('click', (e) => {
      const r = canvas.getBoundingClientRect();
      const x = (e.clientX - r.left) / v.zoom, y = (e.clientY - r.top) / v.zoom; // pixel space
      clicks[ci][current] = convert(trial.image_convention, cam.height_px).fromP(x, y);
      current = Math.min(rig.length - 1, current + (clicks.every((c) => c[current]) ? 1 : 0));
      render();
    });
    canvas.addEventListener('contextmenu', (e) => { e.preventDefault(); clicks[ci][current] = null; render(); });
    return v;
  });
  const load = () => { for (const v of views) { v.img.src = frameUrl(v.cam.id, frame); } };
  frameInput.addEventListener('change', () => { frame = Number(frameInput.value); load(); });
  function draw(v, ci) {
    const ctx = v.canvas.getContext('2d');
    ctx.fillStyle = '#202328'; ctx.fillRect(0, 0, v.canvas.width, v.canvas.height);
    if (v.img.complete && v.img.naturalWidth) ctx.drawImage(v.img, 0, 0, v.canvas.width, v.canvas.height);
    clicks[ci].forEach((uv, i) => {
      if (!uv) return;
      const [x, y] = convert(trial.image_convention, v.cam.height_px).toP(uv[0], uv[1]);
      ctx.strokeStyle = i === current ? '#ffe066' : '#ff5e5e';
      ctx.beginPath(); ctx.arc(x * v.zoom, y * v.zoom, 4, 0, 2 * Math.PI); ctx.stroke();
      ctx.fillStyle = ctx.strokeStyle; ctx.font = '10px system-ui'; ctx.fillText(String(i + 1), x * v.zoom + 5, y * v.zoom - 5);
    });
  }
  function render() {
    list.replaceChildren(...rig.map((p, i) => el('div', { class: `marker${i === current ? ' current' : ''}`, onclick: () => { current = i; render(); } },
      el('span', {}, `point ${i + 1} (${p.map((x) => x.toFixed(1)).join(', ')} mm)`), el('span', { class: 'n' }, `${clicks.filter((c) => c[i]).length}/${cameras.length}`))));
    views.forEach((v, ci) => draw(v, ci));
  }
  box.append(el('div', { class: 'card', style: 'margin-top: 12px' },
    el('p', {}, 'Click the highlighted rig point in every view (right-click clears it); frame ', frameInput, ' ',
      el('button', { class: 'primary', id: 'rig-calibrate', onclick: () => done(cameras.map((cam, ci) => ({ camera_id: cam.id, points_px: clicks[ci] }))) }, 'Calibrate')),
    el('div', { style: 'display: flex; gap: 12px; align-items: flex-start' }, el('div', { style: 'display: flex; flex-wrap: wrap; gap: 6px' }, ...views.map((v) => v.canvas)), el('div', { style: 'min-width: 260px; max-height: 500px; overflow: auto' }, list))));
  load();
  render();
}

/** The report of one calibration: per camera, per rig point, and the 3D layout. */
function report(cal, cameras) {
  const name = (id) => (cameras.find((c) => c.id === id) || {}).name || `camera ${id}`;
  const box = el('div', { id: 'calibration-report' }, el('h2', {}, `${cal.name} (${cal.source}${cal.solver ? `, ${cal.solver}` : ''})`));
  const rep = cal.report;
  if (!rep) {
    box.append(el('p', { class: 'muted' }, 'Imported coefficients: no rig, so no residuals; camera positions below come from the DLT.'));
  } else {
    box.append(el('table', { class: 'list' },
      el('thead', {}, el('tr', {}, ...['Camera', 'Points', 'DLTdv residual (px)', 'Mean reprojection (px)', 'Condition', 'Centre (mm)'].map((h) => el('th', {}, h)))),
      el('tbody', {}, ...rep.cameras.map((c) => el('tr', {},
        el('td', {}, name(c.camera_id)), el('td', {}, c.points_used), el('td', {}, fmt(c.dltdv_residual_px)), el('td', {}, fmt(c.mean_reprojection_px)),
        el('td', {}, c.condition_number ? c.condition_number.toExponential(2) : '—'),
        el('td', {}, c.decomposition ? c.decomposition.centre_mm.map((x) => x.toFixed(1)).join(', ') : '—'))))));
    box.append(el('p', {}, `Rig reconstructed from the cameras: mean ${fmt(rep.rig.mean_mm, 4)} mm, s.d. ${fmt(rep.rig.sd_mm, 4)} mm, max ${fmt(rep.rig.max_mm, 4)} mm over ${rep.rig.points_used} points (the paper: 0.1382 ± 0.0684 mm).`));
    const n = rep.rig.per_point_mm.length;
    box.append(el('details', {}, el('summary', {}, `Per rig point (${n})`), el('table', { class: 'list', id: 'rig-points' },
      el('thead', {}, el('tr', {}, el('th', {}, 'Point'), el('th', {}, '3D error (mm)'), ...rep.cameras.map((c) => el('th', {}, `${name(c.camera_id)} (px)`)), ...rep.cameras.map((c) => el('th', {}, `${name(c.camera_id)} left out (px)`)))),
      el('tbody', {}, ...Array.from({ length: n }, (_, i) => el('tr', {}, el('td', {}, i + 1), el('td', {}, fmt(rep.rig.per_point_mm[i], 4)),
        ...rep.cameras.map((c) => el('td', {}, c.points[i] ? fmt(c.points[i].error_px) : '—')),
        ...rep.cameras.map((c) => el('td', {}, fmt(c.leave_one_out_px[i])))))))));
  }
  const decomposed = new Map((rep ? rep.cameras : []).filter((c) => c.decomposition).map((c) => [c.camera_id, c.decomposition]));
  const centres = cal.cameras.map((c) => {
    const d = decomposed.get(c.camera_id);
    return d ? { name: name(c.camera_id), centre: d.centre_mm, axis: d.rotation[2] } : { name: name(c.camera_id), ...centreAndAxis(c.dlt) };
  }).filter((c) => c.centre);
  if (centres.length) box.append(el('h2', {}, 'Cameras in 3D'), layout3d(centres));
  return box;
}

/** Camera centres (spheres) with their viewing axes, and the world origin's axes, in mm. */
function layout3d(cams) {
  const w = 900, h = 500;
  let renderer;
  try { renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true }); } catch (e) {
    return el('p', { class: 'muted' }, `The 3D view needs WebGL, which this browser does not offer (${e.message}).`);
  }
  renderer.setSize(w, h);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x101317);
  const camera = new THREE.PerspectiveCamera(40, w / h, 1, 1e6);
  const controls = new OrbitControls(camera, renderer.domElement);
  let r = 1;
  for (const c of cams) r = Math.max(r, Math.hypot(...c.centre));
  scene.add(new THREE.AxesHelper(r * 0.25));
  for (const c of cams) {
    const s = new THREE.Mesh(new THREE.SphereGeometry(r * 0.03), new THREE.MeshBasicMaterial({ color: 0x4fa3ff }));
    s.position.set(...c.centre);
    scene.add(s);
    // The optical axis: the third row of the world → camera rotation (or from the DLT).
    const axis = new THREE.Vector3(...c.axis).normalize();
    scene.add(new THREE.ArrowHelper(axis, new THREE.Vector3(...c.centre), r * 0.4, 0xffe066));
    const label = makeLabel(c.name, r);
    label.position.set(c.centre[0], c.centre[1], c.centre[2] + r * 0.08);
    scene.add(label);
  }
  camera.position.set(r * 1.8, -r * 1.8, r * 1.4);
  camera.up.set(0, 0, 1);
  controls.target.set(0, 0, 0);
  renderer.setAnimationLoop(() => { controls.update(); renderer.render(scene, camera); });
  return el('div', { class: 'viewer', id: 'camera-layout' }, renderer.domElement);
}

function makeLabel(text, r) {
  const c = document.createElement('canvas');
  c.width = 256; c.height = 64;
  const ctx = c.getContext('2d');
  ctx.fillStyle = '#e4e7eb'; ctx.font = '36px system-ui'; ctx.fillText(text, 8, 44);
  const s = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(c) }));
  s.scale.set(r * 0.4, r * 0.1, 1);
  return s;
}
