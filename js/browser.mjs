// spheremosaic in the browser: the library's browser side. The wasm module runs in a Web Worker
// (js/worker.mjs, its protocol at its top), so the page never freezes; photos are decoded by the
// browser (upright by EXIF), aligned at a reduced size and rendered from larger copies. The page
// (www/) uses exactly this. Types: js/spheremosaic.d.ts.
//
//   import { align } from './js/browser.mjs';
//   const { cameras, render } = await align(files.map((f) => ({ name: f.name, data: f })),
//                                          { grid: '0:8', hfov: 70, onProgress, signal });
//   const pano = await render();     // {width, height, rgba}: the full 2:1 sphere, 2π·f wide (≤ 8192)
//   const part = await render({ covered: true });  // the covered part at 2π·f, its place in .crop
//
// Needs the page served over http(s) (module workers), and for workers > 1 cross-origin isolation
// (COOP/COEP, as scripts/serve.mjs sends): SharedArrayBuffer.

import { abortError, checkPhotos, startOf } from './job.mjs';

/**
 * Total pixels kept for the final render (RGBA bytes = 4×, 256 MB): six 10-Mpixel photos whole,
 * 28 of 12 Mpixel at ~0.44 of their side.
 */
const RENDER_PIXEL_BUDGET = 64e6;

/** A worker and its wasm module: several jobs one after the other (the page keeps one). */
export class Stitcher {
  constructor({ workerUrl = new URL('./worker.mjs', import.meta.url) } = {}) {
    this.workerUrl = workerUrl;
    this.version = null;
    this.waiter = null; // {resolve, reject, onProgress, on: {type → handler}} of the running request
    this.gpanoWaiters = new Map();
    this.gpanoId = 0;
    this.spawn();
  }

  spawn() {
    this.worker = new Worker(this.workerUrl, { type: 'module' });
    this.ready = new Promise((resolve, reject) => {
      this.worker.addEventListener('message', (ev) => {
        if (ev.data.type === 'ready') {
          this.version = ev.data.version;
          resolve(ev.data.version);
        } else if (ev.data.type === 'error' && ev.data.fatal) reject(new Error(ev.data.message));
      });
      this.worker.addEventListener('error', (e) => reject(new Error(`The stitcher could not start: ${e.message || 'its WebAssembly module did not load (has `npm run build` been run?)'}`)));
    });
    this.ready.catch(() => {});
    this.worker.addEventListener('message', (ev) => this.onMessage(ev.data));
  }

  /** A fresh worker (after a trap, or a render that does not answer a cancel); a request under way fails. */
  restart(reason = 'The stitcher was restarted.') {
    this.worker.terminate();
    const w = this.waiter;
    this.waiter = null;
    w?.reject(reason instanceof Error ? reason : new Error(reason));
    this.spawn();
  }

  terminate() {
    this.worker.terminate();
  }

  onMessage(m) {
    if (m.type === 'gpano') {
      const w = this.gpanoWaiters.get(m.id);
      this.gpanoWaiters.delete(m.id);
      if (w) (m.error ? w.reject(new Error(m.error)) : w.resolve(m.jpeg));
      return;
    }
    const w = this.waiter;
    if (!w) return;
    if (m.type === 'error') {
      this.waiter = null;
      if (m.restart) this.restart();
      w.reject(new Error(m.message));
    } else if (m.type === 'cancelled') {
      this.waiter = null;
      w.reject(abortError());
    } else if (m.type === 'preview') {
      const { type, ...frame } = m;
      w.onPreview?.({ ...frame, rgba: new Uint8Array(m.rgba) });
    } else if (m.type === 'progress' || m.type === 'phase') {
      if (m.type === 'phase') {
        const { type: _, ...phase } = m;
        w.onProgress?.(phase);
      } else w.onProgress?.(m);
    } else if (m.type === w.answer) {
      this.waiter = null;
      w.resolve(m);
    }
  }

