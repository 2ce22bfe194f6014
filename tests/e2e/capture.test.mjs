// Capture on the phone (issue 30). Part 1, Node only: the orientation maths of
// www/capture-orientation.js (deviceorientation / orientation-sensor readings → the camera's
// heading, elevation and roll → cameras.json's q), checked against orientations worked out by hand
// and against the grid's own camera-to-world (www/grid.js), and by round trips.
//
//   node --test tests/e2e/capture.test.mjs    (part 2 below: the page in headless Chromium)
import { test, describe, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdtempSync, writeFileSync, readFileSync, rmSync } from 'node:fs';
import { execFileSync } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { crc32 as zipCrc32, zipStored } from '../../www/zip.js';
import * as O from '../../www/capture-orientation.js';
import { cameraToWorld as gridCameraToWorld } from '../../www/grid.js';
import { CHROMIUM_ARGS, rng, rotationRms } from './lib.mjs';

const near = (a, b, eps, what) => assert.ok(Math.abs(a - b) <= eps, `${what}: ${a} vs ${b}`);
const nearYaw = (a, b, eps, what) => assert.ok(Math.abs(O.yawDiff(a, b)) <= eps, `${what}: ${a} vs ${b}`);
const nearMat = (A, B, eps, what) => {
  for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) near(A[i][j], B[i][j], eps, `${what} [${i}][${j}]`);
};
const nearVec = (a, b, eps, what) => a.forEach((x, i) => near(x, b[i], eps, `${what} [${i}]`));
const aimIs = (aim, yaw, pitch, roll, what) => {
  nearYaw(aim.yaw_deg, yaw, 1e-9, `${what} yaw`);
  near(aim.pitch_deg, pitch, 1e-9, `${what} pitch`);
  nearYaw(aim.roll_deg, roll, 1e-9, `${what} roll`);
};

test('known phone orientations: upright facing north, turned, tilted, flat, landscape', () => {
  // Upright in portrait (device y up), the rear camera (device −z) facing north: β = 90°.
  aimIs(O.aimFromEuler(0, 90, 0), 0, 0, 0, 'upright north');
  // α grows counter-clockwise seen from above: α = 90° faces west, heading 270°.
  aimIs(O.aimFromEuler(90, 90, 0), 270, 0, 0, 'upright west');
  aimIs(O.aimFromEuler(270, 90, 0), 90, 0, 0, 'upright east');
  // The top tipped back by 30° more: the camera looks 30° up.
  aimIs(O.aimFromEuler(0, 120, 0), 0, 30, 0, 'tilted up');
  aimIs(O.aimFromEuler(0, 60, 0), 0, -30, 0, 'tilted down');
  // Flat on a table, screen up: the rear camera looks straight down.
  near(O.aimFromEuler(0, 0, 0).pitch_deg, -90, 1e-9, 'flat pitch');
  // Turned counter-clockwise into landscape (screen.orientation.angle 90): device x up, device y
  // west, camera north. The photo (which follows the screen) is level; read as portrait it would
  // be rolled by 90°.
  const R = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]; // columns: device x → U, y → −E, z → −N
  aimIs(O.aimOf(O.cameraToWorld(R, 90)), 0, 0, 0, 'landscape, angle 90');
  near(Math.abs(O.aimOf(O.cameraToWorld(R, 0)).roll_deg), 90, 1e-9, 'landscape read as portrait: roll');
  // The same landscape pose as deviceorientation's angles and as a sensor quaternion.
  const e = O.eulerOf(R);
  aimIs(O.aimFromEuler(e.alpha, e.beta, e.gamma, 90), 0, 0, 0, 'landscape via α β γ');
  aimIs(O.aimFromQuaternion(O.matToQuat(R), 90), 0, 0, 0, 'landscape via quaternion');
});

test('the aim is the grid’s: C = R_y(yaw) R_x(pitch) with pitch up, the axis on the heading’s ray', () => {
  for (const [yaw, pitch] of [[0, 0], [90, 0], [45, 30], [200, -45], [300, 80]]) {
    const C = O.cameraFromAim(yaw, pitch, 0);
    nearMat(C, gridCameraToWorld(pitch, yaw), 1e-12, `grid ${yaw}/${pitch}`);
    near(O.offAxisDeg(C, O.rayOf(yaw, pitch)), 0, 1e-5, `axis on ray ${yaw}/${pitch}`);
    aimIs(O.aimOf(C), yaw, pitch, 0, `aimOf ${yaw}/${pitch}`);
  }
  // Heading 90 is east = world +x, elevation up = world −y.
  nearVec(O.rayOf(90, 0), [1, 0, 0], 1e-12, 'east');
  nearVec(O.rayOf(0, 90), [0, -1, 0], 1e-12, 'zenith');
});

test('round trips: aim → α β γ (in the spec’s ranges) → aim, aim → quaternion → aim, screen 0/90/180/270', () => {
  const r = rng(30);
  for (let k = 0; k < 500; k++) {
    const yaw = 360 * r(), pitch = -85 + 170 * r(), roll = -180 + 360 * r();
    const theta = [0, 90, 180, 270][k % 4];
    const e = O.eulerForAim(yaw, pitch, roll, theta);
    assert.ok(e.alpha >= 0 && e.alpha < 360, `alpha ${e.alpha}`);
    assert.ok(e.beta >= -180 && e.beta < 180, `beta ${e.beta}`);
    assert.ok(e.gamma >= -90 && e.gamma < 90, `gamma ${e.gamma}`);
    const a = O.aimFromEuler(e.alpha, e.beta, e.gamma, theta);
    nearYaw(a.yaw_deg, yaw, 1e-7, 'yaw');
    near(a.pitch_deg, pitch, 1e-7, 'pitch');
    nearYaw(a.roll_deg, roll, 1e-7, 'roll');
    const b = O.aimFromQuaternion(O.quaternionForAim(yaw, pitch, roll, theta), theta);
    nearYaw(b.yaw_deg, yaw, 1e-7, 'q yaw');
    near(b.pitch_deg, pitch, 1e-7, 'q pitch');
    nearYaw(b.roll_deg, roll, 1e-7, 'q roll');
  }
});

