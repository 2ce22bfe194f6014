//! Synthetic capture sets with exact ground truth: perspective views of a procedural, richly
//! textured 360° scene (no file needed) or of an equirectangular panorama.
//!
//! The equirectangular frame follows `../shared/bench/synth.py`: world x right, y down, z forward at
//! longitude 0; longitude grows to the right, latitude up; pixel x ↔ `lon = ((x+½)/W − ½)·2π`,
//! y ↔ `lat = (½ − (y+½)/H)·π`.

use glam::DVec3;

use crate::cameras::{CameraEntry, CameraSet};
use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{axis_angle, mat_to_quat, quat_to_mat, Quat};
use crate::geometry::{ImageCircle, Lens};
use crate::graph::adjacency::from_view_overlap;
use crate::graph::grid::Grid;
use crate::imaging::image::RgbaImage;

/// Something that has a colour (0–255 RGB) in every world direction.
pub trait Scene: Sync {
    fn color(&self, dir: DVec3) -> [f32; 3];
}

/// A seam-free procedural scene: fractal value noise evaluated in 3-D on the unit sphere, mapped
/// through a palette, plus coloured discs. Texture at every scale from ~90° down to ~0.3°.
#[derive(Clone, Debug)]
pub struct ProceduralScene {
    pub seed: u64,
}

impl ProceduralScene {
    fn noise(&self, p: DVec3, salt: u64) -> f64 {
        let fl = p.floor();
        let t = p - fl;
        let s = t * t * (DVec3::splat(3.0) - 2.0 * t);
        let (ix, iy, iz) = (fl.x as i64, fl.y as i64, fl.z as i64);
        let h = |x: i64, y: i64, z: i64| -> f64 {
            let mut k = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
                ^ self.seed.wrapping_mul(0x27D4_EB2F_1656_67C5)
                ^ salt;
            k ^= k >> 31;
            k = k.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            k ^= k >> 29;
            (k >> 11) as f64 / (1u64 << 53) as f64
        };
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let x00 = lerp(h(ix, iy, iz), h(ix + 1, iy, iz), s.x);
        let x10 = lerp(h(ix, iy + 1, iz), h(ix + 1, iy + 1, iz), s.x);
        let x01 = lerp(h(ix, iy, iz + 1), h(ix + 1, iy, iz + 1), s.x);
        let x11 = lerp(h(ix, iy + 1, iz + 1), h(ix + 1, iy + 1, iz + 1), s.x);
        lerp(lerp(x00, x10, s.y), lerp(x01, x11, s.y), s.z)
    }

    fn fbm(&self, d: DVec3, base: f64, octaves: u32, gain: f64, salt: u64) -> f64 {
        let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, base, 0.0);
        for o in 0..octaves {
            sum += amp * self.noise(d * freq + DVec3::splat(o as f64 * 17.3), salt + o as u64);
            norm += amp;
            amp *= gain;
            freq *= 2.03;
        }
        sum / norm
    }
}

impl Scene for ProceduralScene {
    fn color(&self, d: DVec3) -> [f32; 3] {
        let d = d.normalize();
        let detail = self.fbm(d, 3.0, 8, 0.72, 1);
        let hue = self.fbm(d, 1.5, 3, 0.5, 99);
        let tone = (detail - 0.5) * 2.2 + 0.5;
        let base = [
            0.55 + 0.45 * (std::f64::consts::TAU * hue).sin(),
            0.55 + 0.45 * (std::f64::consts::TAU * hue + 2.1).sin(),
            0.55 + 0.45 * (std::f64::consts::TAU * hue + 4.2).sin(),
        ];
        let mut c = base.map(|b| (b * tone).clamp(0.0, 1.0));
        // A few crisp discs for sharp edges.
        let cells = (d * 6.0).floor();
        let centre = (cells + DVec3::splat(0.5)).normalize();
        let r = self.noise(cells * 1.7, 7) * 0.06 + 0.02;
        if (d - centre).length() < r {
            let k = self.noise(cells * 3.1, 8);
            c = [k, 1.0 - k, 0.5 * k + 0.25];
        }
        c.map(|v| (v * 255.0) as f32)
    }
}

