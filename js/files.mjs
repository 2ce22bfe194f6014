// Reading and writing files in Node, as the native CLI does (src/pipeline/codec.rs read_file,
// check_output, write_file; src/cameras/mod.rs check_names), for the library (js/node.mjs) and
// the Node CLI (js/cli.mjs):
//
// - reads: regular files only (a FIFO, a device, a folder, or a link to one is refused; the file
//   is opened O_NONBLOCK and checked with fstat, so a FIFO never hangs), at most the native
//   caps; a name a cameras.json gives stays inside the images folder (checked on the text before
//   anything is opened). A symbolic link in the folder is followed wherever it points, as
//   natively: a folder of links into a photo library is a photographer's own (whoever can put
//   a link there could as well copy the file), and what it reaches is read only if it is a
//   regular file within the caps;
// - writes: into a new hidden file beside the target, created exclusively (O_CREAT|O_EXCL, so a
//   planted symlink is never followed) under an unpredictable name, fsynced, then renamed over
//   the target: a kill or a full disk leaves the old file or the complete new one. A target that
//   exists and is not a regular file (a device, FIFO, symlink or folder) is refused in words.
import { randomBytes } from 'node:crypto';
import { constants } from 'node:fs';
import { lstat, mkdir, open, readdir, rename, stat, unlink } from 'node:fs/promises';
import { basename, dirname, extname, isAbsolute, join, relative, resolve, sep } from 'node:path';

/** The largest photo file read, bytes (the native `pipeline::codec::MAX_FILE_BYTES`). */
export const MAX_PHOTO_BYTES = 2 ** 30;
/** The largest cameras.json or .pto read, bytes (the native `cli::input::MAX_CAMERAS_BYTES`). */
export const MAX_CAMERAS_BYTES = 64 * 2 ** 20;

/** What a non-regular file is, in words. */
function kindOf(st) {
  if (st.isDirectory()) return 'a folder';
  if (st.isFIFO()) return 'a FIFO (named pipe)';
  if (st.isCharacterDevice() || st.isBlockDevice()) return 'a device';
  if (st.isSocket()) return 'a socket';
  if (st.isSymbolicLink()) return 'a symbolic link';
  return 'not a regular file';
}

/**
 * Why a name from a cameras.json does not stay inside the images folder, or null: the native
 * rule (`cameras::name_escapes`): not empty, no NUL, not absolute (either separator, or a drive
 * letter), no `..` component.
 */
export function nameEscapes(name) {
  if (typeof name !== 'string' || name === '') return 'is empty';
  if (name.includes('\0')) return 'contains a NUL character';
  if (/^[/\\]/.test(name) || /^[A-Za-z]:/.test(name)) return 'is an absolute path';
  if (name.split(/[/\\]/).includes('..')) return "leaves the images folder (a '..' component)";
  return null;
}

/** Whether `path` (absolute) is `dir` (absolute) or below it. */
export function isInside(dir, path) {
  const r = relative(dir, path);
  return r === '' || (!isAbsolute(r) && r !== '..' && !r.startsWith(`..${sep}`));
}

/**
 * `name` (a cameras.json's) inside `dir` → its path; throws before anything is opened when it
 * leaves the folder (by the native rule, and by path.resolve against the folder).
 */
export function pathInside(dir, name) {
  const why = nameEscapes(name);
  const path = why ? null : resolve(dir, name);
  if (why || !isInside(resolve(dir), path)) {
    throw new Error(`The cameras name a photo “${name}” that ${why ?? 'leaves the images folder'}: a name is a file name (or a path below the images folder) relative to that folder; copy the photo into it.`);
  }
  return path;
}

/**
 * A regular file's bytes, at most `cap` (`what` names it in errors: 'photo', 'cameras'); a
 * symbolic link is followed (module doc).
 */
export async function readRegular(path, { cap, what = 'file' }) {
  const fail = (why) => new Error(`Could not read “${path}” (the ${what}): ${why}.`);
  let st;
  try {
    st = await stat(path);
  } catch (e) {
    throw fail(e.code === 'ENOENT' ? 'no such file' : e.message);
  }
  if (!st.isFile()) throw fail(`it is ${kindOf(st)}, not a regular file; give a file`);
  let fh;
  try {
    // O_NONBLOCK: a FIFO swapped in after the stat opens at once instead of waiting for a writer.
    fh = await open(path, constants.O_RDONLY | constants.O_NONBLOCK | (constants.O_NOCTTY ?? 0));
  } catch (e) {
    throw fail(e.code === 'ENOENT' ? 'no such file' : e.message);
  }
  try {
    const f = await fh.stat();
    if (!f.isFile()) throw fail(`it is ${kindOf(f)}, not a regular file; give a file`);
    if (f.size > cap) throw fail(`the file is ${f.size} bytes; at most ${cap} are read`);
    const buf = Buffer.allocUnsafe(Math.min(cap + 1, f.size + 1));
    let n = 0;
    for (;;) {
      const { bytesRead } = await fh.read(buf, n, buf.length - n, n);
      if (bytesRead === 0) break;
      n += bytesRead;
      if (n === buf.length) {
        if (n > cap) throw fail(`the file grew beyond ${cap} bytes`);
        break; // the size fstat gave, read whole (a file that grows meanwhile is read to its size)
      }
    }
    return buf.subarray(0, n);
  } finally {
    await fh.close();
  }
}

