//! Finite-difference checks of every derivative, and the fast path against the reference.

use super::*;
use crate::geometry::rotation::{from_yaw_pitch_roll, normalize};
use crate::geometry::Lens;
use crate::imaging::image::Plane;

/// A smooth image with exact analytic gradient, so finite differences of the objective test the
/// Jacobian chain and not the gradient filter.
fn smooth_plane(w: usize, h: usize, phase: f32) -> GradPlane {
    // Low frequencies: the bilinear interpolant's slope then equals the analytic gradient to <1 %.
    let fu = |u: f32, v: f32| {
        (u * 0.03 + phase).sin() * (v * 0.02).cos() + 0.5 * (0.015 * (u + 2.0 * v)).sin()
    };
    let du = |u: f32, v: f32| {
        0.03 * (u * 0.03 + phase).cos() * (v * 0.02).cos() + 0.0075 * (0.015 * (u + 2.0 * v)).cos()
    };
    let dv = |u: f32, v: f32| {
        -0.02 * (u * 0.03 + phase).sin() * (v * 0.02).sin() + 0.015 * (0.015 * (u + 2.0 * v)).cos()
    };
    let val = Plane::from_fn(w, h, |u, v| fu(u as f32, v as f32));
    let gx = Plane::from_fn(w, h, |u, v| du(u as f32, v as f32));
    let gy = Plane::from_fn(w, h, |u, v| dv(u as f32, v as f32));
    GradPlane::new(&val, &gx, &gy)
}

/// A small source view whose every pixel lands well inside a large target view, so the set of
/// terms cannot change under the finite-difference bumps.
fn setup() -> (GradPlane, GradPlane, Quat, Quat, Intrinsics) {
    setup_lens(0.0, 0.0)
}

/// The pinhole lens and a barrel one with both coefficients, for the FD tests.
const LENSES: [(f64, f64); 2] = [(0.0, 0.0), (-0.07, 0.015)];

fn setup_lens(k1: f64, k2: f64) -> (GradPlane, GradPlane, Quat, Quat, Intrinsics) {
    setup_projection(k1, k2, Lens::Rectilinear)
}

/// [`setup_lens`] through the projection `lens`.
fn setup_projection(
    k1: f64,
    k2: f64,
    lens: Lens,
) -> (GradPlane, GradPlane, Quat, Quat, Intrinsics) {
    let k = Intrinsics {
        k1,
        k2,
        lens,
        ..Intrinsics::new(150.0, 80.3, 59.1)
    };
    let qa = from_yaw_pitch_roll(0.05, 0.02, 0.01);
    let qb = from_yaw_pitch_roll(0.05 - 0.45, 0.02 + 0.4, 0.03);
    // A fisheye's target: a plane whose bilinear interpolant is exact (its slope is the stored
    // gradient), so the check is of the warp's derivatives alone; the smooth plane's 1 %
    // interpolation error does not cancel in a fisheye's smaller gradient sums.
    let target = if lens.is_rectilinear() {
        smooth_plane(480, 360, 1.3)
    } else {
        let val = Plane::from_fn(480, 360, |u, v| 0.01 * u as f32 - 0.007 * v as f32);
        let gx = Plane::from_fn(480, 360, |_, _| 0.01);
        let gy = Plane::from_fn(480, 360, |_, _| -0.007);
        GradPlane::new(&val, &gx, &gy)
    };
    (smooth_plane(160, 120, 0.0), target, qa, qb, k)
}

fn one_way(
    pa: &GradPlane,
    pb: &GradPlane,
    qa: Quat,
    qb: Quat,
    k: &Intrinsics,
    level: usize,
) -> PairSystem {
    PairSystem {
        ab: accumulate_direction(pa, pb, qa, qb, k, level, &ALL),
        ba: DirectionSums::default(),
    }
}

/// Every derivative, k1 and k2 included.
const ALL: TermOptions = TermOptions {
    stride: 1,
    intrinsics: true,
    principal_point: true,
    margin: 0,
    distortion: RadialTerms::K1K2,
    zoom: false,
    huber_delta: f32::INFINITY,
};

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-9)
}

