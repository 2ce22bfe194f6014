//! The photos left out, placed again after the alignment ([`Aligner::place_left_out`]).

use super::*;
use crate::geometry::rotation::angle_of;
use crate::graph::adjacency::overlap_fraction_sized;
use crate::init::coarse::{place_alone, relocate, RelocateInput, Relocation, SearchMaps};

/// Pairs of a photo placed again: the aligned photos its view overlaps by this fraction (as
/// the adjacency of a start from cameras, [`crate::cameras::check_input_with`]).
const PAIR_OVERLAP: f64 = 0.1;

/// A photo placed again that the alignment then moves further than this (degrees) is left out
/// again.
const MAX_DRIFT_DEG: f64 = 1.0;

/// A photo [`Aligner::place_left_out`] placed again.
pub(super) struct Relocated {
    pub(super) photo: usize,
    /// Where the search put it.
    at: Quat,
    /// Why it had been left out.
    why: String,
}

impl Aligner {
    /// Once, at the end of the alignment: each photo still left out (too little detail for the
    /// placement's features, no matching features, or lining up with no neighbour after
    /// alignment) that has texture and the base photo's size is searched for over the whole
    /// sphere against the aligned photos ([`relocate`]), the most textured first (each one placed
    /// then helps place the next). One that lines up clearly better at one place than anywhere
    /// else goes there, with pairs to the photos it overlaps, and the two finest levels run
    /// again with it ([`Pass::Replaced`]; the leave-out check after that pass judges it like any
    /// other photo). The others stay out, their reason saying what the search found. Returns
    /// whether that pass starts.
    pub(super) fn place_left_out(&mut self) -> bool {
        if self.relocated.is_some() {
            return false;
        }
        let n = self.q.len();
        let base = self.opts.base_image;
        let top = self.search_top();
        let median = self.median_top_texture();
        let mut left: Vec<usize> = (0..n)
            .filter(|&i| {
                self.unplaced_reason(i).is_some()
                    && self.sizes[i] == self.sizes[base]
                    && self.pyramids[i].texture[top] > 1e-3 * median
                    && self.pyramids[i].texture[top] > 1e-7
            })
            .collect();
        left.sort_by(|&a, &b| {
            let t = |i: usize| self.pyramids[i].texture[top];
            t(b).total_cmp(&t(a))
        });
        let mut placed = Vec::new();
        let mut maps = None;
        for i in left {
            let rot: Vec<DMat3> = self.q.iter().map(|&q| quat_to_mat(q)).collect();
            let aligned = self.aligned_of_base_size();
            let inp = RelocateInput {
                pyramids: &self.pyramids,
                rot: &rot,
                aligned: &aligned,
                k: &self.k,
            };
            // (Built again only when a photo was placed.)
            let m = maps.get_or_insert_with(|| SearchMaps::new(&inp));
            let r = relocate(&inp, m, i);
            match r {
                Relocation::Placed { best, .. } => {
                    let why = self.unplaced_reason(i).unwrap_or_default();
                    self.q[i] = mat_to_quat(best.rotation);
                    self.admit(i, &aligned);
                    placed.push(Relocated {
                        photo: i,
                        at: self.q[i],
                        why,
                    });
                    self.settle(i, &rot);
                    maps = None;
                }
                unclear => {
                    if let (Some(why), Some(extra)) = (self.unplaced_reason(i), unclear.reason()) {
                        self.set_reason(i, format!("{why}; {extra}"));
                    }
                }
            }
        }
        let any = !placed.is_empty();
        self.relocated = Some(placed);
        if !any {
            return false;
        }
        let shown = self.pass().map_or(1, Pass::number);
        self.phase = Phase::Level {
            pass: Pass::Replaced { shown },
            stage: self.levels - 1 - (self.opts.finest_level + 1).min(self.levels - 1),
            fine_prepared: false,
        };
        self.iter_in_level = 0;
        self.eval = None;
        true
    }

