//! WebAssembly bindings (compiled only for `wasm32`): a thin [`Mosaic`] object over the core for
//! the page's Web Worker, plus [`synth_sample`] for the page's "Try the sample" button.
//!
//! JS usage (see `www/worker.js`):
//! ```js
//! const m = new Mosaic();
//! m.addImage(name, width, height, rgbaUint8Array);      // once per photo, in capture order
//! m.setRenderImage(i, w, h, rgba);                       // optional: a larger copy for the render
//! m.setPhotoSize(i, fileWidth, fileHeight);              // optional: cameras.json in the photos' own pixels
//! m.setGrid("-30:8,0:12,30:8", 60);  // or m.setInit(camerasJsonText)
//! m.setOptions({ max_iterations: 30 });                  // optional
//! for (;;) { const p = m.step(); if (p.done) break; }    // cancel = stop calling step()
//! const json = m.camerasJson();                          // cameras.json text
//! parseGrid("0:6:0:20");                                 // [{pitch, count, yaw0, step}], as the CLI parses it
//! const out = new Uint8Array(w * (w / 2) * 4); m.renderEquirect(w, out);  // or suggestedPanoWidth()
//! ```
//! Every failure is a JS `Error` whose message is the core's plain-words [`Error`] text; bad input
//! never traps. A panic (a bug) is reported on the console by `console_error_panic_hook`.

use serde::Deserialize;
use wasm_bindgen::prelude::*;

use crate::align::{AlignOptions, Aligner, Exchange, IntrinsicsMode};
use crate::cameras::{CameraEntry, CameraSet};
use crate::error::Error;
use crate::formats::xmp::{gpano_packet, insert_xmp, GPano};
use crate::geometry::camera::{Intrinsics, RadialTerms};
use crate::graph::adjacency::Grid;
use crate::imaging::image::RgbaImage;
use crate::output::render::{render, Projection, RenderOptions};
use crate::synth::{synth_set, ProceduralScene, SynthOptions};

fn js(e: Error) -> JsError {
    JsError::new(&e.to_string())
}

fn bad(msg: impl Into<String>) -> JsError {
    JsError::new(&msg.into())
}

/// Grows the wasm memory once by about what an alignment of `pixels` photo pixels will hold
/// (pyramids of 16-byte texels over 4/3 of the photo, and its luminance), so the
/// allocator does not call `memory.grow` for each of the ~150 planes it builds (a quarter of
/// the set-up time in V8). The block is freed at once and stays with the allocator. Only when
/// the memory is smaller than that: after an earlier stitch the freed memory serves, and a
/// second block would only add to the module's size (wasm memory never shrinks).
fn reserve_memory(pixels: usize) {
    let bytes = pixels.saturating_mul(24);
    #[cfg(target_arch = "wasm32")]
    if core::arch::wasm32::memory_size(0).saturating_mul(65536) >= bytes {
        return;
    }
    let mut v: Vec<u8> = Vec::new();
    // A failed reservation is no error: the alignment will grow the memory as it goes.
    let _ = v.try_reserve_exact(bytes);
}

/// Checks `width*height*4 == len` without overflowing 32-bit `usize`.
fn check_rgba(name: &str, width: usize, height: usize, len: usize) -> Result<(), JsError> {
    match width.checked_mul(height).and_then(|p| p.checked_mul(4)) {
        Some(n) if n == len => Ok(()),
        _ => Err(js(Error::BadImage {
            name: name.into(),
            reason: format!(
                "{width}×{height} RGBA needs width×height×4 bytes, but {len} were given"
            ),
        })),
    }
}

/// Installs the panic hook (runs when the module is instantiated).
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// The crate version.
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

