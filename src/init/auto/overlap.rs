//! Adjacency of the placed photos: which pairs' views overlap.
//!
//! The dense aligner correlates exactly the declared pairs, so they must be the pairs that overlap
//! at the found rotations, not only the pairs that matched (two photos of plain sky overlap and
//! match nothing). Same definition as the crate's `adjacency::from_view_overlap` and
//! `../shared/bench/synth.py --overlap`: the mean over both directions of the fraction of a
//! 24×24 grid of one photo's pixels that land inside the other exceeds 10 %.

use glam::{DMat3, DVec3};

use super::geometry::{project_lens, ray_lens};
use crate::geometry::Lens;

/// A placed photo: world → camera rotation, focal length, full-resolution size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedView {
    pub r: DMat3,
    pub f: f64,
    pub width: usize,
    pub height: usize,
    pub lens: Lens,
}

/// Fraction of `a`'s grid that lands inside `b`.
pub fn fraction(a: &PlacedView, b: &PlacedView) -> f64 {
    let m = b.r * a.r.transpose();
    let n = 24;
    let (ca, ra) = ((a.width as f64 - 1.0) / 2.0, (a.height as f64 - 1.0) / 2.0);
    let (hx, hy) = (b.width as f64 / 2.0, b.height as f64 / 2.0);
    let mut inside = 0;
    for i in 0..n {
        for j in 0..n {
            let u = (j as f64 + 0.5) * a.width as f64 / n as f64 - 0.5 - ca;
            let v = (i as f64 + 0.5) * a.height as f64 / n as f64 - 0.5 - ra;
            let c = m * ray_lens(a.lens, u, v, a.f, 0.0);
            let Some([x, y]) = project_lens(b.lens, c, b.f) else {
                continue;
            };
            if x.abs() <= hx && y.abs() <= hy {
                inside += 1;
            }
        }
    }
    inside as f64 / (n * n) as f64
}

/// Pairs `[i, j]`, `i < j`, of the views (None: not placed) overlapping by more than
/// `threshold`, mean of both directions.
pub fn adjacency(views: &[Option<PlacedView>], threshold: f64) -> Vec<[usize; 2]> {
    let axis: Vec<Option<(DVec3, f64)>> = views
        .iter()
        .map(|v| {
            v.map(|v| {
                let half = (v.width as f64 / 2.0).hypot(v.height as f64 / 2.0) / v.f;
                (v.r.transpose() * DVec3::Z, half.atan())
            })
        })
        .collect();
    let mut out = Vec::new();
    for i in 0..views.len() {
        for j in i + 1..views.len() {
            let (Some(a), Some(b)) = (&views[i], &views[j]) else {
                continue;
            };
            let (Some((za, ha)), Some((zb, hb))) = (axis[i], axis[j]) else {
                continue;
            };
            if za.dot(zb).clamp(-1.0, 1.0).acos() >= ha + hb {
                continue;
            }
            if 0.5 * (fraction(a, b) + fraction(b, a)) > threshold {
                out.push([i, j]);
            }
        }
    }
    out
}
