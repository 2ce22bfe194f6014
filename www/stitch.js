// A stitch, from the page's side: checks the photos and the grid, decodes each photo again at
// the alignment size (and a larger copy for the render), sends the job to the worker, shows its
// progress, and on 'done' shows the result (viewer, flat preview, downloads, the info line) and
// settles stitch()'s promise. Cancel stops the worker's loop, restarting the worker when a render
// does not answer. workerHandlers are what startWorker() calls with the worker's messages.
// Each photo goes with its own size, so every cameras.json (the start from setInit, the result)
// is in the photos' own pixels: the core rescales (Mosaic.setPhotoSize), the page never does.

import { formatGrid, gridCount, parseGrid, relativeRotationError } from './grid.js';
import { app, el, setState, clearError, status, fail } from './state.js';
import { whenReady, postStitch, postCancel, restartWorker } from './worker-client.js';
import { stitchOptions } from './options.js';
import { showMosaic } from './preview.js';
import { setDownloads } from './downloads.js';

// Total pixels kept for the final render (RGBA bytes = 4×): enough for 28 × 12 MP photos at ~1/4.
const RENDER_PIXEL_BUDGET = 48e6;

const fmt = (x) => (x == null || !Number.isFinite(x) ? '—' : Math.abs(x) >= 1e4 || Math.abs(x) < 1e-3 ? x.toExponential(3) : x.toPrecision(4));

function bitmapToRGBA(bitmap, width, height) {
  const c = new OffscreenCanvas(width, height);
  const ctx = c.getContext('2d', { willReadFrequently: true });
  ctx.imageSmoothingQuality = 'high';
  ctx.drawImage(bitmap, 0, 0, width, height);
  return ctx.getImageData(0, 0, width, height).data.buffer;
}

function validate() {
  const n = app.images.length;
  if (n === 0) throw new Error('Add some photos first (or press “Try the sample”).');
  if (n < 2) throw new Error('One photo is not a panorama: add at least two overlapping photos.');
  // Photos may differ in size (portrait and landscape shots of one camera): the core shares the
  // focal length and puts each principal point at the same offset from its photo's centre.
  const rows = parseGrid(el.grid.value);
  const c = gridCount(rows);
  if (c !== n && !app.init) throw new Error(`The grid describes ${c} photo position${c > 1 ? 's' : ''}, but there ${n > 1 ? 'are' : 'is'} ${n} photo${n > 1 ? 's' : ''}. Change the rows (or add/remove photos) so the counts match.`);
  const hfov = Number(el.hfov.value);
  if (!(hfov > 0 && hfov < 180)) throw new Error('The horizontal field of view must be between 0 and 180 degrees.');
  return { rows, hfov };
}

/** Promise → the cameras object (cameras.json) when done; rejects with the error shown on the page. */
export function stitch() {
  if (app.pending) return Promise.reject(new Error('A stitch is already running.'));
  return new Promise((resolve, reject) => {
    app.pending = { resolve, reject };
    runStitch().catch((e) => fail(e.message));
  });
}

async function runStitch() {
  clearError();
  app.result = null;
  app.timings = null;
  const { rows, hfov } = validate();
  setState('aligning');
  el.progress.value = 0;
  status('preparing the photos…');
  await whenReady();
  app.t0 = performance.now();
  const opt = stitchOptions();
  // One scale for every photo (one camera): the longest side of any photo becomes at most alignMax.
  const longest = Math.max(...app.images.map((im) => Math.max(im.width, im.height)));
  const sAlign = Math.min(1, opt.alignMax / longest);
  const sized = (im, sc) => [Math.max(8, Math.round(im.width * sc)), Math.max(8, Math.round(im.height * sc))];
  const [aw, ah] = sized(app.images[0], sAlign);
  const pixels = app.images.reduce((n, im) => n + im.width * im.height, 0);
  const sRender = Math.min(1, Math.sqrt(RENDER_PIXEL_BUDGET / pixels));
  const transfer = [];
  const images = [];
  for (const [k, im] of app.images.entries()) {
    status(`preparing photo ${k + 1} of ${app.images.length}…`);
    // Photos from files are decoded again here (the page keeps only small copies); the sample's
    // bitmaps are full size already.
    const src = im.file ? await createImageBitmap(im.file, { imageOrientation: 'from-image' }) : im.bitmap;
    if (src.width !== im.width || src.height !== im.height) throw new Error(`“${im.name}” changed size since it was loaded; add it again.`);
    const [iaw, iah] = sized(im, sAlign);
    const [rw, rh] = sized(im, sRender);
    const rgba = bitmapToRGBA(src, iaw, iah);
    transfer.push(rgba);
    // `photo`: the photo's own size, so the core takes and gives cameras.json in its pixels.
    const out = { name: im.name, width: iaw, height: iah, rgba, photo: { width: im.width, height: im.height } };
    if (rw > iaw) {
      const r = bitmapToRGBA(src, rw, rh);
      transfer.push(r);
      out.render = { width: rw, height: rh, rgba: r };
    }
    if (im.file) src.close();
    images.push(out);
  }
  const job = { type: 'stitch', images, panoWidth: opt.panoWidth, workers: opt.workers, render: opt.render };
  if (opt.options) job.options = opt.options;
  app.searchOn = opt.searchOn;
  if (app.init) {
    job.init = app.init; // in the photos' own pixels, like the result
    status(`aligning ${images.length} photos at ${aw}×${ah} from ${app.initLabel}…`);
  } else {
    job.grid = { text: formatGrid(rows), hfov };
    status(`aligning ${images.length} photos at ${aw}×${ah}…`);
  }
  postStitch(job, transfer);
}

