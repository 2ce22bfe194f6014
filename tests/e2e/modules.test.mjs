// Unit tests of the page's pure modules (no browser): the EXIF reader, the grid helpers, the
// verdict in words, and the library's live-preview schedule.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseExif, hfovFromExif } from '../../www/exif.js';
import { jpegWithExif } from './lib.mjs';
import { parseGrid, formatGrid, gridCount, presetRows, gridPoses, gridOverlaps, rayToLonLat, mulVec, relativeRotationError } from '../../www/grid.js';
import { leftOutWords, plainWords } from '../../www/words.js';
import { verdictModel, weakPhotos, photosText } from '../../www/verdict.js';
import { previewer, runAlignment } from '../../js/job.mjs';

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

test('grid overlaps: neighbours in a row, the closing pair, rows apart', () => {
  // 8 × 70° in a full turn: steps of 45°, about 1 − 45/70 ≈ 36 % in common
  const ring = gridOverlaps(parseGrid('0:8'), 70, 0.75);
  assert.equal(ring.rows.length, 1);
  assert.ok(ring.rows[0].least > 0.3 && ring.rows[0].least < 0.42, JSON.stringify(ring));
  // 6 × 50°: 60° steps leave gaps, the closing pair (5, 0) included
  assert.equal(gridOverlaps(parseGrid('0:6'), 50, 0.75).rows[0].least, 0);
  // a partial pan does not close: only its inner neighbours count
  const pan = gridOverlaps(parseGrid('0:3:0:40'), 60, 0.75);
  assert.ok(pan.rows[0].least > 0.2 && pan.rows[0].pair[1] !== 0, JSON.stringify(pan));
  // two rows 80° apart at 64° vertical field of view do not meet; 60° apart they do
  assert.equal(gridOverlaps(parseGrid('-40:3,40:3'), 80, 0.75).between[0].most, 0);
  assert.ok(gridOverlaps(parseGrid('-30:8,30:8'), 80, 0.75).between[0].most > 0);
});

test('plainWords: the stitcher\'s jargon becomes the page\'s words', () => {
  assert.equal(plainWords('the larger copy of \'a.jpg\' is 10×10, not the shape of the 8×6 photo'), 'The full-size version of “a.jpg” is 10×10, not the shape of the 8×6 photo');
  assert.equal(plainWords('no initial cameras: describe the capture grid (setGrid) or give a cameras.json (setInit)'), 'No initial cameras: describe the capture grid (section 2) or drop a cameras.json with the photos');
  assert.match(plainWords('a helper worker could not start: unknown error'), /^A helper of the stitcher could not start/);
  assert.match(plainWords('a helper worker of the split alignment failed (out of memory?); try Options → Workers: 1'), /Workers to 1/);
  // what is already plain stays as it is
  assert.equal(plainWords('The grid describes 8 photo positions, but there are 3 photos.'), 'The grid describes 8 photo positions, but there are 3 photos.');
});

const cams = (extra = {}, sigmas = [null, 0.02, 0.03, 0.025]) => ({
  intrinsics: { f: 500, cx: 320, cy: 240 },
  images: sigmas.map((s, i) => ({ name: `IMG_${i}.jpg`, width: 640, height: 480, q: [1, 0, 0, 0], rotation_sigma_deg: s })),
  ...extra,
});

