// The library's browser backend (js/browser.mjs starts it; the page uses it through the
// library): a module Web Worker that owns the wasm module, so the page never freezes.
//
// Protocol (all messages are plain objects; pixel buffers are transferred, not copied):
//   page → worker
//     {type: 'sample', grid, hfov, width, height, seed}
//         → {type: 'sample', images: [{name, width, height, rgba: ArrayBuffer}], truth, init, grid, hfov}
//     {type: 'align', images: [{name, width, height, rgba, render?: {width, height, rgba},
//                               photo?: {width, height}}],
//      start: {grid, hfov} | {init: cameras.json text} | {automatic: {hfov?}}, options?: {...},
//      workers?: 'auto' | N, preview?: {width?, intervalMs?, budget?}, orientLike?: cameras.json text}
//      (width × height: the copy aligned; render: a larger copy for the render; photo: the photo's
//      own size — when every image has one, `init` and the cameras.json of 'aligned' are in the
//      photos' own pixels, and the core rescales them: Mosaic.setPhotoSize)
//         → with start.automatic, first {type: 'progress', phase: 'placing', stage, step, steps,
//            fraction, done: false} per placement step (the last: stage 'placed', placed, photos,
//            focal, hfov_deg); helper workers of a split then start from the placed cameras
//         → {type: 'progress', phase: 'aligning', fraction, level, levels, iteration,
//            total_iterations, objective, step_deg, focal, damping, accepted, terms, done, pass}
//            (one per LM iteration; level 0 = full resolution)
//         → {type: 'preview', phase: 'preview', stage, index, width, height, rgba: ArrayBuffer,
//            level, levels, pass, iteration, render_ms}   (with `preview: {width?, intervalMs?,
//            budget?}` in the request: the live preview, js/job.mjs previewer — 'start' before
//            the first step, then each level, throttled updates, 'final')
//         → {type: 'aligned', cameras: cameras.json text, notes: [...], orientation (orientLike's
//            turn: {used, left_out, rms_deg, max_deg, turn_deg} or null), timings: {setup_ms,
//            align_ms, steps, workers, placing_ms, previews, preview_ms}}   (the worker keeps the
//            job for 'render' and 'disagreement' until the next)
//      workers: split the alignment over N workers when the page is cross-origin isolated, which
//      SharedArrayBuffer needs, otherwise 1; 'auto': 2 on multi-core devices for sets up to
//      12 M pixels, else 1
//     {type: 'render', settings: {width: 'auto' | N, blend, projection, covered, …}}  (the last
//      'align' job; covered: only the part the photos cover, 'auto' then 2π·f unclamped)
//         → {type: 'phase', phase: 'rendering', width, height, covered?, bytes?, nativeWidth?,
//            fraction?}  (covered: the estimate before the render; nativeWidth: 2π·f when
//            narrowed to fit; then again with fraction, of a covered render's bands, as they end)
//         → {type: 'rendered', pano: {width, height, rgba: ArrayBuffer}, crop: {fullWidth,
//            fullHeight, left, top, width, height} | null, blend, notes, render_ms, wasm_bytes}
//     {type: 'disagreement', width}  (the last 'align' job) → {type: 'disagreement', width, height,
//            values: ArrayBuffer of Float32 (8-bit levels, NaN where < 2 photos), typical, ms}
//     {type: 'seams', width, mode}  (the last 'align' job; mode 'optimal' | 'nearest') →
//            {type: 'seams', width, height, lines: ArrayBuffer of Uint8 (1 on a seam), ms}
//     {type: 'free'}  → drops the last job
//     {type: 'cancel'}  → the running alignment stops before its next step → {type: 'cancelled'}
//     {type: 'gpano', id, jpeg: ArrayBuffer, crop: {fullWidth, width, height, left, top}}
//         → {type: 'gpano', id, jpeg: ArrayBuffer | error}   (adds the GPano XMP 360° metadata)
//   worker → helper worker (spawned by an alignment with workers > 1; same file):
//     {type: 'replica', index, count, sab, images, start, options?}  → aligns in lock-step,
//     swapping pair sums through `sab` (see splitExchange), then closes itself
//   worker → page on any failure: {type: 'error', message, restart?}  (plain words, from the core's
//     errors; restart: true after a trap, when the page should replace this worker)
//   worker → page once loaded: {type: 'ready', version} or {type: 'error', message, fatal: true}

