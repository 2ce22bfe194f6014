//! A plain photo still left out, placed by the brightness of what it shows (after the
//! relocation; module doc, step 9).
//!
//! A view of plain blue sky gives the band-passed objective nothing to hold: started from its
//! true place, the dense alignment slides it away by several degrees (on the Jordan Pond
//! three-row sets 3–8°: the objective is a sum over the overlap, and noise against noise costs
//! less where the overlap shrinks), and the relocation's correlation finds several places alike.
//! Its brightness still varies smoothly, lighter towards the horizon and the sun. So its reduced
//! luminance — low-pass, not band-passed, the vignetting divided out — is compared with the
//! aligned photos' (gains divided out, on a [`CubeMap`]) at rotations over the whole sphere. The
//! best-fitting exposure gain taken out, a place's misfit is the RMS difference relative to the
//! mean brightness, over where the aligned photos cover the view (between
//! [`super::MIN_COVER`] and [`super::MAX_COVER`] of it: the photo fills a gap), with a gain like
//! the aligned photos' ([`GAIN_SLACK`]). The best distinct places are climbed; the photo goes to
//! the best only when it fits closely ([`MAX_MISFIT`]) and clearly better than every place
//! further than [`BROAD_DEG`] from it, or where climbs around it end ([`MIN_RATIO`]). Under an even overcast the
//! brightness fits about as well anywhere, and the photo stays out. A place found so is good to a
//! fraction of a degree, not to the hundredths the detail gives: the caller reports the photo as
//! placed by its brightness alone and leaves it out of the band-passed refinement.

use glam::{DMat3, DVec3};

use super::relocate::{
    around, climb, cover_range, distinct_peaks, keep_best_eighth, rolls_about, sphere_grid, CubeMap,
};
use super::Moments;
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{angle_of, level_up};
use crate::imaging::image::Plane;

/// The best place's misfit (RMS difference / mean brightness) must be at most this. (On the
/// synthetic three-row sets, noise 2 levels, places found within half a degree misfit
/// 0.17–0.73 %; one 5.8° off under Storforsen's overcast misfit 1.0 %.)
pub const MAX_MISFIT: f64 = 0.008;

/// … and every place further than [`BROAD_DEG`] must misfit at least this many times as much.
pub const MIN_RATIO: f64 = 1.5;

/// The photo's gain must lie within the aligned photos' range widened by this factor each way:
/// a free gain lets a view of bright sky near the horizon fit a darker one far off, with a gain
/// no photo of the set has (Jordan Pond three-row seed 5: a sky view 145° off at gain 1.8, the
/// others 0.8–1.2).
pub const GAIN_SLACK: f64 = 1.25;

/// Places further apart than this (degrees) are rivals.
pub const BROAD_DEG: f64 = 3.0;

/// Climbs are started this far (degrees) around the best place, to find where its valley leads.
const PROBE_DEG: f64 = 8.0;

/// The rough search's grid of optical axes and rolls, degrees.
const GRID_DEG: f64 = 3.0;

/// Peaks of the rough search climbed.
const PEAKS: usize = 12;

/// Of those, climbed again finer.
const FINALISTS: usize = 4;

/// What [`place_by_shading`] looks at: every photo's reduced luminance with the vignetting
/// divided out (all of one size, `level` halvings of the full resolution), the aligned photos'
/// luminance gains (`gains`, relative to the base photo's), their rotations (world → camera;
/// those not `aligned` are ignored) and the intrinsics at full resolution.
pub struct ShadingInput<'a> {
    pub planes: &'a [Plane],
    pub gains: &'a [f64],
    pub rot: &'a [DMat3],
    pub aligned: &'a [bool],
    pub k: &'a Intrinsics,
    pub level: usize,
}

/// A place tried: the rotation (world → camera), the photo's gain relative to the aligned
/// photos there, and the misfit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadedPlace {
    pub rotation: DMat3,
    pub gain: f64,
    pub misfit: f64,
}