test('verdict: none written shows nothing; good is quiet; doubtful names the photos and pairs', () => {
  // No verdict (the core does not write one yet) and every photo firmly held: nothing at all.
  assert.equal(verdictModel(cams()), null);
  assert.equal(verdictModel(null), null);
  // An unknown status is not made into one.
  assert.equal(verdictModel(cams({ verdict: { status: 'maybe', reasons: [] } })), null);
  const good = verdictModel(cams({ verdict: { status: 'good', reasons: [] } }));
  assert.equal(good.status, 'good');
  assert.equal(good.intro, '');
  assert.deepEqual(good.flagged, []);
  const v = verdictModel(cams({
    verdict: {
      status: 'doubtful',
      reasons: [
        { code: 'pair_residual', message: 'Two photos do not match where they overlap.', photos: ['IMG_2.jpg'], pairs: [[1, 2]] },
        { code: 'focal_vs_exif', message: 'The focal length is 7 % below the camera’s.', suggestion: 'Try Grid accuracy: rough.' },
      ],
    },
  }));
  assert.equal(v.status, 'doubtful');
  assert.match(v.title, /may be wrong/);
  assert.deepEqual(v.reasons[0].photos, ['IMG_2.jpg', 'IMG_1.jpg']);
  assert.deepEqual(v.reasons[0].pairs, [['IMG_1.jpg', 'IMG_2.jpg']]);
  assert.equal(photosText(v.reasons[0]), 'Between IMG_1.jpg and IMG_2.jpg.');
  assert.equal(photosText({ photos: ['a', 'b', 'c'], pairs: [['a', 'b']] }), 'Between a and b. Photo: c.');
  assert.equal(photosText({ photos: ['a', 'c'], pairs: [] }), 'Photos: a and c.');
  assert.equal(photosText({ photos: [], pairs: [] }), '');
  assert.deepEqual(v.flagged.sort(), ['IMG_1.jpg', 'IMG_2.jpg']);
  assert.equal(v.reasons[1].suggestion, 'Try Grid accuracy: rough.');
  // A reason with its own suggestion: no general advice on top.
  assert.equal(v.advice, '');
  const failed = verdictModel(cams({ verdict: { status: 'failed', reasons: [{ code: 'x', message: 'm' }] } }));
  assert.match(failed.title, /is wrong/);
  assert.match(failed.advice, /rough/);
});

test('verdict: a photo much looser than the rest, or beyond 0.1°, is weakly held', () => {
  assert.deepEqual(weakPhotos(cams()), []);
  const w = weakPhotos(cams({}, [null, 0.02, 0.03, 0.2]));
  assert.deepEqual(w.map((x) => x.name), ['IMG_3.jpg']);
  // 4× the median though under 0.1°
  assert.deepEqual(weakPhotos(cams({}, [0.01, 0.01, 0.012, 0.06])).map((x) => x.name), ['IMG_3.jpg']);
  const m = verdictModel(cams({}, [null, 0.02, 0.03, 0.2]));
  assert.equal(m.status, null, 'σ alone gives no status');
  assert.match(m.weakText, /IMG_3\.jpg \(±0\.20°\)/);
});

test('live preview: a frame at the start, one per level and pass, the final; updates within the budget', async () => {
  let clock = 0;
  const frames = [];
  const m = {
    renders: 0,
    renderPreview(w, out) { assert.equal(out.length, w * (w / 2) * 4); this.renders++; clock += 20; },
    // levels 2, 1, 0 of pass 1, then level 0 of pass 2; each step takes 100 ms
    plan: [[2, 1], [2, 1], [1, 1], [1, 1], [1, 1], [0, 1], [0, 1], [0, 2], [0, 2]],
    i: 0,
    step() {
      clock += 100;
      const [level, pass] = this.plan[this.i++];
      return { level, levels: 3, pass, iteration: 1, done: this.i === this.plan.length };
    },
  };
  const steps = await runAlignment(m, { preview: { width: 64, onFrame: (f) => frames.push(f), now: () => clock, intervalMs: 150, budget: 0.03 } });
  assert.equal(steps, 9);
  assert.deepEqual(frames.map((f) => f.stage), ['start', 'level', 'level', 'level', 'final']);
  assert.deepEqual(frames.map((f) => f.index), [0, 1, 2, 3, 4]);
  assert.equal(frames[0].width, 64);
  assert.equal(frames[0].height, 32);
  assert.equal(frames[0].rgba.length, 64 * 32 * 4);
  // A generous budget lets throttled updates in between.
  clock = 0;
  m.i = 0;
  const more = [];
  await runAlignment(m, { preview: { width: 64, onFrame: (f) => more.push(f.stage), now: () => clock, intervalMs: 150, budget: 1 } });
  assert.ok(more.filter((s) => s === 'update').length >= 1, more.join(' '));
  assert.throws(() => previewer(m, { width: 63, onFrame() {} }), /even whole number/);
});