function onProgress(m) {
  // level counts down to 0 (full resolution); stage counts up from the coarsest
  const levels = Math.max(1, m.levels || 1);
  const lvlDone = Math.min(levels - 1, Math.max(0, levels - 1 - (m.level ?? 0)));
  const frac = (lvlDone + Math.min(1, (m.iteration || 0) / 25)) / levels;
  // With the search, a second pass may follow the first: each gets half the bar.
  const f = m.pass === 2 ? 0.5 + frac / 2 : app.searchOn ? frac / 2 : frac;
  el.progress.value = m.done ? 1 : Math.min(0.99, f);
  const pass = m.pass === 2 ? 'second pass · ' : '';
  status(`${pass}level ${lvlDone + 1}/${levels} · iteration ${m.iteration} · objective ${fmt(m.objective)} · step ${fmt(m.step_deg)}° · f ${fmt(m.focal)} px`);
}

function onPhase(m) {
  setState('rendering');
  status(`rendering the ${m.width}×${m.height} mosaic…`);
}

async function onDone(m) {
  const cams = JSON.parse(m.cameras); // in the photos' own pixels (the core rescales)
  const total = performance.now() - app.t0;
  app.timings = { ...m.timings, total_ms: total };
  const { width, height } = m.pano;
  const data = new Uint8ClampedArray(m.pano.rgba);
  const pano = { width, height, data };
  const full = new OffscreenCanvas(width, height);
  full.getContext('2d').putImageData(new ImageData(data, width, height), 0, 0);
  showMosaic(full, pano);
  setDownloads(full, pano, cams);
  let info = `Mosaic ${width}×${height}. Stitch took ${(total / 1000).toFixed(2)} s (alignment ${(m.timings.align_ms / 1000).toFixed(2)} s in ${m.timings.steps} steps, rendering ${(m.timings.render_ms / 1000).toFixed(2)} s).`;
  const weak = (cams.images || []).filter((im) => im.weakly_constrained).map((im) => im.name);
  if (weak.length) {
    info += ` Little texture constrains ${weak.length === 1 ? 'the rotation of' : 'the rotations of'} ${weak.join(', ')} (plain sky or walls in the overlaps): check ${weak.length === 1 ? 'it' : 'them'} in the viewer.`;
  }
  if (app.truth) {
    const e = relativeRotationError(cams, app.truth);
    info += ` Against the sample’s truth: rotation RMS ${e.rms.toFixed(4)}° over ${e.n} pairs (max ${e.max.toFixed(4)}°).`;
    app.timings.truth_rms_deg = e.rms;
  }
  el.info.textContent = info;
  el.progress.value = 1;
  status(`done in ${(total / 1000).toFixed(2)} s.`);
  app.result = cams;
  setState('done');
  app.pending?.resolve(cams);
  app.pending = null;
}

function onCancelled() {
  el.progress.value = 0;
  status('Cancelled.');
  setState(app.images.length ? 'ready' : 'idle');
  app.pending?.reject(new Error('cancelled'));
  app.pending = null;
}

export function cancel() {
  if (app.state === 'aligning' || app.state === 'rendering') {
    postCancel();
    status('cancelling…');
    // Rendering is one long wasm call: if the worker does not answer soon, restart it.
    const pending = app.pending;
    setTimeout(() => {
      if (app.pending && app.pending === pending && (app.state === 'aligning' || app.state === 'rendering')) {
        restartWorker();
        onCancelled();
      }
    }, 1500);
  }
}

/** The handlers of a stitch's worker messages, for startWorker(). */
export const workerHandlers = {
  progress: onProgress,
  phase: onPhase,
  done: (m) => onDone(m).catch((e) => fail(`Showing the result failed: ${e.message}`)),
  cancelled: onCancelled,
  error: fail,
};
