// The result while and after it is made: the live preview (the library's preview frames, shown
// in the viewer and the flat preview while the optimiser converges), the before/after toggle
// (the mosaic from the starting cameras — the first preview frame — against the result), the
// "where the photos disagree" overlay on the flat preview (the worker's Mosaic.disagreement, with
// the seams multi-band blending switches photos at, Mosaic.seams), and the verdict and weakly held
// photos (verdict.js).
//
// Marks for automation: #viewer[data-showing] and #flat[data-showing] ∈ preview | before | after,
// #flat[data-overlay] = "disagreement" while the overlay is drawn, #flat[data-seams] = the seam
// pixels drawn with it (0 for feather blending, which has no seams), #verdict[data-status].

import { app, $, el } from './state.js';
import { renderChoice } from './options.js';
import { resetViewer, showMosaic } from './preview.js';
import { showVerdict, verdictModel } from './verdict.js';

const ui = {
  beforeAfter: $('before-after'), disagree: $('disagree'), legend: $('disagree-legend'),
  live: $('live-note'), verdict: $('verdict'),
};

/** What the result section holds: the start frame, the result, the job (for the map), the map. */
const cmp = { start: null, final: null, job: null, map: null, seams: null, showing: 'after', overlay: false, previews: 0, mapRequest: null, scrolled: false };

/** An RGBA {width, height, rgba} as the OffscreenCanvas and {width, height, data} showMosaic takes. */
function asMosaic({ width, height, rgba }) {
  const data = rgba instanceof Uint8ClampedArray ? rgba : new Uint8ClampedArray(rgba.buffer, rgba.byteOffset, rgba.byteLength);
  const full = new OffscreenCanvas(width, height);
  full.getContext('2d').putImageData(new ImageData(data, width, height), 0, 0);
  return { full, pano: { width, height, data } };
}

function show(m, showing) {
  showMosaic(m.full, m.pano);
  el.viewer.dataset.showing = showing;
  el.flat.dataset.showing = showing;
}

/** A new stitch begins: forget the last one's frames, map and marks. */
export function resetCompare() {
  Object.assign(cmp, { start: null, final: null, job: null, map: null, seams: null, showing: 'after', overlay: false, previews: 0, mapRequest: null, scrolled: false });
  resetViewer();
  ui.beforeAfter.disabled = true;
  ui.beforeAfter.setAttribute('aria-pressed', 'false');
  ui.disagree.disabled = true;
  ui.disagree.checked = false;
  ui.legend.hidden = true;
  delete el.flat.dataset.overlay;
  delete el.flat.dataset.seams;
  showVerdict(ui.verdict, null, el.thumbs, idOf);
}

const STAGES = { start: 'the starting cameras', search: 'after the search of every overlap', level: 'a level converged', update: 'converging', final: 'converged' };

/** One live-preview frame (js/job.mjs previewer): shown at once while the stitch runs. */
export function onPreviewFrame(f) {
  cmp.previews++;
  const m = asMosaic(f);
  if (f.stage === 'start') cmp.start = m;
  if (app.state !== 'aligning' && app.state !== 'rendering') return;
  el.resultEmpty.hidden = true;
  el.resultView.hidden = false;
  // The first frame of a stitch: bring the preview where the eye is (the progress bar stays at the bottom).
  if (!cmp.scrolled) {
    cmp.scrolled = true;
    el.viewer.scrollIntoView({ block: 'center', behavior: 'smooth' });
  }
  ui.live.hidden = false;
  const lvl = f.levels ? ` · level ${Math.max(1, f.levels - (f.level ?? 0))}/${f.levels}` : '';
  ui.live.textContent = `Live preview (${f.width}×${f.height}): ${STAGES[f.stage] ?? f.stage}${lvl}. The photos settle into place as the alignment converges.`;
  show(m, 'preview');
}

/** The stitch was cancelled: the preview stays, and says where it stopped. */
export function previewStopped() {
  if (ui.live.hidden) return;
  ui.live.textContent = 'Cancelled: the preview shows where the photos were when the stitch stopped. Press Stitch to start again.';
}

/** The stitch is done: `job` (the library's alignment), the result's canvas and pixels. */
export function setResult(job, full, pano) {
  cmp.final = { full, pano };
  cmp.job = job;
  cmp.showing = 'after';
  ui.live.hidden = true;
  el.viewer.dataset.showing = 'after';
  el.flat.dataset.showing = 'after';
  ui.beforeAfter.disabled = !cmp.start;
  ui.beforeAfter.setAttribute('aria-pressed', 'false');
  ui.disagree.disabled = typeof job?.disagreement !== 'function';
  ui.disagree.checked = false;
  explain(job?.cameras);
}

/** Shows the verdict and the weakly held photos of `cams` (a cameras object). */
export function explain(cams) {
  showVerdict(ui.verdict, verdictModel(cams, { mode: app.init ? 'init' : app.start }), el.thumbs, idOf);
}

