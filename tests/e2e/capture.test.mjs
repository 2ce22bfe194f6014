// Capture on the phone (issue 30). Part 1, Node only: the orientation maths of
// www/capture-orientation.js (deviceorientation / orientation-sensor readings → the camera's
// heading, elevation and roll → cameras.json's q), checked against orientations worked out by hand
// and against the grid's own camera-to-world (www/grid.js), and by round trips.
//
//   node --test tests/e2e/capture.test.mjs
import { test } from 'node:test';
import assert from 'node:assert/strict';
import * as O from '../../www/capture-orientation.js';
import { cameraToWorld as gridCameraToWorld } from '../../www/grid.js';
import { rng } from './lib.mjs';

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
