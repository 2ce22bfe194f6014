//! `spheremosaic`: the native command line over the core library.
// The CLI is native only; for wasm32 (e.g. `cargo test --target wasm32-unknown-unknown`) the bin is empty.
#![cfg_attr(target_arch = "wasm32", no_main)]
#![cfg(not(target_arch = "wasm32"))]

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;

use spheremosaic::align::{AlignOptions, Aligner, IntrinsicsMode};
use spheremosaic::cameras::{CameraEntry, CameraSet};
use spheremosaic::formats::xmp;
use spheremosaic::geometry::camera::Intrinsics;
use spheremosaic::graph::adjacency::Grid;
use spheremosaic::graph::loops;
use spheremosaic::imaging::image::RgbaImage;
use spheremosaic::imaging::pyramid::BandPass;
use spheremosaic::init::local::{align_local, LocalOptions};
use spheremosaic::output::blend::{render_blended, Blend};
use spheremosaic::output::cubemap;
use spheremosaic::output::render::{Projection, RenderOptions};
use spheremosaic::synth::{synth_set, EquirectScene, ProceduralScene, Scene, SynthOptions};
use spheremosaic::{Error, Result};

#[derive(Parser)]
#[command(
    name = "spheremosaic",
    version,
    about = "360° panorama stitcher: global dense correlation with quaternions"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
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
    Synth {
        outdir: PathBuf,
        /// Equirectangular panorama to sample (default: the built-in procedural scene).
        #[arg(long)]
        equirect: Option<PathBuf>,
        #[arg(long, default_value = "0:12")]
        grid: String,
        #[arg(long, default_value_t = 60.0)]
        hfov: f64,
        #[arg(long, default_value_t = 640)]
        width: usize,
        #[arg(long, default_value_t = 480)]
        height: usize,
        #[arg(long, default_value_t = 2.0)]
        init_rot_deg: f64,
        #[arg(long, default_value_t = 5.0)]
        init_f_pct: f64,
        #[arg(long, default_value_t = 0.0)]
        roll_jitter: f64,
        /// True radial distortion k1 of the lens (negative = barrel; as synth.py --radial).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        radial: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Per-image gain exp(σ N(0,1)).
        #[arg(long, default_value_t = 0.0)]
        gain_sigma: f64,
        /// Vignetting 1 − k ρ² (ρ = 1 at the corners).
        #[arg(long, default_value_t = 0.0)]
        vignette: f64,
        /// Gaussian noise σ, 8-bit levels.
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
    },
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
    /// lines minus elsewhere (exposure compensated as `render` does); optionally saves both.
    Seams {
        cameras: PathBuf,
        images_dir: PathBuf,
        #[arg(long, default_value_t = 4096)]
        width: usize,
        /// Also write OUT_feather.png and OUT_multiband.png.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Synthesise the procedural sample, stitch it and report the accuracy (the headless demo).
    Demo {
        /// Where the sample, cameras and mosaic go.
        #[arg(default_value = "out/demo")]
        outdir: PathBuf,
    },
}

#[derive(Args)]
struct InputArgs {
    /// Photos (files), or one directory holding the files cameras.json names.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Initial cameras (cameras.json, or a Hugin .pto project).
    #[arg(long, conflicts_with = "grid")]
    init: Option<PathBuf>,
    /// Capture grid "PITCH:COUNT[:YAW0],..." (rows in order; photos numbered row by row).
    #[arg(long, requires = "hfov")]
    grid: Option<String>,
    /// Approximate horizontal field of view, degrees (with --grid).
    #[arg(long)]
    hfov: Option<f64>,
}

