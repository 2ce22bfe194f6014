// spheremosaic page: photos in, capture grid, stitch in a Web Worker, spherical viewer out.
//
// Automation hooks (for tests and scripts):
//   document.body.dataset.state ∈ idle | loading | ready | aligning | rendering | done | error
//   window.spheremosaic.setGrid(rowsText, hfovDeg)  same grammar as the CLI's --grid; throws on bad text
//   window.spheremosaic.stitch()                     Promise → cameras object (rejects with an Error)
//   window.spheremosaic.result                       cameras object (cameras.json) after 'done', else null
//   window.spheremosaic.error                        message after 'error', else null
//   window.spheremosaic.setInit(cameras)             start from a cameras.json (text/object) instead
//   extras: loadSample(), cancel(), timings, images (names in order), truth (for the sample), version

import { parseExif, hfovFromExif } from './exif.js';
import {
  parseGrid, formatGrid, gridCount, presetRows, gridPoses, mulVec, rayToLonLat, relativeRotationError,
} from './grid.js';
import { SphereViewer, downscale } from './viewer.js';

const $ = (id) => document.getElementById(id);
const el = {
  drop: $('drop'), files: $('files'), sample: $('sample'), thumbs: $('thumbs'), count: $('photo-count'),
  preset: $('preset'), grid: $('grid'), hfov: $('hfov'), hfovSource: $('hfov-source'),
  rows: $('grid-rows').querySelector('tbody'), addRow: $('add-row'), gridSummary: $('grid-summary'),
  preview: $('grid-preview'), alignMax: $('align-max'), gridAccuracy: $('grid-accuracy'), focalMode: $('focal-mode'), panoWidth: $('pano-width'), workers: $('workers'),
  stitch: $('stitch'), cancel: $('cancel'), progress: $('progress'), status: $('status'), error: $('error'),
  viewer: $('viewer'), fullscreen: $('fullscreen'), flat: $('flat'),
  dlJpeg: $('dl-jpeg'), dlPng: $('dl-png'), dlJson: $('dl-json'), info: $('result-info'),
};

// Total pixels kept for the final render (RGBA bytes = 4×): enough for 28 × 12 MP photos at ~1/4.
const RENDER_PIXEL_BUDGET = 48e6;
const MAX_PANO_WIDTH = 8192;

const app = {
  state: 'idle',
  // {id, name, width, height, bitmap (≤ 320 px, for thumbnails/preview), file (decoded again at
  // stitch time, so full-size pixels are never all held at once), exif}
  images: [],
  nextId: 1,
  hfovFromUser: false,
  truth: null, // cameras object of the sample's truth
  init: null, // cameras.json text to start from instead of the grid (the sample's perturbed init)
  result: null,
  error: null,
  timings: null,
  version: null,
  pending: null, // {resolve, reject} of the running stitch()
  sampleWaiter: null,
  searchOn: false, // the running stitch searches every overlap first (grid accuracy "rough")
};

// ---------------------------------------------------------------- state, errors, status
function setState(s) {
  app.state = s;
  document.body.dataset.state = s;
  const busy = s === 'loading' || s === 'aligning' || s === 'rendering';
  el.stitch.disabled = busy || app.images.length === 0;
  el.cancel.disabled = !(s === 'aligning' || s === 'rendering');
  el.sample.disabled = busy;
  el.files.disabled = busy;
}

function showError(msg) {
  app.error = msg;
  el.error.textContent = msg;
  el.error.hidden = false;
  setState('error');
}

function clearError() {
  app.error = null;
  el.error.hidden = true;
  el.error.textContent = '';
}

function status(text) {
  el.status.textContent = text;
}

// ---------------------------------------------------------------- worker
let worker = null;
let workerReady = null;

function startWorker() {
  worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
  workerReady = new Promise((resolve, reject) => {
    worker.addEventListener('message', function first(ev) {
      if (ev.data.type === 'ready') {
        app.version = ev.data.version;
        resolve();
      } else if (ev.data.type === 'error' && ev.data.fatal) {
        reject(new Error(ev.data.message));
      }
    });
    worker.addEventListener('error', (e) => reject(new Error(`The stitcher could not start: ${e.message || 'its WebAssembly module did not load (has \`npm run build\` been run?)'}`)));
  });
  workerReady.catch(() => {});
  worker.addEventListener('message', onWorkerMessage);
}

