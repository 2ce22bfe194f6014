//! [`Mosaic`]: one stitching job for the page's worker — photos, starting cameras, options, the
//! resumable alignment and the render — over the shared [`crate::pipeline`].

use wasm_bindgen::prelude::*;

use super::{args, bad, js};

mod render;

/// The largest photo side the page may add (its copies are reduced; the photos' own sizes go to
/// `setPhotoSize`).
const JS_MAX_SIDE: usize = 1 << 16;
use crate::align::{AlignOptions, Exchange};
use crate::cameras::CameraSet;
use crate::error::Error;
use crate::geometry::Lens;
use crate::graph::grid::Grid;
use crate::imaging::image::Plane;
use crate::imaging::image::RgbaImage;
use crate::init::auto::{Progress as PlaceProgress, Stage};
use crate::output::blend::{render_with_seams, seam_labels_with, Blend};
use crate::output::projection::Projection;
use crate::output::{disagreement_map, seam_lines, Disagreement, Seams};
use crate::pipeline::{
    cameras_from_grid, native_width, options_for_placed, plan_render, Alignment, FovHint,
    OutputWidth, PhotoPlacer, PlaceStep, RenderSettings,
};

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

/// The longer side of the working copies [`Mosaic::disagreement`] compares.
const DISAGREEMENT_SIDE: usize = 320;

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

/// Checks an equirectangular `what` ("mosaic", "preview") of `width` × `width/2`: the width even
/// and from `lo` to `hi`, `out` exactly its RGBA bytes.
fn check_equirect_out(
    what: &str,
    width: usize,
    lo: usize,
    hi: usize,
    out: &js_sys::Uint8Array,
) -> Result<(), JsError> {
    if width < lo || !width.is_multiple_of(2) || width > hi {
        return Err(bad(format!(
            "{what} width {width} must be even and between {lo} and {hi}"
        )));
    }
    let need = width * (width / 2) * 4;
    if out.length() as usize != need {
        return Err(bad(format!(
            "the output buffer has {} bytes; a {width}×{} {what} needs {need}",
            out.length(),
            width / 2
        )));
    }
    Ok(())
}

/// Milliseconds of the page's clock.
fn now_ms() -> f64 {
    js_sys::Date::now()
}

/// One stitching job: photos, initial cameras, a resumable alignment and the render.
#[wasm_bindgen]
pub struct Mosaic {
    images: Vec<RgbaImage>,
    names: Vec<String>,
    render_images: Vec<Option<RgbaImage>>,
    /// Each photo's own size (its file's pixels), when the page aligns reduced copies: cameras
    /// given to `setInit` and returned by `camerasJson` are then in those pixels.
    photo_sizes: Vec<Option<(usize, usize)>>,
    init: Option<CameraSet>,
    /// Whether `init` came from a cameras.json (`setInit`; in the photos' own pixels when their
    /// sizes are known) rather than from the grid (always in the pixels of the copies added).
    init_from_file: bool,
    opts: AlignOptions,
    run: Option<Alignment>,
    split: Option<(usize, usize, js_sys::Function)>,
    /// When the alignment started and ended (the page's clock), for the report's wall time.
    started_ms: f64,
    wall_s: Option<f64>,
    /// The cameras at the end of the run (with the confidence figures, which take a dense
    /// factorisation: seconds in wasm), made once when it converges and kept until a new run
    /// starts (`wall_s` is `None` again).
    final_cams: Option<CameraSet>,
    /// Automatic placement ([`Mosaic::set_automatic`]): until it is done, `init` is empty.
    automatic: Option<Automatic>,
    /// Per photo, the focal length its file's EXIF gives (`addEncodedImage`, the Node build).
    exif_focals: Vec<Option<(f64, String)>>,
    /// Whether the options set chose how focal lengths are refined (`per_photo_focal`).
    focal_chosen: bool,
    /// The lens's projection for the grid and the automatic placement ([`Mosaic::set_lens`]).
    lens: Lens,
}

/// An automatic placement: the hint, and the stepper while it runs.
struct Automatic {
    /// `None`: from the photos' EXIF when they carry it, else found.
    hint: Option<FovHint>,
    placer: Option<PhotoPlacer>,
    started_ms: f64,
    /// The luminance planes the placement used, for the alignment to reuse.
    planes: Option<Vec<Plane>>,
    /// The photos whose EXIF focal length was ignored, no lens giving its field of view
    /// ([`crate::pipeline::exif_hint`]), in words for `notes()`.
    hint_notes: Vec<String>,
}

/// Share of the whole placement before each stage and of the stage itself (measured natively on
/// 28 × 640×480: features ~20 %, screening ~20 %, matching ~35 %, solving ~25 %), so the page's
/// bar moves at about an even pace.
fn placement_fraction(p: &PlaceProgress) -> f64 {
    let (before, share) = match p.stage {
        Stage::Features => (0.0, 0.2),
        Stage::Screening => (0.2, 0.2),
        Stage::Matching => (0.4, 0.35),
        Stage::Placement => (0.75, 0.25),
    };
    before + share * p.done as f64 / p.total.max(1) as f64
}

