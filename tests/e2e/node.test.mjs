// The JS library in Node (js/node.mjs) and the Node CLI (js/cli.mjs) against the native CLI:
// the same synthetic set aligned by `spheremosaic align` and by `node js/cli.mjs align` gives the
// same cameras (every rotation within 0.001°, f within 1e-5), from a grid and from init.json;
// `node js/cli.mjs stitch` writes a JPEG cropped to the covered band with GPano XMP (read back by
// exiftool when installed); the library takes decoded pixels, reports progress, stops on an
// AbortSignal, and its errors are the core's plain words; its live preview and disagreement map.
// With neither a grid nor cameras the photos place themselves, in Node as natively: the same
// cameras as `spheremosaic align` without --grid.
//
//   node --test tests/e2e/node.test.mjs      (needs pkg-node/: npm run build; cargo for the set)
import { test, before } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, readdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = resolve(fileURLToPath(new URL('../..', import.meta.url)));
const CLI = join(ROOT, 'js', 'cli.mjs');
let work, set, native;
let lib;

function run(cmd, args, opts = {}) {
  const r = spawnSync(cmd, args, { cwd: ROOT, encoding: 'utf8', ...opts });
  return { code: r.status, out: r.stdout, err: r.stderr };
}

/** The native CLI (built once by cargo). */
function nativeCli(args) {
  const r = run('cargo', ['run', '--release', '--quiet', '--', ...args]);
  assert.equal(r.code, 0, `spheremosaic ${args.join(' ')}: ${r.err}`);
}

const angleDeg = (a, b) => {
  const n = (q) => Math.hypot(...q);
  const d = Math.abs(a.reduce((s, x, i) => s + x * b[i], 0)) / (n(a) * n(b));
  return (2 * Math.acos(Math.min(1, d)) * 180) / Math.PI;
};

function sameCameras(js, nat, what) {
  assert.equal(js.images.length, nat.images.length, what);
  const worst = Math.max(...js.images.map((im, i) => {
    assert.equal(im.name, nat.images[i].name, what);
    return angleDeg(im.q, nat.images[i].q);
  }));
  console.log(`${what}: worst rotation difference ${worst.toExponential(2)}°, f ${js.intrinsics.f} vs ${nat.intrinsics.f}`);
  assert.ok(worst < 0.001, `${what}: a rotation differs by ${worst}°`);
  assert.ok(Math.abs(js.intrinsics.f / nat.intrinsics.f - 1) < 1e-5, `${what}: f ${js.intrinsics.f} vs ${nat.intrinsics.f}`);
}

before(async () => {
  assert.ok(existsSync(join(ROOT, 'pkg-node', 'spheremosaic_bg.wasm')), 'pkg-node/ is missing: run `npm run build` first');
  work = mkdtempSync(join(tmpdir(), 'spheremosaic-node-'));
  set = join(work, 'set');
  nativeCli(['synth', set, '--grid', '0:8', '--hfov', '70', '--width', '320', '--height', '240', '--roll-jitter', '2', '--seed', '5']);
  native = join(work, 'native.json');
  nativeCli(['align', set, '--grid', '0:8', '--hfov', '67', '-q', '-o', native]);
  lib = await import(join(ROOT, 'js', 'node.mjs'));
});

test('node js/cli.mjs align gives the native CLI’s cameras (grid, and init.json)', { timeout: 300_000 }, () => {
  const out = join(work, 'node.json');
  const r = run('node', [CLI, 'align', set, '--grid', '0:8', '--hfov', '67', '-o', out]);
  assert.equal(r.code, 0, r.err);
  assert.match(r.err, /aligned 8 images in .* s \(global method\), f = /);
  sameCameras(JSON.parse(readFileSync(out, 'utf8')), JSON.parse(readFileSync(native, 'utf8')), 'from the grid');

  // From init.json, files given one by one, with options the native CLI takes too.
  const nat2 = join(work, 'native-init.json');
  const args = ['--init', join(set, 'init.json'), '--distortion', 'none', '--iterations', '20', '--sigma-fine', '0.7', '-q'];
  const files = readdirSync(set).filter((f) => f.endsWith('.png')).map((f) => join(set, f));
  nativeCli(['align', ...files, ...args, '-o', nat2]);
  const out2 = join(work, 'node-init.json');
  const r2 = run('node', [CLI, 'align', ...files, ...args, '-o', out2]);
  assert.equal(r2.code, 0, r2.err);
  sameCameras(JSON.parse(readFileSync(out2, 'utf8')), JSON.parse(readFileSync(nat2, 'utf8')), 'from init.json');
});

