// A stitch, from the page's side: checks the photos and the grid, then aligns and renders
// through the library (js/browser.mjs: the photos decoded again at the alignment size and as
// larger copies for the render, the worker's job, its progress), shows the progress, and on
// success the result (viewer, flat preview, downloads, the info line with the field of view
// found; the live preview, before/after, disagreement and verdict through compare.js), scrolled into view, and settles stitch()'s promise. Cancel aborts the library's call.
// Each photo goes with its own size, so every cameras.json (the start from setInit, the result)
// is in the photos' own pixels: the core rescales (Mosaic.setPhotoSize), the page never does.

import { formatGrid, gridCount, parseGrid, relativeRotationError } from './grid.js';
import { app, el, setState, clearError, status, fail } from './state.js';
import { automaticHints } from './start.js';
import { leftOutWords } from './words.js';
import { whenReady, stitcher } from './worker-client.js';
import { stitchOptions } from './options.js';
import { showMosaic } from './preview.js';
import { clearDownloads, setDownloads } from './downloads.js';
import { onPreviewFrame, previewStopped, resetCompare, setResult } from './compare.js';

const fmt = (x) => (x == null || !Number.isFinite(x) ? '—' : Math.abs(x) >= 1e4 || Math.abs(x) < 1e-3 ? x.toExponential(3) : x.toPrecision(4));

function validate() {
  const n = app.images.length;
  if (n === 0) throw new Error('Add some photos first (or press “Try the sample”).');
  if (n < 2) throw new Error('One photo is not a panorama: add at least two overlapping photos.');
  // Photos may differ in size (portrait and landscape shots of one camera): the core shares the
  // focal length and puts each principal point at the same offset from its photo's centre.
  if (app.init || app.start !== 'grid') return {};
  const rows = parseGrid(el.grid.value);
  const c = gridCount(rows);
  if (c !== n) throw new Error(`The grid describes ${c} photo position${c > 1 ? 's' : ''}, but there ${n > 1 ? 'are' : 'is'} ${n} photo${n > 1 ? 's' : ''}. Change the rows (or add/remove photos) so the counts match.`);
  const hfov = Number(el.hfov.value);
  if (!(hfov > 0 && hfov < 180)) throw new Error('The horizontal field of view must be between 0 and 180 degrees.');
  return { rows, hfov };
}

/** Promise → the cameras object (cameras.json) when done; rejects with the error shown on the page. */
export function stitch() {
  if (app.pending) return Promise.reject(new Error('A stitch is already running.'));
  return new Promise((resolve, reject) => {
    const pending = { resolve, reject, abort: new AbortController() };
    app.pending = pending;
    runStitch(pending.abort.signal).catch((e) => {
      if (app.pending !== pending) return;
      if (e.name === 'AbortError') onCancelled();
      else fail(e.message);
    });
  });
}

/** The photos as the library takes them: the files (decoded again there), or the sample's pixels. */
function libraryPhotos() {
  return app.images.map((im) => (im.file
    ? { name: im.name, data: im.file, width: im.width, height: im.height }
    : { name: im.name, width: im.width, height: im.height, rgba: im.rgba }));
}

async function runStitch(signal) {
  clearError();
  app.result = null;
  app.timings = null;
  app.mosaic = null;
  app.renderPhase = null;
  const { rows, hfov } = validate();
  resetCompare();
  setState('aligning');
  el.progress.value = 0;
  status('preparing the photos…');
  await whenReady();
  app.t0 = performance.now();
  const opt = stitchOptions();
  app.searchOn = opt.searchOn;
  const auto = !app.init && app.start !== 'grid';
  const start = app.init ? { init: app.init } : auto ? automaticHints() : { grid: formatGrid(rows), hfov };
  const from = app.init ? ` from ${app.initLabel}` : '';
  app.placement = null;
  // "Grid accuracy" belongs to the grid: placed photos start close enough for the aligner.
  let options = opt.options;
  if (auto && options?.search_range_deg) {
    const { search_range_deg: _, ...rest } = options;
    options = Object.keys(rest).length ? rest : undefined;
    app.searchOn = false;
  }
  const job = await stitcher.align(libraryPhotos(), {
    ...start,
    // (a cameras.json start carries its own lens)
    ...(opt.lens !== 'rectilinear' && !app.init ? { lens: opt.lens } : {}),
    options,
    workers: opt.workers,
    alignMaxSide: opt.alignMax,
    // (a capture's sensor rotations: the result's heading and horizon are the phone's)
    ...(app.orientLike ? { orientLike: app.orientLike } : {}),
    signal,
    onProgress: (p) => onProgress(p, from),
    onPreview: onPreviewFrame,
  });
  // Only the part the photos cover, at their own detail unless a width is chosen.
  const pano = await job.render({ width: opt.panoWidth, covered: true, ...opt.render, signal });
  await onDone(job, pano);
}

