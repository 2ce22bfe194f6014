// Capture on the phone (issue 30): the rear camera's live view with target dots over the sphere,
// the phone's orientation sensor to know where it points, an automatic shutter when the phone is
// on a target and steady (and a manual one), then the shots and their sensor rotations handed to
// the stitch as photos plus a cameras.json start (photos.js addFiles, stitch.js stitch: the same
// path as dropped files). The rotation maths and its frames: capture-orientation.js.
//
// Sensors, in order of preference: AbsoluteOrientationSensor (the Generic Sensor API, a
// quaternion referred to the compass), then `deviceorientationabsolute`, then `deviceorientation`
// (iOS asks first: DeviceOrientationEvent.requestPermission() on a tap). Whichever delivers first
// is kept for the whole capture, so every shot's rotation has the same heading reference.
//
// Automation hooks (window.spheremosaic.capture, documented in app.js):
//   start(opts?)  asks for the camera and the sensor → Promise (rejects with the words shown);
//                 opts {hfov: degrees across the photo's longer side, rows: grid text such as
//                 "0:6" for the targets instead of those chosen from the field of view,
//                 auto: false for the manual shutter only}
//   targets()     [{yaw_deg, pitch_deg, done}]   yaw the compass heading, pitch the elevation
//   shoot()       Promise → the shot {name, yaw_deg, pitch_deg, roll_deg, target} (manual shutter)
//   finish(opts?) Promise → the stitch's cameras object (as window.spheremosaic.stitch());
//                 opts {start: 'automatic' (default: the photos place themselves) | 'sensor'
//                 (the alignment starts from the sensor's rotations)}
//   shots()       [{name, yaw_deg, pitch_deg, roll_deg, target}], init() the cameras.json start,
//                 sensorOff() after finish: [{name, deg}] the sensor's error per shot (from the first),
//                 coverage() the fraction of the coverage map (an equirect) shot so far
//   body[data-capture-state] ∈ idle | asking | aiming | shooting | done | error
//   start({resume: true}) goes on with the capture kept on this device (capture-store.js: each
//                 shot is saved as it is taken); saved() → Promise<number> its shots;
//   live()        the last live stitch drawn: {shots, ms, cameras, sensorOffDeg, running, rejected} (after each
//                 shot the shots so far are stitched small from the sensor's start, in the worker,
//                 and drawn on the coverage map: the map sharpens as the capture goes)
//   fov()         {typed, measured, planned}: the field of view typed, the one the live stitch
//                 measured (null before), the one the dots are planned for (degrees, longer side)
//   zip()         Promise<Blob>: the shots and their cameras.json (the sensor's start) as one zip,
//                 for the CLI (`spheremosaic stitch shot-*.jpg --init cameras.json`); the capture
//                 running or finished, else the one kept

import * as O from './capture-orientation.js';
import { parseGrid, rowStep } from './grid.js';
import { app, el as pageEl, $ } from './state.js';
import { addFiles, newSet, setInit } from './photos.js';
import { setStart } from './start.js';
import { stitch } from './stitch.js';
import { saveShot, loadSaved, savedCount, discardSaved } from './capture-store.js';
import { zipStored } from './zip.js';
import { stitcher } from './worker-client.js';

/** A phone's main camera across the longer side of its photo (26 mm equivalent on a 4:3 sensor). */
const DEFAULT_HFOV = 65;
/** Neighbouring shots overlap by this fraction of a photo (the stitcher wants about a third). */
const OVERLAP = 0.35;
/** On target: the camera's axis within this many degrees of a target dot. */
const AIM_TOL_DEG = 3;
/** Steady: the axis moved less than this many degrees over STEADY_MS. */
const STEADY_DEG = 0.6;
const STEADY_MS = 500;
/** The coverage map's size (an equirect: heading across, elevation down). */
const MAP_W = 240, MAP_H = 120;
/** The live stitch: shots aligned at this longest side, the sphere rendered this wide. */
const LIVE_SIDE = 192, LIVE_WIDTH = 512;
/**
 * A live stitch that turned a shot further than this from the sensor's start is not drawn: it
 * starts from the sensor and does not search, so it cannot have found a compass jump; such a
 * result is a small alignment gone astray (the map keeps the shots' rough placement).
 */
const LIVE_TRUST_DEG = 5;
/** The dots are planned again when the field of view measured differs by more than this share from the one they were planned for. */
const REPLAN_SHARE = 0.05;
/** No reading from any orientation source after this long: no sensor. */
const SENSOR_WAIT_MS = 2500;

const cap = {
  state: 'idle',
  stream: null,
  track: null,
  sensor: null,
  listeners: [],
  source: null, // 'sensor' | 'deviceorientationabsolute' | 'deviceorientation'
  reading: null, // {R (device → earth), t}
  still: null, // {t, axis}: when the camera's axis last moved by more than STEADY_DEG, and where to
  hfov: DEFAULT_HFOV,
  rowsText: null,
  auto: true,
  targets: [],
  shots: [], // {name, blob, width, height, C, yaw_deg, pitch_deg, roll_deg, target}
  busy: false,
  raf: 0,
  wakeLock: null,
  imageCapture: null, // null: grab the video frame
  map: null, // the coverage map: {canvas (MAP_W × MAP_H equirect of the shots so far), covered}
  error: null,
  fresh: true, // no shot saved yet for this capture: its first replaces the capture kept
  // the live stitch: running, asked again meanwhile, the last one's figures, the small copies of the shots
  live: { running: null, again: false, last: null, rejected: null, small: new Map() },
};

