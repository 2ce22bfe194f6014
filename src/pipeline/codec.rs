//! Reading and writing image files for the native front ends (the `image` crate's PNG and JPEG
//! codecs; the page decodes with the browser's own). Photos load upright by their EXIF
//! orientation, within stated limits so a hostile file cannot exhaust memory; equirectangular
//! JPEGs carry GPano XMP ([`crate::formats::xmp`]).

use std::io::Read;
use std::path::Path;

use crate::error::{num, Error, Result};
use crate::formats::xmp::{crop_to_coverage, gpano_packet, insert_xmp, GPano};
use crate::geometry::Lens;
use crate::imaging::image::RgbaImage;

mod write;
pub use write::write_file;

/// The largest photo side, in pixels, decoded.
pub const MAX_PHOTO_SIDE: u32 = 32_768;
/// The most pixels a photo may have (a 200-Mpixel medium-format frame fits).
pub const MAX_PHOTO_PIXELS: u64 = 250_000_000;
/// The largest photo file read, bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// How large a photo [`decode_image_within`] decodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeLimits {
    /// The largest side, pixels.
    pub max_side: u32,
    /// The most pixels.
    pub max_pixels: u64,
}

impl DecodeLimits {
    /// [`MAX_PHOTO_SIDE`] and [`MAX_PHOTO_PIXELS`].
    pub const DEFAULT: Self = Self {
        max_side: MAX_PHOTO_SIDE,
        max_pixels: MAX_PHOTO_PIXELS,
    };

    /// The most bytes the decoder itself may allocate: the RGBA8 of the largest photo, plus its
    /// own buffers (at most 256 MiB).
    pub fn max_alloc(&self) -> u64 {
        self.max_pixels * 4 + (self.max_pixels * 4).clamp(16 << 20, 256 << 20)
    }
}

/// Decodes a PNG or JPEG file, upright by its EXIF orientation (as a viewer shows it, so a
/// portrait shot from a phone is portrait here too). Only regular files are read, at most
/// [`MAX_FILE_BYTES`], and images beyond [`MAX_PHOTO_SIDE`] / [`MAX_PHOTO_PIXELS`] are refused
/// before their pixels are allocated.
pub fn load_image(p: &Path) -> Result<RgbaImage> {
    load_photo(p).map(|(img, _)| img)
}

/// [`load_image`], and the focal length its EXIF gives ([`exif_focal_px`]).
pub fn load_photo(p: &Path) -> Result<(RgbaImage, Option<(f64, String)>)> {
    let bytes = read_file(p, MAX_FILE_BYTES)?;
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let img = decode_image(&name, &bytes).map_err(|e| match e {
        Error::BadImage { reason, .. } => Error::io(p, reason),
        other => other,
    })?;
    let focal = exif_focal_px(&bytes, img.width, img.height);
    Ok((img, focal))
}

/// [`load_photo`] reduced to the working copy the alignment runs on (the full-size pixels are
/// dropped before the next photo is read), and the EXIF focal length in the photo's own pixels.
pub fn load_working(
    p: &Path,
    size: crate::pipeline::WorkingSize,
) -> Result<(crate::pipeline::WorkingPhoto, Option<(f64, String)>)> {
    let (img, focal) = load_photo(p)?;
    Ok((crate::pipeline::WorkingPhoto::new(img, size), focal))
}

/// [`load_working`] without the colour copy (an alignment that renders nothing).
pub fn load_working_luminance(
    p: &Path,
    size: crate::pipeline::WorkingSize,
) -> Result<(crate::pipeline::WorkingPhoto, Option<(f64, String)>)> {
    let (img, focal) = load_photo(p)?;
    Ok((
        crate::pipeline::WorkingPhoto::luminance_only(img, size),
        focal,
    ))
}

/// Decodes PNG or JPEG bytes (see [`load_image`]); `name` names the photo in errors.
pub fn decode_image(name: &str, bytes: &[u8]) -> Result<RgbaImage> {
    decode_image_within(name, bytes, DecodeLimits::DEFAULT)
}

