// The photos: adding files (with a dropped cameras.json to start from) or the built-in sample,
// the thumbnails in capture order (drag, ◀ ✕ ▶), the field of view read from EXIF, and starting
// from a cameras.json (which puts the photos in its order). Only small copies are kept: photos
// from files are decoded again at stitch time (stitch.js).

import { exifIgnored, parseExif, hfovFromExif } from './exif.js';
import { updateStartSummary } from './start.js';
import { app, el, setState, showError, clearError, status } from './state.js';
import { whenReady, requestSample } from './worker-client.js';
import { autoPreset, setGrid, showInitSummary, updateGridSummary } from './grid-editor.js';
import { drawPreview } from './preview.js';
import { clearResult } from './stitch.js';

const IMAGE_EXT = /\.(jpe?g|png|webp|gif|bmp|avif|tiff?)$/i;

/** "1 photo", "3 photos". */
export const photos = (n) => `${n} photo${n === 1 ? '' : 's'}`;

/** The hex SHA-256 of a file's bytes: the same photo chosen twice is found even under another name. */
async function digest(file) {
  const h = await crypto.subtle.digest('SHA-256', await file.arrayBuffer());
  return Array.from(new Uint8Array(h), (b) => b.toString(16).padStart(2, '0')).join('');
}

/** Why `file` (hash `hash`) cannot join the photos, in words, or null. */
function duplicateOf(file, hash, more) {
  const all = [...app.images, ...more];
  const same = all.find((im) => im.hash === hash);
  if (same) {
    return same.name === file.name
      ? `“${file.name}” is already in the list (the same photo chosen twice)`
      : `“${file.name}” is the same photo as “${same.name}”, already in the list`;
  }
  if (all.some((im) => im.name === file.name)) {
    return `another photo is already named “${file.name}” (photos are told apart by their file names: rename one)`;
  }
  return null;
}

/**
 * Starts a new set: the photos, the hints given for them (field of view, grid, a cameras.json
 * start), the sample's truth and the result all go. How the stitch starts (Automatic or grid)
 * is the user's habit, not the set's: it stays.
 */
export function newSet() {
  if (app.pending) return; // a stitch runs: Cancel first (the button is disabled meanwhile)
  hideSetChoice();
  for (const im of app.images) im.bitmap?.close?.();
  Object.assign(app, { images: [], set: null, truth: null, init: null, initLabel: null, hfovFromUser: false, orientLike: null });
  // (the page's defaults: the markup's own values)
  el.hfov.value = el.hfov.defaultValue;
  el.hfovSource.textContent = '';
  setGrid(el.grid.defaultValue);
  clearResult();
  clearError();
  afterImagesChanged();
  updateStartSummary(); // the line under the choice: no hint any more
  setState('idle');
  status('Add photos to start.');
}

let choice = null; // the files waiting while the page asks whether they join the set

function hideSetChoice() {
  el.setChoice.hidden = true;
  choice?.resolve(null);
  choice = null;
}

/**
 * Photos dropped while a result is shown: join these photos, or start a new set? → 'add' | 'new'
 * (null when another drop replaced the question).
 */
function askAddOrNew(n) {
  choice?.resolve(null);
  el.setChoiceText.textContent = `You already have a panorama of ${photos(app.images.length)}. Add ${n === 1 ? 'this photo' : `these ${n} photos`} to it, or start a new panorama with ${n === 1 ? 'it' : 'them'}?`;
  el.setChoice.hidden = false;
  el.setChoice.scrollIntoView({ block: 'nearest' });
  el.setNew.focus();
  return new Promise((resolve) => { choice = { resolve }; });
}