import init, { Mosaic, addGpanoXmp, synthSample, version } from '../pkg/spheremosaic.js';
import { applyStart, guardFreed, orientAfter, runAlignment, runPlacement, renderSettings } from './job.mjs';

// A Mosaic used after free() says so (js/job.mjs).
guardFreed({ Mosaic });

let cancelled = false;
let busy = false;
let job = null; // the last aligned Mosaic, kept for 'render'

function dropJob() {
  job?.free();
  job = null;
}

let wasmMemory = null; // the module's memory, for the render's estimate and its figure
const ready = init()
  .then((wasm) => {
    wasmMemory = wasm.memory;
    postMessage({ type: 'ready', version: version() });
  })
  .catch((e) => {
    postMessage({ type: 'error', fatal: true, message: `The WebAssembly module could not be loaded: ${message(e)}` });
    throw e;
  });

function message(e) {
  if (e instanceof Error) return e.message;
  if (typeof e === 'string') return e;
  try {
    return JSON.stringify(e);
  } catch {
    return String(e);
  }
}

// Lets queued messages (a 'cancel') run between optimiser steps, without setTimeout's clamping.
const channel = new MessageChannel();
const waiters = [];
channel.port1.onmessage = () => waiters.shift()?.();
const yieldToEvents = () => new Promise((r) => { waiters.push(r); channel.port2.postMessage(0); });

self.onmessage = async (ev) => {
  const msg = ev.data;
  if (msg.type === 'cancel') {
    cancelled = true;
    return;
  }
  if (msg.type === 'free') {
    if (!busy) dropJob();
    return;
  }
  try {
    await ready;
  } catch {
    return;
  }
  if (msg.type === 'gpano') {
    // quick and independent of any running job, so it is answered even while busy
    try {
      const c = msg.crop;
      const bytes = addGpanoXmp(new Uint8Array(msg.jpeg), c.fullWidth, c.width, c.height, c.left, c.top);
      postMessage({ type: 'gpano', id: msg.id, jpeg: bytes.buffer }, [bytes.buffer]);
    } catch (e) {
      postMessage({ type: 'gpano', id: msg.id, error: message(e) });
    }
    return;
  }
  if (busy) {
    postMessage({ type: 'error', message: 'The stitcher is still busy with the previous job.' });
    return;
  }
  busy = true;
  cancelled = false;
  try {
    if (msg.type === 'replica') replica(msg);
    else if (msg.type === 'sample') await sample(msg);
    else if (msg.type === 'align') await alignJob(msg);
    else if (msg.type === 'render') await render(msg);
    else if (msg.type === 'disagreement') disagreement(msg);
    else if (msg.type === 'seams') seams(msg);
    else throw new Error(`unknown message ${msg.type}`);
  } catch (e) {
    if (e instanceof WebAssembly.RuntimeError || e instanceof RangeError) {
      // A trap (out of memory, or a bug: the panic hook has logged it). The module's state is
      // unknown now: ask the page to start a fresh worker.
      postMessage({
        type: 'error',
        restart: true,
        message: `The stitcher ran out of memory or hit an internal error (${message(e)}). ` +
          'Try fewer or smaller photos (Options → “Align at most”), or a narrower mosaic.',
      });
    } else {
      postMessage({ type: 'error', message: message(e) });
    }
  } finally {
    busy = false;
  }
};

async function sample({ grid, hfov, width, height, seed }) {
  const s = synthSample(grid, hfov, width, height, seed ?? 1);
  const images = s.images.map((im) => {
    const rgba = ownBuffer(im.rgba);
    return { name: im.name, width: im.width, height: im.height, rgba };
  });
  postMessage({ type: 'sample', images, truth: s.truth, init: s.init, grid, hfov }, images.map((i) => i.rgba));
}

