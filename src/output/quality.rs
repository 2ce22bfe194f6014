//! How well a camera set explains the photos: the photometric residual over every overlap, by the
//! same code for any camera set (ours, OpenCV's, Hugin's), so they can be compared on real photos
//! without ground truth.
//!
//! For each adjacent pair and both directions, every pixel of image a (at a reduced working size)
//! is warped into image b with the set's cameras and the two luminances are compared, after the
//! photometric model of [`crate::photometric`] (estimated at these cameras) is divided out. Two
//! residuals are reported: of that compensated luminance, and of its band-pass (σ 1–4 working
//! pixels), which ignores what exposure compensation cannot fix and measures misalignment (ghosts).
//! "Robust RMS" is `1.4826 · median |e|`, the standard deviation a Gaussian with the same median
//! would have: moving water and clouds, which no camera set can explain, do not dominate it.

use glam::{DMat3, DVec3};
use serde::Serialize;

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::quat_to_mat;
use crate::imaging::filter::band_pass;
use crate::imaging::image::{Plane, RgbaImage};
use crate::photometric::{
    compensate_plane, estimate, PhotometricModel, PhotometricOptions, WorkingImage,
};

/// Residual statistics of one camera set.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OverlapResidual {
    /// Robust RMS (1.4826 · median |e|) of the compensated luminance difference, in 8-bit levels.
    pub luminance_robust_rms: f64,
    /// Plain RMS of the same.
    pub luminance_rms: f64,
    /// Robust RMS of the band-passed difference, 8-bit levels.
    pub band_robust_rms: f64,
    /// Terms (pixel comparisons over both directions of every pair).
    pub terms: usize,
    /// Longer side of the working images the comparison ran at.
    pub working_side: usize,
}

/// Measures the residual of `cams` over the overlaps of `images` (full size, in `cams` order),
/// compared at a working size whose longer side is at most `max_side`.
pub fn overlap_residual(
    images: &[RgbaImage],
    cams: &CameraSet,
    max_side: usize,
) -> Result<OverlapResidual> {
    check_images(images, cams)?;
    let pairs = cams.pairs()?;
    let c = Compared::new(images, cams, &pairs, max_side);
    let (planes, bands, rots, ks) = (&c.planes, &c.bands, &c.rots, &c.ks);
    let mut lum = Vec::new();
    let mut band = Vec::new();
    for &[i, j] in &pairs {
        for (a, b) in [(i, j), (j, i)] {
            let m = rots[b] * rots[a].transpose();
            let pa = &planes[a];
            for v in BORDER..pa.height.saturating_sub(BORDER) {
                for u in BORDER..pa.width.saturating_sub(BORDER) {
                    let r: DVec3 = m * ks[a].unproject(u as f64, v as f64);
                    let Some((x, y, bb)) = c.band_at(b, r) else {
                        continue;
                    };
                    if let Some(lb) = planes[b].bilinear(x as f32, y as f32) {
                        lum.push((pa.get(u, v) - lb) * 255.0);
                        band.push((bands[a].get(u, v) - bb) * 255.0);
                    }
                }
            }
        }
    }
    if lum.is_empty() {
        return Err(Error::InvalidCameras(
            "no pixel of any pair overlaps with these cameras".into(),
        ));
    }
    let rms = (lum.iter().map(|&e| (e as f64).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    Ok(OverlapResidual {
        luminance_robust_rms: robust_rms(&mut lum),
        luminance_rms: rms,
        band_robust_rms: robust_rms(&mut band),
        terms: band.len(),
        working_side: c.working_side,
    })
}

/// Checks that `images` are at least two and are the photos of `cams`, in its order and pixels.
pub(crate) fn check_images(images: &[RgbaImage], cams: &CameraSet) -> Result<()> {
    let n = images.len();
    if n < 2 {
        return Err(Error::TooFewImages(n));
    }
    cams.check_count(n)?;
    for (img, e) in images.iter().zip(&cams.images) {
        if (img.width, img.height) != (e.width, e.height) {
            return Err(Error::InvalidCameras(format!(
                "cameras say '{}' is {}×{} but the image is {}×{}",
                e.name, e.width, e.height, img.width, img.height
            )));
        }
    }
    Ok(())
}

/// The photos at a working size as [`overlap_residual`] compares them: luminance with the
/// photometric model (estimated at `cams`) divided out, its band-pass (σ 1–4 working pixels),
/// and each photo's rotation and intrinsics at that size.
pub(crate) struct Compared {
    pub(crate) planes: Vec<Plane>,
    pub(crate) bands: Vec<Plane>,
    pub(crate) rots: Vec<DMat3>,
    pub(crate) ks: Vec<Intrinsics>,
    /// Longer side of the largest working image.
    pub(crate) working_side: usize,
}

/// How far from a working image's border a comparison stays: 3σ of the band-pass, since the
/// filters' replicated borders disagree.
pub(crate) const BORDER: usize = 12;

impl Compared {
    /// `images` in `cams` order and in its pixels (checked by the callers); `pairs` the overlaps
    /// the photometric model is estimated on.
    pub(crate) fn new(
        images: &[RgbaImage],
        cams: &CameraSet,
        pairs: &[[usize; 2]],
        max_side: usize,
    ) -> Self {
        let n = images.len();
        let working: Vec<WorkingImage> = images
            .iter()
            .map(|img| WorkingImage::new(vec![img.luminance()], max_side))
            .collect();
        // The photometric model at these cameras, by the code our own alignment uses.
        let model = estimate(
            &working,
            cams,
            pairs,
            &PhotometricOptions {
                max_side,
                ..Default::default()
            },
        )
        .unwrap_or_else(|_| PhotometricModel::identity(n));
        let planes: Vec<Plane> = working
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let mut p = w.channels[0].clone();
                compensate_plane(&mut p, model.luma_gain(i), &model.vignetting);
                p
            })
            .collect();
        let bands = planes.iter().map(|p| band_pass(p, 1.0, 4.0)).collect();
        Self {
            planes,
            bands,
            rots: cams.images.iter().map(|e| quat_to_mat(e.q)).collect(),
            ks: (0..n)
                .map(|i| cams.intrinsics_of(i).at_level(working[i].level))
                .collect(),
            working_side: working
                .iter()
                .map(|w| w.channels[0].width.max(w.channels[0].height))
                .max()
                .unwrap_or(0),
        }
    }

    /// The band-passed value of photo `b` at camera ray `r`, when it falls at least [`BORDER`]
    /// pixels inside the working image.
    pub(crate) fn band_at(&self, b: usize, r: DVec3) -> Option<(f64, f64, f32)> {
        let (x, y) = self.ks[b].project(r)?;
        let pb = &self.planes[b];
        let lim = |s: usize| (s as f64 - 1.0 - BORDER as f64).max(BORDER as f64);
        let lo = BORDER as f64;
        if !(x >= lo && y >= lo && x <= lim(pb.width) && y <= lim(pb.height)) {
            return None;
        }
        let v = self.bands[b].bilinear(x as f32, y as f32)?;
        Some((x, y, v))
    }
}