#[test]
fn every_source_pixel_is_a_term_in_the_fd_setup() {
    for (k1, k2) in LENSES {
        let (pa, pb, qa, qb, k) = setup_lens(k1, k2);
        assert_eq!(one_way(&pa, &pb, qa, qb, &k, 0).count(), 160 * 120);
    }
}

#[test]
fn quaternion_gradient_matches_finite_differences() {
    let (pa, pb, qa, qb, k) = setup();
    let blocks = one_way(&pa, &pb, qa, qb, &k, 0).quaternion_blocks(qa, qb);
    // dE/dq = 2 Σ e ∂e/∂q = 2 G, on raw (non-normalised) quaternion components.
    for which in 0..2 {
        for c in 0..4 {
            let h = 1e-4;
            let bump = |s: f64| {
                let (mut a, mut b) = (qa, qb);
                if which == 0 {
                    a[c] += s;
                } else {
                    b[c] += s;
                }
                one_way(&pa, &pb, a, b, &k, 0).sse()
            };
            let fd = (bump(h) - bump(-h)) / (2.0 * h);
            let an = 2.0
                * if which == 0 {
                    blocks.g_a[c]
                } else {
                    blocks.g_b[c]
                };
            let scale = blocks.g_a.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(
                (fd - an).abs() < 0.01 * 2.0 * scale,
                "q{which}[{c}]: fd {fd} vs {an}"
            );
        }
    }
}

#[test]
fn tangent_gradient_and_hessian_match_finite_differences() {
    for (k1, k2) in LENSES {
        tangent_fd(k1, k2);
    }
}

fn tangent_fd(k1: f64, k2: f64) {
    tangent_fd_through(k1, k2, Lens::Rectilinear)
}

fn tangent_fd_through(k1: f64, k2: f64, lens: Lens) {
    use crate::geometry::rotation::retract;
    let (pa, pb, qa, qb, k) = setup_projection(k1, k2, lens);
    let sys = one_way(&pa, &pb, qa, qb, &k, 0);
    let (g_a, g_b, _, _, h_bb) = sys.rotation_blocks();
    // H = Σ j jᵀ with j from central differences of the residual vector.
    let mut jac = Vec::new();
    for axis in 0..3 {
        let mut t = DVec3::ZERO;
        t[axis] = 1e-4;
        let rp = residuals_direction(&pa, &pb, qa, retract(qb, t), &k, 0, 1);
        let rm = residuals_direction(&pa, &pb, qa, retract(qb, -t), &k, 0, 1);
        jac.push(
            rp.iter()
                .zip(&rm)
                .map(|(p, m)| (p.unwrap() - m.unwrap()) as f64 / 2e-4)
                .collect::<Vec<_>>(),
        );
    }
    for r in 0..3 {
        for c in 0..3 {
            let fd: f64 = jac[r].iter().zip(&jac[c]).map(|(x, y)| x * y).sum();
            let scale = h_bb.col(r)[r].max(h_bb.col(c)[c]);
            assert!(
                (fd - h_bb.col(c)[r]).abs() < 0.02 * scale,
                "H[{r}][{c}]: fd {fd} vs {}",
                h_bb.col(c)[r]
            );
        }
    }
    for axis in 0..3 {
        let mut t = DVec3::ZERO;
        t[axis] = 1e-4;
        let e = |a: Quat, b: Quat| one_way(&pa, &pb, a, b, &k, 0).sse();
        let fd_b = (e(qa, retract(qb, t)) - e(qa, retract(qb, -t))) / 2e-4;
        let fd_a = (e(retract(qa, t), qb) - e(retract(qa, -t), qb)) / 2e-4;
        assert!(
            rel_close(fd_b, 2.0 * g_b[axis], 0.01),
            "{lens} b axis {axis}: {fd_b} vs {}",
            2.0 * g_b[axis]
        );
        assert!(
            rel_close(fd_a, 2.0 * g_a[axis], 0.01),
            "{lens} a axis {axis}: {fd_a} vs {}",
            2.0 * g_a[axis]
        );
    }
}

