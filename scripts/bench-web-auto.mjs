#!/usr/bin/env node
// Stitches a folder of photos through the page in headless Chromium with the default start,
// Automatic (no grid, no field of view), and prints the figures as JSON: stitch() → done time,
// the worker's placement / alignment / render times, photos placed and left out (with the
// page's words), the field of view found, the result line as the page shows it. With --jpeg, the
// end to end: from the photos dropped (setInputFiles) to the JPEG downloaded, its GPano full width
// against 2π·f, and the browser's peak memory (the sum of its processes' PSS, sampled every
// 250 ms from /proc) beside the worker's wasm memory.
//
//   node scripts/bench-web-auto.mjs DIR [--workers auto|N] [--out cameras.json] [--screenshot RESULT.png] [--jpeg OUT.jpg]
//
// DIR holds the photos (PNG/JPEG). Needs pkg/ (npm run build).
import { readdirSync, readFileSync, writeFileSync } from 'node:fs';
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
/** The processes under `pid` (Chromium's renderers, GPU and utility processes). */
function tree(pid) {
  const kids = new Map();
  for (const d of readdirSync('/proc').filter((n) => /^\d+$/.test(n))) {
    try {
      const ppid = Number(readFileSync(`/proc/${d}/stat`, 'utf8').split(') ')[1].split(' ')[1]);
      if (!kids.has(ppid)) kids.set(ppid, []);
      kids.get(ppid).push(Number(d));
    } catch { /* gone */ }
  }
  const out = [];
  const walk = (p) => { out.push(p); for (const k of kids.get(p) ?? []) walk(k); };
  walk(pid);
  return out;
}
const pss = (pids) => pids.reduce((sum, p) => {
  try {
    return sum + Number(readFileSync(`/proc/${p}/smaps_rollup`, 'utf8').match(/^Pss:\s+(\d+)/m)[1]) * 1024;
  } catch {
    return sum;
  }
}, 0);
// Chromium's processes are this script's descendants (the script itself left out).
let peak = 0;
const sampler = setInterval(() => { peak = Math.max(peak, pss(tree(process.pid).slice(1))); }, 250);
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('pageerror', (e) => console.error(`[page error] ${e.message}`));
  await page.goto(`${origin}/`, { waitUntil: 'load' });
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
  const t0 = Date.now();
  peak = 0;
  await page.setInputFiles('#files', files);
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 120_000 });
  await page.evaluate((v) => { document.getElementById('workers').value = v; }, opt('--workers', '1'));
  await page.evaluate(() => {
    window.placingLines = [];
    const s = document.getElementById('status');
    new MutationObserver(() => {
      if (/^placing|^placed/.test(s.textContent)) window.placingLines.push(s.textContent);
      if (/^rendering/.test(s.textContent)) window.renderingLine = s.textContent;
    })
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
    rendering_line: await page.evaluate(() => window.renderingLine ?? null),
    result_line: await page.textContent('#result-info'),
  };
  if (opt('--jpeg')) {
    const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 600_000 }), page.click('#dl-jpeg')]);
    await dl.saveAs(opt('--jpeg'));
    figures.drop_to_download_ms = Date.now() - t0;
    const text = readFileSync(opt('--jpeg')).toString('latin1');
    const num = (k) => Number(text.match(new RegExp(`<GPano:${k}>(\\d+)<`))?.[1]);
    figures.jpeg = { full_width: num('FullPanoWidthPixels'), width: num('CroppedAreaImageWidthPixels'), height: num('CroppedAreaImageHeightPixels'), left: num('CroppedAreaLeftPixels'), top: num('CroppedAreaTopPixels') };
    figures.two_pi_f = 2 * Math.PI * cams.intrinsics.f;
    figures.full_width_over_two_pi_f = figures.jpeg.full_width / figures.two_pi_f;
    figures.browser_peak_pss_mb = Math.round(peak / 2 ** 20);
    figures.wasm_memory_mb = timings.wasm_bytes ? Math.round(timings.wasm_bytes / 2 ** 20) : null;
    figures.mosaic = await page.evaluate(() => window.spheremosaic.mosaic);
  }
  if (opt('--screenshot')) {
    await page.evaluate(() => document.getElementById('result-section').scrollIntoView());
    await page.locator('#result-section').screenshot({ path: opt('--screenshot') });
  }
  if (opt('--out')) writeFileSync(opt('--out'), JSON.stringify(cams, null, 2) + '\n');
  console.log(JSON.stringify(figures, null, 2));
} finally {
  clearInterval(sampler);
  await browser.close();
  server.close();
}
