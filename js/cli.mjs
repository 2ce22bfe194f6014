#!/usr/bin/env node
// spheremosaic's command line for Node (no Rust needed): align, render and stitch with the native
// CLI's arguments, over the JS library (js/node.mjs; the wasm core with the native codecs).
//
//   node js/cli.mjs align IMAGES... [--init cameras.json|project.pto | --grid ROWS --hfov DEG] -o cameras.json
//   node js/cli.mjs render cameras.json IMAGES_DIR -o pano.jpg [--width N]
//   node js/cli.mjs stitch IMAGES... [--init ... | --grid ... --hfov ...] -o pano.jpg [--cameras-out cams.json]
//   (neither --init nor --grid: the photos place themselves, --hfov or their EXIF a hint)
//
// Same flags and defaults as `spheremosaic align|render|stitch --help`: the alignment runs on
// copies at most 1536 pixels long (--align-max-side), on one thread, and the cameras agree with
// the native CLI's (to 1e-6° on the test sets, whose photos are smaller than that). Exit status 0 on success, 1 on any error (printed in plain words), 2 on bad usage,
// 3 with --strict when the verdict on the cameras is not "good".
import { realpathSync } from 'node:fs';
import { basename, dirname, extname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { parseArgs } from 'node:util';
import { checkOutput, MAX_CAMERAS_BYTES, readRegular, writeOutput } from './files.mjs';
import { abortError, renderSettings } from './job.mjs';
import { align, core, encodeImage, readPhotos, renderCameras } from './node.mjs';
import { LENSES } from './job.mjs';

const USAGE = `spheremosaic (Node) — 360° panoramas from overlapping photos taken from one point

usage:
  node js/cli.mjs align IMAGES... [--init cameras.json|project.pto | --grid "PITCH:COUNT[:YAW0[:STEP]],..." --hfov DEG] -o cameras.json [options]
  node js/cli.mjs render cameras.json IMAGES_DIR -o pano.jpg|pano.png [render options]
  node js/cli.mjs stitch IMAGES... [--init ... | --grid ... --hfov ...] -o pano.jpg [--cameras-out cams.json] [options]

IMAGES are files, or one folder (with --grid: its PNG/JPEG files in name order, numbered row by
row; with --init: the files the cameras name). With neither --init nor --grid the photos place
themselves (any order; --hfov DEG, else their EXIF focal length, a hint).

alignment options (defaults as the native CLI's):
  --levels N  --iterations N (30)  --tolerance X (1e-5)  --sigma-fine PX (0.5)  --sigma-coarse PX (4)
  --lens rectilinear|fisheye|equisolid|stereographic|orthographic (the lens's projection; fisheye = equidistant)
  --intrinsics joint|alternate|fixed  --fix-focal  --focal shared|per-photo  --refine-principal-point
  --distortion k1|none|k1k2  --stride N  --focal-sweep X  --no-photometric  --no-vignetting
  --huber X (1.345)  --search-range DEG  --max-step DEG  --fov-uncertain X  --base N  -q|--quiet  -v|--verbose
  --align-max-side N|full (1536)  align on copies at most N pixels long; cameras.json stays in the photos' pixels
  --strict  exit with status 3 unless the verdict on the cameras is "good" (the outputs are written either way)
render options:
  --width N (default: the photos' own detail, the sphere 2π f wide; a JPEG holds the covered part)
  --native-scale  --projection equirect|cylindrical|cubemap  --blend multiband|feather
  --level  --yaw D --pitch D --roll D  --no-exposure  --region X,Y,W,H  --seam I,J[,SIZE]
`;

const ALIGN_FLAGS = {
  method: { type: 'string' },
  levels: { type: 'string' },
  iterations: { type: 'string' },
  tolerance: { type: 'string' },
  'sigma-fine': { type: 'string' },
  'sigma-coarse': { type: 'string' },
  intrinsics: { type: 'string' },
  'fix-focal': { type: 'boolean' },
  'refine-principal-point': { type: 'boolean' },
  focal: { type: 'string' },
  stride: { type: 'string' },
  'focal-sweep': { type: 'string' },
  'no-photometric': { type: 'boolean' },
  'no-vignetting': { type: 'boolean' },
  huber: { type: 'string' },
  distortion: { type: 'string' },
  'search-range': { type: 'string' },
  'max-step': { type: 'string' },
  'fov-uncertain': { type: 'string' },
  base: { type: 'string' },
  'align-max-side': { type: 'string' },
  quiet: { type: 'boolean', short: 'q' },
  verbose: { type: 'boolean', short: 'v' },
  strict: { type: 'boolean' },
};
const INPUT_FLAGS = { init: { type: 'string' }, grid: { type: 'string' }, hfov: { type: 'string' }, lens: { type: 'string' } };
const RENDER_FLAGS = {
  width: { type: 'string' },
  projection: { type: 'string' },
  blend: { type: 'string' },
  level: { type: 'boolean' },
  yaw: { type: 'string' },
  pitch: { type: 'string' },
  roll: { type: 'string' },
  'no-exposure': { type: 'boolean' },
  'native-scale': { type: 'boolean' },
  region: { type: 'string' },
  seam: { type: 'string' },
};
const OUT = { output: { type: 'string', short: 'o' }, help: { type: 'boolean', short: 'h' } };

class UsageError extends Error {}

const num = (v, flag) => {
  const x = Number(v);
  if (v === undefined || v === '' || !Number.isFinite(x)) throw new UsageError(`--${flag} '${v}': expected a number`);
  return x;
};
const whole = (v, flag) => {
  const x = num(v, flag);
  if (!Number.isInteger(x) || x < 0) throw new UsageError(`--${flag} '${v}': expected a whole number`);
  return x;
};
const list = (v, flag) => v.split(',').map((s) => whole(s.trim(), flag));

/** The core's alignment options (AlignOptions keys) for the flags given; the core checks them. */
/** The native CLI's default working size (`pipeline::DEFAULT_ALIGN_MAX_SIDE`). */
export const DEFAULT_ALIGN_MAX_SIDE = 1536;

/** `--align-max-side N|full` (default as the native CLI's) → the library's `alignMaxSide`. */
export function alignMaxSide(f) {
  const v = f['align-max-side'];
  if (v === undefined) return DEFAULT_ALIGN_MAX_SIDE;
  if (v === 'full') return 'full';
  const n = Number(v);
  if (!Number.isInteger(n) || n < 64) throw new UsageError(`--align-max-side ${v}: give a whole number of pixels, at least 64, or full`);
  return n;
}

export function alignOptions(f) {
  const o = {};
  if (f.method !== undefined && f.method !== 'global') {
    throw new UsageError(f.method === 'local' ? '--method local (the pairwise baseline) is in the native CLI only; this one runs the global method' : `--method '${f.method}': use global`);
  }
  if (f.levels !== undefined) o.levels = whole(f.levels, 'levels');
  if (f.iterations !== undefined) o.max_iterations = whole(f.iterations, 'iterations');
  if (f.tolerance !== undefined) o.tolerance = num(f.tolerance, 'tolerance');
  if (f['sigma-fine'] !== undefined || f['sigma-coarse'] !== undefined) {
    o.band_pass = {};
    if (f['sigma-fine'] !== undefined) o.band_pass.sigma_fine = num(f['sigma-fine'], 'sigma-fine');
    if (f['sigma-coarse'] !== undefined) o.band_pass.sigma_coarse = num(f['sigma-coarse'], 'sigma-coarse');
  }
  if (f.intrinsics !== undefined) o.intrinsics = f.intrinsics;
  if (f['fix-focal']) o.refine_focal = false;
  if (f['refine-principal-point']) o.refine_principal_point = true;
  if (f.focal !== undefined) {
    if (!['shared', 'per-photo'].includes(f.focal)) throw new UsageError(`--focal '${f.focal}': use shared or per-photo`);
    o.per_photo_focal = f.focal === 'per-photo';
  }
  if (f.stride !== undefined) o.stride = whole(f.stride, 'stride');
  if (f['focal-sweep'] !== undefined) o.focal_sweep = num(f['focal-sweep'], 'focal-sweep');
  if (f['no-photometric']) o.photometric = false;
  if (f['no-vignetting']) o.vignetting = false;
  if (f.huber !== undefined) o.huber = num(f.huber, 'huber');
  if (f.distortion !== undefined) o.refine_distortion = f.distortion;
  if (f['search-range'] !== undefined) o.search_range_deg = num(f['search-range'], 'search-range');
  if (f['max-step'] !== undefined) o.max_step_deg = num(f['max-step'], 'max-step');
  if (f['fov-uncertain'] !== undefined) o.fov_uncertainty = num(f['fov-uncertain'], 'fov-uncertain');
  if (f.base !== undefined) o.base_image = whole(f.base, 'base');
  return o;
}

/** The library's render settings for the flags given (the native CLI's defaults otherwise). */
export function renderOptions(f) {
  // As natively: without --width, the photos' own detail (2π f around).
  const s = { width: f.width === undefined || f['native-scale'] ? 'native' : whole(f.width, 'width') };
  if (f.projection !== undefined) s.projection = f.projection;
  if (f.blend !== undefined) s.blend = f.blend;
  if (f.level) s.level = true;
  for (const k of ['yaw', 'pitch', 'roll']) if (f[k] !== undefined) s[k] = num(f[k], k);
  if (f['no-exposure']) s.exposure = false;
  if (f.region !== undefined) {
    const v = list(f.region, 'region');
    if (v.length !== 4) throw new UsageError(`--region '${f.region}': expected X,Y,W,H`);
    s.region = v;
  }
  if (f.seam !== undefined) {
    const v = list(f.seam, 'seam');
    if (v.length !== 2 && v.length !== 3) throw new UsageError(`--seam '${f.seam}': expected I,J or I,J,SIZE`);
    s.seam = v;
  }
  return s;
}

/** cameras.json text, or a Hugin project when the file ends in .pto (as the native CLI reads: a regular file, at most 64 MiB, UTF-8). */
async function readCameras(path) {
  const bytes = await readRegular(path, { cap: MAX_CAMERAS_BYTES, what: 'cameras' });
  let text;
  try {
    text = new TextDecoder('utf-8', { fatal: true }).decode(bytes);
  } catch {
    throw new Error(`Could not read “${path}” (the cameras): not UTF-8 text.`);
  }
  return /\.pto$/i.test(path) ? (await core()).camerasFromPto(text) : text;
}

/** The photos and the start the input flags describe. */
async function input(positionals, f) {
  const { photos, start } = await inputAs(positionals, f);
  if (f.lens === undefined) return { photos, start };
  if (!LENSES.includes(f.lens)) throw new UsageError(`--lens '${f.lens}': use ${LENSES.filter((l) => l !== 'equidistant').join(', ')} (fisheye = equidistant)`);
  if (start.init === undefined) return { photos, start: { ...start, lens: f.lens } };
  // As natively: a lens given replaces the cameras file's.
  const cams = JSON.parse(start.init);
  cams.intrinsics = { ...cams.intrinsics, lens: f.lens === 'fisheye' ? 'equidistant' : f.lens };
  return { photos, start: { init: JSON.stringify(cams) } };
}

/** The photos and where the alignment starts (--init, --grid, or neither), as the flags say. */
async function inputAs(positionals, f) {
  if (!positionals.length) throw new UsageError('give the photos: files, or one folder');
  if (f.init !== undefined && f.grid !== undefined) throw new UsageError('give either --init or --grid, not both');
  if (f.init !== undefined) {
    const init = await readCameras(f.init);
    let names;
    try {
      names = JSON.parse(init).images.map((e) => e.name);
    } catch {
      names = undefined; // the core says what is wrong with it
    }
    return { photos: await readPhotos(positionals, names), start: { init } };
  }
  if (f.grid === undefined) {
    // Neither: automatic placement, as the native CLI (--hfov a hint, else the files' EXIF).
    return { photos: await readPhotos(positionals), start: f.hfov === undefined ? {} : { hfov: num(f.hfov, 'hfov') } };
  }
  if (f.hfov === undefined) throw new UsageError('with --grid, give the field of view: --hfov DEG (or leave out --grid: the photos place themselves)');
  return { photos: await readPhotos(positionals), start: { grid: f.grid, hfov: num(f.hfov, 'hfov') } };
}

/** A progress line on stderr (one line, rewritten, on a terminal; every iteration with -v). */
function progress(f) {
  if (f.quiet) return undefined;
  const tty = process.stderr.isTTY;
  return (p) => {
    if (p.phase === 'placing') {
      if (p.stage === 'placed') return;
      const line = `placing the photos: ${p.stage} ${p.step}/${p.steps}`;
      if (f.verbose) process.stderr.write(`${tty ? '\r\x1b[K' : ''}${line}\n`);
      else if (tty) process.stderr.write(`\r\x1b[K${line}`);
      return;
    }
    if (p.phase !== 'aligning') return;
    const line = `level ${p.levels - p.level}/${p.levels} iteration ${p.iteration} objective ${p.objective.toExponential(4)} step ${p.step_deg.toFixed(4)}° f ${p.focal.toFixed(2)}${p.accepted ? '' : ' (rejected)'}`;
    if (f.verbose) process.stderr.write(`${tty ? '\r\x1b[K' : ''}${line}\n`);
    else if (tty) process.stderr.write(`\r\x1b[K${line}`);
  };
}

async function alignCommand(positionals, f, signal) {
  const { photos, start } = await input(positionals, f);
  const t0 = performance.now();
  const job = await align(photos, { ...start, options: alignOptions(f), alignMaxSide: alignMaxSide(f), onProgress: progress(f), signal });
  if (!f.quiet && process.stderr.isTTY) process.stderr.write('\r\x1b[K');
  if (job.placement) printPlacement(job.placement, job.cameras);
  for (const n of job.notes) console.error(n);
  console.error(`aligned ${job.cameras.images.length} images in ${((performance.now() - t0) / 1000).toFixed(2)} s (global method), f = ${job.cameras.intrinsics.f.toFixed(2)}`);
  // (the verdict is among the core's notes, where the native CLI prints it: once)
  return job;
}

/** The exit code: 0, or 3 with --strict unless the verdict is good (as the native CLI). */
export function strictExit(cameras, strict) {
  return strict && cameras.verdict?.status !== 'good' ? 3 : 0;
}

/** What placing the photos by themselves found and left out (the native CLI's lines). */
function printPlacement(last, cams) {
  const p = cams.placement ?? {};
  const seconds = Number(p.wall_s ?? 0).toFixed(2);
  console.error(`placed ${last.placed} of ${last.photos} photos from the photos alone in ${seconds} s: focal length ${Number(p.focal ?? last.focal).toFixed(1)} px (horizontal field of view ${last.hfov_deg.toFixed(1)}°, ${p.fov_source ?? 'found from the photos'}), ${p.pairs_kept ?? '?'} overlapping pairs`);
  for (const e of cams.images) {
    if (e.placed === false) console.error(`left out: ${e.name}: ${e.unplaced_reason ?? 'it matches none of the placed photos'}`);
  }
}

/** Whole or not at all (js/files.mjs): a kill or a full disk leaves the old file or the new one. */
const write = writeOutput;

const FACES = ['front', 'right', 'back', 'left', 'up', 'down'];
/** The cube map's face files for `output` (NAME_front.jpg …), as the native CLI names them. */
const facePath = (output, face) => join(dirname(output), `${basename(output, extname(output))}_${face}${extname(output).toLowerCase()}`);

/**
 * Every output checked before any work, as natively (`pipeline::codec::check_output`): images
 * by their extension, no special file replaced, the folder made and writable.
 */
async function checkOutputs(cmd, f) {
  const s = cmd === 'align' ? null : renderOptions(f);
  const image = cmd !== 'align';
  const outputs = s?.projection === 'cubemap' ? FACES.map((face) => facePath(f.output, face)) : [f.output];
  if (image && !['.png', '.jpg', '.jpeg'].includes(extname(f.output).toLowerCase())) throw new UsageError(`output '${f.output}' must end in .png or .jpg`);
  for (const o of outputs) await checkOutput(o, { image });
  if (f['cameras-out']) await checkOutput(f['cameras-out']);
  // The render's settings as the core will check them (a width beyond its limit, a projection
  // misspelt), so that `stitch` refuses them before the alignment.
  if (s) (await core()).checkRenderSettings(renderSettings(settingsFor(f.output, s)), true);
}

/**
 * The render settings for `output`: an equirectangular JPEG of the whole mosaic is rendered
 * covered (only the part the photos cover, the whole sphere never held), as natively.
 */
function settingsFor(output, s) {
  const ext = extname(output).slice(1).toLowerCase();
  const covered = ['jpg', 'jpeg'].includes(ext) && (s.projection ?? 'equirect') === 'equirect' && s.region === undefined && s.seam === undefined;
  // (and encoded in the core: its pixels never copied out to JS and back)
  return covered ? { ...s, covered: true, jpeg: true } : s;
}

/** Writes a render as the native CLI does: by the extension; a JPEG sphere with GPano; cube faces. */
async function writeRender(img, output, s) {
  const ext = extname(output).slice(1).toLowerCase();
  if (img.faces) {
    const stem = basename(output, extname(output));
    for (const face of img.faces) await write(facePath(output, face.name), await encodeImage(face, ext));
    console.error(`rendered six ${img.faces[0].width}×${img.faces[0].height} cube faces → ${stem}_*.${ext}`);
    return;
  }
  // A window (--region/--seam) is not a full sphere: no GPano, as natively.
  const window = s.region !== undefined || s.seam !== undefined;
  await write(output, await encodeImage(img, ext, { gpano: !window && (s.projection ?? 'equirect') === 'equirect' }));
  for (const n of img.notes) console.error(n);
  if (img.levelledDeg != null) console.error(`levelled the horizon (tilt ${img.levelledDeg.toFixed(2)}°)`);
  const c = img.crop;
  console.error(c ? `rendered ${c.fullWidth}×${c.fullHeight} (${img.blend}; covered part ${c.width}×${c.height} written) → ${output}` : `rendered ${img.width}×${img.height} (${img.blend}) → ${output}`);
}

export async function main(argv, signal) {
  const [cmd, ...rest] = argv;
  const spec = {
    align: { ...INPUT_FLAGS, ...ALIGN_FLAGS, ...OUT },
    render: { ...RENDER_FLAGS, ...OUT },
    stitch: { ...INPUT_FLAGS, ...ALIGN_FLAGS, ...RENDER_FLAGS, ...OUT, 'cameras-out': { type: 'string' } },
  }[cmd];
  if (!spec) {
    if (cmd === undefined || cmd === '--help' || cmd === '-h' || cmd === 'help') {
      process.stdout.write(USAGE);
      return 0;
    }
    throw new UsageError(`unknown command '${cmd}': use align, render or stitch (the native CLI has the others)`);
  }
  let parsed;
  try {
    parsed = parseArgs({ args: rest, options: spec, allowPositionals: true, strict: true });
  } catch (e) {
    throw new UsageError(e.message);
  }
  const { values: f, positionals } = parsed;
  if (f.help) {
    process.stdout.write(USAGE);
    return 0;
  }
  if (!f.output) throw new UsageError('give the output file with -o');
  if (cmd === 'render' && positionals.length !== 2) throw new UsageError('render takes cameras.json and the folder of its photos');
  await checkOutputs(cmd, f);
  if (cmd === 'align') {
    const job = await alignCommand(positionals, f, signal);
    await write(f.output, job.camerasJson);
    job.close();
    console.error(`wrote ${f.output}`);
    return strictExit(job.cameras, f.strict);
  } else if (cmd === 'render') {
    const [camerasPath, dir] = positionals;
    const cameras = await readCameras(camerasPath);
    let names;
    try {
      names = JSON.parse(cameras).images.map((e) => e.name);
    } catch (e) {
      throw new Error(`'${camerasPath}' is not a cameras.json: ${e.message}`);
    }
    const s = renderOptions(f);
    const photos = await readPhotos([dir], names);
    const img = await interruptible(signal, () => renderCameras(cameras, photos, settingsFor(f.output, s)));
    await writeRender(img, f.output, s);
  } else {
    const s = renderOptions(f);
    const job = await alignCommand(positionals, f, signal);
    if (f['cameras-out']) await write(f['cameras-out'], job.camerasJson);
    const img = await interruptible(signal, () => job.render(settingsFor(f.output, s)));
    job.close();
    await writeRender(img, f.output, s);
    return strictExit(job.cameras, f.strict);
  }
  return 0;
}

/**
 * Runs a render (one long call into wasm, during which no signal handler can run) with Ctrl-C's
 * default action back: the process ends at once, and nothing has been written yet (every write is
 * whole or not at all). Only when run as the CLI (`signal` given); an abort seen after it stops
 * before anything is written.
 */
async function interruptible(signal, work) {
  if (!signal) return work();
  if (signal.aborted) throw abortError(signal);
  const handlers = process.listeners('SIGINT');
  process.removeAllListeners('SIGINT');
  let out;
  try {
    out = await work();
  } finally {
    for (const h of handlers) process.on('SIGINT', h);
  }
  if (signal.aborted) throw abortError(signal);
  return out;
}

const isMain = () => {
  try {
    return realpathSync(process.argv[1]) === fileURLToPath(import.meta.url);
  } catch {
    return false;
  }
};
if (process.argv[1] && isMain()) {
  const ac = new AbortController();
  process.once('SIGINT', () => ac.abort());
  try {
    process.exitCode = await main(process.argv.slice(2), ac.signal);
  } catch (e) {
    if (e instanceof UsageError) {
      console.error(`error: ${e.message}\n\n${USAGE}`);
      process.exitCode = 2;
    } else {
      console.error(`error: ${e.message}`);
      process.exitCode = 1;
    }
  }
}
