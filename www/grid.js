// Capture-grid helpers shared by the page (the worker uses the core's own parser for the
// real initial rotations; this one drives the editor and the preview).
//
// Grammar (same as the CLI's --grid): "PITCH:COUNT[:YAW0[:STEP]],..." — degrees, pitch up
// positive, yaw offset to the right positive. Image k of a row has yaw YAW0 + k·STEP, STEP
// 360/COUNT unless given (a partial pan); images are numbered row by row in the order given.
// Camera-to-world C = R_y(yaw) · R_x(pitch) (roll 0); world x right, y down, z forward.

// The grammar is the core's (`Grid::parse`, adjacency module), parsed here too because the editor
// needs instant feedback on the main thread, which does not load the wasm. The two must accept
// and refuse the same texts, with the same rows: tests/e2e/grid.test.mjs holds them equal (Rust
// is the reference). Hence the details below, where JS would otherwise be more lenient:
//   - rows split at ',' and fields at ':', each trimmed as Rust's str::trim does (Unicode
//     White_Space: U+0085 is trimmed, U+FEFF is not — unlike String.prototype.trim);
//   - empty rows are skipped ("0:8," and "0:8,,30:8" are fine), no rows at all is an error;
//   - numbers as Rust's f64::from_str, finite only: no 0x/0o/0b, no "Infinity";
//   - the count as Rust's usize::from_str: digits with an optional '+', so not "1e1" nor "5.".

const WS = '[\\t\\n\\v\\f\\r \\u0085\\u00a0\\u1680\\u2000-\\u200a\\u2028\\u2029\\u202f\\u205f\\u3000]';
const TRIM = new RegExp(`^${WS}+|${WS}+$`, 'g');
const rustTrim = (s) => s.replace(TRIM, '');
const FLOAT = /^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/;
const COUNT = /^\+?\d+$/;
/** Rust's `f64::from_str` for finite values (inf and nan are refused anyway); NaN when not one. */
const number = (s) => (FLOAT.test(s) ? Number(s) : NaN);

export function parseGrid(text) {
  const hint = 'rows look like PITCH:COUNT, PITCH:COUNT:YAW0 or PITCH:COUNT:YAW0:STEP in degrees, e.g. "0:8", "-30:8,0:12,30:8" or "0:6:0:20" for six photos 20° apart';
  const tokens = String(text ?? '').split(',').map(rustTrim).filter((t) => t !== '');
  if (!tokens.length) throw new Error('The grid is empty: give rows as PITCH:COUNT, for example "0:8" or "-30:8,0:12,30:8".');
  return tokens.map((t, i) => {
    const parts = t.split(':').map(rustTrim);
    const fail = (what) => {
      throw new Error(`Grid row ${i + 1} ("${t}"): ${what}; ${hint}.`);
    };
    if (parts.length < 2 || parts.length > 4) fail('it needs a pitch and a count');
    const pitch = number(parts[0]);
    if (!Number.isFinite(pitch)) fail(`the pitch "${parts[0]}" is not a number`);
    if (pitch < -90 || pitch > 90) fail('the pitch must be between −90° and 90°');
    const count = COUNT.test(parts[1]) ? Number(parts[1]) : NaN;
    if (!(count >= 1 && count <= 10000)) fail(`the count "${parts[1]}" must be a whole number of photos from 1 to 10000`);
    const yaw0 = parts.length >= 3 ? number(parts[2]) : 0;
    if (!Number.isFinite(yaw0)) fail(`the yaw offset "${parts[2]}" is not a number`);
    if (yaw0 < -360 || yaw0 > 360) fail('the yaw offset must be between −360° and 360°');
    if (parts.length < 4) return { pitch, count, yaw0 };
    const step = number(parts[3]);
    if (!(Number.isFinite(step) && Math.abs(step) >= 0.1 && Math.abs(step) <= 360)) {
      fail(`the yaw step "${parts[3]}" must be a number of degrees between −360 and 360, at least 0.1 either way`);
    }
    return { pitch, count, yaw0, step };
  });
}