#[derive(Args)]
struct AlignArgs {
    /// global (all rotations at once, the default) or local (pairwise homographies chained from
    /// the base image: the baseline the global method is compared with).
    #[arg(long, default_value = "global")]
    method: String,
    /// Pyramid levels (default: automatic).
    #[arg(long)]
    levels: Option<usize>,
    /// Maximum LM iterations per level.
    #[arg(long, default_value_t = 30)]
    iterations: usize,
    /// Relative objective change that ends a level.
    #[arg(long, default_value_t = 1e-5)]
    tolerance: f64,
    /// Band-pass fine σ (pixels per level).
    #[arg(long, default_value_t = 0.5)]
    sigma_fine: f32,
    /// Band-pass coarse σ (pixels per level).
    #[arg(long, default_value_t = 4.0)]
    sigma_coarse: f32,
    /// How to refine f, cx, cy: joint, alternate (the seed's schedule) or fixed.
    #[arg(long, default_value = "joint")]
    intrinsics: String,
    /// Keep the focal length as given.
    #[arg(long)]
    fix_focal: bool,
    /// Also refine the principal point cx, cy (kept as given by default).
    #[arg(long)]
    refine_principal_point: bool,
    /// shared (one focal length, one camera: the default) or per-photo (each photo's own, refined
    /// on the two finest levels: a zoom lens that moved between shots).
    #[arg(long, default_value = "shared")]
    focal: String,
    /// Sampling stride on the full-resolution level.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Try focal lengths over ±this fraction on the coarsest level and keep the best (e.g. 0.25
    /// when the field of view is only roughly known; 0 = off).
    #[arg(long, default_value_t = 0.0)]
    focal_sweep: f64,
    /// Don't estimate per-image gains and vignetting (compare raw luminance).
    #[arg(long)]
    no_photometric: bool,
    /// Estimate gains but no vignetting.
    #[arg(long)]
    no_vignetting: bool,
    /// Huber threshold in robust σ of the residuals (0 = plain least squares).
    #[arg(long, default_value_t = 1.345)]
    huber: f64,
    /// Radial distortion coefficients to refine: none, k1 or k1k2 (see the README).
    #[arg(long, default_value = "k1")]
    distortion: String,
    /// Coarse pairwise search before the alignment (a wider basin; finds photos that do not
    /// belong): the largest initial rotation error per photo it covers, degrees, e.g. 10
    /// (0 = off, the default).
    #[arg(long, default_value_t = 0.0)]
    search_range: f64,
    /// Trust radius: no optimisation step turns a photo by more than this many degrees, or the
    /// search range when that is larger (more damping instead; 0 = no limit).
    #[arg(long, default_value_t = 3.0)]
    max_step: f64,
    /// How uncertain the field of view is: the coarse search tries focal lengths from f/(1+R)
    /// to f·(1+R) (0.35 covers ±25 %; 0 = trust it).
    #[arg(long, default_value_t = 0.35)]
    fov_uncertain: f64,
    /// The image that defines the world frame.
    #[arg(long, default_value_t = 0)]
    base: usize,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print every iteration.
    #[arg(long, short)]
    verbose: bool,
}

impl AlignArgs {
    /// The command line's defaults (one source of truth for `demo`).
    fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: AlignArgs,
        }
        Only::parse_from(["spheremosaic"]).a
    }
}

