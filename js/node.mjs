// spheremosaic for Node: the library's Node backend. The wasm module runs in this process (the
// Node build, pkg-node/, with the native CLI's PNG/JPEG codecs compiled in: photos decode to the
// same pixels, upright by EXIF, within the same limits as natively, and a mosaic JPEG is cropped
// and carries GPano XMP as the CLI writes it). Types: js/spheremosaic.d.ts.
//
//   import { align, readPhotos, encodeImage } from 'spheremosaic';      // (this file in Node)
//   const photos = await readPhotos(['shots/']);                       // files or one folder
//   const { cameras, render } = await align(photos, { grid: '0:8', hfov: 70, onProgress, signal });
//   const pano = await render({ width: 4096 });                        // RGBA, 4096 × 2048
//   writeFileSync('pano.jpg', await encodeImage(pano, 'jpg'));         // cropped, with GPano
//
// The alignment runs at the photos' full size, as the native CLI does (so their cameras agree),
// on this thread: each Levenberg–Marquardt iteration holds the event loop for its duration
// (tens of milliseconds to seconds), and the loop is given back between iterations.

import { readFileSync } from 'node:fs';
import { readdir, stat } from 'node:fs/promises';
import { basename, join } from 'node:path';
import { setImmediate as tick } from 'node:timers/promises';
import { Worker } from 'node:worker_threads';
import { MAX_PHOTO_BYTES, pathInside, readRegular } from './files.mjs';
export { checkOutput, writeOutput } from './files.mjs';
import { abortError, applyStart, checkPhotos, describe, guardFreed, orientAfter, renderSettings, runAlignment, runPlacement, startOf } from './job.mjs';

let wasm = null;

/** The wasm module (pkg-node/), loaded once. */
export async function core() {
  if (wasm) return wasm;
  const dir = new URL('../pkg-node/', import.meta.url);
  let glue;
  try {
    glue = await import(new URL('spheremosaic.js', dir).href);
  } catch {
    throw new Error('The Node build of the stitcher (pkg-node/) is missing: run `npm run build` once in the spheremosaic folder (it needs Rust), or install a packed copy that includes it.');
  }
  glue.initSync({ module: readFileSync(new URL('spheremosaic_bg.wasm', dir)) });
  // (A module namespace is frozen, its classes are not: the guard goes on the class.)
  guardFreed(glue);
  wasm = glue;
  return wasm;
}

/** The core's version. */
export async function version() {
  return (await core()).version();
}

const IMAGE_FILE = /\.(png|jpe?g)$/i;

/**
 * Photos from files, or from one folder (its PNG and JPEG files in name order, as the CLI takes
 * them) → [{name, data}] for align(). `names`: only these files of the folder, in this order
 * (e.g. those a cameras.json names; each must stay inside the folder, though a link in it may
 * point anywhere). Only regular files are read, at most 1 GiB each, as natively (js/files.mjs).
 */
export async function readPhotos(paths, names) {
  const list = Array.isArray(paths) ? paths : [paths];
  if (!list.length) throw new Error('readPhotos: give the photos’ files, or one folder.');
  list.forEach((p, i) => {
    if (typeof p !== 'string' || !p) throw new Error(`readPhotos: path ${i + 1} must be a file or folder name (text), not ${describe(p)}.`);
  });
  if (names != null && !(Array.isArray(names) && names.every((n) => typeof n === 'string'))) {
    throw new Error('readPhotos: `names` must be a list of file names (text), as a cameras.json gives them.');
  }
  const read = (path, name) => readRegular(path, { cap: MAX_PHOTO_BYTES, what: 'photo' }).then((data) => ({ name, data }));
  if (list.length === 1 && (await stat(list[0]).catch(() => null))?.isDirectory()) {
    const dir = list[0];
    if (names) {
      // Every name checked before any file is opened.
      const files = names.map((n) => pathInside(dir, n));
      return Promise.all(files.map((f, i) => read(f, names[i])));
    }
    const files = (await readdir(dir)).filter((f) => IMAGE_FILE.test(f)).sort();
    if (!files.length) throw new Error(`There are no PNG or JPEG photos in ${dir}.`);
    return Promise.all(files.map((f) => read(join(dir, f), f)));
  }
  let files = list;
  if (names) {
    const byName = new Map(list.map((p) => [basename(p), p]));
    files = names.map((n) => {
      if (!byName.has(n)) throw new Error(`The cameras name “${n}”, but no such photo was given.`);
      return byName.get(n);
    });
  }
  return Promise.all(files.map((f) => read(f, basename(f))));
}

