// End-to-end test of the page in real headless Chromium (Debian's /usr/bin/chromium, driven by
// playwright-core; no browser download). Serves www/ + pkg/ on 127.0.0.1, uploads real PNG files
// made by the native CLI's `synth`, stitches, checks the rotations against truth.json
// (gauge-invariant: relative rotations R_j R_iᵀ), checks the viewer is not blank, saves
// docs/screenshot.png, checks the plain-words errors, and asserts no request left 127.0.0.1.
// Then what a new user meets: offline after one visit (the service worker; the issue's
// acceptance: load, go offline, reload, "Try the sample", stitch with the default workers), an
// update offered and taken, file://, a 390-px phone screen, duplicate photos, "1 photo", the
// grid summary's gaps, the field of view found, the result in view, the cropped flat preview,
// the beforeunload prompt, errors without the stitcher's jargon; the live preview, before/after,
// the disagreement overlay and the verdict box.
//
//   node --test tests/e2e/           (needs pkg/: npm run build)
// Env: SPHEREMOSAIC_E2E_DATA=DIR  use an existing synth folder (img_*.png, truth.json) instead of
//      generating one; SPHEREMOSAIC_E2E_GRID / _HFOV describe it (default "0:8", 70);
//      SPHEREMOSAIC_E2E_HFOV_GUESS  the field of view typed into the page (default 0.96 × HFOV);
//      SPHEREMOSAIC_E2E_MAX_DEG  rotation RMS bound in degrees (default 0.05);
//      CHROMIUM=/path            browser binary (default /usr/bin/chromium).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, readdirSync, readFileSync, writeFileSync, mkdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { startServer } from '../../scripts/serve.mjs';
import { CHROMIUM_ARGS, jpegWithExif, rotationRms } from './lib.mjs';

const ROOT = resolve(fileURLToPath(new URL('../..', import.meta.url)));
const GRID = process.env.SPHEREMOSAIC_E2E_GRID || '0:8';
const HFOV = Number(process.env.SPHEREMOSAIC_E2E_HFOV || 70);
// What the "user" types into the field-of-view box: a rough guess, 4 % off the truth.
const HFOV_GUESS = Number(process.env.SPHEREMOSAIC_E2E_HFOV_GUESS || (HFOV * 0.96).toFixed(1));
const MAX_DEG = Number(process.env.SPHEREMOSAIC_E2E_MAX_DEG || 0.05);
const TIMEOUT = Number(process.env.SPHEREMOSAIC_E2E_TIMEOUT_MS || 600_000);

let server, browser, origin, dataDir, work;
const requests = [];
const outside = []; // requests to anything but the test server (blocked and recorded)
const cspViolations = []; // console reports of anything the page's CSP refused

function makeData() {
  if (process.env.SPHEREMOSAIC_E2E_DATA) return resolve(process.env.SPHEREMOSAIC_E2E_DATA);
  const dir = join(work, 'set');
  const args = ['run', '--release', '--quiet', '--', 'synth', dir, '--grid', GRID, '--hfov', String(HFOV),
    '--width', '320', '--height', '240', '--roll-jitter', '2', '--seed', '5'];
  const r = spawnSync('cargo', args, { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] });
  assert.equal(r.status, 0, `cargo ${args.join(' ')} failed`);
  return dir;
}

/** The JPEG carries GPano XMP describing its crop of the full sphere (checked by exiftool too, if installed). */
function checkGpano(path) {
  const text = readFileSync(path).toString('latin1');
  assert.match(text, /<GPano:ProjectionType>equirectangular<\/GPano:ProjectionType>/);
  const num = (k) => Number(text.match(new RegExp(`<GPano:${k}>(\\d+)<`))[1]);
  const full = num('FullPanoWidthPixels');
  assert.equal(num('FullPanoHeightPixels'), full / 2);
  assert.ok(num('CroppedAreaImageWidthPixels') <= full && num('CroppedAreaImageHeightPixels') < full / 2);
  assert.ok(num('CroppedAreaTopPixels') > 0, 'a one-row set covers a band: the crop starts below the top');
  const r = spawnSync('exiftool', ['-j', '-XMP-GPano:all', '-ImageWidth', '-ImageHeight', path], { encoding: 'utf8' });
  if (r.status === 0) {
    const [e] = JSON.parse(r.stdout);
    assert.equal(e.ProjectionType, 'equirectangular');
    assert.equal(e.CroppedAreaImageWidthPixels, e.ImageWidth);
    assert.equal(e.CroppedAreaImageHeightPixels, e.ImageHeight);
    assert.equal(e.FullPanoWidthPixels, full);
  }
}

const pngs = () => readdirSync(dataDir).filter((f) => /^img_.*\.png$/.test(f)).sort().map((f) => join(dataDir, f));

before(async () => {
  assert.ok(existsSync(join(ROOT, 'pkg', 'spheremosaic_bg.wasm')), 'pkg/ is missing: run `npm run build` first');
  work = mkdtempSync(join(tmpdir(), 'spheremosaic-e2e-'));
  dataDir = makeData();
  server = await startServer(0);
  origin = `http://127.0.0.1:${server.address().port}`;
  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: CHROMIUM_ARGS,
  });
});

after(async () => {
  await browser?.close();
  await new Promise((r) => (server ? server.close(r) : r()));
});

async function openPage(initScript, viewport = { width: 1280, height: 900 }) {
  const context = await browser.newContext({ viewport, deviceScaleFactor: 1 });
  if (initScript) await context.addInitScript(initScript);
  await context.route((url) => !url.href.startsWith(`${origin}/`), (route) => {
    outside.push(route.request().url());
    return route.abort();
  });
  const page = await context.newPage();
  page.on('request', (r) => requests.push(r.url()));
  page.on('console', (m) => {
    if (/Content.Security.Policy/i.test(m.text())) cspViolations.push(m.text());
    if (m.type() === 'error' || process.env.SPHEREMOSAIC_E2E_VERBOSE) console.log(`[page ${m.type()}] ${m.text()}`);
  });
  page.on('pageerror', (e) => console.log(`[page error] ${e.message}`));
  const t0 = Date.now();
  await page.goto(`${origin}/`, { waitUntil: 'load' });
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
  const loadMs = Date.now() - t0;
  return { context, page, loadMs };
}

