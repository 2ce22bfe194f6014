//! Hugin interop: export a [`CameraSet`] as a `.pto` project that Hugin's `nona` renders, and import a
//! `.pto` (for example Hugin's optimised project) as initial cameras.
//!
//! **y/p/r ↔ quaternion.** Hugin's image variables `y` (yaw, to the right), `p` (pitch, up) and `r`
//! (roll, clockwise as seen by the photographer), in degrees, give camera-to-world
//! `C = R_y(y) R_x(p) R_z(r)` in our world frame (x right, y down, z forward) — verified against
//! `pano_trafo` in `../shared/bench/README.md` "Convention facts". Our quaternion is world→camera, so
//! `R(q) = Cᵀ`: import is `q = from_yaw_pitch_roll(y°, p°, r°)` and export is
//! `(y, p, r) = to_yaw_pitch_roll(q)` (both in [`crate::rotation`], radians there, degrees in the file).
//! The horizontal field of view is `v = 2 atan(W / 2f)`; the principal point is
//! `((W−1)/2 + d, (H−1)/2 + e)` (no lens distortion: `a = b = c = 0`).
//! Exported projects use one lens: image 0 carries `v`, `d`, `e`, … and the others refer to it with
//! `v=0`, `d=0`, … An equirectangular `p` line (`f2`, 360°×180°, `W × W/2`) is written.

use std::fmt::Write as _;

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::formats::{CameraEntry, CameraSet};
use crate::rotation::{from_yaw_pitch_roll, to_yaw_pitch_roll};

/// The lens variables shared through `=0` links in an exported project.
const LENS_VARS: [&str; 12] = [
    "v", "Ra", "Rb", "Rc", "Rd", "Re", "a", "b", "c", "d", "e", "g",
];

/// Writes `cams` as a Hugin project rendering an equirectangular panorama of `pano_width × pano_width/2`.
/// Image file names are `image_dir/name` (`image_dir` may be empty for names relative to the project).
pub fn to_pto(cams: &CameraSet, pano_width: usize, image_dir: &str) -> Result<String> {
    cams.intrinsics.validate()?;
    if cams.images.is_empty() {
        return Err(Error::TooFewImages(0));
    }
    let w = pano_width.max(2) & !1;
    let mut s = String::new();
    let _ = writeln!(s, "# hugin project file written by spheremosaic");
    let _ = writeln!(s, "#hugin_ptoversion 2");
    let _ = writeln!(s, "p f2 w{w} h{} v360 k0 E0 R0 n\"TIFF_m c:LZW\"", w / 2);
    let _ = writeln!(s, "m i0");
    let k = cams.intrinsics;
    let first = &cams.images[0];
    for (i, e) in cams.images.iter().enumerate() {
        if e.name.contains('"') {
            return Err(Error::InvalidCameras(format!(
                "image name '{}' contains a double quote, which a .pto cannot hold",
                e.name
            )));
        }
        if (e.width, e.height) != (first.width, first.height) {
            return Err(Error::SizeMismatch {
                name: e.name.clone(),
                got_w: e.width,
                got_h: e.height,
                want_w: first.width,
                want_h: first.height,
            });
        }
        let (y, p, r) = to_yaw_pitch_roll(e.q);
        let _ = write!(s, "i w{} h{} f0", e.width, e.height);
        if i == 0 {
            let v = k.hfov_deg(e.width);
            let d = k.cx - (e.width as f64 - 1.0) / 2.0;
            let ee = k.cy - (e.height as f64 - 1.0) / 2.0;
            let _ = write!(
                s,
                " v{v:.12} Ra0 Rb0 Rc0 Rd0 Re0 a0 b0 c0 d{d:.12} e{ee:.12} g0"
            );
        } else {
            for var in LENS_VARS {
                let _ = write!(s, " {var}=0");
            }
        }
        let _ = write!(
            s,
            " t0 Eev0 Er1 Eb1 Va1 Vb0 Vc0 Vd0 Vx0 Vy0 Vm5 TrX0 TrY0 TrZ0 Tpy0 Tpp0 j0 \
             y{:.12} p{:.12} r{:.12}",
            y.to_degrees(),
            p.to_degrees(),
            r.to_degrees()
        );
        let name = if image_dir.is_empty() {
            e.name.clone()
        } else {
            format!("{}/{}", image_dir.trim_end_matches('/'), e.name)
        };
        let _ = writeln!(s, " n\"{name}\"");
    }
    Ok(s)
}