test('α β γ of any rotation rebuild it, gimbal lock included; the quaternion matches the matrix', () => {
  const r = rng(31);
  const cases = [[0, 90, 0], [10, -90, 0], [123, 90, 0], [0, 0, 0], [359, 179.9, -89.9]];
  for (let k = 0; k < 300; k++) cases.push([360 * r(), -180 + 360 * r(), -180 + 360 * r()]);
  for (const [al, be, ga] of cases) {
    const R = O.deviceToEarth(al, be, ga);
    const e = O.eulerOf(R);
    nearMat(O.deviceToEarth(e.alpha, e.beta, e.gamma), R, 1e-9, `euler ${al} ${be} ${ga}`);
    nearMat(O.quatToMat(O.matToQuat(R)), R, 1e-12, `quat ${al} ${be} ${ga}`);
    near(O.angleBetween(O.deviceFromCamera(O.cameraToWorld(R, 90), 90), R), 0, 1e-5, 'device ↔ camera');
  }
});

test('cameras.json q maps the world ray of the aim to the camera axis (0, 0, 1), x right, y down', () => {
  const qToMat = ([w, x, y, z]) => O.quatToMat([x, y, z, w]);
  for (const [yaw, pitch, roll] of [[0, 0, 0], [90, 20, 5], [250, -60, -30]]) {
    const C = O.cameraFromAim(yaw, pitch, roll);
    const q = O.camerasJsonQ(C);
    assert.ok(q[0] >= 0);
    const Rq = qToMat(q);
    const axis = O.mulVec(Rq, O.rayOf(yaw, pitch));
    nearVec(axis, [0, 0, 1], 1e-9, `axis ${yaw}/${pitch}`);
    // The world's up (−y) seen from a level camera is up in the photo (−y), whatever the roll 0 heading.
    if (roll === 0) assert.ok(O.mulVec(Rq, [0, -1, 0])[1] < 0, 'up is up');
  }
  near(O.yawDiff(10, 350), 20, 1e-12, 'yawDiff wraps');
  near(O.yawDiff(350, 10), -20, 1e-12, 'yawDiff wraps back');
});

test('the target dots cover the whole sphere, each point seen by a photo inset by the overlap', () => {
  const r = rng(32);
  for (const [fx, fy] of [[51, 65], [65, 51], [30, 40], [90, 70]]) {
    const targets = O.planTargets(fx, fy, 0.35);
    const cams = targets.map((t) => O.transpose(O.cameraFromAim(t.yaw_deg, t.pitch_deg, 0)));
    // inset: a point must lie 10 % of the photo inside some photo's border (so neighbours overlap)
    const tx = Math.tan((fx * O.RAD) / 2) * 0.9, ty = Math.tan((fy * O.RAD) / 2) * 0.9;
    let worst = 0;
    for (let k = 0; k < 4000; k++) {
      const z = 2 * r() - 1, a = 2 * Math.PI * r(), s = Math.sqrt(1 - z * z);
      const ray = [s * Math.cos(a), z, s * Math.sin(a)];
      const seen = cams.some((Ct) => {
        const c = O.mulVec(Ct, ray);
        return c[2] > 0 && Math.abs(c[0] / c[2]) <= tx && Math.abs(c[1] / c[2]) <= ty;
      });
      if (!seen) worst++;
    }
    assert.equal(worst, 0, `${fx}×${fy}°: ${worst} of 4000 directions in no photo (${targets.length} targets)`);
    assert.ok(targets.length < (4 * 41253) / (fx * fy), `${fx}×${fy}°: ${targets.length} targets is too many`);
  }
  // the phone's default (65° across the longer side, portrait 3:4): rows 0, ±42°, the poles
  const def = O.planTargets(51, 65, 0.35);
  assert.deepEqual([...new Set(def.map((t) => Math.round(t.pitch_deg)))], [0, 42, -42, 90, -90]);
});

// Part 2, the page in headless Chromium (needs pkg/: npm run build:web): a phone-sized touch
// screen, the camera a canvas stream drawing a procedural scene (3D value noise on the sphere, so
// no seam) as seen from the orientation the page is told, the orientation set through the DevTools
// protocol: DeviceOrientation.setDeviceOrientationOverride with the orientation sensors removed
// (the page falls back to deviceorientation), or Emulation.setSensorOverrideReadings for
// AbsoluteOrientationSensor. The test follows targets() like a person (hand shake up to ±2°, a
// roll of up to ±3°), the page shoots by itself; finish() stitches, and the rotations found are
// compared with those the views were drawn from.
const ROOT = new URL('../..', import.meta.url);
const HAS_PKG = existsSync(new URL('pkg/spheremosaic_bg.wasm', ROOT));
const TIMEOUT = Number(process.env.SPHEREMOSAIC_E2E_TIMEOUT_MS || 600_000);
/** A real scene for the camera, when the shared photos are there (the suite passes without them). */
const SHARED_SCENE = new URL('../shared/data/equirect-jordan-pond/jordan-pond-4096x2048.jpg', ROOT);
/** The test camera: a portrait stream, its field of view across the longer side (height). */
const CAM = { width: 300, height: 400, hfov: 60 };