  /** Posts one request and waits for its `answer` message; `signal` cancels it. */
  request(msg, transfer, answer, { onProgress, onPreview, signal } = {}) {
    if (this.waiter) return Promise.reject(new Error('The stitcher is busy with another job.'));
    if (signal?.aborted) return Promise.reject(abortError(signal));
    return new Promise((resolve, reject) => {
      const onAbort = () => {
        this.worker.postMessage({ type: 'cancel' });
        // A render is one long call into wasm: if the worker does not answer soon, replace it.
        setTimeout(() => { if (this.waiter === waiter) this.restart(abortError(signal)); }, 1500);
      };
      const done = () => signal?.removeEventListener('abort', onAbort);
      const waiter = {
        answer,
        onProgress,
        onPreview,
        resolve: (v) => { done(); resolve(v); },
        reject: (e) => { done(); reject(e); },
      };
      this.waiter = waiter;
      signal?.addEventListener('abort', onAbort, { once: true });
      this.worker.postMessage(msg, transfer);
    });
  }

  /** The built-in sample: {images: [{name, width, height, rgba}], truth, init, grid, hfov}. */
  async sample(params) {
    await this.ready;
    return this.request({ type: 'sample', ...params }, [], 'sample');
  }

  /** JPEG bytes + crop → the JPEG with GPano XMP (by the core, as the CLI writes it). */
  gpano(jpeg, crop) {
    return new Promise((resolve, reject) => {
      const id = ++this.gpanoId;
      this.gpanoWaiters.set(id, { resolve, reject });
      this.worker.postMessage({ type: 'gpano', id, jpeg, crop }, [jpeg]);
    });
  }

  /**
   * Aligns photos (see js/spheremosaic.d.ts) → {cameras, camerasJson, notes, steps, timings,
   * render(settings), disagreement(width), seams(width, mode), close()}. The worker keeps the job for `render` and
   * `disagreement` until the next align. `onPreview(frame)` asks for the live preview (frames of
   * `preview.width`, default 256, see js/job.mjs previewer).
   */
  async align(photos, options = {}) {
    checkPhotos(photos);
    const start = startOf(options);
    const { onProgress, onPreview, signal } = options;
    await this.ready;
    const t0 = performance.now();
    const { images, transfer } = await preparePhotos(photos, options);
    if (signal?.aborted) throw abortError(signal);
    onProgress?.({ phase: 'starting', count: images.length, width: images[0].width, height: images[0].height });
    const preview = onPreview ? { ...(options.preview ?? {}) } : null;
    const orientLike = options.orientLike == null ? undefined : typeof options.orientLike === 'string' ? options.orientLike : JSON.stringify(options.orientLike);
    const job = { type: 'align', images, start, options: options.options, workers: options.workers ?? 'auto', preview, orientLike };
    const m = await this.request(job, transfer, 'aligned', { onProgress, onPreview, signal });
    const prepare_ms = performance.now() - t0 - m.timings.setup_ms - m.timings.align_ms;
    const stitcher = this;
    return {
      cameras: JSON.parse(m.cameras),
      camerasJson: m.cameras,
      notes: m.notes,
      orientation: m.orientation ?? null,
      steps: m.timings.steps,
      alignedAt: { width: images[0].width, height: images[0].height },
      timings: { ...m.timings, prepare_ms },
      async render(settings = {}) {
        const { signal: s, ...rest } = settings;
        const r = await stitcher.request({ type: 'render', settings: { width: 'auto', ...rest } }, [], 'rendered', { onProgress, signal: s });
        return {
          width: r.pano.width,
          height: r.pano.height,
          rgba: new Uint8Array(r.pano.rgba),
          projection: rest.projection ?? 'equirect',
          blend: r.blend,
          notes: r.notes,
          levelledDeg: null,
          render_ms: r.render_ms,
          wasmBytes: r.wasm_bytes,
          ...(r.crop ? { crop: r.crop } : {}),
        };
      },
      /** Where the photos disagree at the final cameras: {width, height, values: Float32Array, typical, ms}. */
      async disagreement(width = 512) {
        const r = await stitcher.request({ type: 'disagreement', width }, [], 'disagreement');
        return { width: r.width, height: r.height, values: new Float32Array(r.values), typical: r.typical, ms: r.ms };
      },
      /** Where multi-band blending with `mode` seams switches photos: {width, height, lines: Uint8Array (1 on a seam), ms}. */
      async seams(width = 1024, mode = 'optimal') {
        const r = await stitcher.request({ type: 'seams', width, mode }, [], 'seams');
        return { width: r.width, height: r.height, lines: new Uint8Array(r.lines), ms: r.ms };
      },
      close: () => stitcher.worker.postMessage({ type: 'free' }),
    };
  }
}

