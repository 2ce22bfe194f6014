// The page's state: the `app` object (the photos, what the next stitch starts from, the result,
// the running stitch), the page's elements (`el`), and the `body[data-state]` state machine with
// its error and status lines. The other modules read and change the state through here.
//
// body[data-state] (an automation hook, see app.js; extend, don't rename):
//   idle       no photos          loading    reading files / making the sample
//   ready      photos loaded      aligning   the optimiser runs     rendering   the mosaic is drawn
//   done       a result is shown  error      a message is shown (the page stays usable)

import { parseGrid } from './grid.js';
import { plainWords } from './words.js';

export const $ = (id) => document.getElementById(id);

export const el = {
  drop: $('drop'), files: $('files'), sample: $('sample'), thumbs: $('thumbs'), count: $('photo-count'),
  newSet: $('new-set'), setChoice: $('set-choice'), setChoiceText: $('set-choice-text'), setAdd: $('set-add'), setNew: $('set-new'),
  preset: $('preset'), grid: $('grid'), hfov: $('hfov'), hfovSource: $('hfov-source'),
  rows: $('grid-rows').querySelector('tbody'), addRow: $('add-row'), gridSummary: $('grid-summary'),
  preview: $('grid-preview'), alignMax: $('align-max'), gridAccuracy: $('grid-accuracy'), focalMode: $('focal-mode'), panoWidth: $('pano-width'), workers: $('workers'),
  stitch: $('stitch'), cancel: $('cancel'), progress: $('progress'), status: $('status'), error: $('error'),
  viewer: $('viewer'), fullscreen: $('fullscreen'), flat: $('flat'),
  dlJpeg: $('dl-jpeg'), dlPng: $('dl-png'), dlJson: $('dl-json'), info: $('result-info'),
  resultSection: $('result-section'), resultView: $('result-view'), resultEmpty: $('result-empty'),
};

export const app = {
  state: 'idle',
  // {id, name, width, height, bitmap (≤ 320 px, for thumbnails/preview), file (decoded again at
  // stitch time, so full-size pixels are never all held at once), exif}
  images: [],
  // What the photos are: null (none yet), 'sample' (the built-in sample: its own set, put away when
  // photos are added) or 'photos' (the user's). The hints (field of view, grid) and the result
  // belong to the set: newSet() forgets them all.
  set: null,
  nextId: 1,
  hfovFromUser: false,
  start: 'automatic', // 'automatic' (the photos place themselves) | 'grid' (section 2's rows); see start.js
  truth: null, // cameras object of the sample's truth
  init: null, // cameras.json text to start from instead of the grid (the sample's perturbed init)
  initLabel: null, // where `init` came from, in words
  orientLike: null, // cameras.json text whose rotations the result is turned to agree with (a capture's sensor)
  result: null,
  error: null,
  timings: null,
  renderPhase: null, // the running render's 'rendering' progress (its size and memory estimate)
  mosaic: null, // after 'done': where the downloaded part sits on its sphere ({fullWidth, fullHeight, left, top, width, height, nativeWidth})
  version: null,
  pending: null, // {resolve, reject} of the running stitch()
  searchOn: false, // the running stitch searches every overlap first (grid accuracy "rough")
  t0: 0, // performance.now() when the running stitch started
};

export function setState(s) {
  app.state = s;
  document.body.dataset.state = s;
  const busy = s === 'loading' || s === 'aligning' || s === 'rendering';
  el.stitch.disabled = busy || app.images.length === 0;
  el.cancel.disabled = !(s === 'aligning' || s === 'rendering');
  el.sample.disabled = busy;
  el.files.disabled = busy;
  el.newSet.disabled = busy;
  el.newSet.hidden = app.images.length === 0 && !app.result;
}

export function showError(msg) {
  msg = plainWords(msg);
  app.error = msg;
  el.error.textContent = msg;
  el.error.hidden = false;
  setState('error');
}

export function clearError() {
  app.error = null;
  el.error.hidden = true;
  el.error.textContent = '';
}

export function status(text, details = '') {
  el.status.textContent = text;
  // The figures behind the words (the optimiser's own), for whoever hovers or inspects.
  if (details) el.status.title = details;
  else el.status.removeAttribute('title');
}

/** Stops the running stitch (if any) with an error shown on the page; stitch() rejects with it. */
export function fail(msg) {
  msg = plainWords(msg);
  showError(msg);
  status('Stopped.');
  el.progress.value = 0;
  app.pending?.reject(new Error(msg));
  app.pending = null;
}

/** Whether leaving the page now would lose work: a stitch running, or photos the user chose. */
export function workAtRisk() {
  return ['loading', 'aligning', 'rendering'].includes(app.state) || app.images.some((im) => im.file);
}

/** The rows of the grid text box, or null while it does not parse. */
export function currentRows() {
  try {
    return parseGrid(el.grid.value);
  } catch {
    return null;
  }
}
