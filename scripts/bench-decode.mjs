#!/usr/bin/env node
// How the Node library decodes photos, against the npm packages it could have used instead:
// time per decode (median of --runs), output size, whether EXIF orientation is applied, and how
// far each decoder's pixels are from ours (the native CLI's `image` crate, compiled into
// pkg-node/). Prints one JSON line per file and decoder.
//
//   npm install --prefix /tmp/peers jpeg-js pngjs sharp     (not project dependencies)
//   node scripts/bench-decode.mjs --peers /tmp/peers/node_modules [--runs 5] FILE...
import { readFileSync } from 'node:fs';
import { basename, join } from 'node:path';
import { createRequire } from 'node:module';
import { decodeImage } from '../js/node.mjs';

const args = process.argv.slice(2);
const opt = (k, d) => (args.includes(k) ? args[args.indexOf(k) + 1] : d);
const runs = Number(opt('--runs', 5));
const peersDir = opt('--peers');
const files = args.filter((a, i) => !a.startsWith('--') && !['--runs', '--peers'].includes(args[i - 1]));
const req = peersDir ? createRequire(join(peersDir, 'x.js')) : null;
const peer = (name) => {
  try {
    return req?.(name);
  } catch {
    return null;
  }
};
const jpeg = peer('jpeg-js');
const png = peer('pngjs');
const sharp = peer('sharp');

const median = (v) => [...v].sort((a, b) => a - b)[v.length >> 1];
async function time(fn) {
  const ms = [];
  let out;
  for (let i = 0; i < runs; i++) {
    const t = performance.now();
    out = await fn();
    ms.push(performance.now() - t);
  }
  return { ms: median(ms), out };
}

/** Mean and max absolute difference over RGB of two same-size RGBA images (null if sizes differ). */
function diff(a, b) {
  if (a.width !== b.width || a.height !== b.height) return null;
  let s = 0, m = 0, n = 0;
  for (let i = 0; i < a.rgba.length; i += 4) {
    for (let c = 0; c < 3; c++) {
      const d = Math.abs(a.rgba[i + c] - b.rgba[i + c]);
      s += d;
      m = Math.max(m, d);
      n++;
    }
  }
  return { mean: +(s / n).toFixed(3), max: m };
}

for (const f of files) {
  const bytes = readFileSync(f);
  const isPng = bytes[0] === 0x89;
  const ours = await time(() => decodeImage(bytes, basename(f)));
  const ref = ours.out;
  const line = (decoder, r, img) => console.log(JSON.stringify({ file: basename(f), decoder, ms: +r.ms.toFixed(1), width: img.width, height: img.height, vs_ours: decoder === 'ours (image crate in wasm)' ? null : diff(ref, img) }));
  line('ours (image crate in wasm)', ours, ref);
  if (!isPng && jpeg) {
    const r = await time(() => jpeg.decode(bytes, { useTArray: true, formatAsRGBA: true, maxMemoryUsageInMB: 2048 }));
    line('jpeg-js', r, { width: r.out.width, height: r.out.height, rgba: r.out.data });
  }
  if (isPng && png) {
    const r = await time(() => png.PNG.sync.read(bytes));
    line('pngjs', r, { width: r.out.width, height: r.out.height, rgba: r.out.data });
  }
  if (sharp) {
    const r = await time(() => sharp(bytes).rotate().ensureAlpha().raw().toBuffer({ resolveWithObject: true }));
    line('sharp (libvips, .rotate())', r, { width: r.out.info.width, height: r.out.info.height, rgba: r.out.data });
  }
}
