// What one stitching job is, the same for every backend of the library (Node in-process, the
// browser's Web Worker): checking the photos and the start, giving them to a wasm `Mosaic`, and
// stepping its alignment with progress and cancellation. No I/O and no environment here: the
// backends (js/node.mjs, js/worker.mjs) bring the photos' pixels and the module.

/** An Error whose name is 'AbortError' (what fetch and friends reject with when aborted). */
export function abortError(signal) {
  if (signal?.reason instanceof Error) return signal.reason;
  const e = new Error('The stitch was cancelled.');
  e.name = 'AbortError';
  return e;
}

/**
 * The wasm `Mosaic` class (`glue.Mosaic`) made to say so when one is used after `free()`:
 * wasm-bindgen's own message is "null pointer passed to rust". Each method and getter of the
 * class checks the object's pointer first (wasm-bindgen sets it to 0 on free), and a second
 * `free()` does nothing. Done once per class; returns `glue`.
 */
export function guardFreed(glue) {
  const proto = glue.Mosaic.prototype;
  if (proto.__freedGuard) return glue;
  const check = (self, name) => {
    if (!self.__wbg_ptr) throw new Error(`Mosaic.${name}: this Mosaic was freed (free() releases it); make a new Mosaic() and give it the photos again.`);
  };
  for (const name of Object.getOwnPropertyNames(proto)) {
    if (name === 'constructor' || name.startsWith('__')) continue;
    const d = Object.getOwnPropertyDescriptor(proto, name);
    if (name === 'free') {
      const f = d.value;
      d.value = function () {
        if (this.__wbg_ptr) f.call(this);
      };
    } else if (typeof d.value === 'function') {
      const f = d.value;
      d.value = function (...args) {
        check(this, name);
        return f.apply(this, args);
      };
    } else if (d.get) {
      const g = d.get;
      d.get = function () {
        check(this, name);
        return g.call(this);
      };
    } else continue;
    Object.defineProperty(proto, name, d);
  }
  Object.defineProperty(proto, '__freedGuard', { value: true });
  return glue;
}

/** A value, in words, for "must be …, not …" (what the caller gave). */
export function describe(v) {
  if (v === null) return 'null';
  if (v === undefined) return 'nothing (undefined)';
  if (Array.isArray(v)) return 'a list';
  if (typeof v === 'string') return `the text ${JSON.stringify(v)}`;
  if (typeof v === 'number') return `the number ${v}`;
  return `${/^[aeiou]/.test(typeof v) ? 'an' : 'a'} ${typeof v}`;
}

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
const isSignal = (v) => typeof AbortSignal !== 'undefined' && v instanceof AbortSignal;

/** Throws a TypeError naming `name` unless `ok`. */
function expect(ok, name, what, v) {
  if (!ok) throw new TypeError(`${name} must be ${what}, not ${describe(v)}.`);
}

/** `o[key]`, when given, a finite number (NaN and ±Infinity named as such). */
function finite(o, key, what = 'a number') {
  const v = o[key];
  if (v == null) return;
  expect(typeof v === 'number', key, what, v);
  if (!Number.isFinite(v)) throw new RangeError(`${key} is ${v}: give a finite number.`);
}

/** Every number in the core's options finite, named by its path (JSON would turn NaN into null). */
function finiteDeep(v, path) {
  if (typeof v === 'number' && !Number.isFinite(v)) throw new RangeError(`${path} is ${v}: give a finite number.`);
  if (isObject(v)) for (const [k, x] of Object.entries(v)) finiteDeep(x, `${path}.${k}`);
}

const ALIGN_KEYS = new Set(['grid', 'hfov', 'init', 'focalPx', 'focal_px', 'lens', 'options', 'onProgress', 'onPreview', 'preview', 'signal', 'alignMaxSide', 'workers', 'orientLike']);

/** The lens projections the core knows (the CLI's --lens; fisheye = equidistant). */
export const LENSES = ['rectilinear', 'fisheye', 'equidistant', 'equisolid', 'stereographic', 'orthographic'];

