// The result's downloads: cameras.json at once (in the photos' own pixels); the mosaic as PNG
// (the full 2:1 sphere, uncovered parts transparent) and as JPEG (cropped to the covered part,
// with the GPano XMP the core adds in the worker, as the CLI writes it), both encoded in the
// background after 'done'.

import { el, showError } from './state.js';
import { withGpano } from './worker-client.js';
import { coverage } from './preview.js';

const urls = [];

/**
 * Download links: cameras.json at once; PNG and JPEG encoded in the background after `done`
 * (a large mosaic takes seconds); a click before that waits for its encoding.
 */
export function setDownloads(full, pano, cams) {
  while (urls.length) URL.revokeObjectURL(urls.pop());
  const link = (a, blob) => {
    const u = URL.createObjectURL(blob);
    urls.push(u);
    a.href = u;
  };
  for (const a of [el.dlPng, el.dlJpeg, el.dlJson]) {
    a.removeAttribute('href');
    a.classList.remove('disabled');
  }
  link(el.dlJson, new Blob([JSON.stringify(cams, null, 2) + '\n'], { type: 'application/json' }));
  const jpeg = async () => {
    // Cropped to the covered part (JPEG has no alpha: what is left uncovered becomes black), with
    // the GPano XMP saying where the crop sits on the sphere — the same file the CLI writes.
    const crop = coverage(pano);
    const j = new OffscreenCanvas(crop.width, crop.height);
    const jctx = j.getContext('2d');
    jctx.fillStyle = '#000';
    jctx.fillRect(0, 0, j.width, j.height);
    jctx.drawImage(full, -crop.left, -crop.top);
    const plain = await j.convertToBlob({ type: 'image/jpeg', quality: 0.92 });
    return new Blob([await withGpano(await plain.arrayBuffer(), crop)], { type: 'image/jpeg' });
  };
  const pending = new Map();
  const png = full.convertToBlob({ type: 'image/png' });
  pending.set(el.dlPng, png);
  pending.set(el.dlJpeg, png.then(jpeg)); // one after the other: less memory at once
  for (const [a, p] of pending) {
    const label = a.dataset.label || (a.dataset.label = a.textContent);
    a.textContent = `${label} (encoding…)`;
    p.then((blob) => {
      link(a, blob);
      a.textContent = label;
    }).catch((err) => {
      a.textContent = label;
      a.classList.add('disabled');
      showError(`The ${a === el.dlPng ? 'PNG' : 'JPEG'} could not be made: ${err.message}`);
    });
    a.onclick = async (e) => {
      if (a.href) return; // ready: the browser downloads it
      e.preventDefault();
      await p.catch(() => {});
      if (a.href) a.click();
    };
  }
}