/// [`decode_image`] within `limits`: a photo beyond them is refused from its header, before its
/// pixels are allocated, and the decoder's allocations are capped at [`DecodeLimits::max_alloc`]
/// whatever the header says. A JPEG whose data ends before its end-of-image marker (a copy cut
/// short) is refused: the decoder would fill the missing rows with grey, which would then join
/// the alignment.
pub fn decode_image_within(name: &str, bytes: &[u8], limits: DecodeLimits) -> Result<RgbaImage> {
    use image::ImageDecoder;
    let bad = |reason: String| Error::BadImage {
        name: name.to_string(),
        reason,
    };
    let too_large = |what: String| {
        bad(format!(
            "{what}; this tool decodes at most {} pixels a side and {} megapixels: reduce the \
             photo first",
            limits.max_side,
            crate::error::num(limits.max_pixels as f64 / 1e6)
        ))
    };
    let err = |e: image::ImageError| match e {
        image::ImageError::Limits(_) => too_large("decoding it needs more memory".into()),
        other => bad(format!("not a readable PNG or JPEG image ({other})")),
    };
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| bad(e.to_string()))?;
    let jpeg = reader.format() == Some(image::ImageFormat::Jpeg);
    // The sides are checked below (the message gives them); the allocation cap holds meanwhile.
    let mut cap = image::Limits::default();
    cap.max_alloc = Some(limits.max_alloc());
    reader.limits(cap);
    let mut decoder = reader.into_decoder().map_err(err)?;
    let (w, h) = decoder.dimensions();
    if w > limits.max_side || h > limits.max_side || w as u64 * h as u64 > limits.max_pixels {
        return Err(too_large(format!("it is {w}×{h} pixels")));
    }
    if jpeg && !jpeg_is_complete(bytes) {
        return Err(bad(format!(
            "the JPEG ends before its end-of-image marker ({} bytes: the file was cut short, \
             e.g. by an interrupted copy); copy the photo again or leave it out",
            bytes.len()
        )));
    }
    let orientation = decoder
        .orientation()
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = image::DynamicImage::from_decoder(decoder).map_err(err)?;
    img.apply_orientation(orientation);
    let rgba = img.into_rgba8();
    RgbaImage::from_raw(
        name,
        rgba.width() as usize,
        rgba.height() as usize,
        rgba.into_raw(),
    )
}

/// The focal length in pixels of a photo of `width × height` (as decoded, upright) from its
/// EXIF, and which tags gave it (by their EXIF names, as photo tools show them): the focal
/// length with the focal-plane resolution (pixels per unit on the sensor, scaled to the decoded
/// size), else the 35 mm-equivalent focal length (by the diagonal, whatever the orientation). `None` when the file has neither (as after many
/// edits) — the field of view is then found from the photos. As the page's `exif.js` reads it.
pub fn exif_focal_px(bytes: &[u8], width: usize, height: usize) -> Option<(f64, String)> {
    use exif::{In, Tag, Value};
    let e = exif::Reader::new()
        .read_from_container(&mut std::io::Cursor::new(bytes))
        .ok()?;
    let value = |t: Tag| -> Option<f64> {
        match &e.get_field(t, In::PRIMARY)?.value {
            Value::Rational(v) => v.first().map(|r| r.to_f64()),
            Value::Short(v) => v.first().map(|&x| x as f64),
            Value::Long(v) => v.first().map(|&x| x as f64),
            _ => None,
        }
        .filter(|v| v.is_finite() && *v > 0.0)
    };
    let long = width.max(height) as f64;
    if let (Some(mm), Some(res)) = (value(Tag::FocalLength), value(Tag::FocalPlaneXResolution)) {
        let unit_mm = match value(Tag::FocalPlaneResolutionUnit).map(|u| u as u32) {
            None | Some(2) => Some(25.4),
            Some(3) => Some(10.0),
            Some(4) => Some(1.0),
            Some(5) => Some(0.001),
            _ => None,
        };
        if let Some(unit_mm) = unit_mm {
            let mut f = mm * res / unit_mm;
            let exif_long = value(Tag::PixelXDimension)
                .unwrap_or(0.0)
                .max(value(Tag::PixelYDimension).unwrap_or(0.0));
            if exif_long > 0.0 {
                f *= long / exif_long;
            }
            if f.is_finite() && f > 0.0 {
                // The pixel dimensions EXIF gives, when they are not the photo's: named, as a
                // wrong one (a reduced copy's) moves the focal length with it.
                let size = if exif_long > 0.0 && exif_long != long {
                    format!(" for PixelXDimension {}", num(exif_long))
                } else {
                    String::new()
                };
                return Some((
                    f,
                    format!(
                        "EXIF FocalLength {} mm with FocalPlaneXResolution{size}",
                        num(mm)
                    ),
                ));
            }
        }
    }
    let f35 = value(Tag::FocalLengthIn35mmFilm)?;
    let f = f35 * (width as f64).hypot(height as f64) / 36f64.hypot(24.0);
    Some((f, format!("EXIF FocalLengthIn35mmFilm {} mm", num(f35))))
}