/// The stage's key for the page (`www/` words it).
fn stage_key(s: Stage) -> &'static str {
    match s {
        Stage::Features => "features",
        Stage::Screening => "screening",
        Stage::Matching => "matching",
        Stage::Placement => "solving",
    }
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
        let malformed = || {
            Error::Diverged(
                "the exchange function of the split alignment must return an array of one \
                 Float64Array of finite sums per worker"
                    .into(),
            )
        };
        if !js_sys::Array::is_array(&ret) {
            return Err(malformed());
        }
        js_sys::Array::from(&ret)
            .iter()
            .map(|v| {
                let a = v
                    .dyn_into::<js_sys::Float64Array>()
                    .map_err(|_| malformed())?
                    .to_vec();
                a.iter()
                    .all(|x| x.is_finite())
                    .then_some(a)
                    .ok_or_else(malformed)
            })
            .collect()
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
            photo_sizes: Vec::new(),
            init: None,
            init_from_file: false,
            opts: AlignOptions::default(),
            run: None,
            split: None,
            started_ms: 0.0,
            wall_s: None,
            final_cams: None,
            automatic: None,
            exif_focals: Vec::new(),
            lens: Lens::Rectilinear,
            focal_chosen: false,
        }
    }

    /// `setLens(name)`: the lens's projection (as the CLI's `--lens`: rectilinear, fisheye =
    /// equidistant, equisolid, stereographic, orthographic) for the grid (`setGrid`, call this
    /// first) and the automatic placement; a cameras.json given to `setInit` carries its own.
    #[wasm_bindgen(js_name = setLens)]
    pub fn set_lens(&mut self, name: &str) -> Result<(), JsError> {
        self.lens = name.parse::<Lens>().map_err(js)?;
        Ok(())
    }

    /// `setAutomatic(hints)`: the photos place themselves ([`Mosaic::set_automatic`]); `hints`
    /// (optional) `{hfov?: degrees across a photo's longer side, focal_px?: photo 0's focal
    /// length in its own pixels, from EXIF}`, each checked (unknown keys refused).
    #[wasm_bindgen(js_name = setAutomatic)]
    pub fn set_automatic_js(&mut self, hints: JsValue) -> Result<(), JsError> {
        let mut hfov = None;
        let mut focal = None;
        if !(hints.is_undefined() || hints.is_null()) {
            let keys = args::object_keys(&hints, "setAutomatic: the hints")?;
            for key in keys {
                let v = args::field(&hints, &key);
                if v.is_undefined() || v.is_null() {
                    continue;
                }
                match key.as_str() {
                    "hfov" => {
                        hfov = Some(args::number(&v, "setAutomatic: the field of view hint (hfov, degrees)")?)
                    }
                    "focal_px" => {
                        focal = Some(args::number(&v, "setAutomatic: the focal length hint (focal_px, pixels)")?)
                    }
                    other => {
                        return Err(bad(format!(
                            "setAutomatic: unknown hint '{other}'; give hfov (degrees) or focal_px (pixels, from EXIF)"
                        )))
                    }
                }
            }
        }
        self.set_automatic(hfov, focal)
    }

    /// Whether an automatic placement is still to run or running: [`Mosaic::step`] then returns
    /// placement progress (a page that splits the alignment over workers places first, then
    /// gives the helpers `camerasJson()` through `setInit`).
    #[wasm_bindgen(getter)]
    pub fn placing(&self) -> bool {
        self.automatic.is_some() && self.init.is_none()
    }

    /// `addImage(name, width, height, rgba)`: [`Mosaic::add_image`] with each argument checked
    /// (a string; whole numbers of pixels; a `Uint8Array`, `Uint8ClampedArray` or
    /// `ArrayBuffer`), so a wrong type is an error, not a trap or a silent coercion.
    #[wasm_bindgen(js_name = addImage)]
    pub fn add_image_js(
        &mut self,
        name: JsValue,
        width: JsValue,
        height: JsValue,
        rgba: JsValue,
    ) -> Result<usize, JsError> {
        let name = args::string(&name, "addImage: the photo's name")?;
        let w = args::whole(&width, &format!("the width of '{name}'"), 1, JS_MAX_SIDE)?;
        let h = args::whole(&height, &format!("the height of '{name}'"), 1, JS_MAX_SIDE)?;
        let rgba = args::bytes(&rgba, &format!("the pixels of '{name}'"))?;
        self.add_image(name, w, h, rgba)
    }

    /// `setRenderImage(index, width, height, rgba)`: [`Mosaic::set_render_image`], checked.
    #[wasm_bindgen(js_name = setRenderImage)]
    pub fn set_render_image_js(
        &mut self,
        index: JsValue,
        width: JsValue,
        height: JsValue,
        rgba: JsValue,
    ) -> Result<(), JsError> {
        let i = args::whole(
            &index,
            "setRenderImage: the photo number",
            0,
            u32::MAX as usize,
        )?;
        let w = args::whole(&width, "setRenderImage: the width", 1, JS_MAX_SIDE)?;
        let h = args::whole(&height, "setRenderImage: the height", 1, JS_MAX_SIDE)?;
        let rgba = args::bytes(&rgba, "setRenderImage: the pixels")?;
        self.set_render_image(i, w, h, rgba)
    }

    /// `setPhotoSize(index, width, height)`: [`Mosaic::set_photo_size`], checked.
    #[wasm_bindgen(js_name = setPhotoSize)]
    pub fn set_photo_size_js(
        &mut self,
        index: JsValue,
        width: JsValue,
        height: JsValue,
    ) -> Result<(), JsError> {
        let i = args::whole(
            &index,
            "setPhotoSize: the photo number",
            0,
            u32::MAX as usize,
        )?;
        let w = args::whole(&width, "setPhotoSize: the width", 1, u32::MAX as usize)?;
        let h = args::whole(&height, "setPhotoSize: the height", 1, u32::MAX as usize)?;
        self.set_photo_size(i, w, h)
    }

    /// `setGrid(rows, hfovDeg)`: [`Mosaic::set_grid`], checked (rows a string, the field of view
    /// a number).
    #[wasm_bindgen(js_name = setGrid)]
    pub fn set_grid_js(&mut self, rows: JsValue, hfov_deg: JsValue) -> Result<(), JsError> {
        let rows = args::string(&rows, "setGrid: the grid rows")?;
        let hfov = args::number(&hfov_deg, "setGrid: the field of view (degrees)")?;
        self.set_grid(&rows, hfov)
    }

    /// `setInit(json)`: [`Mosaic::set_init`] with the cameras.json text (a string).
    #[wasm_bindgen(js_name = setInit)]
    pub fn set_init_js(&mut self, json: JsValue) -> Result<(), JsError> {
        let json = args::string(&json, "setInit: the cameras.json text")?;
        self.set_init(&json)
    }

    /// `setSplit(index, count, exchange)`: [`Mosaic::set_split`], checked.
    #[wasm_bindgen(js_name = setSplit)]
    pub fn set_split_js(
        &mut self,
        index: JsValue,
        count: JsValue,
        exchange: JsValue,
    ) -> Result<(), JsError> {
        let i = args::whole(&index, "setSplit: the worker number", 0, 63)?;
        let n = args::whole(&count, "setSplit: the number of workers", 1, 64)?;
        let f = args::function(&exchange, "setSplit: the exchange")?;
        self.set_split(i, n, f)
    }

    /// `renderEquirect(width, out)`: [`Mosaic::render_equirect`], checked (a whole, even width;
    /// `out` a `Uint8Array`).
    #[wasm_bindgen(js_name = renderEquirect)]
    pub fn render_equirect_js(&mut self, width: JsValue, out: JsValue) -> Result<(), JsError> {
        let w = args::whole(&width, "renderEquirect: the mosaic width", 0, 1 << 20)?;
        let out = args::out_bytes(&out, "renderEquirect: the output buffer")?;
        self.render_equirect(w, &out)
    }

    /// `disagreement(width)`: [`Mosaic::disagreement`], checked (a whole, even width) →
    /// `{width, height, values: Float32Array, typical}`.
    #[wasm_bindgen(js_name = disagreement)]
    pub fn disagreement_js(&self, width: JsValue) -> Result<JsValue, JsError> {
        let w = args::whole(&width, "disagreement: the map width", 16, 4096)?;
        let d = self.disagreement(w)?;
        let o = js_sys::Object::new();
        set(&o, "width", JsValue::from(d.width as u32))?;
        set(&o, "height", JsValue::from(d.height as u32))?;
        set(
            &o,
            "values",
            js_sys::Float32Array::from(d.values.as_slice()).into(),
        )?;
        set(&o, "typical", JsValue::from(d.typical))?;
        Ok(o.into())
    }

    /// `seams(width, mode)`: [`Mosaic::seam_lines`], checked (a whole, even width; `'optimal'`
    /// or `'nearest'`) → `{width, height, lines: Uint8Array}`.
    #[wasm_bindgen(js_name = seams)]
    pub fn seams_js(&mut self, width: JsValue, mode: JsValue) -> Result<JsValue, JsError> {
        let w = args::whole(&width, "seams: the map width", 16, 4096)?;
        let mode = match mode.as_string() {
            Some(m) => m.parse::<Seams>().map_err(js)?,
            None if mode.is_undefined() => Seams::default(),
            None => return Err(bad("seams: give the seams as 'optimal' or 'nearest'")),
        };
        let (width, height, lines) = self.seam_lines(w, mode)?;
        let o = js_sys::Object::new();
        set(&o, "width", JsValue::from(width as u32))?;
        set(&o, "height", JsValue::from(height as u32))?;
        set(
            &o,
            "lines",
            js_sys::Uint8Array::from(lines.as_slice()).into(),
        )?;
        Ok(o.into())
    }

    /// `renderPreview(width, out)`: [`Mosaic::render_preview`], checked as `renderEquirect`.
    #[wasm_bindgen(js_name = renderPreview)]
    pub fn render_preview_js(&mut self, width: JsValue, out: JsValue) -> Result<(), JsError> {
        let w = args::whole(&width, "renderPreview: the preview width", 0, 1 << 20)?;
        let out = args::out_bytes(&out, "renderPreview: the output buffer")?;
        self.render_preview(w, &out)
    }

    /// Number of photos added.
    #[wasm_bindgen(getter)]
    pub fn length(&self) -> usize {
        self.images.len()
    }

    /// Alignment options, e.g. `{max_iterations: 30, intrinsics: "joint"}`: the keys and values of
    /// the core's `AlignOptions` (unknown keys are refused), applied over the options set so far
    /// and checked together.
    #[wasm_bindgen(js_name = setOptions)]
    pub fn set_options(&mut self, options: JsValue) -> Result<(), JsError> {
        let invalid = |e: String| bad(format!("invalid option: {e}"));
        if !options.is_object() || js_sys::Array::is_array(&options) || options.is_function() {
            return Err(invalid(
                "give the options as an object of names and values, e.g. {max_iterations: 30}"
                    .into(),
            ));
        }
        // JSON would turn NaN and ±Infinity into null: name them instead.
        let obj: &js_sys::Object = options.unchecked_ref();
        for key in js_sys::Object::keys(obj).iter() {
            let v = js_sys::Reflect::get(obj, &key).unwrap_or(JsValue::UNDEFINED);
            if v.as_f64().is_some_and(|x| !x.is_finite()) {
                return Err(invalid(format!(
                    "{} is {}; give a finite number",
                    key.as_string().unwrap_or_default(),
                    v.as_f64().unwrap_or(f64::NAN)
                )));
            }
        }
        // Through JSON text, so serde sees every key (and refuses NaN, which JSON has not).
        let text = js_sys::JSON::stringify(&options)
            .ok()
            .and_then(|s| s.as_string())
            .ok_or_else(|| invalid("the options cannot be read as JSON".into()))?;
        let given: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        let mut merged = serde_json::to_value(&self.opts).map_err(|e| invalid(e.to_string()))?;
        if let (Some(m), Some(g)) = (merged.as_object_mut(), given.as_object()) {
            for (k, v) in g {
                m.insert(k.clone(), v.clone());
            }
        }
        let o: AlignOptions = serde_json::from_value(merged).map_err(|e| {
            // A NaN or an infinity reaches JSON as null: name the option, as serde cannot.
            let nulls: Vec<&str> = given
                .as_object()
                .map(|g| {
                    g.iter()
                        .filter(|(_, v)| v.is_null())
                        .map(|(k, _)| k.as_str())
                        .collect()
                })
                .unwrap_or_default();
            if nulls.is_empty() {
                invalid(e.to_string())
            } else {
                invalid(format!(
                    "{} must be a finite number, not NaN or null ({e})",
                    nulls.join(", ")
                ))
            }
        })?;
        o.validate().map_err(js)?;
        if given.get("per_photo_focal").is_some() {
            self.focal_chosen = true;
        }
        self.opts = o;
        self.run = None;
        Ok(())
    }

    /// Prepares the alignment (filters, pyramids, pairs); [`Mosaic::step`] calls it if needed.
    pub fn start(&mut self) -> Result<(), JsError> {
        // Too few photos first: no grid can make a panorama of one.
        if self.images.len() < 2 {
            return Err(js(Error::TooFewImages(self.images.len())));
        }
        if self.placing() {
            return self.start_placement();
        }
        let init = self
            .init
            .as_ref()
            .ok_or_else(|| bad("no initial cameras: describe the capture grid (setGrid), give a cameras.json (setInit) or let the photos place themselves (setAutomatic)"))?;
        let init = self.init_in_alignment_pixels(init)?;
        self.started_ms = now_ms();
        self.wall_s = None;
        reserve_memory(self.images.iter().map(|i| i.width * i.height).sum());
        let mut opts = self.opts.clone();
        // Placed from the photos alone (here, or by the main worker for a helper replica): as
        // the CLI aligns such cameras.
        if init.report.placement.is_some() {
            options_for_placed(&mut opts, &init, self.focal_chosen);
        }
        let lumas = match self.automatic.as_mut().and_then(|a| a.planes.take()) {
            Some(p) if p.len() == self.images.len() => p,
            _ => self.images.iter().map(RgbaImage::luminance).collect(),
        };
        let mut run = Alignment::new(lumas, &init, opts).map_err(js)?;
        if let Some((index, count, f)) = &self.split {
            run.set_split(*index, *count, Box::new(JsExchange(f.clone())))
                .map_err(js)?;
        }
        self.run = Some(run);
        Ok(())
    }

    /// One Levenberg–Marquardt iteration; returns the progress
    /// `{level, levels, iteration, total_iterations, objective, step_deg, focal, damping, accepted, terms, done, pass}`.
    ///
    /// While the photos place themselves ([`Mosaic::set_automatic`]), one placement step instead:
    /// `{phase: "placing", stage: "features" | "screening" | "matching" | "solving" (what runs
    /// next), step, steps (of that stage), fraction (0…1 of the placement), done: false}`, the
    /// last with `stage: "placed", placed, photos, focal, hfov_deg`; the next call starts the
    /// alignment. Stepwise rather than one call with a progress callback, so the worker keeps
    /// answering messages (a cancel) between steps and the page shows each stage as the
    /// alignment's own iterations; one step is one photo's features or matches (tens of ms at
    /// 640×480) or the final solve.
    pub fn step(&mut self) -> Result<JsValue, JsError> {
        if self.placing() {
            return self.step_placement();
        }
        if self.run.is_none() {
            self.start()?;
        }
        let run = self
            .run
            .as_mut()
            .ok_or_else(|| bad("the alignment is not started"))?;
        let p = run.step().map_err(js)?;
        if p.done && self.wall_s.is_none() {
            self.wall_s = Some((now_ms() - self.started_ms) / 1000.0);
            self.final_cams = Some(run.cameras());
        }
        serde_wasm_bindgen::to_value(&p).map_err(|e| bad(e.to_string()))
    }

    /// Whether the alignment has converged.
    #[wasm_bindgen(getter)]
    pub fn done(&self) -> bool {
        self.run.as_ref().is_some_and(Alignment::is_done)
    }

    /// `releaseAlignment()`: after the alignment has converged, lets go of what only the alignment
    /// and the placement need (the pyramids, the placement's planes), keeping the cameras with
    /// their report, so the render that follows has that memory for itself — wasm's memory never
    /// shrinks, so what is still held when the render starts adds to the peak (the native
    /// `stitch` drops the same before its render). → whether anything was let go. Stepping again
    /// afterwards starts a new alignment from these cameras.
    #[wasm_bindgen(js_name = releaseAlignment)]
    pub fn release_alignment(&mut self) -> Result<bool, JsError> {
        match &self.run {
            None => return Ok(false),
            Some(r) if !r.is_done() => {
                return Err(bad(
                    "releaseAlignment: the alignment is still running; step until it is done",
                ))
            }
            Some(_) => {}
        }
        let mut cams = self.current()?;
        cams.report.wall_s = self.wall_s;
        self.init = Some(cams);
        self.init_from_file = false;
        self.run = None;
        if let Some(a) = &mut self.automatic {
            a.placer = None;
            a.planes = None;
        }
        Ok(true)
    }

    /// `orientLike(camerasJson)`: after the alignment, turns the whole set to agree best with the
    /// rotations of the cameras given (matched by photo name; a phone's sensor at capture), so
    /// the mosaic's heading and horizon are theirs rather than the automatic placement's (one
    /// photo's, tilted by its pitch). Only the gauge changes: how the photos fit does not
    /// ([`crate::cameras::orient_like`]). Lets go of the alignment as `releaseAlignment` does.
    /// → `{used, left_out, rms_deg, max_deg, turn_deg}` (names, degrees).
    #[wasm_bindgen(js_name = orientLike)]
    pub fn orient_like_js(&mut self, json: &str) -> Result<JsValue, JsError> {
        if self.run.as_ref().is_some_and(|r| !r.is_done()) {
            return Err(bad(
                "orientLike: the alignment is still running; step until it is done",
            ));
        }
        let reference = CameraSet::from_json_str(json).map_err(js)?;
        let mut cams = self.current()?;
        cams.report.wall_s = self.wall_s;
        let (turned, o) = crate::cameras::orient_like(&cams, &reference).map_err(js)?;
        self.release_alignment()?;
        self.init = Some(turned);
        self.init_from_file = false;
        #[derive(serde::Serialize)]
        struct Out {
            used: Vec<String>,
            left_out: Vec<String>,
            rms_deg: f64,
            max_deg: f64,
            turn_deg: f64,
        }
        let out = Out {
            used: o.used,
            left_out: o.left_out,
            rms_deg: o.rms_deg,
            max_deg: o.max_deg,
            turn_deg: o.turn_deg,
        };
        serde_wasm_bindgen::to_value(&out).map_err(|e| bad(e.to_string()))
    }

    /// The cameras now (after alignment: the result, with the report the CLI writes: per photo
    /// figures, loop closure, coarse search), as `cameras.json` text.
    #[wasm_bindgen(js_name = camerasJson)]
    pub fn cameras_json(&self) -> Result<String, JsError> {
        let mut cams = self.current()?;
        if self.run.is_some() {
            cams.report.wall_s = self.wall_s;
        }
        let cams = match self.own_sizes() {
            Some(sizes) => cams.rescaled(&sizes).map_err(js)?,
            None => cams,
        };
        Ok(cams.to_json_string())
    }

    /// What the user should know about the cameras now, in plain words (as the CLI prints them
    /// after `align`): photos left out, weak constraints, loop closure, the coarse search.
    pub fn notes(&self) -> Result<Vec<String>, JsError> {
        let mut notes = crate::pipeline::notes(&self.current()?);
        if let Some(a) = &self.automatic {
            notes.splice(0..0, a.hint_notes.iter().cloned());
        }
        Ok(notes)
    }

    /// A mosaic width that keeps the photos' resolution: about 2π·f of the render images, rounded
    /// up to a multiple of 16, clamped to 512–8192.
    #[wasm_bindgen(js_name = suggestedPanoWidth)]
    pub fn suggested_pano_width(&self) -> Result<usize, JsError> {
        Ok(native_width(self.render_focal()?).clamp(512, 8192))
    }
}