#[derive(Args)]
struct RenderArgs {
    /// Output width in pixels (cube map: the face size is width / 4).
    #[arg(long, default_value_t = 4096)]
    width: usize,
    /// equirect, cylindrical or cubemap (six faces NAME_front.png … next to the output).
    #[arg(long, default_value = "equirect")]
    projection: String,
    /// multiband (Burt–Adelson, default while the output fits) or feather (fast, any size).
    #[arg(long)]
    blend: Option<String>,
    /// Level the horizon automatically (up from the photos' x axes).
    #[arg(long)]
    level: bool,
    /// Turn the output: yaw (right), pitch (up), roll, degrees; applied after --level.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    yaw: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pitch: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    roll: f64,
    /// Keep the photos' own exposure and colour (by default gains per channel and the
    /// vignetting the alignment estimated are compensated).
    #[arg(long)]
    no_exposure: bool,
    /// Mosaic width at the photos' own scale (2π f: one mosaic pixel per photo pixel at the
    /// centre), instead of --width; for 100 % crops with --region or --seam.
    #[arg(long)]
    native_scale: bool,
    /// Render only this window X,Y,W,H of the mosaic (feather blend), e.g. a 100 % crop.
    #[arg(long)]
    region: Option<String>,
    /// Render only a SIZE×SIZE window centred between photos I and J (0-based), where their seam
    /// runs: I,J[,SIZE] (SIZE default 600; feather blend).
    #[arg(long)]
    seam: Option<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Align {
            input,
            align,
            output,
        } => {
            let (images, init) = load_input(&input)?;
            let cams = align_images(&images, &init, &align)?;
            write_text(&output, &cams.to_json_string())?;
            eprintln!("wrote {}", output.display());
            Ok(())
        }
        Cmd::Render {
            cameras,
            images_dir,
            render: r,
            output,
        } => {
            let cams = read_cameras(&cameras)?;
            let images = load_named(&cams, &images_dir)?;
            render_to(&images, &cams, &r, &output)
        }
        Cmd::Stitch {
            input,
            align,
            render: r,
            output,
            cameras_out,
        } => {
            let (images, init) = load_input(&input)?;
            let cams = align_images(&images, &init, &align)?;
            if let Some(p) = cameras_out {
                write_text(&p, &cams.to_json_string())?;
            }
            render_to(&images, &cams, &r, &output)
        }
        Cmd::Seams {
            cameras,
            images_dir,
            width,
            save,
        } => {
            let mut cams = read_cameras(&cameras)?;
            let images = load_named(&cams, &images_dir)?;
            if cams.vignetting().is_some() {
                cams = spheremosaic::photometric::estimate_colour(&images, &cams)?;
            }
            let opts = RenderOptions {
                width,
                projection: Projection::Equirectangular,
            };
            let (_, _, labels) = spheremosaic::output::blend::seam_labels(&images, &cams, &opts)?;
            let mut out = serde_json::Map::new();
            for (name, b) in [("feather", Blend::Feather), ("multiband", Blend::MultiBand)] {
                let pano = render_blended(&images, &cams, &opts, b)?;
                let v = spheremosaic::output::quality::seam_visibility(&pano, &labels)?;
                out.insert(name.into(), serde_json::to_value(&v).unwrap_or_default());
                if let Some(p) = &save {
                    let stem = p.to_string_lossy();
                    save_image(&pano, Path::new(&format!("{stem}_{name}.png")))?;
                }
            }
            println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
            Ok(())
        }
        Cmd::Residual {
            cameras,
            images_dir,
            max_side,
        } => {
            let cams = read_cameras(&cameras)?;
            let images = load_named(&cams, &images_dir)?;
            let r = spheremosaic::output::quality::overlap_residual(&images, &cams, max_side)?;
            println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            Ok(())
        }
        Cmd::Synth {
            outdir,
            equirect,
            grid,
            hfov,
            width,
            height,
            init_rot_deg,
            init_f_pct,
            roll_jitter,
            radial,
            seed,
            gain_sigma,
            vignette,
            noise,
        } => {
            let o = SynthOptions {
                width,
                height,
                hfov_deg: hfov,
                roll_jitter_deg: roll_jitter,
                init_rot_deg,
                init_f_pct,
                supersample: 2,
                seed,
                gain_sigma,
                vignette,
                noise,
                radial_k1: radial,
                ..Default::default()
            };
            let grid = Grid::parse(&grid)?;
            let scene: Box<dyn Scene> = match equirect {
                Some(p) => Box::new(EquirectScene {
                    image: load_image(&p)?,
                }),
                None => Box::new(ProceduralScene { seed }),
            };
            write_synth(scene.as_ref(), &grid, &o, &outdir)?;
            Ok(())
        }
        Cmd::Pto {
            cameras,
            images_dir,
            width,
            output,
        } => {
            let cams = read_cameras(&cameras)?;
            let text =
                spheremosaic::formats::pto::to_pto(&cams, width, &images_dir.to_string_lossy())?;
            write_text(&output, &text)?;
            eprintln!("wrote {}", output.display());
            Ok(())
        }
        Cmd::Demo { outdir } => demo(&outdir),
    }
}

fn write_synth(
    scene: &dyn Scene,
    grid: &Grid,
    o: &SynthOptions,
    outdir: &Path,
) -> Result<spheremosaic::synth::SynthSet> {
    let set = synth_set(scene, grid, o)?;
    std::fs::create_dir_all(outdir).map_err(|e| Error::io(outdir, e))?;
    for (img, e) in set.images.iter().zip(&set.truth.images) {
        save_image(img, &outdir.join(&e.name))?;
    }
    write_text(&outdir.join("truth.json"), &set.truth.to_json_string())?;
    write_text(&outdir.join("init.json"), &set.init.to_json_string())?;
    eprintln!(
        "{} images, {} adjacent pairs, f = {:.2} → {}",
        set.images.len(),
        set.truth.adjacency.as_ref().map_or(0, |a| a.len()),
        set.truth.intrinsics.f,
        outdir.display()
    );
    Ok(set)
}

