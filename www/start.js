// Where a stitch starts: Automatic (the default: the photos place themselves, in any order, no
// grid needed; issue #16) or the capture grid (section 2's rows, as before: a hint that narrows the
// search). A cameras.json dropped with the photos (app.init) overrides both. Owns the radio
// buttons, the line under them, and the hints automatic placement gets (the field of view from
// EXIF or typed by the user).

import { app, el, $ } from './state.js';
import { hfovFromExif } from './exif.js';

const radios = () => [...document.querySelectorAll('input[name="start"]')];

/** 'automatic' | 'grid': shows the grid editor only for the grid. */
export function setStart(mode) {
  if (mode !== 'automatic' && mode !== 'grid') throw new Error(`The start is 'automatic' or 'grid', not ${JSON.stringify(mode)}.`);
  app.start = mode;
  for (const r of radios()) r.checked = r.value === mode;
  $('grid-details').hidden = mode !== 'grid';
  updateStartSummary();
}

/** The line under the choice: what automatic placement will use as the field of view. */
export function updateStartSummary() {
  const line = $('auto-summary');
  if (!line) return;
  if (app.start !== 'automatic') {
    line.textContent = '';
    return;
  }
  const h = automaticHints();
  const fov = h.hfov != null ? `the field of view you gave (${h.hfov}°) as a hint`
    : h.focalPx != null ? `the field of view ${el.hfovSource.textContent || 'from EXIF'} as a hint`
    : 'the field of view found from the photos (no EXIF)';
  line.textContent = `The photos place themselves: any order, one or several rows, portrait and landscape mixed; ${fov}. Photos that overlap none of the others are left out and named.`;
}

/**
 * The hints of an automatic start: {hfov} when the user typed the field of view, else {focalPx}
 * (photo 0's focal length in its own pixels) from the first photo whose EXIF tells, else {}.
 */
export function automaticHints() {
  if (app.hfovFromUser) {
    const h = Number(el.hfov.value);
    return h > 1 && h < 170 ? { hfov: h } : {};
  }
  const first = app.images[0];
  for (const im of app.images) {
    const g = hfovFromExif(im.exif, im.width, im.height);
    if (g?.focalPx > 0 && first) {
      // as the CLI: scaled to photo 0's longer side
      return { focalPx: (g.focalPx * Math.max(first.width, first.height)) / Math.max(im.width, im.height) };
    }
  }
  return {};
}

export function setupStart() {
  for (const r of radios()) r.addEventListener('change', () => { if (r.checked) setStart(r.value); });
  setStart(app.start);
}