test('stitches uploaded PNGs in the page and matches the truth', { timeout: TIMEOUT }, async () => {
  const { context, page, loadMs } = await openPage();
  const files = pngs();
  const truth = JSON.parse(readFileSync(join(dataDir, 'truth.json'), 'utf8'));
  assert.equal(files.length, truth.images.length);
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'idle');

  await page.setInputFiles('#files', files);
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), files.map((f) => f.split('/').pop()));

  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [GRID, HFOV_GUESS]);
  // Options → Workers: 2, so the split over Web Workers is what this test stitches with.
  await page.evaluate(() => { document.getElementById('workers').value = '2'; });
  const t0 = Date.now();
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const stitchMs = Date.now() - t0;
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'done');
  const result = await page.evaluate(() => window.spheremosaic.result);
  assert.deepEqual(result, cams);
  assert.equal(cams.images.length, truth.images.length);

  const err = rotationRms(cams, truth);
  const fTrue = truth.intrinsics.f, fEst = cams.intrinsics.f;
  const timings = await page.evaluate(() => window.spheremosaic.timings);
  const figures = {
    images: files.length, grid: GRID, load_ms: loadMs, stitch_ms: stitchMs, ...timings,
    rot_rms_deg: err.rms, rot_max_deg: err.max, focal_rel_err: Math.abs(fEst - fTrue) / fTrue,
    renderer: await page.evaluate(() => document.getElementById('viewer').dataset.renderer),
  };
  console.log(`e2e figures: ${JSON.stringify(figures)}`);
  writeFileSync(join(work, 'figures.json'), JSON.stringify(figures, null, 2));
  assert.ok(err.rms < MAX_DEG, `rotation RMS ${err.rms}° ≥ ${MAX_DEG}°`);
  // The split needs the page cross-origin isolated (the server sends COOP/COEP).
  assert.equal(await page.evaluate(() => self.crossOriginIsolated), true, 'page not cross-origin isolated');
  assert.equal(timings.workers, 2, 'workers used');

  // The field of view found is shown (across the longer side, as given), next to the one given.
  const info = await page.textContent('#result-info');
  const found = Number(info.match(/Field of view found: ([\d.]+)° across the longer side \(f = [\d.]+ px; you gave ([\d.]+)°\)/)?.[1]);
  assert.ok(Math.abs(found - HFOV) < 0.5, `field of view shown: ${info}`);
  // The result is scrolled into view.
  await page.waitForFunction(() => {
    const r = document.getElementById('result-section').getBoundingClientRect();
    return r.top > -2 && r.top < 40;
  }, null, { timeout: 10_000 });
  // The flat preview shows the covered band, not the whole sphere: one row of 240-px-high photos
  // at 70° covers about a third of the sphere's height.
  const flat = await page.evaluate(() => {
    const c = document.getElementById('flat');
    return { w: c.width, h: c.height, crop: c.dataset.crop.split(',').map(Number) };
  });
  assert.ok(flat.crop[1] > 0 && flat.w / flat.h > 2.5, `flat preview not cropped: ${JSON.stringify(flat)}`);

  // the viewer shows something: luminance varies across the canvas
  const spread = await page.evaluate(() => {
    const v = document.getElementById('viewer');
    const c = document.createElement('canvas');
    c.width = v.width;
    c.height = v.height;
    const ctx = c.getContext('2d');
    ctx.drawImage(v, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let s = 0, s2 = 0, n = 0;
    for (let i = 0; i < d.length; i += 16) {
      const y = 0.2126 * d[i] + 0.7152 * d[i + 1] + 0.0722 * d[i + 2];
      s += y; s2 += y * y; n++;
    }
    const m = s / n;
    return { mean: m, std: Math.sqrt(Math.max(0, s2 / n - m * m)) };
  });
  assert.ok(spread.std > 8 && spread.mean > 10, `viewer looks blank: ${JSON.stringify(spread)}`);

  // downloads: cameras.json at once, the images encoded on click
  for (const [id, name, magic] of [['dl-json', 'cameras.json', '{'], ['dl-png', 'spheremosaic.png', '\x89PNG'], ['dl-jpeg', 'spheremosaic.jpg', '\xff\xd8\xff']]) {
    const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 60_000 }), page.click(`#${id}`)]);
    assert.equal(dl.suggestedFilename(), name);
    if (process.env.SPHEREMOSAIC_E2E_VERBOSE) console.log(`download ${name} at ${Date.now()}`);
    const path = join(work, name);
    await dl.saveAs(path);
    assert.equal(readFileSync(path).subarray(0, magic.length).toString('latin1'), magic, name);
    if (name === 'spheremosaic.jpg') checkGpano(path);
    if (name === 'cameras.json') assert.deepEqual(JSON.parse(readFileSync(path, 'utf8')).images.map((i) => i.q), cams.images.map((i) => i.q));
  }

  // drag to look around and wheel to zoom both change the view; then save the screenshot
  const signature = () => page.evaluate(() => {
    const v = document.getElementById('viewer');
    const c = document.createElement('canvas');
    c.width = 64;
    c.height = 36;
    const ctx = c.getContext('2d');
    ctx.drawImage(v, 0, 0, 64, 36);
    return Array.from(ctx.getImageData(0, 0, 64, 36).data.filter((_, i) => i % 4 === 1));
  });
  const differs = (a, b) => a.reduce((s, x, i) => s + Math.abs(x - b[i]), 0) / a.length > 2;
  await page.locator('#viewer').scrollIntoViewIfNeeded();
  const box = await page.locator('#viewer').boundingBox();
  const s0 = await signature();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 - 120, box.y + box.height / 2 + 40, { steps: 5 });
  await page.mouse.up();
  await page.waitForTimeout(100);
  const s1 = await signature();
  assert.ok(differs(s0, s1), 'dragging did not move the view');
  await page.mouse.wheel(0, 300);
  await page.waitForTimeout(100);
  assert.ok(differs(s1, await signature()), 'the wheel did not zoom');
  await page.mouse.wheel(0, -300);
  await page.waitForTimeout(100);
  // The README's screenshot only on request, so a test run leaves the working tree clean.
  const shot = process.env.SPHEREMOSAIC_E2E_SCREENSHOT ? join(ROOT, 'docs', 'screenshot.png') : join(work, 'screenshot.png');
  mkdirSync(dirname(shot), { recursive: true });
  await page.screenshot({ path: shot, fullPage: true });
  await context.close();
});

