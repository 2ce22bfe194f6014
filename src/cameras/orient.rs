//! The world frame of a solved set, chosen to agree with reference rotations: a phone's sensor at
//! capture knows where north and down are, while photos that place themselves settle in a frame
//! of their own (one photo's, tilted by its pitch). The mosaic's objective does not see a rotation
//! common to every camera (the gauge), so turning the whole set changes where the panorama's
//! centre and horizon are, never how the photos fit.
//!
//! Frames: `q` world → camera as everywhere ([`crate::geometry::rotation`]). For photo i with
//! solved `R_i` and reference `S_i`, `M_i = S_iᵀ R_i` maps the solved world to the reference's;
//! the set is turned by the robust mean `M` (new world ray = `M` · old), i.e. `R_i ← R_i Mᵀ`.

use glam::DMat3;

use super::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::rotation::{angle_of, mat_to_quat, mean_rotation, quat_to_mat};

/// A reference rotation further than this from the others' consensus is not used (a compass
/// that jumped near metal), unless the spread of all of them is wider (then three times it).
const OUTLIER_DEG: f64 = 3.0;

/// How the set was turned: the photos whose reference was used and those left out (too far
/// from the others' consensus), how far the reference was from the set after the turn.
#[derive(Clone, Debug, PartialEq)]
pub struct Orientation {
    pub used: Vec<String>,
    pub left_out: Vec<String>,
    /// RMS and largest angle between a used photo's reference and its turned rotation, degrees.
    pub rms_deg: f64,
    pub max_deg: f64,
    /// The angle the whole set was turned by, degrees.
    pub turn_deg: f64,
}

