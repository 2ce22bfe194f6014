// The capture kept on the phone as it is shot (IndexedDB), so that a capture cut short — the
// page closed, the phone locked, the browser reloaded — can be resumed where it stopped. One
// capture is kept: its settings and targets under 'meta', each shot (the JPEG and its sensor
// rotation) under its name in 'shots'. A new capture replaces it from its first shot on, not
// before: pressing Capture by mistake loses nothing until a new photo is taken.
//
// Browsers may refuse IndexedDB (a private window) or evict it under storage pressure: every
// function here then fails quietly (returns null / false) and the capture goes on unsaved.

const DB = 'spheremosaic-capture';
const VERSION = 1;

function open() {
  return new Promise((resolve, reject) => {
    let req;
    try {
      req = indexedDB.open(DB, VERSION);
    } catch (e) {
      reject(e);
      return;
    }
    req.onupgradeneeded = () => {
      const db = req.result;
      if (!db.objectStoreNames.contains('meta')) db.createObjectStore('meta');
      if (!db.objectStoreNames.contains('shots')) db.createObjectStore('shots', { keyPath: 'name' });
    };
    req.onsuccess = () => resolve(req.result);
    req.onerror = () => reject(req.error);
    req.onblocked = () => reject(new Error('the saved capture is open in another tab'));
  });
}

/** Runs `fn(stores)` in one transaction over 'meta' and 'shots'; resolves with fn's result when it commits. */
async function transact(mode, fn) {
  const db = await open();
  try {
    return await new Promise((resolve, reject) => {
      const tx = db.transaction(['meta', 'shots'], mode);
      let out;
      tx.oncomplete = () => resolve(out);
      tx.onerror = () => reject(tx.error);
      tx.onabort = () => reject(tx.error || new Error('the saved capture could not be written'));
      const req = fn({ meta: tx.objectStore('meta'), shots: tx.objectStore('shots') });
      if (req) req.onsuccess = () => { out = req.result; };
    });
  } finally {
    db.close();
  }
}

/**
 * Saves `shot` ({name, blob, width, height, C, yaw_deg, pitch_deg, roll_deg, target}) with the
 * capture's `meta` ({hfov, rowsText, auto, source, targets}); `first`: the shot starts a new
 * capture (the one kept before is dropped). → whether it was saved.
 */
export async function saveShot(shot, meta, first) {
  try {
    await transact('readwrite', ({ meta: m, shots }) => {
      if (first) shots.clear();
      m.put({ ...meta, saved: Date.now() }, 'capture');
      return shots.put(shot);
    });
    return true;
  } catch {
    return false;
  }
}

/** The capture kept: {meta, shots (in capture order)}, or null when there is none (or no storage). */
export async function loadSaved() {
  try {
    const meta = await transact('readonly', ({ meta: m }) => m.get('capture'));
    if (!meta) return null;
    const shots = await transact('readonly', ({ shots: s }) => s.getAll());
    if (!shots?.length) return null;
    shots.sort((a, b) => (a.name < b.name ? -1 : a.name > b.name ? 1 : 0));
    return { meta, shots };
  } catch {
    return null;
  }
}

/** How many shots the capture kept has (0 when none): what the Resume button says. */
export async function savedCount() {
  try {
    return (await transact('readonly', ({ shots }) => shots.count())) ?? 0;
  } catch {
    return 0;
  }
}

/** Forgets the capture kept (the Discard button). */
export async function discardSaved() {
  try {
    await transact('readwrite', ({ meta, shots }) => {
      shots.clear();
      return meta.clear();
    });
  } catch {
    // nothing kept, or no storage: nothing to forget
  }
}
