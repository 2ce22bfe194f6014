//! The command line's arguments, and their translation into the pipeline's settings. Defaults are
//! the core's ([`AlignOptions::DEFAULT`]), shown by `--help`; every value is checked once, by the
//! core ([`AlignOptions::validate`]).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use spheremosaic::align::{AlignOptions, IntrinsicsMode};
use spheremosaic::cameras::Method;
use spheremosaic::geometry::{Lens, RadialTerms};
use spheremosaic::imaging::BandPass;
use spheremosaic::output::{Blend, Seams};
use spheremosaic::pipeline::{CircleChoice, OutputWidth, RenderSettings, WorkingSize};
use spheremosaic::{Error, Result};

const D: AlignOptions = AlignOptions::DEFAULT;

#[derive(Parser)]
#[command(
    name = "spheremosaic",
    version,
    about = "360° panorama stitcher: global dense correlation with quaternions"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Refine rotations and intrinsics; write cameras.json.
    Align {
        #[command(flatten)]
        input: InputArgs,
        #[command(flatten)]
        align: AlignArgs,
        /// Output cameras.json.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Render a mosaic from cameras.json and the images it names.
    Render {
        cameras: PathBuf,
        images_dir: PathBuf,
        #[command(flatten)]
        render: RenderArgs,
        /// Output image (.png or .jpg).
        #[arg(short, long)]
        output: PathBuf,
        /// No progress bar (as `align -q`).
        #[arg(long, short)]
        quiet: bool,
        /// Print the time of each stage of the render (reading, seams, pyramids, encoding).
        #[arg(long, short)]
        verbose: bool,
    },
    /// Align and render in one go.
    Stitch {
        #[command(flatten)]
        input: InputArgs,
        #[command(flatten)]
        align: AlignArgs,
        #[command(flatten)]
        render: RenderArgs,
        /// Output mosaic (.png or .jpg).
        #[arg(short, long)]
        output: PathBuf,
        /// Also write the cameras here.
        #[arg(long)]
        cameras_out: Option<PathBuf>,
    },
    /// Render perspective views with exact truth (truth.json, init.json) from a procedural scene or
    /// an equirectangular panorama.
    Synth(SynthArgs),
    /// Export a Hugin project (.pto) for cameras.json; Hugin's `nona` renders it.
    Pto {
        cameras: PathBuf,
        images_dir: PathBuf,
        /// Panorama width in the project's p line.
        #[arg(long, default_value_t = 4096)]
        width: usize,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Measure how well cameras.json explains the photos: robust RMS of the exposure-compensated
    /// luminance difference over every overlap (works for any tool's cameras, e.g. OpenCV's).
    Residual {
        cameras: PathBuf,
        images_dir: PathBuf,
        /// Compare at this longer side (pixels) or less.
        #[arg(long, default_value_t = 1024)]
        max_side: usize,
    },
    /// Seam visibility of the mosaic, feather vs multi-band: mean luminance gradient on the seam
    /// lines minus elsewhere (exposure compensated as `render` does), multi-band with the optimal
    /// (default) and the nearest seams, each along its own seams; optionally saves the mosaics.
    Seams {
        cameras: PathBuf,
        images_dir: PathBuf,
        #[arg(long, default_value_t = 4096)]
        width: usize,
        /// Also write OUT_feather.png, OUT_multiband.png and OUT_multiband_nearest.png.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Judge a cameras.json again (as `align` does after the alignment, from the figures it
    /// wrote: pair_stats, σ, …; without the photos, so without the EXIF check): prints the
    /// verdict, and its JSON on stdout.
    Verdict {
        cameras: PathBuf,
        /// Exit with status 3 unless the verdict is "good".
        #[arg(long)]
        strict: bool,
    },
    /// Synthesise the procedural sample, stitch it and report the accuracy (the headless demo).
    Demo {
        /// Where the sample, cameras and mosaic go.
        #[arg(default_value = "out/demo")]
        outdir: PathBuf,
    },
}

#[derive(Args)]
pub struct SynthArgs {
    pub outdir: PathBuf,
    /// Equirectangular panorama to sample (default: the built-in procedural scene).
    #[arg(long)]
    pub equirect: Option<PathBuf>,
    /// Sample random cells at three scales instead of the smooth procedural scene: corners
    /// everywhere, for tests of the automatic placement.
    #[arg(long, conflicts_with = "equirect")]
    pub cells: bool,
    #[arg(long, default_value = "0:12")]
    pub grid: String,
    #[arg(long, default_value_t = 60.0)]
    pub hfov: f64,
    #[arg(long, default_value_t = 640)]
    pub width: usize,
    #[arg(long, default_value_t = 480)]
    pub height: usize,
    #[arg(long, default_value_t = 2.0)]
    pub init_rot_deg: f64,
    #[arg(long, default_value_t = 5.0)]
    pub init_f_pct: f64,
    #[arg(long, default_value_t = 0.0)]
    pub roll_jitter: f64,
    /// True radial distortion k1 of the lens (negative = barrel; as synth.py --radial).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub radial: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Per-image gain exp(σ N(0,1)).
    #[arg(long, default_value_t = 0.0)]
    pub gain_sigma: f64,
    /// Vignetting 1 − k ρ² (ρ = 1 at the corners).
    #[arg(long, default_value_t = 0.0)]
    pub vignette: f64,
    /// Gaussian noise σ, 8-bit levels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
}

#[derive(Args)]
pub struct InputArgs {
    /// Photos (files), or one directory holding the files cameras.json names.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Initial cameras (cameras.json, or a Hugin .pto project).
    #[arg(long, conflicts_with = "grid")]
    pub init: Option<PathBuf>,
    /// Capture grid "PITCH:COUNT[:YAW0[:STEP]],..." (rows in order; photos numbered row by row).
    /// Without --grid and --init the photos are placed from the photos alone, in any order.
    #[arg(long, requires = "hfov")]
    pub grid: Option<String>,
    /// Approximate horizontal field of view across the longer side, degrees (with --grid; alone,
    /// a hint for placing the photos by themselves, which otherwise read it from EXIF or find it).
    #[arg(long)]
    pub hfov: Option<f64>,
    /// The lens's projection: rectilinear (ordinary lenses), fisheye (= equidistant),
    /// equisolid, stereographic or orthographic; --hfov is then through it (a fisheye's may
    /// exceed 180°). With --init, replaces the file's lens. Default: the file's, else rectilinear.
    #[arg(long)]
    pub lens: Option<Lens>,
    /// A circular fisheye's image circle, outside which nothing is compared, matched or
    /// blended: auto (found from the photos' dark surround, the default), none, or
    /// CX,CY,RADIUS in pixels of the first photo. With --init, replaces the file's circle.
    #[arg(long, value_name = "auto|none|CX,CY,RADIUS")]
    pub circle: Option<CircleChoice>,
}

/// `--focal`: one focal length for all photos, or one each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FocalMode {
    Shared,
    PerPhoto,
}

#[derive(Args)]
pub struct AlignArgs {
    /// global (all rotations at once, the default) or local (pairwise homographies chained from
    /// the base image: the baseline the global method is compared with).
    #[arg(long, default_value_t = Method::Global)]
    pub method: Method,
    /// Pyramid levels (default: automatic).
    #[arg(long)]
    pub levels: Option<usize>,
    /// Maximum LM iterations per level.
    #[arg(long, default_value_t = D.max_iterations)]
    pub iterations: usize,
    /// Relative objective change that ends a level.
    #[arg(long, default_value_t = D.tolerance)]
    pub tolerance: f64,
    /// Band-pass fine σ (pixels per level).
    #[arg(long, default_value_t = BandPass::DEFAULT.sigma_fine)]
    pub sigma_fine: f32,
    /// Band-pass coarse σ (pixels per level).
    #[arg(long, default_value_t = BandPass::DEFAULT.sigma_coarse)]
    pub sigma_coarse: f32,
    /// How to refine f, cx, cy: joint, alternate (the seed's schedule) or fixed.
    #[arg(long, default_value_t = D.intrinsics)]
    pub intrinsics: IntrinsicsMode,
    /// Keep the focal length as given.
    #[arg(long)]
    pub fix_focal: bool,
    /// Also refine the principal point cx, cy (kept as given by default).
    #[arg(long)]
    pub refine_principal_point: bool,
    /// shared (one focal length, one camera) or per-photo (each photo's own, refined on the two
    /// finest levels: a zoom lens that moved between shots). Default: shared, or per-photo when
    /// the photos placed by themselves show one at another zoom.
    #[arg(long, value_enum)]
    pub focal: Option<FocalMode>,
    /// Sampling stride on the full-resolution level.
    #[arg(long, default_value_t = D.stride)]
    pub stride: usize,
    /// Try focal lengths over ±this fraction on the coarsest level and keep the best (e.g. 0.25
    /// when the field of view is only roughly known; 0 = off).
    #[arg(long, default_value_t = D.focal_sweep)]
    pub focal_sweep: f64,
    /// Don't estimate per-image gains and vignetting (compare raw luminance).
    #[arg(long)]
    pub no_photometric: bool,
    /// Estimate gains but no vignetting.
    #[arg(long)]
    pub no_vignetting: bool,
    /// Huber threshold in robust σ of the residuals (0 = plain least squares).
    #[arg(long, default_value_t = D.huber)]
    pub huber: f64,
    /// Radial distortion coefficients to refine: none, k1 or k1k2 (see docs/accuracy.md).
    #[arg(long, default_value_t = D.refine_distortion)]
    pub distortion: RadialTerms,
    /// Coarse pairwise search before the alignment (a wider basin; finds photos that do not
    /// belong): the largest initial rotation error per photo it covers, degrees, e.g. 10
    /// (0 = off, the default).
    #[arg(long, default_value_t = D.search_range_deg)]
    pub search_range: f64,
    /// Trust radius: no optimisation step turns a photo by more than this many degrees, or the
    /// search range when that is larger (more damping instead; 0 = no limit).
    #[arg(long, default_value_t = D.max_step_deg)]
    pub max_step: f64,
    /// How uncertain the field of view is: the coarse search tries focal lengths from f/(1+R)
    /// to f·(1+R) (0.35 covers ±25 %; 0 = trust it).
    #[arg(long, default_value_t = D.fov_uncertainty)]
    pub fov_uncertain: f64,
    /// The image that defines the world frame.
    #[arg(long, default_value_t = D.base_image)]
    pub base: usize,
    /// Exit with status 3 unless the verdict on the cameras is "good" (the outputs are written
    /// either way; see docs/cli.md).
    #[arg(long)]
    pub strict: bool,
    /// Align on copies whose longer side is at most this many pixels (area-reduced), or `full`
    /// for the files' own pixels; cameras.json is in the photos' own pixels either way.
    #[arg(long, default_value_t = WorkingSize::default())]
    pub align_max_side: WorkingSize,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print every iteration.
    #[arg(long, short)]
    pub verbose: bool,
}

impl AlignArgs {
    /// The command line's defaults (one source of truth for `demo`).
    pub fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: AlignArgs,
        }
        Only::parse_from(["spheremosaic"]).a
    }

    /// The core's options for these arguments (validated by the core when the alignment starts).
    pub fn options(&self) -> AlignOptions {
        AlignOptions {
            levels: self.levels,
            max_iterations: self.iterations,
            tolerance: self.tolerance,
            band_pass: BandPass {
                sigma_fine: self.sigma_fine,
                sigma_coarse: self.sigma_coarse,
            },
            intrinsics: self.intrinsics,
            refine_focal: !self.fix_focal,
            refine_principal_point: self.refine_principal_point,
            stride: self.stride,
            base_image: self.base,
            focal_sweep: self.focal_sweep,
            photometric: !self.no_photometric,
            vignetting: !self.no_vignetting,
            huber: self.huber,
            refine_distortion: self.distortion,
            search_range_deg: self.search_range,
            fov_uncertainty: self.fov_uncertain,
            max_step_deg: self.max_step,
            per_photo_focal: self.focal == Some(FocalMode::PerPhoto),
            ..AlignOptions::DEFAULT
        }
    }
}

