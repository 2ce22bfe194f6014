//! Local (pairwise) baseline vs the global method on one set: rotation RMS, loop gap and focal error.
//!
//! ```text
//! cargo run --example local_vs_global -- [SET_DIR] [--out DIR] [--seam PREFIX]
//! ```
//! `SET_DIR` holds `img_###.png` (or whatever `init.json` names), `init.json` and `truth.json`, as
//! written by `../shared/bench/synth.py`; without it the built-in procedural 12 × 640×480 row (hfov 60°,
//! init 2° / 5 %) is used. Both methods' `cameras.json` go to `--out` (default `/tmp/local_vs_global`)
//! as `local.json`, `local_fixed_f.json` and `global.json`, for `../shared/bench/score.py`. With
//! `--seam PREFIX` the mosaic around the seam where the 360° chain closes is rendered for both methods
//! and written as `PREFIX-local.png`, `PREFIX-local-fixed-f.png` and `PREFIX-global.png`.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::cameras::CameraSet;
use spheremosaic::geometry::rotation::{mat_to_quat, quat_to_mat};
use spheremosaic::graph::Grid;
use spheremosaic::graph::{loop_closures, relative_from_absolute, summary, LoopClosure};
use spheremosaic::imaging::{Plane, RgbaImage};
use spheremosaic::init::local::{
    align_local, chain_rotations, rotations_from_homographies, LocalOptions,
};
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::render;
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};
use spheremosaic::{Error, Result};

fn read_json(path: &Path) -> Result<CameraSet> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    CameraSet::from_json_str(&text)
}

fn load_dir(dir: &Path) -> Result<(Vec<RgbaImage>, CameraSet, CameraSet)> {
    let init = read_json(&dir.join("init.json"))?;
    let truth = read_json(&dir.join("truth.json"))?;
    let mut images = Vec::new();
    for e in &init.images {
        let p = dir.join(&e.name);
        let img = image::open(&p).map_err(|err| Error::io(&p, err))?.to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        images.push(RgbaImage::from_rgb(&e.name, w, h, img.as_raw())?);
    }
    Ok((images, init, truth))
}

struct Row {
    name: &'static str,
    rms: f64,
    loop_deg: f64,
    loop_px: f64,
    f_err_pct: f64,
    seconds: f64,
}

fn figures(
    name: &'static str,
    cams: &CameraSet,
    rel: &[DMat3],
    truth: &CameraSet,
    seconds: f64,
) -> (Row, Vec<LoopClosure>) {
    let n = cams.images.len();
    let pairs = cams.adjacency.clone().unwrap_or_default();
    let (w, h) = (cams.images[0].width, cams.images[0].height);
    let lc = loop_closures(n, &pairs, rel, 0, &cams.intrinsics, w, h);
    let (_, loop_deg, loop_px) = summary(&lc);
    let (rms, _) = pairwise_rotation_error_deg(&cams.rotations(), &truth.rotations());
    let row = Row {
        name,
        rms,
        loop_deg,
        loop_px,
        f_err_pct: 100.0 * (cams.intrinsics.f / truth.intrinsics.f - 1.0),
        seconds,
    };
    (row, lc)
}