/// The typed methods behind the JS ones (Rust callers and tests use these).
impl Mosaic {
    /// Adds a photo (RGBA, row-major, `width*height*4` bytes) at the alignment resolution; returns
    /// its index. Photos may differ in size (portrait and landscape shots of one camera) when all
    /// are scaled by the same factor. (JS: `addImage`, see [`Mosaic::add_image_js`].)
    pub fn add_image(
        &mut self,
        name: String,
        width: usize,
        height: usize,
        rgba: Vec<u8>,
    ) -> Result<usize, JsError> {
        check_rgba(&name, width, height, rgba.len())?;
        let img = RgbaImage::from_raw(&name, width, height, rgba).map_err(js)?;
        Ok(self.push_image(name, img))
    }

    /// Gives photo `index` a larger copy (same aspect ratio) used only by
    /// [`Mosaic::render_equirect`]. Photos of different sizes each get their own.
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
                "the larger copy of '{name}' is {width}×{height}, not the shape of the {}×{} photo",
                a.width, a.height
            )));
        }
        self.render_images[index] = Some(img);
        Ok(())
    }

    /// Tells the mosaic photo `index`'s own size (the pixels of its file) when the copy added is
    /// reduced: once every photo has one, the cameras given to [`Mosaic::set_init`] and returned
    /// by [`Mosaic::cameras_json`] are in the photos' own pixels (the core rescales them).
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
        self.run = None;
        Ok(())
    }

    /// The photos place themselves ([`crate::pipeline::PhotoPlacer`], as the CLI's align with
    /// neither a grid nor cameras): in any order, of any sizes, the field of view found or from
    /// a hint — `hfov_deg` across a photo's longer side (the user's; it wins), or `focal_px`,
    /// photo 0's focal length in its own pixels (from EXIF; in the pixels of its file once
    /// [`Mosaic::set_photo_size`] gave them). With neither, the EXIF focal lengths of photos
    /// added as files (`addEncodedImage`) are the hint, as natively. [`Mosaic::start`] and
    /// [`Mosaic::step`] then place the photos before aligning; photos that match none are left
    /// out, named with the reason in `camerasJson()` and `notes()`.
    pub fn set_automatic(
        &mut self,
        hfov_deg: Option<f64>,
        focal_px: Option<f64>,
    ) -> Result<(), JsError> {
        if let Some(h) = hfov_deg.filter(|_| self.lens.is_rectilinear()) {
            if !(h > 1.0 && h < 170.0) {
                return Err(bad(format!(
                    "setAutomatic: the field of view hint {h}° must be between 1° and 170°"
                )));
            }
        }
        // A focal length no lens gives the photos (a wrong EXIF tag) is not an error: the
        // placement ignores it with a note ([`Mosaic::placement_hint`]), as natively.
        if let Some(f) = focal_px {
            if !(f.is_finite() && f > 0.0) {
                return Err(bad(format!(
                    "setAutomatic: the focal length hint (focal_px) {f} must be a positive number \
                     of pixels"
                )));
            }
        }
        let hint = match (hfov_deg, focal_px) {
            (Some(hfov_deg), _) => Some(FovHint::Given { hfov_deg }),
            (None, Some(focal_px)) => Some(FovHint::Exif {
                focal_px,
                source: "EXIF".into(),
            }),
            (None, None) => None,
        };
        self.automatic = Some(Automatic {
            hint,
            placer: None,
            started_ms: 0.0,
            planes: None,
            hint_notes: Vec::new(),
        });
        self.init = None;
        self.init_from_file = false;
        self.run = None;
        Ok(())
    }

    /// Initial cameras from a capture grid (same grammar as the CLI's `--grid`) and the approximate
    /// horizontal field of view in degrees. Adjacency comes from the view overlap.
    pub fn set_grid(&mut self, rows: &str, hfov_deg: f64) -> Result<(), JsError> {
        let grid = Grid::parse(rows).map_err(js)?;
        let photos: Vec<(String, usize, usize)> = self
            .names
            .iter()
            .zip(&self.images)
            .map(|(n, i)| (n.clone(), i.width, i.height))
            .collect();
        self.init = Some(cameras_from_grid(&grid, hfov_deg, self.lens, &photos).map_err(js)?);
        self.init_from_file = false;
        self.automatic = None;
        self.run = None;
        Ok(())
    }

    /// Initial cameras from a `cameras.json` text (one entry per photo, in the same order; in the
    /// photos' own pixels once [`Mosaic::set_photo_size`] gave them, else in the copies').
    pub fn set_init(&mut self, json: &str) -> Result<(), JsError> {
        let cams = CameraSet::from_json_str(json).map_err(js)?;
        cams.check_count(self.images.len()).map_err(js)?;
        self.init = Some(cams);
        self.init_from_file = true;
        self.automatic = None;
        self.run = None;
        Ok(())
    }

    /// Makes this mosaic replica `index` of `count` of one alignment split over Web Workers (see
    /// `Aligner::set_split`): it evaluates every `count`-th pair and calls
    /// `exchange(Float64Array) → Float64Array[]` to swap sums with the other replicas, which must
    /// be given the same photos, cameras and options and stepped in lock-step.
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
        self.run = None;
        Ok(())
    }

    /// Renders the equirectangular mosaic (`width` × `width/2`, RGBA, transparent where no photo
    /// covers) into `out`, a `Uint8Array` of `width * width/2 * 4` bytes. Uses the render copies
    /// (per photo, where it has one; the core scales the intrinsics to their size).
    pub fn render_equirect(
        &mut self,
        width: usize,
        out: &js_sys::Uint8Array,
    ) -> Result<(), JsError> {
        check_equirect_out("mosaic", width, 4, 16384, out)?;
        let settings = RenderSettings {
            width: OutputWidth::Pixels(width),
            projection: Projection::Equirectangular,
            blend: Some(Blend::Feather),
            ..RenderSettings::default()
        };
        // Colour gains from the (small) alignment copies; the render uses the same model.
        let plan = plan_render(&self.current()?, &self.images, &settings).map_err(js)?;
        let pano = self
            .with_render_images(|images| {
                render_with_seams(images, &plan.cams, &plan.options, plan.blend, plan.seams)
            })
            .map_err(js)?;
        out.copy_from(&pano.data);
        Ok(())
    }

    /// The live preview: the equirectangular mosaic (`width` × `width/2`, feather, RGBA into
    /// `out`) of the cameras now, from the alignment copies, with the exposure model as the
    /// alignment holds it so far (its gains and vignetting; no colour estimation, which
    /// [`Mosaic::render_equirect`] runs and which costs several frames' worth), so a frame is
    /// cheap enough to draw while the optimiser converges.
    pub fn render_preview(
        &mut self,
        width: usize,
        out: &js_sys::Uint8Array,
    ) -> Result<(), JsError> {
        check_equirect_out("preview", width, 16, 4096, out)?;
        let opts = crate::output::RenderOptions {
            width,
            projection: Projection::Equirectangular,
        };
        let pano = crate::output::render(&self.images, &self.current()?, &opts).map_err(js)?;
        out.copy_from(&pano.data);
        Ok(())
    }

    /// Where the photos disagree at the cameras now ([`disagreement_map`]): `width` × `width/2`,
    /// equirectangular, compared at the alignment copies' size (at most 320 px a side: the map is
    /// a preview's overlay).
    pub fn disagreement(&self, width: usize) -> Result<Disagreement, JsError> {
        check_map_width("disagreement map", width)?;
        disagreement_map(&self.images, &self.current()?, width, DISAGREEMENT_SIDE).map_err(js)
    }

    /// Where multi-band blending with `seams` switches photos in a `width`-wide mosaic of the
    /// cameras now: `(width, height, lines)`, lines 1 on a seam ([`seam_lines`]), in the frame of
    /// [`Mosaic::disagreement`] (compensated exposure, not levelled or turned), from the render
    /// copies as `render` uses them.
    pub fn seam_lines(
        &mut self,
        width: usize,
        seams: Seams,
    ) -> Result<(usize, usize, Vec<u8>), JsError> {
        check_map_width("seam map", width)?;
        let settings = RenderSettings {
            width: OutputWidth::Pixels(width),
            blend: Some(Blend::MultiBand),
            seams,
            ..RenderSettings::default()
        };
        let plan = plan_render(&self.current()?, &self.images, &settings).map_err(js)?;
        let (w, h, label) = self
            .with_render_images(|images| seam_labels_with(images, &plan.cams, &plan.options, seams))
            .map_err(js)?;
        Ok((w, h, seam_lines(w, h, &label).map_err(js)?))
    }
}

