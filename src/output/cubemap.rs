//! Output orientation and the cube-map projection.
//!
//! [`rotate_output`] and [`level_horizon`] transform a [`CameraSet`] by rotating the world frame, so
//! every renderer (equirectangular, cylindrical, cube map, the tiled render) picks the change up:
//! with a world rotation `M` (new world ray `d' = M d`), each camera becomes `R_i' = R_i Mᵀ`.
//! [`equirect_to_cubemap`] resamples an equirectangular mosaic into six cube faces.

use glam::{DMat3, DVec3};

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::rotation::{from_yaw_pitch_roll, level_up, mat_to_quat, quat_to_mat};
use crate::imaging::image::RgbaImage;

/// Applies the world rotation `m` (new world ray = `m` · old world ray) to every camera.
pub fn rotate_world(cams: &CameraSet, m: DMat3) -> CameraSet {
    let mut out = cams.clone();
    for e in &mut out.images {
        e.q = mat_to_quat(quat_to_mat(e.q) * m.transpose());
    }
    out
}

/// Re-centres the output: the new panorama centre (longitude 0, latitude 0) looks where a camera
/// at `yaw`, `pitch` (radians, right and up positive) looked, rolled by `roll` (clockwise), in the
/// conventions of [`crate::geometry::rotation::from_yaw_pitch_roll`]. `rotate_output(c, 0, 0, 0)` is `c`.
pub fn rotate_output(cams: &CameraSet, yaw: f64, pitch: f64, roll: f64) -> CameraSet {
    rotate_world(cams, quat_to_mat(from_yaw_pitch_roll(yaw, pitch, roll)))
}

/// The world "up" direction estimated from the cameras (unit, in world coordinates):
/// [`level_up`]. Errors when the x axes do not determine it (fewer than two distinct ones, e.g. a
/// single photo or one column of photos).
pub fn estimate_up(cams: &CameraSet) -> Result<DVec3> {
    level_up(cams.images.iter().map(|e| quat_to_mat(e.q))).ok_or_else(|| {
        Error::BadOption(format!(
            "cannot level the horizon: the {} photos' horizontal axes all point the same way; \
             level needs photos at several yaws (or give --pitch/--roll by hand)",
            cams.images.len()
        ))
    })
}

/// Automatic horizon levelling: rotates the world by the smallest rotation that takes the
/// [`estimate_up`] direction to the world up (`−y`), so the horizon is the equator of the output.
/// Returns the levelled set and the tilt removed (radians).
pub fn level_horizon(cams: &CameraSet) -> Result<(CameraSet, f64)> {
    let up = estimate_up(cams)?;
    let target = DVec3::NEG_Y;
    let axis = up.cross(target);
    let angle = up.dot(target).clamp(-1.0, 1.0).acos();
    let m = if axis.length() < 1e-12 {
        if angle < 1.0 {
            DMat3::IDENTITY
        } else {
            DMat3::from_rotation_z(std::f64::consts::PI)
        }
    } else {
        DMat3::from_axis_angle(axis.normalize(), angle)
    };
    Ok((rotate_world(cams, m), angle))
}

/// Cube faces in output order, with their names.
pub const FACE_NAMES: [&str; 6] = ["front", "right", "back", "left", "up", "down"];

/// World direction of face `face` (see [`FACE_NAMES`]) at face coordinates `a, b ∈ [−1, 1]` (a to
/// the right, b down in the face image). Front looks along +z (longitude 0), right along +x, back
/// −z, left −x; up (−y) and down (+y) have their edge next to the front face at the bottom and top
/// respectively, as in the usual horizontal-cross layout.
pub fn face_direction(face: usize, a: f64, b: f64) -> DVec3 {
    match face {
        0 => DVec3::new(a, b, 1.0),
        1 => DVec3::new(1.0, b, -a),
        2 => DVec3::new(-a, b, -1.0),
        3 => DVec3::new(-1.0, b, a),
        4 => DVec3::new(a, -1.0, b),
        _ => DVec3::new(a, 1.0, -b),
    }
    .normalize()
}