export async function addFiles(fileList) {
  const files = [...fileList];
  if (!files.length) return;
  if (app.pending) return; // (the inputs are disabled while a stitch runs)
  const photosIn = files.filter((f) => !/\.json$/i.test(f.name) && f.type !== 'application/json').length;
  // The sample is its own set: the user's photos put it away. After a result, ask.
  if (app.set === 'sample') newSet();
  else if (app.result && app.images.length && photosIn) {
    const answer = await askAddOrNew(photosIn);
    if (!answer) return;
    hideSetChoice();
    if (answer === 'new') newSet();
    else clearResult(); // the result was of the set before these photos joined it
  }
  app.set = 'photos';
  clearError();
  setState('loading');
  status(`reading ${files.length} file${files.length > 1 ? 's' : ''}…`);
  app.truth = null;
  const bad = [];
  const dupes = [];
  const loaded = [];
  let initFile = null;
  for (const file of files) {
    if (/\.json$/i.test(file.name) || file.type === 'application/json') {
      initFile = file; // a cameras.json to start from (instead of the grid)
      continue;
    }
    try {
      if (file.type && !file.type.startsWith('image/') && !IMAGE_EXT.test(file.name)) throw new Error('not an image');
      const hash = await digest(file);
      const why = duplicateOf(file, hash, loaded);
      if (why) {
        dupes.push(why);
        continue;
      }
      const full = await createImageBitmap(file, { imageOrientation: 'from-image' }); // upright by EXIF
      const tw = Math.min(320, full.width);
      const bitmap = await createImageBitmap(full, { resizeWidth: tw, resizeHeight: Math.max(1, Math.round((tw * full.height) / full.width)), resizeQuality: 'high' });
      const { width, height } = full;
      full.close();
      let exif = {};
      if (/jpe?g$/i.test(file.type) || /\.jpe?g$/i.test(file.name)) {
        exif = parseExif(await file.slice(0, 256 * 1024).arrayBuffer());
      }
      loaded.push({ id: app.nextId++, name: file.name, width, height, bitmap, file, exif, hash });
    } catch {
      bad.push(file.name);
    }
  }
  loaded.sort((a, b) => a.name.localeCompare(b.name, undefined, { numeric: true }));
  app.images.push(...loaded);
  afterImagesChanged();
  // A broken EXIF focal length (0.0001 mm, 10⁹ mm, a 35 mm-equivalent of 1 mm) is said and
  // ignored: the field keeps its value, the placement finds the field of view from the photos.
  const ignored = loaded.map((im) => exifIgnored(im.exif, im.width, im.height, im.name)).filter(Boolean);
  if (!app.hfovFromUser) {
    const found = loaded.find((im) => hfovFromExif(im.exif, im.width, im.height));
    if (found) {
      const g = hfovFromExif(found.exif, found.width, found.height);
      el.hfov.value = g.hfov;
      el.hfovSource.textContent = `from ${g.source} (${found.name})`;
    } else if (ignored.length) {
      el.hfovSource.textContent = ignored[0];
    }
  }
  autoPreset();
  if (initFile) {
    try {
      setInit(await initFile.text(), initFile.name);
    } catch (e) {
      bad.length = 0;
      showError(e.message);
      status(app.images.length ? `${photos(app.images.length)} loaded.` : 'Add photos to start.');
      return;
    }
  }
  if (bad.length || dupes.length) {
    const list = bad.map((n) => `“${n}”`).join(', ');
    const words = [];
    if (bad.length) words.push(`${bad.length === 1 ? `${list} is not an image` : `${list} are not images`} this browser can read (JPEG, PNG or WebP photos are needed); ${bad.length === 1 ? 'it was' : 'they were'} skipped.`);
    for (const d of dupes) words.push(`${d[0].toUpperCase()}${d.slice(1)}; it was skipped.`);
    showError(words.join('\n'));
    status(app.images.length ? `${photos(app.images.length)} loaded.` : 'Add photos to start.');
    return;
  }
  updateStartSummary();
  setState(app.images.length ? 'ready' : 'idle');
  const notes = ignored.length ? ` ${ignored.join('. ')}.` : '';
  status(`${photos(app.images.length)} loaded. ${app.start === 'grid' ? 'Check the grid, then Stitch.' : 'Press Stitch: they place themselves.'}${notes}`);
}

export async function loadSample() {
  clearError();
  setState('loading');
  status('synthesising the sample (a procedural 360° scene)…');
  try {
    await whenReady();
    const s = await requestSample({ grid: '0:8', hfov: 70, width: 320, height: 240, seed: 1 });
    newSet(); // the sample is a set of its own
    setState('loading');
    app.set = 'sample';
    for (const im of s.images) {
      const data = new ImageData(new Uint8ClampedArray(im.rgba).slice(), im.width, im.height);
      const bitmap = await createImageBitmap(data);
      // (the pixels too: the library aligns from them)
      app.images.push({ id: app.nextId++, name: im.name, width: im.width, height: im.height, bitmap, rgba: im.rgba, exif: {} });
    }
    app.truth = typeof s.truth === 'string' ? JSON.parse(s.truth) : s.truth;
    afterImagesChanged();
    setGrid(s.grid, s.hfov);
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

/** The photos' sizes in words: "2048×1536", "2048×1536 and 1536×2048", "5 sizes, up to 4000×3000". */
export function sizesText(images) {
  const sizes = [...new Set(images.map((im) => `${im.width}×${im.height}`))];
  if (sizes.length <= 3) return sizes.length === 3 ? `${sizes[0]}, ${sizes[1]} and ${sizes[2]}` : sizes.join(' and ');
  const big = images.reduce((a, b) => (b.width * b.height > a.width * a.height ? b : a));
  return `${sizes.length} sizes, up to ${big.width}×${big.height}`;
}

/** After photos were added, removed or moved: thumbnails, count, summary, preview, state. */
export function afterImagesChanged() {
  app.init = null;
  renderThumbs();
  const n = app.images.length;
  el.count.textContent = n ? `${photos(n)} · ${sizesText(app.images)}` : '';
  updateGridSummary();
  drawPreview();
  if (app.state !== 'loading' && app.state !== 'error') setState(n ? 'ready' : 'idle');
}

/**
 * Starts the next stitch from a cameras.json (text) instead of the grid: photos are put in its
 * order by name; its intrinsics are in the photos' own pixels. Editing the grid drops it.
 */
export function setInit(text, label = 'cameras.json') {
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
    throw new Error(`“${label}” lists ${photos(cams.images.length)} but ${photos(app.images.length)} ${app.images.length === 1 ? 'is' : 'are'} loaded.`);
  }
  app.images = cams.images.map((e) => byName.get(e.name));
  afterImagesChanged(); // clears app.init
  app.init = text;
  app.initLabel = label;
  showInitSummary(label);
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
  if (d === 0) {
    app.images.splice(i, 1);
    if (!app.images.length) return newSet(); // the last photo went: so do its set's hints and result
  } else {
    const j = i + d;
    if (j < 0 || j >= app.images.length) return;
    [app.images[i], app.images[j]] = [app.images[j], app.images[i]];
  }
  afterImagesChanged();
}

/** Listeners of the file input, the drop zone (a thumbnail being dragged is not a drop) and the sample button. */
export function setupPhotoInput() {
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
  el.newSet.addEventListener('click', newSet);
  el.setAdd.addEventListener('click', () => choice?.resolve('add'));
  el.setNew.addEventListener('click', () => choice?.resolve('new'));
}