impl Mosaic {
    /// The cameras now, in the pixels of the copies added.
    fn current(&self) -> Result<CameraSet, JsError> {
        match (&self.run, &self.init) {
            (Some(r), _) => match &self.final_cams {
                Some(c) if self.wall_s.is_some() && r.is_done() => Ok(c.clone()),
                _ => Ok(r.cameras()),
            },
            (None, Some(c)) => self.init_in_alignment_pixels(c),
            _ if self.placing() => Err(bad(
                "no cameras yet: the photos are still being placed (step until placement is done)",
            )),
            _ => Err(bad(
                "no cameras yet: call setGrid, setInit or setAutomatic first",
            )),
        }
    }

    /// The field-of-view hint of the automatic placement, in the pixels of the copies added, and
    /// the notes on EXIF focal lengths ignored.
    fn placement_hint(&self, hint: &Option<FovHint>) -> (FovHint, Vec<String>) {
        let sizes: Vec<(usize, usize)> = self.images.iter().map(|i| (i.width, i.height)).collect();
        match hint {
            Some(FovHint::Exif { focal_px, source }) => {
                let (w, h) = sizes[0];
                let (ow, oh) = self.own_sizes().map_or((w, h), |s| s[0]);
                let focal_px = focal_px * w.max(h) as f64 / ow.max(oh) as f64;
                if crate::pipeline::plausible_exif_fov(focal_px, w, h).is_none() {
                    let note = format!(
                        "the focal length hint (focal_px) gives {} a field of view no lens has: \
                         it is ignored, and the field of view is found from the photos",
                        self.names.first().map_or("the first photo", String::as_str)
                    );
                    return (FovHint::Unknown, vec![note]);
                }
                let hint = FovHint::Exif {
                    focal_px,
                    source: source.clone(),
                };
                (hint, Vec::new())
            }
            Some(other) => (other.clone(), Vec::new()),
            None => crate::pipeline::exif_hint(&self.names, &sizes, &self.exif_focals),
        }
    }