/**
 * Checks align()'s options against js/spheremosaic.d.ts before any work: an object of known keys,
 * each of its type (a wrong one is an error naming the option).
 */
export function checkAlignOptions(o) {
  if (o === undefined) return;
  expect(isObject(o), 'The options', 'an object such as {grid, hfov}', o);
  const unknown = Object.keys(o).filter((k) => !ALIGN_KEYS.has(k));
  if (unknown.length) throw new TypeError(`Unknown option${unknown.length > 1 ? 's' : ''} ${unknown.map((k) => `“${k}”`).join(', ')}: use ${[...ALIGN_KEYS].filter((k) => !k.includes('_')).join(', ')}.`);
  if (o.signal != null) expect(isSignal(o.signal), 'signal', 'an AbortSignal (from an AbortController)', o.signal);
  for (const k of ['onProgress', 'onPreview']) if (o[k] != null) expect(typeof o[k] === 'function', k, 'a function', o[k]);
  finite(o, 'hfov', 'a number of degrees');
  finite(o, 'focalPx', 'a number of pixels');
  finite(o, 'focal_px', 'a number of pixels');
  if (o.grid != null) expect(typeof o.grid === 'string', 'grid', 'text in the CLI’s --grid form, e.g. "-30:8,0:12,30:8"', o.grid);
  if (o.init != null) expect(typeof o.init === 'string' || isObject(o.init), 'init', 'a cameras.json (its text, or the object)', o.init);
  if (o.orientLike != null) expect(typeof o.orientLike === 'string' || isObject(o.orientLike), 'orientLike', 'a cameras.json (its text, or the object)', o.orientLike);
  if (o.lens != null) expect(LENSES.includes(o.lens), 'lens', `one of ${LENSES.join(', ')}`, o.lens);
  if (o.options != null) {
    expect(isObject(o.options), 'options', 'an object of the core’s options, e.g. {max_iterations: 30}', o.options);
    finiteDeep(o.options, 'options');
  }
  if (o.preview != null) expect(isObject(o.preview), 'preview', 'an object such as {width: 256}', o.preview);
  if (o.alignMaxSide != null) expect(typeof o.alignMaxSide === 'number' || o.alignMaxSide === 'full', 'alignMaxSide', "a number of pixels or 'full'", o.alignMaxSide);
  if (o.workers != null) expect(typeof o.workers === 'number' || o.workers === 'auto', 'workers', "a number or 'auto'", o.workers);
}

/**
 * Checks a list of photos before any work: at least two, each with a non-empty name, names unique
 * (cameras.json names every photo), each either file bytes (`data`) or decoded pixels
 * (`width`, `height`, `rgba` of width × height × 4 bytes). Throws in plain words.
 */
export function checkPhotos(photos) {
  if (typeof photos === 'string') {
    throw new TypeError(`“${photos}” is a name, not the photos: align() takes the photos themselves. Read a folder or files first (Node: align(await readPhotos(${JSON.stringify(photos)}), …); browsers: the File objects of an <input type=file>).`);
  }
  if (photos != null && !Array.isArray(photos)) expect(false, 'The photos', 'a list of {name, data} or {name, width, height, rgba}', photos);
  if (!Array.isArray(photos) || photos.length === 0) throw new Error('No photos were given: give two or more overlapping photos.');
  if (photos.length < 2) throw new Error('One photo is not a panorama: give at least two overlapping photos.');
  const seen = new Map();
  photos.forEach((p, i) => {
    const name = p?.name;
    if (typeof name !== 'string' || !name) throw new Error(`Photo ${i + 1} has no name: give each photo its file name.`);
    if (seen.has(name)) throw new Error(`Two photos are named “${name}” (numbers ${seen.get(name) + 1} and ${i + 1}): each photo needs its own name (the same photo given twice?).`);
    seen.set(name, i);
    const hasPixels = p.rgba != null;
    if (!hasPixels && p.data == null && p.bitmap == null) throw new Error(`“${name}” has neither file bytes (data) nor pixels (width, height, rgba).`);
    if (hasPixels) {
      const { width: w, height: h } = p;
      if (!(Number.isInteger(w) && Number.isInteger(h) && w > 0 && h > 0)) throw new Error(`“${name}”: give its width and height in pixels with its RGBA pixels.`);
      const n = p.rgba.byteLength;
      if (n !== w * h * 4) throw new Error(`“${name}” is ${w}×${h}, which needs ${w * h * 4} bytes of RGBA, but ${n} were given.`);
    }
  });
}