test('Automatic is the default: shuffled photos, one portrait, a stranger, no grid, no field of view, two workers → done, the field of view found and the stranger named', { timeout: TIMEOUT }, async () => {
  // `synth --cells` (corners everywhere; the smooth procedural scene has too few for the
  // placement to link every pair) under names that hide the capture order (the page sorts by
  // name); photo 3 taken in portrait by the same camera; a photo of another scene and size. The
  // split over two workers starts every replica from the one placement.
  const synth = (dir, ...a) => {
    const args = ['run', '--release', '--quiet', '--', 'synth', join(work, dir), '--cells', '--roll-jitter', '2', ...a];
    assert.equal(spawnSync('cargo', args, { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] }).status, 0);
    return join(work, dir);
  };
  const cells = synth('cells', '--grid', '0:8', '--hfov', '70', '--width', '320', '--height', '240', '--seed', '5');
  const truth = JSON.parse(readFileSync(join(cells, 'truth.json'), 'utf8'));
  // the same lens upright: the field of view across the (now shorter) width at the same f
  const hfovPortrait = (2 * Math.atan(120 / truth.intrinsics.f) * 180) / Math.PI;
  const portrait = synth('cells-portrait', '--grid', '0:8', '--hfov', String(hfovPortrait), '--width', '240', '--height', '320', '--seed', '5');
  const stranger = synth('stranger', '--grid', '0:1', '--hfov', '60', '--width', '200', '--height', '150', '--seed', '777');
  const dir = join(work, 'shuffled');
  mkdirSync(dir, { recursive: true });
  const order = [5, 2, 7, 0, 3, 6, 1, 4];
  const renamed = new Map();
  order.forEach((i, k) => {
    const name = `shot-${String.fromCharCode(97 + k)}.png`;
    writeFileSync(join(dir, name), readFileSync(join(i === 3 ? portrait : cells, truth.images[i].name)));
    renamed.set(truth.images[i].name, name);
  });
  writeFileSync(join(dir, 'stranger.png'), readFileSync(join(stranger, 'img_000.png')));
  const truthRenamed = { ...truth, images: truth.images.map((im) => ({ ...im, name: renamed.get(im.name) })) };
  const { context, page } = await openPage();
  assert.equal(await page.evaluate(() => window.spheremosaic.start), 'automatic');
  assert.ok(await page.isHidden('#grid-details'), 'the grid editor is hidden in automatic mode');
  await page.setInputFiles('#files', [...renamed.values(), 'stranger.png'].map((n) => join(dir, n)));
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(() => {
    document.getElementById('workers').value = '2';
    window.statusLines = [];
    const s = document.getElementById('status');
    new MutationObserver(() => window.statusLines.push(s.textContent)).observe(s, { childList: true, characterData: true, subtree: true });
  });
  const t0 = Date.now();
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const ms = Date.now() - t0;
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'done');
  assert.ok(cams.placement, 'cameras.json carries the placement');
  const out = cams.images.filter((im) => im.placed === false).map((im) => im.name);
  assert.deepEqual(out, ['stranger.png'], `only the stranger left out (placement ${JSON.stringify(cams.placement)})`);
  assert.deepEqual([cams.images.find((im) => im.name === renamed.get(truth.images[3].name)).width, cams.images.find((im) => im.name === 'stranger.png').width], [240, 200]);
  const lines = await page.evaluate(() => window.statusLines);
  for (const re of [/placing the photos: finding details in photo \d+ of 9/, /placing the photos: matching/, /placed 8 of 9 photos/]) {
    assert.ok(lines.some((l) => re.test(l)), `no status line ${re}: ${lines.slice(0, 12).join(' | ')}`);
  }
  const err = rotationRms(cams, truthRenamed);
  const fErr = Math.abs(cams.intrinsics.f / truth.intrinsics.f - 1);
  const info = await page.textContent('#result-info');
  console.log(`e2e automatic (2 workers): ${ms} ms, rot RMS ${err.rms.toFixed(5)}°, f error ${(100 * fErr).toFixed(3)} %; ${info}`);
  assert.ok(err.rms < MAX_DEG && fErr < 0.005, `rotation RMS ${err.rms}°, f error ${fErr}`);
  const want = (2 * Math.atan(Math.max(cams.images[0].width, cams.images[0].height) / 2 / cams.intrinsics.f) * 180) / Math.PI;
  assert.match(info, new RegExp(`Field of view found: ${want.toFixed(1)}° across the longer side`));
  assert.doesNotMatch(info, /you gave/);
  assert.match(info, /Placed automatically: 8 of 9 photos, \d+ overlapping pairs \(field of view found from the photos\)\. Left out of the mosaic: “stranger\.png” \(it overlaps none of the other photos/);
  // A stranger rightly left out is a note on a good panorama, not a warning (issue 31): no
  // internal counts in the words (they are behind "why"), no advice for controls Automatic hides.
  assert.equal(cams.verdict.status, 'good', JSON.stringify(cams.verdict));
  assert.equal(await page.getAttribute('#verdict', 'data-status'), 'good');
  const note = await page.evaluate(() => {
    const p = document.querySelector('#verdict .verdict-note');
    const why = p?.querySelector('details');
    return p && { words: p.firstChild.textContent, why: why?.textContent ?? '' };
  });
  assert.ok(note, 'no note about the stranger');
  assert.match(note.words, /^stranger\.png does not belong to this panorama and was left out/);
  assert.doesNotMatch(note.words, /\d|grid accuracy|order/i);
  assert.match(note.why, /stranger\.png: /);
  assert.doesNotMatch(await page.textContent('#verdict'), /may be wrong|Grid accuracy/);
  await context.close();
});

test('"rough" grid accuracy stitches from a field of view 20 % off', { timeout: TIMEOUT }, async () => {
  // 20 % is beyond the plain alignment's basin (~5 %): the option's coarse search must do it.
  const { context, page } = await openPage();
  await page.setInputFiles('#files', pngs());
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [GRID, HFOV * 0.8]);
  await page.selectOption('#grid-accuracy', '10');
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const truth = JSON.parse(readFileSync(join(dataDir, 'truth.json'), 'utf8'));
  const err = rotationRms(cams, truth);
  const fErr = Math.abs(cams.intrinsics.f / truth.intrinsics.f - 1);
  console.log(`e2e rough grid: rot RMS ${err.rms}°, focal error ${(100 * fErr).toFixed(3)} %`);
  assert.ok(err.rms < MAX_DEG, `rotation RMS ${err.rms}° ≥ ${MAX_DEG}°`);
  assert.ok(fErr < 0.005, `focal error ${fErr}`);
  await context.close();
});

test('a partial pan: the viewer opens framed on the photos, not on the empty sphere', { timeout: TIMEOUT }, async () => {
  // Three neighbours of the full turn cover ~160° of a ±27° band: the view must open looking at
  // them (centre pixel and most of the middle row covered), its yaw/pitch/zoom in #viewer's data-*.
  const { context, page } = await openPage();
  await page.setInputFiles('#files', pngs().slice(3, 6));
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), ['0:3:135:45', HFOV_GUESS]);
  await page.evaluate(() => window.spheremosaic.stitch());
  await page.locator('#viewer').scrollIntoViewIfNeeded();
  await page.waitForTimeout(200);
  const { width, height, view } = await page.evaluate(() => {
    const v = document.getElementById('viewer');
    return { width: v.width, height: v.height, view: { ...v.dataset } };
  });
  const row = (await canvasPixels(page, '#viewer')).slice(Math.floor(height / 2) * width * 4, (Math.floor(height / 2) + 1) * width * 4);
  // the uncovered sphere is a grey checker of 15 and 26 (0.06, 0.10)
  const empty = (i) => row[i] === row[i + 1] && row[i + 1] === row[i + 2] && (Math.abs(row[i] - 15) <= 1 || Math.abs(row[i] - 26) <= 1);
  let covered = 0;
  for (let x = 0; x < width; x++) if (!empty(x * 4)) covered++;
  const seen = { covered: covered / width, centre: !empty(Math.floor(width / 2) * 4), ...view };
  console.log(`e2e partial pan framing: ${JSON.stringify(seen)}`);
  assert.ok(seen.centre && seen.covered > 0.8, `the view is not on the photos: ${JSON.stringify(seen)}`);
  assert.ok(Number(seen.vfov) >= 15 && Number(seen.vfov) <= 90, `zoom ${seen.vfov}`);
  await context.close();
});

test('"each photo its own" focal length gives every photo an f in cameras.json', { timeout: TIMEOUT }, async () => {
  // The set has one true f: each photo's own must come out at it, and the rotations as good.
  const { context, page } = await openPage();
  await page.setInputFiles('#files', pngs());
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [GRID, HFOV_GUESS]);
  // (The choice is under Stitch → Options, closed at first.)
  await page.click('#run-section details > summary');
  await page.selectOption('#focal-mode', 'per-photo');
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const truth = JSON.parse(readFileSync(join(dataDir, 'truth.json'), 'utf8'));
  const err = rotationRms(cams, truth);
  const fErr = cams.images.map((im) => Math.abs(im.f / truth.intrinsics.f - 1));
  console.log(`e2e per-photo focal: rot RMS ${err.rms}°, worst focal error ${(100 * Math.max(...fErr)).toFixed(3)} %`);
  assert.ok(err.rms < MAX_DEG, `rotation RMS ${err.rms}° ≥ ${MAX_DEG}°`);
  assert.ok(fErr.every((e) => e < 0.005), `focal errors ${fErr}`);
  await context.close();
});

