//! The module's free functions: the grid grammar for the page's tests, the built-in sample, and
//! GPano metadata for a JPEG the page encoded.

use wasm_bindgen::prelude::*;

use super::{args, bad, js};
use crate::formats::xmp::{gpano_packet, insert_xmp, GPano};
use crate::graph::grid::Grid;
use crate::synth::{synth_set, ProceduralScene, SynthOptions};

/// Parses a capture grid (the CLI's `--grid` grammar, `"PITCH:COUNT[:YAW0[:STEP]],..."`) into
/// rows `[{pitch, count, yaw0, step}]` (`step` absent unless given), or throws the CLI's error.
pub fn parse_grid(text: &str) -> Result<JsValue, JsError> {
    #[derive(serde::Serialize)]
    struct Row {
        pitch: f64,
        count: usize,
        yaw0: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        step: Option<f64>,
    }
    let grid = Grid::parse(text).map_err(js)?;
    let rows: Vec<Row> = grid
        .rows
        .iter()
        .map(|r| Row {
            pitch: r.pitch_deg,
            count: r.count,
            yaw0: r.yaw0_deg,
            step: r.yaw_step_deg,
        })
        .collect();
    serde_wasm_bindgen::to_value(&rows).map_err(|e| bad(e.to_string()))
}

/// A Hugin project (`.pto` text) as cameras.json text, as the CLI's `--init project.pto` reads it
/// (the Node build only: the page does not read projects).
#[cfg(feature = "wasm-codec")]
#[wasm_bindgen(js_name = camerasFromPto)]
pub fn cameras_from_pto(text: &str) -> Result<String, JsError> {
    Ok(crate::formats::pto::from_pto(text)
        .map_err(js)?
        .to_json_string())
}

/// The built-in sample: `grid` rows of `width`×`height` views (horizontal field of view
/// `hfov_deg`) of the procedural 360° scene, with ±2° roll on the truth. Returns
/// `{images: [{name, width, height, rgba: Uint8Array}], truth: cameras.json text, init: text}`;
/// `init` is off by 2° per image and 5 % in focal length.
pub fn synth_sample(
    grid: &str,
    hfov_deg: f64,
    width: usize,
    height: usize,
    seed: u32,
) -> Result<JsValue, JsError> {
    let grid = Grid::parse(grid).map_err(js)?;
    if grid.count() > 64 || width.checked_mul(height).is_none_or(|p| p > 1 << 22) {
        return Err(bad(
            "the sample is limited to 64 images of at most 4 megapixels",
        ));
    }
    let o = SynthOptions {
        width,
        height,
        hfov_deg,
        roll_jitter_deg: 2.0,
        seed: seed as u64,
        ..SynthOptions::default()
    };
    let set = synth_set(&ProceduralScene { seed: seed as u64 }, &grid, &o).map_err(js)?;
    let images = js_sys::Array::new();
    for (img, e) in set.images.iter().zip(&set.truth.images) {
        let obj = js_sys::Object::new();
        let put =
            |k: &str, v: JsValue| js_sys::Reflect::set(&obj, &JsValue::from_str(k), &v).map(|_| ());
        put("name", JsValue::from_str(&e.name)).map_err(|_| bad("cannot build the sample"))?;
        put("width", JsValue::from(img.width as u32))
            .map_err(|_| bad("cannot build the sample"))?;
        put("height", JsValue::from(img.height as u32))
            .map_err(|_| bad("cannot build the sample"))?;
        put("rgba", js_sys::Uint8Array::from(img.data.as_slice()).into())
            .map_err(|_| bad("cannot build the sample"))?;
        images.push(&obj);
    }
    let out = js_sys::Object::new();
    let set_field = |k: &str, v: JsValue| {
        js_sys::Reflect::set(&out, &JsValue::from_str(k), &v)
            .map_err(|_| bad("cannot build the sample"))
    };
    set_field("images", images.into())?;
    set_field("truth", JsValue::from_str(&set.truth.to_json_string()))?;
    set_field("init", JsValue::from_str(&set.init.to_json_string()))?;
    Ok(out.into())
}

/// Adds Google's GPano XMP (as the CLI writes it, see [`crate::formats::xmp`]) to a JPEG of an
/// equirectangular mosaic, so photo sites and panorama viewers show it as a sphere. The JPEG holds
/// the `cropped_width × cropped_height` part of a `full_width × full_width/2` sphere whose top-left
/// corner is at (`cropped_left`, `cropped_top`).
pub fn add_gpano_xmp(
    jpeg: &[u8],
    full_width: usize,
    cropped_width: usize,
    cropped_height: usize,
    cropped_left: usize,
    cropped_top: usize,
) -> Result<Vec<u8>, JsError> {
    let full_height = full_width / 2;
    if cropped_width == 0
        || cropped_height == 0
        || cropped_left
            .checked_add(cropped_width)
            .is_none_or(|r| r > full_width)
        || cropped_top
            .checked_add(cropped_height)
            .is_none_or(|b| b > full_height)
    {
        return Err(bad(format!(
            "the crop {cropped_width}×{cropped_height} at ({cropped_left}, {cropped_top}) does not fit a {full_width}×{full_height} sphere"
        )));
    }
    let g = GPano {
        full_width,
        full_height,
        cropped_width,
        cropped_height,
        cropped_left,
        cropped_top,
        pose_heading_deg: 0.0,
    };
    insert_xmp(jpeg, &gpano_packet(&g)).map_err(js)
}

/// `parseGrid(text)`: [`parse_grid`], the text checked to be a string.
#[wasm_bindgen(js_name = parseGrid)]
pub fn parse_grid_js(text: JsValue) -> Result<JsValue, JsError> {
    parse_grid(&args::string(&text, "parseGrid: the grid text")?)
}

/// `synthSample(grid, hfovDeg, width, height, seed)`: [`synth_sample`], each argument checked.
#[wasm_bindgen(js_name = synthSample)]
pub fn synth_sample_js(
    grid: JsValue,
    hfov_deg: JsValue,
    width: JsValue,
    height: JsValue,
    seed: JsValue,
) -> Result<JsValue, JsError> {
    synth_sample(
        &args::string(&grid, "synthSample: the grid")?,
        args::number(&hfov_deg, "synthSample: the field of view")?,
        args::whole(&width, "synthSample: the width", 8, 4096)?,
        args::whole(&height, "synthSample: the height", 8, 4096)?,
        args::whole(&seed, "synthSample: the seed", 0, u32::MAX as usize)? as u32,
    )
}

/// `addGpanoXmp(jpeg, fullWidth, croppedWidth, croppedHeight, croppedLeft, croppedTop)`:
/// [`add_gpano_xmp`], each argument checked.
#[wasm_bindgen(js_name = addGpanoXmp)]
pub fn add_gpano_xmp_js(
    jpeg: JsValue,
    full_width: JsValue,
    cropped_width: JsValue,
    cropped_height: JsValue,
    cropped_left: JsValue,
    cropped_top: JsValue,
) -> Result<Vec<u8>, JsError> {
    let px = |v: &JsValue, what: &str| args::whole(v, &format!("addGpanoXmp: {what}"), 0, 1 << 20);
    add_gpano_xmp(
        &args::bytes(&jpeg, "addGpanoXmp: the JPEG")?,
        px(&full_width, "the full width")?,
        px(&cropped_width, "the cropped width")?,
        px(&cropped_height, "the cropped height")?,
        px(&cropped_left, "the cropped left edge")?,
        px(&cropped_top, "the cropped top edge")?,
    )
}