/// `cams` turned as a whole to agree best with `reference`'s rotations (matched by name; photos
/// left out of `cams` and names not in `reference` take no part), and how. Errors when no placed
/// photo has a reference rotation.
pub fn orient_like(cams: &CameraSet, reference: &CameraSet) -> Result<(CameraSet, Orientation)> {
    let fits: Vec<(String, DMat3)> = cams
        .images
        .iter()
        .filter(|e| e.is_placed())
        .filter_map(|e| {
            let r = reference.images.iter().find(|s| s.name == e.name)?;
            Some((
                e.name.clone(),
                quat_to_mat(r.q).transpose() * quat_to_mat(e.q),
            ))
        })
        .collect();
    let all: Vec<DMat3> = fits.iter().map(|(_, m)| *m).collect();
    // The consensus to start from: the fit nearest all the others (a mean would be pulled
    // towards a jump by as much as the jump's share of the photos).
    let medoid = all
        .iter()
        .min_by(|a, b| {
            let spread =
                |m: &DMat3| -> f64 { all.iter().map(|x| angle_of(m.transpose() * *x)).sum() };
            spread(a).total_cmp(&spread(b))
        })
        .copied();
    let first = medoid.ok_or_else(|| {
        Error::BadOption(
            "orient like: none of the photos placed has a rotation in the reference cameras \
             (its photo names must be those of the photos)"
                .to_string(),
        )
    })?;
    // The consensus without the photos far from it: the median distance sets the scale.
    let mut off: Vec<f64> = all
        .iter()
        .map(|m| angle_of(first.transpose() * *m).to_degrees())
        .collect();
    let mut sorted = off.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = OUTLIER_DEG.max(3.0 * sorted[sorted.len() / 2]);
    let inliers: Vec<DMat3> = all
        .iter()
        .zip(&off)
        .filter(|(_, d)| **d <= limit)
        .map(|(m, _)| *m)
        .collect();
    let m = mean_rotation(&inliers).unwrap_or(first);
    off = all
        .iter()
        .map(|x| angle_of(m.transpose() * *x).to_degrees())
        .collect();
    let (mut used, mut left_out, mut sq, mut max) = (Vec::new(), Vec::new(), 0.0, 0.0f64);
    for ((name, _), d) in fits.iter().zip(&off) {
        if *d <= limit {
            used.push(name.clone());
            sq += d * d;
            max = max.max(*d);
        } else {
            left_out.push(name.clone());
        }
    }
    let mut out = cams.clone();
    for e in &mut out.images {
        e.q = mat_to_quat(quat_to_mat(e.q) * m.transpose());
    }
    let orientation = Orientation {
        rms_deg: (sq / used.len().max(1) as f64).sqrt(),
        max_deg: max,
        turn_deg: angle_of(m).to_degrees(),
        used,
        left_out,
    };
    Ok((out, orientation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cameras::CameraEntry;
    use crate::geometry::camera::Intrinsics;
    use crate::geometry::rotation::{exp_so3, from_yaw_pitch_roll};
    use glam::DVec3;

    fn set(rots: &[DMat3]) -> CameraSet {
        let images = rots
            .iter()
            .enumerate()
            .map(|(i, r)| CameraEntry::new(format!("shot-{i:03}.jpg"), 300, 400, mat_to_quat(*r)))
            .collect();
        CameraSet::new(Intrinsics::new(300.0, 149.5, 199.5), images)
    }

    /// Eight shots around; the solved set is the truth turned by 68° (a tilt of 35° in it); the
    /// reference is the truth with hand noise, and for two shots a compass jump of 25°.
    #[test]
    fn a_solved_set_turned_back_to_the_sensor_frame_past_a_compass_jump() {
        let truth: Vec<DMat3> = (0..8)
            .map(|k| {
                let yaw = (k % 4) as f64 * 30f64.to_radians();
                let pitch = if k < 4 { -35f64 } else { 0.0 }.to_radians();
                quat_to_mat(from_yaw_pitch_roll(yaw, pitch, 0.0))
            })
            .collect();
        let gauge = quat_to_mat(from_yaw_pitch_roll(1.1, 0.61, -0.2)); // new = gauge · truth world
        let solved = set(&truth
            .iter()
            .map(|r| *r * gauge.transpose())
            .collect::<Vec<_>>());
        let noise = [0.3, -0.2, 0.1, 0.25, -0.3, 0.15, -0.1, 0.2];
        let reference: Vec<DMat3> = truth
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let wobble = exp_so3(
                    DVec3::new(noise[k], -noise[7 - k], noise[k] / 2.0) * 0.1f64.to_radians(),
                );
                let jump = if k >= 6 {
                    quat_to_mat(from_yaw_pitch_roll(25f64.to_radians(), 0.0, 0.0))
                } else {
                    DMat3::IDENTITY
                };
                *r * wobble * jump
            })
            .collect();
        let (turned, o) = orient_like(&solved, &set(&reference)).unwrap();
        assert_eq!(o.left_out, ["shot-006.jpg", "shot-007.jpg"], "{o:?}");
        assert_eq!(o.used.len(), 6);
        assert!(o.rms_deg < 0.1 && o.max_deg < 0.1, "{o:?}");
        assert!(
            (o.turn_deg - angle_of(gauge).to_degrees()).abs() < 0.1,
            "{o:?}"
        );
        for (e, t) in turned.images.iter().zip(&truth) {
            let err = angle_of(quat_to_mat(e.q).transpose() * *t).to_degrees();
            assert!(
                err < 0.1,
                "{}: {err}° from the truth after the turn",
                e.name
            );
        }
        // how the photos fit is unchanged: the relative rotations are the solved ones
        for (a, b) in turned.images.iter().zip(&solved.images) {
            let rel =
                |x: &CameraEntry, y: &CameraEntry| quat_to_mat(x.q) * quat_to_mat(y.q).transpose();
            assert!(
                angle_of(rel(a, &turned.images[0]).transpose() * rel(b, &solved.images[0])) < 1e-9
            );
        }
    }

    #[test]
    fn no_shared_name_is_an_error_that_says_so() {
        let a = set(&[DMat3::IDENTITY]);
        let mut b = set(&[DMat3::IDENTITY]);
        b.images[0].name = "other.jpg".into();
        let e = orient_like(&a, &b).unwrap_err().to_string();
        assert!(e.contains("names must be those of the photos"), "{e}");
    }
}