/// What [`place_by_shading`] found.
#[derive(Clone, Debug, PartialEq)]
pub enum Shading {
    /// One place fits closely and clearly better than any other.
    Placed(ShadedPlace),
    /// None fits closely, or another fits about as well.
    Unclear {
        best: Option<ShadedPlace>,
        rival: Option<ShadedPlace>,
    },
}

impl Shading {
    /// Why the photo stays out, in a photographer's words (`None` when placed).
    pub fn reason(&self) -> Option<String> {
        match self {
            Shading::Placed(_) => None,
            Shading::Unclear {
                best: Some(b),
                rival: Some(r),
            } if b.misfit <= MAX_MISFIT => Some(format!(
                "its brightness fits about as well in several places ({:.1} % and {:.1} % off)",
                100.0 * b.misfit,
                100.0 * r.misfit
            )),
            Shading::Unclear { best: Some(b), .. } => Some(format!(
                "its brightness fits nowhere closely (at best {:.1} % off)",
                100.0 * b.misfit
            )),
            Shading::Unclear { best: None, .. } => {
                Some("no place overlaps the aligned photos enough to compare".to_string())
            }
        }
    }
}

/// The aligned photos' gain-compensated luminance on a cube about the world, built once for the
/// photos sought (again when one is placed).
pub struct ShadingMap(CubeMap);

impl ShadingMap {
    /// Cells one reduced pixel apart (the planes are blurred about that much).
    pub fn new(inp: &ShadingInput) -> Self {
        let kl = inp.k.at_level(inp.level);
        let views: Vec<usize> = (0..inp.rot.len()).filter(|&j| inp.aligned[j]).collect();
        let sizes: Vec<(DMat3, usize, usize)> = views
            .iter()
            .map(|&j| (inp.rot[j], inp.planes[j].width, inp.planes[j].height))
            .collect();
        Self(CubeMap::of_views(&sizes, &kl, 1.0 / kl.f, |v, x, y| {
            let j = views[v];
            inp.planes[j]
                .bilinear(x, y)
                .map(|s| (s as f64 / inp.gains[j].max(1e-6)) as f32)
        }))
    }

    /// The misfit and gain of `samples` (camera rays and values) at rotation `r`, and the
    /// samples covered.
    fn fit(&self, samples: &[(DVec3, f64)], r: &DMat3) -> (f64, f64, usize) {
        let rt = r.transpose();
        let mut m = Moments::default();
        for &(ray, a) in samples {
            let b = self.0.at(rt * ray);
            if b.is_finite() {
                m.add(a, b as f64);
            }
        }
        if m.n < 8 || m.sbb <= 0.0 || m.sa <= 0.0 {
            return (f64::INFINITY, 0.0, m.n);
        }
        let gain = m.sab / m.sbb;
        let sse = (m.saa - m.sab * gain).max(0.0);
        ((sse / m.n as f64).sqrt() / (m.sa / m.n as f64), gain, m.n)
    }
}

/// Every `stride`-th pixel of `p` as (camera ray, value).
fn samples(p: &Plane, kl: &Intrinsics, stride: usize) -> Vec<(DVec3, f64)> {
    let mut out = Vec::new();
    for v in (0..p.height).step_by(stride) {
        for u in (0..p.width).step_by(stride) {
            out.push((kl.unproject(u as f64, v as f64), p.get(u, v) as f64));
        }
    }
    out
}