/** Yaw between neighbouring photos of a row, degrees. */
export function rowStep(r) {
  return r.step ?? 360 / r.count;
}

export function formatGrid(rows) {
  return rows
    .map((r) => {
      if (r.step != null) return `${r.pitch}:${r.count}:${r.yaw0 || 0}:${r.step}`;
      return r.yaw0 ? `${r.pitch}:${r.count}:${r.yaw0}` : `${r.pitch}:${r.count}`;
    })
    .join(',');
}

export function gridCount(rows) {
  return rows.reduce((n, r) => n + r.count, 0);
}

/** Presets for n photos: one row; three rows (−30, 0, +30) split roughly 8/12/8; + zenith. */
export function presetRows(kind, n) {
  n = Math.max(1, n | 0);
  if (kind === 'row' || (kind === '3rows' && n < 3) || (kind === '3rows-zenith' && n < 4)) {
    return [{ pitch: 0, count: n, yaw0: 0 }]; // too few photos for rows: one row
  }
  if (kind === '3rows' || kind === '3rows-zenith') {
    const z = kind === '3rows-zenith' ? 1 : 0;
    const m = n - z;
    const mid = Math.max(1, Math.round((m * 12) / 28));
    const lo = Math.max(1, Math.floor((m - mid) / 2));
    const hi = Math.max(1, m - mid - lo);
    const rows = [
      { pitch: -30, count: lo, yaw0: 0 },
      { pitch: 0, count: mid, yaw0: 0 },
      { pitch: 30, count: hi, yaw0: 0 },
    ];
    if (z) rows.push({ pitch: 90, count: 1, yaw0: 0 });
    return rows;
  }
  return null;
}

/** Camera-to-world 3×3 (row-major array of rows) for one grid position. */
export function cameraToWorld(pitchDeg, yawDeg) {
  const p = (pitchDeg * Math.PI) / 180;
  const y = (yawDeg * Math.PI) / 180;
  const cp = Math.cos(p), sp = Math.sin(p), cy = Math.cos(y), sy = Math.sin(y);
  // R_y(y) · R_x(p)
  return [
    [cy, sy * sp, sy * cp],
    [0, cp, -sp],
    [-sy, cy * sp, cy * cp],
  ];
}

export function gridPoses(rows) {
  const poses = [];
  for (const r of rows) {
    for (let k = 0; k < r.count; k++) {
      const yaw = r.yaw0 + k * rowStep(r);
      poses.push({ pitch: r.pitch, yaw, C: cameraToWorld(r.pitch, yaw) });
    }
  }
  return poses;
}

/** World ray → (lon, lat) in radians; lon grows to the right (+x), lat up (−y). */
export function rayToLonLat([x, y, z]) {
  const n = Math.hypot(x, y, z) || 1;
  return [Math.atan2(x, z), Math.asin(Math.max(-1, Math.min(1, -y / n)))];
}

export function mulVec(C, v) {
  return [
    C[0][0] * v[0] + C[0][1] * v[1] + C[0][2] * v[2],
    C[1][0] * v[0] + C[1][1] * v[1] + C[1][2] * v[2],
    C[2][0] * v[0] + C[2][1] * v[1] + C[2][2] * v[2],
  ];
}

/** Quaternion [w,x,y,z] → world-to-camera R (row-major rows). */
export function quatToMatrix(q) {
  let [w, x, y, z] = q;
  const n = Math.hypot(w, x, y, z) || 1;
  w /= n; x /= n; y /= n; z /= n;
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
}

export function transpose(M) {
  return [0, 1, 2].map((i) => [0, 1, 2].map((j) => M[j][i]));
}

export function matMul(A, B) {
  return [0, 1, 2].map((i) => [0, 1, 2].map((j) => A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j]));
}

/** Angle (degrees) of the rotation matrix M. */
export function rotationAngleDeg(M) {
  const c = Math.max(-1, Math.min(1, (M[0][0] + M[1][1] + M[2][2] - 1) / 2));
  return (Math.acos(c) * 180) / Math.PI;
}

