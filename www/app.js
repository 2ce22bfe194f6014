// spheremosaic page: photos in, capture grid, stitch in a Web Worker, spherical viewer out.
// This file wires the modules together and defines the automation hooks; each module says at its
// top what it owns:
//   state.js          the app state, the page's elements, body[data-state], error and status lines
//   worker-client.js  the page's stitcher: the library's browser backend (js/browser.mjs, its worker js/worker.mjs)
//   photos.js         adding files / the sample, thumbnails and order, EXIF field of view, cameras.json start
//   start.js          Automatic (default: the photos place themselves) or the capture grid; the hints
//   grid-editor.js    the rows text and table, presets, the summary line
//   preview.js        the grid preview, the flat preview and the spherical viewer's image
//   options.js        Stitch → Options and grid accuracy, the mosaic-size warning
//   stitch.js         a stitch through the library: progress, the result, cancel
//   compare.js        the live preview, before/after, the disagreement overlay, the verdict shown
//   verdict.js        the verdict and the photos' confidence in words (pure model + drawing)
//   downloads.js      JPEG (with GPano XMP), PNG and cameras.json links
//   capture.js        capture on the phone: camera, orientation sensor, target dots, the shots
//                     handed to the stitch with their sensor rotations (capture-orientation.js: the maths)
//   offline.js        the service worker (sw.js: offline after one visit, installable), updates
//   words.js          errors in a photographer's words
//   boot.js           (a classic script) the message when the page is opened as a file
//   grid.js, exif.js, viewer.js  the grid grammar and maths, the EXIF reader, the viewer
//
// Automation hooks (for tests and scripts):
//   document.body.dataset.state ∈ idle | loading | ready | aligning | rendering | done | error
//   window.spheremosaic.setGrid(rowsText, hfovDeg)  same grammar as the CLI's --grid; throws on bad text
//                                                    (and chooses the grid start)
//   window.spheremosaic.setStart('automatic'|'grid') how the next stitch starts (default automatic:
//                                                    the photos place themselves, no grid needed)
//   window.spheremosaic.stitch()                     Promise → cameras object (rejects with an Error)
//   window.spheremosaic.result                       cameras object (cameras.json) after 'done', else null
//   window.spheremosaic.error                        message after 'error', else null
//   window.spheremosaic.setInit(cameras)             start from a cameras.json (text/object) instead
//   extras: loadSample(), newSet() (the photos, their hints and the result put away), cancel(), timings, images (names in order), truth (for the sample), version,
//           start ('automatic' | 'grid'), placement (the last automatic placement's report, else null),
//           offlineReady (Promise → true once the service worker keeps the page for offline use),
//           verdict, previews (live-preview frames of the last stitch), mosaic (the download's
//           place on its sphere: {fullWidth, fullHeight, left, top, width, height, nativeWidth}), showBefore(on),
//           showDisagreement(on), explain(cameras)
//   window.spheremosaic.capture                      capture on the phone (capture.js): start(opts),
//                                                    targets() → [{yaw_deg, pitch_deg, done}], shoot(),
//                                                    finish() → as stitch(), start({resume: true}),
//                                                    saved(), live(), fov(), zip(); body[data-capture-state] ∈
//                                                    idle | asking | aiming | shooting | done | error

import { parseGrid } from './grid.js';
import { app, el, setState, showError, workAtRisk } from './state.js';
import { setupOffline, offlineReady } from './offline.js';
import { startWorker } from './worker-client.js';
import { loadSample, newSet, setInit, setupPhotoInput } from './photos.js';
import { renderRowsTable, setGrid, setupGridEditor, updateGridSummary } from './grid-editor.js';
import { drawPreview, setupViewer } from './preview.js';
import { setupOptions } from './options.js';
import { cancel, stitch } from './stitch.js';
import { explain, previewCount, setupCompare, showBefore, showDisagreement } from './compare.js';
import { setStart, setupStart } from './start.js';
import { setupCapture } from './capture.js';

setupOffline();
setupViewer();
setupOptions();
setupPhotoInput();
setupGridEditor();
setupCompare();
setupStart();
const capture = setupCapture();
el.stitch.addEventListener('click', () => stitch().catch(() => {}));
el.cancel.addEventListener('click', cancel);
// Leaving (or reloading) while a stitch runs or the chosen photos are loaded asks first.
window.addEventListener('beforeunload', (e) => {
  if (!workAtRisk()) return;
  e.preventDefault();
  e.returnValue = '';
});

window.spheremosaic = {
  setGrid(rowsText, hfovDeg) {
    setGrid(rowsText, hfovDeg);
    setStart('grid');
  },
  /** 'automatic' (the photos place themselves) or 'grid' (the rows of section 2). */
  setStart(mode) {
    setStart(mode);
  },
  /** Start from a cameras.json (text or object) instead of the grid; photos must be loaded. */
  setInit(cameras) {
    setInit(typeof cameras === 'string' ? cameras : JSON.stringify(cameras), 'the given cameras');
  },
  stitch,
  cancel,
  loadSample,
  /** Puts the photos, the hints given for them (field of view, grid, cameras.json) and the result away. */
  newSet,
  get result() { return app.result; },
  get error() { return app.error; },
  get state() { return app.state; },
  get start() { return app.start; },
  get placement() { return app.placement ?? null; },
  get timings() { return app.timings; },
  /** After a stitch: where the downloaded part sits on its sphere ({fullWidth, fullHeight, left, top, width, height, nativeWidth: the photos' own width when narrowed to fit, else null}). */
  get mosaic() { return app.mosaic; },
  get truth() { return app.truth; },
  get version() { return app.version; },
  get images() { return app.images.map((i) => i.name); },
  get offlineReady() { return offlineReady; },
  /** cameras.json's "verdict" of the result ({status, reasons}), or null (none written, or no result). */
  get verdict() { return app.result?.verdict ?? null; },
  /** Live-preview frames seen during the last stitch. */
  get previews() { return previewCount(); },
  /** After a stitch: true shows the mosaic from the starting cameras, false the result; → what is shown. */
  showBefore,
  /** After a stitch: draws (true) or removes the "where the photos disagree" overlay; → Promise. */
  showDisagreement,
  /** Shows the verdict and weakly held photos of a cameras object (text or object), as after a stitch. */
  explain(cameras) {
    explain(typeof cameras === 'string' ? JSON.parse(cameras) : cameras);
  },
  /** Capture on the phone (capture.js): start(opts), targets(), shoot(), finish(), shots(), init(), state. */
  capture,
};

const ready = startWorker((version) => { app.version = version; });
renderRowsTable(parseGrid(el.grid.value));
updateGridSummary();
drawPreview();
setState('idle');
ready.catch((e) => showError(e.message));