/// A scene of piecewise-constant random cells at three scales and orientations (as the
/// automatic placement's own tests use), so its views have corners everywhere — T- and
/// X-junctions with random surroundings — for feature matching; the smooth [`ProceduralScene`]
/// has too few for the automatic placement to link every pair (tests of the web and Node paths
/// of `init::auto` use this one).
#[derive(Clone, Debug)]
pub struct CellScene {
    pub seed: u64,
}

impl CellScene {
    fn cell(p: DVec3, seed: u64) -> f64 {
        let mut h = (p.x.floor() as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (p.y.floor() as i64 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ (p.z.floor() as i64 as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
            ^ seed.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        h ^= h >> 33;
        h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
        h ^= h >> 33;
        (h >> 40) as f64 / (1u64 << 24) as f64
    }
}

impl Scene for CellScene {
    fn color(&self, d: DVec3) -> [f32; 3] {
        let d = d.normalize();
        let r1 = crate::geometry::rotation::exp_so3(DVec3::new(0.3, 0.7, -0.2));
        let r2 = crate::geometry::rotation::exp_so3(DVec3::new(-0.5, 0.1, 0.9));
        let s = self.seed;
        let v = 0.5 * Self::cell(d * 9.0, s)
            + 0.3 * Self::cell(r1 * d * 21.0, s + 1)
            + 0.2 * Self::cell(r2 * d * 47.0, s + 2);
        let tint = Self::cell(d * 4.0, s + 3) - 0.5;
        [v * (1.0 + 0.2 * tint), v, v * (1.0 - 0.2 * tint)]
            .map(|c| (c.clamp(0.0, 1.0) * 255.0) as f32)
    }
}

/// An equirectangular panorama (RGBA8) as a scene, sampled bilinearly, wrapping in longitude.
pub struct EquirectScene {
    pub image: RgbaImage,
}

impl Scene for EquirectScene {
    fn color(&self, d: DVec3) -> [f32; 3] {
        let (w, h) = (self.image.width as f64, self.image.height as f64);
        let lon = d.x.atan2(d.z);
        let lat = (-d.y).atan2(d.x.hypot(d.z));
        let ex = (lon / std::f64::consts::TAU + 0.5) * w - 0.5;
        let ey = ((0.5 - lat / std::f64::consts::PI) * h - 0.5).clamp(0.0, h - 1.0);
        let x0 = ex.floor();
        let (fx, fy) = (ex - x0, ey - ey.floor());
        let xi0 = (x0 as i64).rem_euclid(self.image.width as i64) as usize;
        let xi1 = (xi0 + 1) % self.image.width;
        let yi0 = ey.floor() as usize;
        let yi1 = (yi0 + 1).min(self.image.height - 1);
        let px = |x: usize, y: usize, c: usize| {
            self.image.data[(y * self.image.width + x) * 4 + c] as f64
        };
        [0, 1, 2].map(|c| {
            let top = px(xi0, yi0, c) * (1.0 - fx) + px(xi1, yi0, c) * fx;
            let bot = px(xi0, yi1, c) * (1.0 - fx) + px(xi1, yi1, c) * fx;
            (top * (1.0 - fy) + bot * fy) as f32
        })
    }
}

/// Renders one perspective view through `k`'s lens (its radial distortion included, as
/// `synth.py --radial` does): each pixel averages `ss × ss` samples of the scene, those outside
/// `k`'s image circle black (as `synth.py --circle`).
pub fn render_view(
    scene: &dyn Scene,
    q: Quat,
    k: &Intrinsics,
    width: usize,
    height: usize,
    ss: usize,
) -> RgbaImage {
    let rt = quat_to_mat(q).transpose();
    let ss = ss.max(1);
    let mut data = vec![0u8; width * height * 4];
    let row = |v: usize, out: &mut [u8]| {
        for u in 0..width {
            let mut acc = [0.0f32; 3];
            for sy in 0..ss {
                for sx in 0..ss {
                    let ox = (sx as f64 + 0.5) / ss as f64 - 0.5;
                    let oy = (sy as f64 + 0.5) / ss as f64 - 0.5;
                    let (x, y) = (u as f64 + ox, v as f64 + oy);
                    if k.circle
                        .is_some_and(|c| (x - c.cx).hypot(y - c.cy) > c.radius)
                    {
                        continue;
                    }
                    let c = scene.color(rt * k.unproject(x, y));
                    for i in 0..3 {
                        acc[i] += c[i];
                    }
                }
            }
            let n = (ss * ss) as f32;
            for i in 0..3 {
                out[u * 4 + i] = (acc[i] / n + 0.5).clamp(0.0, 255.0) as u8;
            }
            out[u * 4 + 3] = 255;
        }
    };
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        data.par_chunks_mut(width * 4)
            .enumerate()
            .for_each(|(v, out)| row(v, out));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    data.chunks_mut(width * 4)
        .enumerate()
        .for_each(|(v, out)| row(v, out));
    RgbaImage {
        width,
        height,
        data,
    }
}

/// How to perturb a synthetic set.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    pub width: usize,
    pub height: usize,
    pub hfov_deg: f64,
    /// Uniform ±degrees of roll on the true cameras.
    pub roll_jitter_deg: f64,
    /// Initial rotation error: this angle (degrees) about a random axis, per image.
    pub init_rot_deg: f64,
    /// Initial focal error, percent (random sign).
    pub init_f_pct: f64,
    /// Samples per pixel side.
    pub supersample: usize,
    pub seed: u64,
    /// Per-image gain `exp(σ N(0, 1))` on all channels, as `synth.py --gain-sigma`.
    pub gain_sigma: f64,
    /// Vignetting `1 − k ρ²` (ρ = 1 at the corners), as `synth.py --vignette`.
    pub vignette: f64,
    /// Gaussian noise σ in 8-bit levels, as `synth.py --noise`.
    pub noise: f64,
    /// True radial distortion of the lens (see [`crate::geometry::camera`]); the initial cameras get 0.
    pub radial_k1: f64,
    pub radial_k2: f64,
    /// The lens's projection (`hfov_deg` is through it, as `synth.py --lens --fov`); the
    /// initial cameras get the same lens.
    pub lens: Lens,
    /// A circular fisheye (`synth.py --circle D`): only the disc of this diameter (pixels) about
    /// the principal point is lit, the rest is black; the truth's intrinsics carry the circle,
    /// the initial cameras' do not (it is for the run to find). 0: the whole frame is lit.
    pub circle_diameter: f64,
}

/// The largest synthetic photo side, and the most pixels of a whole synthetic set.
pub const MAX_SYNTH_SIDE: usize = 8192;
pub const MAX_SYNTH_SET_PIXELS: usize = 1 << 30;

impl SynthOptions {
    /// Checks every setting for a set of `count` photos (sizes bounded so a typo cannot ask for
    /// terabytes; every number finite and in a range that makes a picture).
    pub fn validate(&self, count: usize) -> Result<()> {
        let bad = |m: String| Err(Error::BadOption(m));
        let side = 8..=MAX_SYNTH_SIDE;
        if !side.contains(&self.width) || !side.contains(&self.height) {
            return bad(format!(
                "synthetic photos of {}×{}: each side must be 8 to {MAX_SYNTH_SIDE} pixels",
                self.width, self.height
            ));
        }
        let total = (self.width * self.height).saturating_mul(count);
        if total > MAX_SYNTH_SET_PIXELS {
            return bad(format!(
                "{count} photos of {}×{} are {} megapixels; a synthetic set holds at most {}",
                self.width,
                self.height,
                total >> 20,
                MAX_SYNTH_SET_PIXELS >> 20
            ));
        }
        if !(1..=8).contains(&self.supersample) {
            return bad(format!("supersampling {} must be 1 to 8", self.supersample));
        }
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        for (what, v, lo, hi) in [
            ("roll jitter (degrees)", self.roll_jitter_deg, 0.0, 180.0),
            (
                "initial rotation error (degrees)",
                self.init_rot_deg,
                0.0,
                180.0,
            ),
            ("initial focal error (%)", self.init_f_pct, -90.0, 900.0),
            ("gain σ", self.gain_sigma, 0.0, 5.0),
            ("vignetting", self.vignette, -1.0, 1.0),
            ("noise σ (levels)", self.noise, 0.0, 255.0),
            ("radial k1", self.radial_k1, -10.0, 10.0),
            ("radial k2", self.radial_k2, -10.0, 10.0),
            ("circle diameter (pixels)", self.circle_diameter, 0.0, 1e5),
        ] {
            if !within(v, lo, hi) {
                return bad(format!(
                    "{what} {} must be between {} and {}",
                    crate::error::num(v),
                    crate::error::num(lo),
                    crate::error::num(hi)
                ));
            }
        }
        Ok(())
    }
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            hfov_deg: 60.0,
            roll_jitter_deg: 0.0,
            init_rot_deg: 2.0,
            init_f_pct: 5.0,
            supersample: 2,
            seed: 0,
            gain_sigma: 0.0,
            vignette: 0.0,
            noise: 0.0,
            radial_k1: 0.0,
            radial_k2: 0.0,
            lens: Lens::Rectilinear,
            circle_diameter: 0.0,
        }
    }
}