fn demo(outdir: &Path) -> Result<()> {
    let grid = Grid::parse("-30:8,0:12,30:8")?;
    let o = SynthOptions {
        width: 640,
        height: 480,
        hfov_deg: 60.0,
        roll_jitter_deg: 2.0,
        seed: 1,
        ..Default::default()
    };
    eprintln!("synthesising the procedural sample (28 × 640×480, init off by 2° and 5 %) …");
    let set = write_synth(
        &ProceduralScene { seed: 1 },
        &grid,
        &o,
        &outdir.join("sample"),
    )?;
    let t = Instant::now();
    let args = AlignArgs::defaults();
    let cams = align_images(&set.images, &set.init, &args)?;
    let secs = t.elapsed().as_secs_f64();
    let (init_rms, _) = spheremosaic::synth::pairwise_rotation_error_deg(
        &set.init.rotations(),
        &set.truth.rotations(),
    );
    let (rms, max) =
        spheremosaic::synth::pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    let f_err = 100.0 * (cams.intrinsics.f / set.truth.intrinsics.f - 1.0);
    write_text(&outdir.join("cameras.json"), &cams.to_json_string())?;
    render_to(
        &set.images,
        &cams,
        &RenderArgs::defaults(),
        &outdir.join("mosaic.jpg"),
    )?;
    println!(
        "aligned 28 photos in {secs:.2} s: rotation RMS over all pairs {init_rms:.3}° → {rms:.4}° (max {max:.4}°), focal error {f_err:+.4} %"
    );
    println!("mosaic: {}", outdir.join("mosaic.jpg").display());
    Ok(())
}

fn align_images(images: &[RgbaImage], init: &CameraSet, a: &AlignArgs) -> Result<CameraSet> {
    if !(a.tolerance.is_finite() && a.tolerance > 0.0) {
        return Err(Error::BadOption(
            "--tolerance must be a positive number".into(),
        ));
    }
    if !(a.sigma_fine > 0.0 && a.sigma_coarse > a.sigma_fine) {
        return Err(Error::BadOption(
            "band-pass needs 0 < --sigma-fine < --sigma-coarse".into(),
        ));
    }
    let band_pass = BandPass {
        sigma_fine: a.sigma_fine,
        sigma_coarse: a.sigma_coarse,
    };
    let lumas: Vec<_> = images.iter().map(|i| i.luminance()).collect();
    let t = Instant::now();
    let (mut cams, relative) = match a.method.as_str() {
        "global" => {
            let cams = align_global(lumas, init, a, band_pass)?;
            let rel = loops::relative_from_absolute(
                &cams.rotations(),
                cams.adjacency.as_deref().unwrap_or(&[]),
            );
            (cams, rel)
        }
        "local" => {
            let opts = LocalOptions {
                levels: a.levels,
                max_iterations: a.iterations,
                tolerance: a.tolerance,
                band_pass,
                stride: a.stride,
                base_image: a.base,
                estimate_focal: !a.fix_focal,
                ..Default::default()
            };
            eprintln!("local method: registering every adjacent pair …");
            let r = align_local(lumas, init, &opts)?;
            (r.cameras, r.relative)
        }
        m => {
            return Err(Error::BadOption(format!(
                "--method {m}: use global or local"
            )))
        }
    };
    // Loop closure: the composed relative rotations around every independent cycle.
    let pairs = cams.adjacency.clone().unwrap_or_default();
    if let Some(first) = images.first() {
        let lc = loops::loop_closures(
            cams.images.len(),
            &pairs,
            &relative,
            a.base,
            &cams.intrinsics,
            first.width,
            first.height,
        );
        let (n_loops, max_deg, max_px) = loops::summary(&lc);
        cams.extra.insert("loops".into(), Value::from(n_loops));
        cams.extra
            .insert("loop_gap_deg_max".into(), Value::from(max_deg));
        cams.extra
            .insert("loop_gap_px_max".into(), Value::from(max_px));
        eprintln!(
            "{n_loops} independent loops, largest closure gap {max_deg:.2e}° ({max_px:.2e} px)"
        );
    }
    cams.extra
        .insert("wall_s".into(), Value::from(t.elapsed().as_secs_f64()));
    let flagged = |key: &str| -> Vec<&str> {
        cams.images
            .iter()
            .filter(|e| e.extra.get(key) == Some(&Value::Bool(true)))
            .map(|e| e.name.as_str())
            .collect()
    };
    let unreachable = flagged("unreachable");
    let weak: Vec<&str> = flagged("weakly_constrained")
        .into_iter()
        .filter(|n| !unreachable.contains(n))
        .collect();
    if !weak.is_empty() {
        eprintln!(
            "note: weakly constrained (little texture in the overlaps): {}",
            weak.join(", ")
        );
    }
    if let Some(failed) = cams
        .extra
        .get("failed_pairs")
        .and_then(Value::as_array)
        .filter(|f| !f.is_empty())
    {
        eprintln!(
            "note: {} pairs could not be registered and were left out",
            failed.len()
        );
    }
    if !unreachable.is_empty() {
        eprintln!(
            "note: no registered pair reaches {}; they keep their initial rotation",
            unreachable.join(", ")
        );
    }
    eprintln!(
        "aligned {} images in {:.2} s ({} method), f = {:.2}",
        cams.images.len(),
        t.elapsed().as_secs_f64(),
        a.method,
        cams.intrinsics.f
    );
    Ok(cams)
}

