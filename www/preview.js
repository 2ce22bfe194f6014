// Drawing: the grid preview (an equirectangular sketch with each photo painted where the grid
// starts it, its outline and its number, so a wrong order or pitch shows at a glance) and, after
// a stitch, the result: the flat equirectangular preview and the spherical viewer's image.

import { gridPoses, mulVec, rayToLonLat } from './grid.js';
import { SphereViewer } from './viewer.js';
import { app, el, currentRows } from './state.js';

let viewer = null;

/** Makes the spherical viewer on #viewer (its renderer in data-renderer) and the Fullscreen button. */
export function setupViewer() {
  viewer = new SphereViewer(el.viewer);
  el.viewer.dataset.renderer = viewer.mode;
  el.fullscreen.addEventListener('click', () => viewer.toggleFullscreen());
  return viewer;
}

/** A new stitch or set: the viewer frames its next image on the covered part again. */
export function resetViewer() {
  viewer?.resetView();
}

/** The widest texture the viewer shows unscaled (the GPU's MAX_TEXTURE_SIZE), if known. */
export function viewerMaxTexture() {
  return viewer?.maxTex;
}

/**
 * Shows a stitched mosaic: `full` (an OffscreenCanvas of it) in the flat preview, cropped to the
 * part the photos cover (a partial pan is not a thin strip in a black sphere; #flat's data-crop
 * says which part), and `pano` ({width, height, data}) in the viewer.
 */
export function showMosaic(full, pano) {
  const crop = coverage(pano);
  const fctx = el.flat.getContext('2d');
  el.flat.width = 960;
  el.flat.height = Math.max(16, Math.round((960 * crop.height) / crop.width));
  el.flat.dataset.crop = `${crop.left},${crop.top},${crop.width},${crop.height}`;
  fctx.fillStyle = '#05080a';
  fctx.fillRect(0, 0, el.flat.width, el.flat.height);
  fctx.imageSmoothingQuality = 'high';
  fctx.drawImage(full, crop.left, crop.top, crop.width, crop.height, 0, 0, el.flat.width, el.flat.height);
  viewer.setImage(pano);
}

/** Bounding box of the covered (alpha > 0) pixels, widened to even sizes (as the CLI crops). */
export function coverage({ width: w, height: h, data }) {
  let x0 = w, x1 = 0, y0 = h, y1 = 0;
  for (let y = 0; y < h; y++) {
    const row = y * w * 4;
    let first = -1, last = -1;
    for (let x = 0; x < w; x++) {
      if (data[row + x * 4 + 3] > 0) {
        if (first < 0) first = x;
        last = x;
      }
    }
    if (first < 0) continue;
    x0 = Math.min(x0, first);
    x1 = Math.max(x1, last + 1);
    y0 = Math.min(y0, y);
    y1 = y + 1;
  }
  if (x0 >= x1) return { fullWidth: w, width: w, height: h, left: 0, top: 0 };
  if ((x1 - x0) % 2) (x1 < w ? x1++ : x0--);
  if ((y1 - y0) % 2) (y1 < h ? y1++ : y0--);
  return { fullWidth: w, width: x1 - x0, height: y1 - y0, left: x0, top: y0 };
}

function imageAspect() {
  const im = app.images[0];
  return im ? im.height / im.width : 0.75;
}