    /// Prepares the automatic placement (luminance planes, checks).
    fn start_placement(&mut self) -> Result<(), JsError> {
        let (hint, hint_notes) = match &self.automatic {
            Some(a) => self.placement_hint(&a.hint),
            None => {
                return Err(bad(
                    "the photos are not set to place themselves (setAutomatic)",
                ))
            }
        };
        let lumas: Vec<Plane> = self.images.iter().map(RgbaImage::luminance).collect();
        let placer = PhotoPlacer::new(lumas, self.names.clone(), &hint, self.lens).map_err(js)?;
        if let Some(a) = &mut self.automatic {
            a.placer = Some(placer);
            a.started_ms = now_ms();
            a.planes = None;
            a.hint_notes = hint_notes;
        }
        Ok(())
    }

    /// One step of the automatic placement → its progress object (see [`Mosaic::step`]).
    fn step_placement(&mut self) -> Result<JsValue, JsError> {
        if self.automatic.as_ref().is_some_and(|a| a.placer.is_none()) {
            self.start_placement()?;
        }
        let Some(a) = self.automatic.as_mut() else {
            return Err(bad(
                "the photos are not set to place themselves (setAutomatic)",
            ));
        };
        let Some(placer) = a.placer.as_mut() else {
            return Err(bad("the placement is not started"));
        };
        let wall_s = (now_ms() - a.started_ms) / 1000.0;
        let o = js_sys::Object::new();
        set(&o, "phase", JsValue::from_str("placing"))?;
        set(&o, "done", JsValue::FALSE)?;
        match placer.step(wall_s).map_err(js)? {
            PlaceStep::Working(_) => {
                let next = placer.progress();
                set(&o, "stage", JsValue::from_str(stage_key(next.stage)))?;
                set(&o, "step", JsValue::from(next.done as u32))?;
                set(&o, "steps", JsValue::from(next.total as u32))?;
                set(&o, "fraction", JsValue::from(placement_fraction(&next)))?;
            }
            PlaceStep::Done(cams, planes) => {
                a.placer = None;
                a.planes = Some(planes);
                let placed = cams.images.iter().filter(|e| e.is_placed()).count();
                let k = &cams.intrinsics;
                let long = cams.images[0].width.max(cams.images[0].height) as f64;
                let hfov = (2.0 * (long / (2.0 * k.f)).atan()).to_degrees();
                set(&o, "stage", JsValue::from_str("placed"))?;
                set(&o, "fraction", JsValue::from(1.0))?;
                set(&o, "placed", JsValue::from(placed as u32))?;
                set(&o, "photos", JsValue::from(cams.images.len() as u32))?;
                set(&o, "focal", JsValue::from(k.f))?;
                set(&o, "hfov_deg", JsValue::from(hfov))?;
                self.init = Some(*cams);
                self.init_from_file = false;
            }
        }
        Ok(o.into())
    }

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

