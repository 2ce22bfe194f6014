// Shared by the e2e test and scripts/bench-web.mjs: Chromium flags and the gauge-invariant
// rotation error (same maths as www/grid.js, kept independent of the page on purpose).
import assert from 'node:assert/strict';

// playwright-core adds --headless itself (headless: true).
export const CHROMIUM_ARGS = [
  '--no-sandbox',
  '--disable-gpu',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
  '--disable-quic',
  '--disable-dev-shm-usage',
  '--disable-default-apps',
  '--disable-extensions',
  // WebGL without a GPU: SwiftShader (the viewer falls back to Canvas 2D if this is refused).
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
];

function quatToMatrix([w, x, y, z]) {
  const n = Math.hypot(w, x, y, z);
  [w, x, y, z] = [w / n, x / n, y / n, z / n];
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
}
const mul = (A, B) => A.map((r, i) => [0, 1, 2].map((j) => A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j]));
const tr = (A) => [0, 1, 2].map((i) => [0, 1, 2].map((j) => A[j][i]));
const angleDeg = (M) => (Math.acos(Math.max(-1, Math.min(1, (M[0][0] + M[1][1] + M[2][2] - 1) / 2))) * 180) / Math.PI;

export function rotationRms(est, truth) {
  const E = new Map(est.images.map((im) => [im.name, quatToMatrix(im.q)]));
  const errs = [];
  for (let i = 0; i < truth.images.length; i++) {
    for (let j = i + 1; j < truth.images.length; j++) {
      const a = truth.images[i], b = truth.images[j];
      assert.ok(E.has(a.name) && E.has(b.name), `estimate lacks ${a.name} or ${b.name}`);
      const relT = mul(quatToMatrix(b.q), tr(quatToMatrix(a.q)));
      const relE = mul(E.get(b.name), tr(E.get(a.name)));
      errs.push(angleDeg(mul(relE, tr(relT))));
    }
  }
  return { rms: Math.sqrt(errs.reduce((s, e) => s + e * e, 0) / errs.length), max: Math.max(...errs), n: errs.length };
}


/** A minimal JPEG (SOI, APP1 Exif with IFD0 → ExifIFD, EOI) carrying the given EXIF tags. */
export function jpegWithExif(tags, littleEndian = true) {
  // entries: [tag, type, count, value] with type 3 SHORT, 4 LONG or 5 RATIONAL ([num, den])
  const exifEntries = tags;
  const ifd0Size = 2 + 12 + 4;
  const exifIfdOff = 8 + ifd0Size;
  const exifIfdSize = 2 + 12 * exifEntries.length + 4;
  let dataOff = exifIfdOff + exifIfdSize;
  const tiff = new DataView(new ArrayBuffer(dataOff + 8 * exifEntries.length));
  const le = littleEndian;
  tiff.setUint16(0, le ? 0x4949 : 0x4d4d);
  tiff.setUint16(2, 42, le);
  tiff.setUint32(4, 8, le);
  tiff.setUint16(8, 1, le);
  tiff.setUint16(10, 0x8769, le);
  tiff.setUint16(12, 4, le);
  tiff.setUint32(14, 1, le);
  tiff.setUint32(18, exifIfdOff, le);
  tiff.setUint32(22, 0, le);
  tiff.setUint16(exifIfdOff, exifEntries.length, le);
  exifEntries.forEach(([tag, type, value], k) => {
    const e = exifIfdOff + 2 + 12 * k;
    tiff.setUint16(e, tag, le);
    tiff.setUint16(e + 2, type, le);
    tiff.setUint32(e + 4, 1, le);
    if (type === 3) tiff.setUint16(e + 8, value, le);
    else if (type === 4) tiff.setUint32(e + 8, value, le);
    else {
      tiff.setUint32(e + 8, dataOff, le);
      tiff.setUint32(dataOff, value[0], le);
      tiff.setUint32(dataOff + 4, value[1], le);
      dataOff += 8;
    }
  });
  const tiffBytes = new Uint8Array(tiff.buffer);
  const app1Len = 2 + 6 + tiffBytes.length;
  const out = new Uint8Array(2 + 2 + app1Len + 2);
  out.set([0xff, 0xd8, 0xff, 0xe1, app1Len >> 8, app1Len & 255, 0x45, 0x78, 0x69, 0x66, 0, 0], 0);
  out.set(tiffBytes, 12);
  out.set([0xff, 0xd9], out.length - 2);
  return out.buffer;
}


/** mulberry32: a small seeded generator, so a failure of a random corpus can be replayed. */
export function rng(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}