#[test]
fn intrinsics_gradient_matches_finite_differences() {
    for (k1, k2) in LENSES {
        intrinsics_fd(k1, k2);
    }
}

fn intrinsics_fd(k1: f64, k2: f64) {
    intrinsics_fd_through(k1, k2, Lens::Rectilinear)
}

fn intrinsics_fd_through(k1: f64, k2: f64, lens: Lens) {
    let (pa, pb, qa, qb, k) = setup_projection(k1, k2, lens);
    let n = if k.has_distortion() { N_INTRINSICS } else { 3 };
    for level in [0usize, 1] {
        // The same level-`level` camera for every level, so the support stays inside.
        let s = 2f64.powi(level as i32);
        let k = Intrinsics {
            f: k.f * s,
            cx: (k.cx + 0.5) * s - 0.5,
            cy: (k.cy + 0.5) * s - 0.5,
            ..k
        };
        let sys = one_way(&pa, &pb, qa, qb, &k, level);
        assert_eq!(sys.count(), 160 * 120);
        for c in 0..n {
            let h = if c < 3 { 2e-2 } else { 2e-4 };
            let bump = |s: f64| {
                let mut kk = k;
                match c {
                    0 => kk.f += s,
                    1 => kk.cx += s,
                    2 => kk.cy += s,
                    3 => kk.k1 += s,
                    _ => kk.k2 += s,
                }
                one_way(&pa, &pb, qa, qb, &kk, level).sse()
            };
            let fd = (bump(h) - bump(-h)) / (2.0 * h);
            let an = 2.0 * sys.ab.g_int[c];
            assert!(
                rel_close(fd, an, 0.01),
                "{lens} k1 {k1} level {level} param {c}: fd {fd} vs {an}"
            );
        }
    }
}

/// Every fisheye projection, with and without distortion: the rotation gradient and
/// Gauss–Newton Hessian, and the gradient of f, cx, cy (k1, k2) at two levels, against finite
/// differences of the objective (the per-pixel path, [`accumulate_direction_reference`]).
#[test]
fn every_lens_gradients_match_finite_differences() {
    for lens in &Lens::ALL[1..] {
        for (k1, k2) in LENSES {
            let (pa, pb, qa, qb, k) = setup_projection(k1, k2, *lens);
            assert_eq!(
                one_way(&pa, &pb, qa, qb, &k, 0).count(),
                160 * 120,
                "{lens}"
            );
            tangent_fd_through(k1, k2, *lens);
            intrinsics_fd_through(k1, k2, *lens);
        }
    }
}

/// A fisheye's pass is not the pinhole's: through the lens the same cameras give other terms.
#[test]
fn a_fisheye_pass_differs_from_the_pinhole_pass() {
    let (pa, pb, qa, qb, k) = setup_projection(0.0, 0.0, Lens::Equisolid);
    let fish = one_way(&pa, &pb, qa, qb, &k, 0).sse();
    let pin = one_way(&pa, &pb, qa, qb, &k.with_lens(Lens::Rectilinear), 0).sse();
    assert!((fish - pin).abs() > 1e-3 * pin.abs(), "{fish} vs {pin}");
}

#[test]
fn hessian_is_gauss_newton_outer_product_and_tangent() {
    let (pa, pb, qa, qb, k) = setup();
    let sys = accumulate_pair(&pa, &pb, qa, qb, &k, 0, &TermOptions::default());
    let blocks = sys.quaternion_blocks(qa, qb);
    // ∂e/∂q ⊥ q, so H q = 0 and G·q = 0.
    let qa_n = normalize(qa).unwrap();
    let hq: f64 = (0..4).map(|c| blocks.h_aa[0][c] * qa_n[c]).sum();
    let gq: f64 = (0..4).map(|c| blocks.g_a[c] * qa_n[c]).sum();
    assert!(hq.abs() < 1e-6 * blocks.h_aa[1][1].abs().max(1.0));
    assert!(gq.abs() < 1e-6 * blocks.g_a.iter().map(|v| v.abs()).sum::<f64>().max(1.0));
    assert!(sys.ab.count > 1000);
}