test('a fisheye lens chosen under Options reaches the core (cameras.json "lens")', { timeout: TIMEOUT }, async () => {
  // (issue 29) The set is rectilinear, so the fit is not the point: the choice is carried.
  const { context, page } = await openPage();
  await page.setInputFiles('#files', pngs());
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [GRID, HFOV_GUESS]);
  await page.click('#run-section details > summary');
  await page.selectOption('#lens', 'equisolid');
  const cams = await page.evaluate(() => window.spheremosaic.stitch().catch((e) => ({ error: e.message })));
  assert.ok(!cams.error, cams.error);
  assert.equal(cams.intrinsics.lens, 'equisolid');
  await context.close();
});

test('photos aligned smaller than they are: cameras.json in the photos\' own pixels, both ways', { timeout: TIMEOUT }, async () => {
  // Options → Align at most 160 px: the 320×240 photos are aligned at 160×120 (the core is told
  // their own size), yet the cameras the page reports and downloads, and a cameras.json given to
  // setInit, are in the photos' 320×240 pixels, where truth.json is.
  const { context, page } = await openPage();
  const truth = JSON.parse(readFileSync(join(dataDir, 'truth.json'), 'utf8'));
  const { width: W, height: H } = truth.images[0];
  await page.setInputFiles('#files', pngs());
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(() => {
    document.getElementById('align-max').value = '160';
    document.getElementById('workers').value = '2'; // the helper worker reads the cameras.json too
    // every status line, to see the size the photos were aligned at
    window.statusLines = [];
    const s = document.getElementById('status');
    new MutationObserver(() => window.statusLines.push(s.textContent)).observe(s, { childList: true, characterData: true, subtree: true });
  });
  await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [GRID, HFOV_GUESS]);
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const alignedAt = (await page.evaluate(() => window.statusLines)).find((l) => /^aligning/.test(l));
  assert.match(alignedAt, new RegExp(`at ${W / 2}×${H / 2}`), 'the photos were not aligned at half their size');
  const check = (c, what) => {
    const err = rotationRms(c, truth);
    const fErr = Math.abs(c.intrinsics.f / truth.intrinsics.f - 1);
    console.log(`e2e aligned at ${W / 2}×${H / 2}, ${what}: rot RMS ${err.rms}°, f ${c.intrinsics.f} (truth ${truth.intrinsics.f}), cx ${c.intrinsics.cx}, cy ${c.intrinsics.cy}`);
    assert.ok(err.rms < 2 * MAX_DEG, `${what}: rotation RMS ${err.rms}°`);
    assert.ok(fErr < 0.005, `${what}: f ${c.intrinsics.f} is not in the photos' pixels (truth ${truth.intrinsics.f})`);
    assert.ok(Math.abs(c.intrinsics.cx - truth.intrinsics.cx) < 1 && Math.abs(c.intrinsics.cy - truth.intrinsics.cy) < 1, `${what}: principal point (${c.intrinsics.cx}, ${c.intrinsics.cy})`);
    assert.ok(c.images.every((im) => im.width === W && im.height === H), `${what}: image sizes ${c.images.map((im) => `${im.width}×${im.height}`)}`);
  };
  check(cams, 'from the grid');
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 60_000 }), page.click('#dl-json')]);
  const path = join(work, 'cameras-half.json');
  await dl.saveAs(path);
  assert.deepEqual(JSON.parse(readFileSync(path, 'utf8')), cams, 'the downloaded cameras.json is the result');

  // The result back in as the start (in the photos' pixels), each photo its own focal length:
  // the per-photo f come out in the photos' pixels too.
  await page.evaluate((c) => window.spheremosaic.setInit(c), cams);
  await page.click('#run-section details > summary');
  await page.selectOption('#focal-mode', 'per-photo');
  const again = await page.evaluate(() => window.spheremosaic.stitch());
  check(again, 'from its own cameras.json, per-photo f');
  const fErr = again.images.map((im) => Math.abs(im.f / truth.intrinsics.f - 1));
  assert.ok(fErr.every((e) => e < 0.005), `per-photo f ${again.images.map((im) => im.f)}`);
  await context.close();
});

/** A real 320×240 JPEG made by the browser in `page`, with an EXIF segment of `tags` spliced in, as `work/name`. */
async function exifJpeg(page, tags, name) {
  const b64 = await page.evaluate(() => {
    const c = document.createElement('canvas');
    c.width = 320;
    c.height = 240;
    const ctx = c.getContext('2d');
    const g = ctx.createLinearGradient(0, 0, 320, 240);
    g.addColorStop(0, '#246');
    g.addColorStop(1, '#fc8');
    ctx.fillStyle = g;
    ctx.fillRect(0, 0, 320, 240);
    return c.toDataURL('image/jpeg', 0.9).split(',')[1];
  });
  const jpeg = Buffer.from(b64, 'base64');
  const exif = Buffer.from(jpegWithExif(tags));
  const file = join(work, name);
  writeFileSync(file, Buffer.concat([jpeg.subarray(0, 2), exif.subarray(2, exif.length - 2), jpeg.subarray(2)]));
  return file;
}

test('a JPEG with EXIF pre-fills the field of view', { timeout: 60_000 }, async () => {
  const { context, page } = await openPage();
  // 35 mm-equivalent 24 mm
  const file = await exifJpeg(page, [[0xa405, 3, 24]], 'IMG_0001.JPG');
  await page.setInputFiles('#files', [file]);
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  const want = (2 * Math.atan(160 / ((24 * 400) / Math.hypot(36, 24))) * 180) / Math.PI; // 71.6°
  assert.ok(Math.abs(Number(await page.inputValue('#hfov')) - want) < 0.1);
  assert.match(await page.textContent('#hfov-source'), /35 mm-equivalent 24 mm.*IMG_0001\.JPG/);
  await context.close();
});

test('an absurd EXIF focal length is said in words and ignored; the photos load and place themselves without it', { timeout: 60_000 }, async () => {
  const { context, page } = await openPage();
  const cases = [
    // a 35 mm-equivalent of 1 mm (173° across), a 10⁹ mm lens on a 1000 px/cm sensor, orientation 99
    [[[0xa405, 3, 1]], 'IMG_WIDE.JPG', /IMG_WIDE\.JPG: its EXIF 35 mm-equivalent 1 mm gives a field of view of 173\.4° across the photo, which no lens has: that EXIF is ignored/],
    [[[0x920a, 5, [1e9, 1]], [0xa20e, 5, [1000, 1]], [0xa210, 3, 3], [0x0112, 3, 99]], 'IMG_LONG.JPG', /IMG_LONG\.JPG: its EXIF focal length 1000000000 mm \+ sensor size gives a field of view of .*° across the photo, which no lens has/],
  ];
  for (const [tags, name, said] of cases) {
    const file = await exifJpeg(page, tags, name);
    await page.evaluate(() => window.spheremosaic.newSet());
    await page.setInputFiles('#files', [file]);
    await page.waitForFunction(() => document.body.dataset.state === 'ready');
    assert.equal(await page.inputValue('#hfov'), '70', 'the field took the absurd EXIF value');
    assert.match(await page.textContent('#hfov-source'), said);
    assert.match(await page.textContent('#status'), said);
    // The automatic start goes on without the hint.
    assert.match(await page.textContent('#auto-summary'), /the field of view found from the photos \(no EXIF\)/);
  }
  await context.close();
});