/**
 * Gauge-invariant rotation error between two camera sets (cameras.json objects): RMS and max
 * over all pairs (i<j) of the angle of (R_j R_iᵀ)_est · (R_j R_iᵀ)_trueᵀ, matched by name.
 */
export function relativeRotationError(est, truth) {
  const byName = new Map(est.images.map((im) => [im.name, quatToMatrix(im.q)]));
  const pairs = [];
  const T = truth.images.filter((im) => byName.has(im.name));
  for (let i = 0; i < T.length; i++) {
    for (let j = i + 1; j < T.length; j++) {
      const Ti = quatToMatrix(T[i].q), Tj = quatToMatrix(T[j].q);
      const Ei = byName.get(T[i].name), Ej = byName.get(T[j].name);
      const relT = matMul(Tj, transpose(Ti));
      const relE = matMul(Ej, transpose(Ei));
      pairs.push(rotationAngleDeg(matMul(relE, transpose(relT))));
    }
  }
  const rms = Math.sqrt(pairs.reduce((s, a) => s + a * a, 0) / Math.max(1, pairs.length));
  return { n: pairs.length, rms, max: Math.max(0, ...pairs), missing: truth.images.length - T.length };
}

/** The fraction (0…1) of photo `a`'s frame that photo `b` also sees (poses from gridPoses; t, tv: tan of the half fields of view). */
export function overlapFraction(a, b, t, tv) {
  const N = 12, M = 9;
  let inside = 0;
  for (let i = 0; i < N; i++) {
    for (let j = 0; j < M; j++) {
      const d = mulVec(a.C, [-t + (2 * t * (i + 0.5)) / N, -tv + (2 * tv * (j + 0.5)) / M, 1]);
      // camera b's coordinates: Cᵀ d
      const x = b.C[0][0] * d[0] + b.C[1][0] * d[1] + b.C[2][0] * d[2];
      const y = b.C[0][1] * d[0] + b.C[1][1] * d[1] + b.C[2][1] * d[2];
      const z = b.C[0][2] * d[0] + b.C[1][2] * d[1] + b.C[2][2] * d[2];
      if (z > 0 && Math.abs(x / z) < t && Math.abs(y / z) < tv) inside++;
    }
  }
  return inside / (N * M);
}

/**
 * How the grid's photos overlap at a field of view `hfovDeg` (across the frame) and frame aspect
 * `aspect` (height / width): for each row, the least overlap between neighbours (the last and
 * the first too when the row closes a full turn), and for each pair of consecutive rows the most.
 * → {rows: [{row, least, pair: [i, j]}], between: [{rows: [r, r + 1], most}]} (photo numbers from 0).
 */
export function gridOverlaps(rows, hfovDeg, aspect) {
  const t = Math.tan((hfovDeg * Math.PI) / 360);
  const tv = t * aspect;
  const poses = gridPoses(rows);
  const out = { rows: [], between: [] };
  let first = 0;
  const starts = rows.map((r) => { const s = first; first += r.count; return s; });
  rows.forEach((r, k) => {
    const s = starts[k];
    const closes = r.count > 2 && Math.abs(rowStep(r) * r.count - 360) < 1e-6;
    let least = Infinity, pair = null;
    for (let i = 0; i < r.count - 1 + (closes ? 1 : 0); i++) {
      const a = s + i, b = s + ((i + 1) % r.count);
      const f = Math.min(overlapFraction(poses[a], poses[b], t, tv), overlapFraction(poses[b], poses[a], t, tv));
      if (f < least) { least = f; pair = [a, b]; }
    }
    if (pair) out.rows.push({ row: k, least, pair });
    if (k > 0) {
      let most = 0;
      for (let i = starts[k - 1]; i < s; i++) for (let j = s; j < s + r.count; j++) most = Math.max(most, overlapFraction(poses[i], poses[j], t, tv));
      out.between.push({ rows: [k - 1, k], most });
    }
  });
  return out;
}