/// Two overlapping views of the procedural scene through a lens with distortion `k1, k2`
/// (partial overlap: many pixels leave b), as pyramids; the estimate is off by 3 % in f and
/// 0.01 in k1.
fn scene_pair_lens(k1: f64, k2: f64) -> (Vec<GradPlane>, Vec<GradPlane>, Quat, Quat, Intrinsics) {
    use crate::imaging::pyramid::{BandPass, Pyramid};
    use crate::synth::{render_view, ProceduralScene};
    let scene = ProceduralScene { seed: 3 };
    let k = Intrinsics {
        k1,
        k2,
        ..Intrinsics::from_hfov(60.0, 200, 150).unwrap()
    };
    let qa = from_yaw_pitch_roll(0.1, 0.05, 0.02);
    let qb = from_yaw_pitch_roll(0.1 + 0.45, 0.05 - 0.2, -0.03);
    let pyr = |q| {
        let img = render_view(&scene, q, &k, 200, 150, 1);
        Pyramid::build(&img.luminance(), 2, BandPass::default()).levels
    };
    // Rotations slightly off the truth, as during an alignment.
    let qb_est = crate::geometry::rotation::retract(qb, DVec3::new(0.004, -0.003, 0.002));
    let k_est = Intrinsics {
        f: k.f * 1.03,
        k1: if k1 != 0.0 { k1 + 0.01 } else { 0.0 },
        ..k
    };
    (pyr(qa), pyr(qb), qa, qb_est, k_est)
}

fn assert_sums_close(fast: &DirectionSums, slow: &DirectionSums, what: &str) {
    // Terms whose warped point is within float rounding of the window's edge may differ.
    let dc = (fast.count as i64 - slow.count as i64).abs();
    assert!(dc <= 2, "{what}: count {} vs {}", fast.count, slow.count);
    let tol = 1e-4 + 3.0 * dc as f64 / slow.count.max(1) as f64;
    let close = |a: f64, b: f64, scale: f64, name: &str| {
        assert!(
            (a - b).abs() <= tol * scale.max(1e-30),
            "{what} {name}: fast {a} vs reference {b} (scale {scale})"
        );
    };
    close(fast.sse, slow.sse, slow.sse, "sse");
    let hs = (0..3).map(|i| slow.h_rot.col(i)[i]).fold(0.0, f64::max);
    let gs = (slow.sse * hs).sqrt();
    for c in 0..3 {
        close(fast.g_rot[c], slow.g_rot[c], gs, "g_rot");
        for r in 0..3 {
            close(fast.h_rot.col(c)[r], slow.h_rot.col(c)[r], hs, "h_rot");
        }
    }
    // Per-entry scales: f/c and k derivatives differ by orders of magnitude.
    let is: [f64; NI] = std::array::from_fn(|i| slow.h_int[i][i]);
    for c in 0..NI {
        close(
            fast.g_int[c],
            slow.g_int[c],
            (slow.sse * is[c]).sqrt(),
            "g_int",
        );
        for d in 0..NI {
            close(
                fast.h_int[c][d],
                slow.h_int[c][d],
                (is[c] * is[d]).sqrt(),
                "h_int",
            );
        }
        for r in 0..3 {
            close(
                fast.h_rot_int[c][r],
                slow.h_rot_int[c][r],
                (hs * is[c]).sqrt(),
                "h_rot_int",
            );
        }
    }
}

#[test]
fn fast_path_equals_the_reference_implementation() {
    // Pinhole; pinhole with the k derivatives (distorted path at k = 0); barrel; pincushion.
    // (k1 = −0.05 takes one Newton step, the others three.)
    use RadialTerms::{None, K1, K1K2};
    for (k1, k2, distortion) in [
        (0.0, 0.0, None),
        (0.0, 0.0, K1K2),
        (-0.05, 0.0, K1),
        (-0.12, 0.02, K1K2),
        (0.08, 0.0, None),
    ] {
        fast_equals_reference(k1, k2, distortion);
    }
}