/**
 * How many workers share the alignment: `msg.workers`, or 'auto' (see below; on the 2-core VM two
 * workers align the 28-photo set in 1.33–1.74 s against 1.39–2.33 s for one, docs/performance.md).
 */
function workerCount(msg) {
  const isolated = self.crossOriginIsolated && typeof SharedArrayBuffer === 'function';
  if (!isolated || msg.images.length < 4) return 1;
  const cores = navigator.hardwareConcurrency || 1;
  // auto: two workers on any multi-core device, but only for sets of up to 12 M pixels (28
  // photos of 640×480 are 8.6 M): every worker holds its own pyramids (~35 bytes per pixel).
  const pixels = msg.images.reduce((s, im) => s + im.width * im.height, 0);
  const auto = cores >= 2 && pixels <= 12e6 ? 2 : 1;
  const n = msg.workers === undefined || msg.workers === 'auto' ? auto : Number(msg.workers);
  return Math.max(1, Math.min(8, Math.floor(n) || 1));
}

/**
 * The exchange of a split alignment (Rust `Aligner::set_split`): replica `index` of `count` writes
 * its pair sums into its slot of `sab`, waits until all have written, and returns everyone's.
 * Slots alternate between two banks by round, so a replica that is already one round ahead cannot
 * overwrite a slot another still reads. ctrl: [arrived, round, failed].
 */
function splitExchange(sab, index, count) {
  const ctrl = new Int32Array(sab, 0, 4);
  const lens = new Int32Array(sab, 16, 2 * count);
  const head = 16 + 8 * Math.ceil((8 * count) / 8);
  const slot = Math.floor((sab.byteLength - head) / 8 / (2 * count));
  const data = new Float64Array(sab, head, 2 * count * slot);
  let round = 0;
  return (mine) => {
    const bank = round & 1;
    if (mine.length > slot) throw new Error('the split alignment has more pairs than its shared buffer holds; use one worker');
    data.set(mine, (bank * count + index) * slot);
    lens[bank * count + index] = mine.length;
    if (Atomics.add(ctrl, 0, 1) === count - 1) {
      Atomics.store(ctrl, 0, 0);
      Atomics.add(ctrl, 1, 1);
      Atomics.notify(ctrl, 1);
    } else {
      const t0 = Date.now();
      while (Atomics.load(ctrl, 1) === round) {
        Atomics.wait(ctrl, 1, round, 200);
        if (Atomics.load(ctrl, 2) !== 0) {
          throw new Error('a helper worker of the split alignment failed (out of memory?); try Options → Workers: 1');
        }
        if (Date.now() - t0 > 300000) throw new Error('another worker of the split alignment stopped responding');
      }
    }
    round++;
    const out = [];
    for (let r = 0; r < count; r++) {
      const at = (bank * count + r) * slot;
      out.push(data.slice(at, at + lens[bank * count + r]));
    }
    return out;
  };
}

/** A shared buffer for `count` replicas of an alignment of `n` photos (pairs ≤ 16 per photo). */
function splitBuffer(n, count) {
  const pairs = Math.min((n * (n - 1)) / 2, 16 * n);
  const slot = Math.ceil(pairs / count) * 2 * 60; // DirectionSums::FLAT_LEN = 60 f64 per direction
  return new SharedArrayBuffer(16 + 8 * count + 8 * 2 * count * slot);
}

/** The typed array's own buffer, to transfer: its buffer when the view covers all of it, else a copy. */
function ownBuffer(a) {
  return a.buffer.byteLength === a.byteLength ? a.buffer : a.slice().buffer;
}

function newMosaic(msg) {
  const m = new Mosaic();
  for (const im of msg.images) {
    const i = m.addImage(im.name, im.width, im.height, new Uint8Array(im.rgba));
    if (im.render) m.setRenderImage(i, im.render.width, im.render.height, new Uint8Array(im.render.rgba));
    // Replicas too: they read the same `init`, which is then in the photos' own pixels.
    if (im.photo) m.setPhotoSize(i, im.photo.width, im.photo.height);
  }
  if (msg.options) m.setOptions(msg.options);
  applyStart(m, msg.start);
  return m;
}