function onWorkerMessage(ev) {
  const m = ev.data;
  switch (m.type) {
    case 'progress': {
      // level counts down to 0 (full resolution); stage counts up from the coarsest
      const levels = Math.max(1, m.levels || 1);
      const lvlDone = Math.min(levels - 1, Math.max(0, levels - 1 - (m.level ?? 0)));
      const frac = (lvlDone + Math.min(1, (m.iteration || 0) / 25)) / levels;
      // With the search, a second pass may follow the first: each gets half the bar.
      const f = m.pass === 2 ? 0.5 + frac / 2 : app.searchOn ? frac / 2 : frac;
      el.progress.value = m.done ? 1 : Math.min(0.99, f);
      const pass = m.pass === 2 ? 'second pass · ' : '';
      status(`${pass}level ${lvlDone + 1}/${levels} · iteration ${m.iteration} · objective ${fmt(m.objective)} · step ${fmt(m.step_deg)}° · f ${fmt(m.focal)} px`);
      break;
    }
    case 'phase':
      setState('rendering');
      status(`rendering the ${m.width}×${m.height} mosaic…`);
      break;
    case 'done':
      onDone(m).catch((e) => fail(`Showing the result failed: ${e.message}`));
      break;
    case 'cancelled':
      el.progress.value = 0;
      status('Cancelled.');
      setState(app.images.length ? 'ready' : 'idle');
      app.pending?.reject(new Error('cancelled'));
      app.pending = null;
      break;
    case 'gpano': {
      const w = gpanoWaiters.get(m.id);
      gpanoWaiters.delete(m.id);
      if (w) (m.error ? w.reject(new Error(m.error)) : w.resolve(m.jpeg));
      break;
    }
    case 'sample':
      app.sampleWaiter?.resolve(m);
      app.sampleWaiter = null;
      break;
    case 'error':
      if (m.restart) {
        worker.terminate();
        startWorker();
      }
      if (app.sampleWaiter) {
        app.sampleWaiter.reject(new Error(m.message));
        app.sampleWaiter = null;
      } else fail(m.message);
      break;
  }
}

const gpanoWaiters = new Map();
let gpanoId = 0;
/** JPEG bytes + crop → JPEG bytes with the GPano XMP (done by the core, in the worker). */
function withGpano(jpeg, crop) {
  return new Promise((resolve, reject) => {
    const id = ++gpanoId;
    gpanoWaiters.set(id, { resolve, reject });
    worker.postMessage({ type: 'gpano', id, jpeg, crop }, [jpeg]);
  });
}

/** Bounding box of the covered (alpha > 0) pixels, widened to even sizes (as the CLI crops). */
function coverage({ width: w, height: h, data }) {
  let x0 = w, x1 = 0, y0 = h, y1 = 0;
  for (let y = 0; y < h; y++) {
    const row = y * w * 4;
    let first = -1, last = -1;
    for (let x = 0; x < w; x++) {
      if (data[row + x * 4 + 3] > 0) {
        if (first < 0) first = x;
        last = x;
      }
    }
    if (first < 0) continue;
    x0 = Math.min(x0, first);
    x1 = Math.max(x1, last + 1);
    y0 = Math.min(y0, y);
    y1 = y + 1;
  }
  if (x0 >= x1) return { fullWidth: w, width: w, height: h, left: 0, top: 0 };
  if ((x1 - x0) % 2) (x1 < w ? x1++ : x0--);
  if ((y1 - y0) % 2) (y1 < h ? y1++ : y0--);
  return { fullWidth: w, width: x1 - x0, height: y1 - y0, left: x0, top: y0 };
}

function fail(msg) {
  showError(msg);
  status('Stopped.');
  el.progress.value = 0;
  app.pending?.reject(new Error(msg));
  app.pending = null;
}

const fmt = (x) => (x == null || !Number.isFinite(x) ? '—' : Math.abs(x) >= 1e4 || Math.abs(x) < 1e-3 ? x.toExponential(3) : x.toPrecision(4));

// ---------------------------------------------------------------- loading photos
const IMAGE_EXT = /\.(jpe?g|png|webp|gif|bmp|avif|tiff?)$/i;

