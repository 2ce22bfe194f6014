#!/usr/bin/env node
// Tiny static server for the spheremosaic page: serves www/ at /, the JS library js/ at /js/ and
// the wasm build pkg/ at /pkg/, on 127.0.0.1 only, with a strict Content-Security-Policy (no
// request may leave the page's origin), COOP/COEP (so the page is cross-origin isolated and may
// split the alignment over workers sharing memory) and the right MIME type for .wasm (needed by
// WebAssembly.instantiateStreaming). The service worker (www/sw.js) caches these responses with
// their headers, so the page is just as isolated offline. /pkg/precache.js (the service worker's
// file list and version) is computed on each request from the files as they are now (and
// `server.precacheSalt`, which the e2e test sets to stand for a new build).
//
//   PORT=8080 node scripts/serve.mjs        (PORT=0 picks a free port; the URL is printed)
import { createServer } from 'node:http';
import { readFile, stat } from 'node:fs/promises';
import { extname, join, normalize, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';
import { precacheScript } from './precache.mjs';

const root = resolve(fileURLToPath(new URL('..', import.meta.url)));
const mounts = [
  ['/pkg/', join(root, 'pkg')],
  ['/js/', join(root, 'js')],
  ['/', join(root, 'www')],
];

const MIME = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.json': 'application/json; charset=utf-8',
  '.webmanifest': 'application/manifest+json; charset=utf-8',
  '.wasm': 'application/wasm',
  '.png': 'image/png',
  '.jpg': 'image/jpeg',
  '.jpeg': 'image/jpeg',
  '.svg': 'image/svg+xml',
  '.ico': 'image/x-icon',
  '.txt': 'text/plain; charset=utf-8',
  '.md': 'text/plain; charset=utf-8',
};

// 'self' only. blob:/data: are needed for images decoded/encoded in the page itself
// (thumbnails, the flat preview, downloads) and for the worker if ever built from a blob.
// 'wasm-unsafe-eval' allows WebAssembly compilation without allowing JS eval.
export const CSP = [
  "default-src 'none'",
  "script-src 'self' 'wasm-unsafe-eval'",
  "worker-src 'self'",
  "connect-src 'self'",
  "img-src 'self' blob: data:",
  "style-src 'self'",
  "font-src 'self'",
  "manifest-src 'self'",
  "media-src 'self' blob:",
  "object-src 'none'",
  "base-uri 'none'",
  "form-action 'none'",
  "frame-ancestors 'none'",
].join('; ');

function headers(type, length) {
  return {
    'Content-Type': type,
    'Content-Length': length,
    'Content-Security-Policy': CSP,
    'X-Content-Type-Options': 'nosniff',
    'Referrer-Policy': 'no-referrer',
    'Cross-Origin-Opener-Policy': 'same-origin',
    'Cross-Origin-Embedder-Policy': 'require-corp',
    'Cross-Origin-Resource-Policy': 'same-origin',
    'Cache-Control': 'no-cache',
  };
}

async function resolveFile(urlPath) {
  for (const [prefix, dir] of mounts) {
    if (!urlPath.startsWith(prefix)) continue;
    let rel = urlPath.slice(prefix.length);
    if (rel === '' || rel.endsWith('/')) rel += 'index.html';
    const file = normalize(join(dir, rel));
    if (file !== dir && !file.startsWith(dir + sep)) return null; // path traversal
    try {
      const st = await stat(file);
      if (st.isFile()) return file;
    } catch {
      /* fall through */
    }
    return null;
  }
  return null;
}

export function startServer(port = 8080, host = '127.0.0.1') {
  const server = createServer(async (req, res) => {
    try {
      if (req.method !== 'GET' && req.method !== 'HEAD') {
        res.writeHead(405, { Allow: 'GET, HEAD', 'Content-Security-Policy': CSP });
        res.end();
        return;
      }
      let path;
      try {
        path = decodeURIComponent(new URL(req.url, 'http://127.0.0.1').pathname);
      } catch {
        res.writeHead(400, { 'Content-Security-Policy': CSP });
        res.end('bad request');
        return;
      }
      if (path === '/pkg/precache.js') {
        const body = Buffer.from(precacheScript(root, server.precacheSalt ?? ''));
        res.writeHead(200, headers(MIME['.js'], body.length));
        res.end(req.method === 'HEAD' ? undefined : body);
        return;
      }
      const file = await resolveFile(path);
      if (!file) {
        const body = Buffer.from(`not found: ${path}\n`);
        res.writeHead(404, headers('text/plain; charset=utf-8', body.length));
        res.end(body);
        return;
      }
      const body = await readFile(file);
      const type = MIME[extname(file).toLowerCase()] || 'application/octet-stream';
      res.writeHead(200, headers(type, body.length));
      res.end(req.method === 'HEAD' ? undefined : body);
    } catch (e) {
      res.writeHead(500, { 'Content-Security-Policy': CSP });
      res.end(String(e));
    }
  });
  return new Promise((ok, fail) => {
    server.once('error', fail);
    server.listen(port, host, () => ok(server));
  });
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const port = Number(process.env.PORT ?? 8080);
  const server = await startServer(Number.isFinite(port) ? port : 8080);
  const { port: actual } = server.address();
  console.log(`spheremosaic: serving the page at http://127.0.0.1:${actual}/  (Ctrl-C to stop)`);
  for (const sig of ['SIGINT', 'SIGTERM']) process.on(sig, () => server.close(() => process.exit(0)));
}