    /// At the end of the pass with the photos placed again: one that the alignment then moved by
    /// more than [`MAX_DRIFT_DEG`] from where the search put it is left out again (its place was
    /// not certain), and the two finest levels run again without it. (A plain-sky photo lines up
    /// in place no better than noise does, so [`mismatched_photos`] cannot judge it; the textured
    /// ones it judges as any other, [`Aligner::leave_out_mismatched`].) Returns whether that pass
    /// starts.
    pub(super) fn judge_relocated(&mut self) -> bool {
        if !matches!(self.pass(), Some(Pass::Replaced { .. })) {
            return false;
        }
        let moved: Vec<(usize, f64, String)> = self
            .relocated
            .iter()
            .flatten()
            .map(|r| {
                let d = angle_of(quat_to_mat(self.q[r.photo]) * quat_to_mat(r.at).transpose());
                (r.photo, d.to_degrees(), r.why.clone())
            })
            .filter(|&(_, d, _)| d > MAX_DRIFT_DEG)
            .collect();
        if moved.is_empty() {
            return false;
        }
        for (i, d, why) in moved {
            self.held_out[i] = Some(format!(
                "{why}; a search of the whole sphere against the aligned photos placed it, but \
                 the alignment then moved it by {d:.1}°: where it belongs is not certain"
            ));
            self.free[i] = false;
        }
        self.start_pruned_pass();
        true
    }

    /// Whether photo `i` was placed by [`Aligner::place_left_out`] with little texture (less
    /// than half the median photo's on the coarsest level): [`mismatched_photos`] does not
    /// judge it.
    pub(super) fn relocated_weak(&self, i: usize) -> bool {
        self.relocated.iter().flatten().any(|r| r.photo == i)
            && self.pyramids[i].texture[self.search_top()] < 0.5 * self.median_top_texture()
    }

    /// Per photo: whether it is placed and of the base photo's size (the photos a search for one
    /// left out compares against).
    pub(super) fn aligned_of_base_size(&self) -> Vec<bool> {
        let base = self.sizes[self.opts.base_image];
        (0..self.q.len())
            .map(|j| self.unplaced_reason(j).is_none() && self.sizes[j] == base)
            .collect()
    }

    /// The median photo's texture on the coarsest level (the upper one of an even count).
    pub(super) fn median_top_texture(&self) -> f64 {
        let top = self.search_top();
        let mut tex: Vec<f64> = self.pyramids.iter().map(|p| p.texture[top]).collect();
        tex.sort_by(f64::total_cmp);
        tex[tex.len() / 2]
    }

    /// Photo `i`, placed again: no reason held, free, paired with the `aligned` photos it
    /// overlaps.
    fn admit(&mut self, i: usize, aligned: &[bool]) {
        self.held_out[i] = None;
        if let Some(c) = &mut self.coarse {
            c.unplaced[i] = None;
        }
        self.free[i] = true;
        let ki = self.k.for_image(
            self.sizes[0].0,
            self.sizes[0].1,
            self.sizes[i].0,
            self.sizes[i].1,
        );
        for j in (0..self.q.len()).filter(|&j| j != i && aligned[j]) {
            let kj = self.k.for_image(
                self.sizes[0].0,
                self.sizes[0].1,
                self.sizes[j].0,
                self.sizes[j].1,
            );
            let f = overlap_fraction_sized(
                self.q[i],
                self.q[j],
                &ki,
                &kj,
                self.sizes[i],
                self.sizes[j],
            )
            .max(overlap_fraction_sized(
                self.q[j],
                self.q[i],
                &kj,
                &ki,
                self.sizes[j],
                self.sizes[i],
            ));
            if f >= PAIR_OVERLAP {
                self.pairs.push([i.min(j), i.max(j)]);
            }
        }
    }

    /// Photo `i`, just placed again, refined alone by LM against the photos it is paired with
    /// (held at `rot`) on the two finest levels: the pass with everyone then starts from where it
    /// ends (measured: otherwise that pass takes twice the iterations of the first, the photo
    /// crawling in at 0.05° a step).
    fn settle(&mut self, i: usize, rot: &[DMat3]) {
        let nb: Vec<usize> = self
            .pairs
            .iter()
            .filter_map(|&[a, b]| (a == i).then_some(b).or((b == i).then_some(a)))
            .collect();
        let finest = self.opts.finest_level;
        let levels = [(finest + 1).min(self.levels - 1), finest];
        let start = quat_to_mat(self.q[i]);
        let (r, _, cnt) = place_alone(&self.pyramids, i, &nb, rot, start, &self.k, &levels);
        if cnt > 0 {
            self.q[i] = mat_to_quat(r);
        }
    }

    /// Photo `i`'s reason for staying out, replaced.
    pub(super) fn set_reason(&mut self, i: usize, why: String) {
        match &mut self.coarse {
            Some(c) if c.unplaced[i].is_some() && self.held_out[i].is_none() => {
                c.unplaced[i] = Some(why)
            }
            _ => self.held_out[i] = Some(why),
        }
    }
}
