// The digitizer: one operator's clicks on one trial, every camera view side by side.
//
// Coordinates. Clicks are stored in the trial's image convention (docs/method.md, "Cameras
// and calibration"): upper-left-0/1 or lower-left-0/1. On screen each view works in "pixel space"
// p, where image pixel (i, j) covers [i, i+1) × [j, j+1) from the upper-left corner, so the first
// pixel's centre is p = (0.5, 0.5). A view maps p to canvas px by s = (p − centre)·zoom + size/2.
//
// Saving. Every edit goes into a queue of pending operations keyed by (frame, marker, camera),
// mirrored in localStorage so it survives a reload or a lost connection. Every 1.5 s the queue
// is sent as one PATCH /digitizations/{id}/points batch with If-Match on the version last
// seen; a 412 means someone else wrote in between, and the app says so instead of overwriting.
//
// Aids (hidden in blind mode): after a click, the epipolar line of each other camera's click of
// the current marker (POST /calibrations/{id}/epipolar), and where the marker has ≥ 2 views its
// triangulation (POST /calibrations/{id}/triangulate): the reprojection in every view (a green
// diamond, projected with the camera's DLT) and DLTdv's residual in the marker list.
//
// Tracing (key t): an expert outlines a wing in one view and frame as a polygon, saved as that
// wing's mask (PUT /cameras/{id}/frames/{f}/masks/{wing} with {"polygon": …}, the trial's
// image convention); the trial's masks (GET /trials/{id}/masks) are drawn as outlines.
//
// Frame offsets (PUT /cameras/{id}/frame-offset, DLTdv semantics): at trial frame G each view
// shows its camera's frame G + round(offset) (as DLTdv 8), clicks are stored at G, and masks are stored at the
// camera frame they were traced on. The sub-frame remainder is applied by the reconstruction.

import { api, all, describe, isNetworkError } from './api.js';
import { el, clear, toast, crumbs } from './ui.js';
import { convert, project } from './camera.js';

const SAVE_EVERY_MS = 1500;
const BIG_STEP = 10;
const NEAR_PX = 9; // screen px within which a click grabs an existing point
const NUDGE_PX = 0.5;
const LINE_COLOURS = ['#4fa3ff', '#ff9f43', '#c56cf0', '#1dd1a1', '#feca57', '#ff6b6b'];

const key = (frame, marker, cam) => `${frame}|${marker}|${cam}`;

/** The frame image's URL (served by the frames API with immutable caching). */
export function frameUrl(cameraId, frame) {
  return `/api/v1/cameras/${cameraId}/frames/${frame}`;
}

export async function digitizerPage(main, me, digId) {
  const dig = await api('GET', `/digitizations/${digId}`);
  const trial = await api('GET', `/trials/${dig.trial_id}`);
  crumbs([[trial.name, `#/trials/${trial.id}`], [`digitization ${dig.id}`, null]]);
  const [cameras, cals, templates, pointsRes] = await Promise.all([
    all(`/trials/${trial.id}/cameras`),
    api('GET', `/trials/${trial.id}/calibrations?page_size=1`),
    all(`/trials/${trial.id}/templates`),
    api('GET', `/digitizations/${digId}/points`, { raw: true }),
  ]);
  const calibration = cals.results[0] || null;
  const masks = await all(`/trials/${trial.id}/masks`).catch(() => []);
  // Frame offsets (DLTdv): trial frame G shows camera c's frame G + round(offset_c).
  const sync = await api('GET', `/trials/${trial.id}/frames`).catch(() => null);
  const whole = new Map((sync ? sync.cameras : []).map((c) => [c.camera_id, c.offset.whole_frames]));
  const serverPoints = (await pointsRes.json()).points;
  const etag = pointsRes.headers.get('ETag') || `"v${dig.version}"`;
  const d = new Digitizer({ main, me, dig, trial, cameras, calibration, templates, masks, whole, serverPoints, version: Number(etag.replace(/\D/g, '')) });
  return () => d.destroy();
}

class Digitizer {
  constructor({ main, me, dig, trial, cameras, calibration, templates, masks, whole, serverPoints, version }) {
    Object.assign(this, { main, me, dig, trial, cameras, calibration, version });
    this.whole = whole || new Map(); // camera id → whole-frame offset
    this.polys = new Map(); // "cam|frame|wing" → {polygon: [[u, v], …] (trial convention), saved, dirty}
    this.wingNames = templates.map((t) => t.name);
    this.trace = false;
    this.traceWing = this.wingNames[0] || null;
    this.canTrace = me.role !== 'viewer' && this.wingNames.length > 0;
    // Masks are stored by camera frame; `frame` in these keys is the trial frame.
    for (const m of masks) {
      const poly = m.polygon ? m.polygon.map((q) => q.slice()) : null;
      this.polys.set(`${m.camera_id}|${m.frame - this.offsetOf(m.camera_id)}|${m.wing}`, { polygon: poly, saved: poly && poly.map((q) => q.slice()), dirty: false, source: m.source });
    }
    this.blind = dig.blind;
    this.editable = me.role !== 'viewer' && dig.state !== 'completed' && (me.id === dig.operator_id || me.role === 'admin');
    this.frame = 0;
    this.points = new Map();
    for (const p of serverPoints) this.points.set(key(p.frame, p.marker, p.camera_id), [p.u, p.v]);
    this.markers = [];
    for (const t of templates) for (const m of t.template.markers) this.markers.push({ name: m.name, wing: t.name });
    const known = new Set(this.markers.map((m) => m.name));
    for (const p of serverPoints) if (!known.has(p.marker)) { known.add(p.marker); this.markers.push({ name: p.marker, wing: '(other)' }); }
    if (!this.markers.length) this.markers.push({ name: 'pt1', wing: '(no template)' });
    this.current = 0;
    this.autoAdvance = localStorage.getItem('nodus.autoAdvance') || 'off';
    this.undo = [];
    this.epipolar = new Map(); // "cam|u|v" → lines
    this.triangulated = new Map(); // marker → TriangulatedPoint for the current frame
    this.images = new Map(); // "cam|frame" → HTMLImageElement | 'missing'
    this.conflict = false;
    this.saving = false;
    this.offline = false;
    this.storeKey = `nodus.pending.${dig.id}`;
    this.pending = new Map();
    this.restorePending();
    this.build();
    this.timer = setInterval(() => this.flush(), SAVE_EVERY_MS);
    this.onKey = (e) => this.key(e);
    this.onResize = () => this.resize();
    this.onOnline = () => { this.offline = false; this.flush(); };
    window.addEventListener('keydown', this.onKey);
    window.addEventListener('resize', this.onResize);
    window.addEventListener('online', this.onOnline);
    this.resize();
    this.setFrame(this.firstUnfinishedFrame());
    this.flush();
  }

