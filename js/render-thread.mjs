// One render in a worker thread (js/node.mjs renderInThread): the cameras and the photos in
// workerData, the core's render result back as a message (its pixels transferred). The thread
// is terminated when the caller's signal aborts: a render is one call into wasm that cannot look
// at a signal on its own.
import { parentPort, workerData } from 'node:worker_threads';
import { core } from './node.mjs';

const { camerasJson, photos, settings, auto } = workerData;
try {
  const w = await core();
  const m = new w.Mosaic();
  for (const p of photos) {
    if (p.rgba != null) m.addImage(p.name, p.width, p.height, p.rgba);
    else m.addEncodedImage(p.name, p.data);
  }
  m.setInit(camerasJson);
  if (auto) settings.width = m.suggestedPanoWidth();
  const result = m.render(settings);
  m.free();
  const own = result.images.map((i) => i.rgba.buffer).filter((b, i) => b.byteLength === result.images[i].rgba.byteLength);
  parentPort.postMessage({ result }, own);
} catch (e) {
  parentPort.postMessage({ error: e?.message ?? String(e) });
}