const el = {};

function setCaptureState(s) {
  cap.state = s;
  document.body.dataset.captureState = s;
}

/** The screen's turn from the device's natural orientation, degrees (0, 90, 180, 270). */
const screenAngle = () => screen.orientation?.angle ?? (typeof window.orientation === 'number' ? window.orientation : 0);

/** The camera → world rotation now (capture-orientation.js's C), or null without a reading. */
function cameraNow() {
  return cap.reading ? O.cameraToWorld(cap.reading.R, screenAngle()) : null;
}

// ------------------------------------------------------------------ targets

/** The photo's field of view across its width and height (degrees) from the one across its longer side. */
function fovs(width, height, hfov = cap.hfov) {
  const f = Math.max(width, height) / (2 * Math.tan((hfov * O.RAD) / 2));
  return { fx: 2 * Math.atan(width / 2 / f) * O.DEG, fy: 2 * Math.atan(height / 2 / f) * O.DEG, f };
}

function makeTargets() {
  if (cap.rowsText) {
    cap.targets = [];
    for (const r of parseGrid(cap.rowsText)) {
      for (let k = 0; k < r.count; k++) cap.targets.push({ yaw_deg: O.wrap360(r.yaw0 + k * rowStep(r)), pitch_deg: r.pitch, done: false });
    }
    return;
  }
  const v = el.video;
  const { fx, fy } = fovs(v.videoWidth || 3, v.videoHeight || 4);
  cap.targets = O.planTargets(fx, fy, OVERLAP);
  cap.hfovPlanned = cap.hfov;
}

/** The not-done target nearest the camera's axis, with its angle, or null when all are done. */
function nearestTarget(C) {
  let best = null;
  cap.targets.forEach((t, i) => {
    if (t.done) return;
    const d = O.offAxisDeg(C, O.rayOf(t.yaw_deg, t.pitch_deg));
    if (!best || d < best.d) best = { i, d, t };
  });
  return best;
}

// ------------------------------------------------------------------ sensors

function listen(target, type, fn) {
  target.addEventListener(type, fn);
  cap.listeners.push(() => target.removeEventListener(type, fn));
}

function onReading(source, R) {
  if (cap.source && cap.source !== source) {
    // a better source may take over only before the first shot (one heading reference per capture)
    const rank = { sensor: 3, deviceorientationabsolute: 2, deviceorientation: 1 };
    if (cap.shots.length || rank[source] <= rank[cap.source]) return;
  }
  cap.source = source;
  const t = performance.now();
  cap.reading = { R, t };
  const C = O.cameraToWorld(R, screenAngle());
  const axis = [C[0][2], C[1][2], C[2][2]];
  if (!cap.still || angleDeg(axis, cap.still.axis) > STEADY_DEG) cap.still = { t, axis };
}

function onOrientationEvent(e) {
  if (e.alpha == null && e.beta == null && e.gamma == null) return; // what a browser sends without a sensor
  onReading(e.type === 'deviceorientationabsolute' || e.absolute ? 'deviceorientationabsolute' : 'deviceorientation', O.deviceToEarth(e.alpha ?? 0, e.beta ?? 0, e.gamma ?? 0));
}

/** Starts every orientation source there is; resolves when one delivers, rejects (words) when none does. */
async function startOrientation() {
  const DOE = window.DeviceOrientationEvent;
  if (DOE && typeof DOE.requestPermission === 'function') {
    // iOS: must be asked from a tap (start() is called from the Capture button)
    let answer;
    try {
      answer = await DOE.requestPermission();
    } catch {
      answer = 'denied';
    }
    if (answer !== 'granted') throw captureError('motion-denied');
  }
  if ('AbsoluteOrientationSensor' in window) {
    try {
      const s = new window.AbsoluteOrientationSensor({ frequency: 30, referenceFrame: 'device' });
      s.addEventListener('reading', () => { if (s.quaternion) onReading('sensor', O.quatToMat(s.quaternion)); });
      s.addEventListener('error', () => { s.stop(); if (cap.sensor === s) cap.sensor = null; });
      s.start();
      cap.sensor = s;
    } catch {
      cap.sensor = null; // refused by a policy or not supported: the events below
    }
  }
  if (DOE) {
    listen(window, 'deviceorientationabsolute', onOrientationEvent);
    listen(window, 'deviceorientation', onOrientationEvent);
  }
  const t0 = performance.now();
  while (!cap.reading) {
    if (performance.now() - t0 > SENSOR_WAIT_MS || cap.state !== 'asking') throw captureError('no-sensor');
    await new Promise((r) => setTimeout(r, 50));
  }
}

// ------------------------------------------------------------------ camera

