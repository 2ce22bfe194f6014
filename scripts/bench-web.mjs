#!/usr/bin/env node
// Stitches a synthetic set through the page in headless Chromium and prints the figures as JSON:
// page load time, stitch() → done time, the worker's alignment / render times, rotation RMS
// (gauge-invariant, all pairs) and focal error against truth.json.
//
//   node scripts/bench-web.mjs DIR [--init | --grid ROWS --hfov DEG] [--out cameras.json] [--width N]
//                              [--workers auto|N] [--screenshot RESULT.png]   (the page's result section)
//
// --workers: the page's Options → Workers (default 1 here, so the single-worker figure is the
// default; 'auto' or N splits the alignment over N workers).
//
// DIR holds img_*.png (or .jpg), truth.json and, for --init, init.json (what synth.py or
// `spheremosaic synth` write). --init starts from DIR/init.json (same start as the native
// `spheremosaic align DIR --init DIR/init.json`), so the two alignment times compare directly.
// Needs pkg/ (npm run build).
import { readdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { chromium } from 'playwright-core';
import { startServer } from './serve.mjs';
import { CHROMIUM_ARGS, rotationRms } from '../tests/e2e/lib.mjs';

const args = process.argv.slice(2);
const dir = resolve(args.find((a) => !a.startsWith('--')) ?? '.');
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const useInit = args.includes('--init') || !args.includes('--grid');
const files = readdirSync(dir).filter((f) => /^img_.*\.(png|jpe?g)$/i.test(f)).sort().map((f) => join(dir, f));
const truth = JSON.parse(readFileSync(join(dir, 'truth.json'), 'utf8'));

const server = await startServer(0);
const origin = `http://127.0.0.1:${server.address().port}`;
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('pageerror', (e) => console.error(`[page error] ${e.message}`));
  const t0 = Date.now();
  await page.goto(`${origin}/`, { waitUntil: 'load' });
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
  const loadMs = Date.now() - t0;
  await page.setInputFiles('#files', files);
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  if (opt('--width')) await page.selectOption('#pano-width', opt('--width'));
  await page.evaluate((v) => { document.getElementById('workers').value = v; }, opt('--workers', '1'));
  if (useInit) {
    await page.evaluate((t) => window.spheremosaic.setInit(t), readFileSync(join(dir, 'init.json'), 'utf8'));
  } else {
    await page.evaluate(([g, h]) => window.spheremosaic.setGrid(g, h), [opt('--grid'), Number(opt('--hfov', 60))]);
  }
  const t1 = Date.now();
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const stitchMs = Date.now() - t1;
  const timings = await page.evaluate(() => window.spheremosaic.timings);
  const err = rotationRms(cams, truth);
  const figures = {
    set: dir,
    images: files.length,
    start: useInit ? 'init.json' : `grid ${opt('--grid')} hfov ${opt('--hfov', 60)}`,
    load_ms: loadMs,
    stitch_ms: stitchMs,
    align_ms: Math.round(timings.align_ms),
    render_ms: Math.round(timings.render_ms),
    prepare_ms: Math.round(timings.prepare_ms),
    setup_ms: Math.round(timings.setup_ms),
    steps: timings.steps,
    workers: timings.workers,
    rot_rms_deg: err.rms,
    rot_max_deg: err.max,
    focal_rel_err: Math.abs(cams.intrinsics.f - truth.intrinsics.f) / truth.intrinsics.f,
  };
  if (opt('--screenshot')) {
    await page.evaluate(() => document.getElementById('viewer').scrollIntoView());
    const box = await page.locator('#viewer').boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 2 + 60, box.y + box.height / 2 + 80, { steps: 5 });
    await page.mouse.up();
    await page.waitForTimeout(200);
    await page.locator('#result-section').screenshot({ path: opt('--screenshot') });
  }
  if (opt('--out')) writeFileSync(opt('--out'), JSON.stringify(cams, null, 2) + '\n');
  console.log(JSON.stringify(figures, null, 2));
} finally {
  await browser.close();
  server.close();
}