test('node js/cli.mjs align --align-max-side aligns on smaller copies, as the native CLI', { timeout: 300_000 }, () => {
  const nat = join(work, 'native160.json');
  nativeCli(['align', set, '--grid', '0:8', '--hfov', '67', '--align-max-side', '160', '-q', '-o', nat]);
  const out = join(work, 'node160.json');
  const r = run('node', [CLI, 'align', set, '--grid', '0:8', '--hfov', '67', '--align-max-side', '160', '-q', '-o', out]);
  assert.equal(r.code, 0, r.err);
  const js = JSON.parse(readFileSync(out, 'utf8'));
  const n = JSON.parse(readFileSync(nat, 'utf8'));
  // cameras.json stays in the photos' own pixels.
  assert.deepEqual([js.images[0].width, js.images[0].height], [320, 240]);
  // Native reduces the luminance, Node the colours (then takes their luminance): close, not equal.
  const worst = Math.max(...js.images.map((im, i) => angleDeg(im.q, n.images[i].q)));
  console.log(`--align-max-side 160: worst rotation difference ${worst.toExponential(2)}°, f ${js.intrinsics.f} vs ${n.intrinsics.f}`);
  assert.ok(worst < 0.005, `a rotation differs by ${worst}°`); // 6e-4° measured
  assert.ok(Math.abs(js.intrinsics.f / n.intrinsics.f - 1) < 1e-4, `f ${js.intrinsics.f} vs ${n.intrinsics.f}`);
  // And not the full-size alignment's cameras: the copies were used.
  const full = JSON.parse(readFileSync(native, 'utf8'));
  assert.notDeepEqual(js.images.map((im) => im.q), full.images.map((im) => im.q));
  const bad = run('node', [CLI, 'align', set, '--grid', '0:8', '--hfov', '67', '--align-max-side', '10', '-o', out]);
  assert.equal(bad.code, 2);
  assert.match(bad.err, /--align-max-side 10: give a whole number of pixels, at least 64, or full/);
});

test('node js/cli.mjs align without a grid places the photos as the native CLI does', { timeout: 300_000 }, async () => {
  // (`synth --cells`: corners everywhere, for the placement's features.)
  const cells = join(work, 'cells');
  nativeCli(['synth', cells, '--cells', '--grid', '0:8', '--hfov', '70', '--width', '320', '--height', '240', '--roll-jitter', '2', '--seed', '5']);
  const nat = join(work, 'native-auto.json');
  nativeCli(['align', cells, '-q', '-o', nat]);
  const out = join(work, 'node-auto.json');
  const r = run('node', [CLI, 'align', cells, '-o', out]);
  assert.equal(r.code, 0, r.err);
  assert.match(r.err, /placed 8 of 8 photos from the photos alone in .* s: focal length .* px \(horizontal field of view .*°, found from the photos\), \d+ overlapping pairs/);
  const js = JSON.parse(readFileSync(out, 'utf8'));
  const n = JSON.parse(readFileSync(nat, 'utf8'));
  assert.ok(js.placement && n.placement, 'both carry the placement');
  assert.equal(js.placement.pairs_kept, n.placement.pairs_kept);
  assert.ok(Math.abs(js.placement.focal / n.placement.focal - 1) < 1e-6, `placement focal ${js.placement.focal} vs ${n.placement.focal}`);
  sameCameras(js, n, 'automatic placement');
  // The library: progress through the placement's stages, then the alignment.
  const stages = new Set();
  const job = await lib.align(await lib.readPhotos([cells]), { onProgress: (p) => p.phase === 'placing' && stages.add(p.stage) });
  assert.deepEqual([...stages], ['features', 'screening', 'matching', 'solving', 'placed']);
  assert.equal(job.placement.placed, 8);
  job.close();
});

