// The result's downloads: cameras.json at once (in the photos' own pixels); the mosaic as JPEG
// (the part the photos cover, at the size rendered — the photos' own detail by default — with
// the GPano XMP the core adds in the worker, as the CLI writes it) and as PNG (the whole 2:1
// sphere, uncovered parts transparent, when it is at most the page's view width; else the covered
// part, which is then what the link says), both encoded in the background after 'done'.

import { el, showError } from './state.js';
import { withGpano } from './worker-client.js';

const urls = [];

/** No result: the links go (and their memory with them). */
export function clearDownloads() {
  while (urls.length) URL.revokeObjectURL(urls.pop());
  for (const a of [el.dlPng, el.dlJpeg, el.dlJson]) {
    a.removeAttribute('href');
    a.classList.add('disabled');
    a.onclick = null;
    if (a.dataset.label) a.textContent = a.dataset.label;
  }
}

/**
 * Download links for `view` (stitch.js sphereView: `part` the covered part at full size and its
 * `crop` on the sphere, `full` the sphere as the page shows it): cameras.json at once; JPEG and
 * PNG encoded in the background (a large mosaic takes seconds); a click before that waits.
 */
export function setDownloads(view, cams) {
  clearDownloads();
  const link = (a, blob) => {
    const u = URL.createObjectURL(blob);
    urls.push(u);
    a.href = u;
  };
  for (const a of [el.dlPng, el.dlJpeg, el.dlJson]) a.classList.remove('disabled');
  link(el.dlJson, new Blob([JSON.stringify(cams, null, 2) + '\n'], { type: 'application/json' }));
  const { part, crop, full } = view;
  // JPEG has no alpha: what is left uncovered inside the part becomes black (the canvas's
  // transparent black), as the CLI writes it.
  const jpeg = async () => {
    const plain = await part.convertToBlob({ type: 'image/jpeg', quality: 0.92 });
    return new Blob([await withGpano(await plain.arrayBuffer(), crop)], { type: 'image/jpeg' });
  };
  const wholeSphere = full.width === crop.fullWidth;
  const pngLabel = wholeSphere ? 'Download PNG' : `Download PNG (the covered ${crop.width}×${crop.height})`;
  el.dlPng.dataset.label = pngLabel;
  const pending = new Map();
  const png = (wholeSphere ? full : part).convertToBlob({ type: 'image/png' });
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
