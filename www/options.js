// The stitch's options: Stitch → Options (align at most N px, focal length one / per photo,
// the lens, mosaic width, blending, workers) and the grid section's Grid accuracy; stitchOptions() reads them for a
// job. Picking a mosaic width beyond the device's memory or the GPU's texture size shows a
// warning with the largest width that fits.

import { $, el } from './state.js';
import { viewerMaxTexture } from './preview.js';

const MAX_PANO_WIDTH = 16384;

/**
 * The options of the next stitch: {alignMax (px, longest side), panoWidth ('auto' | N),
 * workers ('auto' | N), options (the core's alignment options, or undefined), searchOn,
 * render (the render settings {blend, seams}), lens (the lens's projection, as the CLI's --lens)}.
 */
export function stitchOptions() {
  const range = Number(el.gridAccuracy.value) || 0;
  const options = {};
  if (range > 0) options.search_range_deg = range;
  if (el.focalMode.value === 'per-photo') options.per_photo_focal = true;
  return {
    alignMax: Math.max(64, Number(el.alignMax.value) || 1024),
    panoWidth: el.panoWidth.value === 'auto' ? 'auto' : Math.min(MAX_PANO_WIDTH, Number(el.panoWidth.value)),
    workers: el.workers.value === 'auto' ? 'auto' : Number(el.workers.value),
    options: Object.keys(options).length ? options : undefined,
    searchOn: range > 0,
    render: renderChoice(),
    lens: $('lens')?.value || 'rectilinear',
  };
}

/** The Blending select as render settings: multi-band with optimal or nearest seams, or feather. */
export function renderChoice() {
  const v = $('blend-mode')?.value || 'optimal';
  return v === 'feather' ? { blend: 'feather' } : { blend: 'multiband', seams: v };
}

// ---------------------------------------------------------------- mosaic size limits
// Stitching a W × W/2 mosaic holds about 30 bytes per mosaic pixel in the worker up to 2²⁵
// pixels (multi-band pyramids, the output); beyond, the core blends band by band and keeps only
// the covered rows: about 30 bytes per pixel of one 16-Mpixel band plus 4 per pixel of the rows
// (here, not knowing the photos yet, all of them). wasm32 can address 4 GiB, and
// navigator.deviceMemory (GiB, rounded, capped at 8) hints at the device. The viewer's texture
// is at most the GPU's MAX_TEXTURE_SIZE wide (a wider mosaic is shown downscaled; the download
// keeps its full size). 'auto' (the photos' own detail) is checked against the photos' coverage
// when the render starts (the worker's estimate, in the status line).
const WHOLE_PIXELS = 2 ** 25;
const stitchBytes = (w) => (w * (w / 2) <= WHOLE_PIXELS ? 30 * w * (w / 2) : 30 * 2 ** 24 + 4 * w * (w / 2));
function panoLimits() {
  const deviceBytes = (navigator.deviceMemory || 4) * 2 ** 30;
  const budget = Math.min(2 ** 32, deviceBytes / 2);
  // The widths the page offers; the smallest is the fallback when nothing fits.
  const widths = [...el.panoWidth.options].map((o) => Number(o.value)).filter((w) => w > 0).sort((a, b) => a - b);
  let fit = widths[0];
  for (const w of widths) if (stitchBytes(w) <= budget) fit = w;
  return { fit, texture: viewerMaxTexture() || 2048, budget };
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
  const need = stitchBytes(w);
  const gb = (b) => (b / 2 ** 30).toFixed(1);
  const msgs = [];
  if (w > fit) msgs.push(`A ${w}×${w / 2} mosaic needs about ${gb(need)} GB while stitching; this device can spare about ${gb(budget)} GB, so it may run out of memory.`);
  if (w > texture) msgs.push(`This GPU shows at most ${texture} pixels across, so the viewer will show it downscaled (the download keeps ${w}).`);
  box.hidden = msgs.length === 0;
  box.querySelector('span').textContent = msgs.join(' ');
  $('pano-fit').hidden = w <= fit;
  $('pano-fit').textContent = `Use ${fit} (the largest that fits)`;
}

/** Listeners of the mosaic width and its "Use N" button. */
export function setupOptions() {
  el.panoWidth.addEventListener('change', checkPanoWidth);
  $('pano-fit').addEventListener('click', () => {
    el.panoWidth.value = String(panoLimits().fit);
    checkPanoWidth();
  });
}