fn fast_equals_reference(k1: f64, k2: f64, distortion: RadialTerms) {
    let (pa, pb, qa, qb, k) = scene_pair_lens(k1, k2);
    for level in [0usize, 1] {
        // A Huber δ near the residuals' RMS, so both branches of the robust cost occur.
        let plain_opts = TermOptions {
            distortion,
            ..Default::default()
        };
        let plain = accumulate_direction(&pa[level], &pb[level], qa, qb, &k, level, &plain_opts);
        let rms = (plain.sse / plain.count as f64).sqrt() as f32;
        for (stride, margin, intrinsics, principal_point, huber_delta) in [
            (1, 0, true, true, f32::INFINITY),
            (1, 3, true, true, f32::INFINITY),
            (2, 0, false, true, f32::INFINITY),
            (3, 2, true, true, f32::INFINITY),
            (1, 0, true, true, rms),
            (2, 1, false, true, rms),
            (1, 0, true, false, f32::INFINITY),
            (2, 1, true, false, rms),
        ] {
            let opts = TermOptions {
                stride,
                intrinsics,
                principal_point,
                margin,
                distortion,
                zoom: false,
                huber_delta,
            };
            for (s, d, q1, q2) in [(&pa, &pb, qa, qb), (&pb, &pa, qb, qa)] {
                let (s, d) = (&s[level], &d[level]);
                let fast = accumulate_direction(s, d, q1, q2, &k, level, &opts);
                let slow = accumulate_direction_reference(s, d, q1, q2, &k, &k, level, &opts);
                let what = format!("k1 {k1} k2 {k2} level {level} {opts:?}");
                // A partial overlap: the row intervals matter.
                let all = (s.width * s.height) as u64 / (stride * stride) as u64;
                assert!(slow.count > all / 10 && slow.count < all * 9 / 10, "{what}");
                assert_sums_close(&fast, &slow, &what);
                if huber_delta.is_finite() {
                    let heavy = slow.downweighted as f64 / slow.count as f64;
                    assert!(heavy > 0.05 && heavy < 0.6, "{what}: {heavy}");
                    assert!(fast.downweighted.abs_diff(slow.downweighted) <= 2, "{what}");
                } else {
                    assert_eq!((fast.downweighted, slow.downweighted), (0, 0));
                }
                if !intrinsics {
                    assert_eq!(fast.h_int, [[0.0; NI]; NI]);
                    assert_eq!(fast.g_int, [0.0; NI]);
                } else {
                    let nk = if distorted_path(&k, &opts) {
                        intrinsics_count(&opts)
                    } else {
                        3
                    };
                    for c in 0..NI {
                        let on = c < nk && (principal_point || !(c == 1 || c == 2));
                        assert_eq!(fast.h_int[c][c] > 0.0, on, "{what} {c}");
                        assert_eq!(slow.h_int[c][c] > 0.0, on, "{what} {c}");
                    }
                }
            }
        }
    }
}