async function addFiles(fileList) {
  const files = [...fileList];
  if (!files.length) return;
  clearError();
  setState('loading');
  status(`reading ${files.length} file${files.length > 1 ? 's' : ''}…`);
  app.truth = null;
  const bad = [];
  const loaded = [];
  let initFile = null;
  for (const file of files) {
    if (/\.json$/i.test(file.name) || file.type === 'application/json') {
      initFile = file; // a cameras.json to start from (instead of the grid)
      continue;
    }
    try {
      if (file.type && !file.type.startsWith('image/') && !IMAGE_EXT.test(file.name)) throw new Error('not an image');
      const full = await createImageBitmap(file, { imageOrientation: 'from-image' }); // upright by EXIF
      const tw = Math.min(320, full.width);
      const bitmap = await createImageBitmap(full, { resizeWidth: tw, resizeHeight: Math.max(1, Math.round((tw * full.height) / full.width)), resizeQuality: 'high' });
      const { width, height } = full;
      full.close();
      let exif = {};
      if (/jpe?g$/i.test(file.type) || /\.jpe?g$/i.test(file.name)) {
        exif = parseExif(await file.slice(0, 256 * 1024).arrayBuffer());
      }
      loaded.push({ id: app.nextId++, name: file.name, width, height, bitmap, file, exif });
    } catch {
      bad.push(file.name);
    }
  }
  loaded.sort((a, b) => a.name.localeCompare(b.name, undefined, { numeric: true }));
  app.images.push(...loaded);
  afterImagesChanged();
  if (!app.hfovFromUser) {
    for (const im of loaded) {
      const g = hfovFromExif(im.exif, im.width, im.height);
      if (g) {
        el.hfov.value = g.hfov;
        el.hfovSource.textContent = `from ${g.source} (${im.name})`;
        break;
      }
    }
  }
  autoPreset();
  if (initFile) {
    try {
      setInitInternal(await initFile.text(), initFile.name);
    } catch (e) {
      bad.length = 0;
      showError(e.message);
      status(app.images.length ? `${app.images.length} photos loaded.` : 'Add photos to start.');
      return;
    }
  }
  if (bad.length) {
    const list = bad.map((n) => `“${n}”`).join(', ');
    showError(`${bad.length === 1 ? `${list} is not an image` : `${list} are not images`} this browser can read (JPEG, PNG or WebP photos are needed); ${bad.length === 1 ? 'it was' : 'they were'} skipped.`);
    status(app.images.length ? `${app.images.length} photos loaded.` : 'Add photos to start.');
    return;
  }
  setState(app.images.length ? 'ready' : 'idle');
  status(`${app.images.length} photos loaded. Check the grid, then Stitch.`);
}

async function loadSample() {
  clearError();
  setState('loading');
  status('synthesising the sample (a procedural 360° scene)…');
  try {
    await workerReady;
    const grid = '0:8';
    const hfov = 70;
    const s = await new Promise((resolve, reject) => {
      app.sampleWaiter = { resolve, reject };
      worker.postMessage({ type: 'sample', grid, hfov, width: 320, height: 240, seed: 1 });
    });
    app.images = [];
    for (const im of s.images) {
      const data = new ImageData(new Uint8ClampedArray(im.rgba), im.width, im.height);
      const bitmap = await createImageBitmap(data);
      app.images.push({ id: app.nextId++, name: im.name, width: im.width, height: im.height, bitmap, exif: {} });
    }
    app.truth = typeof s.truth === 'string' ? JSON.parse(s.truth) : s.truth;
    afterImagesChanged();
    setGridInternal(s.grid, s.hfov);
    el.hfovSource.textContent = 'the sample’s nominal field of view';
    // Start from the sample's own initial cameras (off by 2° each and 5 % in focal length), so the
    // demo shows the optimiser at work; editing the grid or the photos switches back to the grid.
    app.init = s.init;
    app.initLabel = 'the sample’s perturbed initial cameras (2°, 5 %)';
    setState('ready');
    status(`Sample loaded: ${app.images.length} views of a procedural scene. Press Stitch.`);
  } catch (e) {
    showError(`The sample could not be made: ${e.message}`);
  }
}

function afterImagesChanged() {
  app.init = null;
  renderThumbs();
  const n = app.images.length;
  el.count.textContent = n ? `${n} photo${n > 1 ? 's' : ''}${n ? ` · ${app.images[0].width}×${app.images[0].height}` : ''}` : '';
  updateGridSummary();
  drawPreview();
  if (app.state !== 'loading' && app.state !== 'error') setState(n ? 'ready' : 'idle');
}

// ---------------------------------------------------------------- thumbnails (reorderable)
let dragId = null;

function renderThumbs() {
  el.thumbs.replaceChildren();
  app.images.forEach((im, k) => {
    const li = document.createElement('li');
    li.draggable = true;
    li.dataset.id = im.id;
    const c = document.createElement('canvas');
    c.width = 104;
    c.height = 78;
    const ctx = c.getContext('2d');
    const s = Math.max(104 / im.width, 78 / im.height);
    ctx.drawImage(im.bitmap, (104 - im.width * s) / 2, (78 - im.height * s) / 2, im.width * s, im.height * s);
    const num = document.createElement('span');
    num.className = 'num';
    num.textContent = k;
    const name = document.createElement('div');
    name.className = 'name';
    name.textContent = im.name;
    name.title = `${im.name} (${im.width}×${im.height})`;
    const moves = document.createElement('div');
    moves.className = 'moves';
    for (const [label, d, title] of [['◀', -1, 'earlier'], ['✕', 0, 'remove'], ['▶', 1, 'later']]) {
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = label;
      b.title = title;
      b.addEventListener('click', () => moveImage(im.id, d));
      moves.append(b);
    }
    li.append(c, num, name, moves);
    li.addEventListener('dragstart', (e) => {
      dragId = im.id;
      li.classList.add('dragging');
      e.dataTransfer.effectAllowed = 'move';
      e.dataTransfer.setData('text/plain', String(im.id));
    });
    li.addEventListener('dragend', () => {
      dragId = null;
      li.classList.remove('dragging');
    });
    li.addEventListener('dragover', (e) => {
      if (dragId == null) return;
      e.preventDefault();
      li.classList.add('drop-before');
    });
    li.addEventListener('dragleave', () => li.classList.remove('drop-before'));
    li.addEventListener('drop', (e) => {
      if (dragId == null) return;
      e.preventDefault();
      e.stopPropagation();
      li.classList.remove('drop-before');
      const from = app.images.findIndex((x) => x.id === dragId);
      const [moved] = app.images.splice(from, 1);
      const to = app.images.findIndex((x) => x.id === im.id);
      app.images.splice(to, 0, moved);
      afterImagesChanged();
    });
    el.thumbs.append(li);
  });
}

