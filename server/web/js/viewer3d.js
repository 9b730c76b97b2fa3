// The 3D viewer: the reconstruction's wings (binary glTF from GET /reconstructions/{id}/wings.glb,
// one mesh per wing, one morph target per fitted frame) played through the stroke, coloured by
// signed distance to each wing's least-squares plane Ω in that frame (diverging colour map,
// symmetric limits over the trial, mm), with a toggle to the rigid baselines, and a toggle to
// the mesosurface (GET …/mesosurface.glb: the wings displaced by their templates' height maps,
// with the venation texture; a note says why when the templates have neither).
//
// For display, Ω is recomputed here from the shown triangles (area-weighted centroid and
// covariance of the triangle centroids; the normal is the covariance's least eigenvector), so
// the colours need no second download; the numbers Nodus reports come from the server's plane.

import * as THREE from '../vendor/three/three.module.min.js';
import { GLTFLoader } from '../vendor/three/GLTFLoader.js';
import { OrbitControls } from '../vendor/three/OrbitControls.js';
import { el } from './ui.js';

/** Eigen-decomposition of a symmetric 3×3 matrix (cyclic Jacobi); returns the least eigenvector. */
function leastEigenvector(m) {
  const a = m.map((r) => r.slice());
  const v = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  for (let sweep = 0; sweep < 30; sweep++) {
    const off = a[0][1] ** 2 + a[0][2] ** 2 + a[1][2] ** 2;
    if (off < 1e-30) break;
    for (const [p, q] of [[0, 1], [0, 2], [1, 2]]) {
      if (Math.abs(a[p][q]) < 1e-300) continue;
      const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
      const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
      const c = 1 / Math.sqrt(t * t + 1), s = t * c;
      for (let k = 0; k < 3; k++) {
        const akp = a[k][p], akq = a[k][q];
        a[k][p] = c * akp - s * akq; a[k][q] = s * akp + c * akq;
      }
      for (let k = 0; k < 3; k++) {
        const apk = a[p][k], aqk = a[q][k];
        a[p][k] = c * apk - s * aqk; a[q][k] = s * apk + c * aqk;
      }
      for (let k = 0; k < 3; k++) {
        const vkp = v[k][p], vkq = v[k][q];
        v[k][p] = c * vkp - s * vkq; v[k][q] = s * vkp + c * vkq;
      }
    }
  }
  let i = 0;
  for (let k = 1; k < 3; k++) if (a[k][k] < a[i][i]) i = k;
  return [v[0][i], v[1][i], v[2][i]];
}

/** Signed distances (same units as `pos`) of every vertex to the area-weighted plane of the triangles. */
function distancesToPlane(pos, index) {
  let area = 0;
  const mu = [0, 0, 0];
  const tri = [];
  for (let t = 0; t < index.length; t += 3) {
    const [i, j, k] = [index[t] * 3, index[t + 1] * 3, index[t + 2] * 3];
    const e1 = [pos[j] - pos[i], pos[j + 1] - pos[i + 1], pos[j + 2] - pos[i + 2]];
    const e2 = [pos[k] - pos[i], pos[k + 1] - pos[i + 1], pos[k + 2] - pos[i + 2]];
    const cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
    const A = 0.5 * Math.hypot(cx, cy, cz);
    const c = [(pos[i] + pos[j] + pos[k]) / 3, (pos[i + 1] + pos[j + 1] + pos[k + 1]) / 3, (pos[i + 2] + pos[j + 2] + pos[k + 2]) / 3];
    tri.push([A, c]);
    area += A;
    for (let d = 0; d < 3; d++) mu[d] += A * c[d];
  }
  for (let d = 0; d < 3; d++) mu[d] /= area || 1;
  const C = [[0, 0, 0], [0, 0, 0], [0, 0, 0]];
  for (const [A, c] of tri) {
    for (let r = 0; r < 3; r++) for (let s = 0; s < 3; s++) C[r][s] += A * (c[r] - mu[r]) * (c[s] - mu[s]);
  }
  const n = leastEigenvector(C);
  const out = new Float32Array(pos.length / 3);
  for (let v = 0; v < out.length; v++) {
    out[v] = (pos[3 * v] - mu[0]) * n[0] + (pos[3 * v + 1] - mu[1]) * n[1] + (pos[3 * v + 2] - mu[2]) * n[2];
  }
  return out;
}