/** Decodes a PNG or JPEG file's bytes, upright by EXIF → {name, width, height, rgba}. */
export async function decodeImage(data, name = 'photo') {
  return (await core()).decodeImage(name, toBytes(data, name));
}

/**
 * Encodes an image ({width, height, rgba}) as 'png' or 'jpg'. A full 2:1 equirectangular mosaic
 * as 'jpg' is cropped to its covered part and carries GPano XMP (what the CLI writes; panorama
 * viewers and photo sites then show it as a sphere) unless `{gpano: false}`; so does the covered
 * part a `render({covered: true})` gives (its `crop` places it).
 */
export async function encodeImage(img, format = 'png', { gpano = true } = {}) {
  const w = await core();
  const fmt = String(format).toLowerCase().replace(/^\./, '');
  const jpeg = fmt === 'jpg' || fmt === 'jpeg';
  // A covered render ({covered: true}): the part the photos cover, placed on its sphere by `crop`.
  if (jpeg && img.jpeg) return img.jpeg; // (rendered with {covered: true, jpeg: true}: the CLI's file already)
  if (jpeg && gpano && img.crop) return w.coveredJpeg(img.width, img.height, img.rgba, img.crop.fullWidth, img.crop.left, img.crop.top);
  const full = img.width === 2 * img.height && img.projection !== 'cylindrical';
  if ((fmt === 'jpg' || fmt === 'jpeg') && gpano && full) return w.equirectJpeg(img.width, img.height, img.rgba).jpeg;
  return w.encodeImage(img.width, img.height, img.rgba, fmt);
}

function toBytes(data, name) {
  if (data instanceof Uint8Array) return data;
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  if (ArrayBuffer.isView(data)) return new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  throw new Error(`“${name}”: give the file's bytes as a Uint8Array, Buffer or ArrayBuffer.`);
}

/**
 * Aligns photos ([{name, data}] file bytes, or [{name, width, height, rgba}] pixels) from a grid
 * (`{grid, hfov}`), a cameras.json (`{init}`), or neither (automatic placement: the photos place
 * themselves, `hfov` or `focalPx` a hint). → {cameras, camerasJson, notes, steps, placement (the
 * last placement report, or null), render(settings), disagreement(width), seams(width, mode),
 * close()};
 * `onPreview(frame)` gets the live preview (js/job.mjs previewer).
 */
/** `alignMaxSide` as the core takes it: a number of pixels, or undefined for the full size. */
function alignMaxSide(v) {
  if (v === undefined || v === null || v === 'full') return undefined;
  if (!Number.isInteger(v) || v < 64) throw new Error(`alignMaxSide ${v}: give a whole number of pixels, at least 64, or 'full'`);
  return v;
}

export async function align(photos, options = {}) {
  checkPhotos(photos);
  const start = startOf(options);
  const { onProgress, onPreview, signal } = options;
  if (signal?.aborted) throw abortError(signal);
  const w = await core();
  const m = new w.Mosaic();
  try {
    for (const p of photos) {
      if (p.rgba != null) m.addImage(p.name, p.width, p.height, toBytes(p.rgba, p.name));
      else m.addEncodedImage(p.name, toBytes(p.data, p.name), alignMaxSide(options.alignMaxSide));
      onProgress?.({ phase: 'preparing', index: m.length - 1, count: photos.length });
      if (signal?.aborted) throw abortError(signal);
      await tick();
    }
    if (options.options) m.setOptions(options.options);
    applyStart(m, start);
    const t0 = performance.now();
    // Automatic start: the photos place themselves first (their files' EXIF focal length is the
    // hint unless `hfov` or `focalPx` is given, as in the native CLI).
    const placement = await runPlacement(m, { onProgress, signal, pause: () => tick() });
    m.start();
    const preview = onPreview ? { ...(options.preview ?? {}), onFrame: onPreview } : null;
    const steps = await runAlignment(m, { onProgress, signal, pause: () => tick(), searchOn: options.options?.search_range_deg > 0, preview });
    const orientation = orientAfter(m, options.orientLike);
    const camerasJson = m.camerasJson();
    let closed = false;
    // After close() the wasm object is gone: say so rather than "null pointer passed to rust".
    const live = (what) => {
      if (closed) throw new Error(`${what}: this alignment was closed (close() frees it); align the photos again for a new one.`);
      return m;
    };
    return {
      cameras: JSON.parse(camerasJson),
      camerasJson,
      notes: m.notes(),
      orientation,
      steps,
      alignMs: performance.now() - t0,
      placement,
      render: async (settings) => render(live('render'), settings, photos),
      async disagreement(width = 512) {
        const t0 = performance.now();
        const d = live('disagreement').disagreement(width);
        return { width: d.width, height: d.height, values: d.values, typical: d.typical, ms: performance.now() - t0 };
      },
      async seams(width = 1024, mode = 'optimal') {
        const t0 = performance.now();
        const s = live('seams').seams(width, mode);
        return { width: s.width, height: s.height, lines: s.lines, ms: performance.now() - t0 };
      },
      close() {
        if (!closed) m.free();
        closed = true;
      },
    };
  } catch (e) {
    m.free();
    throw e;
  }
}