async function startCamera() {
  if (!navigator.mediaDevices?.getUserMedia) throw captureError(window.isSecureContext ? 'no-camera' : 'insecure');
  try {
    cap.stream = await navigator.mediaDevices.getUserMedia({
      audio: false,
      video: { facingMode: { ideal: 'environment' }, width: { ideal: 1920 }, height: { ideal: 1440 } },
    });
  } catch (e) {
    const kind = e?.name === 'NotAllowedError' || e?.name === 'SecurityError' ? 'camera-denied'
      : e?.name === 'NotReadableError' || e?.name === 'AbortError' ? 'camera-busy' : 'no-camera';
    throw captureError(kind);
  }
  cap.track = cap.stream.getVideoTracks()[0];
  el.video.srcObject = cap.stream;
  el.video.muted = true;
  el.video.playsInline = true;
  await el.video.play().catch(() => {});
  const t0 = performance.now();
  while (!el.video.videoWidth && performance.now() - t0 < 5000) await new Promise((r) => setTimeout(r, 50));
  if (!el.video.videoWidth) throw captureError('camera-busy');
  cap.imageCapture = 'ImageCapture' in window && cap.track ? new window.ImageCapture(cap.track) : null;
}

/** The words for what went wrong, as an Error; the fallback (drop photos) is offered beside them. */
function captureError(kind) {
  const drop = 'You can still make the sphere: shoot the photos with the phone’s camera app, turning on the spot, and drop them on this page.';
  const words = {
    insecure: 'The camera can only be used when this page is opened over HTTPS (or from this device as localhost).',
    'no-camera': 'This device has no camera the page can use.',
    'camera-denied': 'The camera was refused. To capture here, allow the camera for this site in the browser’s settings and press Capture again.',
    'camera-busy': 'The camera is in use by another app or could not be started. Close the other app and press Capture again.',
    'motion-denied': 'Access to motion and orientation was refused, so the page cannot tell where the phone points. Allow it (Settings → Safari → Motion & Orientation Access, or the site’s settings) and press Capture again.',
    'no-sensor': 'This device reports no orientation sensor, so the page cannot tell where the phone points.',
  }[kind];
  const e = new Error(`${words} ${drop}`);
  e.kind = kind;
  return e;
}

// ------------------------------------------------------------------ the view

/** Focal length of the video as shown (CSS pixels), the shown frame's centre and size. */
function shownCamera() {
  const v = el.video;
  const W = el.overlay.clientWidth, H = el.overlay.clientHeight;
  const vw = v.videoWidth || W, vh = v.videoHeight || H;
  const s = Math.max(W / vw, H / vh); // object-fit: cover
  return { f: fovs(vw, vh).f * s, cx: W / 2, cy: H / 2, W, H };
}

function draw() {
  cap.raf = requestAnimationFrame(draw);
  const c = el.overlay;
  const dpr = window.devicePixelRatio || 1;
  if (c.width !== Math.round(c.clientWidth * dpr) || c.height !== Math.round(c.clientHeight * dpr)) {
    c.width = Math.round(c.clientWidth * dpr);
    c.height = Math.round(c.clientHeight * dpr);
  }
  const ctx = c.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, c.width, c.height);
  const C = cameraNow();
  if (!C) return;
  const cam = shownCamera();
  const next = nearestTarget(C);
  const Ct = O.transpose(C);
  // the dots where they lie in the view; done ones as rings
  cap.targets.forEach((t, i) => {
    const d = O.mulVec(Ct, O.rayOf(t.yaw_deg, t.pitch_deg));
    if (d[2] <= 0.05) return;
    const x = cam.cx + (cam.f * d[0]) / d[2], y = cam.cy + (cam.f * d[1]) / d[2];
    if (x < -40 || y < -40 || x > cam.W + 40 || y > cam.H + 40) return;
    ctx.beginPath();
    ctx.arc(x, y, next && next.i === i ? 18 : 10, 0, 2 * Math.PI);
    if (t.done) {
      ctx.strokeStyle = 'rgba(255,255,255,0.5)';
      ctx.lineWidth = 2;
      ctx.stroke();
    } else {
      ctx.fillStyle = next && next.i === i ? (next.d < AIM_TOL_DEG ? '#3ddc84' : '#ffb300') : 'rgba(255,179,0,0.55)';
      ctx.fill();
    }
  });
  // the aim: a ring in the middle
  ctx.beginPath();
  ctx.arc(cam.cx, cam.cy, 26, 0, 2 * Math.PI);
  ctx.strokeStyle = '#fff';
  ctx.lineWidth = 3;
  ctx.stroke();
  if (next) {
    const d = O.mulVec(Ct, O.rayOf(next.t.yaw_deg, next.t.pitch_deg));
    if (d[2] <= 0.05 || Math.hypot(d[0] / d[2], d[1] / d[2]) * cam.f > Math.min(cam.W, cam.H) / 2) {
      // off the screen: an arrow from the middle towards it
      const a = Math.atan2(d[1], d[0]);
      const r = Math.min(cam.W, cam.H) / 2 - 30;
      const x = cam.cx + r * Math.cos(a), y = cam.cy + r * Math.sin(a);
      ctx.save();
      ctx.translate(x, y);
      ctx.rotate(a);
      ctx.beginPath();
      ctx.moveTo(16, 0);
      ctx.lineTo(-10, -12);
      ctx.lineTo(-10, 12);
      ctx.closePath();
      ctx.fillStyle = '#ffb300';
      ctx.fill();
      ctx.restore();
    }
  }
  drawMap(C);
  guide(C, next);
}

const angleDeg = (a, b) => Math.acos(Math.min(1, a[0] * b[0] + a[1] * b[1] + a[2] * b[2])) * O.DEG;