/// Fields of view across the longer side beyond this (degrees, through a rectilinear lens) are
/// a fisheye's: an 8 mm lens on a full-frame sensor (132°) is one, a rectilinear lens that wide
/// is a rarity.
pub const FISHEYE_EXIF_FOV_DEG: f64 = 130.0;

/// The lens a photo's EXIF names, with the tag that named it: a fisheye (taken as the
/// equidistant projection, Hugin's "fisheye") when its LensModel or LensMake says "fisheye"
/// ("fish-eye", "fish eye"), or when its focal length and sensor ([`exif_focal_px`]) give a
/// field of view beyond [`FISHEYE_EXIF_FOV_DEG`] through a rectilinear lens; `None` otherwise
/// (an ordinary lens, or no such tags). A hint for the placement, never a choice over `--lens`.
pub fn exif_lens(bytes: &[u8], width: usize, height: usize) -> Option<(Lens, String)> {
    use exif::{In, Tag, Value};
    let e = exif::Reader::new()
        .read_from_container(&mut std::io::Cursor::new(bytes))
        .ok()?;
    for (tag, what) in [(Tag::LensModel, "LensModel"), (Tag::LensMake, "LensMake")] {
        let Some(Value::Ascii(v)) = e.get_field(tag, In::PRIMARY).map(|f| &f.value) else {
            continue;
        };
        let text: String = v
            .iter()
            .map(|s| String::from_utf8_lossy(s).trim().to_string())
            .collect::<Vec<_>>()
            .join(" ");
        let flat = text.to_ascii_lowercase().replace(['-', ' '], "");
        if flat.contains("fisheye") {
            return Some((Lens::Equidistant, format!("EXIF {what} '{text}'")));
        }
    }
    let (f, source) = exif_focal_px(bytes, width, height)?;
    let fov = (2.0 * (width.max(height) as f64 / (2.0 * f)).atan()).to_degrees();
    (fov > FISHEYE_EXIF_FOV_DEG && fov.is_finite()).then(|| {
        (
            Lens::Equidistant,
            format!(
                "{source} ({}° across the photo through an ordinary lens)",
                num(fov.round())
            ),
        )
    })
}

/// Whether a JPEG stream has an end-of-image marker (`FF D9`) after its first scan: walks the
/// marker segments from SOI to the first SOS by their lengths (so an EXIF thumbnail's own EOI does
/// not count), then looks for EOI in the entropy-coded data, where a `FF` byte is always
/// stuffed (`FF 00`) or a marker. A file cut anywhere after its headers has none.
pub fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let mut i = 2; // after SOI
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            return false;
        }
        let marker = bytes[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        if marker == 0xD9 {
            return false; // EOI before any scan
        }
        let len = u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]) as usize;
        if marker == 0xDA {
            let scan = (i + 2 + len).min(bytes.len());
            return bytes[scan..].windows(2).any(|m| m == [0xFF, 0xD9]);
        }
        i += 2 + len;
    }
    false
}