function moveImage(id, d) {
  const i = app.images.findIndex((x) => x.id === id);
  if (i < 0) return;
  if (d === 0) app.images.splice(i, 1);
  else {
    const j = i + d;
    if (j < 0 || j >= app.images.length) return;
    [app.images[i], app.images[j]] = [app.images[j], app.images[i]];
  }
  afterImagesChanged();
}

// ---------------------------------------------------------------- grid helper
function currentRows() {
  try {
    return parseGrid(el.grid.value);
  } catch {
    return null;
  }
}

function setGridInternal(text, hfov) {
  const rows = parseGrid(text); // throws with a plain-words message
  app.init = null;
  el.grid.value = formatGrid(rows);
  if (hfov != null) {
    const h = Number(hfov);
    if (!Number.isFinite(h) || h <= 0 || h >= 180) throw new Error('The field of view must be a number of degrees between 0 and 180.');
    el.hfov.value = h;
    app.hfovFromUser = true;
  }
  el.preset.value = '';
  renderRowsTable(rows);
  updateGridSummary();
  drawPreview();
}

/**
 * Starts the next stitch from a cameras.json (text) instead of the grid: photos are put in its
 * order by name; its intrinsics are in the photos' own pixels. Editing the grid drops it.
 */
function setInitInternal(text, label = 'cameras.json') {
  let cams;
  try {
    cams = JSON.parse(text);
  } catch (e) {
    throw new Error(`“${label}” is not valid JSON (${e.message}).`);
  }
  if (!cams || !Array.isArray(cams.images) || !cams.intrinsics) {
    throw new Error(`“${label}” is not a cameras.json: it needs "intrinsics" and "images".`);
  }
  const byName = new Map(app.images.map((im) => [im.name, im]));
  const missing = cams.images.filter((e) => !byName.has(e.name)).map((e) => e.name);
  if (missing.length) {
    throw new Error(`“${label}” names ${missing.length} photo${missing.length > 1 ? 's' : ''} that ${missing.length > 1 ? 'are' : 'is'} not loaded: ${missing.slice(0, 5).join(', ')}${missing.length > 5 ? ', …' : ''}.`);
  }
  if (cams.images.length !== app.images.length) {
    throw new Error(`“${label}” lists ${cams.images.length} photos but ${app.images.length} are loaded.`);
  }
  app.images = cams.images.map((e) => byName.get(e.name));
  afterImagesChanged(); // clears app.init
  app.init = text;
  app.initLabel = label;
  el.gridSummary.textContent = `Starting from ${label} (its rotations and intrinsics); edit the grid to use the grid instead.`;
}

function renderRowsTable(rows) {
  el.rows.replaceChildren();
  rows.forEach((r, i) => {
    const tr = document.createElement('tr');
    const cell = (key, step) => {
      const td = document.createElement('td');
      const inp = document.createElement('input');
      inp.type = 'number';
      inp.step = step;
      inp.value = r[key] ?? '';
      if (key === 'step') inp.placeholder = 'full turn';
      inp.addEventListener('input', () => {
        app.init = null;
        const cur = currentRows() || rows;
        const v = inp.value.trim();
        // An empty step means a full turn (360° / count).
        cur[i] = { ...cur[i], [key]: key === 'step' && (v === '' || Number(v) === 0) ? undefined : Number(v) };
        el.grid.value = formatGrid(cur);
        updateGridSummary();
        drawPreview();
      });
      td.append(inp);
      return td;
    };
    const th = document.createElement('td');
    th.textContent = i + 1;
    const del = document.createElement('td');
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = 'remove';
    b.addEventListener('click', () => {
      const cur = currentRows() || rows;
      cur.splice(i, 1);
      if (!cur.length) cur.push({ pitch: 0, count: Math.max(1, app.images.length), yaw0: 0 });
      el.grid.value = formatGrid(cur);
      renderRowsTable(cur);
      updateGridSummary();
      drawPreview();
    });
    del.append(b);
    tr.append(th, cell('pitch', 'any'), cell('count', 1), cell('yaw0', 'any'), cell('step', 'any'), del);
    el.rows.append(tr);
  });
}

function autoPreset() {
  // With a fresh set of photos whose count does not match the grid, fall back to one row of N.
  const rows = currentRows();
  const n = app.images.length;
  if (n && (!rows || gridCount(rows) !== n)) {
    const r = presetRows('row', n);
    el.grid.value = formatGrid(r);
    renderRowsTable(r);
  }
  updateGridSummary();
  drawPreview();
}

