//! Coarse pairwise search: the wide basin in front of the dense alignment.
//!
//! The global LM of [`crate::align`] converges from ~2° / 5 % initial error. This module brings the
//! cameras there from ~10° per photo and ±25 % focal length, and finds photos that cannot be placed:
//!
//! 1. **Pairwise search** on the coarsest pyramid level: for each adjacent pair (a, b) the relative
//!    rotation is searched exhaustively, one level pixel apart, over a box of ±2·`range_deg` (two
//!    photos each off by up to R are off by up to 2R relative to each other). The frame of the
//!    search is camera a, centred on the overlap: `c` is the ray of the centroid `x_c` of a's
//!    pixels that land in b at the initial rotations. A candidate is `(d, ρ)`: the overlap shifted
//!    by `d` level pixels in a's image (yaw/pitch) and rolled by ρ about `c`; its relative rotation is
//!    `M = M₀ R(c, ρ) T(d)`, with `M₀ = R_b R_aᵀ` initially and `T(d)` the smallest rotation taking
//!    `c` to the ray of `x_c + d`. b is warped into a's frame once per roll on a padded canvas; the
//!    shifts are translations of that canvas. The score is the zero-normalised cross-correlation
//!    (ZNCC, insensitive to gain and offset) of band-passed luminance over the overlap; candidates
//!    with less than half the largest overlap found are not considered (a tiny overlap correlates
//!    by chance). The peak's significance is its height above the mean of the rest of the surface
//!    in standard deviations of it.
//! 2. **Local refinement** of the best candidate: a few pairwise LM steps with
//!    [`correlation::accumulate_pair`](crate::correlation::accumulate_pair) on the two coarsest
//!    levels (a held, b moving).
//! 3. **Focal length** from loop consistency: each refined pair becomes point correspondences; at a
//!    trial focal length they give a relative rotation (a small Wahba fit), and the robust rotation
//!    averaging leaves a loop residual. A wrong focal length makes the measured angles between
//!    photos too small or too large, so loops (a 360° row above all) do not close; the focal length
//!    with the least residual wins (2 % steps, then a parabola). Steps 1–3 run at focal lengths
//!    10 % apart over the range (a search 25 % off biases the loops too); the one whose pairs agree
//!    best is kept and searched again at its estimate.
//! 4. **Rotation averaging**: a maximum-weight spanning tree from the base image, then iterative
//!    Gauss–Newton in the tangent space (weights from the scores, Cauchy-robust), then pairs whose
//!    measurement disagrees with the averaged rotations are rejected and the inliers re-solved.
//!    The base image keeps its rotation (the gauge).
//! 5. **Resection**: each photo again, alone against its neighbours held at the averaged
//!    rotations (first the base, re-setting the gauge when it moved), by an exhaustive search of
//!    its rotation scored by the pooled ZNCC of all its overlaps, then LM. Pooled, the overlaps pin
//!    a photo whose pairwise peaks are each weak or chance (the plain-sky views).
//! 6. **Placement**: a textured photo none of whose pairs gives a significant peak that agrees with
//!    the averaged rotations cannot be placed (it does not belong to the set, or its overlaps
//!    have nothing in common with its neighbours'); it keeps its initial rotation and the caller
//!    drops its pairs. Photos with little texture are not judged (they stay weakly constrained).
//!    Last, a residual check at the placed rotations rejects a photo whose band-passed luminance
//!    explains none of its neighbours'; up to two more rounds of resection without the rejected
//!    photos judge them again (a stranger still in pulls its neighbours off, which then fail too).
//! 7. **Revisit** ([`revisit`]), after the fine alignment of the placed photos: a held-out
//!    photo that, resected against them, now explains a neighbour comes back; a textured photo
//!    none of whose overlaps its neighbours explain (it sits in a wrong minimum) is resected again
//!    against them, now accurate; a weakly textured one (plain sky) is placed by LM of the fine
//!    objective alone against them from several starts, and goes where most starts end (the
//!    correct minimum has the widest basin once the neighbours are right: on Jordan Pond the sky
//!    view comes back from 12° off, which its correlation peaks cannot do). Then the caller runs
//!    the coarse-to-fine schedule once more, if a photo moved, and keeps whichever pass explains
//!    the photos better.
//! 8. **Relocation** ([`relocate`]), after the dense alignment: a photo still left out (too
//!    little detail for the features, or lining up with no neighbour) is searched for over the
//!    whole sphere against the aligned photos, and placed only where it lines up clearly better
//!    than anywhere else.
//! 9. **Shading** ([`place_by_shading`]), last: a plain photo still left out (sky with no detail)
//!    is placed by its brightness alone, where that fits closely and clearly better than anywhere
//!    else — approximate, and reported so.