const OPTION_KEYS: [&str; 18] = [
    "levels",
    "min_level_side",
    "finest_level",
    "max_iterations",
    "tolerance",
    "stride",
    "base_image",
    "intrinsics",
    "refine_focal",
    "refine_principal_point",
    "photometric",
    "vignetting",
    "huber",
    "refine_distortion",
    "search_range_deg",
    "fov_uncertainty",
    "max_step_deg",
    "per_photo_focal",
];

/// Options settable from JS (all optional; snake_case keys as in [`AlignOptions`]).
#[derive(Debug, Default, Deserialize)]
struct WebOptions {
    levels: Option<usize>,
    min_level_side: Option<usize>,
    finest_level: Option<usize>,
    max_iterations: Option<usize>,
    tolerance: Option<f64>,
    stride: Option<usize>,
    base_image: Option<usize>,
    intrinsics: Option<String>,
    refine_focal: Option<bool>,
    refine_principal_point: Option<bool>,
    photometric: Option<bool>,
    vignetting: Option<bool>,
    huber: Option<f64>,
    /// "none", "k1" or "k1k2".
    refine_distortion: Option<String>,
    search_range_deg: Option<f64>,
    fov_uncertainty: Option<f64>,
    max_step_deg: Option<f64>,
    per_photo_focal: Option<bool>,
}

/// One stitching job: photos, initial cameras, a resumable alignment and the render.
#[wasm_bindgen]
pub struct Mosaic {
    images: Vec<RgbaImage>,
    names: Vec<String>,
    render_images: Vec<Option<RgbaImage>>,
    init: Option<CameraSet>,
    opts: AlignOptions,
    aligner: Option<Aligner>,
    split: Option<(usize, usize, js_sys::Function)>,
    /// Each photo's own size (its file's pixels), when the page aligns reduced copies: cameras
    /// given to `setInit` and returned by `camerasJson` are then in those pixels.
    photo_sizes: Vec<Option<(usize, usize)>>,
    /// Whether `init` came from a cameras.json (`setInit`; in the photos' own pixels when their
    /// sizes are known) rather than from the grid (always in the pixels of the copies added).
    init_from_file: bool,
}

/// [`Exchange`] through a JS function `(Float64Array) → Float64Array[]` (one per replica), which
/// the page's workers implement with a `SharedArrayBuffer` and `Atomics.wait`.
struct JsExchange(js_sys::Function);

impl Exchange for JsExchange {
    fn exchange(&mut self, mine: Vec<f64>) -> crate::Result<Vec<Vec<f64>>> {
        let arg = js_sys::Float64Array::from(mine.as_slice());
        let ret = self.0.call1(&JsValue::NULL, &arg).map_err(|e| {
            let text = e
                .dyn_ref::<js_sys::Error>()
                .map(|e| String::from(e.message()))
                .or_else(|| e.as_string())
                .unwrap_or_else(|| format!("{e:?}"));
            Error::Diverged(text)
        })?;
        let all = js_sys::Array::from(&ret);
        Ok(all
            .iter()
            .map(|v| js_sys::Float64Array::new(&v).to_vec())
            .collect())
    }
}

impl Default for Mosaic {
    fn default() -> Self {
        Self::new()
    }
}

#[wasm_bindgen]
impl Mosaic {
    #[wasm_bindgen(constructor)]
    pub fn new() -> Mosaic {
        Mosaic {
            images: Vec::new(),
            names: Vec::new(),
            render_images: Vec::new(),
            init: None,
            opts: AlignOptions::default(),
            aligner: None,
            split: None,
            photo_sizes: Vec::new(),
            init_from_file: false,
        }
    }

    /// Adds a photo (RGBA, row-major, `width*height*4` bytes) at the alignment resolution; returns
    /// its index. Photos may differ in size (portrait and landscape shots of one camera) when all
    /// are scaled by the same factor.
    #[wasm_bindgen(js_name = addImage)]
    pub fn add_image(
        &mut self,
        name: String,
        width: usize,
        height: usize,
        rgba: Vec<u8>,
    ) -> Result<usize, JsError> {
        check_rgba(&name, width, height, rgba.len())?;
        let img = RgbaImage::from_raw(&name, width, height, rgba).map_err(js)?;
        self.images.push(img);
        self.names.push(name);
        self.render_images.push(None);
        self.photo_sizes.push(None);
        self.aligner = None;
        Ok(self.images.len() - 1)
    }