fn align_global(
    lumas: Vec<spheremosaic::imaging::image::Plane>,
    init: &CameraSet,
    a: &AlignArgs,
    band_pass: BandPass,
) -> Result<CameraSet> {
    let per_photo_focal = match a.focal.as_str() {
        "shared" => false,
        "per-photo" => true,
        other => {
            return Err(Error::BadOption(format!(
                "focal '{other}': use shared or per-photo"
            )))
        }
    };
    let opts = AlignOptions {
        levels: a.levels,
        max_iterations: a.iterations,
        tolerance: a.tolerance,
        band_pass,
        intrinsics: a.intrinsics.parse::<IntrinsicsMode>()?,
        refine_focal: !a.fix_focal,
        refine_principal_point: a.refine_principal_point,
        stride: a.stride,
        base_image: a.base,
        focal_sweep: a.focal_sweep,
        photometric: !a.no_photometric,
        vignetting: !a.no_vignetting,
        huber: a.huber,
        refine_distortion: a.distortion.parse()?,
        search_range_deg: a.search_range,
        fov_uncertainty: a.fov_uncertain,
        max_step_deg: a.max_step,
        per_photo_focal,
        ..Default::default()
    };
    let mut al = Aligner::new(lumas, init, opts)?;
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let c = cancel.clone();
        // A second handler registration fails harmlessly (stitch after align in one process).
        let _ = ctrlc::set_handler(move || c.store(true, Ordering::SeqCst));
    }
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new_spinner()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    al.run(|p| {
        let line = format!(
            "level {}/{} iteration {} objective {:.4e} step {:.4}° f {:.2} μ {:.0e}{}",
            p.levels - p.level,
            p.levels,
            p.iteration,
            p.objective,
            p.step_deg,
            p.focal,
            p.damping,
            if p.accepted { "" } else { " (rejected)" }
        );
        if a.verbose {
            bar.suspend(|| eprintln!("{line}"));
        }
        bar.set_message(line);
        bar.tick();
        !cancel.load(Ordering::SeqCst)
    })?;
    bar.finish_and_clear();
    if let Some(c) = al.coarse_report() {
        eprintln!(
            "coarse search: {} pairs, {} with a clear match, {} consistent; f {:.2}; {:.2} s",
            c.pairs_searched, c.pairs_significant, c.pairs_consistent, c.focal, c.wall_s
        );
        let names: Vec<String> = al.image_stats().into_iter().map(|s| s.name).collect();
        let list = |v: &[usize]| {
            v.iter()
                .map(|&i| names[i].as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let r = &c.revisited;
        for (what, v) in [
            ("placed after all", &r.admitted),
            ("resected from a wrong minimum", &r.resected),
            (
                "weakly textured, placed against their aligned neighbours",
                &r.weak,
            ),
        ] {
            if !v.is_empty() {
                eprintln!("second pass: {what}: {}", list(v));
            }
        }
        if r.first_pass_kept {
            eprintln!(
                "second pass: it explained the photos less well; the first pass's cameras are kept"
            );
        }
    }
    let unplaced: Vec<String> = al
        .image_stats()
        .into_iter()
        .filter_map(|s| s.unplaced_reason.map(|why| format!("{} ({why})", s.name)))
        .collect();
    if !unplaced.is_empty() {
        eprintln!(
            "warning: {} photo(s) could not be placed and are left out of the mosaic: {}",
            unplaced.len(),
            unplaced.join("; ")
        );
    }
    let cams = al.cameras();
    if per_photo_focal {
        let f: Vec<String> = cams
            .images
            .iter()
            .enumerate()
            .map(|(i, e)| format!("{} {:.1}", e.name, cams.intrinsics_of(i).f))
            .collect();
        eprintln!("per-photo focal lengths: {}", f.join(", "));
    }
    Ok(cams)
}

/// The window `--region X,Y,W,H` or `--seam I,J[,SIZE]` asks for, if any.
fn crop_region(
    cams: &CameraSet,
    opts: &RenderOptions,
    r: &RenderArgs,
) -> Result<Option<[usize; 4]>> {
    let nums = |s: &str, what: &str| -> Result<Vec<usize>> {
        s.split(',')
            .map(|v| v.trim().parse::<usize>())
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|_| {
                Error::BadOption(format!(
                    "{what} '{s}': expected whole numbers separated by commas"
                ))
            })
    };
    let (fw, fh) = spheremosaic::output::render::output_size(cams, opts);
    if let Some(s) = &r.region {
        let v = nums(s, "--region")?;
        let [x, y, w, h] = v[..] else {
            return Err(Error::BadOption(format!(
                "--region '{s}': expected X,Y,W,H"
            )));
        };
        return Ok(Some([x, y, w, h]));
    }
    let Some(s) = &r.seam else { return Ok(None) };
    let v = nums(s, "--seam")?;
    let (i, j, size) = match v[..] {
        [i, j] => (i, j, 600),
        [i, j, n] => (i, j, n),
        _ => {
            return Err(Error::BadOption(format!(
                "--seam '{s}': expected I,J or I,J,SIZE"
            )))
        }
    };
    let n = cams.images.len();
    if i >= n || j >= n || i == j {
        return Err(Error::BadOption(format!(
            "--seam {i},{j}: photos are numbered 0 to {}",
            n - 1
        )));
    }
    if opts.projection != Projection::Equirectangular {
        return Err(Error::BadOption(
            "--seam needs the equirectangular projection".into(),
        ));
    }
    // The optical axes in the world frame (q is world → camera), halfway between the two photos.
    let axis = |k: usize| {
        spheremosaic::geometry::rotation::quat_to_mat(cams.images[k].q).transpose() * glam::DVec3::Z
    };
    let d = (axis(i) + axis(j)).normalize_or_zero();
    if d == glam::DVec3::ZERO {
        return Err(Error::BadOption(format!(
            "photos {i} and {j} look in opposite directions"
        )));
    }
    let lon = d.x.atan2(d.z);
    let lat = (-d.y).clamp(-1.0, 1.0).asin();
    let cx = (lon / std::f64::consts::TAU + 0.5) * fw as f64;
    let cy = (0.5 - lat / std::f64::consts::PI) * fh as f64;
    let (w, h) = (size.min(fw), size.min(fh));
    let x = (cx - w as f64 / 2.0).round().clamp(0.0, (fw - w) as f64) as usize;
    let y = (cy - h as f64 / 2.0).round().clamp(0.0, (fh - h) as f64) as usize;
    Ok(Some([x, y, w, h]))
}