test('plainWords and leftOutWords: automatic placement in the page\'s words', () => {
  assert.equal(plainWords('no initial cameras: describe the capture grid (setGrid), give a cameras.json (setInit) or let the photos place themselves (setAutomatic)'),
    'No initial cameras: describe the capture grid (section 2), drop a cameras.json with the photos, or choose Automatic');
  assert.equal(plainWords('no cameras yet: call setGrid, setInit or setAutomatic first'), 'No cameras yet: choose how the stitch starts (section 2) first');
  // the core's reasons (src/init/auto/solve.rs) → what a photographer reads
  assert.equal(leftOutWords('no other photo shares any matching features with it'), 'it overlaps none of the other photos (taken somewhere else?)');
  assert.match(leftOutWords('too little detail to match: 3 % of it has texture (plain sky, haze or blur)'), /too little detail/);
  assert.match(leftOutWords('its matches with photos 1, 2 fit no camera turning about one point (at most 5 agree)'), /turned about one spot/);
  assert.match(leftOutWords('it overlaps only photo 3, which do not connect to the largest group of photos'), /small group of photos that overlaps none of the rest/);
  // anything else is kept, with the photos' names for their numbers
  assert.equal(leftOutWords('something new about photo 1', ['a.jpg', 'b.jpg']), 'something new about “b.jpg”');
  assert.equal(leftOutWords(undefined), 'it matches none of the placed photos');
});

test('viewer framing: the view opens on the covered part, across ±180° too', async () => {
  const { coverFrame } = await import('../../www/viewer.js');
  const W = 720, H = 360; // 2 px per degree
  const img = (cover) => {
    const data = new Uint8ClampedArray(W * H * 4);
    for (let y = 0; y < H; y++) for (let x = 0; x < W; x++) {
      const lon = x / 2 - 180 + 0.25, lat = 90 - y / 2 - 0.25;
      if (cover(lon, lat)) data[(y * W + x) * 4 + 3] = 255;
    }
    return { width: W, height: H, data };
  };
  const deg = (r) => (r * 180) / Math.PI;
  const wrap = (a) => ((a + 540) % 360) - 180;
  // a pan from 100° east across ±180° to 140° west, ±20° of latitude: yaw at 160° (= −200°)
  let f = coverFrame(img((lon, lat) => (lon >= 100 || lon <= -140) && Math.abs(lat) <= 20), 16 / 9);
  assert.ok(Math.abs(wrap(deg(f.yaw) - 160)) < 1.5, `yaw ${deg(f.yaw)}`);
  assert.ok(Math.abs(deg(f.pitch)) < 1, `pitch ${deg(f.pitch)}`);
  // 120° wide needs a wide view, but the 40° height alone would not
  assert.ok(deg(f.vfov) > 44 && deg(f.vfov) < 120, `vfov ${deg(f.vfov)}`);
  // a small patch up high: pitch at its middle, a narrow view
  f = coverFrame(img((lon, lat) => Math.abs(lon - 30) <= 10 && lat >= 30 && lat <= 50), 4 / 3);
  assert.ok(Math.abs(deg(f.yaw) - 30) < 1.5 && Math.abs(deg(f.pitch) - 40) < 1, `${deg(f.yaw)}, ${deg(f.pitch)}`);
  assert.ok(deg(f.vfov) > 21 && deg(f.vfov) < 30, `vfov ${deg(f.vfov)}`);
  // all round: straight ahead at the horizon, the usual 70°
  f = coverFrame(img(() => true));
  assert.deepEqual([deg(f.yaw), deg(f.pitch), Math.round(deg(f.vfov))], [0, 0, 70]);
  // nothing covered: the same home view
  assert.equal(Math.round(deg(coverFrame(img(() => false)).vfov)), 70);
});