    /// Number of photos added.
    #[wasm_bindgen(getter)]
    pub fn length(&self) -> usize {
        self.images.len()
    }

    /// Gives photo `index` a larger copy (same aspect ratio) used only by [`Mosaic::render_equirect`].
    #[wasm_bindgen(js_name = setRenderImage)]
    pub fn set_render_image(
        &mut self,
        index: usize,
        width: usize,
        height: usize,
        rgba: Vec<u8>,
    ) -> Result<(), JsError> {
        let Some(a) = self.images.get(index) else {
            return Err(bad(format!(
                "there is no photo number {index} (there are {})",
                self.images.len()
            )));
        };
        let name = &self.names[index];
        check_rgba(name, width, height, rgba.len())?;
        let img = RgbaImage::from_raw(name, width, height, rgba).map_err(js)?;
        let (ra, rr) = (
            a.width as f64 / a.height as f64,
            width as f64 / height as f64,
        );
        if (ra - rr).abs() > 0.01 * ra {
            return Err(bad(format!(
                "the render copy of '{name}' is {width}×{height}, not the shape of the {}×{} photo",
                a.width, a.height
            )));
        }
        if let Some(first) = self.render_images.iter().flatten().next() {
            if (first.width, first.height) != (width, height) {
                return Err(bad(format!(
                    "the render copy of '{name}' has a different size from the others"
                )));
            }
        }
        self.render_images[index] = Some(img);
        Ok(())
    }

    /// Tells the mosaic photo `index`'s own size (the pixels of its file) when the copy added is
    /// reduced: once every photo has one, the cameras given to [`Mosaic::set_init`] and returned
    /// by [`Mosaic::cameras_json`] are in the photos' own pixels (the core rescales them).
    #[wasm_bindgen(js_name = setPhotoSize)]
    pub fn set_photo_size(
        &mut self,
        index: usize,
        width: usize,
        height: usize,
    ) -> Result<(), JsError> {
        let Some(slot) = self.photo_sizes.get_mut(index) else {
            return Err(bad(format!(
                "there is no photo number {index} (there are {})",
                self.images.len()
            )));
        };
        if width < 8 || height < 8 || width > 1 << 20 || height > 1 << 20 {
            return Err(bad(format!(
                "photo size {width}×{height} must be between 8 and 1048576 pixels a side"
            )));
        }
        *slot = Some((width, height));
        self.aligner = None;
        Ok(())
    }

    /// Initial cameras from a capture grid (same grammar as the CLI's `--grid`) and the approximate
    /// horizontal field of view in degrees. Adjacency comes from the view overlap.
    #[wasm_bindgen(js_name = setGrid)]
    pub fn set_grid(&mut self, rows: &str, hfov_deg: f64) -> Result<(), JsError> {
        let grid = Grid::parse(rows).map_err(js)?;
        let n = self.images.len();
        if n < 2 {
            return Err(js(Error::TooFewImages(n)));
        }
        if grid.count() != n {
            return Err(js(Error::GridCount {
                grid: grid.count(),
                images: n,
            }));
        }
        let (w, h) = (self.images[0].width, self.images[0].height);
        let intrinsics = Intrinsics::from_long_side_fov(hfov_deg, w, h).map_err(js)?;
        let images = grid
            .rotations()
            .into_iter()
            .zip(self.names.iter().zip(&self.images))
            .map(|(q, (name, img))| CameraEntry {
                name: name.clone(),
                width: img.width,
                height: img.height,
                q,
                extra: Default::default(),
            })
            .collect();
        self.init = Some(CameraSet {
            intrinsics,
            images,
            adjacency: None,
            extra: Default::default(),
        });
        self.init_from_file = false;
        self.aligner = None;
        Ok(())
    }