test('node js/cli.mjs stitch writes a JPEG of the covered band with GPano; render from cameras.json', { timeout: 300_000 }, () => {
  const jpg = join(work, 'pano.jpg');
  const cams = join(work, 'stitch-cams.json');
  const r = run('node', [CLI, 'stitch', set, '--grid', '0:8', '--hfov', '67', '--width', '1024', '-q', '-o', jpg, '--cameras-out', cams]);
  assert.equal(r.code, 0, r.err);
  const bytes = readFileSync(jpg);
  assert.deepEqual([...bytes.subarray(0, 3)], [0xff, 0xd8, 0xff], 'a JPEG');
  const text = bytes.toString('latin1');
  const num = (k) => Number(text.match(new RegExp(`<GPano:${k}>(\\d+)<`))?.[1]);
  assert.match(text, /<GPano:ProjectionType>equirectangular<\/GPano:ProjectionType>/);
  assert.equal(num('FullPanoWidthPixels'), 1024);
  assert.equal(num('FullPanoHeightPixels'), 512);
  assert.ok(num('CroppedAreaImageHeightPixels') < 512 && num('CroppedAreaTopPixels') > 0, 'one row: the JPEG is the covered band');
  const x = run('exiftool', ['-j', '-XMP-GPano:all', '-ImageWidth', '-ImageHeight', jpg]);
  if (x.code === 0) {
    const [e] = JSON.parse(x.out);
    assert.equal(e.ProjectionType, 'equirectangular');
    assert.equal(e.CroppedAreaImageWidthPixels, e.ImageWidth);
    assert.equal(e.CroppedAreaImageHeightPixels, e.ImageHeight);
  }
  sameCameras(JSON.parse(readFileSync(cams, 'utf8')), JSON.parse(readFileSync(native, 'utf8')), 'stitch --cameras-out');

  // render: cameras.json + the folder → PNG (the full 2:1 sphere) and a cylindrical JPEG (no GPano)
  const png = join(work, 'pano.png');
  const r2 = run('node', [CLI, 'render', cams, set, '--width', '512', '--blend', 'feather', '-o', png]);
  assert.equal(r2.code, 0, r2.err);
  const p = readFileSync(png);
  assert.equal(p.subarray(1, 4).toString('latin1'), 'PNG');
  assert.deepEqual([p.readUInt32BE(16), p.readUInt32BE(20)], [512, 256]);
  const cyl = join(work, 'cyl.jpg');
  const r3 = run('node', [CLI, 'render', cams, set, '--width', '512', '--projection', 'cylindrical', '-o', cyl]);
  assert.equal(r3.code, 0, r3.err);
  assert.doesNotMatch(readFileSync(cyl).toString('latin1'), /GPano:ProjectionType/);
});