test('plain-words errors, and the page stays usable', { timeout: 120_000 }, async () => {
  const { context, page } = await openPage();
  const junk = join(work, 'notes.txt');
  writeFileSync(junk, 'this is not a photo\n');
  await page.setInputFiles('#files', [junk]);
  await page.waitForFunction(() => document.body.dataset.state === 'error', null, { timeout: 30_000 });
  const msg = await page.evaluate(() => window.spheremosaic.error);
  assert.match(msg, /notes\.txt/);
  assert.match(msg, /not an image/);
  assert.equal(await page.isVisible('#error'), true);
  assert.match(await page.textContent('#error'), /not an image/);

  // thumbnails reorder (◀ ▶) and remove (✕)
  const files = pngs();
  await page.setInputFiles('#files', files.slice(0, 3));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  const names = files.slice(0, 3).map((f) => f.split('/').pop());
  await page.click('#thumbs li:nth-child(1) button[title=later]');
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), [names[1], names[0], names[2]]);
  await page.click('#thumbs li:nth-child(3) button[title=remove]');
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), [names[1], names[0]]);
  await page.click('#thumbs li:nth-child(1) button[title=remove]');
  await page.click('#thumbs li:nth-child(1) button[title=remove]');
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), []);

  // too few images
  await page.setInputFiles('#files', files.slice(0, 1));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  const few = await page.evaluate(() => window.spheremosaic.stitch().then(() => null, (e) => e.message));
  assert.match(few, /at least two/);
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'error');

  // grid count ≠ number of photos
  await page.setInputFiles('#files', files.slice(1, 3));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  await page.evaluate(() => window.spheremosaic.setGrid('0:8', 70));
  const mismatch = await page.evaluate(() => window.spheremosaic.stitch().then(() => null, (e) => e.message));
  assert.match(mismatch, /grid describes 8 photo positions, but there are 3 photos/);

  // the same photo dropped twice is kept once, and the page says so (issue 19)
  await page.setInputFiles('#files', files.slice(1, 2));
  await page.waitForFunction(() => /already in the list/.test(window.spheremosaic.error ?? ''), null, { timeout: 30_000 });
  assert.match(await page.evaluate(() => window.spheremosaic.error), new RegExp(names[1].replace('.', '\\.')));
  assert.equal((await page.evaluate(() => window.spheremosaic.images)).length, 3);

  // a cameras.json that is not JSON, dropped with the photos
  const badJson = join(work, 'cameras.json');
  writeFileSync(badJson, '{"intrinsics": {"f": 1,\n');
  await page.setInputFiles('#files', [files[0], badJson]);
  await page.waitForFunction(() => document.body.dataset.state === 'error');
  assert.match(await page.evaluate(() => window.spheremosaic.error), /cameras\.json.*not valid JSON/);

  // a malformed grid is refused in words
  const bad = await page.evaluate(() => {
    try {
      window.spheremosaic.setGrid('zero:eight', 70);
      return null;
    } catch (e) {
      return e.message;
    }
  });
  assert.match(bad, /PITCH:COUNT/);
  await context.close();
});

test('photos with more detail than 8192 pixels around: the JPEG keeps it (GPano full width ≥ 0.9 × 2π·f), the viewer shows it downscaled', { timeout: TIMEOUT }, async () => {
  // Four 1600×1200 views at 40°, 26° apart: 2π·f ≈ 13 800 pixels, where the page used to cap the
  // whole sphere at 8192.
  const dir = join(work, 'detail');
  const args = ['run', '--release', '--quiet', '--', 'synth', dir, '--grid', '0:4:0:26', '--hfov', '40',
    '--width', '1600', '--height', '1200', '--seed', '3'];
  const r = spawnSync('cargo', args, { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] });
  assert.equal(r.status, 0, `cargo ${args.join(' ')} failed`);
  const { context, page } = await openPage();
  await page.setInputFiles('#files', readdirSync(dir).filter((f) => /^img_.*\.png$/.test(f)).sort().map((f) => join(dir, f)));
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  await page.evaluate(() => window.spheremosaic.setGrid('0:4:0:26', 40));
  const statuses = [];
  await page.exposeFunction('noteStatus', (t) => statuses.push(t));
  await page.evaluate(() => new MutationObserver(() => window.noteStatus(document.getElementById('status').textContent))
    .observe(document.getElementById('status'), { childList: true, characterData: true, subtree: true }));
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const native = 2 * Math.PI * cams.intrinsics.f;
  const m = await page.evaluate(() => window.spheremosaic.mosaic);
  assert.ok(m.fullWidth >= 0.9 * native && m.fullWidth > 8192, `mosaic ${m.fullWidth} wide for 2π·f = ${native.toFixed(0)}`);
  assert.equal(m.nativeWidth, null, 'narrowed to fit, on a machine with room');
  // The size and memory estimate is said before the render.
  assert.ok(statuses.some((t) => new RegExp(`rendering the ${m.fullWidth}×${m.fullHeight} mosaic \\(the photos cover about \\d+×\\d+, about [\\d.]+ [MG]B of memory\\)`).test(t)), statuses.join(' | '));
  // …and the bands' progress while it runs, to the end.
  assert.ok(statuses.some((t) => /^rendering .*… 100 %$/.test(t)), statuses.filter((t) => t.startsWith('rendering')).join(' | '));
  assert.match(await page.textContent('#result-info'), new RegExp(`Mosaic ${m.fullWidth}×${m.fullHeight}, of which the photos cover ${m.width}×${m.height}`));
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 120_000 }), page.click('#dl-jpeg')]);
  const path = join(work, 'detail.jpg');
  await dl.saveAs(path);
  checkGpano(path);
  const text = readFileSync(path).toString('latin1');
  const num = (k) => Number(text.match(new RegExp(`<GPano:${k}>(\\d+)<`))[1]);
  assert.deepEqual([num('FullPanoWidthPixels'), num('CroppedAreaLeftPixels'), num('CroppedAreaTopPixels'), num('CroppedAreaImageWidthPixels')], [m.fullWidth, m.left, m.top, m.width]);
  // The PNG is then the covered part, and says so.
  assert.match(await page.textContent('#dl-png'), new RegExp(`covered ${m.width}×${m.height}`));
  // The viewer got a sphere it can show (downscaled), not a blank.
  const std = await page.evaluate(() => {
    const v = document.getElementById('viewer');
    const c = document.createElement('canvas');
    [c.width, c.height] = [v.width, v.height];
    const ctx = c.getContext('2d');
    ctx.drawImage(v, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let s = 0, s2 = 0, n = 0;
    for (let i = 0; i < d.length; i += 16) { s += d[i + 1]; s2 += d[i + 1] * d[i + 1]; n++; }
    return Math.sqrt(Math.max(0, s2 / n - (s / n) ** 2));
  });
  assert.ok(std > 8, `viewer looks blank (σ ${std})`);
  await context.close();
});

test('a mosaic size beyond the device is flagged, with the largest that fits offered', { timeout: 60_000 }, async () => {
  // A small device: navigator.deviceMemory 0.25 GiB leaves ~128 MB for the mosaic.
  const { context, page } = await openPage(() => Object.defineProperty(navigator, 'deviceMemory', { get: () => 0.25 }));
  // The width selector sits in the collapsed "options" box.
  await page.evaluate(() => { document.querySelector('#pano-width').closest('details').open = true; });
  assert.equal(await page.isVisible('#pano-warning'), false);
  await page.selectOption('#pano-width', '8192');
  assert.equal(await page.isVisible('#pano-warning'), true);
  assert.match(await page.textContent('#pano-warning'), /8192×4096 mosaic needs about 0\.9 GB.*may run out of memory/);
  assert.match(await page.textContent('#pano-fit'), /Use 2048/);
  await page.click('#pano-fit');
  assert.equal(await page.inputValue('#pano-width'), '2048');
  assert.equal(await page.isVisible('#pano-warning'), false);
  await context.close();
});

