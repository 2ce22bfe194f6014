// Unit tests of the page's pure modules (no browser): the EXIF reader and the grid helpers.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseExif, hfovFromExif } from '../../www/exif.js';
import { jpegWithExif } from './lib.mjs';
import { parseGrid, formatGrid, gridCount, presetRows, gridPoses, rayToLonLat, mulVec, relativeRotationError } from '../../www/grid.js';

test('EXIF: 35 mm-equivalent focal length gives the field of view by the diagonal', () => {
  for (const le of [true, false]) {
    const exif = parseExif(jpegWithExif([[0xa405, 3, 24]], le));
    assert.equal(exif.FocalLengthIn35mmFilm, 24);
    const g = hfovFromExif(exif, 6000, 4000); // 3:2, like the 36×24 frame: hfov = 2 atan(18/24)
    assert.ok(Math.abs(g.hfov - 73.7) < 0.1, JSON.stringify(g));
    // portrait: the same lens sees less horizontally
    assert.ok(hfovFromExif(exif, 4000, 6000).hfov < 55);
  }
});

test('EXIF: focal length with the focal-plane resolution wins over the 35 mm figure', () => {
  // 4.0 mm lens, 1000 px per cm on the sensor (unit 3 = cm), 4000 px wide image → f = 400 px
  const exif = parseExif(jpegWithExif([
    [0x920a, 5, [40, 10]],
    [0xa20e, 5, [1000, 1]],
    [0xa210, 3, 3],
    [0xa002, 4, 4000],
    [0xa405, 3, 99],
  ]));
  const g = hfovFromExif(exif, 4000, 3000);
  const want = (2 * Math.atan(4000 / 2 / 400) * 180) / Math.PI;
  assert.ok(Math.abs(g.hfov - want) < 0.1, `${g.hfov} vs ${want}`);
  // downscaled decode: same field of view
  assert.ok(Math.abs(hfovFromExif(exif, 2000, 1500).hfov - want) < 0.1);
});

test('EXIF: none, not a JPEG, truncated', () => {
  assert.deepEqual(parseExif(new Uint8Array([0x89, 0x50, 0x4e, 0x47]).buffer), {});
  assert.equal(hfovFromExif({}, 100, 100), null);
  const buf = jpegWithExif([[0xa405, 3, 24]]);
  assert.doesNotThrow(() => parseExif(buf.slice(0, 20)));
});

test('grid: grammar, presets and poses follow the CLI conventions', () => {
  assert.deepEqual(parseGrid(' -30:8, 0:12:15 ,30:8'), [
    { pitch: -30, count: 8, yaw0: 0 }, { pitch: 0, count: 12, yaw0: 15 }, { pitch: 30, count: 8, yaw0: 0 },
  ]);
  assert.equal(formatGrid(parseGrid('0:12:15,30:8')), '0:12:15,30:8');
  // A partial pan: yaw step given; it survives formatting, and poses follow it.
  assert.deepEqual(parseGrid('0:6:-50:20'), [{ pitch: 0, count: 6, yaw0: -50, step: 20 }]);
  assert.equal(formatGrid(parseGrid('0:6:-50:20,30:8')), '0:6:-50:20,30:8');
  assert.deepEqual(gridPoses(parseGrid('0:6:-50:20')).map((p) => p.yaw), [-50, -30, -10, 10, 30, 50]);
  for (const bad of ['', 'zero:8', '0:', '0:1.5', '100:4', '0:4:x', '1:2:3:0', '1:2:3:4:5', '0:4:0:400']) {
    assert.throws(() => parseGrid(bad), /PITCH:COUNT|empty/, bad);
  }
  for (const n of [1, 7, 28, 29]) {
    for (const kind of ['row', '3rows', '3rows-zenith']) assert.equal(gridCount(presetRows(kind, n)), n, `${kind} ${n}`);
  }
  // pitch up looks up (−y), yaw to the right looks to +x
  const [a, b] = gridPoses(parseGrid('30:1,0:4')).slice(0, 3).map((p) => rayToLonLat(mulVec(p.C, [0, 0, 1])));
  assert.ok(Math.abs(a[1] - Math.PI / 6) < 1e-12 && Math.abs(a[0]) < 1e-12);
  assert.ok(Math.abs(b[1]) < 1e-12 && Math.abs(b[0]) < 1e-12);
  const c = rayToLonLat(mulVec(gridPoses(parseGrid('0:4'))[1].C, [0, 0, 1]));
  assert.ok(Math.abs(c[0] - Math.PI / 2) < 1e-12);
});

test('grid: relative rotation error is gauge invariant', () => {
  const truth = { images: [{ name: 'a', q: [1, 0, 0, 0] }, { name: 'b', q: [Math.cos(0.3), 0, Math.sin(0.3), 0] }] };
  // the same cameras after a global rotation: zero error
  const g = [Math.cos(0.2), Math.sin(0.2), 0, 0];
  const qmul = ([aw, ax, ay, az], [bw, bx, by, bz]) => [
    aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw,
  ];
  const est = { images: truth.images.map((im) => ({ name: im.name, q: qmul(im.q, g) })) };
  assert.ok(relativeRotationError(est, truth).rms < 1e-9);
  // 0.1° more on b
  const d = (0.1 * Math.PI) / 360;
  est.images[1].q = qmul([Math.cos(d), 0, 0, Math.sin(d)], est.images[1].q);
  assert.ok(Math.abs(relativeRotationError(est, truth).rms - 0.1) < 1e-6);
});

test('serve.mjs: 127.0.0.1 only, strict CSP, wasm MIME, no path traversal', async () => {
  const { startServer, CSP } = await import('../../scripts/serve.mjs');
  const server = await startServer(0);
  try {
    const { address, port } = server.address();
    assert.equal(address, '127.0.0.1');
    const base = `http://127.0.0.1:${port}`;
    const page = await fetch(`${base}/`);
    assert.equal(page.status, 200);
    assert.match(page.headers.get('content-type'), /text\/html/);
    assert.equal(page.headers.get('content-security-policy'), CSP);
    assert.match(CSP, /default-src 'none'/);
    assert.match(CSP, /connect-src 'self'/);
    assert.doesNotMatch(CSP, /'unsafe-inline'|'unsafe-eval'|\*/);
    const js = await fetch(`${base}/app.js`);
    assert.match(js.headers.get('content-type'), /text\/javascript/);
    const http = await import('node:http');
    const raw = (path) => new Promise((ok, fail) => {
      http.get({ host: '127.0.0.1', port, path }, (r) => { r.resume(); ok(r.statusCode); }).on('error', fail);
    });
    assert.equal(await raw('/../Cargo.toml'), 404);
    assert.equal(await raw('/pkg/..%2f..%2fCargo.toml'), 404);
    assert.equal(await raw('/%2e%2e/package.json'), 404);
    const wasm = await fetch(`${base}/pkg/spheremosaic_bg.wasm`);
    if (wasm.status === 200) assert.equal(wasm.headers.get('content-type'), 'application/wasm');
    assert.equal((await fetch(`${base}/`, { method: 'POST' })).status, 405);
  } finally {
    server.close();
  }
});
