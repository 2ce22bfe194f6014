#!/usr/bin/env node
// Stitches a folder of photos through the page in headless Chromium with the default start,
// Automatic (no grid, no field of view), and prints the figures as JSON: stitch() → done time,
// the worker's placement / alignment / render times, photos placed and left out (with the
// page's words), the field of view found, the result line as the page shows it.
//
//   node scripts/bench-web-auto.mjs DIR [--workers auto|N] [--out cameras.json] [--screenshot RESULT.png]
//
// DIR holds the photos (PNG/JPEG). Needs pkg/ (npm run build).
import { readdirSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { chromium } from 'playwright-core';
import { startServer } from './serve.mjs';
import { CHROMIUM_ARGS } from '../tests/e2e/lib.mjs';

const args = process.argv.slice(2);
const dir = resolve(args.find((a) => !a.startsWith('--')) ?? '.');
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const files = readdirSync(dir).filter((f) => /\.(png|jpe?g)$/i.test(f)).sort().map((f) => join(dir, f));

const server = await startServer(0);
const origin = `http://127.0.0.1:${server.address().port}`;
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('pageerror', (e) => console.error(`[page error] ${e.message}`));
  await page.goto(`${origin}/`, { waitUntil: 'load' });
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
  await page.setInputFiles('#files', files);
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  await page.evaluate((v) => { document.getElementById('workers').value = v; }, opt('--workers', '1'));
  await page.evaluate(() => {
    window.placingLines = [];
    const s = document.getElementById('status');
    new MutationObserver(() => { if (/^placing|^placed/.test(s.textContent)) window.placingLines.push(s.textContent); })
      .observe(s, { childList: true, characterData: true, subtree: true });
  });
  const start = await page.evaluate(() => window.spheremosaic.start);
  const t1 = Date.now();
  const cams = await page.evaluate(() => window.spheremosaic.stitch());
  const stitchMs = Date.now() - t1;
  const timings = await page.evaluate(() => window.spheremosaic.timings);
  const lines = await page.evaluate(() => window.placingLines);
  const long = Math.max(cams.images[0].width, cams.images[0].height);
  const figures = {
    set: dir,
    images: files.length,
    start,
    stitch_ms: stitchMs,
    placing_ms: Math.round(timings.placing_ms ?? 0),
    align_ms: Math.round(timings.align_ms),
    render_ms: Math.round(timings.render_ms),
    steps: timings.steps,
    workers: timings.workers,
    placed: cams.images.filter((im) => im.placed !== false).length,
    left_out: cams.images.filter((im) => im.placed === false).map((im) => `${im.name}: ${im.unplaced_reason}`),
    hfov_found_deg: (2 * Math.atan(long / 2 / cams.intrinsics.f) * 180) / Math.PI,
    f: cams.intrinsics.f,
    placement: cams.placement ?? null,
    placing_status_lines: lines.length,
    placing_first_last: [lines[0], lines[lines.length - 1]],
    result_line: await page.textContent('#result-info'),
  };
  if (opt('--screenshot')) {
    await page.evaluate(() => document.getElementById('result-section').scrollIntoView());
    await page.locator('#result-section').screenshot({ path: opt('--screenshot') });
  }
  if (opt('--out')) writeFileSync(opt('--out'), JSON.stringify(cams, null, 2) + '\n');
  console.log(JSON.stringify(figures, null, 2));
} finally {
  await browser.close();
  server.close();
}