let shared = null;

/** align() on a Stitcher of its own, started at the first call and kept. */
export function align(photos, options) {
  shared ??= new Stitcher();
  return shared.align(photos, options);
}

/** An image source of one photo: an ImageBitmap (upright by EXIF) or RGBA pixels. */
async function source(p) {
  if (p.bitmap) return { bitmap: p.bitmap, width: p.bitmap.width, height: p.bitmap.height, own: false };
  if (p.rgba != null) return { rgba: p.rgba, width: p.width, height: p.height };
  const blob = p.data instanceof Blob ? p.data : new Blob([p.data]);
  let bitmap;
  try {
    bitmap = await createImageBitmap(blob, { imageOrientation: 'from-image' });
  } catch {
    throw new Error(`“${p.name}” is not an image this browser can read (JPEG, PNG or WebP photos are needed).`);
  }
  if (p.width != null && (bitmap.width !== p.width || bitmap.height !== p.height)) {
    bitmap.close();
    throw new Error(`“${p.name}” is ${bitmap.width}×${bitmap.height} now, not ${p.width}×${p.height} as when it was added: add it again.`);
  }
  return { bitmap, width: bitmap.width, height: bitmap.height, own: true };
}

/** The bytes of an ArrayBuffer or a typed array, as a Uint8ClampedArray view. */
const clamped = (x) => (x instanceof ArrayBuffer ? new Uint8ClampedArray(x) : new Uint8ClampedArray(x.buffer, x.byteOffset, x.byteLength));

/** RGBA pixels of `src` at w × h (a copy: the caller's buffers stay usable). */
async function pixels(src, w, h) {
  if (src.rgba && src.width === w && src.height === h) return clamped(src.rgba).slice().buffer;
  const c = new OffscreenCanvas(w, h);
  const ctx = c.getContext('2d', { willReadFrequently: true });
  ctx.imageSmoothingQuality = 'high';
  const image = src.bitmap ?? (await createImageBitmap(new ImageData(clamped(src.rgba), src.width, src.height)));
  ctx.drawImage(image, 0, 0, w, h);
  if (!src.bitmap) image.close();
  return ctx.getImageData(0, 0, w, h).data.buffer;
}

/**
 * The worker's images: each photo at the alignment size (one scale for all: the longest side of
 * any photo becomes at most `alignMaxSide`), a larger copy for the render within the pixel
 * budget, and its own size (so cameras.json is in the photos' own pixels).
 */
async function preparePhotos(photos, { alignMaxSide = 1024, onProgress, signal }) {
  const sizes = photos.map((p) => (p.width && p.height ? { width: p.width, height: p.height } : null));
  const decoded = new Map();
  for (const [k, p] of photos.entries()) {
    if (!sizes[k]) {
      const src = await source(p);
      decoded.set(k, src);
      sizes[k] = { width: src.width, height: src.height };
    }
  }
  const longest = Math.max(...sizes.map((s) => Math.max(s.width, s.height)));
  const sAlign = Math.min(1, Math.max(64, alignMaxSide) / longest);
  const total = sizes.reduce((n, s) => n + s.width * s.height, 0);
  const sRender = Math.min(1, Math.sqrt(RENDER_PIXEL_BUDGET / total));
  const sized = (s, sc) => [Math.max(8, Math.round(s.width * sc)), Math.max(8, Math.round(s.height * sc))];
  const images = [];
  const transfer = [];
  for (const [k, p] of photos.entries()) {
    if (signal?.aborted) throw abortError(signal);
    onProgress?.({ phase: 'preparing', index: k, count: photos.length });
    const src = decoded.get(k) ?? (await source(p));
    const [aw, ah] = sized(sizes[k], sAlign);
    const [rw, rh] = sized(sizes[k], sRender);
    const rgba = await pixels(src, aw, ah);
    transfer.push(rgba);
    const out = { name: p.name, width: aw, height: ah, rgba, photo: { ...sizes[k] } };
    if (rw > aw) {
      const r = await pixels(src, rw, rh);
      transfer.push(r);
      out.render = { width: rw, height: rh, rgba: r };
    }
    if (src.own) src.bitmap.close();
    images.push(out);
  }
  return { images, transfer };
}