/** Whether the axis has stayed within STEADY_DEG for STEADY_MS (a sensor may report only changes). */
const steady = () => cap.still != null && performance.now() - cap.still.t >= STEADY_MS;

function guide(C, next) {
  const done = cap.targets.filter((t) => t.done).length;
  el.count.textContent = `${done} of ${cap.targets.length}`;
  el.finish.disabled = cap.shots.length < 2 || cap.busy;
  if (!next) {
    el.guide.textContent = 'All targets shot. Press Finish to stitch.';
    return;
  }
  if (next.d < AIM_TOL_DEG) {
    const still = steady();
    el.guide.textContent = still ? 'Hold still…' : 'On target: hold still.';
    if (still && cap.auto && !cap.busy && cap.state === 'aiming') shoot().catch(() => {});
    return;
  }
  const aim = O.aimOf(C);
  const dy = O.yawDiff(next.t.yaw_deg, aim.yaw_deg);
  const dp = next.t.pitch_deg - aim.pitch_deg;
  const turn = Math.abs(next.t.pitch_deg) >= 89.9 ? '' : Math.abs(dy) >= 2 ? `turn ${dy > 0 ? 'right' : 'left'} ${Math.round(Math.abs(dy))}°` : '';
  const tilt = Math.abs(dp) >= 2 ? `tilt ${dp > 0 ? 'up' : 'down'} ${Math.round(Math.abs(dp))}°` : '';
  el.guide.textContent = `${[turn, tilt].filter(Boolean).join(', ') || 'almost there'} — to the orange dot.`;
}

// ------------------------------------------------------------------ shots

/** A still: ImageCapture's full-resolution photo when it gives one of the video's shape, else the video frame. */
async function still() {
  const v = el.video;
  if (cap.imageCapture) {
    try {
      const blob = await Promise.race([cap.imageCapture.takePhoto(), new Promise((_, no) => setTimeout(() => no(new Error('timeout')), 3000))]);
      const bmp = await createImageBitmap(blob);
      const same = Math.abs(bmp.width / bmp.height - v.videoWidth / v.videoHeight) < 0.01;
      const size = { width: bmp.width, height: bmp.height };
      bmp.close();
      if (same) return { blob, ...size };
    } catch {
      // a canvas or a browser without photos: the frame below from now on
    }
    cap.imageCapture = null;
  }
  const c = document.createElement('canvas');
  c.width = v.videoWidth;
  c.height = v.videoHeight;
  c.getContext('2d').drawImage(v, 0, 0);
  const blob = await new Promise((r) => c.toBlob(r, 'image/jpeg', 0.92));
  if (!blob) throw new Error('The camera’s picture could not be saved (out of memory?).');
  return { blob, width: c.width, height: c.height };
}

/** Takes a shot now (the manual shutter, and the automatic one when on target and steady). */
export async function shoot() {
  if (cap.state !== 'aiming') throw new Error('Start a capture first (the Capture button).');
  if (cap.busy) throw new Error('A shot is being taken.');
  const C = cameraNow();
  if (!C) throw new Error('The phone’s orientation is not known yet.');
  cap.busy = true;
  setCaptureState('shooting');
  try {
    const next = nearestTarget(C);
    const s = await still();
    const target = next && next.d < AIM_TOL_DEG * 3 ? next.i : null;
    if (target != null) cap.targets[target].done = true;
    const aim = O.aimOf(C);
    const shot = { name: `shot-${String(cap.shots.length + 1).padStart(3, '0')}.jpg`, ...s, C, ...aim, target };
    await paintShot(shot).catch(() => {}); // the map is a guide: a shot it cannot show is still taken
    cap.shots.push(shot);
    if (await saveShot(shot, savedMeta(), cap.fresh)) cap.fresh = false;
    liveStitch();
    el.flash.classList.remove('flash');
    void el.flash.offsetWidth;
    el.flash.classList.add('flash');
    if (cap.still) cap.still.t = performance.now(); // steady again before the next automatic shot
    return publicShot(shot);
  } finally {
    cap.busy = false;
    if (cap.state === 'shooting') setCaptureState('aiming');
  }
}

/** What the capture kept on the device says besides its shots (capture-store.js). */
const savedMeta = () => ({ hfov: cap.hfov, rowsText: cap.rowsText, auto: cap.auto, source: cap.source, targets: cap.targets });

const publicShot = (s) => ({ name: s.name, width: s.width, height: s.height, yaw_deg: s.yaw_deg, pitch_deg: s.pitch_deg, roll_deg: s.roll_deg, target: s.target });

/** cameras.json of the shots: each one's sensor rotation, the focal length from the field of view. */
function initCameras(shots = cap.shots, hfov = cap.hfov, source = cap.source) {
  const first = shots[0];
  const { f } = fovs(first.width, first.height, hfov);
  return {
    intrinsics: { f, cx: (first.width - 1) / 2, cy: (first.height - 1) / 2 },
    images: shots.map((s) => ({ name: s.name, width: s.width, height: s.height, q: O.camerasJsonQ(s.C) })),
    capture: { source, hfov_deg: hfov, screen_angle_deg: screenAngle() },
  };
}

/**
 * The shots and their cameras.json (the sensor's start) as one zip: those of the capture running
 * or finished, else the capture kept on the device. Rejects in words when there are none.
 */