mod averaging;
mod focal;
mod placement;
mod relocate;
mod resect;
mod revisit;
mod search;
mod shading;
mod stages;

pub use averaging::average_rotations;
pub use relocate::{
    relocate, Place, RelocateInput, Relocation, SearchMaps, MARGIN, MAX_COVER, MIN_COVER, MIN_ZNCC,
};
pub(crate) use resect::place_alone;
pub use revisit::{revisit, Revisit, RevisitInput};
pub use shading::{place_by_shading, ShadedPlace, Shading, ShadingInput, ShadingMap};

use focal::*;
use placement::*;
use resect::*;
use search::*;

use glam::DMat3;

use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::Quat;
use crate::imaging::pyramid::Pyramid;

/// Settings of the coarse stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoarseOptions {
    /// Largest initial rotation error of a photo, degrees (the pairwise box is twice this).
    pub range_deg: f64,
    /// Relative range of the focal-length search: `f / (1 + r) … f (1 + r)` (0: keep f).
    pub focal_range: f64,
    /// The image whose rotation is the gauge.
    pub base_image: usize,
}

/// One candidate relative rotation of a pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// `R_b R_aᵀ` at the focal length of the search, after local refinement.
    pub relative: DMat3,
    /// ZNCC of the search peak.
    pub zncc: f64,
    /// Full-resolution correspondences `[u_a, v_a, u_b, v_b]` of the warp on the overlap.
    pub corr: Vec<[f64; 4]>,
}

/// One pair's search result: its distinct peaks, best first, and the one in use.
#[derive(Clone, Debug, PartialEq)]
pub struct PairMatch {
    pub pair: [usize; 2],
    pub candidates: Vec<Candidate>,
    pub chosen: usize,
}

impl PairMatch {
    fn cand(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// A clear correlation peak: the ZNCC of unrelated band-passed images stays mostly below 0.5
    /// over the overlap of a coarse level.
    pub fn is_significant(&self) -> bool {
        self.candidates[0].zncc >= 0.5
    }
}

/// One relative-rotation measurement for [`average_rotations`]: `relative ≈ R_b R_aᵀ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    pub a: usize,
    pub b: usize,
    pub relative: DMat3,
    pub weight: f64,
}

/// Result of [`average_rotations`].
#[derive(Clone, Debug, PartialEq)]
pub struct Averaged {
    /// World→camera rotations.
    pub rotations: Vec<DMat3>,
    /// Per measurement, the angle (radians) between it and the averaged rotations.
    pub residual: Vec<f64>,
    /// Per measurement, whether it was kept as an inlier.
    pub inlier: Vec<bool>,
    /// Bounded robust cost `Σ w r²/(r² + scale²)` of the weighted measurements at the end.
    pub cost: f64,
}

/// What the coarse stage found.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarseReport {
    pub rotations: Vec<Quat>,
    pub focal: f64,
    /// Per image: why it cannot be placed, or `None`.
    pub unplaced: Vec<Option<String>>,
    pub pairs_searched: usize,
    pub pairs_significant: usize,
    pub pairs_consistent: usize,
    /// Wall seconds of the stage (0 in wasm, which has no clock here).
    pub wall_s: f64,
    /// What the revisit after the first pass changed (empty until then).
    pub revisited: Revisit,
}

/// Why a weakly textured photo is held out of the first pass (its pairwise peaks are chance);
/// [`revisit`] places it once its neighbours are aligned.
pub const TOO_WEAK: &str = "too little texture to place it from so far off; give a closer start";

/// Why a photo the residual check rejects is held out.
const UNEXPLAINED: &str =
    "nothing in it matches its neighbours at any rotation tried (not part of the scene?)";