function onProgress(p, from) {
  if (p.phase === 'preparing') status(`preparing photo ${p.index + 1} of ${p.count}…`);
  else if (p.phase === 'starting') status(`aligning ${p.count} photos at ${p.width}×${p.height}${from}…`);
  else if (p.phase === 'placing') {
    el.progress.value = p.fraction;
    status(placingWords(p));
    if (p.stage === 'placed') app.placement = p;
  }
  else if (p.phase === 'rendering') {
    app.renderPhase = p;
    setState('rendering');
    el.progress.value = p.fraction ?? 0;
    status(renderingWords(p));
  } else if (p.phase === 'aligning') {
    el.progress.value = p.fraction;
    const levels = Math.max(1, p.levels || 1);
    const lvlDone = Math.min(levels - 1, Math.max(0, levels - 1 - (p.level ?? 0)));
    const pass = p.pass === 2 ? ', second pass' : '';
    const moved = Number.isFinite(p.step_deg) && p.iteration > 0 ? ` · the photos moved ${p.step_deg < 0.01 ? 'less than 0.01' : fmt(p.step_deg)}° in the last step` : '';
    status(`aligning: ${lvlDone + 1} of ${levels} levels, coarse to fine${pass}${moved}…`,
      `level ${lvlDone + 1}/${levels} · iteration ${p.iteration} · objective ${fmt(p.objective)} · step ${fmt(p.step_deg)}° · f ${fmt(p.focal)} px`);
  }
}

/** The render's start in words, with what it will hold: "rendering the 28304×14152 mosaic (the photos cover about 10798×2636, about 1.2 GB of memory)…". */
function renderingWords(p) {
  const c = p.covered;
  // (an estimate from the cameras' outlines: the final crop, said after, is the pixels covered)
  const part = c ? `the photos cover about ${c.width}×${c.height}` : '';
  const mem = p.bytes ? `about ${gigabytes(p.bytes)} of memory` : '';
  const paren = [part, mem].filter(Boolean).join(', ');
  const narrowed = p.nativeWidth ? ` — narrower than the photos' ${p.nativeWidth} pixels, to fit this device's memory` : '';
  const done = p.fraction != null ? ` ${Math.round(100 * p.fraction)} %` : '';
  return `rendering the ${p.width}×${p.height} mosaic${paren ? ` (${paren})` : ''}${narrowed}…${done}`;
}

const gigabytes = (b) => (b >= 2 ** 30 ? `${(b / 2 ** 30).toFixed(1)} GB` : `${Math.max(1, Math.round(b / 2 ** 20))} MB`);

/** Largest sphere the page keeps for the viewer, the flat preview and the comparisons (the viewer downscales it further to the GPU's limit). */
const VIEW_WIDTH = 8192;

/**
 * The rendered part (p.crop places it on its sphere) as the page shows it: `sphere` (the whole
 * 2:1 sphere, at most VIEW_WIDTH wide, transparent where uncovered: canvas and pixels) and
 * `part` (the part at full size, for the downloads).
 */
function sphereView(p) {
  const data = new Uint8ClampedArray(p.rgba.buffer, p.rgba.byteOffset, p.rgba.byteLength);
  const c = p.crop ?? { fullWidth: p.width, fullHeight: p.height, left: 0, top: 0, width: p.width, height: p.height };
  const part = new OffscreenCanvas(c.width, c.height);
  part.getContext('2d').putImageData(new ImageData(data, c.width, c.height), 0, 0);
  const width = Math.min(c.fullWidth, VIEW_WIDTH);
  const k = width / c.fullWidth;
  const height = Math.round(c.fullHeight * k);
  const full = new OffscreenCanvas(width, height);
  const ctx = full.getContext('2d', { willReadFrequently: true });
  ctx.imageSmoothingQuality = 'high';
  if (k === 1) ctx.putImageData(new ImageData(data, c.width, c.height), c.left, c.top);
  else ctx.drawImage(part, c.left * k, c.top * k, c.width * k, c.height * k);
  return { part, crop: c, full, pano: { width, height, data: ctx.getImageData(0, 0, width, height).data } };
}

async function onDone(job, p) {
  const cams = job.cameras; // in the photos' own pixels (the core rescales)
  const total = performance.now() - app.t0;
  app.timings = { ...job.timings, render_ms: p.render_ms, total_ms: total, wasm_bytes: p.wasmBytes ?? null };
  const view = sphereView(p);
  const c = view.crop;
  app.mosaic = { ...c, nativeWidth: app.renderPhase?.nativeWidth ?? null };
  showMosaic(view.full, view.pano);
  setResult(job, view.full, view.pano);
  setDownloads(view, cams);
  el.resultEmpty.hidden = true;
  el.resultView.hidden = false;
  const size = c.width === c.fullWidth && c.height === c.fullHeight ? `Mosaic ${c.fullWidth}×${c.fullHeight}.` : `Mosaic ${c.fullWidth}×${c.fullHeight}, of which the photos cover ${c.width}×${c.height} (the JPEG).`;
  const narrowed = app.mosaic.nativeWidth ? ` Rendered narrower than the photos' ${app.mosaic.nativeWidth} pixels, to fit this device's memory.` : '';
  let info = `${foundFov(cams)} ${size}${narrowed} Stitch took ${(total / 1000).toFixed(2)} s (${job.timings.placing_ms > 0 ? `placing the photos ${(job.timings.placing_ms / 1000).toFixed(2)} s, ` : ''}alignment ${(job.timings.align_ms / 1000).toFixed(2)} s in ${job.steps} steps, rendering ${(p.render_ms / 1000).toFixed(2)} s).`;
  info += placementWords(cams);
  const byBrightness = cams.placed_by_shading || [];
  const weak = (cams.images || []).filter((im) => im.weakly_constrained && im.placed !== false && !byBrightness.includes(im.name)).map((im) => im.name);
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
  el.resultSection.scrollIntoView({ behavior: 'smooth', block: 'start' });
  app.pending?.resolve(cams);
  app.pending = null;
}

