//! The revisit after the fine alignment's first pass (module doc, step 7).

use glam::{DMat3, DQuat, DVec3};

use super::*;
use crate::correlation::{accumulate_pair, TermOptions};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{angle_of, exp_so3, mat_to_quat};
use crate::imaging::pyramid::Pyramid;

/// What [`revisit`] changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Revisit {
    /// Held-out photos placed after all (their reasons cleared).
    pub admitted: Vec<usize>,
    /// Textured photos in a wrong minimum, resected again.
    pub resected: Vec<usize>,
    /// Weakly textured photos placed again.
    pub weak: Vec<usize>,
    /// Whether the first pass's cameras explained the photos better than the second's, and were
    /// kept (set by the aligner at the end).
    pub first_pass_kept: bool,
}

/// What [`revisit`] looks at: the photos' pyramids and pairs, the initial rotations `init`
/// (their relative rotations predict a photo's place from its neighbours'), the intrinsics,
/// which photos may take part (`usable`: free before the coarse stage, or the base), the base
/// (gauge), the level whose residuals judge the textured photos (`check`) and the search range
/// (radians).
pub struct RevisitInput<'a> {
    pub pyramids: &'a [Pyramid],
    pub pairs: &'a [[usize; 2]],
    pub init: &'a [DMat3],
    pub k: &'a Intrinsics,
    pub usable: &'a [bool],
    pub base: usize,
    pub check: usize,
    pub range: f64,
}

/// Step 7 of the module doc. `rot` holds the fine alignment's rotations (world → camera), updated
/// in place; `unplaced` the coarse stage's reasons, cleared for the photos placed now. In three
/// stages: held-out photos that now explain a neighbour come back ([`Look::admit_held_out`]),
/// photos in a wrong minimum are resected ([`Look::resect_lost`]), weakly textured ones are placed
/// alone against their aligned neighbours ([`Look::place_weak`]).
pub fn revisit(inp: &RevisitInput, rot: &mut [DMat3], unplaced: &mut [Option<String>]) -> Revisit {
    let mut look = Look::new(inp, rot, unplaced);
    let mut out = Revisit::default();
    look.admit_held_out(rot, unplaced, &mut out);
    look.resect_lost(rot, &mut out);
    look.place_weak(rot, unplaced, &mut out);
    out
}

/// The revisit's working state: which photos are in use, each pair's normalised SSD and the
/// median photo's best.
struct Look<'a> {
    inp: &'a RevisitInput<'a>,
    top: usize,
    held_weak: Vec<bool>,
    in_use: Vec<bool>,
    /// Per pair of photos in use, once (the pair is symmetric: either side gives the same value).
    nssd: Vec<Option<f64>>,
    median_nssd: f64,
}

impl<'a> Look<'a> {
    fn new(inp: &'a RevisitInput<'a>, rot: &[DMat3], unplaced: &[Option<String>]) -> Self {
        let n = rot.len();
        let held_weak: Vec<bool> = unplaced
            .iter()
            .map(|u| u.as_deref() == Some(TOO_WEAK))
            .collect();
        let in_use: Vec<bool> = (0..n)
            .map(|i| inp.usable[i] && unplaced[i].is_none())
            .collect();
        let mut look = Look {
            inp,
            top: inp.pyramids[0].levels.len() - 1,
            held_weak,
            in_use,
            nssd: Vec::new(),
            median_nssd: 0.0,
        };
        look.nssd = inp
            .pairs
            .iter()
            .map(|&[a, b]| {
                (look.in_use[a] && look.in_use[b])
                    .then(|| look.pair_nssd(a, b, rot))
                    .flatten()
            })
            .collect();
        let mut bests: Vec<f64> = (0..n)
            .filter(|&i| look.in_use[i])
            .map(|i| look.best_of(i))
            .filter(|v| v.is_finite())
            .collect();
        bests.sort_by(f64::total_cmp);
        look.median_nssd = bests.get(bests.len() / 2).copied().unwrap_or(0.0);
        look
    }

