//! The alignment run both front ends share: the global method stepwise ([`Alignment`], for a page
//! that shows progress between steps) or to the end ([`align`], either method), each returning
//! cameras whose report carries the loop closure; and the notes a user should read about them.

use glam::DMat3;

use crate::align::{AlignOptions, Aligner, Exchange, Progress};
use crate::cameras::{CameraSet, LoopReport, Method};
use crate::error::{Error, Result};
use crate::graph::loops::{loop_closures, relative_from_absolute, summary};
use crate::imaging::image::Plane;
use crate::init::local::{align_local, LocalOptions};
use crate::pipeline::circle::fill_surrounds;
use crate::pipeline::verdict::{verdict_lines, with_verdict, Evidence};

/// A global alignment run step by step ([`Aligner`] with the report of [`align`]).
pub struct Alignment {
    aligner: Aligner,
}

impl Alignment {
    /// Validates `options` and prepares the alignment of `lumas` (luminance planes in the order
    /// of `init.images`) from the cameras `init`.
    /// A circular fisheye's surrounds are filled first ([`crate::pipeline::fill_surrounds`]).
    pub fn new(mut lumas: Vec<Plane>, init: &CameraSet, options: AlignOptions) -> Result<Self> {
        fill_surrounds(&mut lumas, init);
        Ok(Self {
            aligner: Aligner::new(lumas, init, options)?,
        })
    }

    /// Makes this run replica `index` of `count` of one alignment split over workers (see
    /// [`Aligner::set_split`]).
    pub fn set_split(
        &mut self,
        index: usize,
        count: usize,
        exchange: Box<dyn Exchange>,
    ) -> Result<()> {
        self.aligner.set_split(index, count, exchange)
    }

    /// One iteration (see [`Aligner::step`]).
    pub fn step(&mut self) -> Result<Progress> {
        self.aligner.step()
    }

    /// Whether the finest level has converged.
    pub fn is_done(&self) -> bool {
        self.aligner.is_done()
    }

    /// The aligner, for its figures.
    pub fn aligner(&self) -> &Aligner {
        &self.aligner
    }

    /// The cameras now, with the report (loop closure included, and once done the verdict,
    /// without EXIF evidence: see [`with_verdict`]).
    pub fn cameras(&self) -> CameraSet {
        let cams = self.aligner.cameras();
        let pairs = cams.adjacency.clone().unwrap_or_default();
        let relative = relative_from_absolute(&cams.rotations(), &pairs);
        let cams = with_loops(cams, &relative, self.aligner.base_image());
        if self.is_done() {
            with_verdict(cams, &Evidence::default())
        } else {
            cams
        }
    }
}

/// The local method's options from the global method's (where they overlap; the focal length is
/// estimated from the homographies unless it is fixed).
pub fn local_options(o: &AlignOptions) -> LocalOptions {
    LocalOptions {
        levels: o.levels,
        min_level_side: o.min_level_side,
        finest_level: o.finest_level,
        max_iterations: o.max_iterations,
        tolerance: o.tolerance,
        band_pass: o.band_pass,
        stride: o.stride,
        base_image: o.base_image,
        estimate_focal: o.refine_focal,
        ..LocalOptions::default()
    }
}

/// Aligns `lumas` from `init` by `method` to the end; `on_progress` sees every iteration of the
/// global method and cancels by returning `false` (→ [`Error::Cancelled`]). The report carries
/// the loop closure, the verdict (without EXIF evidence: a front end that has it judges again
/// with [`with_verdict`]) and, natively, the wall time.
pub fn align(
    lumas: Vec<Plane>,
    init: &CameraSet,
    method: Method,
    options: &AlignOptions,
    mut on_progress: impl FnMut(&Progress) -> bool,
) -> Result<CameraSet> {
    options.validate()?;
    #[cfg(not(target_arch = "wasm32"))]
    let t0 = std::time::Instant::now();
    let cams = match method {
        Method::Global => {
            let mut run = Alignment::new(lumas, init, options.clone())?;
            while !run.is_done() {
                let p = run.step()?;
                if !on_progress(&p) {
                    return Err(Error::Cancelled);
                }
            }
            run.cameras()
        }
        Method::Local => {
            let mut lumas = lumas;
            fill_surrounds(&mut lumas, init);
            let r = align_local(lumas, init, &local_options(options))?;
            let cams = with_loops(r.cameras, &r.relative, options.base_image);
            with_verdict(cams, &Evidence::default())
        }
    };
    #[cfg(not(target_arch = "wasm32"))]
    let cams = {
        let mut cams = cams;
        cams.report.wall_s = Some(t0.elapsed().as_secs_f64());
        cams
    };
    Ok(cams)
}