test('"Try the sample": cancel, then stitch', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  await page.click('#sample');
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  // Cancel stops the optimiser and leaves the page ready for another go.
  const cancelled = page.evaluate(() => window.spheremosaic.stitch().then(() => 'finished', (e) => e.message));
  await page.waitForFunction(() => document.body.dataset.state === 'aligning');
  await page.click('#cancel');
  const how = await cancelled;
  console.log(`cancel: ${how}`);
  assert.match(how, /cancelled|finished/);
  await page.waitForFunction(() => ['ready', 'done'].includes(document.body.dataset.state));
  // The live preview's note says the stitch stopped, not that the photos settle into place.
  if (how === 'cancelled' && await page.isVisible('#live-note')) assert.match(await page.textContent('#live-note'), /^Cancelled: /);
  await page.click('#stitch');
  await page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: TIMEOUT });
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'done', await page.evaluate(() => window.spheremosaic.error));
  const t = await page.evaluate(() => window.spheremosaic.timings);
  console.log(`sample figures: ${JSON.stringify(t)}`);
  assert.ok(t.truth_rms_deg < MAX_DEG, `sample rotation RMS ${t.truth_rms_deg}°`);
  await context.close();
});

test('a set has a clear start: the sample is its own set, its hints and result go with it; after a result the page asks to add or start over', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  const ready = () => page.waitForFunction(() => ['ready', 'error'].includes(document.body.dataset.state), null, { timeout: 120_000 });
  await page.click('#sample');
  await ready();
  const done = () => page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: TIMEOUT });
  await page.evaluate(() => window.spheremosaic.stitch());
  await done();
  assert.equal(await page.evaluate(() => window.spheremosaic.state), 'done');
  assert.ok(await page.isVisible('#result-view'));
  // Real photos after the sample: a new set of just them; the sample's 70° hint, truth and result gone.
  const real = pngs().slice(0, 8);
  await page.setInputFiles('#files', real);
  await ready();
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), real.map((f) => f.split('/').pop()));
  assert.equal(await page.evaluate(() => window.spheremosaic.result), null);
  assert.equal(await page.evaluate(() => window.spheremosaic.truth), null);
  assert.ok(await page.isHidden('#result-view'), 'the sample\'s result stays on screen');
  assert.doesNotMatch(await page.textContent('#auto-summary'), /you gave/, 'the sample\'s field of view stays as a hint');
  assert.match(await page.textContent('#photo-count'), /^8 photos · 320×240$/);
  await page.evaluate(() => window.spheremosaic.stitch());
  await done();
  assert.equal(await page.evaluate(() => window.spheremosaic.state), 'done', await page.evaluate(() => window.spheremosaic.error));
  // More photos after a result: the page asks. "Add" keeps the set (and drops the old result)…
  const synthOne = (name, seed) => {
    const dir = join(work, `one-${seed}`);
    const args = ['run', '--release', '--quiet', '--', 'synth', dir, '--grid', '0:1', '--hfov', '60', '--width', '200', '--height', '150', '--seed', String(seed)];
    assert.equal(spawnSync('cargo', args, { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] }).status, 0);
    writeFileSync(join(dir, name), readFileSync(join(dir, 'img_000.png')));
    return join(dir, name);
  };
  await page.setInputFiles('#files', [synthOne('extra.png', 778)]);
  await page.waitForSelector('#set-choice:not([hidden])');
  assert.match(await page.textContent('#set-choice-text'), /panorama of 8 photos\. Add this photo to it, or start a new panorama with it\?/);
  await page.click('#set-add');
  await ready();
  assert.ok(await page.isHidden('#set-choice'));
  assert.equal(await page.evaluate(() => window.spheremosaic.images.length), 9);
  assert.equal(await page.evaluate(() => window.spheremosaic.result), null, 'the result of the set before stays');
  assert.ok(await page.isHidden('#result-view'));
  await page.evaluate(() => window.spheremosaic.stitch());
  await done();
  // …"Start a new panorama" replaces it.
  await page.setInputFiles('#files', [synthOne('other.png', 779)]);
  await page.waitForSelector('#set-choice:not([hidden])');
  await page.click('#set-new');
  await ready();
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), ['other.png']);
  assert.equal(await page.evaluate(() => window.spheremosaic.result), null);
  assert.ok(await page.isHidden('#result-view'));
  // "New set" clears everything, hints included.
  await page.evaluate(() => window.spheremosaic.setGrid('0:8', 55));
  await page.click('#new-set');
  assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), []);
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'idle');
  assert.equal(await page.inputValue('#hfov'), '70');
  assert.ok(await page.isHidden('#new-set'));
  await page.setInputFiles('#files', real.slice(0, 2));
  await ready();
  assert.equal(await page.evaluate(() => window.spheremosaic.images.length), 2);
  await context.close();
});

/** The pixels of a canvas (the viewer's WebGL one keeps its drawing buffer), as a plain array. */
const canvasPixels = (page, sel) => page.evaluate((sel) => {
  const c = document.querySelector(sel);
  const o = document.createElement('canvas');
  o.width = c.width;
  o.height = c.height;
  const ctx = o.getContext('2d');
  ctx.drawImage(c, 0, 0);
  return Array.from(ctx.getImageData(0, 0, o.width, o.height).data);
}, sel);

/** Mean absolute difference of two RGBA arrays (RGB only), 8-bit levels. */
function meanDiff(a, b) {
  assert.equal(a.length, b.length);
  let s = 0;
  for (let i = 0; i < a.length; i++) if (i % 4 !== 3) s += Math.abs(a[i] - b[i]);
  return s / ((a.length / 4) * 3);
}

