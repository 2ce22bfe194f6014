// Offline and installable: registers the service worker (www/sw.js, which caches the page, its
// workers and the wasm module after the first visit), tells in the footer whether the page is
// ready to work offline, and when a new version has been installed in the background offers to
// reload into it (otherwise the next visit gets it).

import { $ } from './state.js';

/** Resolves once a service worker controls the page's caching (false where there is none). */
export let offlineReady = Promise.resolve(false);

export function setupOffline() {
  const line = $('offline-status');
  if (!('serviceWorker' in navigator) || location.protocol === 'file:') {
    if (line) line.textContent = 'This browser cannot keep the page for offline use.';
    return;
  }
  offlineReady = navigator.serviceWorker
    .register('./sw.js')
    .then((reg) => {
      watchForUpdate(reg);
      return navigator.serviceWorker.ready;
    })
    .then(() => {
      if (line) line.textContent = 'Ready to work offline: nothing is uploaded, and after this visit the page needs no network.';
      return true;
    })
    .catch((e) => {
      if (line) line.textContent = `Offline use is not available here (${e.message}).`;
      return false;
    });
}

function watchForUpdate(reg) {
  const offer = (sw) => {
    const box = $('update');
    if (!box || !navigator.serviceWorker.controller) return; // the first install: nothing to update
    box.hidden = false;
    $('update-reload').onclick = () => {
      navigator.serviceWorker.addEventListener('controllerchange', () => location.reload(), { once: true });
      sw.postMessage({ type: 'skip-waiting' });
    };
  };
  if (reg.waiting) offer(reg.waiting);
  reg.addEventListener('updatefound', () => {
    const sw = reg.installing;
    sw?.addEventListener('statechange', () => {
      if (sw.state === 'installed') offer(sw);
    });
  });
}