  destroy() {
    clearInterval(this.timer);
    window.removeEventListener('keydown', this.onKey);
    window.removeEventListener('resize', this.onResize);
    window.removeEventListener('online', this.onOnline);
    this.flush();
  }

  // ---------- layout ----------

  build() {
    this.main.className = 'full';
    const n = this.cameras.length;
    const cols = n <= 3 ? Math.max(1, n) : n === 4 ? 2 : 3; // 3 views side by side on a laptop screen
    this.viewsEl = el('div', { class: 'views', style: `grid-template-columns: repeat(${cols}, 1fr); grid-template-rows: repeat(${Math.ceil(n / cols)}, 1fr)` });
    this.views = this.cameras.map((cam, i) => this.buildView(cam, i));
    this.markerList = el('div', { id: 'markers' });
    this.residualEl = el('div', { class: 'muted', style: 'padding: 4px 12px', id: 'residual' });
    const auto = el('select', { id: 'auto-advance', title: 'After a click: stay, go to the next marker, or the next frame (key a)' },
      ...['off', 'marker', 'frame'].map((v) => el('option', { value: v, selected: v === this.autoAdvance }, `auto-advance: ${v}`)));
    auto.addEventListener('change', () => { this.autoAdvance = auto.value; localStorage.setItem('nodus.autoAdvance', auto.value); });
    this.autoEl = auto;
    const wingSel = el('select', { id: 'trace-wing', title: 'the wing to trace' }, ...this.wingNames.map((w) => el('option', { value: w }, w)));
    wingSel.addEventListener('change', () => { this.traceWing = wingSel.value; this.drawAll(); });
    this.traceEl = el('div', { style: 'padding: 4px 12px', id: 'trace-panel' },
      el('label', {}, el('input', { type: 'checkbox', id: 'trace-mode', onchange: (e) => this.setTrace(e.target.checked) }), ' trace wing outline (t)'), ' ', wingSel,
      el('div', { class: 'muted', id: 'trace-help', style: 'display:none' }, 'Click to add a vertex, drag one to move it, right-click to remove it; Enter saves the mask, Esc reverts.'));
    const aside = el('aside', {},
      el('h3', {}, 'Marker'), this.residualEl,
      el('div', { style: 'padding: 4px 12px' }, auto),
      this.canTrace ? this.traceEl : null,
      this.blind ? el('p', { class: 'muted', style: 'padding: 0 12px' }, 'Blind mode: no epipolar lines, predictions or residuals.') : null,
      !this.editable ? el('p', { class: 'muted', style: 'padding: 0 12px' }, this.dig.state === 'completed' ? 'Completed: read only (an admin can reopen it).' : 'Read only.') : null,
      el('h3', {}, 'Markers'), this.markerList,
      el('div', { style: 'padding: 12px' }, el('button', { onclick: () => this.help() }, 'Keys (?)'),
        ' ', this.editable && this.dig.state !== 'completed' ? el('button', { id: 'complete', onclick: () => this.complete() }, 'Mark completed') : null));
    this.slider = el('input', { type: 'range', min: 0, max: Math.max(0, this.trial.frame_count - 1), value: 0, id: 'frame-slider' });
    this.slider.addEventListener('input', () => this.setFrame(Number(this.slider.value)));
    this.frameEl = el('span', { class: 'frame', id: 'frame' });
    const footer = el('footer', {},
      el('button', { title: 'previous frame (b)', onclick: () => this.step(-1) }, '◀'),
      el('button', { title: 'next frame (f)', onclick: () => this.step(1) }, '▶'),
      this.frameEl, this.slider);
    this.banner = el('div', { class: 'banner', style: 'display:none', id: 'conflict' });
    this.root = el('div', { class: 'dig' }, this.viewsEl, aside, footer);
    this.root.style.position = 'relative';
    this.root.append(this.banner);
    this.main.append(this.root);
    this.renderMarkers();
  }