/// A rendered set: images, exact cameras, and perturbed initial cameras.
pub struct SynthSet {
    pub images: Vec<RgbaImage>,
    pub truth: CameraSet,
    pub init: CameraSet,
}

/// Small deterministic generator (SplitMix64) so sets are reproducible on every platform.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }
    /// Uniformly random unit vector.
    pub fn unit_vector(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(self.normal(), self.normal(), self.normal());
            if v.length() > 1e-6 {
                return v.normalize();
            }
        }
    }
}

/// Multiplies by `gain · (1 − vignette ρ²)`, adds Gaussian noise (σ in 8-bit levels), clips to 8 bits.
fn perturb_photometry(img: &mut RgbaImage, gain: f64, vignette: f64, noise: f64, rng: &mut Rng) {
    let (w, h) = (img.width, img.height);
    let inv = crate::photometric::inv_half_diag2(w, h);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    for (i, px) in img.data.chunks_exact_mut(4).enumerate() {
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        let rho2 = ((u - cx).powi(2) + (v - cy).powi(2)) * inv;
        let s = gain * (1.0 - vignette * rho2);
        for c in px.iter_mut().take(3) {
            let n = if noise > 0.0 {
                noise * rng.normal()
            } else {
                0.0
            };
            *c = (*c as f64 * s + n + 0.5).clamp(0.0, 255.0) as u8;
        }
    }
}

