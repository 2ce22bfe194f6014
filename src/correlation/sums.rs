//! What one pair's terms add up to: per direction the sums of residuals, gradients and
//! Gauss–Newton blocks ([`DirectionSums`], flattened for the split over workers), and the pair's
//! rotation and quaternion blocks ([`PairSystem`]).

use glam::{DMat3, DVec3};

use super::NI;
use crate::geometry::rotation::{tangent_basis, Quat};

/// Sums over the terms of one direction, in the WORLD frame. Intrinsics in the order of
/// [`N_COLUMNS`] (derivatives with respect to the full-resolution values); k1, k2 entries are
/// zero unless [`TermOptions::distortion`] asks for them, [`LN_FB`] unless [`TermOptions::zoom`]
/// does. When the two photos' focal lengths differ, the f column is along both scaled together,
/// per unit of the target's (see [`crate::geometry::camera::WarpPoint::dp`]): for one shared f with
/// `f_i = z_i f`, `∂e/∂f = z_b` × that column.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DirectionSums {
    /// Σ e² (Σ of the Huber cost `ρ(e)`, scaled so ρ = e² below δ, when robust).
    pub sse: f64,
    /// Number of terms.
    pub count: u64,
    /// Terms beyond the Huber threshold (down-weighted).
    pub downweighted: u64,
    /// Σ j jᵀ with j = ∂e/∂θ_target (symmetric 3×3).
    pub h_rot: DMat3,
    /// Σ e j.
    pub g_rot: DVec3,
    /// Σ j kᵀ with k = ∂e/∂(f, cx, cy, k1, k2, ln f_b): column c is Σ j k_c.
    pub h_rot_int: [DVec3; NI],
    /// Σ k kᵀ.
    pub h_int: [[f64; NI]; NI],
    /// Σ e k.
    pub g_int: [f64; NI],
}

impl DirectionSums {
    /// Number of f64 in [`DirectionSums::to_flat`].
    pub const FLAT_LEN: usize = 3 + 9 + 3 + 3 * NI + NI * NI + NI;

    /// Appends every field as f64 (counts are exact below 2⁵³), for sending to another replica.
    pub fn to_flat(&self, out: &mut Vec<f64>) {
        out.extend([self.sse, self.count as f64, self.downweighted as f64]);
        out.extend(self.h_rot.to_cols_array());
        out.extend(self.g_rot.to_array());
        for v in &self.h_rot_int {
            out.extend(v.to_array());
        }
        for r in &self.h_int {
            out.extend(r);
        }
        out.extend(self.g_int);
    }

    /// The inverse of [`DirectionSums::to_flat`]; `None` when `x` is shorter than
    /// [`DirectionSums::FLAT_LEN`].
    pub fn from_flat(x: &[f64]) -> Option<Self> {
        if x.len() < Self::FLAT_LEN {
            return None;
        }
        let mut it = x.iter().copied();
        let mut next = || it.next().unwrap_or(0.0);
        let mut s = DirectionSums {
            sse: next(),
            count: next() as u64,
            downweighted: next() as u64,
            ..Default::default()
        };
        s.h_rot = DMat3::from_cols_array(&std::array::from_fn(|_| next()));
        s.g_rot = DVec3::from_array(std::array::from_fn(|_| next()));
        for v in &mut s.h_rot_int {
            *v = DVec3::from_array(std::array::from_fn(|_| next()));
        }
        for r in &mut s.h_int {
            *r = std::array::from_fn(|_| next());
        }
        s.g_int = std::array::from_fn(|_| next());
        Some(s)
    }

    fn add(&mut self, o: &DirectionSums) {
        self.sse += o.sse;
        self.count += o.count;
        self.downweighted += o.downweighted;
        self.h_rot += o.h_rot;
        self.g_rot += o.g_rot;
        for c in 0..NI {
            self.h_rot_int[c] += o.h_rot_int[c];
            self.g_int[c] += o.g_int[c];
            for d in 0..NI {
                self.h_int[c][d] += o.h_int[c][d];
            }
        }
    }
}

/// Both directions of one adjacent pair `(a, b)`: `ab` has target b (terms on a's grid), `ba` target a.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairSystem {
    pub ab: DirectionSums,
    pub ba: DirectionSums,
}

/// The seed's quaternion-space blocks for one pair: `G_x = Σ e ∂e/∂q_x`, `H_xy = Σ ∂e/∂q_x ∂e/∂q_yᵀ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuatBlocks {
    pub g_a: [f64; 4],
    pub g_b: [f64; 4],
    pub h_aa: [[f64; 4]; 4],
    pub h_ab: [[f64; 4]; 4],
    pub h_bb: [[f64; 4]; 4],
}

impl PairSystem {
    /// Σ e² over both directions.
    pub fn sse(&self) -> f64 {
        self.ab.sse + self.ba.sse
    }

    /// Terms over both directions.
    pub fn count(&self) -> u64 {
        self.ab.count + self.ba.count
    }

    /// Gradient and Hessian blocks of this pair with respect to the two rotations' tangent
    /// coordinates `(θ_a, θ_b)`: returns `(g_a, g_b, H_aa, H_ab, H_bb)`.
    pub fn rotation_blocks(&self) -> (DVec3, DVec3, DMat3, DMat3, DMat3) {
        // Direction a→b: ∂e/∂θ_b = j, ∂e/∂θ_a = −j; direction b→a the other way round.
        let g_b = self.ab.g_rot - self.ba.g_rot;
        let g_a = self.ba.g_rot - self.ab.g_rot;
        let h = self.ab.h_rot + self.ba.h_rot;
        (g_a, g_b, h, -h, h)
    }

    /// The seed's 4-D quaternion blocks, mapped through the tangent bases `B(q_a)`, `B(q_b)`:
    /// `∂e/∂q = B (∂e/∂θ)` since ∂e/∂q has no component along q.
    pub fn quaternion_blocks(&self, qa: Quat, qb: Quat) -> QuatBlocks {
        let (g_a, g_b, h_aa, h_ab, h_bb) = self.rotation_blocks();
        let (ba, bb) = (tangent_basis(qa), tangent_basis(qb));
        let vec4 = |b: &[Quat; 3], g: DVec3| {
            let mut out = [0.0; 4];
            for (k, o) in out.iter_mut().enumerate() {
                *o = b[0][k] * g.x + b[1][k] * g.y + b[2][k] * g.z;
            }
            out
        };
        let mat4 = |bl: &[Quat; 3], m: DMat3, br: &[Quat; 3]| {
            let mut out = [[0.0; 4]; 4];
            for (r, row) in out.iter_mut().enumerate() {
                for (c, o) in row.iter_mut().enumerate() {
                    for s in 0..3 {
                        for t in 0..3 {
                            *o += bl[s][r] * m.col(t)[s] * br[t][c];
                        }
                    }
                }
            }
            out
        };
        QuatBlocks {
            g_a: vec4(&ba, g_a),
            g_b: vec4(&bb, g_b),
            h_aa: mat4(&ba, h_aa, &ba),
            h_ab: mat4(&ba, h_ab, &bb),
            h_bb: mat4(&bb, h_bb, &bb),
        }
    }
}

#[inline]
pub(super) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Adds several direction sums (e.g. partial sums from threads).
pub fn sum_directions<'a>(parts: impl IntoIterator<Item = &'a DirectionSums>) -> DirectionSums {
    let mut s = DirectionSums::default();
    for p in parts {
        s.add(p);
    }
    s
}