test('node js/cli.mjs stitch with the defaults is the native CLI\'s twin: the same JPEG size at the photos\' detail, the verdict once', { timeout: 300_000 }, async () => {
  // (issue 31: the Node CLI rendered 4096 wide by default and printed the verdict twice)
  const args = (out) => ['stitch', set, '--grid', '0:8', '--hfov', '67', '-o', out];
  const nat = join(work, 'twin-native.jpg');
  const js = join(work, 'twin-node.jpg');
  nativeCli(args(nat));
  const r = run('node', [CLI, ...args(js)]);
  assert.equal(r.code, 0, r.err);
  assert.equal(r.err.match(/^verdict: /gm)?.length, 1, `the verdict printed ${r.err.match(/^verdict: /gm)?.length ?? 0} times:\n${r.err}`);
  const gpano = (file) => {
    const text = readFileSync(file).toString('latin1');
    return Object.fromEntries(['FullPanoWidthPixels', 'CroppedAreaImageWidthPixels', 'CroppedAreaImageHeightPixels', 'CroppedAreaLeftPixels', 'CroppedAreaTopPixels']
      .map((k) => [k, Number(text.match(new RegExp(`<GPano:${k}>(\\d+)<`))?.[1])]));
  };
  const [a, b] = [gpano(js), gpano(nat)];
  assert.deepEqual(a, b, 'the covered part and its place on the sphere differ from the native CLI\'s');
  const f = JSON.parse(readFileSync(native, 'utf8')).intrinsics.f;
  assert.ok(a.FullPanoWidthPixels >= 2 * Math.PI * f * 0.99, `full width ${a.FullPanoWidthPixels} below the photos' detail (2π f = ${(2 * Math.PI * f).toFixed(0)})`);
  const [pa, pb] = [await lib.decodeImage(readFileSync(js)), await lib.decodeImage(readFileSync(nat))];
  assert.deepEqual([pa.width, pa.height], [pb.width, pb.height]);
  let sum = 0;
  for (let i = 0; i < pa.rgba.length; i++) if (i % 4 !== 3) sum += Math.abs(pa.rgba[i] - pb.rgba[i]);
  const mean = sum / ((pa.rgba.length / 4) * 3);
  console.log(`Node/native stitch twin: ${pa.width}×${pa.height} of ${a.FullPanoWidthPixels}, mean difference ${mean.toFixed(3)} levels`);
  assert.ok(mean < 0.5, `the Node CLI's mosaic differs from the native one by ${mean} levels on average`);
});

test('node js/cli.mjs align --lens reaches the core as the native CLI\'s --lens does', { timeout: 300_000 }, () => {
  // (issue 29: the native CLI took --lens, the Node CLI refused it) A fisheye lens on the grid
  // start: the cameras carry it, and both CLIs find the same ones.
  const args = (out) => ['align', set, '--grid', '0:8', '--hfov', '67', '--lens', 'equisolid', '--iterations', '8', '-q', '-o', out];
  const nat = join(work, 'lens-native.json');
  const js = join(work, 'lens-node.json');
  nativeCli(args(nat));
  const r = run('node', [CLI, ...args(js)]);
  assert.equal(r.code, 0, r.err);
  const [a, b] = [JSON.parse(readFileSync(js, 'utf8')), JSON.parse(readFileSync(nat, 'utf8'))];
  assert.equal(b.intrinsics.lens, 'equisolid');
  assert.equal(a.intrinsics.lens, 'equisolid');
  sameCameras(a, b, 'align --lens equisolid');
  const bad = run('node', [CLI, 'align', set, '--lens', 'pinhole', '-o', join(work, 'x.json')]);
  assert.equal(bad.code, 2, bad.err);
  assert.match(bad.err, /--lens 'pinhole': use rectilinear, fisheye, equisolid/);
});

test('the Node CLI says what is wrong, in words, with a non-zero exit', { timeout: 120_000 }, () => {
  const bad = (args, re, code = 1) => {
    const r = run('node', [CLI, ...args]);
    assert.equal(r.code, code, `${args.join(' ')}: exit ${r.code}\n${r.err}`);
    assert.match(r.err, re);
  };
  bad(['align', set, '--grid', '0:8', '-o', join(work, 'x.json')], /with --grid, give the field of view: --hfov DEG/, 2);
  bad(['align', set, '--grid', '0:7', '--hfov', '70', '-o', join(work, 'x.json')], /grid describes 7 photos but 8 were given/);
  bad(['align', set, '--grid', 'zero', '--hfov', '70', '-o', join(work, 'x.json')], /grid 'zero' is invalid/);
  bad(['align', set, '--grid', '0:8', '--hfov', '70', '--huber', 'lots', '-o', join(work, 'x.json')], /--huber 'lots': expected a number/, 2);
  bad(['align', set, '--grid', '0:8', '--hfov', '70', '--method', 'local', '-o', join(work, 'x.json')], /native CLI only/, 2);
  bad(['align', join(set, 'truth.json'), join(set, 'img_000.png'), '--grid', '0:2', '--hfov', '70', '-o', join(work, 'x.json')], /truth\.json.*not a readable PNG or JPEG/);
  bad(['frobnicate'], /unknown command 'frobnicate'/, 2);
});

