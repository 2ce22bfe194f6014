//! Steered BRIEF descriptors: 256 intensity comparisons of pixel pairs in a 27×27 patch of the
//! smoothed plane, the pattern rotated by the corner's orientation (ORB without the learned
//! pattern).
//!
//! Why binary: matching every photo against every other is the stage's largest cost (the photos'
//! order means nothing), and a 256-bit Hamming distance is a few machine instructions. The
//! comparisons are invariant to gain and offset (exposure differences between photos), and the
//! steering to in-plane rotation (rows at different pitches, a zenith shot). The pattern is drawn
//! once from an isotropic Gaussian (BRIEF's "G II" layout) with a fixed seed, and rotated copies are
//! made for 32 orientation bins.

use super::features::Corner;
use super::plane::Plane;

/// A 256-bit descriptor.
pub type Descriptor = [u64; 4];

/// Half-size of the pattern: every sampled point is within this many pixels of the corner on each
/// axis before rotation (so within `PATTERN_RADIUS·√2` after; the detector's margin covers it).
pub const PATTERN_RADIUS: i32 = 13;
const BINS: usize = 32;

/// Deterministic xorshift64* generator (the module's own; no `rand` dependency).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform integer in `0..n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The comparison pattern: 256 point pairs, then its rotations.
pub struct Pattern {
    /// Per orientation bin, 256 pairs of `(dx, dy)` offsets.
    rotated: Vec<[[(i32, i32); 2]; 256]>,
}

impl Default for Pattern {
    fn default() -> Self {
        Self::new()
    }
}

impl Pattern {
    pub fn new() -> Self {
        let mut rng = Rng::new(0x5EED_B81E);
        let sigma = (2 * PATTERN_RADIUS + 1) as f64 / 5.0;
        let r = PATTERN_RADIUS as f64;
        let mut draw = || loop {
            let x = rng.normal() * sigma;
            let y = rng.normal() * sigma;
            if x.abs() <= r && y.abs() <= r {
                break (x, y);
            }
        };
        let base: Vec<[(f64, f64); 2]> = (0..256).map(|_| [draw(), draw()]).collect();
        let rotated = (0..BINS)
            .map(|b| {
                let a = b as f64 * std::f64::consts::TAU / BINS as f64;
                let (s, c) = a.sin_cos();
                let mut out = [[(0i32, 0i32); 2]; 256];
                for (o, pr) in out.iter_mut().zip(&base) {
                    for (k, &(x, y)) in pr.iter().enumerate() {
                        o[k] = (
                            (c * x - s * y).round() as i32,
                            (s * x + c * y).round() as i32,
                        );
                    }
                }
                out
            })
            .collect();
        Self { rotated }
    }

    /// Descriptors of `corners` on the smoothed plane `s` (corners must be inside the detector's
    /// margin, which is at least `PATTERN_RADIUS·√2 + 1`).
    pub fn describe(&self, s: &Plane, corners: &[Corner]) -> Vec<Descriptor> {
        let w = s.width as i32;
        let h = s.height as i32;
        corners
            .iter()
            .map(|c| {
                let bin = ((c.angle as f64 / std::f64::consts::TAU * BINS as f64).round() as i64)
                    .rem_euclid(BINS as i64) as usize;
                let pat = &self.rotated[bin];
                let cx = c.x.round() as i32;
                let cy = c.y.round() as i32;
                let px = |(dx, dy): (i32, i32)| {
                    let x = (cx + dx).clamp(0, w - 1);
                    let y = (cy + dy).clamp(0, h - 1);
                    s.data[(y * w + x) as usize]
                };
                let mut d = [0u64; 4];
                for (k, pr) in pat.iter().enumerate() {
                    if px(pr[0]) < px(pr[1]) {
                        d[k >> 6] |= 1u64 << (k & 63);
                    }
                }
                d
            })
            .collect()
    }
}

/// Hamming distance of two descriptors.
#[inline]
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    (a[0] ^ b[0]).count_ones()
        + (a[1] ^ b[1]).count_ones()
        + (a[2] ^ b[2]).count_ones()
        + (a[3] ^ b[3]).count_ones()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::auto::plane::gaussian;

    #[test]
    fn rotated_patch_gives_a_close_descriptor() {
        // A random texture and the same texture rotated by 90°: the steered descriptors of the
        // centre agree far better than chance (128 bits).
        let n = 81;
        let mut rng = Rng::new(3);
        let mut a = Plane::new(n, n, 0.0);
        for v in &mut a.data {
            *v = rng.uniform() as f32;
        }
        let a = gaussian(&a, 1.5);
        let mut b = Plane::new(n, n, 0.0);
        for y in 0..n {
            for x in 0..n {
                // b(x, y) = a(y, n-1-x): a rotated by +90° in image coordinates.
                b.data[y * n + x] = a.data[(n - 1 - x) * n + y];
            }
        }
        let c = (n / 2) as f32;
        let pat = Pattern::new();
        let ca = Corner {
            x: c,
            y: c,
            score: 1.0,
            angle: 0.0,
        };
        let cb = Corner {
            angle: std::f32::consts::FRAC_PI_2,
            ..ca
        };
        let da = pat.describe(&a, &[ca])[0];
        let db = pat.describe(&b, &[cb])[0];
        let dist = hamming(&da, &db);
        assert!(dist < 40, "{dist}");
        let wrong = pat.describe(&b, &[ca])[0];
        assert!(hamming(&da, &wrong) > 80);
    }
}