    /// Initial cameras from a `cameras.json` text (one entry per photo, in the same order; its
    /// intrinsics in the pixels of the photos as added).
    #[wasm_bindgen(js_name = setInit)]
    pub fn set_init(&mut self, json: &str) -> Result<(), JsError> {
        let cams = CameraSet::from_json_str(json).map_err(js)?;
        let n = self.images.len();
        if cams.images.len() != n {
            return Err(js(Error::InvalidCameras(format!(
                "cameras.json lists {} images but {n} photos were given",
                cams.images.len()
            ))));
        }
        self.init = Some(cams);
        self.init_from_file = true;
        self.aligner = None;
        Ok(())
    }

    /// Alignment options, e.g. `{max_iterations: 30, intrinsics: "joint", refine_principal_point: false}`.
    #[wasm_bindgen(js_name = setOptions)]
    pub fn set_options(&mut self, options: JsValue) -> Result<(), JsError> {
        // serde-wasm-bindgen only looks up the known keys: report unknown ones (typos) explicitly.
        if options.is_object() {
            for k in js_sys::Object::keys(&js_sys::Object::from(options.clone())).iter() {
                let k = k.as_string().unwrap_or_default();
                if !OPTION_KEYS.contains(&k.as_str()) {
                    return Err(bad(format!(
                        "invalid option: unknown option '{k}'; known: {}",
                        OPTION_KEYS.join(", ")
                    )));
                }
            }
        }
        let o: WebOptions = serde_wasm_bindgen::from_value(options)
            .map_err(|e| bad(format!("invalid option: {e}")))?;
        let d = &mut self.opts;
        if o.levels.is_some() {
            d.levels = o.levels;
        }
        d.min_level_side = o.min_level_side.unwrap_or(d.min_level_side);
        d.finest_level = o.finest_level.unwrap_or(d.finest_level);
        d.max_iterations = o.max_iterations.unwrap_or(d.max_iterations);
        d.tolerance = o.tolerance.unwrap_or(d.tolerance);
        d.stride = o.stride.unwrap_or(d.stride);
        d.base_image = o.base_image.unwrap_or(d.base_image);
        if let Some(m) = o.intrinsics {
            d.intrinsics = m.parse::<IntrinsicsMode>().map_err(js)?;
        }
        d.refine_focal = o.refine_focal.unwrap_or(d.refine_focal);
        d.refine_principal_point = o.refine_principal_point.unwrap_or(d.refine_principal_point);
        d.photometric = o.photometric.unwrap_or(d.photometric);
        d.vignetting = o.vignetting.unwrap_or(d.vignetting);
        if let Some(h) = o.huber {
            if !(h.is_finite() && h >= 0.0) {
                return Err(bad(format!(
                    "invalid option: huber {h} must be 0 (least squares) or a positive multiple of σ"
                )));
            }
            d.huber = h;
        }
        if let Some(m) = o.refine_distortion {
            d.refine_distortion = m.parse::<RadialTerms>().map_err(js)?;
        }
        d.search_range_deg = o.search_range_deg.unwrap_or(d.search_range_deg);
        d.fov_uncertainty = o.fov_uncertainty.unwrap_or(d.fov_uncertainty);
        d.max_step_deg = o.max_step_deg.unwrap_or(d.max_step_deg);
        d.per_photo_focal = o.per_photo_focal.unwrap_or(d.per_photo_focal);
        self.aligner = None;
        Ok(())
    }