test('live preview while aligning; before/after; where the photos disagree; the verdict in words', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  await page.click('#sample');
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  // Count the frames shown while the optimiser runs (before 'rendering', so before 'done').
  await page.evaluate(() => {
    window.__seen = { frames: 0, atRendering: null, showing: new Set(), words: new Set() };
    const v = document.getElementById('viewer');
    const st = document.getElementById('status');
    new MutationObserver(() => {
      if (document.body.dataset.state === 'aligning') window.__seen.words.add(st.textContent);
    }).observe(st, { childList: true, characterData: true, subtree: true });
    new MutationObserver(() => {
      if (v.dataset.showing) window.__seen.showing.add(`${document.body.dataset.state}:${v.dataset.showing}`);
    }).observe(v, { attributes: true, attributeFilter: ['data-showing'] });
    new MutationObserver(() => {
      const st = document.body.dataset.state;
      if (st === 'rendering' && window.__seen.atRendering == null) window.__seen.atRendering = window.spheremosaic.previews;
    }).observe(document.body, { attributes: true, attributeFilter: ['data-state'] });
  });
  await page.click('#stitch');
  await page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: TIMEOUT });
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'done', await page.evaluate(() => window.spheremosaic.error));
  const seen = await page.evaluate(() => ({ atRendering: window.__seen.atRendering, showing: [...window.__seen.showing], words: [...window.__seen.words], previews: window.spheremosaic.previews, timings: window.spheremosaic.timings }));
  // The progress speaks in words ("aligning: 3 of 4 levels"), the optimiser's figures only in its tooltip.
  const levelWords = seen.words.filter((w) => /^aligning: \d+ of \d+ levels/.test(w));
  assert.ok(levelWords.length > 0, `no "aligning: N of M levels" while aligning: ${seen.words.slice(0, 5)}`);
  assert.ok(seen.words.every((w) => !/objective|iteration/.test(w)), `jargon in the status: ${seen.words.find((w) => /objective|iteration/.test(w))}`);
  console.log(`live preview: ${JSON.stringify(seen)}`);
  assert.ok(seen.atRendering >= 3, `only ${seen.atRendering} preview frames before the render`);
  assert.ok(seen.showing.includes('aligning:preview'), `the preview was not shown while aligning: ${seen.showing}`);
  assert.equal(seen.timings.previews, seen.previews);
  assert.equal(await page.isVisible('#live-note'), false, 'the live note stays after the stitch');

  // Before/after: the button swaps the viewer between the starting cameras and the result.
  await page.locator('#viewer').scrollIntoViewIfNeeded();
  const after = await canvasPixels(page, '#viewer');
  assert.equal(await page.getAttribute('#before-after', 'aria-pressed'), 'false');
  await page.click('#before-after');
  assert.equal(await page.getAttribute('#before-after', 'aria-pressed'), 'true');
  assert.equal(await page.getAttribute('#viewer', 'data-showing'), 'before');
  await page.waitForTimeout(100);
  const before = await canvasPixels(page, '#viewer');
  await page.screenshot({ path: join(work, 'before.png') });
  await page.click('#before-after');
  assert.equal(await page.getAttribute('#viewer', 'data-showing'), 'after');
  await page.waitForTimeout(100);
  const again = await canvasPixels(page, '#viewer');
  const dBefore = meanDiff(after, before), dAgain = meanDiff(after, again);
  console.log(`viewer: before vs after ${dBefore.toFixed(2)} levels, after vs after again ${dAgain.toFixed(2)}`);
  assert.ok(dBefore > 2, `the before view looks like the result (${dBefore})`);
  assert.ok(dAgain < 0.5, `the result did not come back (${dAgain})`);

  // Where the photos disagree: the overlay is drawn on the flat preview, with its legend.
  const flat = await canvasPixels(page, '#flat');
  assert.equal(await page.isVisible('#disagree-legend'), false);
  await page.check('#disagree');
  await page.waitForFunction(() => document.getElementById('flat').dataset.overlay === 'disagreement', null, { timeout: 120_000 });
  assert.equal(await page.isVisible('#disagree-legend'), true);
  // With the seams of the blending chosen (optimal by default) drawn over it.
  const seamPixels = Number(await page.getAttribute('#flat', 'data-seams'));
  assert.ok(seamPixels > 100, `${seamPixels} seam pixels drawn`);
  assert.match(await page.textContent('#disagree-legend'), /moved between the shots/);
  const over = await canvasPixels(page, '#flat');
  let coloured = 0;
  for (let i = 0; i < flat.length; i += 4) if (Math.abs(flat[i] - over[i]) + Math.abs(flat[i + 1] - over[i + 1]) + Math.abs(flat[i + 2] - over[i + 2]) > 30) coloured++;
  console.log(`disagreement overlay: ${coloured} of ${flat.length / 4} flat-preview pixels coloured`);
  assert.ok(coloured > 0 && coloured < 0.2 * (flat.length / 4), `${coloured} pixels coloured on a well-aligned sample`);
  await page.locator('#flat').screenshot({ path: join(work, 'disagreement.png') });
  await page.uncheck('#disagree');
  assert.equal(await page.evaluate(() => document.getElementById('flat').dataset.overlay ?? null), null);

  // The verdict: the core's, when it writes one; none written shows nothing at all.
  const v = await page.evaluate(() => window.spheremosaic.verdict);
  if (v) assert.equal(await page.getAttribute('#verdict', 'data-status'), v.status);
  else assert.equal(await page.isVisible('#verdict'), false, 'a verdict box without a verdict');
  // A made-up doubtful verdict, as the core would write it: a box naming the photos, marked in the list.
  const names = await page.evaluate(() => window.spheremosaic.images);
  await page.evaluate(([a, b]) => {
    const cams = structuredClone(window.spheremosaic.result);
    cams.verdict = {
      status: 'doubtful',
      reasons: [{ code: 'pair_residual', message: 'These two photos do not match where they overlap.', photos: [a], pairs: [[a, b]] }],
    };
    cams.images[5].rotation_sigma_deg = 0.5;
    window.spheremosaic.explain(cams);
  }, [names[3], names[4]]);
  assert.equal(await page.isVisible('#verdict'), true);
  assert.equal(await page.getAttribute('#verdict', 'data-status'), 'doubtful');
  const text = await page.textContent('#verdict');
  assert.match(text, /may be wrong/);
  assert.ok(text.includes(names[3]) && text.includes(names[4]), text);
  assert.match(text, new RegExp(`Weakly held.*${names[5].replace('.', '\\.')}`));
  assert.equal(await page.locator('#thumbs li.flagged').count(), 2);
  assert.equal(await page.locator('#thumbs li.weak').count(), 1);
  await page.locator('#result-section').screenshot({ path: join(work, 'verdict.png') });
  console.log(`screenshots: ${work}/before.png, disagreement.png, verdict.png`);
  // Nothing written again: nothing shown.
  await page.evaluate(() => window.spheremosaic.explain({ ...window.spheremosaic.result, verdict: undefined }));
  assert.equal(await page.getAttribute('#verdict', 'data-status'), null);
  await context.close();
});

test('offline: after one visit the page reloads with no network, and stitches the sample with the default workers', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  // The service worker has cached the page, the library, its workers and the wasm module.
  assert.equal(await page.evaluate(() => window.spheremosaic.offlineReady), true);
  await page.waitForFunction(() => navigator.serviceWorker.controller !== null, null, { timeout: 30_000 });
  assert.match(await page.textContent('#offline-status'), /Ready to work offline/);
  await context.setOffline(true);
  try {
    await page.reload({ waitUntil: 'load' });
    await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
    assert.equal(await page.evaluate(() => navigator.onLine), false);
    // still locked down and cross-origin isolated: the cached responses keep their headers
    assert.equal(await page.evaluate(() => self.crossOriginIsolated), true, 'not cross-origin isolated offline');
    await page.click('#sample');
    await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
    await page.click('#stitch');
    await page.waitForFunction(() => ['done', 'error'].includes(document.body.dataset.state), null, { timeout: TIMEOUT });
    assert.equal(await page.evaluate(() => document.body.dataset.state), 'done', await page.evaluate(() => window.spheremosaic.error));
    const t = await page.evaluate(() => window.spheremosaic.timings);
    console.log(`offline sample: ${JSON.stringify(t)}`);
    assert.equal(t.workers, 2, 'the default on this 2-core machine: two workers (the helper started offline too)');
    assert.ok(t.truth_rms_deg < MAX_DEG, `sample rotation RMS ${t.truth_rms_deg}°`);
  } finally {
    await context.setOffline(false);
    await context.close();
  }
});