export async function zipShots() {
  let shots = cap.shots, hfov = cap.hfov, source = cap.source;
  if (!shots.length) {
    const kept = await loadSaved();
    if (!kept) throw new Error('There are no shots to download: capture first.');
    ({ shots } = kept);
    ({ hfov, source } = kept.meta);
  }
  const files = [];
  for (const s of shots) files.push({ name: s.name, bytes: new Uint8Array(await s.blob.arrayBuffer()) });
  const json = JSON.stringify(initCameras(shots, hfov, source), null, 1) + '\n';
  files.push({ name: 'cameras.json', bytes: new TextEncoder().encode(json) });
  return zipStored(files);
}

// ------------------------------------------------------------------ the live stitch

const capturing = () => cap.state === 'aiming' || cap.state === 'shooting';

/** A shot at the live stitch's size: {name, width, height, rgba, C} (decoded once, kept). */
async function smallShot(s) {
  let small = cap.live.small.get(s.name);
  if (!small) {
    const k = Math.min(1, LIVE_SIDE / Math.max(s.width, s.height));
    const width = Math.max(8, Math.round(s.width * k)), height = Math.max(8, Math.round(s.height * k));
    const bmp = await createImageBitmap(s.blob, { resizeWidth: width, resizeHeight: height, resizeQuality: 'high' });
    const ctx = new OffscreenCanvas(width, height).getContext('2d', { willReadFrequently: true });
    ctx.drawImage(bmp, 0, 0);
    bmp.close();
    small = { name: s.name, width, height, rgba: ctx.getImageData(0, 0, width, height).data, C: s.C };
    cap.live.small.set(s.name, small);
  }
  return small;
}

/**
 * Stitches the shots so far, small, from the sensor's start (in the page's worker, between
 * shots), and draws the sphere on the coverage map. One at a time: a shot taken meanwhile asks
 * for one more after it. A failure only leaves the map as it was (the map is a guide).
 */
function liveStitch() {
  if (cap.live.running) {
    cap.live.again = true;
    return;
  }
  if (cap.shots.length < 2 || !stitcher) return;
  cap.live.running = (async () => {
    do {
      cap.live.again = false;
      const shots = await Promise.all(cap.shots.map(smallShot));
      const t0 = performance.now();
      const job = await stitcher.align(shots.map(({ name, width, height, rgba }) => ({ name, width, height, rgba })),
        { init: JSON.stringify(initCameras(shots)), alignMaxSide: LIVE_SIDE, workers: 1 });
      const pano = await job.render({ width: LIVE_WIDTH, covered: true });
      job.close();
      if (!capturing() || !cap.map) return;
      const off = Math.max(...sensorDisagreement(job.cameras).map((o) => o.deg ?? 0));
      const figures = { shots: shots.length, ms: performance.now() - t0, cameras: job.cameras, sensorOffDeg: off };
      if (off > LIVE_TRUST_DEG) {
        cap.live.rejected = figures;
      } else {
        cap.live.last = figures;
        drawLive(pano);
        measuredFov(shots[0], job.cameras);
      }
    } while (cap.live.again && capturing());
  })().catch((e) => {
    cap.live.error = e.message;
  }).finally(() => {
    cap.live.running = null;
  });
}

/**
 * The field of view the live stitch found (the shots' own, whatever was typed): kept as the
 * capture's, and the dots not yet shot planned again for it when it differs enough from the
 * one they were planned for (rows given by `start({rows})` stay as given). A dot near a shot
 * already taken is done.
 */
function measuredFov(small, cams) {
  const f = cams?.intrinsics?.f;
  if (!(f > 0) || cams.verdict?.status === 'failed') return;
  const hfov = 2 * Math.atan(Math.max(small.width, small.height) / 2 / f) * O.DEG;
  if (!(hfov > 10 && hfov < 170)) return;
  cap.hfovMeasured = hfov;
  cap.hfov = hfov; // the finish's hint and the cameras.json start
  el.found.textContent = ` · field of view ${Math.round(hfov)}°`;
  if (cap.rowsText || Math.abs(hfov / cap.hfovPlanned - 1) <= REPLAN_SHARE) return;
  makeTargets();
  for (const t of cap.targets) {
    const ray = O.rayOf(t.yaw_deg, t.pitch_deg);
    if (cap.shots.some((s) => O.offAxisDeg(s.C, ray) < AIM_TOL_DEG * 3)) t.done = true;
  }
}

/**
 * The live sphere onto the coverage map. The render is the covered part (`crop` places it on
 * its sphere; uncovered pixels transparent); the render's longitude 0 is in its middle, the
 * map's at its left.
 */
function drawLive(pano) {
  const c = pano.crop ?? { fullWidth: pano.width, fullHeight: pano.height, left: 0, top: 0, width: pano.width, height: pano.height };
  const part = new OffscreenCanvas(c.width, c.height);
  part.getContext('2d').putImageData(new ImageData(new Uint8ClampedArray(pano.rgba.buffer, pano.rgba.byteOffset, pano.rgba.byteLength), c.width, c.height), 0, 0);
  const sphere = new OffscreenCanvas(c.fullWidth, c.fullHeight);
  sphere.getContext('2d').drawImage(part, c.left, c.top);
  const live = new OffscreenCanvas(MAP_W, MAP_H);
  const ctx = live.getContext('2d');
  ctx.imageSmoothingQuality = 'high';
  const half = c.fullWidth / 2;
  ctx.drawImage(sphere, half, 0, half, c.fullHeight, 0, 0, MAP_W / 2, MAP_H);
  ctx.drawImage(sphere, 0, 0, half, c.fullHeight, MAP_W / 2, 0, MAP_W / 2, MAP_H);
  cap.map.live = live;
}