  buildView(cam, index) {
    const canvas = el('canvas', { 'data-camera': cam.id, id: `view-${cam.id}` });
    const bright = el('input', { type: 'range', min: 0.3, max: 3, step: 0.05, value: 1, title: 'brightness' });
    const contrast = el('input', { type: 'range', min: 0.3, max: 3, step: 0.05, value: 1, title: 'contrast' });
    const box = el('div', { class: 'view' }, canvas,
      el('span', { class: 'label' }, `${cam.name} · ${cam.width_px}×${cam.height_px}`),
      el('span', { class: 'adjust' }, '☀', bright, '◐', contrast));
    this.viewsEl.append(box);
    const conv = convert(this.trial.image_convention, cam.height_px);
    const view = { cam, index, canvas, box, conv, zoom: 1, cx: cam.width_px / 2, cy: cam.height_px / 2, fitted: false, bright: 1, contrast: 1, mouse: null };
    bright.addEventListener('input', () => { view.bright = Number(bright.value); this.draw(view); });
    contrast.addEventListener('input', () => { view.contrast = Number(contrast.value); this.draw(view); });
    canvas.addEventListener('wheel', (e) => { e.preventDefault(); this.zoomAt(view, e.deltaY < 0 ? 1.25 : 0.8, e); }, { passive: false });
    canvas.addEventListener('mousedown', (e) => this.mouseDown(view, e));
    canvas.addEventListener('mousemove', (e) => { view.mouse = this.toImage(view, e); this.hovered = view; this.markActive(); });
    canvas.addEventListener('contextmenu', (e) => {
      e.preventDefault();
      if (this.trace) this.traceRemove(view, this.toImage(view, e)); else this.removeNear(view, this.toImage(view, e));
    });
    return view;
  }

  markActive() {
    for (const v of this.views) v.box.classList.toggle('active', v === this.hovered);
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    for (const v of this.views) {
      const r = v.canvas.getBoundingClientRect();
      v.w = r.width; v.h = r.height;
      v.canvas.width = Math.max(1, Math.round(r.width * dpr));
      v.canvas.height = Math.max(1, Math.round(r.height * dpr));
      v.dpr = dpr;
      if (!v.fitted && r.width > 0) { this.fit(v); v.fitted = true; }
    }
    this.drawAll();
  }

  fit(v) {
    v.zoom = Math.min(v.w / v.cam.width_px, v.h / v.cam.height_px) || 1;
    v.cx = v.cam.width_px / 2;
    v.cy = v.cam.height_px / 2;
  }

  /** Mouse event → pixel space of the view's image. */
  toImage(v, e) {
    const r = v.canvas.getBoundingClientRect();
    const sx = e.clientX - r.left, sy = e.clientY - r.top;
    return [(sx - v.w / 2) / v.zoom + v.cx, (sy - v.h / 2) / v.zoom + v.cy];
  }

  toScreen(v, [x, y]) { return [(x - v.cx) * v.zoom + v.w / 2, (y - v.cy) * v.zoom + v.h / 2]; }

  zoomAt(v, factor, e) {
    const before = e ? this.toImage(v, e) : [v.cx, v.cy];
    v.zoom = Math.min(64, Math.max(0.05, v.zoom * factor));
    if (e) {
      const after = this.toImage(v, e);
      v.cx += before[0] - after[0];
      v.cy += before[1] - after[1];
    }
    this.draw(v);
  }

  // ---------- state ----------

  get marker() { return this.markers[this.current].name; }

  clicksOf(marker, frame = this.frame) {
    const out = [];
    for (const v of this.views) {
      const uv = this.points.get(key(frame, marker, v.cam.id));
      if (uv) out.push({ camera_id: v.cam.id, u: uv[0], v: uv[1] });
    }
    return out;
  }

  firstUnfinishedFrame() {
    for (let f = 0; f < this.trial.frame_count; f++) {
      for (const m of this.markers) if (this.clicksOf(m.name, f).length < 2) return f;
    }
    return 0;
  }

  setFrame(f) {
    const last = Math.max(0, this.trial.frame_count - 1);
    this.frame = Math.min(last, Math.max(0, f));
    this.slider.value = this.frame;
    this.frameEl.textContent = `frame ${this.frame + 1} / ${this.trial.frame_count}`;
    this.triangulated.clear();
    for (const v of this.views) this.loadImage(v.cam, this.frame);
    for (let k = 1; k <= 3; k++) for (const v of this.views) this.loadImage(v.cam, this.frame + k);
    this.refreshAids();
    this.renderMarkers();
    this.drawAll();
  }

  step(n) { this.setFrame(this.frame + n); }

  setMarker(i) {
    this.current = (i + this.markers.length) % this.markers.length;
    this.renderMarkers();
    this.refreshAids();
    this.drawAll();
  }

  /** Camera `camId`'s whole-frame offset: trial frame G is its camera frame G + offset. */
  offsetOf(camId) { return this.whole.get(camId) || 0; }

  loadImage(cam, frame) {
    if (frame < 0 || frame >= this.trial.frame_count) return;
    const k = `${cam.id}|${frame}`;
    if (this.images.has(k)) return;
    const img = new Image();
    img.decoding = 'async';
    this.images.set(k, img);
    img.onload = () => { if (frame === this.frame) this.drawAll(); };
    img.onerror = () => { this.images.set(k, 'missing'); if (frame === this.frame) this.drawAll(); };
    img.src = frameUrl(cam.id, frame + this.offsetOf(cam.id));
    if (this.images.size > 400) this.images.delete(this.images.keys().next().value);
  }

