//! The render from JS: [`Mosaic::render`] (the whole mosaic, a window, a cube map, or only the
//! covered part at the photos' own detail) and [`Mosaic::render_cost`] (what that render will
//! hold, so the page can say so, or choose a smaller width, before it starts).

use wasm_bindgen::prelude::*;

use super::{image_object, set, Mosaic};
use crate::output::blend::{render_with_seams, Blend};
use crate::output::projection::{output_size, Projection};
use crate::output::seams::Seams;
use crate::output::{equirect_to_cubemap, render_region, FACE_NAMES};
use crate::pipeline::{
    check_render_width, covered_render_cost, native_width, plan_render, render_covered,
    seam_window, OutputWidth, RenderPlan, RenderSettings,
};
use crate::wasm::{bad, js};

#[wasm_bindgen]
impl Mosaic {
    /// Renders the mosaic as the native CLI's `render` does, from `settings` (all optional):
    /// `{width: 4096, native_scale: false, projection: "equirect" | "cylindrical" | "cubemap",
    /// blend: "multiband" | "feather" (default: multi-band while it fits), seams: "optimal" | "nearest"
    /// (where multi-band switches photos; default optimal, around moving things), exposure: true,
    /// level: false, yaw, pitch, roll (degrees), region: [x, y, w, h], seam: [i, j, size?],
    /// covered: false, jpeg: false}`. `native_scale`: `2π f` of the render copies. `covered`: only the part of
    /// the equirectangular mosaic the photos cover (as the CLI's JPEG), rendered band by band
    /// beyond 2²⁵ pixels, so the photos' own detail fits in memory.
    /// Returns `{images: [{name, width, height, rgba: Uint8Array}], width, blend, levelled_deg,
    /// notes, crop}`: one image, or the six cube faces (`name` front, right, …) for a cube map;
    /// `crop` (with `covered`) `{fullWidth, fullHeight, left, top, width, height}` places the
    /// image on the sphere (the GPano fields), else `null`; with `jpeg` (and `covered`, Node build)
    /// the image carries `jpeg: Uint8Array` (the CLI's file) instead of `rgba`. `onProgress(fraction)`, if given, is
    /// called as a covered render's bands are done (a worker can post it while the call runs).
    pub fn render(
        &mut self,
        settings: JsValue,
        #[wasm_bindgen(js_name = onProgress)] on_progress: Option<js_sys::Function>,
    ) -> Result<JsValue, JsError> {
        let s = JsRender::from_js(&settings)?;
        s.check()?;
        let plan = self.render_plan(&s, s.windowed())?;
        let cube = s.projection == "cubemap";
        let region = match (&s.region, &s.seam) {
            (Some(r), _) => Some(*r),
            (None, Some(v)) => {
                let (i, j, size) = s.seam_of(v)?;
                Some(seam_window(&plan.cams, &plan.options, i, j, size).map_err(js)?)
            }
            (None, None) => None,
        };
        let blend = if region.is_some() {
            Blend::Feather
        } else {
            plan.blend
        };
        let out = js_sys::Array::new();
        let mut crop = JsValue::NULL;
        if s.covered {
            let mut done = |f: f64| {
                if let Some(cb) = &on_progress {
                    // A throwing callback does not stop the render: progress is advisory.
                    let _ = cb.call1(&JsValue::NULL, &JsValue::from(f));
                }
            };
            let (img, g) = self
                .with_render_images(|images| render_covered(images, &plan, &mut done))
                .map_err(js)?;
            if s.jpeg {
                out.push(&covered_jpeg_object(&img, &g)?);
            } else {
                out.push(&image_object("mosaic", &img)?);
            }
            let c = js_sys::Object::new();
            set(&c, "fullWidth", JsValue::from(g.full_width as u32))?;
            set(&c, "fullHeight", JsValue::from(g.full_height as u32))?;
            set(&c, "left", JsValue::from(g.cropped_left as u32))?;
            set(&c, "top", JsValue::from(g.cropped_top as u32))?;
            set(&c, "width", JsValue::from(g.cropped_width as u32))?;
            set(&c, "height", JsValue::from(g.cropped_height as u32))?;
            crop = c.into();
        } else {
            let pano = self
                .with_render_images(|images| match region {
                    Some(r) => render_region(images, &plan.cams, &plan.options, r),
                    None => render_with_seams(images, &plan.cams, &plan.options, blend, plan.seams),
                })
                .map_err(js)?;
            if cube {
                let faces =
                    equirect_to_cubemap(&pano, (plan.options.width / 4).max(8)).map_err(js)?;
                for (face, name) in faces.iter().zip(FACE_NAMES) {
                    out.push(&image_object(name, face)?);
                }
            } else {
                out.push(&image_object("mosaic", &pano)?);
            }
        }
        let result = js_sys::Object::new();
        let notes: js_sys::Array = plan.notes.iter().map(|n| JsValue::from_str(n)).collect();
        set(&result, "images", out.into())?;
        set(&result, "width", JsValue::from(plan.options.width as u32))?;
        set(
            &result,
            "blend",
            JsValue::from_str(match blend {
                Blend::Feather => "feather",
                Blend::MultiBand => "multiband",
            }),
        )?;
        set(
            &result,
            "levelled_deg",
            plan.levelled_deg.map_or(JsValue::NULL, JsValue::from),
        )?;
        set(&result, "notes", notes.into())?;
        set(&result, "crop", crop)?;
        Ok(result.into())
    }