/// Runs the coarse stage (module doc) on `pairs` from rotations `q0` and intrinsics `k`. Images
/// with `free[i] == false` (textureless, held by the caller) and their pairs are left out.
///
/// Two passes: the first searches every pair over ±2·range from `q0`; the second searches again
/// the pairs of images the first could not place by consensus, from the averaged rotations of
/// their placed neighbours (see [`stages`]).
pub fn coarse_align(
    pyramids: &[Pyramid],
    pairs: &[[usize; 2]],
    q0: &[Quat],
    k: &Intrinsics,
    free: &[bool],
    opts: &CoarseOptions,
) -> CoarseReport {
    #[cfg(not(target_arch = "wasm32"))]
    let t0 = std::time::Instant::now();
    let s = stages::Search::new(pyramids, pairs, q0, k, free, opts);
    // Steps 1–3: the first pass, with the focal length from loop consistency.
    let (mut index, mut matches, f) = s.first_pass(opts.focal_range.clamp(0.0, 1.0));
    let kf = Intrinsics { f, ..*k };
    // Step 4 and the second pass.
    let init1 = s.second_pass(&kf, &mut index, &mut matches);
    let meas = measure(&matches, &kf);
    let avg = average_rotations(&init1, &meas, opts.base_image, 1f64.to_radians());
    // Step 6, then 5 with the residual check.
    let tex = s.texture();
    let placed = s.place_by_consensus(&matches, &meas, &avg, &init1, &tex);
    let (rotations, unplaced) = s.resect_and_judge(placed, &init1, &kf, &tex);
    #[cfg(not(target_arch = "wasm32"))]
    let wall_s = t0.elapsed().as_secs_f64();
    #[cfg(target_arch = "wasm32")]
    let wall_s = 0.0;
    CoarseReport {
        rotations,
        focal: f,
        unplaced,
        pairs_searched: matches.len(),
        pairs_significant: matches.iter().filter(|p| p.is_significant()).count(),
        pairs_consistent: matches
            .iter()
            .zip(&avg.inlier)
            .filter(|(p, &ok)| ok && p.is_significant())
            .count(),
        wall_s,
        revisited: Revisit::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::{axis_angle, exp_so3, log_so3, quat_to_mat};
    use crate::synth::Rng;
    use glam::DVec3;

    fn random_rotations(n: usize, seed: u64) -> Vec<DMat3> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| axis_angle(rng.unit_vector(), 3.0 * rng.uniform()))
            .collect()
    }

    /// A ring with chords: every image paired with the next two.
    fn ring_measurements(truth: &[DMat3]) -> Vec<Measurement> {
        let n = truth.len();
        (0..n)
            .flat_map(|i| [(i, (i + 1) % n), (i, (i + 2) % n)])
            .map(|(a, b)| Measurement {
                a,
                b,
                relative: truth[b] * truth[a].transpose(),
                weight: 1.0,
            })
            .collect()
    }

    fn max_err_deg(est: &[DMat3], truth: &[DMat3]) -> f64 {
        est.iter()
            .zip(truth)
            .map(|(e, t)| crate::geometry::rotation::angle_of(e.transpose() * *t).to_degrees())
            .fold(0.0, f64::max)
    }

    /// `truth` with every rotation but the base's (the gauge) turned by `angle` radians about a
    /// random axis.
    fn perturbed(truth: &[DMat3], rng: &mut Rng, angle: f64) -> Vec<DMat3> {
        truth
            .iter()
            .enumerate()
            .map(|(i, t)| {
                if i == 0 {
                    *t
                } else {
                    axis_angle(rng.unit_vector(), angle) * *t
                }
            })
            .collect()
    }

    #[test]
    fn exact_relative_rotations_give_the_exact_absolute_ones() {
        let truth = random_rotations(10, 1);
        let meas = ring_measurements(&truth);
        // Start 20° off everywhere but at the base (the gauge).
        let mut rng = Rng::new(9);
        let init = perturbed(&truth, &mut rng, 0.35);
        let avg = average_rotations(&init, &meas, 0, 0.01);
        assert!(max_err_deg(&avg.rotations, &truth) < 1e-7);
        assert!(avg.inlier.iter().all(|&b| b));
        assert_eq!(avg.rotations[0], truth[0]);
    }

    #[test]
    fn one_corrupted_pair_is_rejected() {
        let truth = random_rotations(10, 2);
        let mut meas = ring_measurements(&truth);
        // Noise of 0.05° on every measurement, and one pair 15° wrong.
        let mut rng = Rng::new(3);
        for m in &mut meas {
            m.relative = axis_angle(rng.unit_vector(), 0.05f64.to_radians()) * m.relative;
        }
        meas[5].relative = axis_angle(DVec3::new(0.3, 1.0, -0.2), 0.26) * meas[5].relative;
        meas[5].weight = 2.0;
        let avg = average_rotations(&truth, &meas, 0, 0.5f64.to_radians());
        assert!(!avg.inlier[5]);
        assert_eq!(avg.inlier.iter().filter(|&&b| !b).count(), 1);
        assert!(max_err_deg(&avg.rotations, &truth) < 0.1);
    }

    #[test]
    fn a_quarter_of_outliers_from_a_10_degree_start() {
        let truth = random_rotations(28, 5);
        let n = truth.len();
        let mut rng = Rng::new(11);
        let mut meas: Vec<Measurement> = (0..n)
            .flat_map(|i| [(i, (i + 1) % n), (i, (i + 3) % n), (i, (i + 7) % n)])
            .map(|(a, b)| Measurement {
                a,
                b,
                relative: axis_angle(rng.unit_vector(), 0.1f64.to_radians())
                    * truth[b]
                    * truth[a].transpose(),
                weight: 0.5 + 0.4 * rng.uniform(),
            })
            .collect();
        let mut bad = vec![false; meas.len()];
        for (i, m) in meas.iter_mut().enumerate() {
            if i % 4 == 1 {
                m.relative = axis_angle(
                    rng.unit_vector(),
                    (10.0 + 20.0 * rng.uniform()).to_radians(),
                ) * m.relative;
                m.weight = 0.9;
                bad[i] = true;
            }
        }
        let init = perturbed(&truth, &mut rng, 0.17);
        let avg = average_rotations(&init, &meas, 0, 0.5f64.to_radians());
        let err = max_err_deg(&avg.rotations, &truth);
        let wrong = avg
            .inlier
            .iter()
            .zip(&bad)
            .filter(|(i, b)| **i == **b)
            .count();
        assert!(wrong <= 1, "misclassified {wrong}");
        assert!(err < 0.5, "{err}");
    }

    #[test]
    fn log_and_exp_are_inverse() {
        let phi = DVec3::new(0.3, -1.2, 0.5);
        assert!((log_so3(exp_so3(phi)) - phi).length() < 1e-12);
        assert!(log_so3(DMat3::IDENTITY).length() < 1e-15);
    }

    #[test]
    fn wahba_fit_recovers_a_rotation_from_its_correspondences() {
        let k = Intrinsics::centred(300.0, 320, 240);
        let m = axis_angle(DVec3::new(0.1, 1.0, 0.05), 0.3);
        let corr = correspondences(m, &k, 320, 240);
        assert!(corr.len() > 10);
        let fit = fit_relative(&corr, &k, DMat3::IDENTITY);
        assert!(crate::geometry::rotation::angle_of(fit.transpose() * m) < 1e-9);
    }

    #[test]
    fn resection_recovers_a_photo_8_degrees_off_from_its_neighbours() {
        use crate::graph::grid::Grid;
        use crate::imaging::pyramid::BandPass;
        use crate::synth::{synth_set, ProceduralScene, SynthOptions};
        let opts = SynthOptions {
            width: 320,
            height: 240,
            hfov_deg: 60.0,
            ..Default::default()
        };
        let grid = Grid::parse("0:12").unwrap();
        let set = synth_set(&ProceduralScene { seed: 4 }, &grid, &opts).unwrap();
        let pyr: Vec<Pyramid> = set
            .images
            .iter()
            .map(|im| Pyramid::build(&im.luminance(), 4, BandPass::default()))
            .collect();
        let truth: Vec<DMat3> = set.truth.images.iter().map(|e| quat_to_mat(e.q)).collect();
        let k = set.truth.intrinsics;
        let mut rot = truth.clone();
        rot[5] = axis_angle(DVec3::new(0.3, -1.0, 0.4).normalize(), 8f64.to_radians()) * truth[5];
        let (at_truth, _) = joint_zncc(&pyr, 5, truth[5], &[4, 6], &rot, &k.at_level(2), 2, 1);
        let (at_start, _) = joint_zncc(&pyr, 5, rot[5], &[4, 6], &rot, &k.at_level(2), 2, 1);
        assert!(at_truth > 0.9 && at_start < 0.5, "{at_truth} {at_start}");
        let (r, s) = resect(&pyr, 5, &[4, 6], &rot, &[rot[5]], &k, 10f64.to_radians()).unwrap();
        let err = crate::geometry::rotation::angle_of(r * truth[5].transpose()).to_degrees();
        assert!(err < 0.1, "{err}°");
        assert!(s > 0.9, "{s}");
    }
}