/// One `i` line: variable → value or link to another image's value.
#[derive(Clone, Debug)]
enum Val {
    Num(f64),
    Link(usize),
}

/// Variables of one `i` line, in order.
type Vars = Vec<(String, Val)>;

fn parse_i_line(line: &str, lineno: usize) -> Result<(String, Vars)> {
    let mut name = String::new();
    let mut rest = String::new();
    // n"..." may contain spaces: cut it out first.
    if let Some(i) = line.find("n\"") {
        let after = &line[i + 2..];
        let end = after.find('"').ok_or_else(|| {
            Error::Json(format!(
                "pto line {lineno}: unterminated n\"...\" file name"
            ))
        })?;
        name = after[..end].to_string();
        rest.push_str(&line[..i]);
        rest.push(' ');
        rest.push_str(&after[end + 1..]);
    } else {
        rest.push_str(line);
    }
    let mut vars = Vec::new();
    for tok in rest.split_whitespace().skip(1) {
        let split = tok
            .find(|c: char| !c.is_ascii_alphabetic())
            .unwrap_or(tok.len());
        let (key, val) = tok.split_at(split);
        if key.is_empty() || val.is_empty() {
            continue;
        }
        if let Some(link) = val.strip_prefix('=') {
            if let Ok(j) = link.parse::<usize>() {
                vars.push((key.to_string(), Val::Link(j)));
            }
        } else if let Ok(v) = val.parse::<f64>() {
            vars.push((key.to_string(), Val::Num(v)));
        }
        // Other tokens (strings such as masks) are ignored.
    }
    Ok((name, vars))
}