    /// `renderCost(settings)`: what `render(settings)` with `covered: true` will hold at most,
    /// before it starts: `{width, height, covered: {left, top, width, height} | null, bytes}` —
    /// the mosaic's size, roughly where the photos are (measured on a copy at most 1024 wide),
    /// and the peak bytes of the render's buffers and of the image it hands back (not the photos,
    /// which are already loaded).
    #[wasm_bindgen(js_name = renderCost)]
    pub fn render_cost(&mut self, settings: JsValue) -> Result<JsValue, JsError> {
        let s = JsRender::from_js(&settings)?;
        if s.projection != "equirect" {
            return Err(bad(
                "renderCost measures the covered equirectangular render: leave projection out",
            ));
        }
        // An estimate, of widths up to a window's mosaic's: the page narrows the photos' own
        // width from it to what the device holds (js/worker.mjs `fitCovered`); `render` then
        // checks the whole mosaic's limit.
        let plan = self.render_plan(&s, true)?;
        let cost = self
            .with_render_images(|images| covered_render_cost(images, &plan))
            .map_err(js)?;
        let (w, h) = output_size(&plan.cams, &plan.options);
        let result = js_sys::Object::new();
        set(&result, "width", JsValue::from(w as u32))?;
        set(&result, "height", JsValue::from(h as u32))?;
        let handed = match cost.covered {
            Some([x, y, cw, ch]) => {
                let c = js_sys::Object::new();
                set(&c, "left", JsValue::from(x as u32))?;
                set(&c, "top", JsValue::from(y as u32))?;
                set(&c, "width", JsValue::from(cw as u32))?;
                set(&c, "height", JsValue::from(ch as u32))?;
                set(&result, "covered", c.into())?;
                4 * (cw * ch) as u64
            }
            None => {
                set(&result, "covered", JsValue::NULL)?;
                0
            }
        };
        set(
            &result,
            "bytes",
            JsValue::from((cost.bytes + handed) as f64),
        )?;
        Ok(result.into())
    }
}

impl Mosaic {
    /// The core's render plan for `s` (the width `2π f` of the render copies with `native_scale`),
    /// its width checked first against the limit that applies (`windowed`: a window of the mosaic
    /// is rendered), so that the message names that limit.
    fn render_plan(&self, s: &JsRender, windowed: bool) -> Result<RenderPlan, JsError> {
        let width = if s.native_scale {
            native_width(self.render_focal()?)
        } else {
            s.width
        };
        check_render_width(width, s.native_scale, windowed, REGION_HINT).map_err(js)?;
        let (projection, blend, seams) = s.parsed()?;
        let rs = RenderSettings {
            width: OutputWidth::Pixels(width),
            projection,
            blend,
            seams,
            exposure: s.exposure,
            level: s.level,
            turn_deg: [s.yaw, s.pitch, s.roll],
        };
        plan_render(&self.current()?, &self.images, &rs).map_err(js)
    }
}

/// `checkRenderSettings(settings, cli)`: the checks [`Mosaic::render`] makes of `settings` before
/// any work — the settings' kinds, those that cannot go together, the width's limit (unless it
/// is `native_scale`'s, known only from the cameras) — so that a front end that aligns first (the
/// Node CLI's `stitch`) refuses them at once. `cli` true: the fixes are named as the command
/// line's flags.
#[wasm_bindgen(js_name = checkRenderSettings)]
pub fn check_render_settings(settings: JsValue, cli: JsValue) -> Result<(), JsError> {
    let cli = match cli.as_bool() {
        Some(b) => b,
        None if cli.is_undefined() => false,
        None => return Err(bad("checkRenderSettings: cli must be true or false")),
    };
    let s = JsRender::from_js(&settings)?;
    s.check()?;
    if !s.native_scale {
        let hint = if cli { "--region X,Y,W,H" } else { REGION_HINT };
        check_render_width(s.width, false, s.windowed(), hint).map_err(js)?;
    }
    Ok(())
}

