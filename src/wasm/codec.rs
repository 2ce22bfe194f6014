//! The Node build's image files (feature `wasm-codec`): the native CLI's own decoder and encoders
//! ([`crate::pipeline::codec`]), so a photo decodes to the same pixels, upright by the same EXIF
//! rule and within the same limits as natively, and a mosaic JPEG is cropped and tagged with
//! GPano exactly as the CLI writes it.

use wasm_bindgen::prelude::*;

use super::js;
use super::mosaic::{image_object, set, Mosaic};
use crate::formats::xmp::GPano;
use crate::imaging::image::RgbaImage;
use crate::pipeline::codec::{
    decode_image as decode, encode_image as encode, encode_jpeg_with_gpano, equirect_jpeg,
    exif_focal_px,
};
use crate::pipeline::{working_copy, WorkingSize};

/// Decodes a PNG or JPEG file's bytes (upright by EXIF orientation) → `{name, width, height,
/// rgba: Uint8Array}`; `name` names the photo in errors.
#[wasm_bindgen(js_name = decodeImage)]
pub fn decode_image(name: &str, bytes: &[u8]) -> Result<JsValue, JsError> {
    image_object(name, &decode(name, bytes).map_err(js)?)
}

/// Encodes RGBA pixels as `format` (`png`, or `jpg`: alpha dropped), as the CLI writes an image.
#[wasm_bindgen(js_name = encodeImage)]
pub fn encode_image(
    width: usize,
    height: usize,
    rgba: Vec<u8>,
    format: &str,
) -> Result<Vec<u8>, JsError> {
    let img = RgbaImage::from_raw("image", width, height, rgba).map_err(js)?;
    encode(&img, format).map_err(js)
}

/// A full 2:1 equirectangular mosaic as the CLI's JPEG: cropped to the covered part, quality 92,
/// with GPano XMP → `{jpeg: Uint8Array, crop: {fullWidth, fullHeight, width, height, left, top}}`.
#[wasm_bindgen(js_name = equirectJpeg)]
pub fn equirect_jpeg_bytes(width: usize, height: usize, rgba: Vec<u8>) -> Result<JsValue, JsError> {
    let img = RgbaImage::from_raw("mosaic", width, height, rgba).map_err(js)?;
    let (bytes, g) = equirect_jpeg(&img, 0.0, 92).map_err(js)?;
    let crop = js_sys::Object::new();
    for (k, v) in [
        ("fullWidth", g.full_width),
        ("fullHeight", g.full_height),
        ("width", g.cropped_width),
        ("height", g.cropped_height),
        ("left", g.cropped_left),
        ("top", g.cropped_top),
    ] {
        set(&crop, k, JsValue::from(v as u32))?;
    }
    let out = js_sys::Object::new();
    set(
        &out,
        "jpeg",
        js_sys::Uint8Array::from(bytes.as_slice()).into(),
    )?;
    set(&out, "crop", crop.into())?;
    Ok(out.into())
}

/// The covered part of an equirectangular mosaic (a `render({covered: true})` image and its
/// `crop`) as the CLI's JPEG: quality 92, with GPano XMP placing it on its sphere — the whole
/// sphere never exists in memory, natively or here.
#[wasm_bindgen(js_name = coveredJpeg)]
pub fn covered_jpeg(
    width: usize,
    height: usize,
    rgba: Vec<u8>,
    full_width: usize,
    left: usize,
    top: usize,
) -> Result<Vec<u8>, JsError> {
    let img = RgbaImage::from_raw("mosaic", width, height, rgba).map_err(js)?;
    let g = GPano {
        full_width,
        full_height: full_width / 2,
        cropped_width: width,
        cropped_height: height,
        cropped_left: left,
        cropped_top: top,
        pose_heading_deg: 0.0,
    };
    if left + width > full_width || top + height > g.full_height {
        return Err(JsError::new(&format!(
            "coveredJpeg: a {width}×{height} part at ({left}, {top}) does not fit a sphere \
             {full_width} wide"
        )));
    }
    encode_jpeg_with_gpano(&img, &g, 92).map_err(js)
}

#[wasm_bindgen]
impl Mosaic {
    /// Adds a photo from its PNG or JPEG file's bytes, decoded inside the module (no copy of its
    /// pixels through JS); returns its index. Its EXIF focal length, if any, is kept as the hint
    /// of an automatic placement (as the native CLI reads it). With `max_side`, the alignment
    /// works on a copy at most that many pixels long (area-filtered, as the native CLI's
    /// `--align-max-side`); the photo itself is kept for the render, and the cameras stay in its
    /// pixels.
    #[wasm_bindgen(js_name = addEncodedImage)]
    pub fn add_encoded_image(
        &mut self,
        name: String,
        bytes: &[u8],
        max_side: Option<usize>,
    ) -> Result<usize, JsError> {
        let img = decode(&name, bytes).map_err(js)?;
        let focal = exif_focal_px(bytes, img.width, img.height);
        let size = match max_side {
            Some(m) => WorkingSize::max_side(m).map_err(js)?,
            None => WorkingSize::Full,
        };
        let i = match working_copy(&img, size) {
            None => self.push_image(name, img),
            Some(small) => {
                let (w, h) = (img.width, img.height);
                let i = self.push_image(name, small);
                self.set_render_image(i, w, h, img.data)?;
                self.set_photo_size(i, w, h)?;
                i
            }
        };
        self.set_exif_focal(i, focal);
        Ok(i)
    }
}