/** A helper worker: one replica of a split alignment, stepped until done (no render). */
function replica(msg) {
  const ctrl = new Int32Array(msg.sab, 0, 4);
  let m;
  try {
    postMessage({ type: 'replica-started' });
    m = newMosaic(msg);
    m.setSplit(msg.index, msg.count, splitExchange(msg.sab, msg.index, msg.count));
    m.start();
    while (!m.step().done);
  } catch (e) {
    Atomics.store(ctrl, 2, 1);
    Atomics.notify(ctrl, 1);
    postMessage({ type: 'error', message: message(e) });
  } finally {
    m?.free();
    close();
  }
}

/** Frames of the live preview of the running alignment: how many, and the milliseconds they took. */
let previews = { count: 0, ms: 0 };

/** Posts one live-preview frame (js/job.mjs previewer), its pixels transferred. */
function postPreview(f) {
  previews.count++;
  previews.ms += f.render_ms;
  const rgba = f.rgba.buffer;
  postMessage({ type: 'preview', ...f, rgba }, [rgba]);
}

/**
 * Starts the helper workers of a split alignment (replicas 1…count-1, each from `start`) and
 * waits until every one runs: a nested worker cannot finish loading while its parent blocks in
 * Atomics.wait, which the first exchange does.
 */
async function startHelpers(msg, start, count, sab, helpers) {
  // Each helper gets its own copy of the photos (alignment size only) and builds its own pyramids.
  const images = msg.images.map(({ name, width, height, rgba, photo }) => ({ name, width, height, rgba, photo }));
  for (let index = 1; index < count; index++) {
    const w = new Worker(new URL(import.meta.url), { type: 'module' });
    w.postMessage({ type: 'replica', index, count, sab, images, start, options: msg.options });
    helpers.push(w);
  }
  await Promise.all(
    helpers.map(
      (w) =>
        new Promise((ok, fail) => {
          w.onmessage = (ev) => {
            if (ev.data.type === 'replica-started') ok();
            else if (ev.data.type === 'error') fail(new Error(ev.data.message));
          };
          w.onerror = (ev) => fail(new Error(`a helper worker could not start: ${ev.message || 'unknown error'}`));
        }),
    ),
  );
}

async function alignJob(msg) {
  dropJob();
  previews = { count: 0, ms: 0 };
  const t0 = performance.now();
  const count = workerCount(msg);
  const helpers = [];
  let sab = null;
  let m;
  let placingMs = 0;
  try {
    m = newMosaic(msg);
    let start = msg.start;
    if (m.placing) {
      // Automatic start: placed once, here, with progress; every replica of a split then starts
      // from these cameras (the same cameras.json text, so they agree to the last bit).
      try {
        await runPlacement(m, { onProgress: (p) => postMessage({ type: 'progress', ...p }), pause: yieldToEvents, aborted: () => cancelled });
      } catch (e) {
        if (e.name !== 'AbortError') throw e;
        postMessage({ type: 'cancelled' });
        return;
      }
      placingMs = performance.now() - t0;
      if (count > 1) {
        start = { init: m.camerasJson() };
        m.setInit(start.init);
      }
    }
    if (count > 1) {
      sab = splitBuffer(msg.images.length, count);
      await startHelpers(msg, start, count, sab, helpers);
      m.setSplit(0, count, splitExchange(sab, 0, count));
    }
    m.start();
    const t1 = performance.now();
    let steps;
    try {
      steps = await runAlignment(m, {
        onProgress: (p) => postMessage({ type: 'progress', ...p }),
        pause: yieldToEvents,
        aborted: () => cancelled,
        searchOn: msg.options?.search_range_deg > 0,
        preview: msg.preview ? { ...msg.preview, onFrame: postPreview } : null,
      });
    } catch (e) {
      if (e.name !== 'AbortError') throw e;
      postMessage({ type: 'cancelled' });
      return;
    }
    const t2 = performance.now();
    const orientation = orientAfter(m, msg.orientLike);
    postMessage({
      type: 'aligned',
      cameras: m.camerasJson(),
      notes: m.notes(),
      orientation,
      timings: { setup_ms: t1 - t0 - placingMs, align_ms: t2 - t1, steps, workers: count, placing_ms: placingMs, previews: previews.count, preview_ms: previews.ms },
    });
    job = m;
    m = null;
  } finally {
    for (const w of helpers) w.terminate();
    m?.free();
  }
}