/** In the page before its scripts: the fake camera (getUserMedia → a canvas stream of the scene). */
function fakeCamera({ width, height, hfov, refuse, noSensors, sceneWidth = 2048, sceneJpeg = null }) {
  if (noSensors) {
    delete window.AbsoluteOrientationSensor;
    delete window.RelativeOrientationSensor;
  }
  const state = { R: null, dirty: true };
  window.__camera = state;
  const RAD = Math.PI / 180;
  // device → earth (E, N, U): Rz(α) Rx(β) Ry(γ), written out; or the sensor's quaternion's matrix
  const listen = (ev) => {
    if (ev.alpha == null) return;
    const [ca, sa, cb, sb, cg, sg] = [ev.alpha, ev.beta, ev.gamma].flatMap((d) => [Math.cos(d * RAD), Math.sin(d * RAD)]);
    state.R = [
      [ca * cg - sa * sb * sg, -sa * cb, ca * sg + sa * sb * cg],
      [sa * cg + ca * sb * sg, ca * cb, sa * sg - ca * sb * cg],
      [-cb * sg, sb, cb * cg],
    ];
    state.dirty = true;
  };
  const listenSensor = (q) => {
    const [x, y, z, w] = q;
    state.R = [
      [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ];
    state.dirty = true;
  };
  // The scene: an equirect photo (`sceneJpeg`, base64, longitude 0 in its middle), or one of 3D
  // value noise (three colour channels, five octaves); made once, EW × EH RGB.
  const EW = sceneWidth, EH = sceneWidth / 2;
  let scene = null;
  async function photoScene() {
    const bytes = Uint8Array.from(atob(sceneJpeg), (c) => c.charCodeAt(0));
    const bmp = await createImageBitmap(new Blob([bytes], { type: 'image/jpeg' }), { resizeWidth: EW, resizeHeight: EH, resizeQuality: 'high' });
    const ctx = new OffscreenCanvas(EW, EH).getContext('2d', { willReadFrequently: true });
    ctx.drawImage(bmp, 0, 0);
    bmp.close();
    const rgba = ctx.getImageData(0, 0, EW, EH).data;
    scene = new Uint8ClampedArray(EW * EH * 3);
    for (let k = 0; k < EW * EH; k++) for (let ch = 0; ch < 3; ch++) scene[k * 3 + ch] = rgba[k * 4 + ch];
  }
  function makeScene() {
    const hash = (x, y, z, s) => {
      let h = (x * 374761393 + y * 668265263 + z * 2147483647 + s * 1274126177) | 0;
      h = Math.imul(h ^ (h >>> 13), 1274126177);
      return ((h ^ (h >>> 16)) >>> 0) / 4294967296;
    };
    const sm = (t) => t * t * (3 - 2 * t);
    const noise = (x, y, z, s) => {
      const xi = Math.floor(x), yi = Math.floor(y), zi = Math.floor(z);
      const u = sm(x - xi), v = sm(y - yi), w = sm(z - zi);
      let acc = 0;
      for (let c = 0; c < 8; c++) {
        const dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
        acc += hash(xi + dx, yi + dy, zi + dz, s) * (dx ? u : 1 - u) * (dy ? v : 1 - v) * (dz ? w : 1 - w);
      }
      return acc;
    };
    scene = new Uint8ClampedArray(EW * EH * 3);
    for (let j = 0; j < EH; j++) {
      const lat = Math.PI / 2 - ((j + 0.5) * Math.PI) / EH;
      for (let i = 0; i < EW; i++) {
        const lon = ((i + 0.5) * 2 * Math.PI) / EW - Math.PI;
        const x = Math.cos(lat) * Math.sin(lon), y = Math.sin(lat), z = Math.cos(lat) * Math.cos(lon);
        for (let ch = 0; ch < 3; ch++) {
          let v = 0, a = 1, f = 3, norm = 0;
          for (let o = 0; o < 5; o++) {
            v += a * noise(x * f + 10, y * f + 20, z * f + 30, ch * 7 + o);
            norm += a;
            a *= 0.62;
            f *= 2.1;
          }
          scene[(j * EW + i) * 3 + ch] = 255 * Math.min(1, Math.max(0, (v / norm - 0.5) * 2.6 + 0.5));
        }
      }
    }
  }
  // a drifting compass: the test gives the true orientation here, the sensor reports another
  // (→ a promise settled once that view is drawn and has had time to reach the video)
  state.setTrue = (R) => new Promise((resolve) => {
    state.trueR = R;
    state.dirty = true;
    state.onDrawn = resolve;
  });
  function drawView(ctx, img) {
    const R = state.trueR ?? state.R;
    const th = -(screen.orientation?.angle || 0) * RAD; // device = Rz(−θ) · screen
    const f = height / 2 / Math.tan((hfov * RAD) / 2);
    const d = img.data;
    for (let v = 0; v < height; v++) {
      for (let u = 0; u < width; u++) {
        // camera (x right, y down, z ahead) → screen (x right, y up, z to the viewer) → device → earth
        const sx = (u - (width - 1) / 2) / f, sy = -(v - (height - 1) / 2) / f, sz = -1;
        const dx = Math.cos(th) * sx - Math.sin(th) * sy, dy = Math.sin(th) * sx + Math.cos(th) * sy;
        const E = R[0][0] * dx + R[0][1] * dy + R[0][2] * sz;
        const N = R[1][0] * dx + R[1][1] * dy + R[1][2] * sz;
        const U = R[2][0] * dx + R[2][1] * dy + R[2][2] * sz;
        const lon = Math.atan2(E, N), lat = Math.atan2(U, Math.hypot(E, N));
        // bilinear in the equirect (wrapping in longitude)
        const fx = ((lon + Math.PI) / (2 * Math.PI)) * EW - 0.5, fy = ((Math.PI / 2 - lat) / Math.PI) * EH - 0.5;
        const x0 = Math.floor(fx), y0 = Math.max(0, Math.min(EH - 2, Math.floor(fy)));
        const ax = fx - x0, ay = Math.max(0, Math.min(1, fy - y0));
        const xa = ((x0 % EW) + EW) % EW, xb = (xa + 1) % EW;
        const k = (v * width + u) * 4;
        for (let ch = 0; ch < 3; ch++) {
          const p = (yy, xx) => scene[(yy * EW + xx) * 3 + ch];
          d[k + ch] = (p(y0, xa) * (1 - ax) + p(y0, xb) * ax) * (1 - ay) + (p(y0 + 1, xa) * (1 - ax) + p(y0 + 1, xb) * ax) * ay;
        }
        d[k + 3] = 255;
      }
    }
    ctx.putImageData(img, 0, 0);
  }
  const md = navigator.mediaDevices || {};
  md.getUserMedia = async (constraints) => {
    if (refuse) throw new DOMException('Permission denied', 'NotAllowedError');
    if (!constraints?.video) throw new DOMException('no video asked', 'TypeError');
    // (listening from here, after the test's override is set: a listener added before gets nothing)
    if (noSensors) window.addEventListener('deviceorientation', listen);
    else {
      const s = new window.AbsoluteOrientationSensor({ frequency: 30, referenceFrame: 'device' });
      s.addEventListener('reading', () => listenSensor(s.quaternion));
      s.start();
    }
    if (!scene) {
      if (sceneJpeg) await photoScene();
      else makeScene();
    }
    const canvas = document.createElement('canvas');
    canvas.width = width;
    canvas.height = height;
    const ctx = canvas.getContext('2d');
    const img = ctx.createImageData(width, height);
    const tick = () => {
      if (state.R && state.dirty) {
        state.dirty = false;
        drawView(ctx, img);
        const done = state.onDrawn;
        state.onDrawn = null;
        if (done) setTimeout(done, 150);
      } else {
        ctx.fillStyle = 'rgba(0,0,0,0)'; // a new frame for the stream, the same pixels
        ctx.fillRect(0, 0, 1, 1);
      }
    };
    tick();
    setInterval(tick, 40);
    return canvas.captureStream(25);
  };
}

/**
 * Where the result's world is against the truth's (the gauge the photos alone cannot fix): the
 * largest angle between a photo's found and true absolute rotation, and how far the found
 * world's up is tilted from the true up (degrees).
 */
function gaugeOff(cams, truth) {
  const R = ([w, x, y, z]) => O.quatToMat([x, y, z, w]); // world → camera
  const found = new Map(cams.images.map((im) => [im.name, R(im.q)]));
  let maxDeg = 0, upDeg = 0;
  for (const t of truth.images) {
    const A = R(t.q), B = found.get(t.name);
    maxDeg = Math.max(maxDeg, O.angleBetween(A, B));
    const G = O.matMul(O.transpose(B), A); // true world → found world
    upDeg = Math.max(upDeg, Math.acos(Math.max(-1, Math.min(1, G[1][1]))) * 180 / Math.PI);
  }
  return { maxDeg, upDeg };
}

/**
 * The files of a zip (stored entries only, as www/zip.js writes them), read from its central
 * directory as the format says (APPNOTE §4.3.12–16), each checked against its local header and CRC.
 */
function readZip(buf) {
  const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  let end = buf.length - 22;
  while (end >= 0 && dv.getUint32(end, true) !== 0x06054b50) end--;
  assert.ok(end >= 0, 'the zip has an end of central directory record');
  const count = dv.getUint16(end + 10, true);
  let at = dv.getUint32(end + 16, true);
  const files = [];
  for (let i = 0; i < count; i++) {
    assert.equal(dv.getUint32(at, true), 0x02014b50, 'a central directory header');
    assert.equal(dv.getUint16(at + 10, true), 0, 'stored');
    const crc = dv.getUint32(at + 16, true), size = dv.getUint32(at + 20, true);
    const nameLen = dv.getUint16(at + 28, true), extra = dv.getUint16(at + 30, true), comment = dv.getUint16(at + 32, true);
    const off = dv.getUint32(at + 42, true);
    const name = new TextDecoder().decode(buf.subarray(at + 46, at + 46 + nameLen));
    assert.equal(dv.getUint32(off, true), 0x04034b50, `${name}: a local header where the directory says`);
    const start = off + 30 + dv.getUint16(off + 26, true) + dv.getUint16(off + 28, true);
    const bytes = buf.subarray(start, start + size);
    assert.equal(zipCrc32(bytes), crc, `${name}: its CRC`);
    files.push({ name, bytes });
    at += 46 + nameLen + extra + comment;
  }
  return files;
}

test('the zip writer: CRC-32 of the standard check string; an archive Python and unzip read back', () => {
  assert.equal(zipCrc32(new TextEncoder().encode('123456789')), 0xcbf43926);
  const files = [{ name: 'a.txt', bytes: new TextEncoder().encode('hello') }, { name: 'ü/b.bin', bytes: new Uint8Array(70000).map((_, i) => i * 7) }];
  return zipStored(files).arrayBuffer().then((ab) => {
    const buf = new Uint8Array(ab);
    const back = readZip(buf);
    assert.deepEqual(back.map((f) => f.name), files.map((f) => f.name));
    back.forEach((f, i) => assert.deepEqual(f.bytes, files[i].bytes));
    // an independent reader, where the machine has one
    const dir = mkdtempSync(join(tmpdir(), 'sm-zip-'));
    try {
      writeFileSync(join(dir, 'x.zip'), buf);
      for (const [cmd, args] of [['python3', ['-c', 'import sys, zipfile; z = zipfile.ZipFile(sys.argv[1]); assert z.testzip() is None; print(",".join(z.namelist()))', join(dir, 'x.zip')]], ['unzip', ['-tq', join(dir, 'x.zip')]]]) {
        let out;
        try {
          out = execFileSync(cmd, args, { encoding: 'utf8' });
        } catch (e) {
          if (e.code === 'ENOENT') continue; // not on this machine
          throw e;
        }
        if (cmd === 'python3') assert.deepEqual(out.trim().split(','), files.map((f) => f.name), 'Python reads the names');
        else assert.match(out, /No errors/, 'unzip finds no error');
      }
    } finally {
      rmSync(dir, { recursive: true, force: true });
    }
  });
});

describe('capture in the page (headless Chromium)', { skip: HAS_PKG ? false : 'pkg/ is missing: npm run build' }, () => {
  let server, browser, origin;
  before(async () => {
    const { startServer } = await import('../../scripts/serve.mjs');
    const { chromium } = await import('playwright-core');
    server = await startServer(0);
    origin = `http://127.0.0.1:${server.address().port}`;
    browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
  });
  after(async () => {
    await browser?.close();
    await new Promise((r) => (server ? server.close(r) : r()));
  });

  async function phone(opts, viewport = { width: 390, height: 844 }) {
    const context = await browser.newContext({ viewport, deviceScaleFactor: 2, isMobile: true, hasTouch: true });
    await context.addInitScript(fakeCamera, { ...CAM, ...opts });
    await context.route((url) => !url.href.startsWith(`${origin}/`), (route) => route.abort());
    const page = await context.newPage();
    page.on('console', (m) => { if (m.type() === 'error' || process.env.SPHEREMOSAIC_E2E_VERBOSE) console.log(`[page ${m.type()}] ${m.text()}`); });
    page.on('pageerror', (e) => console.log(`[page error] ${e.message}`));
    await page.goto(`${origin}/`, { waitUntil: 'load' });
    await page.waitForFunction(() => window.spheremosaic?.version, null, { timeout: 60_000 });
    const cdp = await context.newCDPSession(page);
    return { context, page, cdp };
  }

  const aimPhone = (cdp, yaw, pitch, roll, theta = 0) => cdp.send('DeviceOrientation.setDeviceOrientationOverride', O.eulerForAim(yaw, pitch, roll, theta));
  const aimSensor = (cdp, yaw, pitch, roll, theta = 0) => {
    const [x, y, z, w] = O.quaternionForAim(yaw, pitch, roll, theta);
    return cdp.send('Emulation.setSensorOverrideReadings', { type: 'absolute-orientation', reading: { quaternion: { x, y, z, w } } });
  };

  /**
   * Follows targets() like a person: moves towards the first dot not done in steps (too quick for
   * a shot), then holds the phone on it, up to ±2° off with up to ±3° of roll, until the page has
   * shot. → the truth ({images: [{name, aim, q}]}) and the capture's duration in seconds.
   */
  async function follow(page, aimAt, r, from, drift = null, limit = Infinity) {
    const theta = await page.evaluate(() => screen.orientation?.angle ?? 0);
    const truth = { images: [] };
    const before = await page.evaluate(() => window.spheremosaic.capture.shots().length); // a resumed capture's
    const t0 = Date.now();
    while (truth.images.length < limit) {
      const targets = await page.evaluate(() => window.spheremosaic.capture.targets());
      const k = targets.findIndex((t) => !t.done);
      if (k < 0) break;
      const t = targets[k];
      const prev = truth.images.at(-1)?.aim ?? from;
      const shake = 4 * (r() - 0.5);
      const pitch = Math.abs(t.pitch_deg) + Math.abs(shake) > 90 ? Math.sign(t.pitch_deg) * (90 - Math.abs(shake)) : t.pitch_deg + shake;
      const aim = [t.yaw_deg + 4 * (r() - 0.5), pitch, 6 * (r() - 0.5)];
      const count = before + truth.images.length;
      const coveredBefore = await page.evaluate(() => window.spheremosaic.capture.coverage());
      // with a drift, the phone truly points drift° left of where the sensor says (that view is
      // drawn first: a slow fake camera must not lag the shutter)
      // on the way there, never within 8° of the dot (no shot while moving)
      const dist = O.offAxisDeg(O.cameraFromAim(...prev), O.rayOf(t.yaw_deg, t.pitch_deg));
      for (const s of [0.3, 0.6, 0.9]) {
        if ((1 - s) * dist < 8) break;
        await aimAt(prev[0] + s * O.yawDiff(t.yaw_deg, prev[0]), prev[1] + s * (t.pitch_deg - prev[1]), 0, theta);
        await page.waitForTimeout(120);
      }
      const trueAim = drift ? [aim[0] - drift(count), aim[1], aim[2]] : null;
      if (trueAim) await page.evaluate((R) => window.__camera.setTrue(R), O.deviceFromCamera(O.cameraFromAim(...trueAim), theta));
      await aimAt(...aim, theta);
      // (or the dots are planned again, for the field of view measured: aim at the new one)
      await page.waitForFunction(([n, m]) => { const c = window.spheremosaic.capture; return c.shots().length > n || c.targets().length !== m; }, [count, targets.length], { timeout: 10_000 });
      if ((await page.evaluate(() => window.spheremosaic.capture.shots().length)) === count) continue;
      const shot = (await page.evaluate(() => window.spheremosaic.capture.shots())).at(-1);
      assert.equal(shot.name, `shot-${String(count + 1).padStart(3, '0')}.jpg`);
      assert.equal(shot.target, k, 'the shot is of the dot aimed at');
      // Chromium rounds what the sensor reports (to 0.1°, against fingerprinting): the truth is
      // the rotation the camera's view was drawn from, read back from the fake camera
      // (as rotations: near straight up or down the heading alone says little)
      const covered = await page.evaluate(() => window.spheremosaic.capture.coverage());
      assert.ok(covered > coveredBefore + 0.005, `the coverage map grew with ${shot.name}: ${coveredBefore} → ${covered}`);
      const off = O.angleBetween(O.cameraFromAim(shot.yaw_deg, shot.pitch_deg, shot.roll_deg), O.cameraFromAim(...aim));
      assert.ok(off < 0.2, `${shot.name}: the shot's rotation is ${off}° from the one set`);
      const drawn = await page.evaluate(() => window.__camera.trueR ?? window.__camera.R);
      truth.images.push({ name: shot.name, aim, q: O.camerasJsonQ(O.cameraToWorld(drawn, theta)) });
    }
    return { truth, seconds: (Date.now() - t0) / 1000 };
  }

  /**
   * The small capture: two rows, 30° apart in heading, 35° apart in elevation (about a third of a
   * photo overlaps), shot by the page itself as the test follows the dots; finish() stitches.
   * Checks the shots, the cameras.json start and the stitch against the views drawn.
   */
  /**
   * `drawFirst`: the view is drawn (from the exact orientation) before the sensor reports it, so
   * a slow fake camera cannot lag the page's shutter; the start then differs from the truth by
   * Chromium's rounding of the sensor (0.1°).
   */
  async function smallCapture(page, cdp, seed, label, start, { cam = CAM, rows = '0:4:0:30,35:4:0:30', count = 8, drawFirst = false } = {}) {
    const from = [180, -40, 0]; // away from every target: no shot before the first is aimed at
    await aimPhone(cdp, ...from);
    assert.equal(await page.evaluate(() => document.body.dataset.captureState), 'idle');
    await page.evaluate(([hfov, r]) => window.spheremosaic.capture.start({ hfov, rows: r }), [cam.hfov, rows]);
    assert.equal(await page.evaluate(() => document.body.dataset.captureState), 'aiming');
    assert.match(await page.evaluate(() => window.spheremosaic.capture.source), /^deviceorientation/);
    const { truth, seconds: captureS } = await follow(page, (...a) => aimPhone(cdp, ...a), rng(seed), from, drawFirst ? () => 0 : null);
    assert.equal(truth.images.length, count);
    assert.equal(await page.locator('#capture-count').textContent(), `${count} of ${count}`);
    const init = await page.evaluate(() => window.spheremosaic.capture.init());
    const fromSensor = rotationRms(init, truth);
    assert.ok(fromSensor.rms < (drawFirst ? 0.1 : 1e-3), `the cameras.json start is the sensor's rotations (RMS ${fromSensor.rms}°)`);
    // the live stitch: the shots so far, stitched small in the worker between shots, on the map
    // (the last one drawn, once none is under way: one gone astray is not drawn, and said)
    await page.waitForFunction(() => !window.spheremosaic.capture.live().running, null, { timeout: 120_000 });
    const live = await page.evaluate(() => window.spheremosaic.capture.live());
    assert.ok(live.shots >= 2, `a live stitch was drawn (${JSON.stringify({ shots: live.shots, rejected: live.rejected?.shots })})`);
    const eLive = rotationRms(live.cameras, { images: truth.images.slice(0, live.shots) });
    console.log(`# ${label}: the live stitch of ${live.shots} of ${count} shots took ${(live.ms / 1000).toFixed(2)} s; rotation RMS ${eLive.rms.toFixed(4)}° against the views drawn${live.rejected ? `; one of ${live.rejected.shots} not drawn (a shot ${live.rejected.sensorOffDeg.toFixed(1)}° from the sensor)` : ''}`);
    assert.ok(eLive.rms < 0.1, `the live stitch's rotations: RMS ${eLive.rms}°`);
    const t1 = Date.now();
    const cams = await page.evaluate((s) => window.spheremosaic.capture.finish(s ? { start: s } : undefined), start);
    const stitchS = (Date.now() - t1) / 1000;
    assert.equal(await page.evaluate(() => document.body.dataset.captureState), 'done');
    assert.equal(await page.evaluate(() => document.body.dataset.state), 'done');
    assert.deepEqual(await page.evaluate(() => window.spheremosaic.images), truth.images.map((i) => i.name));
    const e = rotationRms(cams, truth);
    const fov = (2 * Math.atan(Math.max(cam.width, cam.height) / 2 / cams.intrinsics.f) * 180) / Math.PI;
    const used = await page.evaluate(() => window.spheremosaic.capture.startUsed);
    console.log(`# ${label}, start ${start ?? 'automatic'} (used: ${used}): capture of ${count} ${cam.width}×${cam.height} shots ${captureS.toFixed(1)} s, finish → stitched ${stitchS.toFixed(1)} s; rotation RMS ${e.rms.toFixed(4)}° (max ${e.max.toFixed(4)}°) over ${e.n} pairs; field of view found ${fov.toFixed(2)}° (drawn ${cam.hfov}°); verdict ${cams.verdict?.status}${(cams.verdict?.reasons ?? []).map((r) => ` — ${r.message}`).join('')}`);
    assert.ok(e.rms < 0.05, `rotation RMS ${e.rms}° against the views drawn`);
    // the sphere's heading and horizon are the phone's, however the photos were placed
    const g = gaugeOff(cams, truth);
    console.log(`# ${label}: the result's frame against the truth's: rotations within ${g.maxDeg.toFixed(3)}°, up tilted ${g.upDeg.toFixed(3)}°`);
    assert.ok(g.maxDeg < 0.5 && g.upDeg < 0.5, `the result's frame is the sensor's: ${JSON.stringify(g)}`);
    assert.ok(Math.abs(fov - cam.hfov) < 0.5, `field of view ${fov}°`);
    assert.ok(cams.images.every((im) => im.placed !== false), 'every shot placed');
    assert.equal(cams.verdict?.status, 'good');
    const off = await page.evaluate(() => window.spheremosaic.capture.sensorOff());
    assert.ok(off.every((o) => o.deg < 0.5), `the sensor was right: ${off.map((o) => o.deg.toFixed(3))}`);
  }

  test('a small capture (deviceorientation): the page shoots by itself on each target; the stitch from the sensor’s rotations keeps them', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true });
    try {
      await smallCapture(page, cdp, 300, 'online', 'sensor');
    } finally {
      await context.close();
    }
  });

  // The issue's timing: 28 shots of 1280×960 (portrait, 65° across the longer side), from the last
  // shot to the finished sphere. Heavy (about four minutes): only with SPHEREMOSAIC_E2E_CAPTURE_28=1
  // (SPHEREMOSAIC_E2E_CAPTURE_START=sensor: the stitch from the sensor's start only).
  test('28 shots of 1280×960: the time from the last shot to the finished sphere', { timeout: TIMEOUT, skip: process.env.SPHEREMOSAIC_E2E_CAPTURE_28 ? false : 'set SPHEREMOSAIC_E2E_CAPTURE_28=1' }, async () => {
    const cam = { width: 960, height: 1280, hfov: 65 };
    const { context, page, cdp } = await phone({ noSensors: true, ...cam, sceneWidth: 4096 });
    try {
      await smallCapture(page, cdp, 305, '28 shots', process.env.SPHEREMOSAIC_E2E_CAPTURE_START, { cam, rows: '0:10,-45:8,45:8,90:1,-90:1', count: 28, drawFirst: true });
    } finally {
      await context.close();
    }
  });

  // The issue's scene: the view drawn from one of the shared equirects (Jordan Pond; its sky is
  // plain, so the rows are the horizon and the rock below it), the photos placing themselves.
  test('a capture of a real scene (a shared equirect photo): the photos place themselves', { timeout: TIMEOUT, skip: existsSync(SHARED_SCENE) ? false : `${SHARED_SCENE.pathname} is not there` }, async () => {
    const sceneJpeg = readFileSync(SHARED_SCENE).toString('base64');
    const { context, page, cdp } = await phone({ noSensors: true, sceneJpeg });
    try {
      await smallCapture(page, cdp, 308, 'Jordan Pond', 'automatic', { rows: '-35:4:0:30,0:4:0:30' });
    } finally {
      await context.close();
    }
  });

  test('the field of view measured by the live stitch: typed 50° for a 60° camera, the dots planned again for 60°', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true });
    try {
      const from = [180, -40, 0];
      await aimPhone(cdp, ...from);
      await page.evaluate(() => window.spheremosaic.capture.start({ hfov: 50 }));
      const planned = (hfov) => {
        const f = Math.max(CAM.width, CAM.height) / 2 / Math.tan((hfov * Math.PI) / 360);
        const fov = (side) => (2 * Math.atan(side / 2 / f) * 180) / Math.PI;
        return O.planTargets(fov(CAM.width), fov(CAM.height), 0.35).length;
      };
      assert.equal((await page.evaluate(() => window.spheremosaic.capture.targets())).length, planned(50), 'the dots for the 50° typed');
      await follow(page, (...a) => aimPhone(cdp, ...a), rng(309), from, () => 0, 3);
      await page.waitForFunction(() => { const c = window.spheremosaic.capture; return !c.live().running && c.fov().measured != null; }, null, { timeout: 120_000 });
      const fov = await page.evaluate(() => window.spheremosaic.capture.fov());
      const targets = await page.evaluate(() => window.spheremosaic.capture.targets());
      console.log(`# field of view: typed ${fov.typed}°, measured ${fov.measured.toFixed(2)}° by the live stitch of ${(await page.evaluate(() => window.spheremosaic.capture.live().shots))} shots (drawn 60°); ${planned(50)} dots for 50°, now ${targets.length} (${targets.filter((t) => t.done).length} done)`);
      assert.ok(Math.abs(fov.measured - CAM.hfov) < 1.5, `measured ${fov.measured}°`);
      // (planned again once it differed by more than 5 %; a later, closer measure keeps the plan)
      assert.ok(Math.abs(fov.planned / fov.measured - 1) <= 0.05 && Math.abs(fov.planned - 50) > 5, `the dots planned again for the field of view measured: ${JSON.stringify(fov)}`);
      assert.equal(targets.length, planned(fov.planned));
      assert.ok(targets.length < planned(50), 'fewer dots for the wider view');
      assert.ok(targets.some((t) => t.done), 'a dot where a shot was taken is done');
      assert.match(await page.locator('.capture-count').textContent(), /field of view 6\d°/);
    } finally {
      await context.close();
    }
  });

  test('a drifting compass (15° over the capture) that jumps by 25°: the photos place themselves', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true });
    const start = process.env.SPHEREMOSAIC_E2E_CAPTURE_START || 'automatic';
    try {
      const from = [180, -40, 0];
      await aimPhone(cdp, ...from);
      await page.evaluate((hfov) => window.spheremosaic.capture.start({ hfov, rows: '0:4:0:30,35:4:0:30' }), CAM.hfov);
      const drift = (k) => (15 * k) / 7 + (k >= 5 ? 25 : 0); // shot k (0-based) of 8; the jump before shot 6
      const { truth } = await follow(page, (...a) => aimPhone(cdp, ...a), rng(304), from, drift);
      const sensorStart = rotationRms(await page.evaluate(() => window.spheremosaic.capture.init()), truth);
      assert.ok(sensorStart.rms > 10, `the sensor's start is off (RMS ${sensorStart.rms}°)`);
      const cams = await page.evaluate((s) => window.spheremosaic.capture.finish({ start: s }), start);
      const e = rotationRms(cams, truth);
      const off = await page.evaluate(() => window.spheremosaic.capture.sensorOff());
      console.log(`# drift + jump, start ${start}: sensor start RMS ${sensorStart.rms.toFixed(2)}°; stitched RMS ${e.rms.toFixed(4)}° (max ${e.max.toFixed(4)}°); verdict ${cams.verdict?.status}; the sensor's error per shot ${off.map((o) => o.deg?.toFixed(1)).join(', ')}°`);
      assert.ok(cams.images.every((im) => im.placed !== false), 'every shot placed');
      assert.ok(e.rms < 0.05, `rotation RMS ${e.rms}° against the views drawn`);
      // the compass drifted in heading only: the horizon is the sensor's, level; the jumped shots
      // are left out of the turn, so the heading is the drifted compass's mean before the jump
      const g = gaugeOff(cams, truth);
      console.log(`# drift + jump: the result's frame against the truth's: up tilted ${g.upDeg.toFixed(3)}°, rotations within ${g.maxDeg.toFixed(2)}°`);
      assert.ok(g.upDeg < 0.5, `the horizon is the sensor's: ${JSON.stringify(g)}`);
      // the sensor's error found, shot by shot: the drift from the first shot, and the jump
      off.forEach((o, k) => near(o.deg, drift(k) - drift(0), 0.5, `the sensor's error at ${o.name}`));
    } finally {
      await context.close();
    }
  });

  test('a capture cut short: after a reload Resume goes on where it stopped; the shots and their cameras.json download as one zip the CLI takes', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true });
    const dir = mkdtempSync(join(tmpdir(), 'sm-capture-'));
    try {
      const from = [180, -40, 0];
      await aimPhone(cdp, ...from);
      assert.ok(!(await page.locator('#capture-resume').isVisible()), 'nothing kept yet: no Resume');
      await page.evaluate((hfov) => window.spheremosaic.capture.start({ hfov, rows: '0:4:0:30,35:4:0:30' }), CAM.hfov);
      // (each view drawn before the sensor reports it: a loaded machine's slow fake camera must not
      // hand over an earlier view, as in the 28-shot test; the start is then Chromium's 0.1° rounding off)
      const drawFirst = () => 0;
      const first = await follow(page, (...a) => aimPhone(cdp, ...a), rng(306), from, drawFirst, 3);
      assert.equal(first.truth.images.length, 3);
      // the page goes away in the middle of the capture
      await page.reload({ waitUntil: 'load' });
      await page.waitForFunction(() => window.spheremosaic?.version, null, { timeout: 60_000 });
      assert.equal(await page.evaluate(() => window.spheremosaic.capture.saved()), 3);
      await page.waitForSelector('#capture-resume', { state: 'visible' });
      assert.match(await page.locator('#capture-resume').textContent(), /Resume the capture \(3 shots\)/);
      await aimPhone(cdp, ...first.truth.images.at(-1).aim);
      await page.click('#capture-resume');
      await page.waitForFunction(() => document.body.dataset.captureState === 'aiming');
      const targets = await page.evaluate(() => window.spheremosaic.capture.targets());
      assert.equal(targets.length, 8, 'the same dots as before the reload');
      assert.equal(targets.filter((t) => t.done).length, 3, 'those shot before the reload done');
      assert.deepEqual((await page.evaluate(() => window.spheremosaic.capture.shots())).map((s) => s.name), ['shot-001.jpg', 'shot-002.jpg', 'shot-003.jpg']);
      assert.ok(await page.evaluate(() => window.spheremosaic.capture.coverage()) > 0.05, 'the shots kept are on the map again');
      const rest = await follow(page, (...a) => aimPhone(cdp, ...a), rng(307), first.truth.images.at(-1).aim, drawFirst);
      const truth = { images: [...first.truth.images, ...rest.truth.images] };
      assert.equal(truth.images.length, 8);
      // the zip: the eight shots and their cameras.json (the sensor's start), read as the format says
      const b64 = await page.evaluate(async () => {
        const bytes = new Uint8Array(await (await window.spheremosaic.capture.zip()).arrayBuffer());
        let s = '';
        for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
        return btoa(s);
      });
      const files = readZip(new Uint8Array(Buffer.from(b64, 'base64')));
      assert.deepEqual(files.map((f) => f.name), [...truth.images.map((i) => i.name), 'cameras.json']);
      for (const f of files) writeFileSync(join(dir, f.name), f.bytes);
      const init = JSON.parse(readFileSync(join(dir, 'cameras.json'), 'utf8'));
      const fromSensor = rotationRms(init, truth);
      assert.ok(fromSensor.rms < 0.1, `the zip's cameras.json is the sensor's rotations (RMS ${fromSensor.rms}°)`);
      // the CLI takes them as they are (the Node CLI: the same core as the native one)
      const cli = new URL('../../js/cli.mjs', import.meta.url).pathname;
      execFileSync(process.execPath, [cli, 'align', ...truth.images.map((i) => join(dir, i.name)), '--init', join(dir, 'cameras.json'), '-o', join(dir, 'out.json')], { stdio: 'pipe' });
      const out = JSON.parse(readFileSync(join(dir, 'out.json'), 'utf8'));
      const e = rotationRms(out, truth);
      console.log(`# resumed capture: 3 shots, a reload, 5 more; the zip's ${files.length} files aligned by the Node CLI from the sensor's start: RMS ${e.rms.toFixed(4)}° (max ${e.max.toFixed(4)}°), verdict ${out.verdict?.status}`);
      assert.ok(e.rms < 0.05, `the CLI's alignment of the downloaded shots: RMS ${e.rms}°`);
      assert.ok(out.images.every((im) => im.placed !== false), 'every shot placed');
      // Discard forgets it
      await page.click('#capture-close');
      await page.click('#capture-discard');
      await page.waitForSelector('#capture-kept', { state: 'hidden' });
      assert.equal(await page.evaluate(() => window.spheremosaic.capture.saved()), 0);
    } finally {
      rmSync(dir, { recursive: true, force: true });
      await context.close();
    }
  });

  test('the orientation sensor (AbsoluteOrientationSensor) is preferred; each shot keeps its quaternion', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({});
    try {
      await context.grantPermissions(['accelerometer', 'gyroscope', 'magnetometer']);
      await cdp.send('Emulation.setSensorOverrideEnabled', { enabled: true, type: 'absolute-orientation' });
      const from = [180, -40, 0];
      await aimSensor(cdp, ...from);
      await page.evaluate((hfov) => window.spheremosaic.capture.start({ hfov, rows: '0:3:0:30' }), CAM.hfov);
      assert.equal(await page.evaluate(() => window.spheremosaic.capture.source), 'sensor');
      const { truth } = await follow(page, (...a) => aimSensor(cdp, ...a), rng(301), from);
      assert.equal(truth.images.length, 3);
      const start = rotationRms(await page.evaluate(() => window.spheremosaic.capture.init()), truth);
      assert.ok(start.rms < 1e-3, `the cameras.json start is the sensor's rotations (RMS ${start.rms}°)`);
    } finally {
      await context.close();
    }
  });

  test('landscape (screen turned by 90°): the shots are level and keep the sensor’s rotations', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true, width: CAM.height, height: CAM.width }, { width: 844, height: 390 });
    try {
      const theta = await page.evaluate(() => screen.orientation?.angle);
      assert.equal(theta, 90, 'a landscape phone screen is turned by 90°');
      const from = [180, -40, 0];
      await aimPhone(cdp, ...from, theta);
      await page.evaluate((hfov) => window.spheremosaic.capture.start({ hfov, rows: '0:3:0:30' }), CAM.hfov);
      const { truth } = await follow(page, (...a) => aimPhone(cdp, ...a), rng(302), from);
      const init = await page.evaluate(() => window.spheremosaic.capture.init());
      assert.equal(init.images[0].width, CAM.height, 'the landscape stream is wider than high');
      const start = rotationRms(init, truth);
      assert.ok(start.rms < 1e-3, `the cameras.json start is the rotations drawn (RMS ${start.rms}°)`);
    } finally {
      await context.close();
    }
  });

  test('offline: after one visit the page captures and stitches (the photos placing themselves) with no network', { timeout: TIMEOUT }, async () => {
    const { context, page, cdp } = await phone({ noSensors: true });
    try {
      assert.equal(await page.evaluate(() => window.spheremosaic.offlineReady), true);
      await page.waitForFunction(() => navigator.serviceWorker.controller !== null, null, { timeout: 30_000 });
      await context.setOffline(true);
      await page.reload({ waitUntil: 'load' });
      await page.waitForFunction(() => window.spheremosaic?.version, null, { timeout: 60_000 });
      // the network is gone: what the service worker has not cached cannot be fetched
      assert.equal(await page.evaluate(() => fetch(`/not-cached-${Date.now()}`).then(() => 'fetched', () => 'failed')), 'failed');
      await smallCapture(page, cdp, 303, 'offline');
    } finally {
      await context.setOffline(false);
      await context.close();
    }
  });

  test('the camera refused: the page says so and offers the drop path', { timeout: 120_000 }, async () => {
    const { context, page, cdp } = await phone({ refuse: true, noSensors: true });
    try {
      await aimPhone(cdp, 0, 0, 0);
      await page.click('#capture-start');
      await page.waitForFunction(() => document.body.dataset.captureState === 'error');
      const msg = await page.locator('#capture-message').textContent();
      assert.match(msg, /camera was refused/);
      assert.match(msg, /drop them on this page/);
      assert.ok(await page.locator('#capture-fallback').isVisible());
      assert.ok(!(await page.locator('#capture-panel').isVisible()), 'the capture view is closed');
      await page.click('#capture-fallback');
      assert.equal(await page.evaluate(() => document.activeElement?.id), 'drop');
    } finally {
      await context.close();
    }
  });

  test('no orientation sensor: the page says so and offers the drop path', { timeout: 120_000 }, async () => {
    const { context, page } = await phone({ noSensors: true });
    try {
      const err = await page.evaluate(() => window.spheremosaic.capture.start().then(() => null, (e) => e.message));
      assert.match(err, /no orientation sensor/);
      assert.equal(await page.evaluate(() => document.body.dataset.captureState), 'error');
      assert.match(await page.locator('#capture-message').textContent(), /drop them on this page/);
      assert.ok(await page.locator('#capture-fallback').isVisible());
    } finally {
      await context.close();
    }
  });
});