function updateGridSummary() {
  const n = app.images.length;
  let rows;
  try {
    rows = parseGrid(el.grid.value);
  } catch (e) {
    el.gridSummary.textContent = e.message;
    return;
  }
  const c = gridCount(rows);
  el.gridSummary.textContent = `${rows.length} row${rows.length > 1 ? 's' : ''}, ${c} position${c > 1 ? 's' : ''}` +
    (n ? (c === n ? ` — matches the ${n} photos.` : ` — but there are ${n} photos.`) : '.');
}

function imageAspect() {
  const im = app.images[0];
  return im ? im.height / im.width : 0.75;
}

function drawPreview() {
  const c = el.preview;
  const ctx = c.getContext('2d', { willReadFrequently: true });
  const W = c.width, H = c.height;
  ctx.fillStyle = '#05080a';
  ctx.fillRect(0, 0, W, H);
  const rows = currentRows();
  const hfov = Number(el.hfov.value);
  const ok = rows && hfov > 0 && hfov < 180;
  const poses = ok ? gridPoses(rows) : [];
  const t = Math.tan((hfov * Math.PI) / 360);
  const tv = t * imageAspect();
  if (ok && app.images.length === poses.length) paintInitialMosaic(ctx, W, H, poses, t, tv);
  ctx.strokeStyle = 'rgba(120, 140, 155, 0.35)';
  ctx.lineWidth = 1;
  ctx.fillStyle = '#8796a3';
  ctx.font = '10px system-ui, sans-serif';
  for (let lon = -180; lon <= 180; lon += 30) {
    const x = ((lon + 180) / 360) * W;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H); ctx.stroke();
    if (lon > -180 && lon < 180) ctx.fillText(`${lon}°`, x + 2, H - 3);
  }
  for (let lat = -60; lat <= 60; lat += 30) {
    const y = ((90 - lat) / 180) * H;
    ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(W, y); ctx.stroke();
    ctx.fillText(`${lat}°`, 2, y - 2);
  }
  if (!ok) return;
  const toXY = ([lon, lat]) => [((lon / Math.PI + 1) / 2) * W, (0.5 - lat / Math.PI) * H];
  poses.forEach((p, k) => {
    // border of the photo, sampled, as world rays → lon/lat, unwrapped so the outline is continuous
    const pts = [];
    const N = 16;
    for (let i = 0; i < N; i++) pts.push([-t + (2 * t * i) / N, -tv]);
    for (let i = 0; i < N; i++) pts.push([t, -tv + (2 * tv * i) / N]);
    for (let i = 0; i < N; i++) pts.push([t - (2 * t * i) / N, tv]);
    for (let i = 0; i < N; i++) pts.push([-t, tv - (2 * tv * i) / N]);
    let prev = null;
    const xy = pts.map(([x, y]) => {
      let [lon, lat] = rayToLonLat(mulVec(p.C, [x, y, 1]));
      if (prev != null) while (lon - prev > Math.PI) lon -= 2 * Math.PI;
      if (prev != null) while (prev - lon > Math.PI) lon += 2 * Math.PI;
      prev = lon;
      return toXY([lon, lat]);
    });
    const hue = (k * 137.5) % 360;
    for (const off of [-W, 0, W]) {
      ctx.beginPath();
      xy.forEach(([x, y], i) => (i ? ctx.lineTo(x + off, y) : ctx.moveTo(x + off, y)));
      ctx.closePath();
      ctx.strokeStyle = `hsla(${hue}, 85%, 65%, 0.8)`;
      ctx.stroke();
    }
    const [cx, cy] = toXY(rayToLonLat(mulVec(p.C, [0, 0, 1])));
    ctx.font = 'bold 13px system-ui, sans-serif';
    ctx.lineWidth = 3;
    ctx.strokeStyle = 'rgba(0,0,0,0.8)';
    ctx.strokeText(String(k), cx - 4, cy + 4);
    ctx.fillStyle = '#fff';
    ctx.fillText(String(k), cx - 4, cy + 4);
    ctx.lineWidth = 1;
  });
}

/** Small RGBA copy of a photo for the preview (cached). */
function smallCopy(im) {
  if (!im.small) {
    const w = 96, h = Math.max(1, Math.round((96 * im.height) / im.width));
    const c = new OffscreenCanvas(w, h);
    const cx = c.getContext('2d', { willReadFrequently: true });
    cx.drawImage(im.bitmap, 0, 0, w, h);
    im.small = cx.getImageData(0, 0, w, h);
  }
  return im.small;
}

/**
 * Paints the photos where the grid starts them: each preview pixel shows the photo whose axis is
 * nearest among those that see it (a rough initial mosaic, before any alignment).
 */