/// Renders a grid capture of `scene` with exact truth and perturbed initial cameras
/// (names `img_000.png`, …; adjacency as `synth.py` defines it: mean overlap > 10 %).
pub fn synth_set(scene: &dyn Scene, grid: &Grid, o: &SynthOptions) -> Result<SynthSet> {
    o.validate(grid.count())?;
    let k = Intrinsics {
        k1: o.radial_k1,
        k2: o.radial_k2,
        ..Intrinsics::from_hfov_lens(o.lens, o.hfov_deg, o.width, o.height)?
    };
    let k = Intrinsics {
        circle: (o.circle_diameter > 0.0).then_some(ImageCircle {
            cx: k.cx,
            cy: k.cy,
            radius: o.circle_diameter / 2.0,
        }),
        ..k
    };
    if o.width < 8 || o.height < 8 {
        return Err(Error::BadOption(
            "synthetic images must be at least 8×8".into(),
        ));
    }
    k.validate_for_size(o.width, o.height)?;
    let mut rng = Rng::new(o.seed);
    let truth_q: Vec<Quat> = grid
        .yaw_pitch_deg()
        .into_iter()
        .map(|(y, p)| {
            let roll = (2.0 * rng.uniform() - 1.0) * o.roll_jitter_deg;
            crate::geometry::rotation::from_yaw_pitch_roll(
                y.to_radians(),
                p.to_radians(),
                roll.to_radians(),
            )
        })
        .collect();
    let mut images: Vec<RgbaImage> = truth_q
        .iter()
        .map(|&q| render_view(scene, q, &k, o.width, o.height, o.supersample))
        .collect();
    // Photometric effects from their own stream, so the geometry does not depend on them.
    let mut prng = Rng::new(o.seed ^ 0xF070);
    let gains: Vec<f64> = images
        .iter_mut()
        .map(|img| {
            let g = (o.gain_sigma * prng.normal()).exp();
            if g != 1.0 || o.vignette != 0.0 || o.noise != 0.0 {
                perturb_photometry(img, g, o.vignette, o.noise, &mut prng);
            }
            g
        })
        .collect();
    let adjacency = from_view_overlap(&truth_q, &k, o.width, o.height, 0.1);
    let entry =
        |i: usize, q: Quat| CameraEntry::new(format!("img_{i:03}.png"), o.width, o.height, q);
    let truth_images = truth_q
        .iter()
        .enumerate()
        .map(|(i, &q)| CameraEntry {
            gain: (o.gain_sigma != 0.0).then_some([gains[i]; 3]),
            ..entry(i, q)
        })
        .collect();
    let truth = CameraSet {
        adjacency: Some(adjacency.clone()),
        ..CameraSet::new(k, truth_images)
    };
    let sign = if rng.uniform() < 0.5 { 1.0 } else { -1.0 };
    let init_images = truth_q
        .iter()
        .enumerate()
        .map(|(i, &q)| {
            let err = axis_angle(rng.unit_vector(), o.init_rot_deg.to_radians());
            entry(i, mat_to_quat(err * quat_to_mat(q)))
        })
        .collect();
    let init_k = Intrinsics::centred(k.f * (1.0 + sign * o.init_f_pct / 100.0), o.width, o.height)
        .with_lens(o.lens);
    let init = CameraSet {
        adjacency: Some(adjacency),
        ..CameraSet::new(init_k, init_images)
    };
    Ok(SynthSet {
        images,
        truth,
        init,
    })
}

