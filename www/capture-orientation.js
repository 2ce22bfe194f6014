// The phone's orientation as the stitcher's rotations: pure maths, no DOM (unit-tested in Node,
// tests/e2e/capture.test.mjs).
//
// Frames (each named once, here):
//   device  the W3C DeviceOrientation / Generic Sensor frame: x to the right of the screen in its
//           natural (portrait, for a phone) orientation, y up the screen, z out of the screen
//           towards the user. The rear camera looks along −z.
//   earth   east, north, up (ENU). deviceorientation's R = Rz(α) Rx(β) Ry(γ) maps device → earth;
//           AbsoluteOrientationSensor's quaternion [x, y, z, w] is the same rotation
//           (RelativeOrientationSensor's too, about an arbitrary heading).
//   screen  the device frame turned about z by the screen orientation angle θ
//           (screen.orientation.angle, 90 when a phone is turned counter-clockwise into landscape):
//           x right and y up on the screen as it is now read, device = Rz(−θ) · screen.
//           The camera's video follows the screen, so a photo's "right" is the screen's x.
//   camera  cameras.json's (src/geometry/camera.rs): x right in the photo, y down, z the viewing
//           direction; camera = F · screen with F = diag(1, −1, −1).
//   world   cameras.json's world (www/grid.js, docs/output.md): x right, y down, z forward at yaw 0
//           and pitch 0; here x east, y down, z north: world = W · earth.
//   cameras.json's q maps world → camera: R(q) = Cᵀ with C = W · R · Rz(−θ) · F (camera → world).
// yaw_deg is the compass heading of the camera's axis (0 north, 90 east), pitch_deg its
// elevation above the horizon, roll_deg its turn about the axis (C = R_y(yaw) R_x(pitch) R_z(roll),
// the same decomposition as docs/output.md's y/p/r).

import { matMul, mulVec, quatToMatrix, transpose } from './grid.js';

export const RAD = Math.PI / 180;
export const DEG = 180 / Math.PI;

/** 3×3 matrices are arrays of rows (grid.js's, which the grid and the preview use). */
export { matMul, transpose, mulVec };

export function rotX(a) {
  const c = Math.cos(a), s = Math.sin(a);
  return [[1, 0, 0], [0, c, -s], [0, s, c]];
}
export function rotY(a) {
  const c = Math.cos(a), s = Math.sin(a);
  return [[c, 0, s], [0, 1, 0], [-s, 0, c]];
}
export function rotZ(a) {
  const c = Math.cos(a), s = Math.sin(a);
  return [[c, -s, 0], [s, c, 0], [0, 0, 1]];
}

/** earth (E, N, U) → world (x east, y down, z north). */
const W = [[1, 0, 0], [0, 0, -1], [0, 1, 0]];
/** camera → screen (and back: F is its own inverse). */
const F = [[1, 0, 0], [0, -1, 0], [0, 0, -1]];

/** deviceorientation's α, β, γ (degrees) → device → earth R = Rz(α) Rx(β) Ry(γ). */
export function deviceToEarth(alpha, beta, gamma) {
  return matMul(rotZ((alpha || 0) * RAD), matMul(rotX((beta || 0) * RAD), rotY((gamma || 0) * RAD)));
}

/** A unit quaternion [x, y, z, w] (the orientation sensors' order) → its rotation matrix. */
export function quatToMat([x, y, z, w]) {
  return quatToMatrix([w, x, y, z]);
}