    /// Photo `i`'s neighbours for which `ok` holds.
    fn neighbours(&self, i: usize, ok: &dyn Fn(usize) -> bool) -> Vec<usize> {
        self.inp
            .pairs
            .iter()
            .filter_map(|&[a, b]| (a == i).then_some(b).or((b == i).then_some(a)))
            .filter(|&j| ok(j))
            .collect()
    }

    /// Where each neighbour's initial relative rotation puts photo `i`, averaged.
    fn predict(&self, i: usize, nb: &[usize], rot: &[DMat3]) -> DMat3 {
        let init = self.inp.init;
        let mut sum = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        for &j in nb {
            let q = DQuat::from_mat3(&(init[i] * init[j].transpose() * rot[j]));
            sum += if sum.dot(q) < 0.0 { -q } else { q };
        }
        DMat3::from_quat(sum.normalize())
    }

    /// A photo that belongs explains some neighbour's band-passed luminance (normalised SSD
    /// `Σe² / (n (σ_a² + σ_b²))`, see [`unexplained`]); one in a wrong minimum, or of another
    /// scene, none.
    fn pair_nssd(&self, a: usize, b: usize, rot: &[DMat3]) -> Option<f64> {
        let (check, pyramids) = (self.inp.check, self.inp.pyramids);
        let opts = TermOptions {
            intrinsics: false,
            ..Default::default()
        };
        let (pa, pb) = (&pyramids[a], &pyramids[b]);
        let (qa, qb) = (mat_to_quat(rot[a]), mat_to_quat(rot[b]));
        let ps = accumulate_pair(
            &pa.levels[check],
            &pb.levels[check],
            qa,
            qb,
            self.inp.k,
            check,
            &opts,
        );
        let var = pa.texture[check].powi(2) + pb.texture[check].powi(2);
        (ps.count() > 0 && var > 0.0).then(|| ps.sse() / (ps.count() as f64 * var))
    }

    /// Photo `i`'s best (lowest) normalised SSD over its pairs.
    fn best_of(&self, i: usize) -> f64 {
        self.inp
            .pairs
            .iter()
            .zip(&self.nssd)
            .filter(|(&[a, b], _)| a == i || b == i)
            .filter_map(|(_, v)| *v)
            .fold(f64::INFINITY, f64::min)
    }

    /// Textured photos held out as not belonging: a second look from the prediction; one that now
    /// explains a neighbour comes back.
    fn admit_held_out(
        &mut self,
        rot: &mut [DMat3],
        unplaced: &mut [Option<String>],
        out: &mut Revisit,
    ) {
        let inp = self.inp;
        let slack = inp.range + 2f64.to_radians();
        for i in 0..rot.len() {
            if i == inp.base || !inp.usable[i] || unplaced[i].is_none() || self.held_weak[i] {
                continue;
            }
            let in_use = self.in_use.clone();
            let nb = self.neighbours(i, &|j| in_use[j]);
            if nb.is_empty() {
                continue;
            }
            let starts = [self.predict(i, &nb, rot), rot[i]];
            let Some((r, _)) = resect(inp.pyramids, i, &nb, rot, &starts, inp.k, slack) else {
                continue;
            };
            let mut trial = rot.to_vec();
            trial[i] = r;
            let mine: Vec<(usize, Option<f64>)> = inp
                .pairs
                .iter()
                .enumerate()
                .filter(|(_, &[a, b])| (a == i && in_use[b]) || (b == i && in_use[a]))
                .map(|(e, &[a, b])| (e, self.pair_nssd(a, b, &trial)))
                .collect();
            let best = mine
                .iter()
                .filter_map(|m| m.1)
                .fold(f64::INFINITY, f64::min);
            if !unexplained(best, self.median_nssd) {
                rot[i] = r;
                unplaced[i] = None;
                self.in_use[i] = true;
                out.admitted.push(i);
                for (e, v) in mine {
                    self.nssd[e] = v;
                }
            }
        }
    }