#[derive(Args)]
pub struct RenderArgs {
    /// Output width in pixels (cube map: the face size is width / 4). By default the photos'
    /// own detail: the full sphere 2π f wide (a multiple of 16), the JPEG cropped to the covered
    /// area.
    #[arg(long)]
    pub width: Option<usize>,
    /// equirect, cylindrical or cubemap (six faces NAME_front.png … next to the output).
    #[arg(long, default_value = "equirect")]
    pub projection: String,
    /// multiband (Burt–Adelson, the default; beyond 8192×4096 blended band by band) or feather (fast).
    #[arg(long)]
    pub blend: Option<Blend>,
    /// Where multi-band blending switches photos: optimal (routed where the photos agree, around
    /// moving things) or nearest (each pixel from the photo whose centre is nearest).
    #[arg(long, default_value = "optimal")]
    pub seams: Seams,
    /// Level the horizon automatically (up from the photos' x axes).
    #[arg(long)]
    pub level: bool,
    /// Turn the output: yaw (right), pitch (up), roll, degrees; applied after --level.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub yaw: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub pitch: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub roll: f64,
    /// Keep the photos' own exposure and colour (by default gains per channel and the
    /// vignetting the alignment estimated are compensated).
    #[arg(long)]
    pub no_exposure: bool,
    /// Mosaic width at the photos' own scale (2π f: one mosaic pixel per photo pixel at the
    /// centre), instead of --width (the default when --width is not given).
    #[arg(long)]
    pub native_scale: bool,
    /// Render only this window X,Y,W,H of the mosaic (feather blend), e.g. a 100 % crop.
    #[arg(long)]
    pub region: Option<String>,
    /// Render only a SIZE×SIZE window centred between photos I and J (0-based), where their seam
    /// runs: I,J[,SIZE] (SIZE default 600; feather blend).
    #[arg(long)]
    pub seam: Option<String>,
    /// No progress bar: `render -q`, or `stitch -q` (the flag is the command's, see [`Cmd`]).
    #[arg(skip)]
    pub quiet: bool,
    /// The time of each stage of the render: `render -v`, or `stitch -v`.
    #[arg(skip)]
    pub verbose: bool,
}

