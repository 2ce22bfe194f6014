//! Hugin interop: export a [`CameraSet`] as a `.pto` project that Hugin's `nona` renders, and import a
//! `.pto` (for example Hugin's optimised project) as initial cameras.
//!
//! **y/p/r ↔ quaternion.** Hugin's image variables `y` (yaw, to the right), `p` (pitch, up) and `r`
//! (roll, clockwise as seen by the photographer), in degrees, give camera-to-world
//! `C = R_y(y) R_x(p) R_z(r)` in our world frame (x right, y down, z forward) — verified against
//! `pano_trafo` in `../shared/bench/README.md` "Convention facts". Our quaternion is world→camera, so
//! `R(q) = Cᵀ`: import is `q = from_yaw_pitch_roll(y°, p°, r°)` and export is
//! `(y, p, r) = to_yaw_pitch_roll(q)` (both in [`crate::geometry::rotation`], radians there, degrees in the file).
//! The horizontal field of view is `v = 2 atan(W / 2f_h)`; the principal point is
//! `((W−1)/2 + d, (H−1)/2 + e)`.
//!
//! **Lens distortion.** Hugin maps the ideal (rectilinear) radius r to the source radius
//! `r_src = r (a r³ + b r² + c r + δ)`, `δ = 1 − a − b − c`, both in units of `R = min(W, H)/2`
//! pixels, the ideal image having focal `f_h` (from `v`). Because δ ≠ 1 keeps `r = 1` fixed, Hugin's
//! centre focal is `δ f_h`, not `f_h`. Our Brown model (see [`crate::geometry::camera`]) with `s = R/f`,
//! `κ1 = k1 s²`, `κ2 = k2 s⁴` reads `r_src = (r/u)(1 + κ1 r²/u² + κ2 r⁴/u⁴)` with `f_h = u f`,
//! where `u` is fixed by Hugin's constraint `r_src(1) = 1`: `u⁵ − u⁴ − κ1 u² − κ2 = 0` (Newton from
//! 1). With `k2 = 0` this is exact: `a = c = 0`, `b = κ1/u³` (≈ `k1 s²` to first order), `δ = 1/u`.
//! Hugin's cubic has no r⁴ term, so with `k2 ≠ 0` `(a, b, c)` is the least-squares fit (64 radii
//! uniform over the image's ideal radius, subject to `r_src(1) = 1`): an approximation (k1 = −0.08,
//! k2 = 0.02 at 63° on 640×480 comes back within 0.06 px after export and import). Import inverts: `f = δ f_h`; with `a = c = 0` exactly
//! `k1 = (b/δ)/(δ s)²`, `k2 = 0`; otherwise k1, k2 are the least-squares fit of Hugin's polynomial
//! over the image.
//! Exported projects use one lens: image 0 carries `v`, `d`, `e`, … and the others refer to it with
//! `v=0`, `d=0`, … An equirectangular `p` line (`f2`, 360°×180°, `W × W/2`) is written.

use std::fmt::Write as _;

use crate::cameras::{CameraEntry, CameraSet};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{from_yaw_pitch_roll, to_yaw_pitch_roll};
use crate::geometry::Lens;