/**
 * How the alignment starts, from the library's options: `init` (a cameras.json, text or object),
 * else `grid` with `hfov` (the CLI's --grid and --hfov), else automatic placement with `hfov`
 * (degrees across a photo's longer side) or `focalPx` (photo 0's focal length in its own pixels,
 * from EXIF) as a hint. → {init} | {grid, hfov} | {automatic: {hfov?, focal_px?}} (plain data, so
 * it can go to a worker).
 */
export function startOf(o = {}) {
  checkAlignOptions(o);
  // (a cameras.json carries its own lens; the grid and the placement take the one given)
  const lens = o.lens != null ? { lens: o.lens } : {};
  if (o.init != null) return { init: typeof o.init === 'string' ? o.init : JSON.stringify(o.init) };
  if (o.grid != null) {
    if (typeof o.grid !== 'string') throw new Error('The grid is text in the CLI’s --grid form, e.g. "-30:8,0:12,30:8".');
    const hfov = Number(o.hfov);
    if (!(hfov > 0 && hfov < (o.lens && o.lens !== 'rectilinear' ? 360 : 180))) throw new Error('With a grid, give the field of view across a photo’s longer side (hfov), in degrees between 0 and 180 (360 for a fisheye).');
    return { grid: o.grid, hfov, ...lens };
  }
  const hints = {};
  if (o.hfov != null) hints.hfov = Number(o.hfov);
  const focal = o.focalPx ?? o.focal_px;
  if (focal != null) hints.focal_px = Number(focal);
  return { automatic: hints, ...lens };
}

/**
 * After the alignment: the whole set turned to agree with `orientLike`'s rotations (a cameras.json,
 * text or object; a phone's sensor at capture) — `Mosaic.orientLike`, the gauge only — or nothing.
 * → its figures {used, left_out, rms_deg, max_deg, turn_deg} or null.
 */
export function orientAfter(m, orientLike) {
  if (orientLike == null) return null;
  return m.orientLike(typeof orientLike === 'string' ? orientLike : JSON.stringify(orientLike));
}

/**
 * Automatic placement (no grid, no cameras.json; issue #16): the photos place themselves in the
 * wasm module (`Mosaic.setAutomatic`); `hints` {hfov?, focal_px?} narrow the search. A module
 * built before it existed is refused in plain words rather than guessed at.
 */
export function setAutomatic(m, hints = {}) {
  if (typeof m.setAutomatic !== 'function') {
    throw new Error('Automatic placement (no grid) is not available in this build of the stitcher: describe how the photos were taken with a grid (rows of pitch:count, e.g. "0:8") and the field of view, or start from a cameras.json.');
  }
  const h = {};
  if (hints.hfov != null) h.hfov = hints.hfov;
  if (hints.focal_px != null) h.focal_px = hints.focal_px;
  m.setAutomatic(h);
}

/**
 * Places the photos when the start is automatic (`m.placing`), step by step:
 * `onProgress({phase: 'placing', stage, step, steps, fraction, …})` after each step (the last
 * with `stage: 'placed'`, `placed`, `photos`, `focal`, `hfov_deg`), `pause()` between steps,
 * `aborted()` → true stops with an AbortError. Returns the last report, or null when there was
 * nothing to place (a grid or cameras.json start).
 */
