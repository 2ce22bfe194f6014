#!/usr/bin/env node
// Times the alignment through the wasm API in Node (single-threaded, SIMD128 build) and, with
// --native, the native benchmark on the same set in the same run, and prints the figures as JSON:
// total alignment time, time per pyramid level, iterations, pixel terms, ns per term (wall and
// process CPU), wasm linear memory and process RSS peaks, rotation RMS (all pairs) and focal error,
// medians of --runs runs, and the wasm/native ratio.
//
//   npm run build          # pkg/ (or build elsewhere and pass --pkg DIR)
//   node scripts/bench-wasm.mjs [--pkg DIR] [--runs 3] [--dir SET_DIR]
//                               [--native target/release/examples/bench [--set 28]]
//
// Without --dir the 28-image set (-30:8,0:12,30:8, 640×480, hfov 60, seed 1) is drawn inside wasm by
// synthSample — the same images `cargo run --release --example bench` aligns. --dir reads a set
// written by `bench --export DIR --set NAME` (raw RGBA img_###.rgba + init.json + truth.json), for
// the sets synthSample does not draw (100 images). The native figures come from
// `bench --child SET --runs N` (one thread and rayon).
import { readFileSync, readdirSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { spawnSync } from 'node:child_process';
import { cpus, loadavg } from 'node:os';
import { pathToFileURL } from 'node:url';
import { rotationRms } from '../tests/e2e/lib.mjs';

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const pkg = resolve(opt('--pkg', 'pkg'));
const runs = Number(opt('--runs', 3));
const dir = opt('--dir');
const native = opt('--native');
const setName = opt('--set', '28');

const median = (v) => {
  const s = [...v].sort((a, b) => a - b);
  const n = s.length;
  return n % 2 ? s[(n - 1) / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
};

const glue = await import(pathToFileURL(join(pkg, 'spheremosaic.js')).href);
const exports = glue.initSync({ module: readFileSync(join(pkg, 'spheremosaic_bg.wasm')) });
const wasmMiB = () => exports.memory.buffer.byteLength / 2 ** 20;

// The set: images [{name, width, height, rgba}], init and truth (cameras.json text / objects).
let images, initText, truth, synthMs = 0;
if (dir) {
  initText = readFileSync(join(dir, 'init.json'), 'utf8');
  truth = JSON.parse(readFileSync(join(dir, 'truth.json'), 'utf8'));
  const init = JSON.parse(initText);
  images = init.images.map((e) => ({
    name: e.name,
    width: e.width,
    height: e.height,
    rgba: new Uint8Array(readFileSync(join(dir, e.name.replace(/\.png$/, '.rgba')))),
  }));
} else {
  const t = performance.now();
  const s = glue.synthSample('-30:8,0:12,30:8', 60, 640, 480, 1);
  synthMs = performance.now() - t;
  images = s.images;
  initText = s.init;
  truth = JSON.parse(s.truth);
}

function alignOnce() {
  const m = new glue.Mosaic();
  for (const im of images) m.addImage(im.name, im.width, im.height, im.rgba);
  m.setInit(initText);
  const cpu0 = process.cpuUsage();
  const t0 = performance.now();
  m.start();
  const setupMs = performance.now() - t0;
  const levelMs = {};
  const levelIt = {};
  const levelTerms = {};
  let lastTerms = 0;
  let p;
  for (;;) {
    const t = performance.now();
    p = m.step();
    const dt = performance.now() - t;
    levelMs[p.level] = (levelMs[p.level] ?? 0) + dt;
    levelIt[p.level] = (levelIt[p.level] ?? 0) + 1;
    levelTerms[p.level] = (levelTerms[p.level] ?? 0) + (p.terms - lastTerms);
    lastTerms = p.terms;
    if (p.done) break;
  }
  const totalMs = performance.now() - t0;
  const cpu = process.cpuUsage(cpu0);
  const cams = JSON.parse(m.camerasJson());
  m.free();
  const err = rotationRms(cams, truth);
  return {
    total_s: totalMs / 1e3,
    setup_s: setupMs / 1e3,
    level_s: Object.fromEntries(Object.entries(levelMs).map(([k, v]) => [k, v / 1e3])),
    level_iterations: levelIt,
    level_terms: levelTerms,
    iterations: p.total_iterations,
    terms: p.terms,
    ns_per_term: (1e6 * totalMs) / p.terms,
    cpu_ns_per_term: (1e3 * (cpu.user + cpu.system)) / p.terms,
    rot_rms_deg: err.rms,
    rot_max_deg: err.max,
    focal_err_pct: 100 * (cams.intrinsics.f / truth.intrinsics.f - 1),
  };
}

const results = [];
for (let r = 0; r < runs; r++) results.push(alignOnce());
results.sort((a, b) => a.total_s - b.total_s);
const med = results[Math.floor(results.length / 2)];
const wasm = {
  ...med,
  total_s_median: median(results.map((r) => r.total_s)),
  total_s_all: results.map((r) => r.total_s),
  ns_per_term_median: median(results.map((r) => r.ns_per_term)),
  wasm_memory_peak_mib: wasmMiB(),
  process_rss_mib: process.memoryUsage().rss / 2 ** 20,
  synth_s: synthMs / 1e3,
};

const out = {
  set: dir ?? `synthSample 28 (-30:8,0:12,30:8, 640×480, hfov 60, seed 1)`,
  images: images.length,
  pkg,
  node: process.version,
  nproc: cpus().length,
  load: loadavg().map((x) => Math.round(x * 100) / 100),
  runs,
  wasm,
};

if (native) {
  const res = spawnSync(resolve(native), ['--child', setName, '--runs', String(runs)], { encoding: 'utf8', maxBuffer: 1 << 26 });
  const line = (res.stdout || '').split('\n').find((l) => l.startsWith('RESULT '));
  if (!line) throw new Error(`native bench failed: ${res.stderr}`);
  const n = JSON.parse(line.slice(7));
  const n1 = n.align['1t'];
  out.native = {
    total_s_median_1t: n1.total_s_median,
    total_s_median_rayon: n.align.par.total_s_median,
    ns_per_term_1t: n1.ns_per_term,
    iterations: n1.iterations,
    terms: n1.terms,
    kernel_ns_per_term_1t: n.kernel.l0_int_1t.ns_per_term,
    rot_rms_deg: n1.rot_rms_deg,
    focal_err_pct: n1.focal_err_pct,
    peak_rss_mib: n.peak_rss_mib,
  };
  out.wasm_over_native = {
    total_time: wasm.total_s_median / n1.total_s_median,
    ns_per_term: wasm.ns_per_term / n1.ns_per_term,
  };
}
console.log(JSON.stringify(out, null, 2));