    /// Runs `f` on the images a render uses: per photo its render copy when it has one, else the
    /// photo added (a photo smaller than the align size needs none). They are moved out and
    /// back, so possibly hundreds of MB are not cloned.
    fn with_render_images<T>(&mut self, f: impl FnOnce(&[RgbaImage]) -> T) -> T {
        if self.render_images.iter().all(Option::is_none) {
            return f(&self.images);
        }
        let empty = || RgbaImage {
            width: 0,
            height: 0,
            data: Vec::new(),
        };
        let copied: Vec<bool> = self.render_images.iter().map(Option::is_some).collect();
        let big: Vec<RgbaImage> = (0..self.images.len())
            .map(|i| match self.render_images[i].take() {
                Some(r) => r,
                None => std::mem::replace(&mut self.images[i], empty()),
            })
            .collect();
        let r = f(&big);
        for (i, (img, copy)) in big.into_iter().zip(copied).enumerate() {
            if copy {
                self.render_images[i] = Some(img);
            } else {
                self.images[i] = img;
            }
        }
        r
    }

    /// Adds a decoded photo (see [`Mosaic::add_image`]).
    pub(super) fn push_image(&mut self, name: String, img: RgbaImage) -> usize {
        self.images.push(img);
        self.names.push(name);
        self.render_images.push(None);
        self.photo_sizes.push(None);
        self.exif_focals.push(None);
        self.run = None;
        if let Some(a) = &mut self.automatic {
            a.placer = None;
            a.planes = None;
            self.init = None;
        }
        self.images.len() - 1
    }

