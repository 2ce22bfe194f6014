//! The plain photos still left out, placed by their brightness at the very end
//! ([`Aligner::place_by_brightness`]).

use super::*;
use crate::init::coarse::{place_by_shading, Shading, ShadingInput, ShadingMap};
use crate::photometric::compensate_plane;

impl Aligner {
    /// Once, when nothing else is left to run: each photo still left out that is plain (on the
    /// coarsest level less than half the median photo's texture: sky with no detail) and of the
    /// base photo's size is placed by its brightness against the aligned photos
    /// ([`place_by_shading`]), the brightest-varying first, each one placed then helping the
    /// next (every one still out is tried again after a placement). It goes where the search
    /// puts it, with the gain found there, and is not refined: the band-passed objective has
    /// nothing to hold it by. The others stay out, their reason saying what the search found.
    pub(super) fn place_by_brightness(&mut self) {
        if self.shaded.is_some() {
            return;
        }
        let n = self.q.len();
        let base = self.opts.base_image;
        let top = self.search_top();
        let median = self.median_top_texture();
        let mut left: Vec<usize> = (0..n)
            .filter(|&i| {
                self.unplaced_reason(i).is_some()
                    && self.sizes[i] == self.sizes[base]
                    && self.pyramids[i].texture[top] < 0.5 * median
            })
            .collect();
        self.shaded = Some(Vec::new());
        if left.is_empty() {
            return;
        }
        // The reduced luminance with the vignetting divided out.
        let planes: Vec<Plane> = self
            .working
            .iter()
            .map(|w| {
                let mut p = w.channels[0].clone();
                compensate_plane(&mut p, 1.0, &self.photo.vignetting);
                p
            })
            .collect();
        // Most variation first: the clearest brightness to place by.
        let spread: Vec<f64> = planes
            .iter()
            .map(|p| {
                let (mean, std) = p.mean_std();
                std / mean.max(1e-9)
            })
            .collect();
        left.sort_by(|&a, &b| spread[b].total_cmp(&spread[a]));
        let level = self.working[base].level;
        let mut reasons: Vec<Option<String>> = vec![None; n];
        loop {
            let rot: Vec<DMat3> = self.q.iter().map(|&q| quat_to_mat(q)).collect();
            let aligned = self.aligned_of_base_size();
            let gains: Vec<f64> = (0..n).map(|j| self.photo.luma_gain(j)).collect();
            let inp = ShadingInput {
                planes: &planes,
                gains: &gains,
                rot: &rot,
                aligned: &aligned,
                k: &self.k,
                level,
            };
            let map = ShadingMap::new(&inp);
            let found = left.iter().enumerate().find_map(|(at, &i)| {
                match place_by_shading(&inp, &map, i) {
                    Shading::Placed(p) => Some((at, i, p)),
                    unclear => {
                        reasons[i] = unclear.reason();
                        None
                    }
                }
            });
            let Some((at, i, p)) = found else { break };
            left.remove(at);
            self.q[i] = mat_to_quat(p.rotation);
            // The channel gains scaled to the luminance gain found (their ratios kept).
            let g = self.photo.luma_gain(i).max(1e-9);
            for c in self.photo.gains[i].iter_mut() {
                *c *= p.gain / g;
            }
            self.shaded.get_or_insert_with(Vec::new).push(i);
        }
        for i in left {
            if let (Some(why), Some(extra)) = (self.unplaced_reason(i), reasons[i].take()) {
                self.set_reason(i, format!("{why}; placed by its brightness: {extra}"));
            }
        }
    }

    /// Whether photo `i` was placed by [`Aligner::place_by_brightness`].
    pub(super) fn is_shaded(&self, i: usize) -> bool {
        self.shaded.iter().flatten().any(|&s| s == i)
    }
}