test('the Node CLI --strict exits 3 unless the verdict is good, as the native CLI', { timeout: 120_000 }, async () => {
  const { strictExit } = await import('../../js/cli.mjs');
  assert.equal(strictExit({ verdict: { status: 'good', reasons: [] } }, true), 0);
  assert.equal(strictExit({ verdict: { status: 'doubtful', reasons: [] } }, true), 3);
  assert.equal(strictExit({ verdict: { status: 'failed', reasons: [] } }, true), 3);
  assert.equal(strictExit({}, true), 3, 'no verdict is not a good one');
  assert.equal(strictExit({ verdict: { status: 'failed' } }, false), 0);
  // A run: the exit code follows the verdict written, which is printed.
  const out = join(work, 'strict.json');
  const r = run('node', [CLI, 'align', set, '--grid', '0:8', '--hfov', '67', '--strict', '-q', '-o', out]);
  const v = JSON.parse(readFileSync(out, 'utf8')).verdict;
  assert.ok(v, 'the cameras carry a verdict');
  assert.equal(r.code, v.status === 'good' ? 0 : 3, r.err);
  assert.match(r.err, new RegExp(`verdict: ${v.status}`));
  // A wrong start (20° steps for 45°, a fixed wrong field of view): written, said, exit 3.
  const wrong = run('node', [CLI, 'align', set, '--grid', '0:8:0:20', '--hfov', '40', '--fix-focal', '--strict', '-q', '-o', join(work, 'wrong.json')]);
  assert.equal(wrong.code, 3, wrong.err);
  assert.match(wrong.err, /verdict: failed\n  - .*line up with no neighbour/);
  assert.ok(existsSync(join(work, 'wrong.json')), 'the cameras are written either way');
});

test('the library: orientLike turns the result to the reference cameras\' frame, how the photos fit unchanged', { timeout: 300_000 }, async () => {
  const photos = await lib.readPhotos([set]);
  const nat = JSON.parse(readFileSync(native, 'utf8'));
  // the reference: the native result in a world turned by 40° about a tilted axis (q ⊗ conj(m))
  const mul = ([a, b, c, d], [e, f, g, h]) => [a * e - b * f - c * g - d * h, a * f + b * e + c * h - d * g, a * g - b * h + c * e + d * f, a * h + b * g - c * f + d * e];
  const half = (20 * Math.PI) / 180, ax = [1, 2, -1].map((v) => v / Math.sqrt(6));
  const conjM = [Math.cos(half), ...ax.map((v) => -v * Math.sin(half))];
  const reference = { ...nat, images: nat.images.map((im) => ({ ...im, q: mul(im.q, conjM) })) };
  const job = await lib.align(photos, { grid: '0:8', hfov: 67, orientLike: reference });
  assert.equal(job.orientation.used.length, 8);
  assert.deepEqual(job.orientation.left_out, []);
  assert.ok(Math.abs(job.orientation.turn_deg - 40) < 0.01, `turned by ${job.orientation.turn_deg}°`);
  sameCameras(job.cameras, reference, 'orientLike: the reference frame');
  await assert.rejects(lib.align(photos, { grid: '0:8', hfov: 67, orientLike: 7 }), /orientLike.*cameras\.json/);
  job.close();
});