#[test]
fn huber_gradient_matches_finite_differences() {
    use crate::geometry::rotation::retract;
    let (pa, pb, qa, qb, k) = setup();
    let plain = one_way(&pa, &pb, qa, qb, &k, 0);
    // The Huber cost Σρ has gradient 2 Σ w e ∂e/∂θ (dρ/de = 2 w e), for a fixed δ.
    let opts = TermOptions {
        huber_delta: (0.5 * plain.sse() / plain.count() as f64).sqrt() as f32,
        ..Default::default()
    };
    let robust = |a: Quat, b: Quat, k: &Intrinsics| PairSystem {
        ab: accumulate_direction(&pa, &pb, a, b, k, 0, &opts),
        ba: DirectionSums::default(),
    };
    let sys = robust(qa, qb, &k);
    assert!(sys.ab.downweighted > sys.ab.count / 10);
    let (_, g_b, _, _, _) = sys.rotation_blocks();
    for axis in 0..3 {
        let mut t = DVec3::ZERO;
        t[axis] = 1e-4;
        let fd =
            (robust(qa, retract(qb, t), &k).sse() - robust(qa, retract(qb, -t), &k).sse()) / 2e-4;
        assert!(
            rel_close(fd, 2.0 * g_b[axis], 0.01),
            "axis {axis}: {fd} vs {}",
            2.0 * g_b[axis]
        );
    }
    let h = 2e-2;
    let kf = |s: f64| Intrinsics { f: k.f + s, ..k };
    let fd = (robust(qa, qb, &kf(h)).sse() - robust(qa, qb, &kf(-h)).sse()) / (2.0 * h);
    let an = 2.0 * sys.ab.g_int[0];
    assert!(rel_close(fd, an, 0.01), "f: {fd} vs {an}");
}

#[test]
fn fast_path_equals_the_reference_for_photos_of_different_sizes() {
    use crate::synth::ProceduralScene;
    let scene = ProceduralScene { seed: 5 };
    // A landscape and a portrait photo of one camera, principal point off-centre.
    for (k1, distortion) in [(0.0, RadialTerms::None), (-0.05, RadialTerms::K1)] {
        different_sizes(&scene, k1, distortion);
    }
}

fn different_sizes(scene: &crate::synth::ProceduralScene, k1: f64, distortion: RadialTerms) {
    use crate::imaging::pyramid::{BandPass, Pyramid};
    use crate::synth::render_view;
    let mut k = Intrinsics::from_hfov(60.0, 200, 150).unwrap();
    k.cx += 3.0;
    k.cy -= 2.0;
    k.k1 = k1;
    let kp = k.for_image(200, 150, 150, 200);
    let qa = from_yaw_pitch_roll(0.1, 0.05, 0.02);
    let qb = from_yaw_pitch_roll(0.1 + 0.4, 0.05 - 0.15, -0.03);
    let pa = Pyramid::build(
        &render_view(scene, qa, &k, 200, 150, 1).luminance(),
        1,
        BandPass::default(),
    );
    let pb = Pyramid::build(
        &render_view(scene, qb, &kp, 150, 200, 1).luminance(),
        1,
        BandPass::default(),
    );
    let opts = TermOptions {
        distortion,
        ..Default::default()
    };
    for (s, d, q1, q2, ka, kb) in [(&pa, &pb, qa, qb, &k, &kp), (&pb, &pa, qb, qa, &kp, &k)] {
        let (s, d) = (&s.levels[0], &d.levels[0]);
        let fast = accumulate_direction_between(s, d, q1, q2, ka, kb, 0, &opts);
        let slow = accumulate_direction_reference(s, d, q1, q2, ka, kb, 0, &opts);
        assert!(slow.count > 3000, "{}", slow.count);
        assert_sums_close(&fast, &slow, &format!("portrait/landscape k1 {k1}"));
        // At the true cameras the photos agree far better than with the portrait's principal
        // point taken at the landscape's absolute position (the mistake this API prevents).
        let wrong = if std::ptr::eq(kb, &kp) {
            (ka, &k)
        } else {
            (&k, ka)
        };
        let bad = accumulate_direction_between(s, d, q1, q2, wrong.0, wrong.1, 0, &opts);
        let (mse, bad_mse) = (slow.sse / slow.count as f64, bad.sse / bad.count as f64);
        assert!(bad_mse > 2.0 * mse, "{mse} vs {bad_mse}");
    }
}

#[test]
fn fast_path_handles_no_overlap_and_views_behind() {
    for (k1, k2) in [(0.0, 0.0), (-0.12, 0.02)] {
        no_overlap_and_behind(k1, k2);
    }
}