  // ---------- editing ----------

  /** Sets (uv in the trial's convention) or clears (null) one click, queues it, and remembers the old value for undo. */
  write(frame, marker, camId, uv, { record = true } = {}) {
    if (!this.editable) { toast('This digitization is read only.', true); return; }
    const k = key(frame, marker, camId);
    const old = this.points.get(k) || null;
    if (record) this.undo.push({ frame, marker, camId, uv: old });
    if (this.undo.length > 500) this.undo.shift();
    if (uv) this.points.set(k, uv); else this.points.delete(k);
    this.pending.set(k, uv ? { marker, camera_id: camId, frame, u: uv[0], v: uv[1] } : { delete: true, marker, camera_id: camId, frame });
    this.persistPending();
    this.showSaveState();
    if (frame === this.frame) { this.triangulated.delete(marker); this.refreshAids(); }
    this.renderMarkers();
    this.drawAll();
  }

  place(view, p) {
    const uv = view.conv.fromP(p[0], p[1]);
    this.write(this.frame, this.marker, view.cam.id, uv);
    if (this.autoAdvance === 'marker') this.setMarker(this.current + 1);
    else if (this.autoAdvance === 'frame') this.step(1);
  }

  nearest(view, p) {
    let best = null, bestD = NEAR_PX;
    for (const m of this.markers) {
      const uv = this.points.get(key(this.frame, m.name, view.cam.id));
      if (!uv) continue;
      const [x, y] = view.conv.toP(uv[0], uv[1]);
      const dist = Math.hypot(x - p[0], y - p[1]) * view.zoom;
      if (dist < bestD) { bestD = dist; best = m.name; }
    }
    return best;
  }

  removeNear(view, p) {
    const name = this.nearest(view, p) || this.marker;
    if (!this.points.has(key(this.frame, name, view.cam.id))) return;
    this.write(this.frame, name, view.cam.id, null);
  }

  mouseDown(view, e) {
    if (e.button === 2) return;
    e.preventDefault();
    if (this.trace && e.button === 0) { this.traceDown(view, e); return; }
    const start = this.toImage(view, e);
    const startScreen = [e.clientX, e.clientY];
    const grabbed = e.button === 0 && this.editable ? this.nearest(view, start) : null;
    if (grabbed) this.setMarker(this.markers.findIndex((m) => m.name === grabbed));
    let moved = false;
    const origin = grabbed ? this.points.get(key(this.frame, grabbed, view.cam.id)) : null;
    const move = (ev) => {
      if (Math.hypot(ev.clientX - startScreen[0], ev.clientY - startScreen[1]) > 3) moved = true;
      if (!moved) return;
      if (grabbed) {
        const p = this.toImage(view, ev);
        this.points.set(key(this.frame, grabbed, view.cam.id), view.conv.fromP(p[0], p[1]));
        this.draw(view);
      } else {
        view.cx -= (ev.movementX || 0) / view.zoom;
        view.cy -= (ev.movementY || 0) / view.zoom;
        this.draw(view);
      }
    };
    const up = (ev) => {
      window.removeEventListener('mousemove', move);
      window.removeEventListener('mouseup', up);
      if (grabbed && moved) {
        const p = this.toImage(view, ev);
        this.points.set(key(this.frame, grabbed, view.cam.id), origin);
        this.write(this.frame, grabbed, view.cam.id, view.conv.fromP(p[0], p[1]));
      } else if (!moved && e.button === 0 && !grabbed) {
        this.place(view, start);
      }
    };
    window.addEventListener('mousemove', move);
    window.addEventListener('mouseup', up);
  }

  undoLast() {
    const u = this.undo.pop();
    if (!u) { toast('Nothing to undo.'); return; }
    this.write(u.frame, u.marker, u.camId, u.uv, { record: false });
    if (u.frame !== this.frame) this.setFrame(u.frame);
  }

  nudge(dx, dy) {
    const v = this.hovered || this.views[0];
    const uv = this.points.get(key(this.frame, this.marker, v.cam.id));
    if (!uv) return;
    const [x, y] = v.conv.toP(uv[0], uv[1]);
    this.write(this.frame, this.marker, v.cam.id, v.conv.fromP(x + dx, y + dy));
  }

  jumpToData(end) {
    let found = null;
    for (let f = 0; f < this.trial.frame_count; f++) {
      if (this.clicksOf(this.marker, f).length) { if (!end) { found = f; break; } found = f; }
    }
    if (found !== null) this.setFrame(found);
  }

  async complete() {
    try {
      await this.flush(true);
      if (this.pending.size) { toast('Unsaved clicks remain; try again when saved.', true); return; }
      const r = await api('PATCH', `/digitizations/${this.dig.id}`, { body: { state: 'completed' }, headers: { 'If-Match': `"v${this.version}"` } });
      this.version = r.version;
      toast('Marked completed.');
      location.hash = `#/trials/${this.trial.id}`;
    } catch (e) { toast(describe(e), true); }
  }

  // ---------- keys ----------