/// Gradient-domain seam visibility of a mosaic: the mean luminance gradient magnitude (8-bit
/// levels per pixel, central differences) on the seam lines minus the mean elsewhere in the
/// covered area. A seam that shows (an exposure step, a ghost) adds gradient where the photos
/// meet; 0 means the seams look like the rest of the picture.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SeamVisibility {
    pub seam_gradient: f64,
    pub inside_gradient: f64,
    /// `seam_gradient − inside_gradient`.
    pub visibility: f64,
    pub seam_pixels: usize,
}

/// [`SeamVisibility`] of `pano` with the seam `labels` (as [`crate::output::multiband::seam_labels`] gives,
/// same size): seam pixels are those whose right or lower neighbour belongs to another photo.
pub fn seam_visibility(pano: &RgbaImage, labels: &[u32]) -> Result<SeamVisibility> {
    let (w, h) = (pano.width, pano.height);
    if labels.len() != w * h || w < 3 || h < 3 {
        return Err(Error::BadOption(format!(
            "seam labels ({}) do not fit the {w}×{h} mosaic",
            labels.len()
        )));
    }
    let luma = pano.luminance();
    let covered = |x: usize, y: usize| pano.data[(y * w + x) * 4 + 3] > 0;
    let (mut seam, mut ns, mut inside, mut ni) = (0.0f64, 0usize, 0.0f64, 0usize);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let l = labels[y * w + x];
            if l == u32::MAX
                || !(covered(x - 1, y)
                    && covered(x + 1, y)
                    && covered(x, y - 1)
                    && covered(x, y + 1))
            {
                continue;
            }
            let gx = (luma.get(x + 1, y) - luma.get(x - 1, y)) as f64 * 0.5 * 255.0;
            let gy = (luma.get(x, y + 1) - luma.get(x, y - 1)) as f64 * 0.5 * 255.0;
            let g = gx.hypot(gy);
            let other = |xx: usize, yy: usize| {
                let m = labels[yy * w + xx];
                m != l && m != u32::MAX
            };
            if other(x + 1, y) || other(x, y + 1) {
                seam += g;
                ns += 1;
            } else if !(other(x - 1, y) || other(x, y - 1)) {
                inside += g;
                ni += 1;
            }
        }
    }
    if ns == 0 || ni == 0 {
        return Err(Error::BadOption(
            "the mosaic has no seam between two photos to measure".into(),
        ));
    }
    let (sg, ig) = (seam / ns as f64, inside / ni as f64);
    Ok(SeamVisibility {
        seam_gradient: sg,
        inside_gradient: ig,
        visibility: sg - ig,
        seam_pixels: ns,
    })
}