/// Gauge-invariant rotation error between two camera sets (same images, same order): RMS and max
/// over all pairs of the angle of `(R_j R_iᵀ)_estᵀ (R_j R_iᵀ)_true`, in degrees — what
/// `../shared/bench/score.py` calls `rot_err_deg.all_pairs`.
pub fn pairwise_rotation_error_deg(est: &[Quat], truth: &[Quat]) -> (f64, f64) {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for i in 0..est.len() {
        for j in i + 1..est.len() {
            let re = quat_to_mat(est[j]) * quat_to_mat(est[i]).transpose();
            let rt = quat_to_mat(truth[j]) * quat_to_mat(truth[i]).transpose();
            let a = crate::geometry::rotation::angle_of(re.transpose() * rt).to_degrees();
            sum += a * a;
            max = max.max(a);
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn procedural_scene_is_textured_everywhere() {
        let scene = ProceduralScene { seed: 1 };
        let k = Intrinsics::from_hfov(60.0, 64, 48).unwrap();
        for (y, p) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.5), (3.0, -1.5)] {
            let img = render_view(
                &scene,
                crate::geometry::rotation::from_yaw_pitch_roll(y, p, 0.0),
                &k,
                64,
                48,
                1,
            );
            let (_, sd) = img.luminance().mean_std();
            assert!(sd > 0.03, "view yaw {y} pitch {p}: std {sd}");
        }
    }

    #[test]
    fn init_error_has_the_requested_size() {
        let scene = ProceduralScene { seed: 2 };
        let grid = Grid::parse("0:4").unwrap();
        let o = SynthOptions {
            width: 32,
            height: 24,
            hfov_deg: 100.0,
            ..Default::default()
        };
        let set = synth_set(&scene, &grid, &o).unwrap();
        for (a, b) in set.init.images.iter().zip(&set.truth.images) {
            let d = quat_to_mat(a.q) * quat_to_mat(b.q).transpose();
            assert!((crate::geometry::rotation::angle_of(d).to_degrees() - 2.0).abs() < 1e-9);
        }
        assert!((set.init.intrinsics.f / set.truth.intrinsics.f - 1.0).abs() - 0.05 < 1e-12);
    }
}