/** Redraws the grid preview from the Rows box, the field of view and the photos. */
export function drawPreview() {
  const c = el.preview;
  const ctx = c.getContext('2d', { willReadFrequently: true });
  const W = c.width, H = c.height;
  ctx.fillStyle = '#05080a';
  ctx.fillRect(0, 0, W, H);
  const rows = currentRows();
  const hfov = Number(el.hfov.value);
  const ok = rows && hfov > 0 && hfov < 180;
  const poses = ok ? gridPoses(rows) : [];
  const t = Math.tan((hfov * Math.PI) / 360);
  const tv = t * imageAspect();
  if (ok && app.images.length === poses.length) paintInitialMosaic(ctx, W, H, poses, t, tv);
  ctx.strokeStyle = 'rgba(120, 140, 155, 0.35)';
  ctx.lineWidth = 1;
  ctx.fillStyle = '#8796a3';
  ctx.font = '10px system-ui, sans-serif';
  for (let lon = -180; lon <= 180; lon += 30) {
    const x = ((lon + 180) / 360) * W;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H); ctx.stroke();
    if (lon > -180 && lon < 180) ctx.fillText(`${lon}°`, x + 2, H - 3);
  }
  for (let lat = -60; lat <= 60; lat += 30) {
    const y = ((90 - lat) / 180) * H;
    ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(W, y); ctx.stroke();
    ctx.fillText(`${lat}°`, 2, y - 2);
  }
  if (!ok) return;
  const toXY = ([lon, lat]) => [((lon / Math.PI + 1) / 2) * W, (0.5 - lat / Math.PI) * H];
  poses.forEach((p, k) => {
    // border of the photo, sampled, as world rays → lon/lat, unwrapped so the outline is continuous
    const pts = [];
    const N = 16;
    for (let i = 0; i < N; i++) pts.push([-t + (2 * t * i) / N, -tv]);
    for (let i = 0; i < N; i++) pts.push([t, -tv + (2 * tv * i) / N]);
    for (let i = 0; i < N; i++) pts.push([t - (2 * t * i) / N, tv]);
    for (let i = 0; i < N; i++) pts.push([-t, tv - (2 * tv * i) / N]);
    let prev = null;
    const xy = pts.map(([x, y]) => {
      let [lon, lat] = rayToLonLat(mulVec(p.C, [x, y, 1]));
      if (prev != null) while (lon - prev > Math.PI) lon -= 2 * Math.PI;
      if (prev != null) while (prev - lon > Math.PI) lon += 2 * Math.PI;
      prev = lon;
      return toXY([lon, lat]);
    });
    const hue = (k * 137.5) % 360;
    for (const off of [-W, 0, W]) {
      ctx.beginPath();
      xy.forEach(([x, y], i) => (i ? ctx.lineTo(x + off, y) : ctx.moveTo(x + off, y)));
      ctx.closePath();
      ctx.strokeStyle = `hsla(${hue}, 85%, 65%, 0.8)`;
      ctx.stroke();
    }
    const [cx, cy] = toXY(rayToLonLat(mulVec(p.C, [0, 0, 1])));
    ctx.font = 'bold 13px system-ui, sans-serif';
    ctx.lineWidth = 3;
    ctx.strokeStyle = 'rgba(0,0,0,0.8)';
    ctx.strokeText(String(k), cx - 4, cy + 4);
    ctx.fillStyle = '#fff';
    ctx.fillText(String(k), cx - 4, cy + 4);
    ctx.lineWidth = 1;
  });
}

/** Small RGBA copy of a photo for the preview (cached). */
function smallCopy(im) {
  if (!im.small) {
    const w = 96, h = Math.max(1, Math.round((96 * im.height) / im.width));
    const c = new OffscreenCanvas(w, h);
    const cx = c.getContext('2d', { willReadFrequently: true });
    cx.drawImage(im.bitmap, 0, 0, w, h);
    im.small = cx.getImageData(0, 0, w, h);
  }
  return im.small;
}

/**
 * Paints the photos where the grid starts them: each preview pixel shows the photo whose axis is
 * nearest among those that see it (a rough initial mosaic, before any alignment).
 */
function paintInitialMosaic(ctx, W, H, poses, t, tv) {
  const smalls = app.images.map(smallCopy);
  const out = ctx.getImageData(0, 0, W, H);
  const o = out.data;
  // world→camera R = Cᵀ: camera x, y, z components are the columns of C dotted with d
  const R = poses.map(({ C }) => [C[0][0], C[1][0], C[2][0], C[0][1], C[1][1], C[2][1], C[0][2], C[1][2], C[2][2]]);
  for (let y = 0; y < H; y++) {
    const lat = (0.5 - (y + 0.5) / H) * Math.PI;
    const cl = Math.cos(lat), dy = -Math.sin(lat);
    for (let x = 0; x < W; x++) {
      const lon = ((x + 0.5) / W - 0.5) * 2 * Math.PI;
      const dx = cl * Math.sin(lon), dz = cl * Math.cos(lon);
      let best = -1, bz = 0, bu = 0, bv = 0;
      for (let k = 0; k < R.length; k++) {
        const r = R[k];
        const cz = r[6] * dx + r[7] * dy + r[8] * dz;
        if (cz <= bz) continue;
        const nx = (r[0] * dx + r[1] * dy + r[2] * dz) / cz;
        const ny = (r[3] * dx + r[4] * dy + r[5] * dz) / cz;
        if (nx <= -t || nx >= t || ny <= -tv || ny >= tv) continue;
        best = k; bz = cz; bu = (nx / t + 1) / 2; bv = (ny / tv + 1) / 2;
      }
      if (best < 0) continue;
      const sm = smalls[best];
      const si = (Math.min(sm.height - 1, (bv * sm.height) | 0) * sm.width + Math.min(sm.width - 1, (bu * sm.width) | 0)) * 4;
      const di = (y * W + x) * 4;
      o[di] = sm.data[si] * 0.8;
      o[di + 1] = sm.data[si + 1] * 0.8;
      o[di + 2] = sm.data[si + 2] * 0.8;
      o[di + 3] = 255;
    }
  }
  ctx.putImageData(out, 0, 0);
}