test('the library: decoded pixels in, progress out, AbortSignal', { timeout: 300_000 }, async () => {
  const photos = await lib.readPhotos([set]);
  assert.equal(photos.length, 8);
  const decoded = await Promise.all(photos.map(async (p) => ({ name: p.name, ...(await lib.decodeImage(p.data, p.name)) })));
  assert.deepEqual([decoded[0].width, decoded[0].height, decoded[0].rgba.length], [320, 240, 320 * 240 * 4]);
  const seen = [];
  const frames = [];
  const job = await lib.align(decoded, { grid: '0:8', hfov: 67, onProgress: (p) => seen.push(p.phase), onPreview: (f) => frames.push(f) });
  assert.ok(seen.includes('aligning') && seen.filter((s) => s === 'aligning').length === job.steps);
  // The live preview: the start, each level, the result, at 256×128.
  assert.ok(frames.length >= 3, `${frames.length} preview frames`);
  assert.equal(frames[0].stage, 'start');
  assert.equal(frames.at(-1).stage, 'final');
  assert.deepEqual([frames[0].width, frames[0].height, frames[0].rgba.length], [256, 128, 256 * 128 * 4]);
  assert.ok(frames.filter((f) => f.stage === 'level').length >= 1, frames.map((f) => f.stage).join(' '));
  // Where the photos disagree: finite only where photos overlap, small where they are aligned.
  const d = await job.disagreement(256);
  assert.deepEqual([d.width, d.height, d.values.length], [256, 128, 256 * 128]);
  const finite = d.values.filter((v) => Number.isFinite(v));
  assert.ok(finite.length > 1000 && finite.length < d.values.length / 2, `${finite.length} finite values`);
  assert.ok(d.typical > 0 && d.typical < 5, `typical disagreement ${d.typical} levels`);
  // The seams in the same frame: thin lines, a few between each pair of the 8-photo row, and
  // the two choices differ.
  const opt = await job.seams(512), near = await job.seams(512, 'nearest');
  assert.deepEqual([opt.width, opt.height, opt.lines.length], [512, 256, 512 * 256]);
  const onSeam = (s) => s.lines.reduce((n, v) => n + v, 0);
  assert.ok(onSeam(opt) > 8 * 20 && onSeam(opt) < 0.05 * opt.lines.length, `${onSeam(opt)} seam pixels`);
  assert.ok(opt.lines.some((v, i) => v !== near.lines[i]), 'optimal and nearest seams are the same');
  await assert.rejects(job.seams(512, 'best'), /seams 'best': use optimal or nearest/);
  sameCameras(job.cameras, JSON.parse(readFileSync(native, 'utf8')), 'the library from decoded pixels');
  const pano = await job.render({ width: 512 });
  assert.deepEqual([pano.width, pano.height, pano.rgba.length], [512, 256, 512 * 256 * 4]);
  const jpeg = await lib.encodeImage(pano, 'jpg');
  assert.match(Buffer.from(jpeg).toString('latin1'), /GPano:CroppedAreaTopPixels/);
  const cube = await job.render({ width: 512, projection: 'cubemap' });
  assert.deepEqual(cube.faces.map((f) => `${f.name} ${f.width}×${f.height}`), ['front', 'right', 'back', 'left', 'up', 'down'].map((n) => `${n} 128×128`));
  const seam = await job.render({ width: 1024, seam: [0, 1, 64] });
  assert.deepEqual([seam.width, seam.height, seam.blend], [64, 64, 'feather']);
  // bad settings are refused in words, by the library or the core
  await assert.rejects(job.render({ widht: 512 }), /Unknown render setting “widht”/);
  await assert.rejects(job.render({ width: 512, blend: 'smooth' }), /blend 'smooth': use multiband or feather/);
  await assert.rejects(job.render({ width: 512, projection: 'cubemap', region: [0, 0, 8, 8] }), /not a cube map/);
  job.close();

  // Aborted after the second iteration: rejects with an AbortError, no cameras.
  const ac = new AbortController();
  let steps = 0;
  await assert.rejects(
    lib.align(photos, { grid: '0:8', hfov: 67, signal: ac.signal, onProgress: (p) => { if (p.phase === 'aligning' && ++steps === 2) ac.abort(); } }),
    (e) => e.name === 'AbortError',
  );
  assert.equal(steps, 2);

  // A wrong automatic hint is refused in the core's words.
  await assert.rejects(lib.align(photos, { hfov: 400 }), /field of view hint 400° must be between 1° and 170°/);
  await assert.rejects(lib.align(photos.slice(0, 1), { grid: '0:1', hfov: 67 }), /One photo is not a panorama/);
  await assert.rejects(lib.align([photos[0], { ...photos[0] }], { grid: '0:2', hfov: 67 }), /Two photos are named “img_000\.png”/);
});
