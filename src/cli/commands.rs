//! One function per command: read the input, run the pipeline, write and print the result.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use spheremosaic::align::Progress;
use spheremosaic::cameras::CameraSet;
use spheremosaic::formats::pto::to_pto;
use spheremosaic::geometry::{ImageCircle, Lens};
use spheremosaic::graph::Grid;
use spheremosaic::imaging::{Plane, RgbaImage};
use spheremosaic::output::equirect_to_cubemap;
use spheremosaic::output::projection::{output_size, Projection, RenderOptions};
use spheremosaic::output::render_region;
use spheremosaic::output::{overlap_residual, seam_visibility};
use spheremosaic::output::{render_with_seams, Blend};
use spheremosaic::output::{seam_labels, seam_labels_with, Seams};
use spheremosaic::photometric::estimate_colour;
use spheremosaic::pipeline::codec::{
    check_output, load_image, save_image, write_file, write_gpano_jpeg,
};
use spheremosaic::pipeline::{
    self, cameras_from_photos, check_render_width, native_width, plan_render, render_covered_timed,
    seam_window, to_photo_pixels, to_working, FovHint, WorkingPhoto, WorkingSize,
};
use spheremosaic::synth::{
    pairwise_rotation_error_deg, synth_set, CellScene, EquirectScene, ProceduralScene, Scene,
    SynthOptions, SynthSet,
};
use spheremosaic::{Error, Result};

use crate::args::{cube_face_paths, numbers, AlignArgs, InputArgs, RenderArgs, SynthArgs};
use crate::input::{file_name, load_input, load_named, load_paths, read_cameras, Input, Start};
use crate::verdict;

/// `align`: photos and starting cameras → cameras.json; the exit code (see
/// [`verdict::exit_code`]).
pub fn align(input: &InputArgs, a: &AlignArgs, output: &Path) -> Result<u8> {
    a.options().validate()?;
    check_output(output, false)?;
    let mut inp = decode_input(input, a, false)?;
    let cams = align_images(&mut inp.photos, &inp.start, a, Some(input))?;
    write_text(output, &cams.to_json_string())?;
    eprintln!("wrote {}", output.display());
    Ok(verdict::exit_code(&cams, a.strict))
}

/// `render`: cameras.json and its photos → a mosaic.
pub fn render(cameras: &Path, dir: &Path, r: &RenderArgs, output: &Path) -> Result<()> {
    r.check(output)?;
    let cams = read_cameras(cameras)?;
    pipeline::check_renderable(&cams)?;
    let paths: Vec<_> = cams.images.iter().map(|e| dir.join(&e.name)).collect();
    let t = Instant::now();
    let images = read_photos(&paths, r.quiet)?;
    stage_time(r, "reading the photos", t.elapsed().as_secs_f64());
    render_to(&images, &images, &cams, r, output)
}

/// Prints how long a stage of the render took, with `-v`.
fn stage_time(r: &RenderArgs, what: &str, secs: f64) {
    if r.verbose {
        eprintln!("render: {what} {secs:.2} s");
    }
}

/// `stitch`: `align` then `render`; the exit code (see [`verdict::exit_code`]).
pub fn stitch(
    input: &InputArgs,
    a: &AlignArgs,
    r: &RenderArgs,
    output: &Path,
    cameras_out: Option<&Path>,
) -> Result<u8> {
    a.options().validate()?;
    r.check(output)?;
    if let Some(p) = cameras_out {
        check_output(p, false)?;
    }
    let Input {
        mut photos,
        paths,
        start,
    } = decode_input(input, a, true)?;
    let cams = align_images(&mut photos, &start, a, Some(input))?;
    if let Some(p) = cameras_out {
        write_text(p, &cams.to_json_string())?;
    }
    // The alignment's copies go; the exposure estimate keeps the small colour ones, and the
    // render reads the files again at full size.
    let colour: Vec<RgbaImage> = photos.into_iter().map(|p| p.colour).collect();
    let t = Instant::now();
    let images = read_photos(&paths, a.quiet)?;
    stage_time(r, "reading the photos", t.elapsed().as_secs_f64());
    render_to(&images, &colour, &cams, r, output)?;
    Ok(verdict::exit_code(&cams, a.strict))
}

