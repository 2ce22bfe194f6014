//! The seam stage's cost: the multi-band render with optimal seams against the same render with
//! the nearest seams, in one process (photos decoded once), runs alternating so the machine's
//! drift cancels in the ratio; also the label computation alone.
//!
//! usage: cargo run --release --example seams_bench -- CAMERAS.json IMAGES_DIR [WIDTH=4096] [RUNS=3]
//! Prints each run's seconds, the medians and the ratio optimal / nearest. Peak memory is a
//! whole-process figure: compare `render --seams optimal` and `--seams nearest` with
//! `/usr/bin/time -v` or `farm-bench` (docs/output.md).
use std::path::Path;
use std::time::Instant;

use spheremosaic::cameras::CameraSet;
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::{render_with_seams, seam_labels_with, Blend, Seams};
use spheremosaic::pipeline::codec::load_image;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> spheremosaic::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let (Some(cams), Some(dir)) = (a.get(1), a.get(2)) else {
        eprintln!("usage: seams_bench CAMERAS.json IMAGES_DIR [WIDTH=4096] [RUNS=3]");
        std::process::exit(2);
    };
    let width: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(4096);
    let runs: usize = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(3).max(1);
    let text = std::fs::read_to_string(cams).map_err(|e| spheremosaic::Error::io(cams, e))?;
    let cams = CameraSet::from_json_str(&text)?;
    let images = cams
        .images
        .iter()
        .map(|e| load_image(&Path::new(dir).join(&e.name)))
        .collect::<spheremosaic::Result<Vec<_>>>()?;
    let opts = RenderOptions {
        width,
        projection: Projection::Equirectangular,
    };
    let time = |f: &mut dyn FnMut() -> spheremosaic::Result<()>| -> spheremosaic::Result<f64> {
        let t = Instant::now();
        f()?;
        Ok(t.elapsed().as_secs_f64())
    };
    let (mut rn, mut ro, mut ln, mut lo) = (vec![], vec![], vec![], vec![]);
    for run in 0..runs {
        for seams in [Seams::Nearest, Seams::Optimal] {
            let r = time(&mut || {
                render_with_seams(&images, &cams, &opts, Blend::MultiBand, seams).map(|_| ())
            })?;
            let l = time(&mut || seam_labels_with(&images, &cams, &opts, seams).map(|_| ()))?;
            println!("run {run} {seams:?}: render {r:.3} s, labels {l:.3} s");
            if seams == Seams::Nearest {
                rn.push(r);
                ln.push(l);
            } else {
                ro.push(r);
                lo.push(l);
            }
        }
    }
    let (rn, ro, ln, lo) = (median(rn), median(ro), median(ln), median(lo));
    println!(
        "{} photos, {width} wide, medians of {runs}: render nearest {rn:.3} s, optimal {ro:.3} s \
         (×{:.3}, seam stage {:.3} s); labels nearest {ln:.3} s, optimal {lo:.3} s",
        images.len(),
        ro / rn,
        lo - ln
    );
    Ok(())
}
