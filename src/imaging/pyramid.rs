//! Coarse-to-fine pyramid of band-pass-filtered luminance with Sobel gradients.

use crate::imaging::filter::{
    band_pass_with, downsample2, gaussian_blur_with, gradient_plane, BandPassScratch,
};
use crate::imaging::image::{GradPlane, Plane};
use glam::Vec4;

/// Band-pass filter settings, in pixels of each pyramid level.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BandPass {
    /// σ of the fine Gaussian (removes pixel noise) on the full-resolution level; coarser levels
    /// use at least 1.
    pub sigma_fine: f32,
    /// σ of the coarse Gaussian subtracted (removes low frequencies).
    pub sigma_coarse: f32,
}

impl BandPass {
    /// σ_fine 0.5 measured best on Jordan Pond (0.0033° vs 0.0064° at 1.0; see docs/accuracy.md).
    pub const DEFAULT: Self = Self {
        sigma_fine: 0.5,
        sigma_coarse: 4.0,
    };
}

impl Default for BandPass {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One image's pyramid: level 0 is full resolution.
#[derive(Clone, Debug)]
pub struct Pyramid {
    pub levels: Vec<GradPlane>,
    /// Standard deviation of the band-passed luminance per level (texture measure).
    pub texture: Vec<f64>,
}

impl Pyramid {
    /// Builds `n_levels` levels from a luminance plane.
    pub fn build(luma: &Plane, n_levels: usize, bp: BandPass) -> Self {
        let mut levels = Vec::with_capacity(n_levels);
        let mut texture = Vec::with_capacity(n_levels);
        let mut scratch = BandPassScratch::default();
        let (mut band, mut smooth) = (Plane::default(), Plane::default());
        let mut cur = luma.clone();
        for l in 0..n_levels.max(1) {
            if l > 0 {
                // Anti-alias lightly, then average 2×2 blocks.
                smooth.resize(cur.width, cur.height);
                gaussian_blur_with(&cur, 0.6, &mut scratch.tmp, &mut smooth);
                cur = downsample2(&smooth);
            }
            // Coarse levels are there for the basin of convergence: keep them smooth (σ ≥ 1);
            // only the finest level uses the sharper σ_fine, which sets the final precision.
            let fine = if l == 0 {
                bp.sigma_fine
            } else {
                bp.sigma_fine.max(1.0)
            };
            band.resize(cur.width, cur.height);
            band_pass_with(&cur, fine, bp.sigma_coarse, &mut scratch, &mut band);
            texture.push(band.mean_std().1);
            levels.push(gradient_plane(&band));
        }
        Self { levels, texture }
    }
}

/// A smooth factor `r` sampled on every level of a `w × h` pyramid, with its derivatives in level
/// pixels: `[r, ∂r/∂u, ∂r/∂v]` per pixel (see [`Pyramid::scale_by`]).
pub type ScaleField = Vec<Vec<[f32; 3]>>;

/// [`ScaleField`] of `ratio(x, y) = (r, ∂r/∂x, ∂r/∂y)`, given in full-resolution pixels (level-`l`
/// pixel `u` is centred at `2ˡ(u + ½) − ½`), for pyramids like `like`.
pub fn scale_field(like: &Pyramid, ratio: impl Fn(f64, f64) -> (f64, f64, f64)) -> ScaleField {
    like.levels
        .iter()
        .enumerate()
        .map(|(l, lev)| {
            let s = (1u64 << l) as f64;
            let mut out = Vec::with_capacity(lev.data.len());
            for v in 0..lev.height {
                for u in 0..lev.width {
                    let (r, rx, ry) = ratio(s * (u as f64 + 0.5) - 0.5, s * (v as f64 + 0.5) - 0.5);
                    out.push([r as f32, (rx * s) as f32, (ry * s) as f32]);
                }
            }
            out
        })
        .collect()
}

impl Pyramid {
    /// Multiplies every level's band-passed luminance by `gain · r`, the gradients by the product
    /// rule. Exact for a constant factor (the band-pass is linear); for a factor as smooth as a
    /// change of vignetting (a few per cent from centre to corner) it equals rebuilding the
    /// pyramid from the luminance times that factor to far below the residuals, at a fraction of
    /// the cost. `field` must come from [`scale_field`] for a pyramid of this size.
    ///
    /// # Panics
    /// When `field` does not match the levels' sizes.
    pub fn scale_by(&mut self, gain: f32, field: &ScaleField) {
        assert_eq!(field.len(), self.levels.len());
        for (lev, f) in self.levels.iter_mut().zip(field) {
            assert_eq!(lev.data.len(), f.len());
            // As Vec4s: [g r b, g (r t₁ + b r_x), g (r t₂ + b r_y), 0] (lane 0 adds b·0).
            for (t, &[r, rx, ry]) in lev.data.iter_mut().zip(f) {
                let v = Vec4::from_array(*t);
                let d = Vec4::new(0.0, rx, ry, 0.0) * v.x;
                *t = ((Vec4::new(r, r, r, 0.0) * v + d) * gain).to_array();
            }
        }
        for t in &mut self.texture {
            *t *= gain as f64;
        }
    }
}

/// Pyramids of every plane (in parallel natively, under the `parallel` feature).
pub fn build_all(lumas: &[Plane], n_levels: usize, bp: BandPass) -> Vec<Pyramid> {
    let build = |p: &Plane| Pyramid::build(p, n_levels, bp);
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        lumas.par_iter().map(build).collect()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    lumas.iter().map(build).collect()
}

/// The number of levels to use: `levels`, or automatic ([`auto_levels`]); errors when
/// `finest_level` does not exist.
pub fn resolve_levels(
    levels: Option<usize>,
    width: usize,
    height: usize,
    min_side: usize,
    finest_level: usize,
) -> crate::Result<usize> {
    if let Some(n) = levels.filter(|&n| n > 1) {
        let coarsest = |n: usize| (width >> (n - 1).min(63), height >> (n - 1).min(63));
        let (cw, ch) = coarsest(n);
        if cw.min(ch) < MIN_COARSEST_SIDE {
            let most = (1..n)
                .rev()
                .find(|&m| coarsest(m).0.min(coarsest(m).1) >= MIN_COARSEST_SIDE)
                .unwrap_or(1);
            return Err(crate::Error::BadOption(format!(
                "levels {n}: the coarsest level of the {width}×{height} photos (as aligned) would \
                 be {cw}×{ch} pixels, too small to match anything; at most {most} levels for \
                 photos of this size (or leave the number of levels automatic)"
            )));
        }
    }
    let levels = levels
        .unwrap_or_else(|| auto_levels(width, height, min_side))
        .max(1);
    if finest_level >= levels {
        return Err(crate::Error::BadOption(format!(
            "finest level {finest_level} but only {levels} levels"
        )));
    }
    Ok(levels)
}

/// The smallest side, pixels, the coarsest level of a number of levels the user chose may have
/// (below it a photo is a few pixels that match anything, and nothing overlaps).
pub const MIN_COARSEST_SIDE: usize = 4;

/// Number of levels so that the coarsest level's smaller side is still at least `min_side` pixels.
pub fn auto_levels(width: usize, height: usize, min_side: usize) -> usize {
    let mut n = 1;
    let mut s = width.min(height);
    while s / 2 >= min_side && n < 8 {
        s /= 2;
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_halve_and_auto_levels_respects_min_side() {
        let p = Plane::from_fn(64, 48, |u, v| ((u * 7 + v * 3) % 11) as f32);
        let pyr = Pyramid::build(&p, 3, BandPass::default());
        let sizes: Vec<_> = pyr.levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sizes, vec![(64, 48), (32, 24), (16, 12)]);
        assert_eq!(auto_levels(640, 480, 48), 4);
        assert_eq!(auto_levels(320, 240, 48), 3);
        assert_eq!(auto_levels(40, 40, 48), 1);
    }

    #[test]
    fn more_levels_than_the_photos_hold_say_how_many_they_do() {
        let e = resolve_levels(Some(8), 320, 240, 24, 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("levels 8") && e.contains("2×1 pixels") && e.contains("at most 6 levels"),
            "{e}"
        );
        assert_eq!(resolve_levels(Some(6), 320, 240, 24, 0).unwrap(), 6);
        assert_eq!(resolve_levels(Some(1), 320, 240, 24, 0).unwrap(), 1);
    }
}
