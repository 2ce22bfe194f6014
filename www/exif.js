// Minimal EXIF reader: just enough to guess the horizontal field of view of a JPEG.
// Reads the APP1 "Exif" segment (TIFF header, IFD0 → ExifIFD) for:
//   0x920A FocalLength (mm), 0xA405 FocalLengthIn35mmFilm (mm),
//   0xA20E FocalPlaneXResolution, 0xA20F FocalPlaneYResolution, 0xA210 FocalPlaneResolutionUnit,
//   0xA002/0xA003 PixelX/YDimension, 0x0110 Model, 0x0112 Orientation.

const TAGS = {
  0x010f: 'Make',
  0x0110: 'Model',
  0x0112: 'Orientation',
  0x8769: 'ExifIFDPointer',
  0x920a: 'FocalLength',
  0xa002: 'PixelXDimension',
  0xa003: 'PixelYDimension',
  0xa20e: 'FocalPlaneXResolution',
  0xa20f: 'FocalPlaneYResolution',
  0xa210: 'FocalPlaneResolutionUnit',
  0xa405: 'FocalLengthIn35mmFilm',
};
const TYPE_SIZE = { 1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 7: 1, 9: 4, 10: 8 };

/** Parses EXIF from the first bytes of a JPEG; returns {} when there is none. */
export function parseExif(buffer) {
  const dv = new DataView(buffer);
  const out = {};
  if (dv.byteLength < 4 || dv.getUint16(0) !== 0xffd8) return out; // not a JPEG
  let p = 2;
  while (p + 4 <= dv.byteLength) {
    if (dv.getUint8(p) !== 0xff) break;
    const marker = dv.getUint8(p + 1);
    if (marker === 0xd9 || marker === 0xda) break; // EOI / start of scan
    const len = dv.getUint16(p + 2);
    if (marker === 0xe1 && p + 10 <= dv.byteLength && dv.getUint32(p + 4) === 0x45786966 /* Exif */) {
      try {
        readTiff(dv, p + 10, Math.min(dv.byteLength, p + 2 + len), out);
      } catch {
        /* truncated or odd EXIF: use what was read */
      }
      break;
    }
    p += 2 + len;
  }
  return out;
}

function readTiff(dv, start, end, out) {
  const order = dv.getUint16(start);
  const le = order === 0x4949;
  if (!le && order !== 0x4d4d) return;
  const u16 = (o) => dv.getUint16(start + o, le);
  const u32 = (o) => dv.getUint32(start + o, le);
  if (u16(2) !== 42) return;
  const seen = new Set();
  const readIfd = (off) => {
    if (seen.has(off) || start + off + 2 > end) return;
    seen.add(off);
    const n = u16(off);
    for (let k = 0; k < n; k++) {
      const e = off + 2 + k * 12;
      if (start + e + 12 > end) return;
      const tag = u16(e);
      const type = u16(e + 2);
      const count = u32(e + 4);
      const name = TAGS[tag];
      if (!name) continue;
      const size = (TYPE_SIZE[type] || 1) * count;
      const voff = size <= 4 ? e + 8 : u32(e + 8);
      if (start + voff + size > end) continue;
      let value;
      switch (type) {
        case 2: {
          let s = '';
          for (let i = 0; i < count; i++) {
            const c = dv.getUint8(start + voff + i);
            if (c === 0) break;
            s += String.fromCharCode(c);
          }
          value = s.trim();
          break;
        }
        case 3: value = u16(voff); break;
        case 4: value = u32(voff); break;
        case 5: { const d = u32(voff + 4); value = d ? u32(voff) / d : NaN; break; }
        case 10: { const d = dv.getInt32(start + voff + 4, le); value = d ? dv.getInt32(start + voff, le) / d : NaN; break; }
        default: value = dv.getUint8(start + voff);
      }
      if (name === 'ExifIFDPointer') readIfd(value);
      else out[name] = value;
    }
  };
  readIfd(u32(4));
}

const UNIT_MM = { 2: 25.4, 3: 10, 4: 1, 5: 0.001 };

/**
 * Horizontal field of view (degrees) of an image of the given decoded size, from EXIF,
 * or null when EXIF does not tell. Returns {hfov, focalPx (the focal length in pixels of that
 * decoded size), source}.
 */
export function hfovFromExif(exif, width, height) {
  const g = exifFocal(exif, width, height);
  return g && lensHas(longFov(g, width, height)) ? g : null;
}

/**
 * The fields of view across a photo's longer side (degrees, exclusive) that a lens gives: an EXIF
 * focal length beyond them is a broken tag, ignored (the core's `EXIF_FOV_RANGE_DEG`,
 * src/pipeline/start.rs, which the CLIs apply).
 */
export const LENS_FOV_DEG = [1, 170];

const lensHas = (fov) => Number.isFinite(fov) && fov > LENS_FOV_DEG[0] && fov < LENS_FOV_DEG[1];

/** The field of view across the longer side (degrees) that `g` gives. */
const longFov = (g, width, height) => (2 * Math.atan(Math.max(width, height) / (2 * g.focalPx)) * 180) / Math.PI;

/**
 * Why photo `name`'s EXIF focal length is ignored, in words, or null (none given, or one a lens
 * has): as the CLIs say it (`pipeline::exif_hint`).
 */
export function exifIgnored(exif, width, height, name) {
  const g = exifFocal(exif, width, height);
  const fov = g && longFov(g, width, height);
  if (!g || lensHas(fov)) return null;
  const shown = fov >= 0.1 ? fov.toFixed(1) : fov.toPrecision(2);
  return `${name}: its ${g.source} gives a field of view of ${shown}° across the photo, which no lens has: that EXIF is ignored (the field of view is found from the photos, or type it)`;
}

/** {hfov, focalPx, source} from EXIF as it stands, plausible or not, or null. */
function exifFocal(exif, width, height) {
  if (!exif || !width || !height) return null;
  // 1. FocalLength + focal-plane resolution (pixels per unit on the sensor): focal in pixels.
  const unit = UNIT_MM[exif.FocalPlaneResolutionUnit ?? 2];
  if (exif.FocalLength > 0 && exif.FocalPlaneXResolution > 0 && unit) {
    let fpx = (exif.FocalLength * exif.FocalPlaneXResolution) / unit; // sensor pixels
    const longExif = Math.max(exif.PixelXDimension || 0, exif.PixelYDimension || 0);
    if (longExif > 0) fpx *= Math.max(width, height) / longExif;
    if (fpx > 0 && Number.isFinite(fpx)) {
      return { hfov: deg(2 * Math.atan(width / (2 * fpx))), focalPx: fpx, source: `EXIF focal length ${exif.FocalLength} mm + sensor size` };
    }
  }
  // 2. 35 mm-equivalent focal length: by the diagonal (43.27 mm), independent of orientation/aspect.
  if (exif.FocalLengthIn35mmFilm > 0) {
    const fpx = (exif.FocalLengthIn35mmFilm * Math.hypot(width, height)) / Math.hypot(36, 24);
    return { hfov: deg(2 * Math.atan(width / (2 * fpx))), focalPx: fpx, source: `EXIF 35 mm-equivalent ${exif.FocalLengthIn35mmFilm} mm` };
  }
  return null;
}

const deg = (r) => Math.round(((r * 180) / Math.PI) * 10) / 10;