async function render(msg) {
  if (!job) throw new Error('There is nothing to render yet: stitch the photos first.');
  const t0 = performance.now();
  const s = renderSettings(msg.settings);
  const auto = msg.settings?.width === 'auto' || (s.width === undefined && !s.native_scale);
  s.blend ??= 'feather';
  let phase = { type: 'phase', phase: 'rendering' };
  if (s.covered) {
    // The photos' own detail (2π·f), unless its estimate exceeds what this device can spare.
    if (auto) s.native_scale = true;
    const fit = fitCovered(s);
    Object.assign(phase, fit.phase);
    if (fit.width !== undefined) {
      delete s.native_scale;
      s.width = fit.width;
    }
  } else if (auto) s.width = job.suggestedPanoWidth();
  if (!phase.width) Object.assign(phase, { width: s.width, height: s.width / 2 });
  postMessage(phase);
  await yieldToEvents();
  if (cancelled) {
    postMessage({ type: 'cancelled' });
    return;
  }
  // The bands' progress, posted while the render runs (the page's bar and status).
  const r = job.render(s, (fraction) => postMessage({ ...phase, fraction }));
  const img = r.images[0];
  const rgba = ownBuffer(img.rgba);
  postMessage(
    {
      type: 'rendered',
      pano: { width: img.width, height: img.height, rgba },
      crop: r.crop ?? null,
      blend: r.blend,
      notes: r.notes,
      render_ms: performance.now() - t0,
      wasm_bytes: wasmMemory?.buffer.byteLength ?? null,
    },
    [rgba],
  );
}

/**
 * A covered render's width and its 'rendering' phase ({width, height, covered, bytes,
 * nativeWidth}): the width asked for (2π·f with native_scale), narrowed in steps while the core's
 * estimate (Mosaic.renderCost) exceeds what wasm32 can still address (4 GiB) or half the
 * device's memory (navigator.deviceMemory, GiB, capped at 8 by browsers; 4 when unknown).
 */
function fitCovered(s) {
  const used = wasmMemory?.buffer.byteLength ?? 0;
  const budget = Math.min(2 ** 32 - used - 2 ** 26, ((self.navigator?.deviceMemory || 4) * 2 ** 30) / 2);
  let cost = job.renderCost(s);
  const asked = cost.width;
  let width;
  for (let k = 0; k < 6 && cost.bytes > budget && cost.width > 1024; k++) {
    width = Math.max(1024, Math.floor((cost.width * Math.sqrt(budget / cost.bytes) * 0.95) / 16) * 16);
    const { native_scale: _, ...rest } = s;
    cost = job.renderCost({ ...rest, width });
  }
  const phase = { width: cost.width, height: cost.height, covered: cost.covered, bytes: cost.bytes };
  if (cost.width < asked) phase.nativeWidth = asked;
  return { width, phase };
}

/** Where multi-band blending switches photos in the last job's mosaic (Mosaic.seams), transferred. */
function seams(msg) {
  if (!job) throw new Error('There is nothing to show yet: stitch the photos first.');
  const t0 = performance.now();
  const s = job.seams(msg.width ?? 1024, msg.mode ?? 'optimal');
  const lines = ownBuffer(s.lines);
  postMessage({ type: 'seams', width: s.width, height: s.height, lines, ms: performance.now() - t0 }, [lines]);
}

/** Where the photos of the last job disagree (Mosaic.disagreement), values transferred. */
function disagreement(msg) {
  if (!job) throw new Error('There is nothing to measure yet: stitch the photos first.');
  const t0 = performance.now();
  const d = job.disagreement(msg.width ?? 512);
  const values = ownBuffer(d.values);
  postMessage({ type: 'disagreement', width: d.width, height: d.height, values, typical: d.typical, ms: performance.now() - t0 }, [values]);
}