/**
 * The stitched mosaic's pixels (the CLI's render: multi-band while it fits, exposure compensated)
 * → {width, height, rgba, projection, blend, notes, levelledDeg, faces?}.
 */
export async function renderCameras(cameras, photos, settings = {}) {
  checkPhotos(photos);
  const camerasJson = typeof cameras === 'string' ? cameras : JSON.stringify(cameras);
  if (settings?.signal) {
    const s = renderSettings(settings);
    if (settings.signal.aborted) throw abortError(settings.signal);
    return result(await renderInThread(camerasJson, photos, s, settings.width === 'auto', settings.signal), s);
  }
  const w = await core();
  const m = new w.Mosaic();
  try {
    for (const p of photos) {
      if (p.rgba != null) m.addImage(p.name, p.width, p.height, toBytes(p.rgba, p.name));
      else m.addEncodedImage(p.name, toBytes(p.data, p.name));
      await tick();
    }
    m.setInit(camerasJson);
    return await render(m, settings, photos);
  } finally {
    m.free();
  }
}

/**
 * Renders `m` (see renderCameras). With a `signal` the render runs in a worker thread built from
 * the cameras and `photos` (decoded again there), so an abort ends it at once (the thread is
 * terminated) instead of after the one long call into wasm that a render is.
 */
async function render(m, settings = {}, photos) {
  const s = renderSettings(settings);
  const signal = settings?.signal;
  if (signal?.aborted) throw abortError(signal);
  if (signal) return result(await renderInThread(m.camerasJson(), photos, s, settings.width === 'auto', signal), s);
  if (settings.width === 'auto') s.width = m.suggestedPanoWidth();
  // The pyramids and the placement's planes are not needed any more: their memory goes to the
  // render (wasm's memory never shrinks, so what is still held now adds to the peak).
  if (m.done) m.releaseAlignment();
  await tick();
  return result(m.render(s), s);
}

/** The library's mosaic from the core's render result. */
function result(r, s) {
  const [first] = r.images;
  const out = {
    width: first.width,
    height: first.height,
    rgba: first.rgba,
    ...(first.jpeg ? { jpeg: first.jpeg } : {}),
    projection: s.projection ?? 'equirect',
    blend: r.blend,
    notes: r.notes,
    levelledDeg: r.levelled_deg ?? null,
  };
  if (s.projection === 'cubemap') out.faces = r.images;
  if (r.crop) out.crop = r.crop;
  return out;
}

/** The core's render of `camerasJson` over `photos` in a worker thread (js/render-thread.mjs), ended on abort. */
function renderInThread(camerasJson, photos, settings, auto, signal) {
  const list = photos.map((p) => (p.rgba != null ? { name: p.name, width: p.width, height: p.height, rgba: toBytes(p.rgba, p.name) } : { name: p.name, data: toBytes(p.data, p.name) }));
  return new Promise((resolve, reject) => {
    const worker = new Worker(new URL('./render-thread.mjs', import.meta.url), { workerData: { camerasJson, photos: list, settings, auto } });
    const onAbort = () => {
      worker.terminate();
      reject(abortError(signal));
    };
    signal.addEventListener('abort', onAbort, { once: true });
    const done = () => signal.removeEventListener('abort', onAbort);
    worker.once('message', (msg) => {
      done();
      worker.terminate();
      if (msg.error) reject(new Error(msg.error));
      else resolve(msg.result);
    });
    worker.once('error', (e) => {
      done();
      reject(e);
    });
    worker.once('exit', (code) => {
      done();
      if (!signal.aborted) reject(new Error(`The render stopped (its thread exited with status ${code}) before it was done.`));
    });
  });
}
