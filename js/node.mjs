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
import { readdir, readFile, stat } from 'node:fs/promises';
import { basename, join } from 'node:path';
import { setImmediate as tick } from 'node:timers/promises';
import { abortError, applyStart, checkPhotos, renderSettings, runAlignment, runPlacement, startOf } from './job.mjs';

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
 * (e.g. those a cameras.json names).
 */
export async function readPhotos(paths, names) {
  const list = Array.isArray(paths) ? paths : [paths];
  let files = list;
  if (list.length === 1 && (await stat(list[0]).catch(() => null))?.isDirectory()) {
    const dir = list[0];
    files = names ? names.map((n) => join(dir, n)) : (await readdir(dir)).filter((f) => IMAGE_FILE.test(f)).sort().map((f) => join(dir, f));
    if (!files.length) throw new Error(`There are no PNG or JPEG photos in ${dir}.`);
  } else if (names) {
    const byName = new Map(list.map((p) => [basename(p), p]));
    files = names.map((n) => {
      if (!byName.has(n)) throw new Error(`The cameras name “${n}”, but no such photo was given.`);
      return byName.get(n);
    });
  }
  return Promise.all(files.map(async (f) => {
    try {
      return { name: basename(f), data: await readFile(f) };
    } catch (e) {
      throw new Error(`Could not read “${f}”: ${e.code === 'ENOENT' ? 'no such file' : e.message}.`);
    }
  }));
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
    const camerasJson = m.camerasJson();
    return {
      cameras: JSON.parse(camerasJson),
      camerasJson,
      notes: m.notes(),
      steps,
      alignMs: performance.now() - t0,
      placement,
      render: (settings) => render(m, settings),
      async disagreement(width = 512) {
        const t0 = performance.now();
        const d = m.disagreement(width);
        return { width: d.width, height: d.height, values: d.values, typical: d.typical, ms: performance.now() - t0 };
      },
      async seams(width = 1024, mode = 'optimal') {
        const t0 = performance.now();
        const s = m.seams(width, mode);
        return { width: s.width, height: s.height, lines: s.lines, ms: performance.now() - t0 };
      },
      close: () => m.free(),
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
  const w = await core();
  const m = new w.Mosaic();
  try {
    for (const p of photos) {
      if (p.rgba != null) m.addImage(p.name, p.width, p.height, toBytes(p.rgba, p.name));
      else m.addEncodedImage(p.name, toBytes(p.data, p.name));
      await tick();
    }
    m.setInit(typeof cameras === 'string' ? cameras : JSON.stringify(cameras));
    return await render(m, settings);
  } finally {
    m.free();
  }
}

async function render(m, settings = {}) {
  if (settings.signal?.aborted) throw abortError(settings.signal);
  const s = renderSettings(settings);
  if (settings.width === 'auto') s.width = m.suggestedPanoWidth();
  await tick();
  const r = m.render(s);
  const [first] = r.images;
  const out = {
    width: first.width,
    height: first.height,
    rgba: first.rgba,
    projection: s.projection ?? 'equirect',
    blend: r.blend,
    notes: r.notes,
    levelledDeg: r.levelled_deg ?? null,
  };
  if (s.projection === 'cubemap') out.faces = r.images;
  if (r.crop) out.crop = r.crop;
  return out;
}