fn render_to(images: &[RgbaImage], cams: &CameraSet, r: &RenderArgs, output: &Path) -> Result<()> {
    let mut cams = cams.clone();
    if r.no_exposure {
        cams.extra.remove("vignetting");
        for e in &mut cams.images {
            e.extra.remove("gain");
        }
    } else if cams.vignetting().is_some() {
        cams = spheremosaic::photometric::estimate_colour(images, &cams)?;
    }
    if r.level {
        let (levelled, tilt) = cubemap::level_horizon(&cams)?;
        eprintln!("levelled the horizon (tilt {:.2}°)", tilt.to_degrees());
        cams = levelled;
    }
    if r.yaw != 0.0 || r.pitch != 0.0 || r.roll != 0.0 {
        cams = cubemap::rotate_output(
            &cams,
            r.yaw.to_radians(),
            r.pitch.to_radians(),
            r.roll.to_radians(),
        );
    }
    let cube = r.projection == "cubemap";
    let projection = if cube {
        Projection::Equirectangular
    } else {
        r.projection.parse::<Projection>()?
    };
    let width = if r.native_scale {
        let f = cams.intrinsics.f;
        ((std::f64::consts::TAU * f / 2.0).round() as usize * 2).max(16)
    } else {
        r.width
    };
    let opts = RenderOptions { width, projection };
    if let Some(region) = crop_region(&cams, &opts, r)? {
        if cube {
            return Err(Error::BadOption(
                "--region / --seam crop the equirectangular or cylindrical mosaic, not a cube map"
                    .into(),
            ));
        }
        let t = Instant::now();
        let img = spheremosaic::output::render::render_region(images, &cams, &opts, region)?;
        save_image(&img, output)?;
        let [x, y, w, h] = region;
        eprintln!(
            "wrote {} ({w}×{h} at ({x}, {y}) of a {}-pixel-wide mosaic, feather) in {:.2} s",
            output.display(),
            opts.width,
            t.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let blend = match &r.blend {
        Some(b) => b.parse::<Blend>()?,
        None => {
            let (w, h) = spheremosaic::output::render::output_size(&cams, &opts);
            if w * h <= 1 << 25 {
                Blend::MultiBand
            } else {
                eprintln!("note: {w}×{h} is large; using feather blending (--blend multiband works up to 8192×4096)");
                Blend::Feather
            }
        }
    };
    let t = Instant::now();
    let pano = render_blended(images, &cams, &opts, blend)?;
    let ext = output
        .extension()
        .and_then(|x| x.to_str())
        .map(str::to_ascii_lowercase);
    if cube {
        let faces = cubemap::equirect_to_cubemap(&pano, (r.width / 4).max(8))?;
        let stem = output
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "cube".into());
        for (face, name) in faces.iter().zip(cubemap::FACE_NAMES) {
            let p =
                output.with_file_name(format!("{stem}_{name}.{}", ext.as_deref().unwrap_or("png")));
            save_image(face, &p)?;
        }
        eprintln!(
            "rendered six {0}×{0} cube faces in {1:.2} s → {stem}_*.png",
            r.width / 4,
            t.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    if projection == Projection::Equirectangular && matches!(ext.as_deref(), Some("jpg" | "jpeg")) {
        // 360° viewers and photo sites recognise the sphere from GPano XMP.
        xmp::write_equirect_jpeg(output, &pano, 0.0, 92)?;
    } else {
        save_image(&pano, output)?;
    }
    eprintln!(
        "rendered {}×{} ({blend:?}) in {:.2} s → {}",
        pano.width,
        pano.height,
        t.elapsed().as_secs_f64(),
        output.display()
    );
    Ok(())
}

impl RenderArgs {
    /// The command line's defaults.
    fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            r: RenderArgs,
        }
        Only::parse_from(["spheremosaic"]).r
    }
}

/// Loads the photos and the initial cameras from `--init` or `--grid` + `--hfov`.
fn load_input(a: &InputArgs) -> Result<(Vec<RgbaImage>, CameraSet)> {
    if let Some(init) = &a.init {
        let cams = read_cameras(init)?;
        let paths: Vec<PathBuf> = if a.images.len() == 1 && a.images[0].is_dir() {
            cams.images
                .iter()
                .map(|e| a.images[0].join(&e.name))
                .collect()
        } else {
            // Match files to cameras by name.
            cams.images
                .iter()
                .map(|e| {
                    a.images
                        .iter()
                        .find(|p| {
                            p.file_name()
                                .map(|n| n.to_string_lossy() == e.name.as_str())
                                .unwrap_or(false)
                        })
                        .cloned()
                        .ok_or_else(|| {
                            Error::InvalidCameras(format!(
                                "cameras.json names '{}' but no such image was given",
                                e.name
                            ))
                        })
                })
                .collect::<Result<_>>()?
        };
        let images = paths
            .iter()
            .map(|p| load_image(p))
            .collect::<Result<Vec<_>>>()?;
        return Ok((images, cams));
    }
    let (Some(grid), Some(hfov)) = (&a.grid, a.hfov) else {
        return Err(Error::BadOption(
            "give the initial cameras: --init cameras.json, or --grid \"0:12\" with --hfov DEG"
                .into(),
        ));
    };
    let paths: Vec<PathBuf> = if a.images.len() == 1 && a.images[0].is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&a.images[0])
            .map_err(|e| Error::io(&a.images[0], e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                matches!(
                    p.extension()
                        .and_then(|x| x.to_str())
                        .map(str::to_ascii_lowercase)
                        .as_deref(),
                    Some("png" | "jpg" | "jpeg")
                )
            })
            .collect();
        v.sort();
        v
    } else {
        a.images.clone()
    };
    let images = paths
        .iter()
        .map(|p| load_image(p))
        .collect::<Result<Vec<_>>>()?;
    let names: Vec<String> = paths
        .iter()
        .map(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        })
        .collect();
    let cams = cameras_from_grid(&Grid::parse(grid)?, hfov, &images, &names)?;
    Ok((images, cams))
}