/// Parses a `.pto` project into a camera set: one camera per `i` line, named by the file name's last
/// path component; intrinsics from image 0 (`v`, `d`, `e`). Errors name the line at fault.
pub fn from_pto(text: &str) -> Result<CameraSet> {
    let mut rows: Vec<(String, Vars, usize)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.starts_with("i ") {
            let (name, vars) = parse_i_line(line, n + 1)?;
            rows.push((name, vars, n + 1));
        }
    }
    if rows.is_empty() {
        return Err(Error::TooFewImages(0));
    }
    let get = |i: usize, key: &str| -> Result<Option<f64>> {
        let mut i = i;
        for _ in 0..rows.len() + 1 {
            let found = rows[i].1.iter().rev().find(|(k, _)| k == key);
            match found {
                None => return Ok(None),
                Some((_, Val::Num(v))) => return Ok(Some(*v)),
                Some((_, Val::Link(j))) => {
                    if *j >= rows.len() {
                        return Err(Error::Json(format!(
                            "pto line {}: '{key}={j}' links to image {j}, but there are only {} images",
                            rows[i].2,
                            rows.len()
                        )));
                    }
                    i = *j;
                }
            }
        }
        Err(Error::Json(format!(
            "pto line {}: the '{key}' links form a cycle",
            rows[i].2
        )))
    };
    let mut images = Vec::with_capacity(rows.len());
    for (i, (name, _, line)) in rows.iter().enumerate() {
        let need = |key: &str| -> Result<f64> {
            get(i, key)?
                .ok_or_else(|| Error::Json(format!("pto line {line}: image has no '{key}' value")))
        };
        let (w, h) = (need("w")?, need("h")?);
        if !(w >= 8.0 && h >= 8.0 && w.fract() == 0.0 && h.fract() == 0.0) {
            return Err(Error::Json(format!(
                "pto line {line}: image size {w}×{h} must be whole numbers of at least 8"
            )));
        }
        let angle = |key: &str| -> Result<f64> {
            let v = get(i, key)?.unwrap_or(0.0);
            if !v.is_finite() {
                return Err(Error::Json(format!(
                    "pto line {line}: '{key}' is not finite"
                )));
            }
            Ok(v.to_radians())
        };
        let q = from_yaw_pitch_roll(angle("y")?, angle("p")?, angle("r")?);
        let short = name.rsplit(['/', '\\']).next().unwrap_or(name).to_string();
        images.push(CameraEntry {
            name: if short.is_empty() {
                format!("img_{i:03}")
            } else {
                short
            },
            width: w as usize,
            height: h as usize,
            q,
            extra: Default::default(),
        });
    }
    let (w0, h0) = (images[0].width, images[0].height);
    let v = get(0, "v")?.ok_or_else(|| {
        Error::Json(format!(
            "pto line {}: image 0 has no field of view 'v'",
            rows[0].2
        ))
    })?;
    if get(0, "f")?.unwrap_or(0.0) != 0.0 {
        return Err(Error::Json(format!(
            "pto line {}: only rectilinear images (f0) are supported",
            rows[0].2
        )));
    }
    let mut k = Intrinsics::from_hfov(v, w0, h0)?;
    k.cx += get(0, "d")?.unwrap_or(0.0);
    k.cy += get(0, "e")?.unwrap_or(0.0);
    let mut set = CameraSet {
        intrinsics: k,
        images,
        adjacency: None,
        extra: Default::default(),
    };
    set.validate()?;
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quat_to_mat;

    fn set() -> CameraSet {
        let k = Intrinsics::from_hfov(63.0, 640, 480).unwrap();
        let images = [(10.0, -20.0, 3.0), (-170.0, 45.0, -7.5), (95.0, 0.0, 0.0)]
            .iter()
            .enumerate()
            .map(|(i, &(y, p, r)): (usize, &(f64, f64, f64))| CameraEntry {
                name: format!("dir with space/img_{i}.png"),
                width: 640,
                height: 480,
                q: from_yaw_pitch_roll(y.to_radians(), p.to_radians(), r.to_radians()),
                extra: Default::default(),
            })
            .collect();
        CameraSet {
            intrinsics: k,
            images,
            adjacency: None,
            extra: Default::default(),
        }
    }

    #[test]
    fn export_import_round_trip_to_1e9_degrees() {
        let s = set();
        let text = to_pto(&s, 4000, "").unwrap();
        assert!(text.contains("p f2 w4000 h2000 v360"));
        assert!(text.lines().nth(5).unwrap().contains(" v=0 "));
        let back = from_pto(&text).unwrap();
        assert_eq!(back.images.len(), 3);
        assert_eq!(back.images[1].name, "img_1.png");
        assert!((back.intrinsics.f - s.intrinsics.f).abs() < 1e-6);
        for (a, b) in s.images.iter().zip(&back.images) {
            let m = quat_to_mat(a.q).transpose() * quat_to_mat(b.q);
            let ang = crate::rotation::angle_of(m).to_degrees();
            assert!(ang < 1e-9, "{ang}°");
        }
    }

    #[test]
    fn import_known_ypr_lines_with_links() {
        // A Hugin-style optimised project: yaw/pitch/roll known, lens linked to image 0.
        let text = "p f2 w3000 h1500 v360 E0 R0 n\"TIFF_m\"\n\
            i w640 h480 f0 v70.5 Ra0 Rb0 Rc0 Rd0 Re0 Eev0 Er1 Eb1 r1.25 p-10.5 y33.125 TrX0 d0 e0 n\"/abs/a b.png\"\n\
            i w640 h480 f0 v=0 Ra=0 r-0.000001 p89.9 y-179.999999 d=0 e=0 n\"b.png\"\n\
            c n0 N1 x1 y2 X3 Y4 t0\n";
        let set = from_pto(text).unwrap();
        assert_eq!(set.images[0].name, "a b.png");
        for (e, (y, p, r)) in set.images.iter().zip([
            (33.125f64, -10.5f64, 1.25f64),
            (-179.999999, 89.9, -0.000001),
        ]) {
            let (y2, p2, r2) = to_yaw_pitch_roll(e.q);
            let want = from_yaw_pitch_roll(y.to_radians(), p.to_radians(), r.to_radians());
            let ang = crate::rotation::angle_of(quat_to_mat(e.q).transpose() * quat_to_mat(want))
                .to_degrees();
            assert!(ang < 1e-6, "{ang}");
            assert!((y2.to_degrees() - y).abs() < 1e-6, "{y2}");
            assert!((p2.to_degrees() - p).abs() < 1e-6);
            assert!((r2.to_degrees() - r).abs() < 1e-6);
        }
        assert!((set.intrinsics.hfov_deg(640) - 70.5).abs() < 1e-9);
    }

    #[test]
    fn bad_projects_are_errors() {
        assert!(from_pto("p f2 w10 h5\n").is_err());
        assert!(from_pto("i w640 h480 f0 v=3 y0 p0 r0 n\"a\"\n").is_err());
        assert!(from_pto("i w640 h480 f0 v60 y0 p0 r0 n\"a\n").is_err());
        assert!(from_pto("i w640 f0 v60 y0 p0 r0 n\"a\"\n").is_err());
    }
}