/// `1.4826 · median |e|`.
fn robust_rms(e: &mut [f32]) -> f64 {
    for v in e.iter_mut() {
        *v = v.abs();
    }
    let mid = e.len() / 2;
    let (_, med, _) = e.select_nth_unstable_by(mid, f32::total_cmp);
    1.4826 * *med as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions};

    #[test]
    fn an_exposure_step_at_the_seams_is_visible_and_the_gains_remove_it() {
        use crate::output::blend::{render_blended, Blend};
        use crate::output::multiband::seam_labels;
        use crate::output::projection::RenderOptions;
        let o = SynthOptions {
            width: 160,
            height: 120,
            seed: 6,
            ..Default::default()
        };
        let set = synth_set(
            &ProceduralScene { seed: 6 },
            &Grid::parse("0:8").unwrap(),
            &o,
        )
        .unwrap();
        // A plain grey scene (so only the seams can add gradient), every other photo 25 % darker.
        let grey = RgbaImage::from_raw("grey", 160, 120, vec![160; 160 * 120 * 4]).unwrap();
        let clean_imgs = vec![grey.clone(); 8];
        let mut dark = clean_imgs.clone();
        for img in dark.iter_mut().step_by(2) {
            for c in img.data.chunks_exact_mut(4) {
                for v in c.iter_mut().take(3) {
                    *v = 120;
                }
            }
        }
        let ro = RenderOptions {
            width: 1024,
            ..Default::default()
        };
        let (_, _, labels) = seam_labels(&clean_imgs, &set.truth, &ro).unwrap();
        let vis = |imgs: &[RgbaImage], cams: &CameraSet, b| {
            let pano = render_blended(imgs, cams, &ro, b).unwrap();
            seam_visibility(&pano, &labels).unwrap().visibility
        };
        // The photometric model's gains, as the alignment stores them.
        let mut compensated = set.truth.clone();
        for e in compensated.images.iter_mut().step_by(2) {
            e.gain = Some([0.75; 3]);
        }
        let mut steps = Vec::new();
        for b in [Blend::Feather, Blend::MultiBand] {
            let clean = vis(&clean_imgs, &set.truth, b);
            let step = vis(&dark, &set.truth, b);
            let fixed = vis(&dark, &compensated, b);
            eprintln!("{b:?}: clean {clean:.3}, exposure step {step:.3}, compensated {fixed:.3}");
            assert!(clean.abs() < 0.01, "{b:?}: {clean}");
            assert!(step > 0.1, "{b:?}: the step should show: {step}");
            assert!(fixed.abs() < 0.1 * step, "{b:?}: {fixed} vs {step}");
            steps.push(step);
        }
        // Multi-band spreads the exposure difference over a wider band than feathering.
        assert!(steps[1] < steps[0], "{steps:?}");
    }

    #[test]
    fn the_true_cameras_explain_the_photos_better_than_perturbed_ones() {
        let o = SynthOptions {
            width: 240,
            height: 180,
            gain_sigma: 0.1,
            seed: 2,
            ..Default::default()
        };
        let set = synth_set(
            &ProceduralScene { seed: 2 },
            &Grid::parse("0:10").unwrap(),
            &o,
        )
        .unwrap();
        let good = overlap_residual(&set.images, &set.truth, 240).unwrap();
        let bad = overlap_residual(&set.images, &set.init, 240).unwrap();
        assert!(good.terms > 10_000);
        eprintln!("{good:?}\n{bad:?}");
        // Exact cameras: only rounding, interpolation and the filters' scale differences between
        // views remain (measured 0.53 / 1.64 levels).
        assert!(good.luminance_robust_rms < 1.0, "{good:?}");
        assert!(good.band_robust_rms < 2.5, "{good:?}");
        assert!(
            bad.band_robust_rms > 2.0 * good.band_robust_rms,
            "{bad:?} vs {good:?}"
        );
        // Per-image focal lengths (as peers write them) are honoured.
        let mut odd = set.truth.clone();
        odd.images[3].focal = Some(set.truth.intrinsics.f * 1.05);
        let worse = overlap_residual(&set.images, &odd, 240).unwrap();
        assert!(worse.band_robust_rms > good.band_robust_rms, "{worse:?}");
    }
}