/** A rotation matrix → its unit quaternion [x, y, z, w] (w ≥ 0). */
export function matToQuat(M) {
  const t = M[0][0] + M[1][1] + M[2][2];
  let x, y, z, w;
  if (t > 0) {
    const s = 2 * Math.sqrt(1 + t);
    w = s / 4; x = (M[2][1] - M[1][2]) / s; y = (M[0][2] - M[2][0]) / s; z = (M[1][0] - M[0][1]) / s;
  } else if (M[0][0] > M[1][1] && M[0][0] > M[2][2]) {
    const s = 2 * Math.sqrt(1 + M[0][0] - M[1][1] - M[2][2]);
    w = (M[2][1] - M[1][2]) / s; x = s / 4; y = (M[0][1] + M[1][0]) / s; z = (M[0][2] + M[2][0]) / s;
  } else if (M[1][1] > M[2][2]) {
    const s = 2 * Math.sqrt(1 + M[1][1] - M[0][0] - M[2][2]);
    w = (M[0][2] - M[2][0]) / s; x = (M[0][1] + M[1][0]) / s; y = s / 4; z = (M[1][2] + M[2][1]) / s;
  } else {
    const s = 2 * Math.sqrt(1 + M[2][2] - M[0][0] - M[1][1]);
    w = (M[1][0] - M[0][1]) / s; x = (M[0][2] + M[2][0]) / s; y = (M[1][2] + M[2][1]) / s; z = s / 4;
  }
  const sg = w < 0 ? -1 : 1;
  const n = Math.hypot(x, y, z, w);
  return [(sg * x) / n, (sg * y) / n, (sg * z) / n, (sg * w) / n];
}

/** device → earth R and the screen angle θ (degrees) → camera → world C. */
export function cameraToWorld(R, screenAngle = 0) {
  return matMul(W, matMul(R, matMul(rotZ(-(screenAngle || 0) * RAD), F)));
}

/** The inverse of cameraToWorld: camera → world C and θ → device → earth R. */
export function deviceFromCamera(C, screenAngle = 0) {
  return matMul(transpose(W), matMul(C, matMul(F, rotZ((screenAngle || 0) * RAD))));
}

/** camera → world C → {yaw_deg, pitch_deg, roll_deg} (C = R_y(yaw) R_x(pitch) R_z(roll)). */
export function aimOf(C) {
  const [ax, ay, az] = [C[0][2], C[1][2], C[2][2]];
  const yaw = Math.atan2(ax, az);
  const pitch = Math.asin(Math.max(-1, Math.min(1, -ay)));
  // R_x is the grid's (www/grid.js, src/geometry/rotation.rs): rotX(+pitch) tips the axis
  // (0, 0, 1) to (0, −sin p, cos p), up since world y is down.
  const Z = matMul(transpose(rotX(pitch)), matMul(transpose(rotY(yaw)), C));
  const roll = Math.atan2(Z[1][0], Z[0][0]);
  return { yaw_deg: wrap360(yaw * DEG), pitch_deg: pitch * DEG, roll_deg: roll * DEG };
}

/** {yaw, pitch, roll} in degrees → camera → world C (the inverse of aimOf). */
export function cameraFromAim(yawDeg, pitchDeg, rollDeg = 0) {
  return matMul(rotY(yawDeg * RAD), matMul(rotX(pitchDeg * RAD), rotZ(rollDeg * RAD)));
}

/** The world ray of a heading and elevation (degrees). */
export function rayOf(yawDeg, pitchDeg) {
  const y = yawDeg * RAD, p = pitchDeg * RAD;
  return [Math.sin(y) * Math.cos(p), -Math.sin(p), Math.cos(y) * Math.cos(p)];
}

/** Angle (degrees) between the camera's axis and a world ray. */
export function offAxisDeg(C, ray) {
  const a = [C[0][2], C[1][2], C[2][2]];
  const d = (a[0] * ray[0] + a[1] * ray[1] + a[2] * ray[2]) / (Math.hypot(...ray) || 1);
  return Math.acos(Math.max(-1, Math.min(1, d))) * DEG;
}

/** Angle (degrees) of the rotation taking A to B. */
export function angleBetween(A, B) {
  const M = matMul(transpose(A), B);
  return Math.acos(Math.max(-1, Math.min(1, (M[0][0] + M[1][1] + M[2][2] - 1) / 2))) * DEG;
}

/** cameras.json's q = [w, x, y, z] of world → camera, R(q) = Cᵀ. */
export function camerasJsonQ(C) {
  const [x, y, z, w] = matToQuat(transpose(C));
  return [w, x, y, z];
}