/** A write error in words (`path` the target). */
function writeError(path, e, after = '; nothing was replaced') {
  const why = {
    ENOSPC: 'the disk is full',
    EDQUOT: 'the disk quota is used up',
    EFBIG: 'the file is larger than this system lets a file be',
    EROFS: 'the folder is on a read-only file system',
    EACCES: 'permission denied: this folder cannot be written',
    EPERM: 'permission denied: this folder cannot be written',
    ENOENT: 'the folder does not exist and cannot be made',
    ENOTDIR: 'a part of the path is a file, not a folder',
  }[e.code];
  return new Error(`Could not write “${path}”: ${why ?? e.message}${why ? ` (${e.code})` : ''}${after}.`);
}

/** Throws when `path` exists and is not a regular file (lstat: a symlink is refused as it is). */
async function refuseSpecial(path) {
  const st = await lstat(path).catch(() => null);
  if (st && !st.isFile()) {
    const fix = st.isSymbolicLink() ? 'give a new file name, or remove the link first' : st.isDirectory() ? 'give a new file name (a file inside that folder, say)' : 'give a new file name';
    throw new Error(`Will not write “${path}”: it is ${kindOf(st)}, not a regular file (it is left as it is); ${fix}.`);
  }
  return st;
}

/**
 * `mkdir -p` that ends: Node's `mkdir(…, {recursive: true})` loops for ever where the kernel says
 * ENOENT below a folder that exists (`/proc/nope`).
 */
async function makeFolder(dir) {
  try {
    await mkdir(dir);
    return;
  } catch (e) {
    if (e.code === 'EEXIST') {
      if ((await stat(dir)).isDirectory()) return;
      throw Object.assign(new Error(`“${dir}” is a file, not a folder`), { code: 'ENOTDIR' });
    }
    if (e.code !== 'ENOENT' || dirname(dir) === dir) throw e;
  }
  await makeFolder(dirname(dir));
  await mkdir(dir).catch((e) => {
    if (e.code !== 'EEXIST') throw e;
  });
}

/** A new hidden name beside `path`: `.NAME.PID-RANDOM.part` (the PID tells a stale one). */
const tempName = (path) => join(dirname(path), `.${basename(path)}.${process.pid}-${randomBytes(8).toString('hex')}.part`);
const TEMP = /^\.(.+)\.(\d+)-[0-9a-f]{16}\.part$/;

/**
 * Checks, before any work, that `path` can be written as the native `check_output` does: an
 * image format by the extension when `image` (.png, .jpg, .jpeg), not an existing special file,
 * its folder made if missing, and a file can be created in it (a probe, created exclusively and
 * removed).
 */
export async function checkOutput(path, { image = false } = {}) {
  if (typeof path !== 'string' || path === '') throw new Error('Give the output file name.');
  if (image && !['.png', '.jpg', '.jpeg'].includes(extname(path).toLowerCase())) {
    throw new Error(`The output “${path}” must end in .png or .jpg (.jpeg).`);
  }
  await refuseSpecial(path);
  try {
    await makeFolder(resolve(dirname(path)));
    const probe = tempName(path);
    await (await open(probe, 'wx')).close();
    await unlink(probe);
  } catch (e) {
    throw writeError(path, e, '');
  }
}

/** Removes our leftovers for `path` (`.NAME.PID-….part` of a process that is gone). */
async function removeStale(path) {
  const name = basename(path);
  for (const f of await readdir(dirname(path)).catch(() => [])) {
    const m = TEMP.exec(f);
    if (!m || m[1] !== name || Number(m[2]) === process.pid) continue;
    try {
      process.kill(Number(m[2]), 0);
      continue; // its writer still runs
    } catch (e) {
      if (e.code === 'EPERM') continue; // someone else's live process
    }
    const p = join(dirname(path), f);
    const st = await lstat(p).catch(() => null);
    if (st?.isFile() && (process.getuid === undefined || st.uid === process.getuid())) await unlink(p).catch(() => {});
  }
}

/**
 * Writes `bytes` to `path` whole or not at all: a new file beside it (exclusive create, so no
 * link is followed), written, fsynced and renamed over `path` (the folder made if missing). An
 * existing regular file keeps its permission bits; a special file is refused. Leftovers of
 * writers to the same name that were killed are removed.
 */
export async function writeOutput(path, bytes) {
  const old = await refuseSpecial(path);
  let tmp, fh;
  try {
    await makeFolder(resolve(dirname(path)));
    tmp = tempName(path);
    fh = await open(tmp, 'wx', 0o666);
  } catch (e) {
    throw writeError(path, e);
  }
  try {
    if (old) await fh.chmod(old.mode & 0o7777);
    await fh.writeFile(bytes);
    await fh.sync();
    await fh.close();
    fh = null;
    await refuseSpecial(path);
    await rename(tmp, path);
  } catch (e) {
    await fh?.close().catch(() => {});
    await unlink(tmp).catch(() => {});
    throw e.message?.startsWith('Will not write') ? e : writeError(path, e);
  }
  // The rename itself made durable (best effort: not every system syncs a folder).
  try {
    const d = await open(dirname(path), 'r');
    await d.sync().catch(() => {});
    await d.close();
  } catch {
    // the file is written; only its entry may not be on disk yet
  }
  await removeStale(path);
}
