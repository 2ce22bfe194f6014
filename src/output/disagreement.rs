//! Where the photos disagree: per mosaic pixel, how much the photos that see it differ after
//! alignment, in the band-passed, exposure-compensated luminance [`overlap_residual`] measures.
//! Misalignment, moving things (water, people, clouds) and parallax all show here; an exposure
//! step does not (the photometric model is divided out, the band-pass drops what is left).
//!
//! Equirectangular, in the output frame of [`crate::output::projection`] (not levelled or
//! turned). The value at a pixel seen by photos with band-passed values `v₁…vₙ` (n ≥ 2) is
//! `√(2·var(v))` in 8-bit levels: for two photos exactly `|v₁ − v₂|`. Pixels fewer than two
//! photos see are NaN.
//!
//! [`overlap_residual`]: crate::output::overlap_residual

use glam::DVec3;

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::projection::RenderOptions;
use crate::output::quality::{check_images, Compared};

/// A disagreement map (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Disagreement {
    pub width: usize,
    pub height: usize,
    /// Row-major, `width × height`, 8-bit levels; NaN where fewer than two photos overlap.
    pub values: Vec<f32>,
    /// Robust RMS (1.4826 · median) of the finite values: what "agreeing" looks like in this set,
    /// so a display can scale its colours to it.
    pub typical: f64,
}

/// The disagreement of `images` (in `cams` order and pixels) at cameras `cams`, `width` ×
/// `width/2` pixels, comparing working copies of at most `max_side` pixels a side.
pub fn disagreement_map(
    images: &[RgbaImage],
    cams: &CameraSet,
    width: usize,
    max_side: usize,
) -> Result<Disagreement> {
    check_images(images, cams)?;
    RenderOptions::check_width(width, false)?;
    let n = images.len();
    let pairs = cams.pairs()?;
    let c = Compared::new(images, cams, &pairs, max_side);
    let placed: Vec<usize> = (0..n).filter(|&i| cams.images[i].is_placed()).collect();
    let height = width / 2;
    let mut values = vec![f32::NAN; width * height];
    let mut seen = Vec::with_capacity(n);
    for y in 0..height {
        let lat = (0.5 - (y as f64 + 0.5) / height as f64) * std::f64::consts::PI;
        for x in 0..width {
            let lon = ((x as f64 + 0.5) / width as f64 - 0.5) * std::f64::consts::TAU;
            let d = DVec3::new(lat.cos() * lon.sin(), -lat.sin(), lat.cos() * lon.cos());
            seen.clear();
            for &i in &placed {
                let r = c.rots[i] * d;
                if r.z <= 0.0 {
                    continue;
                }
                if let Some((_, _, v)) = c.band_at(i, r) {
                    seen.push(v as f64);
                }
            }
            if seen.len() < 2 {
                continue;
            }
            let mean = seen.iter().sum::<f64>() / seen.len() as f64;
            let var = seen.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / seen.len() as f64;
            values[y * width + x] = ((2.0 * var).sqrt() * 255.0) as f32;
        }
    }
    let mut finite: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return Err(Error::InvalidCameras(
            "no two photos overlap with these cameras".into(),
        ));
    }
    let mid = finite.len() / 2;
    let (_, med, _) = finite.select_nth_unstable_by(mid, f32::total_cmp);
    let typical = 1.4826 * *med as f64;
    Ok(Disagreement {
        width,
        height,
        values,
        typical,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions};

    fn set() -> crate::synth::SynthSet {
        let o = SynthOptions {
            width: 240,
            height: 180,
            gain_sigma: 0.1,
            seed: 3,
            ..Default::default()
        };
        synth_set(
            &ProceduralScene { seed: 3 },
            &Grid::parse("0:8").unwrap(),
            &o,
        )
        .unwrap()
    }

    /// Mean of the finite values.
    fn mean(d: &Disagreement) -> f64 {
        let f: Vec<f64> = d
            .values
            .iter()
            .filter(|v| v.is_finite())
            .map(|&v| v as f64)
            .collect();
        f.iter().sum::<f64>() / f.len() as f64
    }

    #[test]
    fn perturbed_cameras_disagree_more_than_the_truth_and_only_overlaps_count() {
        let s = set();
        let good = disagreement_map(&s.images, &s.truth, 256, 240).unwrap();
        let bad = disagreement_map(&s.images, &s.init, 256, 240).unwrap();
        assert_eq!(
            (good.width, good.height, good.values.len()),
            (256, 128, 256 * 128)
        );
        let finite = good.values.iter().filter(|v| v.is_finite()).count();
        // One row of 8 photos at 60°-ish: overlaps are a part of the equator band, not the poles.
        assert!(finite > 1000 && finite < 256 * 128 / 2, "{finite}");
        assert!(good.values[0].is_nan(), "the pole is seen by no two photos");
        eprintln!(
            "truth: mean {:.2} typical {:.2}; init: mean {:.2} typical {:.2}",
            mean(&good),
            good.typical,
            mean(&bad),
            bad.typical
        );
        assert!(
            mean(&bad) > 2.0 * mean(&good),
            "{} vs {}",
            mean(&bad),
            mean(&good)
        );
    }

    #[test]
    fn a_thing_that_moved_between_two_photos_shows_where_it_is() {
        let mut s = set();
        // A bright square in the middle of photo 1's right part (in its overlap with photo 2).
        let img = &mut s.images[1];
        let (w, h) = (img.width, img.height);
        let (x0, y0) = (w * 3 / 4 - 12, h / 2 - 12);
        for y in y0..y0 + 24 {
            for x in x0..x0 + 24 {
                let i = (y * w + x) * 4;
                img.data[i..i + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let d = disagreement_map(&s.images, &s.truth, 512, 240).unwrap();
        // Where the square lands in the mosaic.
        let k = s.truth.intrinsics_of(1);
        let ray = crate::geometry::rotation::quat_to_mat(s.truth.images[1].q).transpose()
            * k.unproject((x0 + 12) as f64, (y0 + 12) as f64);
        let lon = ray.x.atan2(ray.z);
        let lat = (-ray.y).atan2(ray.x.hypot(ray.z));
        let px = ((lon / std::f64::consts::TAU + 0.5) * 512.0) as usize;
        let py = ((0.5 - lat / std::f64::consts::PI) * 256.0) as usize;
        let mut peak = 0.0f32;
        for y in py - 3..=py + 3 {
            for x in px - 3..=px + 3 {
                peak = peak.max(d.values[y * 512 + x]);
            }
        }
        eprintln!("peak {peak:.1}, typical {:.2}", d.typical);
        assert!(peak as f64 > 8.0 * d.typical, "{peak} vs {}", d.typical);
    }

    #[test]
    fn a_bad_width_or_count_is_an_error_in_words() {
        let s = set();
        let e = disagreement_map(&s.images, &s.truth, 7, 240).unwrap_err();
        assert!(e.to_string().contains("even"), "{e}");
        let e = disagreement_map(&s.images[..1], &s.truth, 256, 240).unwrap_err();
        assert!(!e.to_string().is_empty());
    }
}