/** Diverging blue–white–red for t in [−1, 1]. */
function diverging(t, out, o) {
  const x = Math.max(-1, Math.min(1, t));
  const lo = [0.23, 0.30, 0.75], mid = [0.87, 0.87, 0.87], hi = [0.71, 0.02, 0.15];
  const [a, b, f] = x < 0 ? [mid, lo, -x] : [mid, hi, x];
  for (let d = 0; d < 3; d++) out[o + d] = a[d] + (b[d] - a[d]) * f;
}

export class WingViewer {
  constructor(box, base, frameRateHz) {
    Object.assign(this, { box, base, frameRateHz });
    this.baseline = 'deformable';
    this.frame = 0;
    this.playing = false;
    this.wings = [];
    // Throws without WebGL; the page shows the reason instead of the viewer.
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x101317);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);
    this.camera = new THREE.PerspectiveCamera(35, 16 / 9, 1e-4, 10);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.slider = el('input', { type: 'range', min: 0, max: 0, value: 0, id: 'viewer-frame' });
    this.slider.addEventListener('input', () => this.show(Number(this.slider.value)));
    this.frameLabel = el('span', { class: 'frame' });
    this.legend = el('span', { class: 'legend' });
    const select = el('select', { id: 'viewer-baseline', title: 'the deformable fit or a rigid baseline' },
      ...[['deformable', 'deformable fit'], ['paper', 'rigid: paper'], ['best-fit', 'rigid: best fit']].map(([v, t]) => el('option', { value: v }, t)));
    select.addEventListener('change', () => { this.baseline = select.value; this.load(); });
    this.meso = false;
    this.baselineSelect = select;
    this.mesoToggle = el('input', { type: 'checkbox', id: 'viewer-meso' });
    this.mesoToggle.addEventListener('change', () => { this.meso = this.mesoToggle.checked; this.load(); });
    const meso = el('label', { title: 'the wings displaced by their height maps, with the venation texture' }, this.mesoToggle, ' corrugation + venation');
    this.note = el('span', { class: 'muted', id: 'viewer-note' });
    const play = el('button', { id: 'viewer-play', onclick: () => { this.playing = !this.playing; play.textContent = this.playing ? '❚❚' : '▶'; } }, '▶');
    this.status = el('span', { class: 'muted' }, 'loading…');
    box.append(this.renderer.domElement, el('div', { class: 'viewer-bar' }, play, this.frameLabel, this.slider, select, meso, this.legend, this.status, this.note));
    this.resize = () => {
      const w = box.clientWidth || 800, h = Math.round(w * 9 / 16 > 560 ? 560 : w * 9 / 16);
      this.renderer.setSize(w, h);
      this.camera.aspect = w / h;
      this.camera.updateProjectionMatrix();
    };
    window.addEventListener('resize', this.resize);
    this.resize();
    let last = 0;
    this.renderer.setAnimationLoop((t) => {
      if (this.playing && this.frames && this.frames.length && t - last > 1000 / 30) {
        last = t;
        const i = (this.frames.indexOf(this.frame) + 1) % this.frames.length;
        this.show(this.frames[i]);
      }
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
    });
  }

  dispose() {
    this.renderer.setAnimationLoop(null);
    window.removeEventListener('resize', this.resize);
    this.renderer.dispose();
  }

  async load() {
    this.status.textContent = 'loading…';
    if (this.shown) this.scene.remove(this.shown);
    this.wings = [];
    this.note.textContent = '';
    let gltf = null;
    if (this.meso) {
      const res = await fetch(`${this.base}/mesosurface.glb`);
      if (res.ok) {
        gltf = await new GLTFLoader().parseAsync(await res.arrayBuffer(), '');
      } else {
        let why = `HTTP ${res.status}`;
        try { why = (await res.json()).detail || why; } catch (_) { /* not a problem body */ }
        this.meso = false;
        this.mesoToggle.checked = false;
        this.note.textContent = `corrugation + venation unavailable: ${why}`;
      }
    }
    this.baselineSelect.disabled = this.meso;
    if (!gltf) gltf = await new GLTFLoader().loadAsync(`${this.base}/wings.glb?baseline=${this.baseline}`);
    const textured = this.meso;
    const frames = new Set();
    gltf.scene.traverse((o) => {
      if (!o.isMesh) return;
      const g = o.geometry;
      const base = Float32Array.from(g.attributes.position.array);
      const targets = g.morphAttributes.position || [];
      const dict = o.morphTargetDictionary || {};
      const byFrame = new Map();
      for (const [name, idx] of Object.entries(dict)) {
        const f = Number(name.replace(/\D+/g, ''));
        byFrame.set(f, targets[idx].array);
        frames.add(f);
      }
      // Positions are set on the CPU per frame, so the GPU morphing is switched off.
      g.morphAttributes = {};
      o.updateMorphTargets();
      if (textured) {
        // The file's own material: the venation texture, alpha-blended, double-sided.
        o.material.side = THREE.DoubleSide;
        o.material.depthWrite = !o.material.transparent;
      } else {
        g.setAttribute('color', new THREE.BufferAttribute(new Float32Array(base.length), 3));
        o.material = new THREE.MeshStandardMaterial({ vertexColors: true, side: THREE.DoubleSide, roughness: 0.75, metalness: 0 });
      }
      const index = g.index ? g.index.array : Uint32Array.from({ length: base.length / 3 }, (_, i) => i);
      this.wings.push({ mesh: o, base, byFrame, index, name: o.name });
    });
    this.scene.add(gltf.scene);
    this.shown = gltf.scene;
    this.frames = [...frames].sort((a, b) => a - b);
    // Symmetric colour limits over every frame and wing (mm; the file is in metres).
    let maxMm = 0;
    for (const w of this.wings) {
      if (textured) continue;
      w.dist = new Map();
      for (const [f, delta] of w.byFrame) {
        const pos = new Float32Array(w.base.length);
        for (let i = 0; i < pos.length; i++) pos[i] = w.base[i] + delta[i];
        const d = distancesToPlane(pos, w.index);
        for (let i = 0; i < d.length; i++) { d[i] *= 1000; maxMm = Math.max(maxMm, Math.abs(d[i])); }
        w.dist.set(f, d);
      }
    }
    this.maxMm = maxMm || 1;
    if (textured) this.legend.replaceChildren(el('span', {}, 'mesosurface: corrugation + venation'));
    else this.legend.replaceChildren(el('span', {}, `−${this.maxMm.toFixed(2)} mm `), el('span', { class: 'ramp' }), el('span', {}, ` +${this.maxMm.toFixed(2)} mm`));
    this.slider.max = Math.max(0, this.frames.length - 1);
    if (!this.frames.includes(this.frame)) this.frame = this.frames[0] ?? 0;
    this.show(this.frame);
    this.frameCamera();
    this.status.textContent = `${this.wings.length} wings · ${this.frames.length} frames`;
    this.box.dataset.loaded = String(this.wings.length);
    this.box.dataset.meso = String(textured);
  }

  frameCamera() {
    const box = new THREE.Box3();
    for (const w of this.wings) {
      for (const [, delta] of w.byFrame) {
        for (let i = 0; i < delta.length; i += 3) box.expandByPoint(new THREE.Vector3(w.base[i] + delta[i], w.base[i + 1] + delta[i + 1], w.base[i + 2] + delta[i + 2]));
      }
    }
    if (box.isEmpty()) return;
    const c = box.getCenter(new THREE.Vector3()), r = box.getSize(new THREE.Vector3()).length() / 2;
    this.camera.position.set(c.x + 1.6 * r, c.y + 1.4 * r, c.z + 2.2 * r);
    this.camera.near = r / 100; this.camera.far = r * 100;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(c);
  }

  show(frame) {
    this.frame = frame;
    this.slider.value = Math.max(0, this.frames.indexOf(frame));
    this.frameLabel.textContent = `frame ${frame + 1} · t = ${(frame / this.frameRateHz * 1000).toFixed(1)} ms`;
    for (const w of this.wings) {
      const delta = w.byFrame.get(frame);
      w.mesh.visible = Boolean(delta);
      if (!delta) continue;
      const p = w.mesh.geometry.attributes.position, col = w.mesh.geometry.attributes.color;
      for (let i = 0; i < w.base.length; i++) p.array[i] = w.base[i] + delta[i];
      p.needsUpdate = true;
      if (w.dist) {
        const d = w.dist.get(frame);
        for (let v = 0; v < d.length; v++) diverging(d[v] / this.maxMm, col.array, 3 * v);
        col.needsUpdate = true;
      }
      w.mesh.geometry.computeVertexNormals();
      w.mesh.geometry.computeBoundingSphere();
    }
  }
}