fn no_overlap_and_behind(k1: f64, k2: f64) {
    let (pa, pb, qa, _, k) = scene_pair_lens(k1, k2);
    // b looks the opposite way: every ray is behind it or outside.
    let qb = from_yaw_pitch_roll(0.1 + std::f64::consts::PI, 0.0, 0.0);
    let opts = TermOptions::default();
    let fast = accumulate_direction(&pa[0], &pb[0], qa, qb, &k, 0, &opts);
    let slow = accumulate_direction_reference(&pa[0], &pb[0], qa, qb, &k, &k, 0, &opts);
    assert_eq!((fast.count, slow.count), (0, 0));
    assert_eq!(fast.sse, 0.0);
    // Sideways by 90°: the horizon of b cuts through a, rays with r_z near 0.
    let qb = from_yaw_pitch_roll(0.1 + std::f64::consts::FRAC_PI_2, 0.3, 0.0);
    let fast = accumulate_direction(&pa[0], &pb[0], qa, qb, &k, 0, &opts);
    let slow = accumulate_direction_reference(&pa[0], &pb[0], qa, qb, &k, &k, 0, &opts);
    if slow.count > 0 {
        assert_sums_close(&fast, &slow, "sideways");
    } else {
        assert_eq!(fast.count, 0);
    }
}

#[test]
fn per_photo_focal_gradient_matches_finite_differences() {
    for (k1, k2) in LENSES {
        per_photo_focal_fd(k1, k2);
    }
}

/// The target's own focal length (column [`LN_FB`]) and the f column when the two focal
/// lengths differ (both scaled together, per unit of f_b), at two levels.
fn per_photo_focal_fd(k1: f64, k2: f64) {
    let (pa, pb, qa, qb, k) = setup_lens(k1, k2);
    let opts = TermOptions {
        principal_point: false,
        zoom: true,
        distortion: if k1 != 0.0 {
            RadialTerms::K1K2
        } else {
            RadialTerms::None
        },
        ..ALL
    };
    for level in [0usize, 1] {
        let s = 2f64.powi(level as i32);
        let kb = Intrinsics {
            f: k.f * s,
            cx: (k.cx + 0.5) * s - 0.5,
            cy: (k.cy + 0.5) * s - 0.5,
            ..k
        };
        let ka = Intrinsics {
            f: kb.f * 1.04,
            ..kb
        };
        let sse = |ka: &Intrinsics, kb: &Intrinsics| {
            accumulate_direction_between(&pa, &pb, qa, qb, ka, kb, level, &opts).sse
        };
        let sums = accumulate_direction_between(&pa, &pb, qa, qb, &ka, &kb, level, &opts);
        assert_eq!(sums.count, 160 * 120);
        let h = 1e-4f64;
        let fd = (sse(
            &ka,
            &Intrinsics {
                f: kb.f * h.exp(),
                ..kb
            },
        ) - sse(
            &ka,
            &Intrinsics {
                f: kb.f * (-h).exp(),
                ..kb
            },
        )) / (2.0 * h);
        let an = 2.0 * sums.g_int[LN_FB];
        assert!(
            rel_close(fd, an, 0.01),
            "k1 {k1} level {level} ln f_b: {fd} vs {an}"
        );
        let t = 2e-2;
        let both = |t: f64| {
            let a = Intrinsics {
                f: ka.f * (1.0 + t / kb.f),
                ..ka
            };
            sse(&a, &Intrinsics { f: kb.f + t, ..kb })
        };
        let fd = (both(t) - both(-t)) / (2.0 * t);
        let an = 2.0 * sums.g_int[0];
        assert!(
            rel_close(fd, an, 0.01),
            "k1 {k1} level {level} f: {fd} vs {an}"
        );
    }
}