function paintInitialMosaic(ctx, W, H, poses, t, tv) {
  const smalls = app.images.map(smallCopy);
  const out = ctx.getImageData(0, 0, W, H);
  const o = out.data;
  // world→camera R = Cᵀ: camera x, y, z components are the columns of C dotted with d
  const R = poses.map(({ C }) => [C[0][0], C[1][0], C[2][0], C[0][1], C[1][1], C[2][1], C[0][2], C[1][2], C[2][2]]);
  for (let y = 0; y < H; y++) {
    const lat = (0.5 - (y + 0.5) / H) * Math.PI;
    const cl = Math.cos(lat), dy = -Math.sin(lat);
    for (let x = 0; x < W; x++) {
      const lon = ((x + 0.5) / W - 0.5) * 2 * Math.PI;
      const dx = cl * Math.sin(lon), dz = cl * Math.cos(lon);
      let best = -1, bz = 0, bu = 0, bv = 0;
      for (let k = 0; k < R.length; k++) {
        const r = R[k];
        const cz = r[6] * dx + r[7] * dy + r[8] * dz;
        if (cz <= bz) continue;
        const nx = (r[0] * dx + r[1] * dy + r[2] * dz) / cz;
        const ny = (r[3] * dx + r[4] * dy + r[5] * dz) / cz;
        if (nx <= -t || nx >= t || ny <= -tv || ny >= tv) continue;
        best = k; bz = cz; bu = (nx / t + 1) / 2; bv = (ny / tv + 1) / 2;
      }
      if (best < 0) continue;
      const sm = smalls[best];
      const si = (Math.min(sm.height - 1, (bv * sm.height) | 0) * sm.width + Math.min(sm.width - 1, (bu * sm.width) | 0)) * 4;
      const di = (y * W + x) * 4;
      o[di] = sm.data[si] * 0.8;
      o[di + 1] = sm.data[si + 1] * 0.8;
      o[di + 2] = sm.data[si + 2] * 0.8;
      o[di + 3] = 255;
    }
  }
  ctx.putImageData(out, 0, 0);
}

// ---------------------------------------------------------------- stitch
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

function stitch() {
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
  await workerReady;
  app.t0 = performance.now();
  const w = app.images[0].width, h = app.images[0].height;
  const alignMax = Math.max(64, Number(el.alignMax.value) || 1024);
  // One scale for every photo (one camera): the longest side of any photo becomes at most alignMax.
  const longest = Math.max(...app.images.map((im) => Math.max(im.width, im.height)));
  const sAlign = Math.min(1, alignMax / longest);
  const sized = (im, sc) => [Math.max(8, Math.round(im.width * sc)), Math.max(8, Math.round(im.height * sc))];
  const [aw, ah] = sized(app.images[0], sAlign);
  const pixels = app.images.reduce((n, im) => n + im.width * im.height, 0);
  const sRender = Math.min(1, Math.sqrt(RENDER_PIXEL_BUDGET / pixels));
  app.scale = { align: aw / w, alignH: ah / h, sizes: app.images.map((im) => [im.width, im.height]) };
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
    const out = { name: im.name, width: iaw, height: iah, rgba };
    if (rw > iaw) {
      const r = bitmapToRGBA(src, rw, rh);
      transfer.push(r);
      out.render = { width: rw, height: rh, rgba: r };
    }
    if (im.file) src.close();
    images.push(out);
  }
  const pw = el.panoWidth.value === 'auto' ? 'auto' : Math.min(MAX_PANO_WIDTH, Number(el.panoWidth.value));
  const job = { type: 'stitch', images, panoWidth: pw, workers: el.workers.value };
  const range = Number(el.gridAccuracy.value) || 0;
  const options = {};
  if (range > 0) options.search_range_deg = range;
  if (el.focalMode.value === 'per-photo') options.per_photo_focal = true;
  if (Object.keys(options).length) job.options = options;
  app.searchOn = range > 0;
  if (app.init) {
    job.init = scaleInit(app.init, aw / w, ah / h, images.map((im) => [im.width, im.height]));
    status(`aligning ${images.length} photos at ${aw}×${ah} from ${app.initLabel}…`);
  } else {
    job.grid = { text: formatGrid(rows), hfov };
    status(`aligning ${images.length} photos at ${aw}×${ah}…`);
  }
  worker.postMessage(job, transfer);
}

/** A cameras.json text in the photos' pixels → in alignment pixels (sx, sy = scale factors). */
function scaleInit(text, sx, sy, sizes) {
  const c = JSON.parse(text);
  const fix = (o) => {
    if (o.f != null) o.f *= sx;
    if (o.cx != null) o.cx = sx * (o.cx + 0.5) - 0.5;
    if (o.cy != null) o.cy = sy * (o.cy + 0.5) - 0.5;
  };
  if (c.intrinsics) fix(c.intrinsics);
  c.images.forEach((im, k) => {
    fix(im);
    [im.width, im.height] = sizes[k] ?? sizes[0];
  });
  return JSON.stringify(c);
}