/** The aim of a deviceorientation reading (α, β, γ) on a screen turned by θ. */
export function aimFromEuler(alpha, beta, gamma, screenAngle = 0) {
  return aimOf(cameraToWorld(deviceToEarth(alpha, beta, gamma), screenAngle));
}

/** The aim of an orientation sensor's quaternion [x, y, z, w] on a screen turned by θ. */
export function aimFromQuaternion(q, screenAngle = 0) {
  return aimOf(cameraToWorld(quatToMat(q), screenAngle));
}

/**
 * device → earth R → deviceorientation's {alpha, beta, gamma} in the spec's ranges
 * (α in [0, 360), β in [−180, 180), γ in [−90, 90)); what a test gives the DevTools protocol.
 */
export function eulerOf(R) {
  let beta = Math.asin(Math.max(-1, Math.min(1, R[2][1])));
  let alpha = Math.atan2(-R[0][1], R[1][1]);
  let gamma = Math.atan2(-R[2][0], R[2][2]);
  if (Math.abs(Math.cos(beta)) < 1e-9) { // gimbal lock: all of the turn in α
    alpha = Math.atan2(R[1][0], R[0][0]);
    gamma = 0;
  }
  if (gamma >= Math.PI / 2 || gamma < -Math.PI / 2) {
    // the same rotation with β on the other side of ±90°
    beta = Math.PI - beta;
    gamma += gamma >= Math.PI / 2 ? -Math.PI : Math.PI;
    alpha += Math.PI;
  }
  const wrap180 = (a) => ((((a * DEG + 180) % 360) + 360) % 360) - 180;
  return { alpha: wrap360(alpha * DEG), beta: wrap180(beta), gamma: gamma * DEG };
}

/** The deviceorientation reading that aims the camera at yaw/pitch/roll on a screen turned by θ. */
export function eulerForAim(yawDeg, pitchDeg, rollDeg = 0, screenAngle = 0) {
  return eulerOf(deviceFromCamera(cameraFromAim(yawDeg, pitchDeg, rollDeg), screenAngle));
}

/** The orientation sensor quaternion [x, y, z, w] that aims the camera at yaw/pitch/roll. */
export function quaternionForAim(yawDeg, pitchDeg, rollDeg = 0, screenAngle = 0) {
  return matToQuat(deviceFromCamera(cameraFromAim(yawDeg, pitchDeg, rollDeg), screenAngle));
}

/**
 * Target dots for a photo of fx × fy degrees (across its width and height) and an overlap (a fraction): rows of elevation a photo height less the overlap apart (0°, ±step, …) up to where
 * the top row overlaps a single shot straight up (and down), each row as many headings as cover a
 * full turn with the overlap at the row's edge nearest the horizon.
 */
export function planTargets(fx, fy, overlap = 0.35) {
  const step = fy * (1 - overlap);
  const pitches = [0, 90, -90];
  // rows until the top one overlaps the shot straight up (which reaches down to 90° − fy/2)
  for (let p = step; p - step < 90 - fy * (1 - overlap) && p < 90 - fy / 4; p += step) pitches.push(p, -p);
  pitches.sort((a, b) => Math.abs(a) - Math.abs(b) || b - a);
  const targets = [];
  for (const p of pitches) {
    const edge = Math.max(0, Math.abs(p) - fy / 2);
    const n = Math.abs(p) >= 90 ? 1 : Math.max(3, Math.ceil((360 * Math.cos(edge * RAD)) / (fx * (1 - overlap))));
    for (let k = 0; k < n; k++) targets.push({ yaw_deg: (360 * k) / n, pitch_deg: p, done: false });
  }
  return targets;
}

export function wrap360(a) {
  return ((a % 360) + 360) % 360;
}

/** Signed difference a − b of two headings, in (−180, 180]. */
export function yawDiff(a, b) {
  const d = wrap360(a - b);
  return d > 180 ? d - 360 : d;
}