#[test]
fn fast_path_equals_the_reference_for_two_focal_lengths() {
    let (pa, pb, qa, qb, k) = scene_pair_lens(-0.05, 0.0);
    let (k, kl) = (Intrinsics { k1: 0.0, ..k }, k);
    for lens in [k, kl] {
        // The second photo zoomed in by 3 % (its true focal length is the estimate's).
        let kb = Intrinsics {
            f: lens.f * 1.03,
            ..lens
        };
        for distortion in [RadialTerms::None, RadialTerms::K1, RadialTerms::K1K2] {
            for principal_point in [false, true] {
                let opts = TermOptions {
                    principal_point,
                    zoom: true,
                    distortion,
                    ..ALL
                };
                for level in [0usize, 1] {
                    for (s, d, q1, q2, ka, kb) in [
                        (&pa, &pb, qa, qb, &lens, &kb),
                        (&pb, &pa, qb, qa, &kb, &lens),
                    ] {
                        let (s, d) = (&s[level], &d[level]);
                        let fast = accumulate_direction_between(s, d, q1, q2, ka, kb, level, &opts);
                        let slow =
                            accumulate_direction_reference(s, d, q1, q2, ka, kb, level, &opts);
                        let what = format!(
                            "k1 {} {distortion:?} pp {principal_point} level {level}",
                            lens.k1
                        );
                        assert!(slow.count > 1000, "{what}: {}", slow.count);
                        assert_sums_close(&fast, &slow, &what);
                        assert_eq!(fast.h_int[LN_FB][LN_FB] > 0.0, !principal_point, "{what}");
                    }
                }
            }
        }
    }
}

/// A circular fisheye's pair (issue 29): terms only where both photos are lit, and at the true
/// cameras the lit parts agree; without the circle the black surround is compared and the rim
/// is an edge.
#[test]
fn a_circular_fisheye_is_compared_inside_its_circle_only() {
    use crate::geometry::ImageCircle;
    use crate::imaging::circle::fill_outside;
    use crate::imaging::pyramid::{BandPass, Pyramid};
    use crate::synth::{render_view, ProceduralScene};
    let scene = ProceduralScene { seed: 4 };
    // A 185° circle of 190 px diameter in a 300×200 frame.
    let (w, h) = (300, 200);
    let mut k = Intrinsics::from_hfov_lens(Lens::Equidistant, 185.0 * 300.0 / 190.0, w, h).unwrap();
    let circle = ImageCircle {
        cx: k.cx,
        cy: k.cy,
        radius: 95.0,
    };
    k.circle = Some(circle);
    let qa = from_yaw_pitch_roll(0.0, 0.0, 0.0);
    let qb = from_yaw_pitch_roll(std::f64::consts::FRAC_PI_2, 0.1, 0.02);
    let plane = |q: Quat, fill: bool| {
        let mut l = render_view(&scene, q, &k, w, h, 2).luminance();
        if fill {
            fill_outside(&mut l, &circle);
        }
        Pyramid::build(&l, 1, BandPass::default()).levels.remove(0)
    };
    let opts = TermOptions {
        margin: 4,
        ..Default::default()
    };
    let (pa, pb) = (plane(qa, true), plane(qb, true));
    let inside = (0..h)
        .flat_map(|v| (0..w).map(move |u| (u, v)))
        .filter(|&(u, v)| k.sees(u as f64, v as f64, 4.0))
        .count() as u64;
    let masked = accumulate_direction_between(&pa, &pb, qa, qb, &k, &k, 0, &opts);
    assert!(masked.count > 2000, "{}", masked.count);
    assert!(
        masked.count < inside,
        "{} terms, {inside} lit pixels",
        masked.count
    );
    // Every residual is of two lit pixels.
    let res = residuals_direction_between(&pa, &pb, qa, qb, &k, &k, 0, 1);
    for (i, r) in res.iter().enumerate() {
        if r.is_some() {
            assert!(k.sees((i % w) as f64, (i / w) as f64, 0.0), "pixel {i}");
        }
    }
    // The lit parts agree at the truth far better than the whole frames do.
    let open = Intrinsics { circle: None, ..k };
    let (ra, rb) = (plane(qa, false), plane(qb, false));
    let whole = accumulate_direction_between(&ra, &rb, qa, qb, &open, &open, 0, &opts);
    let mse = |s: &DirectionSums| s.sse / s.count.max(1) as f64;
    assert!(
        mse(&whole) > 4.0 * mse(&masked),
        "{} vs {}",
        mse(&whole),
        mse(&masked)
    );
}