test('a new build is installed in the background and offered; reloading into it drops the old cache', { timeout: 120_000 }, async () => {
  const { context, page } = await openPage();
  await page.waitForFunction(() => navigator.serviceWorker.controller !== null, null, { timeout: 30_000 });
  const before = await page.evaluate(() => caches.keys());
  assert.equal(before.length, 1);
  assert.equal(await page.isVisible('#update'), false);
  server.precacheSalt = 'a new build'; // pkg/precache.js now names another version
  try {
    await page.evaluate(() => navigator.serviceWorker.getRegistration().then((r) => r.update()));
    await page.waitForSelector('#update', { state: 'visible', timeout: 60_000 });
    assert.match(await page.textContent('#update'), /A new version of the page is ready/);
    await Promise.all([page.waitForEvent('load', { timeout: 60_000 }), page.click('#update-reload')]);
    await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
    await page.waitForFunction((old) => caches.keys().then((k) => k.length === 1 && k[0] !== old), before[0], { timeout: 30_000 });
    assert.equal(await page.isVisible('#update'), false);
  } finally {
    delete server.precacheSalt;
    await context.close();
  }
});

test('opened as a file, the page says how to open it', { timeout: 60_000 }, async () => {
  const context = await browser.newContext();
  const page = await context.newPage();
  await page.goto(`file://${join(ROOT, 'www', 'index.html')}`, { waitUntil: 'load' });
  await page.waitForFunction(() => !document.getElementById('file-warning').hidden, null, { timeout: 10_000 });
  const text = await page.textContent('#file-warning');
  assert.match(text, /cannot run opened as a file/);
  assert.match(text, /npm run serve/);
  assert.match(text, /http:\/\/127\.0\.0\.1:8080\//);
  // nothing looks usable that cannot work
  for (const sel of ['#stitch', '#sample', '#files']) assert.ok(await page.isDisabled(sel), `${sel} looks usable under file://`);
  await context.close();
});

test('a phone screen (390 px): nothing scrolls sideways, the grid table fits, "full turn" is not clipped', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage(undefined, { width: 390, height: 844 });
  const sideways = () => page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.equal(await sideways(), 0, 'the empty page scrolls sideways');
  // The empty result (viewer and flat preview) does not take half the first screen.
  assert.equal(await page.isVisible('#viewer'), false);
  assert.equal(await page.isVisible('#flat'), false);
  const empty = await page.evaluate(() => document.getElementById('result-section').getBoundingClientRect().height);
  assert.ok(empty < 0.2 * 844, `the empty result section is ${empty} px high`);
  await page.click('#sample');
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  await page.evaluate(() => window.spheremosaic.setGrid('-30:3,0:3:0:40,30:2', 70));
  assert.equal(await page.locator('#grid-rows tbody tr').count(), 3);
  assert.equal(await sideways(), 0, 'the grid table scrolls sideways');
  const table = await page.evaluate(() => document.getElementById('grid-rows').getBoundingClientRect().right);
  assert.ok(table <= 390, `the grid table ends at ${table} px`);
  // every placeholder fits its box
  const clipped = await page.evaluate(() => [...document.querySelectorAll('#grid-rows input')].filter((i) => {
    const st = getComputedStyle(i);
    const ctx = document.createElement('canvas').getContext('2d');
    ctx.font = `${st.fontStyle} ${st.fontWeight} ${st.fontSize} ${st.fontFamily}`;
    const room = i.clientWidth - parseFloat(st.paddingLeft) - parseFloat(st.paddingRight);
    return ctx.measureText(i.placeholder || i.value).width > room;
  }).map((i) => `${i.getAttribute('aria-label')}: ${i.placeholder || i.value}`));
  assert.deepEqual(clipped, []);
  await page.evaluate(() => window.spheremosaic.setGrid('0:8', 70));
  await page.evaluate(() => window.spheremosaic.stitch());
  assert.equal(await page.isVisible('#viewer'), true);
  assert.equal(await sideways(), 0, 'the result scrolls sideways');
  await context.close();
});

test('the same photo twice is refused in words; "1 photo"; the grid summary tells gaps', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  const files = pngs();
  await page.setInputFiles('#files', files.slice(0, 1));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  assert.match(await page.textContent('#status'), /^1 photo loaded\./);
  assert.match(await page.textContent('#photo-count'), /^1 photo ·/);
  await page.setInputFiles('#files', files.slice(0, 3));
  await page.waitForFunction(() => ['ready', 'error'].includes(document.body.dataset.state));
  assert.match(await page.evaluate(() => window.spheremosaic.error), /“img_000\.png” is already in the list \(the same photo chosen twice\); it was skipped/);
  assert.equal((await page.evaluate(() => window.spheremosaic.images)).length, 3);
  // the same bytes under another name
  const copy = join(work, 'copy-of-first.png');
  writeFileSync(copy, readFileSync(files[0]));
  await page.setInputFiles('#files', [copy]);
  await page.waitForFunction(() => document.body.dataset.state === 'error');
  assert.match(await page.evaluate(() => window.spheremosaic.error), /“copy-of-first\.png” is the same photo as “img_000\.png”/);
  assert.equal((await page.evaluate(() => window.spheremosaic.images)).length, 3);

  // Six photos in a row of 50° leave gaps: the summary says so instead of "matches".
  await page.setInputFiles('#files', files.slice(3, 6));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  await page.evaluate(() => window.spheremosaic.setGrid('0:6', 50));
  assert.match(await page.textContent('#grid-summary'), /matches the 6 photos, but at 50° neighbours in the row do not overlap/);
  await page.evaluate(() => window.spheremosaic.setGrid('0:6', 80));
  assert.match(await page.textContent('#grid-summary'), /matches the 6 photos; neighbours overlap by at least \d+ %/);
  await page.evaluate(() => window.spheremosaic.setGrid('-40:3,40:3', 80));
  assert.match(await page.textContent('#grid-summary'), /rows 1 and 2 do not overlap/);
  await context.close();
});

test('leaving with photos loaded asks first; an empty page does not', { timeout: 120_000 }, async () => {
  const { context, page } = await openPage();
  const dialogs = [];
  page.on('dialog', (d) => { dialogs.push(d.type()); d.accept(); });
  await page.click('h1'); // the browser asks only after the user has touched the page
  await page.reload({ waitUntil: 'load' });
  assert.deepEqual(dialogs, []);
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version);
  await page.setInputFiles('#files', pngs().slice(0, 2));
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  await page.click('h1');
  await page.reload({ waitUntil: 'load' });
  assert.deepEqual(dialogs, ['beforeunload']);
  await context.close();
});

test('errors speak of photos and settings, not of the stitcher\'s machinery', { timeout: TIMEOUT }, async () => {
  const { context, page } = await openPage();
  await page.setInputFiles('#files', pngs());
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  // 8 photos of 70° said to be 20° wide: the core finds no overlaps
  await page.evaluate(() => window.spheremosaic.setGrid('0:8', 20));
  const msg = await page.evaluate(() => window.spheremosaic.stitch().then(() => null, (e) => e.message));
  assert.match(msg, /separate groups with no overlap/);
  assert.doesNotMatch(msg, /setGrid|setInit|render cop|replica|split alignment|wasm|Mosaic/);
  assert.equal(await page.textContent('#error'), msg);
  await context.close();
});

test('no request left 127.0.0.1, and the CSP refused nothing the page needs', () => {
  assert.deepEqual(cspViolations, []);
  assert.ok(requests.length > 0);
  const foreign = requests.filter((u) => !(u.startsWith(`${origin}/`) || u.startsWith('blob:') || u.startsWith('data:')));
  assert.deepEqual(foreign, []);
  assert.deepEqual(outside.filter((u) => !u.startsWith('blob:') && !u.startsWith('data:')), []);
});