// ------------------------------------------------------------------ the coverage map

function resetMap() {
  const canvas = new OffscreenCanvas(MAP_W, MAP_H);
  const ctx = canvas.getContext('2d', { willReadFrequently: true });
  ctx.fillStyle = 'rgba(0, 0, 0, 0.55)';
  ctx.fillRect(0, 0, MAP_W, MAP_H);
  cap.map = { canvas, ctx, covered: new Uint8Array(MAP_W * MAP_H) };
}

/** Paints a shot's low-resolution photo where it lies on the sphere (nearest pixel, over the earlier ones). */
async function paintShot(shot) {
  const tw = 64, th = Math.max(1, Math.round((64 * shot.height) / shot.width));
  const bmp = await createImageBitmap(shot.blob, { resizeWidth: tw, resizeHeight: th });
  const small = new OffscreenCanvas(tw, th).getContext('2d');
  small.drawImage(bmp, 0, 0);
  bmp.close();
  const px = small.getImageData(0, 0, tw, th).data;
  const f = fovs(shot.width, shot.height).f * (tw / shot.width);
  const Ct = O.transpose(shot.C);
  const m = cap.map;
  const img = m.ctx.getImageData(0, 0, MAP_W, MAP_H);
  for (let j = 0; j < MAP_H; j++) {
    const pitch = 90 - ((j + 0.5) * 180) / MAP_H;
    for (let i = 0; i < MAP_W; i++) {
      const c = O.mulVec(Ct, O.rayOf(((i + 0.5) * 360) / MAP_W, pitch));
      if (c[2] <= 0) continue;
      const u = Math.round((f * c[0]) / c[2] + (tw - 1) / 2), v = Math.round((f * c[1]) / c[2] + (th - 1) / 2);
      if (u < 0 || v < 0 || u >= tw || v >= th) continue;
      const k = (j * MAP_W + i) * 4, q = (v * tw + u) * 4;
      img.data[k] = px[q];
      img.data[k + 1] = px[q + 1];
      img.data[k + 2] = px[q + 2];
      img.data[k + 3] = 255;
      m.covered[j * MAP_W + i] = 1;
    }
  }
  m.ctx.putImageData(img, 0, 0);
}

/** The map on screen: the shots so far, the dots, and where the camera points now. */
function drawMap(C) {
  const c = el.map;
  if (!cap.map || !c) return;
  const dpr = window.devicePixelRatio || 1;
  if (c.width !== Math.round(c.clientWidth * dpr)) {
    c.width = Math.round(c.clientWidth * dpr);
    c.height = Math.round(c.clientHeight * dpr);
  }
  const ctx = c.getContext('2d');
  const sx = c.width / MAP_W, sy = c.height / MAP_H;
  ctx.clearRect(0, 0, c.width, c.height); // (the map's shade is see-through: not drawn over the last frame's)
  ctx.drawImage(cap.map.canvas, 0, 0, c.width, c.height);
  if (cap.map.live) ctx.drawImage(cap.map.live, 0, 0, c.width, c.height); // the stitched sphere over the shots
  const at = (yaw, pitch) => [(O.wrap360(yaw) / 360) * MAP_W * sx, ((90 - pitch) / 180) * MAP_H * sy];
  for (const t of cap.targets) {
    const [x, y] = at(t.yaw_deg, t.pitch_deg);
    ctx.beginPath();
    ctx.arc(x, y, 2.5 * dpr, 0, 2 * Math.PI);
    ctx.fillStyle = t.done ? 'rgba(255,255,255,0.8)' : '#ffb300';
    ctx.fill();
  }
  const a = O.aimOf(C);
  const [x, y] = at(a.yaw_deg, a.pitch_deg);
  ctx.beginPath();
  ctx.arc(x, y, 5 * dpr, 0, 2 * Math.PI);
  ctx.strokeStyle = '#fff';
  ctx.lineWidth = 1.5 * dpr;
  ctx.stroke();
}

/** The fraction of the coverage map's pixels a shot covers (an equirect's pixels, not solid angle). */
const coverage = () => (cap.map ? cap.map.covered.reduce((s, v) => s + v, 0) / (MAP_W * MAP_H) : 0);

// ------------------------------------------------------------------ start / stop / finish

function stopDevices() {
  cancelAnimationFrame(cap.raf);
  cap.raf = 0;
  for (const off of cap.listeners.splice(0)) off();
  try { cap.sensor?.stop(); } catch { /* already stopped */ }
  cap.sensor = null;
  for (const t of cap.stream?.getTracks() ?? []) t.stop();
  cap.stream = null;
  cap.track = null;
  el.video.srcObject = null;
  cap.wakeLock?.release().catch(() => {});
  cap.wakeLock = null;
}

function showPanel(on) {
  el.panel.hidden = !on;
  document.documentElement.classList.toggle('capturing', on);
}