/// The largest image side read from a project (as cameras.json, [`crate::cameras::MAX_SIDE`]).
use crate::cameras::MAX_SIDE;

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
    if image_dir.contains(|c: char| c == '"' || c.is_control()) {
        return Err(Error::BadOption(format!(
            "the images folder {image_dir:?} contains a double quote or a control character, \
             which a .pto cannot hold; move the photos to a plainer path"
        )));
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
        // A .pto is lines of `key"value"` fields: a quote would end the name early and a line
        // break start a new line of the project (another image, say).
        if e.name.contains(|c: char| c == '"' || c.is_control()) {
            return Err(Error::InvalidCameras(format!(
                "image name {:?} contains a double quote or a control character (such as a \
                 line break), which a .pto cannot hold; rename the photo",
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
        let _ = write!(
            s,
            "i w{} h{} f{}",
            e.width,
            e.height,
            cams.intrinsics.lens.hugin_type()
        );
        // A photo with its own focal length (`--focal per-photo`) gets its own lens values.
        if i == 0 || e.focal.is_some() {
            let k = if i == 0 { k } else { cams.intrinsics_of(i) };
            let (a, b, c, u) = brown_to_hugin(&k, e.width, e.height)?;
            let v = Intrinsics { f: k.f * u, ..k }.hfov_deg(e.width);
            let d = k.cx - (e.width as f64 - 1.0) / 2.0;
            let ee = k.cy - (e.height as f64 - 1.0) / 2.0;
            let _ = write!(
                s,
                " v{v:.12} Ra0 Rb0 Rc0 Rd0 Re0 a{a:.12} b{b:.12} c{c:.12} d{d:.12} e{ee:.12} g0"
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

/// Hugin's `(a, b, c)` and the focal ratio `u = f_h / f` for our lens on a `w × h` image (see the
/// module doc).
fn brown_to_hugin(k: &Intrinsics, w: usize, h: usize) -> Result<(f64, f64, f64, f64)> {
    if !k.has_distortion() {
        return Ok((0.0, 0.0, 0.0, 1.0));
    }
    k.validate_for_size(w, h)?;
    let big_r = w.min(h) as f64 / 2.0;
    let s = big_r / k.f;
    let (k1, k2) = (k.k1 * s * s, k.k2 * s.powi(4));
    let mut u = 1.0f64;
    for _ in 0..50 {
        let g = u.powi(5) - u.powi(4) - k1 * u * u - k2;
        let dg = 5.0 * u.powi(4) - 4.0 * u.powi(3) - 2.0 * k1 * u;
        let step = g / dg;
        u -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    if !(u.is_finite() && u > 0.0) {
        return Err(Error::InvalidIntrinsics(format!(
            "distortion k1 = {}, k2 = {} has no Hugin equivalent",
            k.k1, k.k2
        )));
    }
    let target = |r: f64| (1.0 + k1 * r * r / (u * u) + k2 * r.powi(4) / u.powi(4)) / u;
    if k.k2 == 0.0 {
        return Ok((0.0, k1 / u.powi(3), 0.0, u));
    }
    // Ideal radius of the farthest corner, in units of R: u ρ_u / s.
    let rd = k.corner_radius2(w as f64 - 1.0, h as f64 - 1.0).sqrt();
    let ru = k.undistort(glam::DVec2::new(rd, 0.0)).map_or(rd, |n| n.x);
    let r_max = u * ru / s;
    // h(r) = 1 + a (r³ − 1) + b (r² − 1) + c (r − 1) fitted to target(r).
    let mut ata = vec![vec![0.0; 3]; 3];
    let mut atb = [0.0; 3];
    for i in 0..64 {
        let r = r_max * (i as f64 + 0.5) / 64.0;
        let row = [r.powi(3) - 1.0, r * r - 1.0, r - 1.0];
        let y = target(r) - 1.0;
        for p in 0..3 {
            atb[p] += row[p] * y;
            for q in 0..3 {
                ata[p][q] += row[p] * row[q];
            }
        }
    }
    let x = crate::geometry::linalg::cholesky_solve(ata, &atb)?;
    Ok((x[0], x[1], x[2], u))
}

/// Our intrinsics from Hugin's `v` (`hfov_deg`), `a, b, c` and shifts `d, e` on a `w × h` image
/// (see the module doc).
fn hugin_to_brown(
    lens: Lens,
    hfov_deg: f64,
    abc: [f64; 3],
    shift: [f64; 2],
    w: usize,
    h: usize,
) -> Result<Intrinsics> {
    let [a, b, c] = abc;
    let mut k = Intrinsics::from_hfov_lens(lens, hfov_deg, w, h)?;
    k.cx += shift[0];
    k.cy += shift[1];
    if a == 0.0 && b == 0.0 && c == 0.0 {
        return Ok(k);
    }
    let delta = 1.0 - a - b - c;
    if !(delta > 0.0 && delta.is_finite()) {
        return Err(Error::InvalidIntrinsics(format!(
            "Hugin lens a = {a}, b = {b}, c = {c} has 1 − a − b − c ≤ 0"
        )));
    }
    k.f *= delta;
    let s = w.min(h) as f64 / 2.0 / k.f;
    let ds = delta * s;
    if a == 0.0 && c == 0.0 {
        k.k1 = b / delta / (ds * ds);
        return Ok(k);
    }
    // ρ_d/ρ_u − 1 = (c/δ) r + (b/δ) r² + (a/δ) r³ with r = ρ_u/(δ s), fitted by k1 ρ² + k2 ρ⁴.
    let rho_max = k.corner_radius2(w as f64 - 1.0, h as f64 - 1.0).sqrt() * 1.1;
    let (mut m, mut y) = ([[0.0; 2]; 2], [0.0; 2]);
    for i in 0..64 {
        let rho = rho_max * (i as f64 + 0.5) / 64.0;
        let r = rho / ds;
        let t = (c * r + b * r * r + a * r.powi(3)) / delta;
        let basis = [rho * rho, rho.powi(4)];
        for p in 0..2 {
            y[p] += basis[p] * t;
            for q in 0..2 {
                m[p][q] += basis[p] * basis[q];
            }
        }
    }
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if det.is_nan() || det.abs() <= 1e-300 {
        return Err(Error::InvalidIntrinsics(
            "cannot fit the Hugin lens polynomial".into(),
        ));
    }
    k.k1 = (y[0] * m[1][1] - y[1] * m[0][1]) / det;
    k.k2 = (m[0][0] * y[1] - m[1][0] * y[0]) / det;
    Ok(k)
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
            Error::Pto(format!(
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
        // Hugin's lower-case variables are one letter, so `ynan` and `yinf` are y = NaN and
        // y = ∞ (refused later), not an unknown variable `ynan`.
        let one_letter = tok.starts_with(|c: char| c.is_ascii_lowercase())
            && tok.len() > 1
            && tok.is_char_boundary(1)
            && tok[1..].parse::<f64>().is_ok();
        let split = if one_letter {
            1
        } else {
            tok.find(|c: char| !c.is_ascii_alphabetic())
                .unwrap_or(tok.len())
        };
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
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows: Vec<(String, Vars, usize)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.starts_with("i ") {
            let (name, vars) = parse_i_line(line, n + 1)?;
            // Every number of every photo, used below or not (a NaN left in a project is a
            // broken one, whichever photo has it).
            if let Some((key, Val::Num(v))) = vars
                .iter()
                .find(|(_, v)| matches!(v, Val::Num(x) if !x.is_finite()))
            {
                return Err(Error::Pto(format!(
                    "pto line {}: '{key}' = {v} is not a number; fix or remove it in Hugin",
                    n + 1
                )));
            }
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
                        return Err(Error::Pto(format!(
                            "pto line {}: '{key}={j}' links to image {j}, but there are only {} images",
                            rows[i].2,
                            rows.len()
                        )));
                    }
                    i = *j;
                }
            }
        }
        Err(Error::Pto(format!(
            "pto line {}: the '{key}' links form a cycle",
            rows[i].2
        )))
    };
    let mut images = Vec::with_capacity(rows.len());
    for (i, (name, _, line)) in rows.iter().enumerate() {
        let need = |key: &str| -> Result<f64> {
            get(i, key)?
                .ok_or_else(|| Error::Pto(format!("pto line {line}: image has no '{key}' value")))
        };
        let (w, h) = (need("w")?, need("h")?);
        let side = 8.0..=MAX_SIDE as f64;
        if !(side.contains(&w) && side.contains(&h) && w.fract() == 0.0 && h.fract() == 0.0) {
            return Err(Error::Pto(format!(
                "pto line {line}: image size {}×{} must be whole numbers from 8 to {MAX_SIDE}",
                crate::error::num(w),
                crate::error::num(h)
            )));
        }
        let angle = |key: &str| -> Result<f64> {
            let v = get(i, key)?.unwrap_or(0.0);
            if !(v.is_finite() && v.abs() <= 360.0) {
                return Err(Error::Pto(format!(
                    "pto line {line}: '{key}' = {} is not an angle of −360° to 360°",
                    crate::error::num(v)
                )));
            }
            Ok(v.to_radians())
        };
        let q = from_yaw_pitch_roll(angle("y")?, angle("p")?, angle("r")?);
        let short = name.rsplit(['/', '\\']).next().unwrap_or(name).to_string();
        let name = if short.is_empty() {
            format!("img_{i:03}")
        } else {
            short
        };
        images.push(CameraEntry::new(name, w as usize, h as usize, q));
    }
    let (w0, h0) = (images[0].width, images[0].height);
    let v = get(0, "v")?.ok_or_else(|| {
        Error::Pto(format!(
            "pto line {}: image 0 has no field of view 'v'",
            rows[0].2
        ))
    })?;
    let ftype = get(0, "f")?.unwrap_or(0.0);
    let projection = (ftype >= 0.0 && ftype.fract() == 0.0)
        .then(|| Lens::from_hugin_type(ftype as u32))
        .flatten()
        .ok_or_else(|| {
            Error::Pto(format!(
                "pto line {}: lens type f{ftype} is not a lens this program knows: use f0 \
                 (rectilinear), f2 or f3 (fisheye), f8 (orthographic), f10 (stereographic) or \
                 f21 (equisolid)",
                rows[0].2
            ))
        })?;
    // Image i's lens from its field of view `v` and its a, b, c, d, e.
    let lens = |i: usize, v: f64, w: usize, h: usize| -> Result<Intrinsics> {
        let num = |key: &str| -> Result<f64> {
            let v = get(i, key)?.unwrap_or(0.0);
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Error::Pto(format!(
                    "pto line {}: '{key}' is not finite",
                    rows[i].2
                )))
            }
        };
        hugin_to_brown(
            projection,
            v,
            [num("a")?, num("b")?, num("c")?],
            [num("d")?, num("e")?],
            w,
            h,
        )
    };
    let k = lens(0, v, w0, h0)?;
    // Photos with a field of view of their own (not linked to image 0's): their own focal length.
    for i in 1..images.len() {
        let vi = get(i, "v")?.unwrap_or(v);
        if vi != v && vi.is_finite() {
            let ki = lens(i, vi, images[i].width, images[i].height)?;
            images[i].set_focal(Some(ki.f));
        }
    }
    let mut set = CameraSet::new(k, images);
    set.validate()?;
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::quat_to_mat;

    fn set() -> CameraSet {
        let k = Intrinsics::from_hfov(63.0, 640, 480).unwrap();
        let images = [(10.0, -20.0, 3.0), (-170.0, 45.0, -7.5), (95.0, 0.0, 0.0)]
            .iter()
            .enumerate()
            .map(|(i, &(y, p, r)): (usize, &(f64, f64, f64))| {
                let q = from_yaw_pitch_roll(y.to_radians(), p.to_radians(), r.to_radians());
                CameraEntry::new(format!("dir with space/img_{i}.png"), 640, 480, q)
            })
            .collect();
        CameraSet::new(k, images)
    }

    /// Every lens goes out as Hugin's lens type and its field of view through the lens, and comes
    /// back the same (f to 1e-6 px).
    #[test]
    fn lens_types_round_trip() {
        for lens in Lens::ALL {
            let mut s = set();
            s.intrinsics = Intrinsics::from_hfov_lens(lens, 100.0, 640, 480).unwrap();
            s.intrinsics.k1 = -0.01;
            let text = to_pto(&s, 4000, "").unwrap();
            assert!(text.contains(&format!("i w640 h480 f{} ", lens.hugin_type())));
            let back = from_pto(&text).unwrap();
            assert_eq!(back.intrinsics.lens, lens);
            assert!((back.intrinsics.f - s.intrinsics.f).abs() < 1e-6, "{lens}");
            assert!(
                (back.intrinsics.k1 - s.intrinsics.k1).abs() < 1e-9,
                "{lens}"
            );
        }
        let bad = to_pto(&set(), 4000, "").unwrap().replace(" f0 ", " f4 ");
        assert!(from_pto(&bad)
            .unwrap_err()
            .to_string()
            .contains("f21 (equisolid)"));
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
            let ang = crate::geometry::rotation::angle_of(m).to_degrees();
            assert!(ang < 1e-9, "{ang}°");
        }
    }

    #[test]
    fn per_photo_focal_lengths_round_trip() {
        let mut s = set();
        s.intrinsics.k1 = -0.05;
        let f1 = s.intrinsics.f * 1.013;
        s.images[1].set_focal(Some(f1));
        let back = from_pto(&to_pto(&s, 4000, "").unwrap()).unwrap();
        assert_eq!(back.images[0].focal, None);
        assert_eq!(back.images[2].focal, None);
        let f = back.intrinsics_of(1).f;
        assert!((f / f1 - 1.0).abs() < 1e-9, "{f} vs {f1}");
        assert!((back.intrinsics_of(1).k1 + 0.05).abs() < 1e-9);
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
            let ang = crate::geometry::rotation::angle_of(
                quat_to_mat(e.q).transpose() * quat_to_mat(want),
            )
            .to_degrees();
            assert!(ang < 1e-6, "{ang}");
            assert!((y2.to_degrees() - y).abs() < 1e-6, "{y2}");
            assert!((p2.to_degrees() - p).abs() < 1e-6);
            assert!((r2.to_degrees() - r).abs() < 1e-6);
        }
        assert!((set.intrinsics.hfov_deg(640) - 70.5).abs() < 1e-9);
    }

    #[test]
    fn distortion_round_trips_through_hugin_lens_variables() {
        let base = set();
        // k2 = 0: exact (a = c = 0).
        let mut s = base.clone();
        s.intrinsics.k1 = -0.05;
        let text = to_pto(&s, 4000, "").unwrap();
        assert!(text.contains(" a0.000000000000 ") && text.contains(" c0.000000000000 "));
        let back = from_pto(&text).unwrap();
        assert!((back.intrinsics.f / s.intrinsics.f - 1.0).abs() < 1e-10);
        assert!(
            (back.intrinsics.k1 + 0.05).abs() < 1e-10,
            "{}",
            back.intrinsics.k1
        );
        assert_eq!(back.intrinsics.k2, 0.0);
        let sc = 240.0 / s.intrinsics.f;
        let (_, b, _, u) = brown_to_hugin(&s.intrinsics, 640, 480).unwrap();
        assert!((b / (-0.05 * sc * sc) - 1.0).abs() < 0.05, "b = {b}");
        assert!(
            u < 1.0,
            "barrel: Hugin's ideal focal is the shorter one, u = {u}"
        );
        // k2 ≠ 0: least squares both ways; the pixels agree to 0.06 px over a 640×480 image.
        s.intrinsics.k1 = -0.08;
        s.intrinsics.k2 = 0.02;
        let back = from_pto(&to_pto(&s, 4000, "").unwrap()).unwrap();
        let (k0, k1) = (s.intrinsics, back.intrinsics);
        let mut worst = 0.0f64;
        for (u, v) in [
            (0.0, 0.0),
            (639.0, 479.0),
            (320.0, 0.0),
            (0.0, 240.0),
            (500.0, 100.0),
        ] {
            let (pu, pv) = k1.project(k0.unproject(u, v)).unwrap();
            worst = worst.max((pu - u).hypot(pv - v));
        }
        assert!(worst < 0.1, "worst pixel difference {worst}");
    }

    #[test]
    fn bad_projects_are_errors() {
        assert!(from_pto("p f2 w10 h5\n").is_err());
        assert!(from_pto("i w640 h480 f0 v=3 y0 p0 r0 n\"a\"\n").is_err());
        assert!(from_pto("i w640 h480 f0 v60 y0 p0 r0 n\"a\n").is_err());
        assert!(from_pto("i w640 f0 v60 y0 p0 r0 n\"a\"\n").is_err());
    }

    #[test]
    fn a_number_that_is_not_one_is_refused_on_any_photo_line() {
        let line = |extra: &str, y: u32| {
            format!("i w640 h480 f0 v=0 y{y} p0 r0 {extra} n\"img_{y}.png\"\n")
        };
        for bad in ["vnan", "vinf", "bnan", "Eev-inf"] {
            let text = format!(
                "i w640 h480 f0 v60 y0 p0 r0 n\"a.png\"\n{}{}",
                line("", 40),
                line(bad, 80)
            );
            let e = from_pto(&text).unwrap_err().to_string();
            assert!(
                e.contains("pto line 3") && e.contains("is not a number"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn a_byte_order_mark_is_skipped() {
        let text = "\u{feff}i w640 h480 f0 v60 y0 p0 r0 n\"a.png\"\n";
        assert_eq!(from_pto(text).unwrap().images.len(), 1);
    }
}