/// Reads a regular file of at most `cap` bytes (a FIFO or a device is refused: it could block or
/// never end).
pub fn read_file(p: &Path, cap: u64) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(p).map_err(|e| Error::io(p, e))?;
    if !meta.is_file() {
        return Err(Error::io(
            p,
            "not a regular file (a folder, FIFO or device); give a file",
        ));
    }
    if meta.len() > cap {
        return Err(Error::io(
            p,
            format!("the file is {} bytes; at most {cap} are read", meta.len()),
        ));
    }
    let mut buf = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(p)
        .and_then(|f| f.take(cap + 1).read_to_end(&mut buf))
        .map_err(|e| Error::io(p, e))?;
    if buf.len() as u64 > cap {
        return Err(Error::io(p, format!("the file grew beyond {cap} bytes")));
    }
    Ok(buf)
}

/// The image formats an output path may name: `Ok(true)` for JPEG (`.jpg`, `.jpeg`), `Ok(false)`
/// for PNG, else an error naming the path.
pub fn image_format_is_jpeg(p: &Path) -> Result<bool> {
    let ext = p
        .extension()
        .and_then(|x| x.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("jpg" | "jpeg") => Ok(true),
        Some("png") => Ok(false),
        _ => Err(Error::BadOption(format!(
            "output '{}' must end in .png or .jpg (.jpeg)",
            p.display()
        ))),
    }
}

/// Checks, before any work, that `p` can be written: an image format by its extension when
/// `image`, a regular file or a new path, and a folder that exists (or can be made) where a file
/// can be created ([`write::check_writable`]). The write itself goes through [`write_file`].
pub fn check_output(p: &Path, image: bool) -> Result<()> {
    if image {
        image_format_is_jpeg(p)?;
    }
    write::check_writable(p)
}

/// Writes a PNG or JPEG (by the extension), creating the folder.
pub fn save_image(img: &RgbaImage, p: &Path) -> Result<()> {
    let ext = if image_format_is_jpeg(p)? {
        "jpg"
    } else {
        "png"
    };
    let bytes = encode_image(img, ext).map_err(|e| match e {
        Error::BadOption(reason) => Error::write(p, reason),
        other => other,
    })?;
    write_file(p, &bytes)
}

/// Encodes `img` as `ext` says (`png`, or `jpg`/`jpeg`: alpha dropped), as [`save_image`] writes
/// it.
pub fn encode_image(img: &RgbaImage, ext: &str) -> Result<Vec<u8>> {
    let jpeg = match ext {
        "jpg" | "jpeg" => true,
        "png" => false,
        _ => {
            return Err(Error::BadOption(format!(
                "image format '{ext}': use png or jpg"
            )))
        }
    };
    let buf = image::RgbaImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .ok_or_else(|| Error::BadOption("internal: image buffer size mismatch".into()))?;
    let mut bytes = Vec::new();
    let mut out = std::io::Cursor::new(&mut bytes);
    let res = if jpeg {
        image::DynamicImage::ImageRgba8(buf)
            .to_rgb8()
            .write_to(&mut out, image::ImageFormat::Jpeg)
    } else {
        buf.write_to(&mut out, image::ImageFormat::Png)
    };
    res.map_err(|e| Error::BadOption(format!("could not encode the image: {e}")))?;
    Ok(bytes)
}

/// Writes `crop` (part of an equirectangular sphere, placed by `g`, as
/// [`crate::pipeline::render_covered`] gives it) as a JPEG with GPano XMP.
pub fn write_gpano_jpeg(p: &Path, crop: &RgbaImage, g: &GPano, quality: u8) -> Result<()> {
    let bytes = encode_jpeg_with_gpano(crop, g, quality)?;
    write_file(p, &bytes)
}