function showCaptureError(e) {
  cap.error = e.message;
  el.message.textContent = e.message;
  el.message.hidden = false;
  el.fallback.hidden = false;
  setCaptureState('error');
}

export async function start(opts = {}) {
  if (cap.state === 'asking' || cap.state === 'aiming' || cap.state === 'shooting') throw new Error('A capture is already running.');
  if (['loading', 'aligning', 'rendering'].includes(app.state)) throw new Error('Wait for the stitch under way to end (or cancel it) before capturing.');
  let kept = null;
  if (opts.resume) {
    kept = await loadSaved();
    if (!kept) throw new Error('There is no capture kept on this device to resume: press Capture to start one.');
  }
  if (opts.rows != null) parseGrid(String(opts.rows)); // throws its words on bad text
  const hfov = kept ? kept.meta.hfov : opts.hfov != null ? Number(opts.hfov) : Number(el.fov.value) || DEFAULT_HFOV;
  if (!(hfov > 10 && hfov < 170)) throw new Error('The camera’s field of view must be between 10° and 170°.');
  cap.hfov = hfov;
  cap.hfovTyped = hfov;
  cap.hfovPlanned = hfov;
  cap.hfovMeasured = null;
  el.found.textContent = '';
  cap.rowsText = kept ? kept.meta.rowsText : opts.rows != null ? String(opts.rows) : null;
  cap.auto = opts.auto != null ? opts.auto !== false : kept ? kept.meta.auto !== false : true;
  cap.shots = kept ? kept.shots : [];
  cap.fresh = !kept;
  cap.live = { running: null, again: false, last: null, rejected: null, small: new Map() };
  cap.sensorOff = null;
  cap.targets = [];
  cap.reading = null;
  cap.source = null;
  cap.still = null;
  cap.error = null;
  el.message.hidden = true;
  el.fallback.hidden = true;
  setCaptureState('asking');
  showPanel(true);
  el.guide.textContent = 'Allow the camera, and motion & orientation, when the browser asks.';
  try {
    await startOrientation();
    await startCamera();
  } catch (e) {
    stopDevices();
    showPanel(false);
    showCaptureError(e);
    throw e;
  }
  try {
    cap.wakeLock = await navigator.wakeLock?.request('screen');
  } catch {
    cap.wakeLock = null; // the screen may dim: not a reason to stop
  }
  if (kept) {
    // the dots of the capture kept (those shot done), its shots on the map
    cap.targets = kept.meta.targets.map((t) => ({ ...t }));
    resetMap();
    for (const s of cap.shots) await paintShot(s).catch(() => {});
    setCaptureState('aiming');
    liveStitch();
  } else {
    makeTargets();
    resetMap();
  }
  setCaptureState('aiming');
  draw();
}

/**
 * Ends the capture and stitches the shots → the stitch's cameras. `start`: 'automatic' (default)
 * lets the photos place themselves with the capture's field of view as the hint, so a compass that
 * drifted or jumped near metal does not matter (docs/capture.md: 15° of drift and a 25° jump are
 * absorbed; from the sensor they are not); 'sensor' starts the alignment from the sensor's
 * rotations (a cameras.json dropped with the photos), for shots with too little detail to place
 * themselves, and what 'automatic' falls back to when the photos cannot all place themselves.
 * Either way sensorOff() then tells how far the sensor was from each shot found.
 */
export async function finish({ start: from = 'automatic' } = {}) {
  if (from !== 'sensor' && from !== 'automatic') throw new Error(`The capture's stitch starts from 'sensor' or 'automatic', not ${JSON.stringify(from)}.`);
  if (cap.state !== 'aiming' && cap.state !== 'shooting') throw new Error('No capture is running.');
  while (cap.busy) await new Promise((r) => setTimeout(r, 20));
  if (cap.shots.length < 2) throw new Error('Take at least two overlapping shots before finishing.');
  const init = initCameras();
  stopDevices();
  showPanel(false);
  setCaptureState('done');
  showKept();
  await cap.live.running; // a live stitch under way ends first (the worker does one job at a time)
  // The capture is a new set of photos: it replaces any loaded before, with their hints and result.
  newSet();
  const files = cap.shots.map((s) => new File([s.blob], s.name, { type: 'image/jpeg' }));
  if (from === 'sensor') files.push(new File([JSON.stringify(init, null, 1)], 'cameras.json', { type: 'application/json' }));
  await addFiles(files);
  if (app.state === 'error') throw new Error(app.error);
  cap.startUsed = from;
  let cams = null;
  // the photos placing themselves settle in a frame of their own (one shot's, tilted by its
  // pitch): the result is turned to the sensor's heading and horizon (Mosaic.orientLike)
  app.orientLike = JSON.stringify(init);
  if (from === 'automatic') {
    pageEl.hfov.value = cap.hfov;
    app.hfovFromUser = true; // the field of view the capture was given, as if typed
    setStart('automatic');
    try {
      cams = await stitch();
    } catch (e) {
      if (/cancelled/.test(e.message)) throw e;
      cams = null; // too little detail to place themselves: from the sensor below
    }
    // every shot placed, or else the sensor's start (which places every shot, drifted or not)
    if (cams && cams.images.some((im) => im.placed === false)) cams = null;
    if (!cams) {
      cap.startUsed = 'sensor (the photos could not all place themselves)';
      setInit(JSON.stringify(init), 'the phone’s sensor');
    }
  }
  if (!cams) cams = await stitch();
  cap.sensorOff = sensorDisagreement(cams);
  return cams;
}