    /// Photo `index`'s focal length from its file's EXIF (in its pixels), for the placement.
    #[cfg(feature = "wasm-codec")]
    pub(super) fn set_exif_focal(&mut self, index: usize, focal: Option<(f64, String)>) {
        if let Some(slot) = self.exif_focals.get_mut(index) {
            *slot = focal;
        }
    }

    /// Focal length in the pixels of the images the render will use.
    fn render_focal(&self) -> Result<f64, JsError> {
        let cams = self.current()?;
        let first = self
            .images
            .first()
            .ok_or_else(|| js(Error::TooFewImages(0)))?;
        let s = match self.render_images.first() {
            Some(Some(big)) => big.width as f64 / first.width as f64,
            _ => 1.0,
        };
        Ok(cams.intrinsics.f * s)
    }
}

/// The width of a map over the mosaic (`what`: the disagreement map, the seam map): even, 16 to
/// 4096.
fn check_map_width(what: &str, width: usize) -> Result<(), JsError> {
    if !width.is_multiple_of(2) || !(16..=4096).contains(&width) {
        return Err(bad(format!(
            "{what} width {width} must be even and between 16 and 4096"
        )));
    }
    Ok(())
}

/// `obj[key] = value`.
pub(super) fn set(obj: &js_sys::Object, key: &str, value: JsValue) -> Result<(), JsError> {
    js_sys::Reflect::set(obj, &JsValue::from_str(key), &value)
        .map(|_| ())
        .map_err(|_| bad(format!("cannot set '{key}' on the result")))
}

/// `{name, width, height, rgba: Uint8Array}` of an image.
pub(super) fn image_object(name: &str, img: &RgbaImage) -> Result<JsValue, JsError> {
    let o = js_sys::Object::new();
    set(&o, "name", JsValue::from_str(name))?;
    set(&o, "width", JsValue::from(img.width as u32))?;
    set(&o, "height", JsValue::from(img.height as u32))?;
    set(
        &o,
        "rgba",
        js_sys::Uint8Array::from(img.data.as_slice()).into(),
    )?;
    Ok(o.into())
}
