// The page's service worker: after one visit the page works with no network at all — the page,
// the library's browser side (js/), its Web Workers (the helpers of a split alignment too) and
// the wasm module are served from a cache.
//
// Versions: pkg/precache.js (written by the build, scripts/precache.mjs) lists the files and a
// hash of them all. A new build changes that file, so the browser installs a new worker, which
// fills a new cache; it waits while an old page is open (the page offers to reload into it, or
// the next visit gets it), then deletes the old cache. The first install takes over at once.
//
// Responses are cached as the server sent them, headers included: the Content-Security-Policy
// and COOP/COEP stay with them, so offline the page is as locked down and as cross-origin
// isolated (SharedArrayBuffer for the split alignment's workers) as online. Only same-origin GETs
// are answered; anything not cached goes to the network as usual.
/* global importScripts */
importScripts('./pkg/precache.js');

const { version, files } = self.SPHEREMOSAIC_PRECACHE;
const CACHE = `spheremosaic-${version}`;

self.addEventListener('install', (event) => {
  event.waitUntil((async () => {
    const cache = await caches.open(CACHE);
    // 'reload': from the server, not the HTTP cache, so the files are the ones this version hashed.
    await cache.addAll(files.map((f) => new Request(f, { cache: 'reload' })));
    if (!self.registration.active) await self.skipWaiting(); // nothing older to stay consistent with
  })());
});

self.addEventListener('activate', (event) => {
  event.waitUntil((async () => {
    for (const name of await caches.keys()) {
      if (name.startsWith('spheremosaic-') && name !== CACHE) await caches.delete(name);
    }
    await self.clients.claim(); // a page opened before the first install is served from now on
  })());
});

self.addEventListener('message', (event) => {
  if (event.data?.type === 'skip-waiting') self.skipWaiting();
  if (event.data?.type === 'version') event.source?.postMessage({ type: 'version', version });
});

self.addEventListener('fetch', (event) => {
  const req = event.request;
  if (req.method !== 'GET' || new URL(req.url).origin !== self.location.origin) return;
  event.respondWith(respond(req));
});

async function respond(req) {
  const cache = await caches.open(CACHE);
  const page = req.mode === 'navigate' && new URL(req.url).pathname === new URL('./', self.location).pathname;
  const hit = await cache.match(page ? './' : req, { ignoreSearch: page });
  return hit || fetch(req);
}