/** A placement step's progress in words: what the stitcher is doing now. */
function placingWords(p) {
  const of = p.steps ? ` ${Math.min(p.step + 1, p.steps)} of ${p.steps}` : '';
  switch (p.stage) {
    case 'features': return `placing the photos: finding details in photo${of}…`;
    case 'screening': return `placing the photos: comparing photo${of} with the others…`;
    case 'matching': return `placing the photos: matching the overlaps of photo${of}…`;
    case 'solving': return 'placing the photos: working out where each photo points and the field of view…';
    case 'placed': return `placed ${p.placed} of ${p.photos} photos (field of view about ${p.hfov_deg.toFixed(1)}°); aligning…`;
    default: return 'placing the photos…';
  }
}

/**
 * What automatic placement found, for the info line: " Placed automatically: 7 of 8 photos, 9
 * overlapping pairs. Placed by the brightness of the sky alone …: “s.jpg”. Left out: “x.jpg” (it
 * overlaps none of the other photos …)." ('' otherwise).
 */
export function placementWords(cams) {
  const p = cams.placement;
  if (!p) return '';
  const ims = cams.images || [];
  const names = ims.map((im) => im.name);
  const out = ims.filter((im) => im.placed === false);
  const placed = ims.length - out.length;
  const source = p.fov_source === 'found from the photos' ? 'field of view found from the photos' : `field of view from ${p.fov_source}`;
  let s = ` Placed automatically: ${placed} of ${ims.length} photos, ${p.pairs_kept} overlapping pair${p.pairs_kept === 1 ? '' : 's'} (${source}).`;
  const sky = cams.placed_by_shading || [];
  if (sky.length) s += ` Placed by the brightness of the sky alone (no detail to match, so only to about a degree): ${sky.map((n) => `“${n}”`).join(', ')}.`;
  if (out.length) s += ` Left out of the mosaic: ${out.map((im) => `“${im.name}” (${leftOutWords(im.unplaced_reason, names)})`).join('; ')}.`;
  return s;
}

/**
 * The field of view the alignment found, across the photos' longer side (as the grid's is given),
 * and against the one given: "Field of view found: 70.0° … (f = 228.5 px; you gave 67.2°)."
 */
export function foundFov(cams) {
  const deg = (f, im) => (2 * Math.atan(Math.max(im.width, im.height) / 2 / f) * 180) / Math.PI;
  // over the placed photos only: a photo left out carries no focal length the alignment found
  const ims = (cams.images || []).filter((im) => im.placed !== false);
  if (!ims.length || !cams.intrinsics) return '';
  const given = Number(el.hfov.value);
  const you = !app.init && given > 0 && (app.start === 'grid' || app.hfovFromUser) ? `; you gave ${given}°` : '';
  const v = ims.map((im) => deg(im.f ?? cams.intrinsics.f, im));
  // Photos of one lens at other sizes carry their own f in pixels but one field of view: a range
  // (and "each photo its own") only when the zoom really differs.
  if (Math.max(...v) - Math.min(...v) >= 0.05) {
    return `Field of view found: ${Math.min(...v).toFixed(1)}–${Math.max(...v).toFixed(1)}° across the longer side, each photo its own${you}.`;
  }
  const f = ims[0].f ?? cams.intrinsics.f;
  return `Field of view found: ${v[0].toFixed(1)}° across the longer side (f = ${f.toFixed(1)} px${you}).`;
}

/** The result goes (its set went): the viewer, the verdict, the downloads and the info line. */
export function clearResult() {
  Object.assign(app, { result: null, timings: null, mosaic: null, placement: null, renderPhase: null });
  resetCompare();
  clearDownloads();
  el.info.textContent = '';
  el.resultView.hidden = true;
  el.resultEmpty.hidden = false;
  el.progress.value = 0;
}

function onCancelled() {
  el.progress.value = 0;
  previewStopped();
  status('Cancelled.');
  setState(app.images.length ? 'ready' : 'idle');
  app.pending?.reject(new Error('cancelled'));
  app.pending = null;
}

/** Stops the running stitch (before the next iteration; a render under way restarts the worker). */
export function cancel() {
  if ((app.state === 'aligning' || app.state === 'rendering') && app.pending) {
    status('cancelling…');
    app.pending.abort.abort();
  }
}
