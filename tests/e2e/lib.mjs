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