export async function runPlacement(m, { onProgress, pause, aborted, signal } = {}) {
  let last = null;
  while (m.placing) {
    last = m.step();
    onProgress?.(last);
    if (pause) await pause();
    if (aborted?.() || signal?.aborted) throw abortError(signal);
  }
  return last;
}

/** Gives `m` its starting cameras (see startOf). */
export function applyStart(m, start) {
  if (start.lens != null) {
    if (typeof m.setLens !== 'function') throw new Error('This build of the stitcher has no lens choice: build it again (npm run build).');
    m.setLens(start.lens);
  }
  if (start.init != null) m.setInit(start.init);
  else if (start.grid != null) m.setGrid(start.grid, start.hfov);
  else setAutomatic(m, start.automatic ?? {});
}

/** A rough 0…1 of an alignment's progress, from one step's report (levels count down to 0). */
export function progressFraction(p, searchOn = false) {
  if (p.done) return 1;
  const levels = Math.max(1, p.levels || 1);
  const lvlDone = Math.min(levels - 1, Math.max(0, levels - 1 - (p.level ?? 0)));
  const frac = (lvlDone + Math.min(1, (p.iteration || 0) / 25)) / levels;
  // With the coarse search a second pass may follow the first: each gets half.
  const f = p.pass === 2 ? 0.5 + frac / 2 : searchOn ? frac / 2 : frac;
  return Math.min(0.99, f);
}

/** Defaults of the live preview (see previewer). */
export const PREVIEW_DEFAULTS = Object.freeze({ width: 256, intervalMs: 1000, budget: 0.03 });

/**
 * The live preview of an alignment: the mosaic at `width` × `width/2` (feather, the cameras of
 * the moment, the exposure model so far: `m.renderPreview`) handed to `onFrame({phase: 'preview', stage, index, width,
 * height, rgba, level, levels, pass, iteration, render_ms})`. Stages: 'start' (the starting
 * cameras, before the first step), 'search' (after the first step when the coarse search ran in
 * it), 'level' (the first step of each new pyramid level or pass: the previous one has converged),
 * 'update' (at most every `intervalMs`, and only while the previews so far took less than `budget`
 * of the time since the start), 'final' (the result). → {start(), after(p, steps), count, ms}.
 */
export function previewer(m, { width = PREVIEW_DEFAULTS.width, intervalMs = PREVIEW_DEFAULTS.intervalMs, budget = PREVIEW_DEFAULTS.budget, onFrame, searchOn = false, now = () => performance.now() }) {
  if (!(Number.isInteger(width) && width >= 16 && width % 2 === 0 && width <= 4096)) throw new Error(`The preview width must be an even whole number of pixels from 16 to 4096, not ${width}.`);
  const t0 = now();
  let last = null; // {level, pass, t} of the last frame
  const pv = {
    count: 0,
    ms: 0,
    frame(stage, p) {
      const a = now();
      const rgba = new Uint8Array(width * (width / 2) * 4);
      m.renderPreview(width, rgba);
      const render_ms = now() - a;
      pv.ms += render_ms;
      last = { level: p?.level, pass: p?.pass, t: now() };
      onFrame({ phase: 'preview', stage, index: pv.count++, width, height: width / 2, rgba, level: p?.level ?? null, levels: p?.levels ?? null, pass: p?.pass ?? null, iteration: p?.iteration ?? 0, render_ms });
    },
    start() {
      pv.frame('start', null);
    },
    after(p, steps) {
      const t = now();
      let stage = null;
      if (p.done) stage = 'final';
      else if (steps === 1 && searchOn) stage = 'search';
      // The first step without a search: the coarsest level has begun, as the 'start' frame showed.
      else if (steps === 1) Object.assign(last, { level: p.level, pass: p.pass });
      else if (last && (p.level !== last.level || p.pass !== last.pass)) stage = 'level';
      else if (t - last.t >= intervalMs && pv.ms < budget * (t - t0)) stage = 'update';
      if (stage) pv.frame(stage, p);
    },
  };
  return pv;
}