/// Initial cameras for photos taken on a grid.
fn cameras_from_grid(
    grid: &Grid,
    hfov: f64,
    images: &[RgbaImage],
    names: &[String],
) -> Result<CameraSet> {
    if grid.count() != images.len() {
        return Err(Error::GridCount {
            grid: grid.count(),
            images: images.len(),
        });
    }
    let first = images.first().ok_or(Error::TooFewImages(0))?;
    let k = Intrinsics::from_long_side_fov(hfov, first.width, first.height)?;
    Ok(CameraSet {
        intrinsics: k,
        images: grid
            .rotations()
            .into_iter()
            .zip(images.iter().zip(names))
            .map(|(q, (img, name))| CameraEntry {
                name: name.clone(),
                width: img.width,
                height: img.height,
                q,
                extra: Default::default(),
            })
            .collect(),
        adjacency: None,
        extra: Default::default(),
    })
}

/// Reads cameras.json, or a Hugin project when the file ends in `.pto`.
fn read_cameras(p: &Path) -> Result<CameraSet> {
    let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
    if p.extension()
        .and_then(|x| x.to_str())
        .is_some_and(|x| x.eq_ignore_ascii_case("pto"))
    {
        return spheremosaic::formats::pto::from_pto(&text);
    }
    CameraSet::from_json_str(&text)
}