/// Photo `i` placed by its brightness against the aligned photos (module doc; `map` of them).
pub fn place_by_shading(inp: &ShadingInput, map: &ShadingMap, i: usize) -> Shading {
    let unclear = Shading::Unclear {
        best: None,
        rival: None,
    };
    let aligned: Vec<DMat3> = (0..inp.rot.len())
        .filter(|&j| inp.aligned[j])
        .map(|j| inp.rot[j])
        .collect();
    let Some(up) = level_up(aligned.iter().copied()) else {
        return unclear;
    };
    let kl = inp.k.at_level(inp.level);
    let p = &inp.planes[i];
    // (The cover's range widened by `slack` for the rough passes.)
    let sampled = |stride: usize, slack: f64| {
        let s = samples(p, &kl, stride);
        let cover = cover_range(s.len(), slack);
        (s, cover)
    };
    let (lo, hi) = (0..inp.rot.len())
        .filter(|&j| inp.aligned[j])
        .map(|j| inp.gains[j])
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), g| {
            (lo.min(g), hi.max(g))
        });
    let gains = lo / GAIN_SLACK..=hi * GAIN_SLACK;
    let place = |s: &[(DVec3, f64)], cover: &std::ops::RangeInclusive<usize>, r: DMat3| {
        let (misfit, gain, n) = map.fit(s, &r);
        (misfit.is_finite() && cover.contains(&n) && gains.contains(&gain)).then_some(ShadedPlace {
            rotation: r,
            gain,
            misfit,
        })
    };
    let grid = GRID_DEG.to_radians();
    let (s_rough, c_rough) = sampled(8, 0.05);
    let mut rough: Vec<(f64, DMat3)> = sphere_grid(up, grid, &rolls_about(&aligned, up, grid))
        .into_iter()
        .filter_map(|r| place(&s_rough, &c_rough, r).map(|p| (-p.misfit, r)))
        .collect();
    keep_best_eighth(&mut rough, 50 * PEAKS);
    let (s_mid, c_mid) = sampled(4, 0.0);
    let scored: Vec<(f64, DMat3)> = rough
        .into_iter()
        .filter_map(|(_, r)| place(&s_mid, &c_mid, r).map(|p| (-p.misfit, r)))
        .collect();
    // Each peak climbed on every fourth pixel from half a grid step; the best few distinct ones
    // again on every pixel, finer.
    let (s_fine, c_fine) = sampled(1, 0.0);
    let score_mid = |r: &DMat3| place(&s_mid, &c_mid, *r).map_or(f64::NEG_INFINITY, |p| -p.misfit);
    let score_fine =
        |r: &DMat3| place(&s_fine, &c_fine, *r).map_or(f64::NEG_INFINITY, |p| -p.misfit);
    let climbed: Vec<(f64, DMat3)> = distinct_peaks(scored, PEAKS)
        .into_iter()
        .map(|r0| {
            let (r, v) = climb(&score_mid, r0, grid / 2.0, grid / 2.0);
            (v, r)
        })
        .filter(|p| p.0.is_finite())
        .collect();
    let mut places: Vec<ShadedPlace> = distinct_peaks(climbed.clone(), FINALISTS)
        .into_iter()
        .filter_map(|r0| {
            let (r, _) = climb(&score_fine, r0, grid / 8.0, grid / 8.0);
            place(&s_fine, &c_fine, r)
        })
        .collect();
    places.sort_by(|a, b| a.misfit.total_cmp(&b.misfit));
    let Some(&best) = places.first() else {
        return unclear;
    };
    // Rivals: every peak climbed further than [`BROAD_DEG`] from the best, and the ends of climbs
    // started [`PROBE_DEG`] around it every way (a brightness that changes little along the row
    // is a long valley: they end elsewhere in it), against the best on the same pixels (every
    // fourth).
    let broad = BROAD_DEG.to_radians();
    let probes: Vec<(f64, DMat3)> = around(best.rotation, PROBE_DEG)
        .map(|r0| {
            let (r, v) = climb(&score_mid, r0, grid / 2.0, grid / 2.0);
            (v, r)
        })
        .filter(|p| p.0.is_finite())
        .collect();
    let rival = climbed
        .iter()
        .chain(&probes)
        .filter(|(_, r)| angle_of(*r * best.rotation.transpose()) > broad)
        .filter_map(|&(_, r)| place(&s_mid, &c_mid, r))
        .min_by(|a, b| a.misfit.total_cmp(&b.misfit));
    let best_mid = place(&s_mid, &c_mid, best.rotation).map_or(best.misfit, |p| p.misfit);
    // (Reported on the best's scale.)
    let rival = rival.map(|r| ShadedPlace {
        misfit: r.misfit * best.misfit / best_mid.max(1e-12),
        ..r
    });
    if best.misfit <= MAX_MISFIT && rival.is_none_or(|r| r.misfit >= MIN_RATIO * best.misfit) {
        Shading::Placed(best)
    } else {
        Shading::Unclear {
            best: Some(best),
            rival,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::{from_yaw_pitch_roll, quat_to_mat};

    /// Views 80 × 60 (60° wide) of a world whose brightness is `sky(direction)` (y down): a row
    /// of 8 at the horizon and 6 at 40° up, the rotations world → camera.
    fn views(sky: impl Fn(DVec3) -> f64) -> (Vec<Plane>, Vec<DMat3>, Intrinsics) {
        let k = Intrinsics::new(40.0 / 30f64.to_radians().tan(), 39.5, 29.5);
        let mut rot = Vec::new();
        for c in 0..8 {
            rot.push(quat_to_mat(from_yaw_pitch_roll(
                (c as f64 * 45.0).to_radians(),
                0.0,
                0.0,
            )));
        }
        for c in 0..6 {
            let (yaw, pitch) = (c as f64 * 60.0 + 10.0, 40.0 + (c % 2) as f64 * 3.0);
            rot.push(quat_to_mat(from_yaw_pitch_roll(
                yaw.to_radians(),
                pitch.to_radians(),
                1f64.to_radians(),
            )));
        }
        let planes = rot
            .iter()
            .map(|r| {
                Plane::from_fn(80, 60, |u, v| {
                    let d = (r.transpose() * k.unproject(u as f64, v as f64)).normalize();
                    sky(d) as f32
                })
            })
            .collect();
        (planes, rot, k)
    }

    fn place(sky: impl Fn(DVec3) -> f64, held: usize, gain: f64) -> (Shading, DMat3) {
        let (mut planes, rot, k) = views(sky);
        planes[held].data.iter_mut().for_each(|v| *v *= gain as f32);
        let aligned: Vec<bool> = (0..rot.len()).map(|j| j != held).collect();
        let gains = vec![1.0; rot.len()];
        let inp = ShadingInput {
            planes: &planes,
            gains: &gains,
            rot: &rot,
            aligned: &aligned,
            k: &k,
            level: 0,
        };
        let map = ShadingMap::new(&inp);
        (place_by_shading(&inp, &map, held), rot[held])
    }

    /// A clear sky: darker upwards, lighter towards the sun (at yaw 90°, 20° up).
    fn clear(d: DVec3) -> f64 {
        let sun = DVec3::new(20f64.to_radians().cos(), -20f64.to_radians().sin(), 0.0);
        100.0 + 60.0 * d.y + 50.0 * d.dot(sun).max(0.0).powi(4)
    }

    #[test]
    fn a_plain_view_of_a_shaded_sky_goes_where_its_brightness_fits_with_its_gain() {
        // (Views 9 and 10 look 20° and 40° from the sun's azimuth.)
        for held in [9, 10] {
            let (found, truth) = place(clear, held, 1.1);
            let Shading::Placed(p) = found else {
                panic!("view {held} not placed: {found:?}");
            };
            let off = angle_of(p.rotation * truth.transpose()).to_degrees();
            assert!(off < 0.5, "view {held} placed {off:.2}° off");
            assert!((p.gain - 1.1).abs() < 0.02, "gain {}", p.gain);
        }
    }

    #[test]
    fn away_from_the_sun_where_the_sky_is_alike_all_along_the_row_a_plain_view_stays_out() {
        let (found, _) = place(clear, 12, 1.0);
        let Shading::Unclear { rival, .. } = &found else {
            panic!("placed: {found:?}");
        };
        assert!(rival.is_some(), "{found:?}");
    }

    #[test]
    fn under_an_even_overcast_a_plain_view_stays_out() {
        let (found, _) = place(|d| 150.0 + 2.0 * d.y, 10, 1.0);
        assert!(matches!(found, Shading::Unclear { .. }), "{found:?}");
        assert!(found.reason().is_some());
    }

    #[test]
    fn a_gain_unlike_the_others_is_not_taken() {
        // The same view 1.8 times brighter than any other: not this sky.
        let (found, _) = place(clear, 9, 1.8);
        assert!(matches!(found, Shading::Unclear { .. }), "{found:?}");
    }
}