  key(e) {
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) {
      if (e.key !== 'Escape') return;
    }
    if (document.querySelector('.overlay')) {
      if (e.key === 'Escape' || e.key === '?') document.querySelector('.overlay').remove();
      return;
    }
    const v = this.hovered || this.views[0];
    const k = e.key;
    const handled = (() => {
      if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === 'z') { this.undoLast(); return true; }
      if (e.ctrlKey || e.metaKey || e.altKey) return false;
      switch (k) {
        case 'f': case 'ArrowRight': this.step(1); return true;
        case 'b': case 'ArrowLeft': this.step(-1); return true;
        case 'F': this.step(BIG_STEP); return true;
        case 'B': this.step(-BIG_STEP); return true;
        case '.': case 'ArrowDown': this.setMarker(this.current + 1); return true;
        case ',': case 'ArrowUp': this.setMarker(this.current - 1); return true;
        case '<': this.jumpToData(false); return true;
        case '>': this.jumpToData(true); return true;
        case '=': case '+': this.zoomAt(v, 1.25, null); return true;
        case '-': this.zoomAt(v, 0.8, null); return true;
        case 'r': this.fit(v); this.draw(v); return true;
        case ' ': if (v.mouse) this.place(v, v.mouse); return true;
        case 'z': case 'Delete': case 'Backspace':
          if (this.points.has(key(this.frame, this.marker, v.cam.id))) this.write(this.frame, this.marker, v.cam.id, null);
          return true;
        case 'U': this.undoLast(); return true;
        case 'i': case '8': this.nudge(0, -NUDGE_PX); return true;
        case 'm': case '2': this.nudge(0, NUDGE_PX); return true;
        case 'j': case '4': this.nudge(-NUDGE_PX, 0); return true;
        case 'k': case '6': this.nudge(NUDGE_PX, 0); return true;
        case 'a': {
          const order = ['off', 'marker', 'frame'];
          this.autoAdvance = order[(order.indexOf(this.autoAdvance) + 1) % 3];
          this.autoEl.value = this.autoAdvance;
          localStorage.setItem('nodus.autoAdvance', this.autoAdvance);
          toast(`auto-advance: ${this.autoAdvance}`);
          return true;
        }
        case '?': case 'h': this.help(); return true;
        case 't': if (this.canTrace) this.setTrace(!this.trace); return true;
        case 'Enter': if (this.trace) this.traceSave(v); return true;
        case 'Escape': if (this.trace) this.traceRevert(v); return true;
        default: return false;
      }
    })();
    if (handled) e.preventDefault();
  }

  help() {
    const keys = [
      ['click', 'place the current marker (drag a point to move it)'],
      ['right-click, z, Del', 'remove the click under the pointer / of the current marker'],
      ['space', 'place the current marker at the pointer'],
      ['f / b, → / ←', 'next / previous frame'],
      [`F / B`, `${BIG_STEP} frames forward / back`],
      ['. / , , ↓ / ↑', 'next / previous marker'],
      ['< / >', "first / last frame with this marker's data"],
      ['wheel, = / -', 'zoom in / out in the view under the pointer'],
      ['r', 'reset the zoom'],
      ['drag (empty), middle-drag', 'pan'],
      ['i j k m, 8 4 6 2', 'nudge the current click by 0.5 px'],
      ['U, Ctrl+Z', 'undo the last edit'],
      ['a', 'auto-advance: off → marker → frame'],
      ['t', 'trace a wing outline (polygon mask); Enter saves, Esc reverts'],
      ['?', 'this help (Esc closes)'],
    ];
    const o = el('div', { class: 'overlay', id: 'help', onclick: (e) => { if (e.target === o) o.remove(); } },
      el('div', { class: 'card' }, el('h1', {}, 'Digitizer keys'),
        el('div', { class: 'keys' }, ...keys.flatMap(([k, d]) => [el('kbd', {}, k), el('span', {}, d)])),
        el('p', { class: 'muted' }, 'Keys follow DLTdv8 where it has one. Work saves itself every few seconds; the indicator at the top says whether everything is saved.')));
    document.body.append(o);
  }

  // ---------- tracing ----------

  setTrace(on) {
    this.trace = on;
    document.getElementById('trace-mode').checked = on;
    document.getElementById('trace-help').style.display = on ? '' : 'none';
    this.drawAll();
  }

  poly(view, create = false) {
    const k = `${view.cam.id}|${this.frame}|${this.traceWing}`;
    if (!this.polys.has(k) && create) this.polys.set(k, { polygon: [], saved: null, dirty: false, source: 'polygon' });
    const p = this.polys.get(k);
    if (p && !p.polygon && create) p.polygon = [];
    return p;
  }

  nearestVertex(view, p) {
    const poly = this.poly(view);
    if (!poly || !poly.polygon) return -1;
    let best = -1, bestD = NEAR_PX;
    poly.polygon.forEach((q, i) => {
      const [x, y] = view.conv.toP(q[0], q[1]);
      const d = Math.hypot(x - p[0], y - p[1]) * view.zoom;
      if (d < bestD) { bestD = d; best = i; }
    });
    return best;
  }

  traceDown(view, e) {
    const start = this.toImage(view, e);
    const startScreen = [e.clientX, e.clientY];
    const vi = this.nearestVertex(view, start);
    let moved = false;
    const move = (ev) => {
      if (Math.hypot(ev.clientX - startScreen[0], ev.clientY - startScreen[1]) > 3) moved = true;
      if (!moved) return;
      if (vi >= 0) {
        const p = this.toImage(view, ev);
        const poly = this.poly(view);
        poly.polygon[vi] = view.conv.fromP(p[0], p[1]);
        poly.dirty = true;
      } else {
        view.cx -= (ev.movementX || 0) / view.zoom;
        view.cy -= (ev.movementY || 0) / view.zoom;
      }
      this.draw(view);
    };
    const up = () => {
      window.removeEventListener('mousemove', move);
      window.removeEventListener('mouseup', up);
      if (!moved && vi < 0) {
        const poly = this.poly(view, true);
        poly.polygon.push(view.conv.fromP(start[0], start[1]));
        poly.dirty = true;
        this.draw(view);
      }
    };
    window.addEventListener('mousemove', move);
    window.addEventListener('mouseup', up);
  }

  traceRemove(view, p) {
    const vi = this.nearestVertex(view, p);
    if (vi < 0) return;
    const poly = this.poly(view);
    poly.polygon.splice(vi, 1);
    poly.dirty = true;
    this.draw(view);
  }

  traceRevert(view) {
    const poly = this.poly(view);
    if (!poly) return;
    poly.polygon = poly.saved ? poly.saved.map((q) => q.slice()) : (poly.source === 'png' ? null : []);
    poly.dirty = false;
    this.draw(view);
  }

  async traceSave(view) {
    const poly = this.poly(view);
    if (!poly || !poly.polygon || poly.polygon.length < 3) { toast('A mask needs at least 3 vertices.', true); return; }
    const url = `/cameras/${view.cam.id}/frames/${this.frame + this.offsetOf(view.cam.id)}/masks/${encodeURIComponent(this.traceWing)}`;
    try {
      await api('PUT', url, { body: { polygon: poly.polygon } });
      poly.saved = poly.polygon.map((q) => q.slice());
      poly.dirty = false;
      poly.source = 'polygon';
      toast(`Saved the ${this.traceWing} mask of ${view.cam.name}, frame ${this.frame + 1}.`);
      view.canvas.dataset.maskSaved = `${this.frame}|${this.traceWing}`;
    } catch (e) { toast(describe(e), true); }
    this.draw(view);
  }

  /** Traced outlines of this view and frame: the wing being traced bright, the others faint. */
  drawMasks(v, ctx, screenOf) {
    if (!this.trace) return;
    for (const w of this.wingNames) {
      const poly = this.polys.get(`${v.cam.id}|${this.frame}|${w}`);
      if (!poly || !poly.polygon || !poly.polygon.length) continue;
      const active = w === this.traceWing;
      ctx.beginPath();
      poly.polygon.forEach((q, i) => { const [x, y] = screenOf(q); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
      ctx.closePath();
      ctx.fillStyle = active ? (poly.dirty ? 'rgba(255, 160, 60, .18)' : 'rgba(80, 200, 255, .16)') : 'rgba(255, 255, 255, .05)';
      ctx.fill('evenodd');
      ctx.strokeStyle = active ? (poly.dirty ? '#ffa03c' : '#50c8ff') : 'rgba(255, 255, 255, .35)';
      ctx.lineWidth = active ? 1.5 : 1;
      ctx.stroke();
      if (active) {
        ctx.fillStyle = ctx.strokeStyle;
        for (const q of poly.polygon) { const [x, y] = screenOf(q); ctx.fillRect(x - 3, y - 3, 6, 6); }
      }
    }
  }


  // ---------- aids ----------

  async refreshAids() {
    if (this.blind || !this.calibration) { this.renderResidual(); return; }
    const frame = this.frame, marker = this.marker;
    const clicks = this.clicksOf(marker);
    const inCal = new Set(this.calibration.cameras.map((c) => c.camera_id));
    await Promise.all(clicks.filter((c) => inCal.has(c.camera_id)).map(async (c) => {
      const k = `${c.camera_id}|${c.u}|${c.v}`;
      if (this.epipolar.has(k)) return;
      this.epipolar.set(k, []);
      try {
        const r = await api('POST', `/calibrations/${this.calibration.id}/epipolar`, { body: c });
        this.epipolar.set(k, r.lines);
      } catch (e) { this.epipolar.delete(k); if (!isNetworkError(e)) console.warn(describe(e)); }
    }));
    const usable = clicks.filter((c) => inCal.has(c.camera_id));
    if (usable.length >= 2 && !this.triangulated.has(marker)) {
      try {
        const r = await api('POST', `/calibrations/${this.calibration.id}/triangulate`, { body: { points: [usable] } });
        if (frame === this.frame) this.triangulated.set(marker, r.results[0]);
      } catch (e) { if (!isNetworkError(e)) console.warn(describe(e)); }
    }
    if (frame === this.frame && marker === this.marker) { this.renderResidual(); this.drawAll(); }
  }

  renderResidual() {
    const t = this.triangulated.get(this.marker);
    const n = this.clicksOf(this.marker).length;
    const m = this.markers[this.current];
    let text = `${m.name} (${m.wing}) · ${n} view${n === 1 ? '' : 's'}`;
    if (!this.blind && t) {
      text += t.xyz_mm ? ` · residual ${t.residual_px.toFixed(2)} px` : ` · ${t.error}`;
      if (t.outlier_camera_id != null) {
        const cam = this.cameras.find((c) => c.id === t.outlier_camera_id);
        text += ` · check ${cam ? cam.name : t.outlier_camera_id} (${t.residual_without_outlier_px.toFixed(2)} px without it)`;
      }
    }
    this.residualEl.textContent = text;
  }

  renderMarkers() {
    clear(this.markerList);
    let wing = null;
    this.markers.forEach((m, i) => {
      if (m.wing !== wing) { wing = m.wing; this.markerList.append(el('h3', {}, wing)); }
      const n = this.clicksOf(m.name).length;
      const row = el('div', { class: `marker${i === this.current ? ' current' : ''}${n >= 2 ? ' done' : n === 1 ? ' partial' : ''}`, 'data-marker': m.name, onclick: () => this.setMarker(i) },
        el('span', { class: 'name' }, m.name), el('span', { class: 'n' }, `${n}/${this.views.length}`));
      this.markerList.append(row);
      if (i === this.current) requestAnimationFrame(() => row.scrollIntoView({ block: 'nearest' }));
    });
    this.renderResidual();
  }

  // ---------- drawing ----------

  drawAll() { for (const v of this.views) this.draw(v); }

  draw(v) {
    const ctx = v.canvas.getContext('2d');
    ctx.setTransform(v.dpr || 1, 0, 0, v.dpr || 1, 0, 0);
    ctx.fillStyle = '#0b0c0e';
    ctx.fillRect(0, 0, v.w, v.h);
    const [x0, y0] = this.toScreen(v, [0, 0]);
    const W = v.cam.width_px * v.zoom, H = v.cam.height_px * v.zoom;
    const img = this.images.get(`${v.cam.id}|${this.frame}`);
    if (img && img !== 'missing' && img.complete && img.naturalWidth) {
      ctx.save();
      ctx.imageSmoothingEnabled = v.zoom < 2;
      ctx.filter = `brightness(${v.bright}) contrast(${v.contrast})`;
      ctx.drawImage(img, x0, y0, W, H);
      ctx.restore();
    } else {
      ctx.fillStyle = '#202328';
      ctx.fillRect(x0, y0, W, H);
      ctx.fillStyle = '#6b7480';
      ctx.font = '13px system-ui';
      ctx.fillText(img === 'missing' ? 'no image for this frame' : 'loading…', x0 + 10, y0 + 20);
    }
    const screenOf = (uv) => this.toScreen(v, v.conv.toP(uv[0], uv[1]));
    this.drawMasks(v, ctx, screenOf);
    // Epipolar lines of the current marker's clicks in the other views.
    if (!this.blind) {
      for (const c of this.clicksOf(this.marker)) {
        if (c.camera_id === v.cam.id) continue;
        const lines = this.epipolar.get(`${c.camera_id}|${c.u}|${c.v}`) || [];
        const line = lines.find((l) => l.camera_id === v.cam.id);
        if (!line || !line.segment) continue;
        const src = this.views.find((w) => w.cam.id === c.camera_id);
        ctx.strokeStyle = LINE_COLOURS[(src ? src.index : 0) % LINE_COLOURS.length];
        ctx.lineWidth = 1;
        ctx.setLineDash([6, 4]);
        ctx.beginPath();
        const a = screenOf(line.segment[0]), b = screenOf(line.segment[1]);
        ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
        ctx.stroke();
        ctx.setLineDash([]);
      }
    }
    // The current marker in neighbouring frames, faint.
    for (const df of [-2, -1, 1, 2]) {
      const uv = this.points.get(key(this.frame + df, this.marker, v.cam.id));
      if (!uv) continue;
      const [sx, sy] = screenOf(uv);
      ctx.strokeStyle = `rgba(255, 220, 90, ${df === -1 || df === 1 ? 0.45 : 0.22})`;
      ctx.beginPath(); ctx.arc(sx, sy, 4, 0, 2 * Math.PI); ctx.stroke();
    }
    // This frame's clicks.
    ctx.font = '11px system-ui';
    for (const m of this.markers) {
      const uv = this.points.get(key(this.frame, m.name, v.cam.id));
      if (!uv) continue;
      const [sx, sy] = screenOf(uv);
      const cur = m.name === this.marker;
      ctx.strokeStyle = cur ? '#ffe066' : '#ff5e5e';
      ctx.lineWidth = cur ? 2 : 1.2;
      ctx.beginPath(); ctx.arc(sx, sy, cur ? 6 : 4, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(sx - 2, sy); ctx.lineTo(sx + 2, sy); ctx.moveTo(sx, sy - 2); ctx.lineTo(sx, sy + 2); ctx.stroke();
      ctx.fillStyle = cur ? '#ffe066' : 'rgba(255, 150, 150, .9)';
      ctx.fillText(m.name, sx + 7, sy - 6);
    }
    // The reprojected 3D point (green diamond), where the marker has ≥ 2 views.
    const t = this.triangulated.get(this.marker);
    const calCam = this.calibration && this.calibration.cameras.find((c) => c.camera_id === v.cam.id);
    if (!this.blind && t && t.xyz_mm && calCam && !calCam.profile) {
      const [sx, sy] = screenOf(project(calCam.dlt, t.xyz_mm));
      ctx.strokeStyle = '#3ee07f';
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.moveTo(sx, sy - 7); ctx.lineTo(sx + 7, sy); ctx.lineTo(sx, sy + 7); ctx.lineTo(sx - 7, sy); ctx.closePath();
      ctx.stroke();
      v.canvas.dataset.reprojected = `${sx.toFixed(1)},${sy.toFixed(1)}`;
    } else {
      delete v.canvas.dataset.reprojected;
    }
    v.canvas.dataset.epipolar = this.blind ? '0' : String(this.clicksOf(this.marker).filter((c) => c.camera_id !== v.cam.id && (this.epipolar.get(`${c.camera_id}|${c.u}|${c.v}`) || []).some((l) => l.camera_id === v.cam.id && l.segment)).length);
  }

  // ---------- saving ----------

  restorePending() {
    try {
      const saved = JSON.parse(localStorage.getItem(this.storeKey) || 'null');
      if (!saved || !Array.isArray(saved.ops)) return;
      for (const op of saved.ops) {
        const k = key(op.frame, op.marker, op.camera_id);
        this.pending.set(k, op);
        if (op.delete) this.points.delete(k); else this.points.set(k, [op.u, op.v]);
      }
      if (saved.ops.length) toast(`${saved.ops.length} unsaved click${saved.ops.length === 1 ? '' : 's'} restored from this browser; saving…`);
    } catch (e) { console.warn('could not read the local queue', e); }
  }

  persistPending() {
    if (this.pending.size) localStorage.setItem(this.storeKey, JSON.stringify({ version: this.version, ops: [...this.pending.values()] }));
    else localStorage.removeItem(this.storeKey);
  }

  showSaveState() {
    const s = document.getElementById('save-state');
    if (!s) return;
    const n = this.pending.size;
    if (this.conflict) { s.className = 'error'; s.textContent = 'Conflict: not saved'; }
    else if (this.offline) { s.className = 'error'; s.textContent = `Offline: ${n} unsaved (kept in this browser)`; }
    else if (this.saving) { s.className = 'pending'; s.textContent = `Saving ${n}…`; }
    else if (n) { s.className = 'pending'; s.textContent = `${n} unsaved`; }
    else { s.className = 'saved'; s.textContent = 'All changes saved'; }
  }

  /** Sends the queue as one batch; `force` waits for an in-flight batch first. */
  async flush(force = false) {
    if (this.saving) { if (!force) return; while (this.saving) await new Promise((r) => setTimeout(r, 50)); }
    if (!this.pending.size || this.conflict) { this.showSaveState(); return; }
    const batch = [...this.pending.entries()].slice(0, 5000);
    const body = { upserts: [], deletes: [] };
    for (const [, op] of batch) {
      if (op.delete) body.deletes.push({ marker: op.marker, camera_id: op.camera_id, frame: op.frame });
      else body.upserts.push({ marker: op.marker, camera_id: op.camera_id, frame: op.frame, u: op.u, v: op.v });
    }
    this.saving = true;
    this.showSaveState();
    try {
      const r = await api('PATCH', `/digitizations/${this.dig.id}/points`, { body, headers: { 'If-Match': `"v${this.version}"` } });
      this.version = r.version;
      this.offline = false;
      for (const [k, op] of batch) if (this.pending.get(k) === op) this.pending.delete(k);
      this.persistPending();
    } catch (e) {
      if (isNetworkError(e)) { this.offline = true; }
      else if (e.status === 412) { await this.resolveStale(batch); }
      else { this.showConflict(`Saving failed: ${describe(e)}. Your clicks are kept in this browser.`); }
    } finally {
      this.saving = false;
      this.showSaveState();
    }
  }

  /**
   * The server's version moved past ours. If the server already holds exactly what we were
   * sending (our own earlier batch whose answer was lost), adopt its version; otherwise someone
   * else wrote: show the conflict and let the operator choose.
   */
  async resolveStale(batch) {
    const res = await api('GET', `/digitizations/${this.dig.id}/points`, { raw: true });
    const server = new Map((await res.json()).points.map((p) => [key(p.frame, p.marker, p.camera_id), [p.u, p.v]]));
    const serverVersion = Number((res.headers.get('ETag') || '').replace(/\D/g, ''));
    const same = batch.every(([k, op]) => (op.delete ? !server.has(k) : server.has(k) && server.get(k)[0] === op.u && server.get(k)[1] === op.v));
    if (same) {
      this.version = serverVersion;
      for (const [k, op] of batch) if (this.pending.get(k) === op) this.pending.delete(k);
      this.persistPending();
      return;
    }
    this.conflict = true;
    this.serverSnapshot = { server, serverVersion };
    this.showConflict(`Someone else changed this digitization (now version ${serverVersion}). Your ${this.pending.size} unsaved clicks are kept in this browser.`, true);
  }

  /** Takes the other writer's clicks everywhere except where this browser has unsaved ones, then saves those. */
  keepMine() {
    const { server, serverVersion } = this.serverSnapshot;
    for (const k of [...this.points.keys()]) if (!this.pending.has(k) && !server.has(k)) this.points.delete(k);
    for (const [k, uv] of server) if (!this.pending.has(k)) this.points.set(k, uv);
    this.version = serverVersion;
    this.conflict = false;
    this.banner.style.display = 'none';
    this.renderMarkers();
    this.drawAll();
    this.flush();
  }

  showConflict(text, choices = false) {
    clear(this.banner);
    this.banner.style.display = '';
    this.banner.append(text, ' ');
    if (choices) {
      this.banner.append(
        el('button', { id: 'keep-mine', onclick: () => this.keepMine() }, 'Keep mine (overwrite those clicks)'), ' ',
        el('button', { id: 'take-theirs', onclick: () => { this.pending.clear(); this.persistPending(); this.conflict = false; location.reload(); } }, 'Discard mine and reload'));
    } else {
      this.banner.append(el('button', { onclick: () => { this.banner.style.display = 'none'; } }, 'Dismiss'));
    }
    this.showSaveState();
  }
}
