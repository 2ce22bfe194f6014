#!/usr/bin/env node
// What the live preview costs: the library's browser backend (js/browser.mjs, its worker) in
// headless Chromium aligns a synthetic sample (the core's synthSample, from its perturbed start)
// with and without `onPreview`, alternating A/B in one run, and prints the alignment times (the
// worker's align_ms) and the frames as JSON. docs/web.md quotes its figures.
//
//   node scripts/bench-preview.mjs [--grid 0:8] [--hfov 70] [--size 320x240] [--rounds 5]
//                                  [--width N (default: the library's, 256)] [--workers 1]
// Needs pkg/ (npm run build:web).
import { chromium } from 'playwright-core';
import { startServer } from './serve.mjs';
import { CHROMIUM_ARGS } from '../tests/e2e/lib.mjs';

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const [w, h] = opt('--size', '320x240').split('x').map(Number);
const params = { grid: opt('--grid', '0:8'), hfov: Number(opt('--hfov', 70)), width: w, height: h, seed: 1 };
const rounds = Number(opt('--rounds', 5));
const previewWidth = opt('--width', null) == null ? null : Number(opt('--width'));
const workers = opt('--workers', '1');

const server = await startServer(0);
const origin = `http://127.0.0.1:${server.address().port}`;
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
try {
  const page = await (await browser.newContext()).newPage();
  await page.goto(`${origin}/`);
  await page.waitForFunction(() => window.spheremosaic && window.spheremosaic.version, null, { timeout: 60_000 });
  const out = await page.evaluate(async ({ params, rounds, previewWidth, workers }) => {
    const { Stitcher } = await import('/js/browser.mjs');
    const st = new Stitcher();
    await st.ready;
    const s = await st.sample(params);
    const runs = { off: [], on: [] };
    let frames = null;
    for (let r = 0; r < rounds; r++) {
      for (const mode of r % 2 ? ['on', 'off'] : ['off', 'on']) {
        const photos = s.images.map((im) => ({ name: im.name, width: im.width, height: im.height, rgba: im.rgba.slice(0) }));
        const seen = [];
        const job = await st.align(photos, {
          init: s.init,
          workers: Number(workers) || workers,
          ...(mode === 'on' ? { onPreview: (f) => seen.push({ stage: f.stage, width: f.width, ms: Math.round(f.render_ms) }), preview: previewWidth ? { width: previewWidth } : {} } : {}),
        });
        runs[mode].push({ align_ms: job.timings.align_ms, previews: job.timings.previews, preview_ms: job.timings.preview_ms });
        if (mode === 'on') frames = seen;
        job.close();
      }
    }
    st.terminate();
    return { runs, frames };
  }, { params, rounds, previewWidth, workers });
  const med = (a) => [...a].sort((x, y) => x - y)[Math.floor(a.length / 2)];
  const off = med(out.runs.off.map((r) => r.align_ms));
  const on = med(out.runs.on.map((r) => r.align_ms));
  console.log(JSON.stringify({
    sample: params,
    preview_width: out.frames?.[0]?.width,
    workers,
    rounds,
    align_ms_median: { without: Math.round(off), with: Math.round(on) },
    ratio: Number((on / off).toFixed(3)),
    preview_ms_median: Math.round(med(out.runs.on.map((r) => r.preview_ms))),
    frames: out.frames,
    runs: out.runs,
  }, null, 1));
} finally {
  await browser.close();
  server.close();
}