    /// Placed textured photos that explain no neighbour sit in a wrong minimum: resected against
    /// their neighbours, kept where the pooled correlation improves.
    fn resect_lost(&self, rot: &mut [DMat3], out: &mut Revisit) {
        let inp = self.inp;
        let kc = inp.k.at_level(self.top.saturating_sub(1));
        let slack = inp.range + 2f64.to_radians();
        let lost: Vec<usize> = (0..rot.len())
            .filter(|&i| {
                i != inp.base && self.in_use[i] && !out.admitted.contains(&i) && {
                    let s = self.best_of(i);
                    s.is_finite() && unexplained(s, self.median_nssd)
                }
            })
            .collect();
        for &i in &lost {
            let nb = self.neighbours(i, &|j| self.in_use[j] && !lost.contains(&j));
            let lv = self.top.saturating_sub(1);
            let (old, _) = joint_zncc(inp.pyramids, i, rot[i], &nb, rot, &kc, lv, 1);
            if let Some((r, s)) = resect(inp.pyramids, i, &nb, rot, &[rot[i]], inp.k, slack) {
                if s > old || old.is_nan() {
                    rot[i] = r;
                    out.resected.push(i);
                }
            }
        }
    }

    /// Weak photos (held out, or placed with less than half the median texture): each placed
    /// alone by LM of the fine objective against its aligned neighbours from several starts, and
    /// put where most starts end; the most textured first, so each placed one then helps place
    /// the next (two sky views that overlap each other, both off, can hold each other there).
    fn place_weak(
        &mut self,
        rot: &mut [DMat3],
        unplaced: &mut [Option<String>],
        out: &mut Revisit,
    ) {
        let inp = self.inp;
        let (pyramids, top, n) = (inp.pyramids, self.top, rot.len());
        let mut tex: Vec<f64> = pyramids.iter().map(|p| p.texture[top]).collect();
        tex.sort_by(f64::total_cmp);
        let median_tex = tex[n / 2];
        let mut weak: Vec<usize> = (0..n)
            .filter(|&i| {
                i != inp.base
                    && inp.usable[i]
                    && (self.held_weak[i]
                        || (self.in_use[i] && pyramids[i].texture[top] < 0.5 * median_tex))
            })
            .collect();
        weak.sort_by(|&a, &b| pyramids[b].texture[top].total_cmp(&pyramids[a].texture[top]));
        let levels: Vec<usize> = (top.saturating_sub(1)..=top).rev().collect();
        let near = |a: &DMat3, b: &DMat3| angle_of(*a * b.transpose()) < 1.5f64.to_radians();
        for (w, &i) in weak.iter().enumerate() {
            let in_use = self.in_use.clone();
            let nb = self.neighbours(i, &|j| in_use[j] && !weak[w..].contains(&j));
            if nb.is_empty() {
                continue;
            }
            let pred = self.predict(i, &nb, rot);
            // A photo is off by at most the range, its neighbours too: an end further from the
            // prediction is a wrong minimum.
            let plausible =
                |r: &DMat3| angle_of(*r * pred.transpose()) < 2.0 * inp.range + 2f64.to_radians();
            let mut bases = vec![pred];
            if !self.held_weak[i] && plausible(&rot[i]) {
                bases.push(rot[i]);
            }
            // Each base, and 5° off it about the camera's x and y axes.
            let d = 5f64.to_radians();
            let offsets = [DVec3::ZERO, DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
            let ends: Vec<(f64, DMat3)> = bases
                .iter()
                .flat_map(|b| offsets.iter().map(move |o| exp_so3(*o * d) * *b))
                .filter_map(|start| {
                    let (r, sse, cnt) = place_alone(pyramids, i, &nb, rot, start, inp.k, &levels);
                    (cnt > 0 && plausible(&r)).then(|| (sse / cnt as f64, r))
                })
                .collect();
            // The end most starts reach; the lower mean squared difference breaks a tie.
            let best = ends
                .iter()
                .map(|(m, r)| (ends.iter().filter(|(_, o)| near(r, o)).count(), *m, *r))
                .max_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
            if let Some((_, _, r)) = best {
                // On down one more level, so the next weak photo is placed against an accurate one.
                let finer = [top.saturating_sub(2)];
                rot[i] = place_alone(pyramids, i, &nb, rot, r, inp.k, &finer).0;
                out.weak.push(i);
                if self.held_weak[i] {
                    unplaced[i] = None;
                    self.in_use[i] = true;
                    out.admitted.push(i);
                }
            }
        }
    }
}
