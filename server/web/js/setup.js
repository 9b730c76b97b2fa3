// Setting up a lab's trial in the browser (admins): a study and a trial, the trial's cameras,
// and each camera's recording (.cine, Photron .cih/.cihx + .mraw in a zip, multi-page TIFF,
// or a video where the server reads video) uploaded in resumable chunks with a progress bar.
// Every step is the documented /api/v1 call a script makes (README, "What the API does").

import { api, all, describe } from './api.js';
import { el, toast } from './ui.js';

/** Bytes per chunk of a recording upload: large enough to keep the link busy, small enough
 * that a broken connection costs little. */
export const CHUNK_BYTES = 8 << 20;

/**
 * Uploads `file` as camera `cameraId`'s recording in chunks (PUT with Content-Range),
 * resuming `underWay` (the camera's upload under way, from GET /trials/{id}/recordings) when
 * it is of the same size. Calls `onProgress(sentBytes, totalBytes)` after each chunk;
 * resolves to the stored recording's description.
 */
export async function uploadRecording(cameraId, file, onProgress, underWay = null) {
  if (!file.size) throw new Error('the file is empty');
  let start = underWay && underWay.total_bytes === file.size ? underWay.received_bytes : 0;
  const path = `/cameras/${cameraId}/recording?file_name=${encodeURIComponent(file.name)}`;
  onProgress(start, file.size);
  for (;;) {
    const end = Math.min(start + CHUNK_BYTES, file.size);
    const res = await api('PUT', path, {
      body: file.slice(start, end),
      headers: { 'Content-Type': 'application/octet-stream', 'Content-Range': `bytes ${start}-${end - 1}/${file.size}` },
    });
    onProgress(end, file.size);
    if (end >= file.size) return res;
    start = end;
  }
}

/** "phantom-cine · 500 frames · 12-bit · 3000 frames/s" for a recording's description. */
export function describeRecording(r) {
  const rate = r.frame_rate_hz ? ` · ${r.frame_rate_hz} frames/s` : '';
  return `${r.format} · ${r.frames} frames · ${r.bit_depth}-bit${rate}`;
}

/**
 * The recording cell of a camera's row: what its recording `rec` is (null: none), and for
 * admins an upload (resuming `underWay`, the camera's upload under way, if any) or a delete
 * button. `changed()` re-renders the page.
 */
export function recordingCell(camera, me, changed, rec, underWay) {
  const cell = el('div', { class: 'recording', id: `recording-${camera.id}` });
  if (rec) {
    cell.append(el('span', { class: 'recording-description' }, describeRecording(rec)));
    for (const w of rec.warnings) cell.append(el('div', { class: 'warning' }, w));
    if (me.role === 'admin') {
      cell.append(' ', el('button', {
        class: 'delete-recording',
        onclick: async () => {
          if (!confirm(`Delete ${camera.name}'s recording? Clicks stay; its frames go.`)) return;
          try { await api('DELETE', `/cameras/${camera.id}/recording`); changed(); } catch (e) { toast(describe(e), true); }
        },
      }, 'Delete'));
    }
    return cell;
  }
  if (me.role !== 'admin') {
    cell.append(el('span', { class: 'muted' }, 'no recording'));
    return cell;
  }
  const input = el('input', { type: 'file', class: 'recording-file', id: `recording-file-${camera.id}` });
  const bar = el('progress', { max: 1, value: 0, hidden: true });
  const note = el('span', { class: 'muted' }, underWay
    ? ` ${Math.round((100 * underWay.received_bytes) / underWay.total_bytes)} % of a ${underWay.total_bytes}-byte upload arrived; choose the same file to resume`
    : '');
  input.addEventListener('change', async () => {
    const file = input.files[0];
    if (!file) return;
    input.disabled = true;
    bar.hidden = false;
    try {
      const r = await uploadRecording(camera.id, file, (sent, total) => {
        bar.max = total;
        bar.value = sent;
        note.textContent = ` ${Math.round((100 * sent) / total)} %`;
      }, underWay);
      toast(`${camera.name}: ${describeRecording(r)}`);
      changed();
    } catch (e) {
      note.textContent = '';
      toast(`${camera.name}: ${describe(e)}`, true);
      input.disabled = false;
      input.value = '';
    }
  });
  cell.append(input, bar, note);
  return cell;
}

/** The "add a camera" form of a trial (admins); `added()` re-renders the page. */
export function newCameraForm(trialId, added) {
  const name = el('input', { id: 'camera-name', required: true, placeholder: 'cam1', maxlength: 100 });
  const w = el('input', { id: 'camera-width', type: 'number', min: 1, required: true, placeholder: '1024' });
  const h = el('input', { id: 'camera-height', type: 'number', min: 1, required: true, placeholder: '1024' });
  const form = el('form', { class: 'inline', id: 'new-camera' },
    el('label', {}, 'Camera ', name), el('label', {}, ' width (px) ', w), el('label', {}, ' height (px) ', h), ' ',
    el('button', { type: 'submit', id: 'add-camera' }, 'Add camera'));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    try {
      await api('POST', `/trials/${trialId}/cameras`, { body: { name: name.value, width_px: Number(w.value), height_px: Number(h.value) } });
      added();
    } catch (e) { toast(describe(e), true); }
  });
  return form;
}

/** The "new trial" form of the home page (admins): in an existing study or a new one. */
export async function newTrialForm() {
  const studies = await all('/studies');
  const study = el('select', { id: 'trial-study' },
    ...studies.map((s) => el('option', { value: s.id }, s.name)),
    el('option', { value: 'new' }, 'a new study…'));
  const studyName = el('input', { id: 'study-name', placeholder: 'new study’s name', maxlength: 200 });
  const showName = () => { studyName.hidden = study.value !== 'new'; };
  study.addEventListener('change', showName);
  if (!studies.length) study.value = 'new';
  showName();
  const name = el('input', { id: 'trial-name', required: true, maxlength: 200, placeholder: 'flight 1' });
  const species = el('input', { id: 'trial-species', maxlength: 200, placeholder: 'Erythemis simplicicollis' });
  const rate = el('input', { id: 'trial-rate', type: 'number', min: 0, step: 'any', required: true, value: 1000 });
  const count = el('input', { id: 'trial-frames', type: 'number', min: 0, value: 0, title: '0: taken from the first camera recording' });
  const form = el('form', { class: 'card', id: 'new-trial' },
    el('h3', {}, 'New trial'),
    el('label', {}, 'Study ', study, ' ', studyName), el('br'),
    el('label', {}, 'Trial ', name), ' ', el('label', {}, 'species ', species), el('br'),
    el('label', {}, 'Frame rate (frames/s) ', rate), ' ',
    el('label', {}, 'frames ', count), el('span', { class: 'muted' }, ' (0: from the first recording)'), el('br'),
    el('button', { class: 'primary', type: 'submit', id: 'create-trial' }, 'Create trial'));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    try {
      let studyId = Number(study.value);
      if (study.value === 'new') studyId = (await api('POST', '/studies', { body: { name: studyName.value } })).id;
      const t = await api('POST', '/trials', {
        body: { study_id: studyId, name: name.value, species: species.value, frame_rate_hz: Number(rate.value), frame_count: Number(count.value) },
      });
      location.hash = `#/trials/${t.id}`;
    } catch (e) { toast(describe(e), true); }
  });
  return form;
}