/// `{name: "mosaic", width, height, jpeg: Uint8Array}`: the covered part `img`, placed by `g`,
/// as the CLI writes it.
#[cfg(feature = "wasm-codec")]
fn covered_jpeg_object(
    img: &crate::imaging::image::RgbaImage,
    g: &crate::formats::xmp::GPano,
) -> Result<JsValue, JsError> {
    let bytes = crate::pipeline::codec::encode_jpeg_with_gpano(img, g, 92).map_err(js)?;
    let o = js_sys::Object::new();
    set(&o, "name", JsValue::from_str("mosaic"))?;
    set(&o, "width", JsValue::from(img.width as u32))?;
    set(&o, "height", JsValue::from(img.height as u32))?;
    set(
        &o,
        "jpeg",
        js_sys::Uint8Array::from(bytes.as_slice()).into(),
    )?;
    Ok(o.into())
}

#[cfg(not(feature = "wasm-codec"))]
fn covered_jpeg_object(
    _: &crate::imaging::image::RgbaImage,
    _: &crate::formats::xmp::GPano,
) -> Result<JsValue, JsError> {
    Err(bad(
        "jpeg: this build has no JPEG encoder (the Node build has): encode the pixels instead",
    ))
}

/// The render settings of [`Mosaic::render`], with the native CLI's defaults.
#[derive(serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct JsRender {
    width: usize,
    native_scale: bool,
    projection: String,
    blend: Option<String>,
    seams: Option<String>,
    exposure: bool,
    level: bool,
    yaw: f64,
    pitch: f64,
    roll: f64,
    region: Option<[usize; 4]>,
    seam: Option<Vec<usize>>,
    covered: bool,
    /// With `covered`: the part as the CLI's JPEG (quality 92, GPano), encoded here, so its pixels
    /// are never copied out to JS and back (the Node build, which has the codecs).
    jpeg: bool,
}

/// How a wider mosaic is rendered from JS, for the width's message.
const REGION_HINT: &str = "region: [x, y, w, h]";

impl JsRender {
    /// Whether only a window of the mosaic is rendered (a region, or a seam's): it may then be
    /// cut from a mosaic wider than one rendered whole.
    fn windowed(&self) -> bool {
        self.region.is_some() || self.seam.is_some()
    }

    /// `seam: [i, j]` or `[i, j, size]` (600 by default) as `(i, j, size)`.
    fn seam_of(&self, v: &[usize]) -> Result<(usize, usize, usize), JsError> {
        match *v {
            [i, j] => Ok((i, j, 600)),
            [i, j, n] => Ok((i, j, n)),
            _ => Err(bad("seam: give [i, j] or [i, j, size]")),
        }
    }

    /// The settings that cannot go together, refused before any work (the width is checked with
    /// the plan, once `native_scale`'s is known).
    fn check(&self) -> Result<(), JsError> {
        let cube = self.projection == "cubemap";
        if let Some(v) = &self.seam {
            self.seam_of(v)?;
        }
        if cube && self.windowed() {
            return Err(bad(
                "a region or seam crops the equirectangular or cylindrical mosaic, not a cube map",
            ));
        }
        if self.jpeg && !self.covered {
            return Err(bad(
                "jpeg encodes the covered part: give covered: true with it",
            ));
        }
        if self.covered && (cube || self.windowed()) {
            return Err(bad(
                "covered crops the equirectangular mosaic to the photos: not with a cube map, a \
                 region or a seam",
            ));
        }
        self.parsed().map(|_| ())
    }

    /// The projection rendered (a cube map's faces are cut from the equirectangular mosaic),
    /// the blend and the seams, parsed.
    fn parsed(&self) -> Result<(Projection, Option<Blend>, Seams), JsError> {
        let projection = if self.projection == "cubemap" {
            Projection::Equirectangular
        } else {
            self.projection.parse().map_err(js)?
        };
        let blend = self
            .blend
            .as_deref()
            .map(str::parse)
            .transpose()
            .map_err(js)?;
        let seams = self
            .seams
            .as_deref()
            .map(str::parse)
            .transpose()
            .map_err(js)?;
        Ok((projection, blend, seams.unwrap_or_default()))
    }

    /// The settings object (undefined or null: the defaults), through JSON text as `setOptions`
    /// (no second deserialiser in the module).
    fn from_js(settings: &JsValue) -> Result<Self, JsError> {
        if settings.is_undefined() || settings.is_null() {
            return Ok(Self::default());
        }
        let text = js_sys::JSON::stringify(settings)
            .ok()
            .and_then(|s| s.as_string())
            .ok_or_else(|| bad("invalid render setting: give the settings as an object"))?;
        serde_json::from_str(&text).map_err(|e| bad(format!("invalid render setting: {e}")))
    }
}

impl Default for JsRender {
    fn default() -> Self {
        Self {
            width: 4096,
            native_scale: false,
            projection: "equirect".into(),
            blend: None,
            seams: None,
            exposure: true,
            level: false,
            yaw: 0.0,
            pitch: 0.0,
            roll: 0.0,
            region: None,
            seam: None,
            covered: false,
            jpeg: false,
        }
    }
}
