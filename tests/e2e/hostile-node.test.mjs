// Issue #32, the Node side: the Node CLI (js/cli.mjs) and the library (js/node.mjs, js/job.mjs,
// js/files.mjs) under hostile inputs. Each test is one item of the issue:
//   3  writes whole or not at all: no special file or link replaced or followed, a failing write
//      (a file-size limit, as a full disk) and a kill -9 during the write leave the old file;
//   4  reads inside the images folder, regular files only, within the native caps;
//   9  every output checked before the work;
//   12 render({signal}) stops on an abort; options of the types the d.ts says; close() then use;
//   13 NaN named, "an array", a folder given to align().
// The photos come from the wasm module's own sample (synthSample), so no native build is needed.
//
//   node --test tests/e2e/hostile-node.test.mjs      (needs pkg-node/: npm run build)
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, spawnSync } from 'node:child_process';
import { chmodSync, existsSync, mkdirSync, mkdtempSync, readdirSync, readFileSync, rmSync, statSync, symlinkSync, truncateSync, watch, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = resolve(fileURLToPath(new URL('../..', import.meta.url)));
const CLI = join(ROOT, 'js', 'cli.mjs');
let lib, files, w, sample, work, set, cams, pixels;

const run = (args, opts = {}) => {
  const t0 = performance.now();
  const r = spawnSync('node', [CLI, ...args], { cwd: ROOT, encoding: 'utf8', timeout: 60_000, ...opts });
  return { code: r.status, signal: r.signal, err: r.stderr, s: (performance.now() - t0) / 1000 };
};
const mkfifo = (p) => assert.equal(spawnSync('mkfifo', [p]).status, 0, `mkfifo ${p}`);
const fresh = (name) => {
  const d = join(work, name);
  mkdirSync(d, { recursive: true });
  return d;
};
/** A PNG is whole when it ends in its IEND chunk. */
const wholePng = (b) => b.length > 12 && b.subarray(b.length - 8, b.length - 4).toString('latin1') === 'IEND';

before(async () => {
  assert.ok(existsSync(join(ROOT, 'pkg-node', 'spheremosaic_bg.wasm')), 'pkg-node/ is missing: run `npm run build` first');
  lib = await import(join(ROOT, 'js', 'node.mjs'));
  files = await import(join(ROOT, 'js', 'files.mjs'));
  w = await lib.core();
  sample = w.synthSample('0:8', 70, 320, 240, 1);
  work = mkdtempSync(join(tmpdir(), 'spheremosaic-hostile-node-'));
  chmodSync(work, 0o755);
  set = fresh('set');
  for (const im of sample.images) writeFileSync(join(set, im.name), await lib.encodeImage(im, 'png'));
  cams = join(work, 'cameras.json');
  writeFileSync(cams, sample.truth);
  pixels = sample.images.map(({ name, width, height, rgba }) => ({ name, width, height, rgba }));
});

after(() => work && rmSync(work, { recursive: true, force: true }));

// ---- item 3: the writer ----

test('3: -o naming a device, a FIFO, a symlink or a folder is refused before the work, and left as it was', { timeout: 120_000 }, () => {
  const d = fresh('special');
  const victim = join(d, 'victim.txt');
  writeFileSync(victim, 'keep me');
  symlinkSync(victim, join(d, 'link.json'));
  mkfifo(join(d, 'fifo.json'));
  mkdirSync(join(d, 'folder.json'));
  for (const [out, kind] of [['/dev/full', 'a device'], [join(d, 'fifo.json'), 'a FIFO'], [join(d, 'link.json'), 'a symbolic link'], [join(d, 'folder.json'), 'a folder']]) {
    const r = run(['align', set, '--init', cams, '-q', '-o', out], { timeout: 20_000 });
    assert.equal(r.code, 1, `-o ${out}: exit ${r.code} ${r.signal ?? ''} ${r.err}`);
    assert.match(r.err, new RegExp(`Will not write .*it is ${kind}.*give a new file name`), r.err);
    assert.doesNotMatch(r.err, /aligned/, `-o ${out}: refused only after the alignment`);
  }
  assert.equal(readFileSync(victim, 'utf8'), 'keep me');
  assert.ok(statSync(join(d, 'fifo.json')).isFIFO() && statSync('/dev/full').isCharacterDevice());
  // The library's writer too: a link is not followed, a FIFO does not hang.
  return Promise.all([
    assert.rejects(lib.writeOutput(join(d, 'link.json'), 'x'), /symbolic link/),
    assert.rejects(lib.writeOutput(join(d, 'fifo.json'), 'x'), /FIFO/),
  ]).then(() => assert.equal(readFileSync(victim, 'utf8'), 'keep me'));
});

test('3: a write that fails part-way (a file-size limit, as a full disk) leaves the old file and no leftover', { timeout: 120_000 }, () => {
  // ulimit -f: writes beyond 8 KiB fail with EFBIG after 8 KiB were written — what a disk that
  // fills during the write does (ENOSPC), on the same code path. (A real full disk: the next test.)
  const d = fresh('efbig');
  const out = join(d, 'pano.png');
  writeFileSync(out, 'the old mosaic');
  const r = spawnSync('bash', ['-c', `ulimit -f 8; exec node "${CLI}" render "${cams}" "${set}" --width 1024 -o "${out}"`], { encoding: 'utf8', timeout: 60_000 });
  assert.equal(r.status, 1, r.stderr);
  assert.match(r.stderr, /Could not write .*pano\.png.*larger than this system lets a file be \(EFBIG\); nothing was replaced/, r.stderr);
  assert.equal(readFileSync(out, 'utf8'), 'the old mosaic');
  assert.deepEqual(readdirSync(d), ['pano.png'], 'a temporary file was left behind');
});

/** A tmpfs of `kb` KiB mounted at a new folder (root only, where mounting is allowed), or null. */
function smallDisk(kb) {
  if (process.getuid?.() !== 0) return null;
  const d = fresh(`disk-${kb}`);
  return spawnSync('mount', ['-t', 'tmpfs', '-o', `size=${kb}k`, 'tmpfs', d]).status === 0 ? d : null;
}

test('3: a real full disk (a small tmpfs): the old files stay, no leftover, the words say so — Node CLI and native CLI', { timeout: 300_000 }, (t) => {
  const d = smallDisk(256);
  if (!d) return t.skip('mounting a tmpfs needs root (and a system that allows it)');
  try {
    writeFileSync(join(d, 'pano.jpg'), 'the old mosaic');
    writeFileSync(join(d, 'cameras.json'), '{"old": true}');
    // fill the rest (the filler itself stops at the disk's end)
    spawnSync('dd', ['if=/dev/zero', `of=${join(d, 'filler')}`, 'bs=1k', 'count=1024']);
    const clis = [['Node CLI', (args) => run(args)]];
    const native = join(ROOT, 'target', 'release', 'spheremosaic');
    if (existsSync(native)) clis.push(['native CLI', (args) => { const r = spawnSync(native, args, { encoding: 'utf8', timeout: 60_000 }); return { code: r.status, err: r.stderr }; }]);
    for (const [who, cli] of clis) {
      const r1 = cli(['render', cams, set, '--width', '2048', '-o', join(d, 'pano.jpg')]);
      assert.equal(r1.code, 1, `${who} render: ${r1.err}`);
      assert.match(r1.err, /disk is full \(ENOSPC\); nothing was replaced|No space left on device/, `${who} render: ${r1.err}`);
      const r2 = cli(['align', set, '--grid', '0:8', '--hfov', '70', '-q', '-o', join(d, 'cameras.json')]);
      assert.equal(r2.code, 1, `${who} align: ${r2.err}`);
      assert.match(r2.err, /disk is full \(ENOSPC\); nothing was replaced|No space left on device/, `${who} align: ${r2.err}`);
      assert.equal(readFileSync(join(d, 'pano.jpg'), 'utf8'), 'the old mosaic', who);
      assert.equal(readFileSync(join(d, 'cameras.json'), 'utf8'), '{"old": true}', who);
      assert.deepEqual(readdirSync(d).sort(), ['cameras.json', 'filler', 'pano.jpg'], `${who}: a temporary file was left behind`);
    }
    console.log(`# a full disk: ${clis.map(([w]) => w).join(' and ')}: both writes refused in words, the old files whole, nothing left behind`);
  } finally {
    spawnSync('umount', [d]);
  }
});

test('3: kill -9 during the write leaves the old file or the whole new one, and the next write removes the leftover', { timeout: 300_000 }, async () => {
  const d = fresh('kill');
  const out = join(d, 'pano.png');
  const old = Buffer.from('the old mosaic');
  let midWrite = 0;
  for (let attempt = 0; attempt < 4 && midWrite < 1; attempt++) {
    writeFileSync(out, old);
    // The render ends; the moment anything under this folder changes, the writer is killed.
    const child = spawn('node', [CLI, 'render', cams, set, '--width', '4096', '-o', out], { stdio: 'ignore' });
    // 'change': a file's contents or mode (the probe before the work is only created and removed).
    const watcher = watch(d, (type) => type === 'change' && child.kill('SIGKILL'));
    await new Promise((res) => child.once('exit', res));
    watcher.close();
    const now = readFileSync(out);
    assert.ok(now.equals(old) || wholePng(now), `attempt ${attempt}: ${out} is neither the old file nor a whole PNG (${now.length} bytes)`);
    const left = readdirSync(d).filter((f) => f !== 'pano.png');
    if (now.equals(old) && left.length) midWrite++;
    console.log(`kill attempt ${attempt}: ${now.equals(old) ? 'old file kept' : 'new file whole'}, left over: ${left.join(', ') || 'nothing'}`);
  }
  assert.ok(midWrite >= 1, 'no kill landed during the write in 4 attempts (the test did not test)');
  // The leftover is ours, of a process that is gone: the next write to the name removes it.
  await lib.writeOutput(out, 'new');
  assert.deepEqual(readdirSync(d), ['pano.png']);
  assert.equal(readFileSync(out, 'utf8'), 'new');
});

test('12 (CLI): Ctrl-C during the Node CLI\'s render ends it at once, and nothing is written', { timeout: 120_000 }, async () => {
  const d = fresh('sigint');
  const out = join(d, 'pano.png');
  const child = spawn('node', [CLI, 'render', cams, set, '--width', '8192', '-o', out], { stdio: ['ignore', 'ignore', 'pipe'] });
  let err = '';
  child.stderr.on('data', (b) => (err += b));
  const t0 = performance.now();
  setTimeout(() => child.kill('SIGINT'), 1500);
  const [code, signal] = await new Promise((res) => child.once('exit', (c, s) => res([c, s])));
  const s = (performance.now() - t0) / 1000;
  console.log(`Ctrl-C at 1.5 s: ended at ${s.toFixed(2)} s (${signal ?? `exit ${code}`})`);
  // Killed by the signal (during the render), or cancelled in words (before it).
  assert.ok(signal === 'SIGINT' || (code === 1 && /cancelled/.test(err)), `exit ${code} ${signal}: ${err}`);
  assert.ok(s < 4.5, `it went on for ${s} s after Ctrl-C at 1.5 s`);
  assert.deepEqual(readdirSync(d), [], 'something was written');
});

test('3: the writer replaces a regular file whole and keeps its permissions', async () => {
  const d = fresh('replace');
  const out = join(d, 'c.json');
  writeFileSync(out, 'old');
  chmodSync(out, 0o640);
  await lib.writeOutput(out, 'new');
  assert.equal(readFileSync(out, 'utf8'), 'new');
  assert.equal(statSync(out).mode & 0o777, 0o640);
  assert.deepEqual(readdirSync(d), ['c.json']);
});

// ---- item 4: the reader ----

test('4: names a cameras.json gives stay inside the images folder, checked on the text before anything is opened', async () => {
  // No such folder: the escape is refused on the name alone, not by a failed open.
  for (const name of ['../../../../proc/self/environ', '/etc/passwd', 'a/../../b.png', '..\\x.png', 'C:\\x.png', 'x\0.png', '']) {
    await assert.rejects(lib.readPhotos([set], [name]), /leaves the images folder|absolute path|NUL|is empty/, name);
    assert.throws(() => files.pathInside('/nonexistent/folder', name), /The cameras name a photo/, name);
  }
  // A link inside the folder to a file outside it is followed, as natively (a folder of links
  // into a photo library is the photographer's own); what it reaches must be a regular file.
  const d = fresh('links');
  writeFileSync(join(work, 'outside.png'), readFileSync(join(set, sample.images[0].name)));
  symlinkSync(join(work, 'outside.png'), join(d, 'in.png'));
  const [linked] = await lib.readPhotos([d], ['in.png']);
  assert.ok(Buffer.from(linked.data).equals(readFileSync(join(work, 'outside.png'))), 'the linked photo was not read whole');
  // Names below the folder are fine.
  mkdirSync(join(d, 'sub'));
  writeFileSync(join(d, 'sub', 'a.png'), 'x');
  assert.equal((await lib.readPhotos([d], ['sub/a.png', './sub/a.png']))[0].data.length, 1);
});

test('4: property: whatever pathInside returns is inside the folder, and it refuses what the native rule refuses', () => {
  // A seeded generator (no dependency): names made of '..', '.', '', 'a', 'b.png', separators, a drive.
  let seed = 12345;
  const rand = (n) => ((seed = (seed * 1103515245 + 12345) % 2 ** 31) % n);
  const parts = ['..', '.', '', 'a', 'b.png', '...', '..a', 'C:', ' '];
  const seps = ['/', '\\', '//'];
  const dir = '/srv/photos/set';
  let kept = 0;
  for (let i = 0; i < 5000; i++) {
    let name = rand(6) === 0 ? seps[rand(3)] : '';
    const k = 1 + rand(5);
    for (let j = 0; j < k; j++) name += (j ? seps[rand(3)] : '') + parts[rand(parts.length)];
    let p = null;
    try {
      p = files.pathInside(dir, name);
    } catch (e) {
      assert.match(e.message, /The cameras name a photo/);
    }
    const native = files.nameEscapes(name);
    if (p !== null) {
      kept++;
      assert.ok(files.isInside(dir, p), `${JSON.stringify(name)} → ${p}`);
      assert.equal(native, null, `${JSON.stringify(name)} kept but the native rule refuses it: ${native}`);
    } else {
      assert.notEqual(native, null, `${JSON.stringify(name)} refused though the native rule keeps it`);
    }
  }
  assert.ok(kept > 500, `only ${kept} names kept: the generator is too one-sided`);
});

test('4: a FIFO, a link to /dev/zero or a folder among the photos is refused at once, never read', { timeout: 60_000 }, async () => {
  const d = fresh('fifo');
  for (const im of sample.images.slice(0, 2)) writeFileSync(join(d, im.name), readFileSync(join(set, im.name)));
  mkfifo(join(d, 'pipe.png'));
  symlinkSync('/dev/zero', join(d, 'zero.png'));
  const t0 = performance.now();
  await assert.rejects(lib.readPhotos([join(d, 'pipe.png')]), /it is a FIFO \(named pipe\), not a regular file/);
  await assert.rejects(lib.readPhotos([join(d, sample.images[0].name), join(d, 'zero.png')]), /zero\.png.*it is a device, not a regular file/);
  await assert.rejects(lib.readPhotos([d]), /pipe\.png.*FIFO|zero\.png.*device/);
  await assert.rejects(lib.readPhotos([d], ['pipe.png']), /FIFO/);
  await assert.rejects(lib.readPhotos([set, d]), /is a folder, not a regular file/);
  assert.ok(performance.now() - t0 < 5000, 'the refusals took seconds: something was read');
  // The CLI: a FIFO named by the cameras.
  const c = JSON.parse(sample.truth);
  c.images[1].name = 'pipe.png';
  writeFileSync(join(d, 'c.json'), JSON.stringify(c));
  const r = run(['render', join(d, 'c.json'), d, '-o', join(d, 'p.png')], { timeout: 20_000 });
  assert.equal(r.code, 1, `${r.signal ?? ''} ${r.err}`);
  assert.match(r.err, /pipe\.png.*FIFO/);
});

test('4: the native size caps: a cameras.json over 64 MiB, a photo over 1 GiB, refused before reading', { timeout: 60_000 }, async () => {
  const d = fresh('caps');
  const big = join(d, 'big.json');
  writeFileSync(big, '{"images": []}');
  truncateSync(big, files.MAX_CAMERAS_BYTES + 1); // sparse: nothing is written
  const r = run(['render', big, set, '-o', join(d, 'p.png')]);
  assert.equal(r.code, 1, r.err);
  assert.match(r.err, /big\.json.*the file is 67108865 bytes; at most 67108864 are read/);
  const photo = join(d, 'huge.png');
  writeFileSync(photo, '');
  truncateSync(photo, files.MAX_PHOTO_BYTES + 1);
  const t0 = performance.now();
  await assert.rejects(lib.readPhotos([photo, join(set, sample.images[0].name)]), /huge\.png.*the file is 1073741825 bytes; at most 1073741824 are read/);
  assert.ok(performance.now() - t0 < 2000, 'the 1 GiB photo was read before it was refused');
});

// ---- item 9: every check before the work ----

test('9: the Node CLI checks its outputs before aligning: extension, a folder that cannot be made, a read-only folder', { timeout: 120_000 }, () => {
  const d = fresh('early');
  for (let [args, re] of [
    [['stitch', set, '--init', cams, '-o', join(d, 'out.bmp')], /out\.bmp' must end in \.png or \.jpg/],
    [['render', cams, set, '-o', join(d, 'out.bmp')], /out\.bmp' must end in \.png or \.jpg/],
    [['align', set, '--init', cams, '-o', '/proc/nope/c.json'], /Could not write .*\/proc\/nope\/c\.json/],
    [['stitch', set, '--init', cams, '--cameras-out', '/proc/nope/c.json', '-o', join(d, 'p.jpg')], /Could not write .*\/proc\/nope\/c\.json/],
    [['stitch', set, '--init', cams, '--projection', 'cubemap', '-o', join(d, 'cube.png')], null],
  ]) {
    const code = args.at(-1).endsWith('.bmp') ? 2 : 1;
    if (re === null) {
      // The cube's faces are checked too: a folder where a face goes.
      mkdirSync(join(d, 'cube_up.png'));
      re = /cube_up\.png.*it is a folder/;
    }
    const r = run(args);
    assert.equal(r.code, code, `${args.join(' ')}: ${r.err}`);
    assert.match(r.err, re, r.err);
    assert.doesNotMatch(r.err, /aligned|rendered/, `${args.join(' ')}: checked only after the work`);
  }
  // A read-only folder (as root, whom permissions do not stop, the CLI runs as nobody).
  const ro = fresh('readonly');
  chmodSync(ro, 0o555);
  const asNobody = process.getuid?.() === 0 ? { uid: 65534, gid: 65534 } : {};
  // (a checkout nobody cannot read, e.g. a clone under a 0700 mktemp folder: this case cannot run)
  if (asNobody.uid && /MODULE_NOT_FOUND|EACCES/.test(run(['--help'], asNobody).err)) {
    console.log('# read-only folder case not run: the checkout is not readable by nobody');
    return;
  }
  const r = run(['align', set, '--init', cams, '-o', join(ro, 'c.json')], asNobody);
  assert.equal(r.code, 1, r.err);
  assert.match(r.err, /Could not write .*readonly\/c\.json.*permission denied/, r.err);
  assert.doesNotMatch(r.err, /aligned/);
});

// ---- item 12: the library's render, types and lifetime ----

test('12: render({signal}) stops when aborted, and renders what render() does when not', { timeout: 300_000 }, async () => {
  const job = await lib.align(pixels, { init: sample.truth, options: { max_iterations: 2 } });
  try {
    const plain = await job.render({ width: 512 });
    const threaded = await job.render({ width: 512, signal: new AbortController().signal });
    assert.equal(threaded.width, plain.width);
    assert.ok(Buffer.from(threaded.rgba).equals(Buffer.from(plain.rgba)), 'the render with a signal differs from the one without');
    let t0 = performance.now();
    await job.render({ width: 4096 });
    const full = performance.now() - t0;
    const ac = new AbortController();
    setTimeout(() => ac.abort(), 200);
    t0 = performance.now();
    await assert.rejects(job.render({ width: 4096, signal: ac.signal }), (e) => e.name === 'AbortError');
    const stopped = performance.now() - t0;
    console.log(`render 4096 wide: ${full.toFixed(0)} ms; aborted at 200 ms, rejected at ${stopped.toFixed(0)} ms`);
    assert.ok(stopped < 200 + 500 && stopped < full, `the aborted render ran on (${stopped} ms; a whole one takes ${full} ms)`);
    // Aborted before the call.
    await assert.rejects(job.render({ width: 512, signal: AbortSignal.abort() }), (e) => e.name === 'AbortError');
  } finally {
    job.close();
  }
});

test('12: options of the wrong type are errors naming the option', async () => {
  const cases = [
    [{ grid: '0:8', hfov: 70, signal: 'yes' }, /signal must be an AbortSignal.*not the text "yes"/],
    [[3], /The options must be an object.*not a list/],
    [{ grid: '0:8', hfov: '70' }, /hfov must be a number of degrees, not the text "70"/],
    [{ init: sample.truth, options: [1, 2] }, /options must be an object .*not a list/],
    [{ init: sample.truth, onProgress: 'log' }, /onProgress must be a function/],
    [{ init: sample.truth, hfv: 70 }, /Unknown option “hfv”/],
  ];
  for (const [o, re] of cases) await assert.rejects(lib.align(pixels, o), re, JSON.stringify(o));
  const job = await lib.align(pixels, { init: sample.truth, options: { max_iterations: 1 } });
  try {
    await assert.rejects(job.render({ width: '512' }), /width must be a number of pixels, 'auto' or 'native', not the text "512"/);
    await assert.rejects(job.render({ width: 512, signal: {} }), /signal must be an AbortSignal/);
    await assert.rejects(job.render({ width: 512, yaw: '10' }), /yaw must be a number of degrees/);
    await assert.rejects(job.render([512]), /The render settings must be an object/);
  } finally {
    job.close();
  }
  // The wasm Mosaic itself: a list is not options.
  const m = new w.Mosaic();
  assert.throws(() => m.setOptions([1, 2]), /give the options as an object/);
  m.free();
});

test('12: after close(), the alignment says so instead of "null pointer passed to rust"', async () => {
  const job = await lib.align(pixels, { init: sample.truth, options: { max_iterations: 1 } });
  job.close();
  job.close(); // twice is harmless
  await assert.rejects(job.render({ width: 512 }), /render: this alignment was closed \(close\(\) frees it\); align the photos again/);
  await assert.rejects(job.disagreement(64), /disagreement: this alignment was closed/);
  await assert.rejects(job.seams(64), /seams: this alignment was closed/);
});

// ---- item 13: messages that mislead ----

test('13: NaN named as NaN with its option, "an array" not "a object", a folder given to align()', async () => {
  await assert.rejects(lib.align(pixels, { grid: '0:8', hfov: NaN }), /hfov is NaN: give a finite number/);
  await assert.rejects(lib.align(pixels, { init: sample.truth, options: { band_pass: { sigma_fine: NaN } } }), /options\.band_pass\.sigma_fine is NaN: give a finite number/);
  await assert.rejects(lib.align(pixels, { init: sample.truth, options: { tolerance: Infinity } }), /options\.tolerance is Infinity/);
  const m = new w.Mosaic();
  assert.throws(() => m.setAutomatic([]), (e) => /an array/.test(e.message) && !/a object/.test(e.message));
  m.free();
  await assert.rejects(lib.align('shots/'), /“shots\/” is a name, not the photos.*readPhotos\("shots\/"\)/);
});

// ---- follow-ups: the width's limit, links into a library, a freed Mosaic ----

test('13: a render width beyond its limit names the limit that applies and what to do', { timeout: 120_000 }, async () => {
  const job = await lib.align(pixels, { init: sample.truth, options: { max_iterations: 1 } });
  try {
    // A whole mosaic (the covered part too): 32768, and the way to a wider one.
    await assert.rejects(job.render({ width: 2_000_000 }), /output width 2000000: a whole mosaic is at most 32768 pixels wide.*region: \[x, y, w, h\]/);
    await assert.rejects(job.render({ width: 40_000, covered: true }), /output width 40000: a whole mosaic is at most 32768 pixels wide/);
    // A window: the mosaic it is cut from may be up to 1048576 wide.
    await assert.rejects(job.render({ width: 2_000_000, region: [0, 0, 64, 64] }), /output width 2000000 must be an even number of pixels from 16 to 1048576/);
    const win = await job.render({ width: 40_000, region: [20_000, 9_000, 64, 48] });
    assert.deepEqual([win.width, win.height], [64, 48]);
  } finally {
    job.close();
  }
  // The raw wasm check, as the Node CLI calls it (the command line's words).
  assert.throws(() => w.checkRenderSettings({ width: 2_000_000 }, true), /at most 32768 pixels wide.*--region X,Y,W,H/);
  assert.throws(() => w.checkRenderSettings({ projection: 'fisheye' }), /fisheye/);
  w.checkRenderSettings({ width: 40_000, region: [0, 0, 8, 8] }, true);
});

test('13: the Node CLI refuses a width beyond its limit before the alignment', { timeout: 120_000 }, () => {
  const d = fresh('widecli');
  const r = run(['stitch', set, '--init', cams, '--width', '2000000', '-o', join(d, 'w.png')]);
  assert.equal(r.code, 1, r.err);
  assert.match(r.err, /output width 2000000: a whole mosaic is at most 32768 pixels wide.*--region X,Y,W,H/);
  assert.doesNotMatch(r.err, /from 16 to 1048576/);
  assert.ok(r.s < 10, `refused after ${r.s.toFixed(1)} s: the alignment ran first`);
  assert.deepEqual(readdirSync(d), []);
});

test('4: a folder of links into a photo library renders through the Node CLI as natively', { timeout: 120_000 }, () => {
  const d = fresh('linkfolder');
  for (const im of sample.images) symlinkSync(join(set, im.name), join(d, im.name));
  const out = join(work, 'linked.png');
  const r = run(['render', cams, d, '--width', '64', '-o', out]);
  assert.equal(r.code, 0, r.err);
  assert.ok(wholePng(readFileSync(out)));
});

test('12: a raw wasm Mosaic used after free() says so and what to do', () => {
  const m = new w.Mosaic();
  m.free();
  assert.throws(() => m.step(), /Mosaic\.step: this Mosaic was freed \(free\(\) releases it\); make a new Mosaic/);
  assert.throws(() => m.camerasJson(), /Mosaic\.camerasJson: this Mosaic was freed/);
  assert.throws(() => m.done, /Mosaic\.done: this Mosaic was freed/);
  m.free(); // twice is harmless
});