    /// Prepares the alignment (filters, pyramids, pairs); [`Mosaic::step`] calls it if needed.
    pub fn start(&mut self) -> Result<(), JsError> {
        let n = self.images.len();
        if n < 2 {
            return Err(js(Error::TooFewImages(n)));
        }
        let init = self
            .init
            .as_ref()
            .ok_or_else(|| bad("no initial cameras: describe the capture grid (setGrid) or give a cameras.json (setInit)"))?;
        let init = self.init_in_alignment_pixels(init)?;
        reserve_memory(self.images.iter().map(|i| i.width * i.height).sum());
        let lumas = self.images.iter().map(RgbaImage::luminance).collect();
        let mut al = Aligner::new(lumas, &init, self.opts.clone()).map_err(js)?;
        if let Some((index, count, f)) = &self.split {
            al.set_split(*index, *count, Box::new(JsExchange(f.clone())))
                .map_err(js)?;
        }
        self.aligner = Some(al);
        Ok(())
    }

    /// Makes this mosaic replica `index` of `count` of one alignment split over Web Workers (see
    /// `Aligner::set_split`): it evaluates every `count`-th pair and calls
    /// `exchange(Float64Array) → Float64Array[]` to swap sums with the other replicas, which must
    /// be given the same photos, cameras and options and stepped in lock-step.
    #[wasm_bindgen(js_name = setSplit)]
    pub fn set_split(
        &mut self,
        index: usize,
        count: usize,
        exchange: js_sys::Function,
    ) -> Result<(), JsError> {
        if count == 0 || index >= count {
            return Err(bad(format!(
                "worker {index} of {count} does not exist; use 0 ≤ index < count"
            )));
        }
        self.split = Some((index, count, exchange));
        self.aligner = None;
        Ok(())
    }

    /// One Levenberg–Marquardt iteration; returns the progress
    /// `{level, levels, iteration, total_iterations, objective, step_deg, focal, damping, accepted, terms, done}`.
    pub fn step(&mut self) -> Result<JsValue, JsError> {
        if self.aligner.is_none() {
            self.start()?;
        }
        let a = self
            .aligner
            .as_mut()
            .ok_or_else(|| bad("the alignment is not started"))?;
        let p = a.step().map_err(js)?;
        serde_wasm_bindgen::to_value(&p).map_err(|e| bad(e.to_string()))
    }

    /// Whether the alignment has converged.
    #[wasm_bindgen(getter)]
    pub fn done(&self) -> bool {
        self.aligner.as_ref().is_some_and(Aligner::is_done)
    }

    /// The cameras now, in the pixels of the copies added.
    fn current(&self) -> Result<CameraSet, JsError> {
        match (&self.aligner, &self.init) {
            (Some(a), _) => Ok(a.cameras()),
            (None, Some(c)) => self.init_in_alignment_pixels(c),
            _ => Err(bad("no cameras yet: call setGrid or setInit first")),
        }
    }

    /// The cameras now (after alignment: the result), as `cameras.json` text, in the pixels of the
    /// photos as added.
    #[wasm_bindgen(js_name = camerasJson)]
    pub fn cameras_json(&self) -> Result<String, JsError> {
        let cams = self.current()?;
        let cams = match self.own_sizes() {
            Some(sizes) => cams.rescaled(&sizes).map_err(js)?,
            None => cams,
        };
        Ok(cams.to_json_string())
    }

    /// A mosaic width that keeps the photos' resolution: about 2π·f of the render images, rounded
    /// up to a multiple of 16, clamped to 512–8192.
    #[wasm_bindgen(js_name = suggestedPanoWidth)]
    pub fn suggested_pano_width(&self) -> Result<usize, JsError> {
        let f = self.render_focal()?;
        let w = (std::f64::consts::TAU * f / 16.0).ceil() as usize * 16;
        Ok(w.clamp(512, 8192))
    }