/// The photos `cams` names, from `dir`, in its order.
fn load_named(cams: &CameraSet, dir: &Path) -> Result<Vec<RgbaImage>> {
    cams.images
        .iter()
        .map(|e| load_image(&dir.join(&e.name)))
        .collect()
}

/// Decodes a PNG or JPEG, upright by its EXIF orientation (as a viewer shows it, so a portrait
/// shot from a phone is portrait here too).
fn load_image(p: &Path) -> Result<RgbaImage> {
    use image::ImageDecoder;
    let err = |e: image::ImageError| match e {
        image::ImageError::IoError(io) => Error::io(p, io),
        other => Error::io(p, format!("not a readable PNG or JPEG image ({other})")),
    };
    let mut decoder = image::ImageReader::open(p)
        .map_err(|e| Error::io(p, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(p, e))?
        .into_decoder()
        .map_err(err)?;
    let orientation = decoder
        .orientation()
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = image::DynamicImage::from_decoder(decoder).map_err(err)?;
    img.apply_orientation(orientation);
    let rgba = img.to_rgba8();
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    RgbaImage::from_raw(
        &name,
        rgba.width() as usize,
        rgba.height() as usize,
        rgba.into_raw(),
    )
}

fn save_image(img: &RgbaImage, p: &Path) -> Result<()> {
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let buf = image::RgbaImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .ok_or_else(|| Error::io(p, "internal: image buffer size mismatch"))?;
    let ext = p
        .extension()
        .and_then(|x| x.to_str())
        .map(str::to_ascii_lowercase);
    let res = match ext.as_deref() {
        Some("jpg" | "jpeg") => image::DynamicImage::ImageRgba8(buf).to_rgb8().save(p),
        Some("png") => buf.save(p),
        _ => {
            return Err(Error::BadOption(format!(
                "output '{}' must end in .png or .jpg",
                p.display()
            )))
        }
    };
    res.map_err(|e| Error::io(p, e))
}

fn write_text(p: &Path, text: &str) -> Result<()> {
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::write(p, text).map_err(|e| Error::io(p, e))
}