/** The data-id of the thumbnail of the photo named `name`. */
function idOf(name) {
  return app.images.find((im) => im.name === name)?.id ?? null;
}

/** Shows the mosaic from the starting cameras (`on`) or the result; returns what is shown. */
export function showBefore(on) {
  if (!cmp.final) return null;
  const before = Boolean(on) && cmp.start != null;
  cmp.showing = before ? 'before' : 'after';
  ui.beforeAfter.setAttribute('aria-pressed', String(before));
  ui.beforeAfter.textContent = before ? 'Show the result' : 'Before alignment';
  show(before ? cmp.start : cmp.final, cmp.showing);
  if (cmp.overlay && !before) drawOverlay();
  else delete el.flat.dataset.overlay;
  ui.legend.hidden = !(cmp.overlay && !before);
  return cmp.showing;
}

/** Draws or removes the disagreement overlay on the flat preview (of the result). → Promise. */
export async function showDisagreement(on) {
  cmp.overlay = Boolean(on);
  ui.disagree.checked = cmp.overlay;
  if (!cmp.overlay) {
    ui.legend.hidden = true;
    if (cmp.final) showBefore(cmp.showing === 'before');
    return false;
  }
  if (!cmp.job) return false;
  if (!cmp.map) {
    const job = cmp.job;
    ui.legend.hidden = false;
    ui.legend.dataset.busy = 'true';
    cmp.mapRequest ??= mapAndSeams(job);
    const made = await cmp.mapRequest.finally(() => { cmp.mapRequest = null; delete ui.legend.dataset.busy; });
    if (cmp.job !== job) return false; // a new stitch began meanwhile
    Object.assign(cmp, made);
  }
  if (!cmp.overlay) return false;
  if (cmp.showing === 'before') showBefore(false);
  else drawOverlay();
  ui.legend.hidden = false;
  return true;
}

/** The disagreement map and the seams of the blending chosen (none for feather) of `job`. */
async function mapAndSeams(job) {
  const map = await job.disagreement(512);
  const { seams } = renderChoice();
  const lines = seams && typeof job.seams === 'function' ? await job.seams(1024, seams) : null;
  return { map, seams: lines };
}

/** Heat colour of a disagreement `r` times the set's typical one: none below 3× (noise), red from 10×. */
export function heat(r) {
  if (!(r > 3)) return null;
  const t = Math.min(1, (r - 3) / 7);
  return [255, Math.round(220 - 180 * t), 0, Math.round(255 * (0.25 + 0.6 * t))];
}

/** The overlay over the flat preview, the map cropped as the flat preview is (data-crop). */
function drawOverlay() {
  const { width: w, height: h, values, typical } = cmp.map;
  const img = new ImageData(w, h);
  const scale = Math.max(typical, 0.5);
  for (let i = 0; i < values.length; i++) {
    const c = heat(values[i] / scale);
    if (c) img.data.set(c, 4 * i);
  }
  drawOnFlat(img, true);
  el.flat.dataset.seams = String(cmp.seams ? drawSeams(cmp.seams) : 0);
  el.flat.dataset.overlay = 'disagreement';
}

/** Draws the seam lines over the flat preview; → how many seam pixels. */
function drawSeams({ width: w, height: h, lines }) {
  const img = new ImageData(w, h);
  let n = 0;
  for (let i = 0; i < lines.length; i++) {
    if (lines[i]) {
      img.data.set([255, 255, 255, 230], 4 * i);
      n++;
    }
  }
  drawOnFlat(img, false);
  return n;
}

/** Draws `img`, an equirectangular map of the whole sphere, over the flat preview, cropped as it is (data-crop). */
function drawOnFlat(img, smooth) {
  const oc = new OffscreenCanvas(img.width, img.height);
  oc.getContext('2d').putImageData(img, 0, 0);
  const [left, top, cw, ch] = (el.flat.dataset.crop ?? `0,0,${cmp.final.pano.width},${cmp.final.pano.height}`).split(',').map(Number);
  const s = img.width / cmp.final.pano.width;
  const ctx = el.flat.getContext('2d');
  ctx.imageSmoothingEnabled = smooth;
  ctx.drawImage(oc, left * s, top * s, cw * s, ch * s, 0, 0, el.flat.width, el.flat.height);
}

/** Live-preview frames seen in the last stitch. */
export function previewCount() {
  return cmp.previews;
}

/** Wires the toggle and the checkbox. */
export function setupCompare() {
  ui.beforeAfter.addEventListener('click', () => showBefore(cmp.showing !== 'before'));
  ui.disagree.addEventListener('change', () => {
    showDisagreement(ui.disagree.checked).catch((e) => {
      ui.disagree.checked = false;
      ui.legend.hidden = true;
      el.info.textContent = `${el.info.textContent} (The disagreement map could not be made: ${e.message})`;
    });
  });
}