    /// Renders the equirectangular mosaic (`width` × `width/2`, RGBA, transparent where no photo
    /// covers) into `out`, a `Uint8Array` of `width * width/2 * 4` bytes. Uses the render copies
    /// when every photo has one (the core scales the intrinsics to their size).
    #[wasm_bindgen(js_name = renderEquirect)]
    pub fn render_equirect(
        &mut self,
        width: usize,
        out: &js_sys::Uint8Array,
    ) -> Result<(), JsError> {
        if width < 4 || !width.is_multiple_of(2) || width > 16384 {
            return Err(bad(format!(
                "mosaic width {width} must be even and between 4 and 16384"
            )));
        }
        let need = width * (width / 2) * 4;
        if out.length() as usize != need {
            return Err(bad(format!(
                "the output buffer has {} bytes; a {width}×{} mosaic needs {need}",
                out.length(),
                width / 2
            )));
        }
        let mut cams = self.current()?;
        if cams.vignetting().is_some() {
            // Colour gains from the (small) alignment copies; the render uses the same model.
            cams = crate::photometric::estimate_colour(&self.images, &cams).map_err(js)?;
        }
        let opts = RenderOptions {
            width,
            projection: Projection::Equirectangular,
        };
        let pano = if self.has_render_copies() {
            // Move the copies out (no clone of possibly hundreds of MB), render, put them back.
            let big: Vec<RgbaImage> = self
                .render_images
                .iter_mut()
                .filter_map(Option::take)
                .collect();
            let r = render(&big, &cams, &opts);
            self.render_images = big.into_iter().map(Some).collect();
            r
        } else {
            render(&self.images, &cams, &opts)
        }
        .map_err(js)?;
        out.copy_from(&pano.data);
        Ok(())
    }
}

impl Mosaic {
    /// Every photo's own size, once all were given ([`Mosaic::set_photo_size`]).
    fn own_sizes(&self) -> Option<Vec<(usize, usize)>> {
        (!self.photo_sizes.is_empty())
            .then(|| self.photo_sizes.iter().copied().collect::<Option<Vec<_>>>())
            .flatten()
    }

    /// The initial cameras `cams` in the pixels of the copies added (a cameras.json is in the
    /// photos' own pixels once their sizes were given).
    fn init_in_alignment_pixels(&self, cams: &CameraSet) -> Result<CameraSet, JsError> {
        if !self.init_from_file || self.own_sizes().is_none() {
            return Ok(cams.clone());
        }
        let sizes: Vec<(usize, usize)> = self.images.iter().map(|i| (i.width, i.height)).collect();
        cams.rescaled(&sizes).map_err(js)
    }

    /// Whether every photo has a render copy.
    fn has_render_copies(&self) -> bool {
        !self.render_images.is_empty() && self.render_images.iter().all(Option::is_some)
    }

    /// Focal length in the pixels of the images the render will use.
    fn render_focal(&self) -> Result<f64, JsError> {
        let cams = self.current()?;
        let first = self
            .images
            .first()
            .ok_or_else(|| js(Error::TooFewImages(0)))?;
        let s = match self.render_images.first() {
            Some(Some(big)) if self.render_images.iter().all(Option::is_some) => {
                big.width as f64 / first.width as f64
            }
            _ => 1.0,
        };
        Ok(cams.intrinsics.f * s)
    }
}

/// Parses a capture grid (the CLI's `--grid` grammar, `"PITCH:COUNT[:YAW0[:STEP]],..."`) into
/// rows `[{pitch, count, yaw0, step}]` (`step` absent unless given), or throws the CLI's error.
#[wasm_bindgen(js_name = parseGrid)]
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

/// The built-in sample: `grid` rows of `width`×`height` views (horizontal field of view
/// `hfov_deg`) of the procedural 360° scene, with ±2° roll on the truth. Returns
/// `{images: [{name, width, height, rgba: Uint8Array}], truth: cameras.json text, init: text}`;
/// `init` is off by 2° per image and 5 % in focal length.
#[wasm_bindgen(js_name = synthSample)]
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
#[wasm_bindgen(js_name = addGpanoXmp)]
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
