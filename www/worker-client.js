// The optimiser's Web Worker seen from the page: starts (and restarts) www/worker.js, speaks its
// message protocol (documented at the top of worker.js), turns the replies to one request into
// promises (the sample, the GPano XMP of a JPEG) and passes a stitch's messages to the handlers
// the page gave startWorker() (progress, phase, done, cancelled, error).

let worker = null;
let ready = null;
let handlers = {};
let sampleWaiter = null;
const gpanoWaiters = new Map();
let gpanoId = 0;

/**
 * Starts the worker. `h`: {ready(version), progress(m), phase(m), done(m), cancelled(), error(message)}.
 * Returns the promise of its loading (rejects when the wasm module does not load).
 */
export function startWorker(h) {
  handlers = h;
  spawn();
  return ready;
}

/** Resolves once the current worker has loaded its wasm module. */
export function whenReady() {
  return ready;
}

/** Replaces the worker by a fresh one (after a trap, or a render that does not answer a cancel). */
export function restartWorker() {
  worker.terminate();
  spawn();
}

function spawn() {
  worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
  ready = new Promise((resolve, reject) => {
    worker.addEventListener('message', function first(ev) {
      if (ev.data.type === 'ready') {
        handlers.ready?.(ev.data.version);
        resolve();
      } else if (ev.data.type === 'error' && ev.data.fatal) {
        reject(new Error(ev.data.message));
      }
    });
    worker.addEventListener('error', (e) => reject(new Error(`The stitcher could not start: ${e.message || 'its WebAssembly module did not load (has \`npm run build\` been run?)'}`)));
  });
  ready.catch(() => {});
  worker.addEventListener('message', onMessage);
}

function onMessage(ev) {
  const m = ev.data;
  switch (m.type) {
    case 'progress':
      handlers.progress?.(m);
      break;
    case 'phase':
      handlers.phase?.(m);
      break;
    case 'done':
      handlers.done?.(m);
      break;
    case 'cancelled':
      handlers.cancelled?.();
      break;
    case 'gpano': {
      const w = gpanoWaiters.get(m.id);
      gpanoWaiters.delete(m.id);
      if (w) (m.error ? w.reject(new Error(m.error)) : w.resolve(m.jpeg));
      break;
    }
    case 'sample':
      sampleWaiter?.resolve(m);
      sampleWaiter = null;
      break;
    case 'error':
      if (m.restart) restartWorker();
      if (sampleWaiter) {
        sampleWaiter.reject(new Error(m.message));
        sampleWaiter = null;
      } else handlers.error?.(m.message);
      break;
  }
}

/** {grid, hfov, width, height, seed} → the worker's 'sample' reply (images, truth, init, grid, hfov). */
export function requestSample(params) {
  return new Promise((resolve, reject) => {
    sampleWaiter = { resolve, reject };
    worker.postMessage({ type: 'sample', ...params });
  });
}

/** JPEG bytes + crop → JPEG bytes with the GPano XMP (done by the core, in the worker). */
export function withGpano(jpeg, crop) {
  return new Promise((resolve, reject) => {
    const id = ++gpanoId;
    gpanoWaiters.set(id, { resolve, reject });
    worker.postMessage({ type: 'gpano', id, jpeg, crop }, [jpeg]);
  });
}

/** Sends a 'stitch' job (its pixel buffers in `transfer` are moved, not copied). */
export function postStitch(job, transfer) {
  worker.postMessage(job, transfer);
}

/** Asks the running stitch to stop before its next step. */
export function postCancel() {
  worker.postMessage({ type: 'cancel' });
}