/// Renders `cams` with the world turned so that direction `d` is at longitude 0, and crops the
/// `cw × ch` window around it.
fn seam_crop(
    images: &[RgbaImage],
    cams: &CameraSet,
    d: DVec3,
    width: usize,
    (cw, ch): (usize, usize),
) -> Result<image::RgbImage> {
    let g = DMat3::from_rotation_y(-d.x.atan2(d.z));
    let mut c = cams.clone();
    for e in &mut c.images {
        e.q = mat_to_quat(quat_to_mat(e.q) * g.transpose());
    }
    let pano = render(
        images,
        &c,
        &RenderOptions {
            width,
            projection: Projection::Equirectangular,
        },
    )?;
    let gd = g * d;
    let lat = (-gd.y).atan2(gd.x.hypot(gd.z));
    let cy = ((0.5 - lat / std::f64::consts::PI) * pano.height as f64) as usize;
    let (x0, y0) = (pano.width / 2 - cw / 2, cy.saturating_sub(ch / 2));
    let mut out = image::RgbImage::new(cw as u32, ch as u32);
    for y in 0..ch {
        for x in 0..cw {
            let (px, py) = (x0 + x, (y0 + y).min(pano.height - 1));
            let i = 4 * (py * pano.width + px);
            let p = &pano.data[i..i + 4];
            out.put_pixel(x as u32, y as u32, image::Rgb([p[0], p[1], p[2]]));
        }
    }
    Ok(out)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut dir = None;
    let mut out = PathBuf::from("/tmp/local_vs_global");
    let mut seam = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = it.next().map(PathBuf::from).unwrap_or(out),
            "--seam" => seam = it.next().cloned(),
            _ => dir = Some(PathBuf::from(a)),
        }
    }
    let (images, init, truth) = match &dir {
        Some(d) => load_dir(d)?,
        None => {
            let o = SynthOptions {
                width: 640,
                height: 480,
                hfov_deg: 60.0,
                init_rot_deg: 2.0,
                init_f_pct: 5.0,
                seed: 1,
                ..Default::default()
            };
            let s = synth_set(&ProceduralScene { seed: 1 }, &Grid::parse("0:12")?, &o)?;
            (s.images, s.init, s.truth)
        }
    };
    let lumas: Vec<Plane> = images.iter().map(|i| i.luminance()).collect();
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;

    let t = std::time::Instant::now();
    let opts = LocalOptions {
        estimate_focal: true,
        ..Default::default()
    };
    let local = align_local(lumas.clone(), &init, &opts)?;
    let t_local = t.elapsed().as_secs_f64();
    // The same homographies with f kept at its initial value.
    let homs: Vec<DMat3> = local.fits.iter().map(|f| f.homography).collect();
    let pairs = local.cameras.adjacency.clone().unwrap_or_default();
    let rel_fixed = rotations_from_homographies(&homs, &init.intrinsics)?;
    let abs = chain_rotations(
        init.images.len(),
        &pairs,
        &rel_fixed,
        0,
        quat_to_mat(init.images[0].q),
    );
    let mut local_fixed = local.cameras.clone();
    local_fixed.intrinsics = init.intrinsics;
    for (e, r) in local_fixed.images.iter_mut().zip(&abs) {
        e.q = mat_to_quat(*r);
    }

    let t = std::time::Instant::now();
    let mut al = Aligner::new(lumas, &init, AlignOptions::default())?;
    al.run(|_| true)?;
    let global = al.cameras();
    let t_global = t.elapsed().as_secs_f64();
    let g_rel = relative_from_absolute(&global.rotations(), &pairs);

    let (r_fixed, _) = figures(
        "local, f = initial",
        &local_fixed,
        &rel_fixed,
        &truth,
        t_local,
    );
    let (r_local, lc) = figures(
        "local, f Szeliski–Shum",
        &local.cameras,
        &local.relative,
        &truth,
        t_local,
    );
    let (r_global, _) = figures("global", &global, &g_rel, &truth, t_global);
    let (_, init_rms_max) = pairwise_rotation_error_deg(&init.rotations(), &truth.rotations());
    let (init_rms, _) = pairwise_rotation_error_deg(&init.rotations(), &truth.rotations());
    println!(
        "set: {} ({} images {}×{}, {} pairs; init rotation RMS {init_rms:.3}° max {init_rms_max:.3}°, \
         init f error {:+.2}%)",
        dir.as_ref()
            .map(|d| d.display().to_string())
            .unwrap_or_else(|| "procedural 0:12".into()),
        init.images.len(),
        init.images[0].width,
        init.images[0].height,
        pairs.len(),
        100.0 * (init.intrinsics.f / truth.intrinsics.f - 1.0)
    );
    println!(
        "| method | rotation RMS (°) | loop gap (°) | loop gap (px) | focal error (%) | time (s) |"
    );
    println!("|---|---|---|---|---|---|");
    for r in [&r_fixed, &r_local, &r_global] {
        println!(
            "| {} | {:.4} | {:.2e} | {:.2e} | {:+.3} | {:.1} |",
            r.name, r.rms, r.loop_deg, r.loop_px, r.f_err_pct, r.seconds
        );
    }
    println!(
        "global advantage on rotation RMS: {:.1}× (vs local, f Szeliski–Shum), {:.1}× (vs local, f = initial)",
        r_local.rms / r_global.rms,
        r_fixed.rms / r_global.rms
    );
    for (name, c) in [
        ("local.json", &local.cameras),
        ("local_fixed_f.json", &local_fixed),
        ("global.json", &global),
    ] {
        let p = out.join(name);
        std::fs::write(&p, c.to_json_string()).map_err(|e| Error::io(&p, e))?;
    }
    println!(
        "wrote {}/{{local,local_fixed_f,global}}.json",
        out.display()
    );

    if let (Some(prefix), Some(c)) = (seam, lc.first()) {
        let [a, b] = c.closing_pair;
        let axis = |q| quat_to_mat(q).transpose() * DVec3::Z;
        let d = (axis(local.cameras.images[a].q) + axis(local.cameras.images[b].q)).normalize();
        let w = images[0].width;
        // ≈ 4 output pixels per source pixel-of-arc at the seam: 2π f · 1.5 wide.
        let width = ((std::f64::consts::TAU * truth.intrinsics.f * 1.5) as usize).min(16384);
        let crop = (w * 3 / 4, images[0].height * 5 / 8);
        for (tag, cams) in [
            ("local", &local.cameras),
            ("local-fixed-f", &local_fixed),
            ("global", &global),
        ] {
            let img = seam_crop(&images, cams, d, width, crop)?;
            let p = format!("{prefix}-{tag}.png");
            img.save(&p).map_err(|e| Error::io(&p, e))?;
            println!(
                "wrote {p} (seam between {} and {})",
                init.images[a].name, init.images[b].name
            );
        }
    }
    Ok(())
}
