// The stitcher seen from the page: one js/browser.mjs Stitcher (the library's browser backend,
// whose Web Worker owns the wasm module), started once and kept, so a stitch starts at once.
// The page aligns and renders through it exactly as any user of the library would.

import { Stitcher } from '../js/browser.mjs';

/** The page's stitcher (set by startWorker). */
export let stitcher = null;

/** Starts the stitcher; `onReady(version)` once its module has loaded. Returns that promise. */
export function startWorker(onReady) {
  stitcher = new Stitcher();
  stitcher.ready.then(onReady, () => {});
  return stitcher.ready;
}

/** Resolves once the worker has loaded its wasm module. */
export function whenReady() {
  return stitcher.ready;
}

/** {grid, hfov, width, height, seed} → the worker's 'sample' reply (images, truth, init, grid, hfov). */
export function requestSample(params) {
  return stitcher.sample(params);
}

/** JPEG bytes + crop → JPEG bytes with the GPano XMP (done by the core, in the worker). */
export function withGpano(jpeg, crop) {
  return stitcher.gpano(jpeg, crop);
}