impl RenderArgs {
    /// The command line's defaults.
    pub fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            r: RenderArgs,
        }
        Only::parse_from(["spheremosaic"]).r
    }

    /// Whether the output is a cube map (six faces rendered from the equirectangular mosaic).
    pub fn cube(&self) -> bool {
        self.projection == "cubemap"
    }

    /// Checks, before any work, the output path and format and the width (a whole mosaic's bound
    /// unless a window of it is asked for).
    pub fn check(&self, output: &std::path::Path) -> Result<()> {
        spheremosaic::pipeline::codec::check_output(output, true)?;
        if self.cube() {
            for face in cube_face_paths(output) {
                spheremosaic::pipeline::codec::check_output(&face, true)?;
            }
        }
        if self.cube() && (self.region.is_some() || self.seam.is_some()) {
            return Err(Error::BadOption(
                "--region / --seam crop the equirectangular or cylindrical mosaic, not a cube map"
                    .into(),
            ));
        }
        let windowed = self.region.is_some() || self.seam.is_some();
        if let (false, Some(w)) = (self.native_scale, self.width) {
            spheremosaic::output::RenderOptions::check_width(w, windowed)?;
        }
        let [yaw, pitch, roll] = [self.yaw, self.pitch, self.roll];
        if !(yaw.is_finite() && pitch.is_finite() && roll.is_finite()) {
            return Err(Error::BadOption(format!(
                "--yaw {yaw} --pitch {pitch} --roll {roll}: the output turn must be finite degrees"
            )));
        }
        self.settings().map(|_| ())
    }

    /// The pipeline's render settings for these arguments.
    pub fn settings(&self) -> Result<RenderSettings> {
        let projection = if self.cube() {
            spheremosaic::output::projection::Projection::Equirectangular
        } else {
            self.projection.parse()?
        };
        Ok(RenderSettings {
            width: match (self.native_scale, self.width) {
                (false, Some(w)) => OutputWidth::Pixels(w),
                _ => OutputWidth::Native,
            },
            projection,
            blend: self.blend,
            seams: self.seams,
            exposure: !self.no_exposure,
            level: self.level,
            turn_deg: [self.yaw, self.pitch, self.roll],
        })
    }
}

/// The six files a cube map is written to: `STEM_FACE.EXT` beside `output`.
pub fn cube_face_paths(output: &std::path::Path) -> Vec<std::path::PathBuf> {
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cube".into());
    let ext = output
        .extension()
        .map(|x| x.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_else(|| "png".into());
    spheremosaic::output::FACE_NAMES
        .iter()
        .map(|name| output.with_file_name(format!("{stem}_{name}.{ext}")))
        .collect()
}

/// Comma-separated whole numbers of `--region` / `--seam`.
pub fn numbers(s: &str, what: &str) -> Result<Vec<usize>> {
    s.split(',')
        .map(|v| v.trim().parse::<usize>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|_| {
            Error::BadOption(format!(
                "{what} '{s}': expected whole numbers separated by commas"
            ))
        })
}
