// The optimiser's Web Worker: owns the wasm module so the page never freezes.
//
// Protocol (all messages are plain objects; pixel buffers are transferred, not copied):
//   page → worker
//     {type: 'sample', grid, hfov, width, height, seed}
//         → {type: 'sample', images: [{name, width, height, rgba: ArrayBuffer}], truth, init, grid, hfov}
//     {type: 'stitch', images: [{name, width, height, rgba, render?: {width, height, rgba}}],
//      grid?: {text, hfov}, init?: cameras.json string, panoWidth: 'auto' | N, options?: {...}}
//         → {type: 'progress', level, levels, iteration, total_iterations, objective, step_deg,
//            focal, damping, accepted, terms, done}   (one per LM iteration; level 0 = full resolution)
//         → {type: 'phase', phase: 'rendering', width, height}
//         → {type: 'done', cameras: cameras.json string, pano: {width, height, rgba: ArrayBuffer},
//            timings: {setup_ms, align_ms, render_ms, steps}}
//     {type: 'cancel'}  → the running stitch stops before its next step → {type: 'cancelled'}
//     {type: 'gpano', id, jpeg: ArrayBuffer, crop: {fullWidth, width, height, left, top}}
//         → {type: 'gpano', id, jpeg: ArrayBuffer | error}   (adds the GPano XMP 360° metadata)
//   worker → page on any failure: {type: 'error', message, restart?}  (plain words, from the core's
//     errors; restart: true after a trap, when the page should replace this worker)
//   worker → page once loaded: {type: 'ready', version, simd} or {type: 'error', message, fatal: true}

import init, { Mosaic, addGpanoXmp, synthSample, version } from './pkg/spheremosaic.js';

let cancelled = false;
let busy = false;

const ready = init()
  .then(() => {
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
    if (msg.type === 'sample') await sample(msg);
    else if (msg.type === 'stitch') await stitch(msg);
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
    const rgba = im.rgba.buffer.byteLength === im.rgba.byteLength ? im.rgba.buffer : im.rgba.slice().buffer;
    return { name: im.name, width: im.width, height: im.height, rgba };
  });
  postMessage({ type: 'sample', images, truth: s.truth, init: s.init, grid, hfov }, images.map((i) => i.rgba));
}

async function stitch(msg) {
  const t0 = performance.now();
  const m = new Mosaic();
  try {
    for (const im of msg.images) {
      const i = m.addImage(im.name, im.width, im.height, new Uint8Array(im.rgba));
      if (im.render) m.setRenderImage(i, im.render.width, im.render.height, new Uint8Array(im.render.rgba));
    }
    if (msg.options) m.setOptions(msg.options);
    if (msg.init) m.setInit(msg.init);
    else m.setGrid(msg.grid.text, msg.grid.hfov);
    m.start();
    const t1 = performance.now();
    let steps = 0;
    for (;;) {
      const p = m.step();
      steps++;
      postMessage({ type: 'progress', ...p });
      if (p.done) break;
      await yieldToEvents();
      if (cancelled) {
        postMessage({ type: 'cancelled' });
        return;
      }
    }
    const t2 = performance.now();
    const cameras = m.camerasJson();
    const width = msg.panoWidth === 'auto' || !msg.panoWidth ? m.suggestedPanoWidth() : Number(msg.panoWidth);
    const height = width / 2;
    postMessage({ type: 'phase', phase: 'rendering', width, height });
    await yieldToEvents();
    if (cancelled) {
      postMessage({ type: 'cancelled' });
      return;
    }
    const out = new Uint8Array(width * height * 4);
    m.renderEquirect(width, out); // copies the mosaic out of wasm memory into `out`
    const t3 = performance.now();
    postMessage(
      {
        type: 'done',
        cameras,
        pano: { width, height, rgba: out.buffer },
        timings: { setup_ms: t1 - t0, align_ms: t2 - t1, render_ms: t3 - t2, steps },
      },
      [out.buffer],
    );
  } finally {
    m.free();
  }
}