/// Resamples a full equirectangular mosaic (`W × W/2`, the frame of [`crate::output::render`]) into six
/// `size × size` cube faces in [`FACE_NAMES`] order (bilinear, wrapping at ±180°; transparent where
/// the mosaic is). Render the mosaic with `W ≥ 4·size` to keep the faces sharp.
pub fn equirect_to_cubemap(pano: &RgbaImage, size: usize) -> Result<Vec<RgbaImage>> {
    let (w, h) = (pano.width, pano.height);
    if w < 4 || h < 2 || w != 2 * h || pano.data.len() != w * h * 4 {
        return Err(Error::BadOption(format!(
            "cube map needs a full 2:1 equirectangular mosaic, got {w}×{h}"
        )));
    }
    if !(1..=16384).contains(&size) {
        return Err(Error::BadOption(format!(
            "cube face size {size} must be between 1 and 16384"
        )));
    }
    let sample = |d: DVec3, c: usize| -> f32 {
        let lon = d.x.atan2(d.z);
        let lat = (-d.y).clamp(-1.0, 1.0).asin();
        let fx = (lon / std::f64::consts::TAU + 0.5) * w as f64 - 0.5;
        let fy = ((0.5 - lat / std::f64::consts::PI) * h as f64 - 0.5).clamp(0.0, (h - 1) as f64);
        let x0f = fx.floor();
        let tx = (fx - x0f) as f32;
        let x0 = (x0f as isize).rem_euclid(w as isize) as usize;
        let x1 = (x0 + 1) % w;
        let y0 = (fy as usize).min(h - 1);
        let y1 = (y0 + 1).min(h - 1);
        let ty = (fy - y0 as f64) as f32;
        let p = |x: usize, y: usize| pano.data[(y * w + x) * 4 + c] as f32;
        let top = p(x0, y0) + tx * (p(x1, y0) - p(x0, y0));
        let bot = p(x0, y1) + tx * (p(x1, y1) - p(x0, y1));
        top + ty * (bot - top)
    };
    let mut faces = Vec::with_capacity(6);
    for face in 0..6 {
        let mut data = vec![0u8; size * size * 4];
        for v in 0..size {
            for u in 0..size {
                let a = 2.0 * (u as f64 + 0.5) / size as f64 - 1.0;
                let b = 2.0 * (v as f64 + 0.5) / size as f64 - 1.0;
                let d = face_direction(face, a, b);
                let alpha = sample(d, 3);
                let px = &mut data[(v * size + u) * 4..][..4];
                if alpha > 127.0 {
                    // Un-premultiplied average of the covered neighbours would be finer; the
                    // mosaic's uncovered pixels are black, so scale by coverage.
                    for c in 0..3 {
                        px[c] = (sample(d, c) * 255.0 / alpha + 0.5).clamp(0.0, 255.0) as u8;
                    }
                    px[3] = 255;
                }
            }
        }
        faces.push(RgbaImage {
            width: size,
            height: size,
            data,
        });
    }
    Ok(faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::angle_of;
    use crate::graph::grid::Grid;
    use crate::output::feather::render;
    use crate::output::projection::{Projection, RenderOptions};
    use crate::synth::{synth_set, ProceduralScene, Scene, SynthOptions};

    fn set(roll_jitter: f64) -> crate::synth::SynthSet {
        let o = SynthOptions {
            width: 64,
            height: 48,
            hfov_deg: 90.0,
            supersample: 1,
            roll_jitter_deg: roll_jitter,
            ..Default::default()
        };
        synth_set(
            &ProceduralScene { seed: 9 },
            &Grid::parse("-35:6,35:6:30,90:1").unwrap(),
            &o,
        )
        .unwrap()
    }

    #[test]
    fn levelling_removes_a_known_tilt() {
        let s = set(0.0);
        // Tilt the whole rig by 7° about an oblique horizontal axis: the relative geometry is intact.
        let tilt = DMat3::from_axis_angle(DVec3::new(0.6, 0.0, 0.8), 7f64.to_radians());
        let tilted = rotate_world(&s.truth, tilt);
        let up = estimate_up(&tilted).unwrap();
        assert!((up - tilt * DVec3::NEG_Y).length() < 1e-9, "{up}");
        let (lev, removed) = level_horizon(&tilted).unwrap();
        assert!((removed.to_degrees() - 7.0).abs() < 1e-9);
        // Levelled cameras have level x axes (zero world y component) again.
        for e in &lev.images {
            let x = quat_to_mat(e.q).transpose() * DVec3::X;
            assert!(x.y.abs() < 1e-9, "{x}");
        }
        // A lone photo cannot be levelled.
        let mut one = s.truth.clone();
        one.images.truncate(1);
        assert!(level_horizon(&one).is_err());
    }

    #[test]
    fn output_rotation_recentres_the_view() {
        let s = set(3.0);
        let (y, p, r) = (0.4, -0.2, 0.1);
        let rot = rotate_output(&s.truth, y, p, r);
        // Relative rotations are unchanged.
        let rel = |c: &CameraSet, i: usize, j: usize| {
            quat_to_mat(c.images[j].q) * quat_to_mat(c.images[i].q).transpose()
        };
        assert!(angle_of(rel(&rot, 0, 5).transpose() * rel(&s.truth, 0, 5)) < 1e-12);
        // A camera at (y, p, r) becomes the identity camera.
        let mut probe = s.truth.clone();
        probe.images[0].q = from_yaw_pitch_roll(y, p, r);
        let q = rotate_output(&probe, y, p, r).images[0].q;
        assert!(angle_of(quat_to_mat(q)) < 1e-12);
        let zero = rotate_output(&s.truth, 0.0, 0.0, 0.0);
        assert!(
            angle_of(quat_to_mat(zero.images[3].q).transpose() * quat_to_mat(s.truth.images[3].q))
                < 1e-12
        );
    }

    #[test]
    fn cube_faces_show_the_scene_in_their_directions() {
        let s = set(0.0);
        let scene = ProceduralScene { seed: 9 };
        let pano = render(
            &s.images,
            &s.truth,
            &RenderOptions {
                width: 512,
                projection: Projection::Equirectangular,
            },
        )
        .unwrap();
        let faces = equirect_to_cubemap(&pano, 64).unwrap();
        assert_eq!(faces.len(), 6);
        let mut err = 0.0;
        let mut n = 0;
        for (f, face) in faces.iter().enumerate() {
            for (u, v) in [(32, 32), (10, 50), (55, 8), (20, 20)] {
                let px = &face.data[(v * 64 + u) * 4..][..4];
                if f == 5 || px[3] == 0 {
                    continue; // the nadir is not photographed
                }
                let a = 2.0 * (u as f64 + 0.5) / 64.0 - 1.0;
                let b = 2.0 * (v as f64 + 0.5) / 64.0 - 1.0;
                let want = scene.color(face_direction(f, a, b));
                err += (0..3).map(|c| (px[c] as f32 - want[c]).abs()).sum::<f32>() / 3.0;
                n += 1;
            }
        }
        assert!(n >= 16, "{n} covered samples");
        assert!(err / (n as f32) < 30.0, "mean abs error {}", err / n as f32);
        // Faces meet: front's right edge continues into right's left edge.
        let d1 = face_direction(0, 1.0, 0.3);
        let d2 = face_direction(1, -1.0, 0.3);
        assert!((d1 - d2).length() < 1e-12);
        assert!((face_direction(4, 0.2, 1.0) - face_direction(0, 0.2, -1.0)).length() < 1e-12);
        assert!((face_direction(5, 0.2, -1.0) - face_direction(0, 0.2, 1.0)).length() < 1e-12);
        assert!(equirect_to_cubemap(&faces[0], 8).is_err());
    }
}