/// The photos decoded one by one into their working copies (with the colour copies when
/// `keep_colour`, for a render), with a progress bar.
fn decode_input(input: &InputArgs, a: &AlignArgs, keep_colour: bool) -> Result<Input> {
    let bar = counter(a.quiet, "decoding");
    let inp = load_input(input, a.align_max_side, keep_colour, &mut |i, n, p| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(file_name(p));
    })?;
    bar.finish_and_clear();
    if let (WorkingSize::MaxSide(_), Some(p)) = (a.align_max_side, inp.photos.first()) {
        let (w, h) = p.working_dims();
        if (w, h) != (p.width, p.height) {
            eprintln!(
                "aligning on {w}×{h} working copies of the {}×{} photos (--align-max-side)",
                p.width, p.height
            );
        }
    }
    Ok(inp)
}

/// The photos at `paths` at full size, for the render, with a progress bar.
fn read_photos(paths: &[std::path::PathBuf], quiet: bool) -> Result<Vec<RgbaImage>> {
    let bar = counter(quiet, "reading for the render");
    let images = load_paths(paths, &mut |i, n, p| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(file_name(p));
    })?;
    bar.finish_and_clear();
    Ok(images)
}

/// A progress bar counting photos.
fn counter(quiet: bool, what: &str) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(&format!("{what} {{pos}}/{{len}} {{bar:30}} {{msg}}"))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// A spinner for a phase without steps (rendering, encoding), ticking on its own.
fn spinner(what: String, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(what);
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// `seams`: seam visibility of the feather and multi-band mosaics, each measured along its own
/// seams: `multiband` with the default (optimal) seams, `multiband_nearest` with the nearest ones,
/// `feather` along the nearest ones.
pub fn seams(cameras: &Path, dir: &Path, width: usize, save: Option<&Path>) -> Result<()> {
    // Both blends of the whole mosaic: multi-band's bound.
    if width > MULTIBAND_MAX_WIDTH {
        return Err(Error::BadOption(format!(
            "seams --width {width}: at most {MULTIBAND_MAX_WIDTH} (both blends are rendered whole)"
        )));
    }
    RenderOptions::check_width(width, false)?;
    let save_path = |name: &str| save.map(|p| format!("{}_{name}.png", p.to_string_lossy()));
    for name in ["feather", "multiband"] {
        if let Some(p) = save_path(name) {
            check_output(Path::new(&p), true)?;
        }
    }
    let mut cams = read_cameras(cameras)?;
    let images = load_named(&cams, dir)?;
    if cams.vignetting.is_some() {
        cams = estimate_colour(&images, &cams)?;
    }
    let opts = RenderOptions {
        width,
        projection: Projection::Equirectangular,
    };
    let (_, _, nearest) = seam_labels(&images, &cams, &opts)?;
    let (_, _, optimal) = seam_labels_with(&images, &cams, &opts, Seams::Optimal)?;
    let mut out = serde_json::Map::new();
    for (name, b, s, labels) in [
        ("feather", Blend::Feather, Seams::Nearest, &nearest),
        ("multiband", Blend::MultiBand, Seams::Optimal, &optimal),
        (
            "multiband_nearest",
            Blend::MultiBand,
            Seams::Nearest,
            &nearest,
        ),
    ] {
        let pano = render_with_seams(&images, &cams, &opts, b, s)?;
        let v = seam_visibility(&pano, labels)?;
        out.insert(name.into(), serde_json::to_value(&v).unwrap_or_default());
        if let Some(p) = save_path(name) {
            save_image(&pano, Path::new(&p))?;
        }
    }
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    Ok(())
}

/// `residual`: how well any camera set explains its photos.
pub fn residual(cameras: &Path, dir: &Path, max_side: usize) -> Result<()> {
    let cams = read_cameras(cameras)?;
    let images = load_named(&cams, dir)?;
    let r = overlap_residual(&images, &cams, max_side)?;
    println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
    Ok(())
}

/// `verdict`: judges cameras.json again from the figures it carries; the exit code (see
/// [`verdict::exit_code`]).
pub fn verdict(cameras: &Path, strict: bool) -> Result<u8> {
    let cams = pipeline::with_verdict(read_cameras(cameras)?, &pipeline::Evidence::default());
    if let Some(v) = &cams.report.verdict {
        for line in pipeline::verdict::verdict_lines(v) {
            eprintln!("{line}");
        }
    }
    let json: serde_json::Value =
        serde_json::from_str(&cams.to_json_string()).map_err(|e| Error::Json(e.to_string()))?;
    println!(
        "{}",
        serde_json::to_string_pretty(&json["verdict"]).unwrap_or_default()
    );
    Ok(verdict::exit_code(&cams, strict))
}

/// The widest mosaic `seams` renders (multi-band, whole).
const MULTIBAND_MAX_WIDTH: usize = 8192;

/// `synth`: a synthetic capture with exact truth.
pub fn synth(a: &SynthArgs) -> Result<()> {
    let o = SynthOptions {
        width: a.width,
        height: a.height,
        hfov_deg: a.hfov,
        roll_jitter_deg: a.roll_jitter,
        init_rot_deg: a.init_rot_deg,
        init_f_pct: a.init_f_pct,
        supersample: 2,
        seed: a.seed,
        gain_sigma: a.gain_sigma,
        vignette: a.vignette,
        noise: a.noise,
        radial_k1: a.radial,
        ..Default::default()
    };
    let grid = Grid::parse(&a.grid)?;
    o.validate(grid.count())?;
    check_synth_folder(&a.outdir)?;
    let scene: Box<dyn Scene> = match &a.equirect {
        Some(p) => Box::new(EquirectScene {
            image: load_image(p)?,
        }),
        None if a.cells => Box::new(CellScene { seed: a.seed }),
        None => Box::new(ProceduralScene { seed: a.seed }),
    };
    write_synth(scene.as_ref(), &grid, &o, &a.outdir)?;
    Ok(())
}

/// `pto`: a Hugin project for cameras.json.
pub fn pto(cameras: &Path, dir: &Path, width: usize, output: &Path) -> Result<()> {
    RenderOptions::check_width(width, true)?;
    check_output(output, false)?;
    let cams = read_cameras(cameras)?;
    let text = to_pto(&cams, width, &dir.to_string_lossy())?;
    write_text(output, &text)?;
    eprintln!("wrote {}", output.display());
    Ok(())
}

/// Checks, before any work, that a synthetic set can be written into `outdir`: a folder (or a
/// new path), where its files can be created.
fn check_synth_folder(outdir: &Path) -> Result<()> {
    if outdir.exists() && !outdir.is_dir() {
        return Err(Error::write(
            outdir,
            "it is a file, not a folder; give a folder for the photos (a new one is made)",
        ));
    }
    check_output(&outdir.join("truth.json"), false)
}

fn write_synth(
    scene: &dyn Scene,
    grid: &Grid,
    o: &SynthOptions,
    outdir: &Path,
) -> Result<SynthSet> {
    let set = synth_set(scene, grid, o)?;
    std::fs::create_dir_all(outdir).map_err(|e| Error::write(outdir, e))?;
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

/// `demo`: the procedural sample synthesised, stitched and scored.
pub fn demo(outdir: &Path) -> Result<()> {
    let grid = Grid::parse("-30:8,0:12,30:8")?;
    let o = SynthOptions {
        width: 640,
        height: 480,
        hfov_deg: 60.0,
        roll_jitter_deg: 2.0,
        seed: 1,
        ..Default::default()
    };
    check_synth_folder(outdir)?;
    check_synth_folder(&outdir.join("sample"))?;
    check_output(&outdir.join("cameras.json"), false)?;
    check_output(&outdir.join("mosaic.jpg"), true)?;
    eprintln!("synthesising the procedural sample (28 × 640×480, init off by 2° and 5 %) …");
    let set = write_synth(
        &ProceduralScene { seed: 1 },
        &grid,
        &o,
        &outdir.join("sample"),
    )?;
    let t = Instant::now();
    let start = Start::Cameras(Box::new(set.init.clone()));
    let a = AlignArgs::defaults();
    let mut photos: Vec<WorkingPhoto> = set
        .images
        .iter()
        .map(|i| WorkingPhoto::luminance_only(i.clone(), a.align_max_side))
        .collect();
    let cams = align_images(&mut photos, &start, &a, None)?;
    let secs = t.elapsed().as_secs_f64();
    let (init_rms, _) = pairwise_rotation_error_deg(&set.init.rotations(), &set.truth.rotations());
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &set.truth.rotations());
    let f_err = 100.0 * (cams.intrinsics.f / set.truth.intrinsics.f - 1.0);
    write_text(&outdir.join("cameras.json"), &cams.to_json_string())?;
    render_to(
        &set.images,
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

/// Aligns the working copies `photos` by the pipeline with a progress line (Ctrl-C cancels),
/// judges the cameras with the photos' EXIF (when `input` names their files) as evidence, then
/// prints the notes and the verdict; from the photos alone, places them first (on the working
/// copies). The cameras come back in the photos' own pixels. The photos' working luminance goes
/// to the aligner (held once, not twice: 24 × 1536×1152 planes are 170 MB); their sizes and
/// colour copies stay.
fn align_images(
    photos: &mut [WorkingPhoto],
    start: &Start,
    a: &AlignArgs,
    input: Option<&InputArgs>,
) -> Result<CameraSet> {
    let mut options = a.options();
    options.validate()?;
    let lumas: Vec<_> = photos.iter_mut().map(WorkingPhoto::take_luma).collect();
    let cancel = Cancellable::start();
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new_spinner()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    // A circular fisheye's circle: given, else the --init file's, else found in the photos.
    let choice = input.and_then(|i| i.circle);
    let scale = photos
        .first()
        .map_or(1.0, |p| p.working_dims().0 as f64 / p.width.max(1) as f64);
    let circle = |given: Option<ImageCircle>, lumas: &[Plane]| match (choice, given) {
        (None, Some(c)) => Some(c),
        (c, _) => pipeline::choose_circle(lumas, c.unwrap_or_default(), scale),
    };
    let mut lumas = lumas;
    let init = match start {
        Start::Cameras(c) => {
            let mut init = to_working(c, photos)?;
            init.intrinsics.circle = circle(init.intrinsics.circle, &lumas);
            init
        }
        Start::Photos { names, hint, lens } => {
            let hint = working_hint(hint, photos);
            let circle = circle(None, &lumas);
            if let Some(c) = &circle {
                pipeline::fill_surrounds_with(&mut lumas, c);
            }
            // An image circle is a circular fisheye's: the lens, unless one was chosen.
            let mut lens = *lens;
            if let (Some(c), true) = (&circle, lens.is_rectilinear()) {
                if input.is_some_and(|i| i.lens.is_none()) {
                    lens = Lens::Equidistant;
                    bar.suspend(|| {
                        eprintln!(
                            "the photos have an image circle (radius {:.0} px): a circular \
                             fisheye; placing them through --lens {lens} (give --lens to \
                             choose another)",
                            c.radius / scale
                        )
                    });
                }
            }
            let placed = cameras_from_photos(&lumas, names, &hint, lens, circle, |p| {
                bar.set_message(format!(
                    "placing the photos: {:?} {}/{}",
                    p.stage, p.done, p.total
                ));
                bar.tick();
                !cancel.requested()
            })?;
            let shown = to_photo_pixels(&placed, photos)?;
            bar.suspend(|| print_placement(&shown));
            // A photo at another zoom: its own focal length, unless the user chose one.
            pipeline::options_for_placed(&mut options, &placed, a.focal.is_some());
            placed
        }
    };
    if a.method == spheremosaic::cameras::Method::Local {
        eprintln!("local method: registering every adjacent pair …");
    }
    let mut clock = StageClock::new();
    let cams = pipeline::align(lumas, &init, a.method, &options, |p: &Progress| {
        clock.iteration(p);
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
        !cancel.requested()
    })?;
    bar.finish_and_clear();
    if a.verbose {
        clock.print();
    }
    let cams = to_photo_pixels(&cams, photos)?;
    let evidence = input.map_or_else(Default::default, |i| verdict::evidence(i, &cams));
    let cams = pipeline::with_verdict(cams, &evidence);
    for line in pipeline::notes(&cams) {
        eprintln!("{line}");
    }
    eprintln!(
        "aligned {} images in {:.2} s ({} method), f = {:.2}",
        cams.images.len(),
        cams.report.wall_s.unwrap_or(0.0),
        a.method,
        cams.intrinsics.f
    );
    Ok(cams)
}

/// The alignment's wall time per stage, as `-v` prints it: each level of each pass (the seconds
/// from the previous iteration's end to the last one's of the level; the first includes the
/// set-up — photometric model, pyramids — and any coarse search), then what follows the last
/// iteration (the pair checks, the confidence, the loop closure).
struct StageClock {
    last: Instant,
    /// `(pass, level shown as in the progress line, iterations, seconds)`, in order.
    stages: Vec<(u8, usize, usize, usize, f64)>,
}

impl StageClock {
    fn new() -> Self {
        Self {
            last: Instant::now(),
            stages: Vec::new(),
        }
    }

    fn iteration(&mut self, p: &Progress) {
        let now = Instant::now();
        let dt = now.duration_since(self.last).as_secs_f64();
        self.last = now;
        let shown = p.levels - p.level;
        match self.stages.last_mut() {
            Some(s) if s.0 == p.pass && s.1 == shown && p.iteration > s.3 => {
                s.3 = p.iteration;
                s.4 += dt;
            }
            _ => self.stages.push((p.pass, shown, p.levels, p.iteration, dt)),
        }
    }

    fn print(&self) {
        let mut parts: Vec<String> = self
            .stages
            .iter()
            .map(|&(pass, shown, levels, iters, secs)| {
                let pass = if pass > 1 {
                    format!(" (pass {pass})")
                } else {
                    String::new()
                };
                format!("level {shown}/{levels}{pass} {iters} it. {secs:.2} s")
            })
            .collect();
        parts.push(format!(
            "checks at the end {:.2} s",
            self.last.elapsed().as_secs_f64()
        ));
        eprintln!(
            "time per stage (the first with the set-up): {}",
            parts.join(", ")
        );
    }
}

/// Ctrl-C was pressed while a stage that stops at its next step ran ([`Cancellable`]).
static CANCEL: AtomicBool = AtomicBool::new(false);
/// Whether such a stage runs now (else Ctrl-C ends the process at once).
static POLLED: AtomicBool = AtomicBool::new(false);

/// A stage that Ctrl-C stops at its next step (the placement, the alignment), for as long as
/// this lives. Outside one — decoding, the render, the write — Ctrl-C ends the process at once,
/// with the same "cancelled" as the alignment's (outputs are written whole or not at all, see
/// [`write_file`]); a second Ctrl-C in a stage that has not yet stopped does too.
struct Cancellable;

impl Cancellable {
    fn start() -> Self {
        static HANDLER: std::sync::Once = std::sync::Once::new();
        HANDLER.call_once(|| {
            let _ = ctrlc::set_handler(|| {
                if POLLED.load(Ordering::SeqCst) && !CANCEL.swap(true, Ordering::SeqCst) {
                    return;
                }
                eprintln!("\nerror: {}", Error::Cancelled);
                std::process::exit(1);
            });
        });
        CANCEL.store(false, Ordering::SeqCst);
        POLLED.store(true, Ordering::SeqCst);
        Self
    }

    /// Whether Ctrl-C asked the stage to stop.
    fn requested(&self) -> bool {
        CANCEL.load(Ordering::SeqCst)
    }
}

impl Drop for Cancellable {
    fn drop(&mut self) {
        POLLED.store(false, Ordering::SeqCst);
    }
}

/// `hint` (in photo 0's own pixels) in its working copy's pixels.
fn working_hint(hint: &FovHint, photos: &[WorkingPhoto]) -> FovHint {
    match (hint, photos.first()) {
        (FovHint::Exif { focal_px, source }, Some(p)) => FovHint::Exif {
            focal_px: focal_px * p.working_dims().0 as f64 / p.width.max(1) as f64,
            source: source.clone(),
        },
        _ => hint.clone(),
    }
}

/// What placing the photos by themselves found and left out.
fn print_placement(cams: &CameraSet) {
    let n = cams.images.len();
    let placed = cams.images.iter().filter(|e| e.is_placed()).count();
    if let Some(p) = &cams.report.placement {
        eprintln!(
            "placed {placed} of {n} photos from the photos alone in {:.2} s: focal length {:.1} px \
             (horizontal field of view {:.1}°, {}), {} overlapping pairs",
            p.wall_s,
            p.focal,
            cams.intrinsics.hfov_deg(cams.images[0].width.max(cams.images[0].height)),
            p.fov_source,
            p.pairs_kept
        );
    }
    for e in &cams.images {
        if let Some(why) = e.placement.reason() {
            eprintln!("left out: {}: {why}", e.name);
        }
        if let Some(f) = e.focal {
            eprintln!("own focal length: {}: {f:.1} px (another zoom)", e.name);
        }
    }
}

/// The window `--region X,Y,W,H` or `--seam I,J[,SIZE]` asks for, if any.
fn crop_region(
    cams: &CameraSet,
    opts: &RenderOptions,
    r: &RenderArgs,
) -> Result<Option<[usize; 4]>> {
    if let Some(s) = &r.region {
        let v = numbers(s, "--region")?;
        let [x, y, w, h] = v[..] else {
            return Err(Error::BadOption(format!(
                "--region '{s}': expected X,Y,W,H"
            )));
        };
        return Ok(Some([x, y, w, h]));
    }
    let Some(s) = &r.seam else { return Ok(None) };
    let v = numbers(s, "--seam")?;
    let (i, j, size) = match v[..] {
        [i, j] => (i, j, 600),
        [i, j, n] => (i, j, n),
        _ => {
            return Err(Error::BadOption(format!(
                "--seam '{s}': expected I,J or I,J,SIZE"
            )))
        }
    };
    seam_window(cams, opts, i, j, size).map(Some)
}

/// Renders `cams` per the render arguments and writes the mosaic (or its six cube faces, or a
/// window of it).
/// `colour` (the photos at any size proportional to the cameras') serve the exposure estimate.
/// An equirectangular JPEG is only the covered part ([`render_covered_timed`]).
fn render_to(
    images: &[RgbaImage],
    colour: &[RgbaImage],
    cams: &CameraSet,
    r: &RenderArgs,
    output: &Path,
) -> Result<()> {
    if r.native_scale || r.width.is_none() {
        // The photos' own width, known only now: checked before the colour estimate, against
        // the limit that applies.
        let windowed = r.region.is_some() || r.seam.is_some();
        let width = native_width(cams.intrinsics.f);
        check_render_width(width, true, windowed, "--region X,Y,W,H")?;
    }
    let t = Instant::now();
    let plan = plan_render(cams, colour, &r.settings()?)?;
    stage_time(r, "exposure and plan", t.elapsed().as_secs_f64());
    if let Some(tilt) = plan.levelled_deg {
        eprintln!("levelled the horizon (tilt {tilt:.2}°)");
    }
    let (cams, opts) = (&plan.cams, &plan.options);
    if let Some(region) = crop_region(cams, opts, r)? {
        if r.cube() {
            return Err(Error::BadOption(
                "--region / --seam crop the equirectangular or cylindrical mosaic, not a cube map"
                    .into(),
            ));
        }
        let t = Instant::now();
        let img = render_region(images, cams, opts, region)?;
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
    for note in &plan.notes {
        eprintln!("{note}");
    }
    let t = Instant::now();
    let ext = output
        .extension()
        .and_then(|x| x.to_str())
        .map(str::to_ascii_lowercase);
    let (w, h) = output_size(cams, opts);
    let how = match plan.blend {
        Blend::MultiBand => format!("MultiBand, {:?} seams", plan.seams),
        Blend::Feather => "Feather".into(),
    };
    let bar = spinner(format!("rendering {w}×{h} ({how})"), r.quiet);
    let jpeg = matches!(ext.as_deref(), Some("jpg" | "jpeg"));
    if opts.projection == Projection::Equirectangular && jpeg && !r.cube() {
        // 360° viewers and photo sites recognise the sphere from GPano XMP; only the covered
        // part is written (and, beyond 2²⁵ pixels, only the covered rows rendered).
        let (crop, g) = render_covered_timed(
            images,
            &plan,
            &mut |f| bar.set_message(format!("rendering {w}×{h} ({how}): {:.0} %", 100.0 * f)),
            &mut |what, secs| stage_time(r, what, secs),
        )?;
        bar.set_message(format!("encoding {}", output.display()));
        let te = Instant::now();
        write_gpano_jpeg(output, &crop, &g, 92)?;
        stage_time(r, "encoding the JPEG", te.elapsed().as_secs_f64());
        bar.finish_and_clear();
        eprintln!(
            "rendered {w}×{h} ({how}; covered part {}×{} written) in {:.2} s → {}",
            g.cropped_width,
            g.cropped_height,
            t.elapsed().as_secs_f64(),
            output.display()
        );
        return Ok(());
    }
    let pano = render_with_seams(images, cams, opts, plan.blend, plan.seams)?;
    bar.set_message(format!("encoding {}", output.display()));
    if r.cube() {
        bar.finish_and_clear();
        let faces = equirect_to_cubemap(&pano, (opts.width / 4).max(8))?;
        let stem = output
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "cube".into());
        for (face, p) in faces.iter().zip(cube_face_paths(output)) {
            save_image(face, &p)?;
        }
        eprintln!(
            "rendered six {0}×{0} cube faces in {1:.2} s → {stem}_*.png",
            (opts.width / 4).max(8),
            t.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    save_image(&pano, output)?;
    bar.finish_and_clear();
    eprintln!(
        "rendered {w}×{h} ({how}) in {:.2} s → {}",
        t.elapsed().as_secs_f64(),
        output.display()
    );
    Ok(())
}

fn write_text(p: &Path, text: &str) -> Result<()> {
    write_file(p, text.as_bytes())
}