/**
 * How far the sensor was from where the photos were found, per shot: the angle between the
 * rotation from the first shot to this one as the sensor had it and as the stitch found it
 * (degrees; null for a shot the stitch left out). A compass that drifted or jumped shows here.
 */
function sensorDisagreement(cams) {
  const found = new Map((cams.images || []).filter((im) => im.placed !== false).map((im) => {
    const [w, x, y, z] = im.q;
    return [im.name, O.transpose(O.quatToMat([x, y, z, w]))]; // camera → world
  }));
  const ref = cap.shots.find((s) => found.has(s.name));
  if (!ref) return [];
  const F0 = found.get(ref.name);
  return cap.shots.map((s) => {
    if (!found.has(s.name)) return { name: s.name, deg: null };
    const sensorRel = O.matMul(O.transpose(ref.C), s.C);
    const foundRel = O.matMul(O.transpose(F0), found.get(s.name));
    return { name: s.name, deg: O.angleBetween(sensorRel, foundRel) };
  });
}

/** Closes the capture without stitching (the shots taken stay kept on the device: Resume). */
function close() {
  stopDevices();
  showPanel(false);
  setCaptureState('idle');
  showKept();
}

/** The Resume / Download / Discard line: shown while a capture is kept on the device. */
async function showKept() {
  const n = await savedCount();
  el.kept.hidden = n === 0;
  el.resume.textContent = `Resume the capture (${n} shot${n === 1 ? '' : 's'})`;
}

/** Downloads zipShots() as spheremosaic-shots.zip. */
async function downloadShots() {
  const url = URL.createObjectURL(await zipShots());
  const a = document.createElement('a');
  a.href = url;
  a.download = 'spheremosaic-shots.zip';
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}

export function setupCapture() {
  for (const id of ['capture-start', 'capture-panel', 'capture-video', 'capture-overlay', 'capture-guide', 'capture-count',
    'capture-shoot', 'capture-finish', 'capture-close', 'capture-message', 'capture-fallback', 'capture-fov', 'capture-flash', 'capture-map',
    'capture-kept', 'capture-resume', 'capture-download', 'capture-discard', 'capture-found']) {
    el[id.replace('capture-', '')] = $(id);
  }
  el.start.addEventListener('click', () => start().catch((e) => {
    if (cap.state === 'error') return; // shown, with the way out
    el.message.textContent = e.message; // refused before asking (a stitch running, a bad field of view)
    el.message.hidden = false;
  }));
  el.shoot.addEventListener('click', () => shoot().catch((e) => { el.guide.textContent = e.message; }));
  // (a stitch's own errors are shown by the page, as for dropped photos)
  el.finish.addEventListener('click', () => finish().catch((e) => { if (!el.panel.hidden) el.guide.textContent = e.message; }));
  el.close.addEventListener('click', close);
  el.resume.addEventListener('click', () => start({ resume: true }).catch((e) => {
    if (cap.state === 'error') return;
    el.message.textContent = e.message;
    el.message.hidden = false;
  }));
  el.download.addEventListener('click', () => downloadShots().catch((e) => {
    el.message.textContent = e.message;
    el.message.hidden = false;
  }));
  el.discard.addEventListener('click', async () => {
    await discardSaved();
    showKept();
  });
  showKept();
  el.fallback.addEventListener('click', () => {
    el.message.hidden = true;
    el.fallback.hidden = true;
    $('drop').scrollIntoView({ behavior: 'smooth', block: 'center' });
    $('drop').focus();
  });
  setCaptureState('idle');
  return {
    start,
    targets: () => cap.targets.map((t) => ({ yaw_deg: t.yaw_deg, pitch_deg: t.pitch_deg, done: t.done })),
    shoot,
    finish,
    shots: () => cap.shots.map(publicShot),
    init: () => (cap.shots.length ? initCameras() : null),
    /** After finish(): [{name, deg}] how far the sensor's rotation of each shot was from the one found. */
    sensorOff: () => cap.sensorOff ?? null,
    /** The fraction of the coverage map (an equirect) the shots so far cover. */
    coverage,
    /**
     * The live stitch during the capture: the last one drawn {shots, ms, cameras, sensorOffDeg}
     * or null, `running` while one is under way, `rejected` the last one not drawn (LIVE_TRUST_DEG).
     */
    live: () => ({ ...(cap.live.last ?? { shots: 0 }), running: cap.live.running != null, rejected: cap.live.rejected }),
    /** The field of view typed, measured by the live stitch (null before) and planned for (degrees). */
    fov: () => ({ typed: cap.hfovTyped ?? null, measured: cap.hfovMeasured ?? null, planned: cap.hfovPlanned ?? null }),
    /** How many shots the capture kept on this device has (Promise<number>; 0: none). */
    saved: savedCount,
    /** The shots and their cameras.json (the sensor's start) as one zip (Promise<Blob>). */
    zip: zipShots,
    /** After finish(): where the stitch started from ('automatic', 'sensor', or 'sensor (…)' after a fallback). */
    get startUsed() { return cap.startUsed ?? null; },
    get state() { return cap.state; },
    get error() { return cap.error; },
    get source() { return cap.source; },
  };
}