/// Encodes RGBA as a baseline JPEG (alpha dropped: uncovered pixels become black) and inserts the
/// GPano XMP for `g`.
pub fn encode_jpeg_with_gpano(img: &RgbaImage, g: &GPano, quality: u8) -> Result<Vec<u8>> {
    let rgb: Vec<u8> = img
        .data
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    encode_rgb_jpeg_with_gpano(&rgb, img.width, img.height, g, quality)
}

/// [`encode_jpeg_with_gpano`] from a packed RGB8 buffer (`3·w·h` bytes), so large mosaics need no
/// RGBA copy.
pub fn encode_rgb_jpeg_with_gpano(
    rgb: &[u8],
    width: usize,
    height: usize,
    g: &GPano,
    quality: u8,
) -> Result<Vec<u8>> {
    if rgb.len() != width * height * 3 || width == 0 || height == 0 {
        return Err(Error::BadOption(format!(
            "RGB buffer has {} bytes but {width}×{height}×3 were expected",
            rgb.len()
        )));
    }
    if width > 65535 || height > 65535 {
        return Err(Error::BadOption(format!(
            "{width}×{height} exceeds JPEG's 65535-pixel limit per side; render smaller or use PNG"
        )));
    }
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, quality.clamp(1, 100))
        .encode(
            rgb,
            width as u32,
            height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| Error::BadOption(format!("JPEG encoding failed: {e}")))?;
    insert_xmp(&jpeg, &gpano_packet(g))
}

/// Crops `pano` (a full equirectangular sphere) to its coverage and writes it to `path` as a JPEG
/// with GPano XMP. Returns the GPano fields written.
pub fn write_equirect_jpeg(
    path: &std::path::Path,
    pano: &RgbaImage,
    pose_heading_deg: f64,
    quality: u8,
) -> Result<GPano> {
    let (bytes, g) = equirect_jpeg(pano, pose_heading_deg, quality)?;
    write_file(path, &bytes)?;
    Ok(g)
}

/// The JPEG [`write_equirect_jpeg`] writes, and its GPano fields.
pub fn equirect_jpeg(
    pano: &RgbaImage,
    pose_heading_deg: f64,
    quality: u8,
) -> Result<(Vec<u8>, GPano)> {
    if pano.width != 2 * pano.height {
        return Err(Error::BadOption(format!(
            "a full equirectangular sphere is 2:1 but this mosaic is {}×{}",
            pano.width, pano.height
        )));
    }
    let (crop, g) = crop_to_coverage(pano, pose_heading_deg);
    Ok((encode_jpeg_with_gpano(&crop, &g, quality)?, g))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::xmp::{parse_gpano, read_xmp};

    #[test]
    fn jpeg_carries_the_segment_after_soi_and_still_decodes() {
        let (w, h) = (64, 32);
        let mut data = vec![0u8; w * h * 4];
        for y in 10..22 {
            for x in 4..40 {
                data[(y * w + x) * 4..][..4].copy_from_slice(&[180, (x * 5) as u8, 60, 255]);
            }
        }
        let pano = RgbaImage {
            width: w,
            height: h,
            data,
        };
        let (c, g) = crop_to_coverage(&pano, 0.0);
        let bytes = encode_jpeg_with_gpano(&c, &g, 90).unwrap();
        // SOI, then JFIF APP0, then our APP1.
        let app0 = 4 + ((bytes[4] as usize) << 8 | bytes[5] as usize);
        assert_eq!(&bytes[2..4], &[0xFF, 0xE0]);
        assert_eq!(&bytes[app0..app0 + 2], &[0xFF, 0xE1]);
        let back = parse_gpano(&read_xmp(&bytes).unwrap()).unwrap();
        assert_eq!(back, g);
        let dec = decode_image("pano.jpg", &bytes).unwrap();
        assert_eq!((dec.width, dec.height), (36, 12));
    }
}