/**
 * Steps `m`'s alignment until it has converged: `onProgress({phase: 'aligning', fraction, level,
 * levels, iteration, objective, step_deg, focal, pass, done, …})` after every Levenberg–Marquardt
 * iteration, `pause()` (a Promise) between iterations so cancellation is seen, and
 * `aborted()` → true stops with an AbortError. `preview: {onFrame, width?, intervalMs?, budget?}`
 * renders the live preview (see previewer). Returns the number of steps. (`m.start()` first
 * prepares the filters and pyramids, so that time can be told apart; the first step does it
 * otherwise.)
 */
export async function runAlignment(m, { onProgress, pause, aborted, signal, searchOn = false, preview = null } = {}) {
  let steps = 0;
  const pv = preview?.onFrame ? previewer(m, { ...preview, searchOn }) : null;
  pv?.start();
  for (;;) {
    const p = m.step();
    steps++;
    onProgress?.({ phase: 'aligning', fraction: progressFraction(p, searchOn), ...p });
    pv?.after(p, steps);
    if (p.done) return steps;
    if (pause) await pause();
    if (aborted?.() || signal?.aborted) throw abortError(signal);
  }
}

const RENDER_KEYS = new Set(['width', 'nativeScale', 'native_scale', 'projection', 'blend', 'seams', 'exposure', 'level', 'yaw', 'pitch', 'roll', 'region', 'seam', 'covered', 'jpeg', 'signal']);

/** The core's render settings from the library's (camelCase or the core's own keys); unknown keys are refused. */
export function renderSettings(o = {}) {
  checkRenderOptions(o);
  const unknown = Object.keys(o).filter((k) => !RENDER_KEYS.has(k));
  if (unknown.length) throw new Error(`Unknown render setting${unknown.length > 1 ? 's' : ''} ${unknown.map((k) => `“${k}”`).join(', ')}: use ${[...RENDER_KEYS].filter((k) => !k.includes('_')).join(', ')}.`);
  const s = {};
  const put = (k, v) => { if (v !== undefined) s[k] = v; };
  if (o.width === 'native') put('native_scale', true);
  else if (o.width !== undefined && o.width !== 'auto') put('width', o.width);
  put('native_scale', o.nativeScale ?? o.native_scale ?? s.native_scale);
  put('projection', o.projection);
  put('blend', o.blend);
  put('seams', o.seams);
  put('exposure', o.exposure);
  put('level', o.level);
  put('yaw', o.yaw);
  put('pitch', o.pitch);
  put('roll', o.roll);
  put('region', o.region);
  put('seam', o.seam);
  put('covered', o.covered);
  put('jpeg', o.jpeg);
  return s;
}

/** Checks render()'s settings' types against js/spheremosaic.d.ts (the core checks the values). */
export function checkRenderOptions(o) {
  if (o === undefined) return;
  expect(isObject(o), 'The render settings', 'an object such as {width: 4096}', o);
  if (o.signal != null) expect(isSignal(o.signal), 'signal', 'an AbortSignal (from an AbortController)', o.signal);
  if (typeof o.width !== 'string' || !['auto', 'native'].includes(o.width)) finite(o, 'width', "a number of pixels, 'auto' or 'native'");
  for (const k of ['yaw', 'pitch', 'roll']) finite(o, k, 'a number of degrees');
  for (const k of ['exposure', 'level', 'covered', 'nativeScale', 'native_scale']) if (o[k] !== undefined) expect(typeof o[k] === 'boolean', k, 'true or false', o[k]);
  for (const k of ['projection', 'blend', 'seams']) if (o[k] !== undefined) expect(typeof o[k] === 'string', k, 'text', o[k]);
  for (const k of ['region', 'seam']) {
    if (o[k] === undefined) continue;
    expect(Array.isArray(o[k]) && o[k].every((x) => typeof x === 'number'), k, 'a list of numbers', o[k]);
    o[k].forEach((x, i) => { if (!Number.isFinite(x)) throw new RangeError(`${k}[${i}] is ${x}: give a finite number.`); });
  }
}