/** cameras.json from the worker is in alignment pixels: report it at the photos' own size. */
function toOriginalScale(cams) {
  const { align, alignH, sizes } = app.scale;
  if (align === 1 && alignH === 1) return cams;
  const out = structuredClone(cams);
  const fix = (o) => {
    if (o.f != null) o.f /= align;
    if (o.cx != null) o.cx = (o.cx + 0.5) / align - 0.5;
    if (o.cy != null) o.cy = (o.cy + 0.5) / alignH - 0.5;
  };
  if (out.intrinsics) fix(out.intrinsics);
  (out.images || []).forEach((im, k) => {
    fix(im);
    [im.width, im.height] = sizes[k] ?? sizes[0];
  });
  return out;
}

async function onDone(m) {
  const cams = toOriginalScale(JSON.parse(m.cameras));
  const total = performance.now() - app.t0;
  app.timings = { ...m.timings, total_ms: total };
  const { width, height } = m.pano;
  const data = new Uint8ClampedArray(m.pano.rgba);
  const pano = { width, height, data };
  // flat preview
  const full = new OffscreenCanvas(width, height);
  full.getContext('2d').putImageData(new ImageData(data, width, height), 0, 0);
  const fctx = el.flat.getContext('2d');
  el.flat.height = Math.round(el.flat.width / 2);
  fctx.fillStyle = '#05080a';
  fctx.fillRect(0, 0, el.flat.width, el.flat.height);
  fctx.imageSmoothingQuality = 'high';
  fctx.drawImage(full, 0, 0, el.flat.width, el.flat.height);
  viewer.setImage(pano);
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

const urls = [];

/**
 * Download links: cameras.json at once; PNG and JPEG encoded in the background after `done`
 * (a large mosaic takes seconds); a click before that waits for its encoding.
 */
function setDownloads(full, pano, cams) {
  while (urls.length) URL.revokeObjectURL(urls.pop());
  const link = (a, blob) => {
    const u = URL.createObjectURL(blob);
    urls.push(u);
    a.href = u;
  };
  for (const a of [el.dlPng, el.dlJpeg, el.dlJson]) {
    a.removeAttribute('href');
    a.classList.remove('disabled');
  }
  link(el.dlJson, new Blob([JSON.stringify(cams, null, 2) + '\n'], { type: 'application/json' }));
  const jpeg = async () => {
    // Cropped to the covered part (JPEG has no alpha: what is left uncovered becomes black), with
    // the GPano XMP saying where the crop sits on the sphere — the same file the CLI writes.
    const crop = coverage(pano);
    const j = new OffscreenCanvas(crop.width, crop.height);
    const jctx = j.getContext('2d');
    jctx.fillStyle = '#000';
    jctx.fillRect(0, 0, j.width, j.height);
    jctx.drawImage(full, -crop.left, -crop.top);
    const plain = await j.convertToBlob({ type: 'image/jpeg', quality: 0.92 });
    return new Blob([await withGpano(await plain.arrayBuffer(), crop)], { type: 'image/jpeg' });
  };
  const pending = new Map();
  const png = full.convertToBlob({ type: 'image/png' });
  pending.set(el.dlPng, png);
  pending.set(el.dlJpeg, png.then(jpeg)); // one after the other: less memory at once
  for (const [a, p] of pending) {
    const label = a.dataset.label || (a.dataset.label = a.textContent);
    a.textContent = `${label} (encoding…)`;
    p.then((blob) => {
      link(a, blob);
      a.textContent = label;
    }).catch((err) => {
      a.textContent = label;
      a.classList.add('disabled');
      showError(`The ${a === el.dlPng ? 'PNG' : 'JPEG'} could not be made: ${err.message}`);
    });
    a.onclick = async (e) => {
      if (a.href) return; // ready: the browser downloads it
      e.preventDefault();
      await p.catch(() => {});
      if (a.href) a.click();
    };
  }
}

function cancel() {
  if (app.state === 'aligning' || app.state === 'rendering') {
    worker.postMessage({ type: 'cancel' });
    status('cancelling…');
    // Rendering is one long wasm call: if the worker does not answer soon, restart it.
    const pending = app.pending;
    setTimeout(() => {
      if (app.pending && app.pending === pending && (app.state === 'aligning' || app.state === 'rendering')) {
        worker.terminate();
        startWorker();
        onWorkerMessage({ data: { type: 'cancelled' } });
      }
    }, 1500);
  }
}

// ---------------------------------------------------------------- wiring
const viewer = new SphereViewer(el.viewer);

// ---------------------------------------------------------------- mosaic size limits
// Stitching a W × W/2 mosaic holds about 30 bytes per mosaic pixel in the worker (multi-band
// pyramids, the RGBA output, the copy sent back); wasm32 can address 4 GiB, and
// navigator.deviceMemory (GiB, rounded, capped at 8) hints at the device. The viewer's texture
// is at most the GPU's MAX_TEXTURE_SIZE wide (a wider mosaic is shown downscaled; the download
// keeps its full size).
const BYTES_PER_PANO_PIXEL = 30;
function panoLimits() {
  const deviceBytes = (navigator.deviceMemory || 4) * 2 ** 30;
  const budget = Math.min(2 ** 32, deviceBytes / 2);
  // The widths the page offers; the smallest is the fallback when nothing fits.
  const widths = [...el.panoWidth.options].map((o) => Number(o.value)).filter((w) => w > 0).sort((a, b) => a - b);
  let fit = widths[0];
  for (const w of widths) if (w * (w / 2) * BYTES_PER_PANO_PIXEL <= budget) fit = w;
  return { fit, texture: viewer.maxTex || 2048, budget };
}

function checkPanoWidth() {
  const box = $('pano-warning');
  const v = el.panoWidth.value;
  if (v === 'auto') {
    box.hidden = true;
    return;
  }
  const w = Number(v);
  const { fit, texture, budget } = panoLimits();
  const need = w * (w / 2) * BYTES_PER_PANO_PIXEL;
  const gb = (b) => (b / 2 ** 30).toFixed(1);
  const msgs = [];
  if (w > fit) msgs.push(`A ${w}×${w / 2} mosaic needs about ${gb(need)} GB while stitching; this device can spare about ${gb(budget)} GB, so it may run out of memory.`);
  if (w > texture) msgs.push(`This GPU shows at most ${texture} pixels across, so the viewer will show it downscaled (the download keeps ${w}).`);
  box.hidden = msgs.length === 0;
  box.querySelector('span').textContent = msgs.join(' ');
  $('pano-fit').hidden = w <= fit;
  $('pano-fit').textContent = `Use ${fit} (the largest that fits)`;
}
el.panoWidth.addEventListener('change', checkPanoWidth);
$('pano-fit').addEventListener('click', () => {
  el.panoWidth.value = String(panoLimits().fit);
  checkPanoWidth();
});
el.viewer.dataset.renderer = viewer.mode;

el.files.addEventListener('change', () => {
  addFiles(el.files.files);
  el.files.value = '';
});
for (const t of ['dragenter', 'dragover']) {
  el.drop.addEventListener(t, (e) => {
    if (dragId != null) return;
    e.preventDefault();
    el.drop.classList.add('over');
  });
}
for (const t of ['dragleave', 'drop']) el.drop.addEventListener(t, () => el.drop.classList.remove('over'));
el.drop.addEventListener('drop', (e) => {
  if (dragId != null) return;
  e.preventDefault();
  addFiles(e.dataTransfer.files);
});
// Dropping a file anywhere else must not navigate away from the page.
window.addEventListener('dragover', (e) => e.preventDefault());
window.addEventListener('drop', (e) => e.preventDefault());

el.sample.addEventListener('click', loadSample);
el.stitch.addEventListener('click', () => stitch().catch(() => {}));
el.cancel.addEventListener('click', cancel);
el.fullscreen.addEventListener('click', () => viewer.toggleFullscreen());
el.grid.addEventListener('input', () => {
  app.init = null;
  const rows = currentRows();
  if (rows) renderRowsTable(rows);
  el.preset.value = '';
  updateGridSummary();
  drawPreview();
});
el.hfov.addEventListener('input', () => {
  app.init = null;
  app.hfovFromUser = true;
  el.hfovSource.textContent = '';
  drawPreview();
});
el.preset.addEventListener('change', () => {
  app.init = null;
  const rows = presetRows(el.preset.value, app.images.length || 8);
  if (!rows) return;
  el.grid.value = formatGrid(rows);
  renderRowsTable(rows);
  updateGridSummary();
  drawPreview();
});
el.addRow.addEventListener('click', () => {
  app.init = null;
  const rows = currentRows() || [];
  rows.push({ pitch: rows.length ? rows[rows.length - 1].pitch + 30 : 0, count: 8, yaw0: 0 });
  el.grid.value = formatGrid(rows);
  renderRowsTable(rows);
  updateGridSummary();
  drawPreview();
});

window.spheremosaic = {
  setGrid(rowsText, hfovDeg) {
    setGridInternal(rowsText, hfovDeg);
  },
  /** Start from a cameras.json (text or object) instead of the grid; photos must be loaded. */
  setInit(cameras) {
    setInitInternal(typeof cameras === 'string' ? cameras : JSON.stringify(cameras), 'the given cameras');
  },
  stitch,
  cancel,
  loadSample,
  get result() { return app.result; },
  get error() { return app.error; },
  get state() { return app.state; },
  get timings() { return app.timings; },
  get truth() { return app.truth; },
  get version() { return app.version; },
  get images() { return app.images.map((i) => i.name); },
};

startWorker();
renderRowsTable(parseGrid(el.grid.value));
updateGridSummary();
drawPreview();
setState('idle');
workerReady.catch((e) => showError(e.message));
