#!/usr/bin/env node
// What the page's service worker (www/sw.js) caches for offline use, and its version: a hash of
// every one of those files, so any change to the page, the library or the wasm is a new version
// (the browser sees pkg/precache.js change, installs the new worker and its cache, and the page
// offers to reload; an unchanged build keeps the cache).
//
//   node scripts/precache.mjs --write pkg/precache.js   (scripts/build-wasm.sh does this)
// scripts/serve.mjs computes the same file on each request, so a page edited without a rebuild is
// still a new version.
import { createHash } from 'node:crypto';
import { readdirSync, readFileSync, writeFileSync, existsSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = resolve(fileURLToPath(new URL('..', import.meta.url)));

/** The URL path (relative to the page's root) of every file the page needs, per served folder. */
function files(root) {
  const list = (dir, keep) => (existsSync(join(root, dir)) ? readdirSync(join(root, dir)).filter(keep).sort() : []);
  return [
    // the page (the service worker itself is not cached: the browser fetches it to look for updates)
    ...list('www', (f) => f !== 'sw.js').map((f) => ({ url: f, file: join('www', f) })),
    // the library's browser side (js/node.mjs and js/cli.mjs are Node's)
    ...list('js', (f) => /\.mjs$/.test(f) && !/^(node|cli)\.mjs$/.test(f)).map((f) => ({ url: `js/${f}`, file: join('js', f) })),
    ...['spheremosaic.js', 'spheremosaic_bg.wasm'].map((f) => ({ url: `pkg/${f}`, file: join('pkg', f) })),
  ];
}

/**
 * {version, files} for the service worker; `files` are URLs relative to its scope ('./' is the
 * page). `salt` goes into the version too (the e2e test makes a new version with it).
 */
export function precacheManifest(root = ROOT, salt = '') {
  const h = createHash('sha256');
  h.update(salt);
  const urls = ['./'];
  for (const { url, file } of files(root)) {
    h.update(`${url}\0`);
    h.update(existsSync(join(root, file)) ? readFileSync(join(root, file)) : '(missing)');
    h.update('\0');
    urls.push(url);
  }
  return { version: h.digest('hex').slice(0, 16), files: urls };
}

/** The text of pkg/precache.js (a classic script: the service worker importScripts() it). */
export function precacheScript(root = ROOT, salt = '') {
  return `// Written by scripts/precache.mjs: what the service worker (www/sw.js) caches, and its version.\nself.SPHEREMOSAIC_PRECACHE = ${JSON.stringify(precacheManifest(root, salt))};\n`;
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const i = process.argv.indexOf('--write');
  const text = precacheScript();
  if (i > 0) {
    writeFileSync(process.argv[i + 1], text);
    console.error(`precache: ${process.argv[i + 1]} (${JSON.stringify(precacheManifest().version)})`);
  } else process.stdout.write(text);
}
