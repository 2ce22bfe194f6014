// The page's EXIF reader (www/exif.js) on hostile bytes (issue 19): random buffers, and valid EXIF
// JPEGs with bytes flipped, cut short, or with huge counts and offsets, never throw, never hang
// and give only plain values; the field of view they lead to is null or a finite angle of
// 0–180°. A seeded generator, so a failure replays (SPHEREMOSAIC_EXIF_SEED, _N).
//
//   node --test tests/e2e/exif-fuzz.test.mjs
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseExif, hfovFromExif } from '../../www/exif.js';
import { jpegWithExif, rng } from './lib.mjs';

const SEED = Number(process.env.SPHEREMOSAIC_EXIF_SEED || 19);
const N = Number(process.env.SPHEREMOSAIC_EXIF_N || 3000);

const VALID = [
  jpegWithExif([[0xa405, 3, 24]]),
  jpegWithExif([[0xa405, 3, 24]], false),
  jpegWithExif([[0x920a, 5, [40, 10]], [0xa20e, 5, [1000, 1]], [0xa210, 3, 3], [0xa002, 4, 4000], [0xa405, 3, 99]]),
  jpegWithExif([[0x920a, 5, [40, 10]], [0xa20e, 5, [1000, 1]], [0xa210, 3, 3], [0xa002, 4, 4000]], false),
];

/** One hostile buffer: random bytes behind a JPEG/APP1/Exif prefix, or a valid file mutated. */
function hostile(r) {
  const kind = Math.floor(r() * 4);
  if (kind === 0) {
    const n = Math.floor(r() * 600);
    const b = new Uint8Array(n).map(() => Math.floor(r() * 256));
    // Half of them start like an EXIF JPEG, so the TIFF reader is reached.
    if (r() < 0.5 && n >= 12) b.set([0xff, 0xd8, 0xff, 0xe1, b[4], b[5], 0x45, 0x78, 0x69, 0x66, 0, 0]);
    if (r() < 0.5 && n >= 16) b.set(r() < 0.5 ? [0x49, 0x49, 42, 0] : [0x4d, 0x4d, 0, 42], 12);
    return b.buffer;
  }
  const src = new Uint8Array(VALID[Math.floor(r() * VALID.length)]);
  let b = src.slice();
  if (kind === 1) {
    // flip 1–8 bytes anywhere
    for (let k = 1 + Math.floor(r() * 8); k > 0; k--) b[Math.floor(r() * b.length)] = Math.floor(r() * 256);
  } else if (kind === 2) {
    // cut short
    b = b.slice(0, Math.floor(r() * b.length));
  } else {
    // the largest counts, offsets and lengths at random fields of the TIFF and the segment
    const dv = new DataView(b.buffer);
    for (let k = 1 + Math.floor(r() * 4); k > 0; k--) {
      const at = Math.floor(r() * (b.length - 4));
      dv.setUint32(at, r() < 0.5 ? 0xffffffff : Math.floor(r() * 2 ** 32));
    }
    if (r() < 0.3) dv.setUint16(4, Math.floor(r() * 65536)); // the APP1 length
  }
  return b.buffer;
}

test('EXIF reader: random and mutated bytes never throw, hang, or give odd values', () => {
  const r = rng(SEED);
  let fields = 0;
  let slowest = 0;
  for (let k = 0; k < N; k++) {
    const buf = hostile(r);
    const t0 = performance.now();
    let exif;
    assert.doesNotThrow(() => {
      exif = parseExif(buf);
    }, `case ${k} (seed ${SEED}) threw`);
    slowest = Math.max(slowest, performance.now() - t0);
    assert.equal(typeof exif, 'object');
    for (const [key, v] of Object.entries(exif)) {
      fields++;
      assert.ok(typeof v === 'number' || typeof v === 'string', `case ${k}: ${key} is ${typeof v}`);
      if (typeof v === 'string') assert.ok(v.length <= buf.byteLength, `case ${k}: ${key} longer than the file`);
    }
    for (const [w, h] of [[4000, 3000], [3000, 4000], [1, 1]]) {
      const g = hfovFromExif(exif, w, h);
      if (g !== null) {
        assert.ok(Number.isFinite(g.hfov) && g.hfov >= 0 && g.hfov <= 180, `case ${k}: hfov ${g.hfov}`);
        assert.equal(typeof g.source, 'string');
      }
    }
  }
  // Each buffer is at most a few hundred bytes: a case taking a second would be a loop gone wrong.
  assert.ok(slowest < 1000, `slowest case ${slowest.toFixed(1)} ms`);
  // The corpus must reach the reader's fields, or it proves little.
  assert.ok(fields > N / 10, `only ${fields} fields read over ${N} cases`);
  console.log(`exif corpus: ${N} hostile buffers (seed ${SEED}), ${fields} fields read, slowest ${slowest.toFixed(2)} ms`);
});

test('EXIF reader: the longest chain of IFD pointers a segment holds is followed to its end', () => {
  // An APP1 segment is at most 64 KiB: 3600 IFDs of one entry each, ExifIFDPointer to the next,
  // the tag the page wants in the last: the reader recurses 3600 deep without overflowing.
  const n = 3600;
  const tiffLen = 8 + n * 18;
  const b = new Uint8Array(12 + tiffLen);
  b.set([0xff, 0xd8, 0xff, 0xe1, (tiffLen + 8) >> 8, (tiffLen + 8) & 255, 0x45, 0x78, 0x69, 0x66, 0, 0]);
  assert.ok(tiffLen + 8 <= 0xffff);
  const dv = new DataView(b.buffer, 12);
  dv.setUint16(0, 0x4949);
  dv.setUint16(2, 42, true);
  dv.setUint32(4, 8, true);
  for (let i = 0; i < n; i++) {
    const off = 8 + i * 18;
    dv.setUint16(off, 1, true);
    const last = i + 1 === n;
    // the last IFD holds the tag the page wants; the others point on
    dv.setUint16(off + 2, last ? 0xa405 : 0x8769, true);
    dv.setUint16(off + 4, last ? 3 : 4, true);
    dv.setUint32(off + 6, 1, true);
    dv.setUint32(off + 10, last ? 24 : off + 18, true);
  }
  assert.deepEqual(parseExif(b.buffer), { FocalLengthIn35mmFilm: 24 });
});