/// `cams` with the loop closure of the relative rotations `relative` (one per adjacency pair) in
/// its report: the composed relative rotations around every independent cycle of the pair graph.
pub fn with_loops(mut cams: CameraSet, relative: &[DMat3], base: usize) -> CameraSet {
    let Some(first) = cams.images.first() else {
        return cams;
    };
    let pairs = cams.adjacency.clone().unwrap_or_default();
    let lc = loop_closures(
        cams.images.len(),
        &pairs,
        relative,
        base,
        &cams.intrinsics,
        first.width,
        first.height,
    );
    let (count, gap_deg_max, gap_px_max) = summary(&lc);
    cams.report.loops = Some(LoopReport {
        count,
        gap_deg_max,
        gap_px_max,
    });
    cams
}

/// What a user should read about aligned cameras, in plain words: photos left out and why,
/// weakly held photos, what the coarse search's second look changed, per-photo focal lengths,
/// pairs the local method could not register, the loop closure, and last the verdict.
pub fn notes(cams: &CameraSet) -> Vec<String> {
    let mut out = Vec::new();
    let r = &cams.report;
    if let Some(c) = &r.coarse {
        out.push(format!(
            "coarse search: {} pairs, {} with a clear match, {} consistent; f {:.2}; {:.2} s",
            c.pairs_searched, c.pairs_significant, c.pairs_consistent, c.focal, c.wall_s
        ));
        for (what, v) in [
            ("placed after all", &c.revisit.admitted),
            ("resected from a wrong minimum", &c.revisit.resected),
            (
                "weakly textured, placed against their aligned neighbours",
                &c.revisit.weak,
            ),
        ] {
            if !v.is_empty() {
                out.push(format!("second pass: {what}: {}", v.join(", ")));
            }
        }
        if c.revisit.first_pass_kept {
            out.push(
                "second pass: it explained the photos less well; the first pass's cameras are kept"
                    .into(),
            );
        }
    }
    if !r.relocated.is_empty() {
        out.push(format!(
            "placed after all, by a search of the whole sphere against the aligned photos: {}",
            r.relocated.join(", ")
        ));
    }
    if !r.placed_by_shading.is_empty() {
        out.push(format!(
            "placed by the brightness of the sky alone (no detail to match; approximate): {}",
            r.placed_by_shading.join(", ")
        ));
    }
    let unplaced: Vec<String> = cams
        .images
        .iter()
        .filter_map(|e| {
            e.placement
                .reason()
                .map(|why| format!("{} ({why})", e.name))
        })
        .collect();
    if !unplaced.is_empty() {
        out.push(format!(
            "warning: {} photo(s) could not be placed and are left out of the mosaic: {}",
            unplaced.len(),
            unplaced.join("; ")
        ));
    }
    let flagged = |f: fn(&crate::cameras::PhotoStats) -> bool| -> Vec<&str> {
        cams.images
            .iter()
            .filter(|e| e.is_placed() && e.stats.as_ref().is_some_and(f))
            .map(|e| e.name.as_str())
            .collect()
    };
    let weak = flagged(|s| s.weakly_constrained && !s.unreachable);
    if !weak.is_empty() {
        out.push(format!(
            "note: weakly constrained (little texture in the overlaps): {}",
            weak.join(", ")
        ));
    }
    if let Some(l) = &r.local {
        if !l.failed_pairs.is_empty() {
            out.push(format!(
                "note: {} pairs could not be registered and were left out",
                l.failed_pairs.len()
            ));
        }
        if !l.unreachable_images.is_empty() {
            out.push(format!(
                "note: no registered pair reaches {}; they keep their initial rotation",
                l.unreachable_images.join(", ")
            ));
        }
    }
    if cams.images.iter().any(|e| e.focal.is_some()) {
        let f: Vec<String> = (0..cams.images.len())
            .map(|i| format!("{} {:.1}", cams.images[i].name, cams.intrinsics_of(i).f))
            .collect();
        out.push(format!("per-photo focal lengths: {}", f.join(", ")));
    }
    if let Some(l) = r.loops {
        out.push(format!(
            "{} independent loops, largest closure gap {:.2e}° ({:.2e} px)",
            l.count, l.gap_deg_max, l.gap_px_max
        ));
    }
    if let Some(v) = &r.verdict {
        out.extend(verdict_lines(v));
    }
    out
}
