//! The coarse stage's steps as named functions over one shared context ([`Search`]), in the
//! order [`super::coarse_align`] runs them.

use glam::DMat3;

use super::*;
use crate::correlation::{accumulate_pair, TermOptions};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{angle_of, mat_to_quat, quat_to_mat, Quat};
use crate::imaging::pyramid::Pyramid;

/// One pair to search: its index in the pairs, the half-width of the box (radians), and how much
/// the box grows with the photos' angle apart (the focal uncertainty: a focal length off by r
/// changes the apparent angle θ between two photos by about r·θ).
type Job = (usize, f64, f64);

/// Everything the steps share: the photos' pyramids, the pairs, the starting cameras.
pub(super) struct Search<'a> {
    pub pyramids: &'a [Pyramid],
    pub pairs: &'a [[usize; 2]],
    pub q0: &'a [Quat],
    pub k: &'a Intrinsics,
    pub free: &'a [bool],
    pub base: usize,
    /// The coarsest pyramid level, where the search runs.
    pub level: usize,
    /// The largest initial rotation error of a photo, radians.
    pub range: f64,
    /// Refinement on the two coarsest levels: the coarsest alone is too smooth to pin a pair.
    pub refine_levels: Vec<usize>,
    /// Image 0's full-resolution size (the correspondences' grid).
    pub size: (usize, usize),
    /// The starting rotations as matrices.
    pub init: Vec<DMat3>,
}

/// Where the placement by consensus left the photos (module doc, step 6, first half).
pub(super) struct Placed {
    /// Per photo, why it is held out.
    pub unplaced: Vec<Option<String>>,
    /// Starting rotations for the resection.
    pub rotations: Vec<Quat>,
    /// The measurements without the held-out photos' (weighted 0).
    pub meas: Vec<Measurement>,
}

/// How textured each photo is on the coarsest level, and the median.
pub(super) struct Texture {
    pub of: Vec<f64>,
    pub median: f64,
}

impl Texture {
    /// Less than half the median texture (plain sky, walls).
    pub fn weak(&self, i: usize) -> bool {
        self.of[i] < 0.5 * self.median
    }
}

impl<'a> Search<'a> {
    pub fn new(
        pyramids: &'a [Pyramid],
        pairs: &'a [[usize; 2]],
        q0: &'a [Quat],
        k: &'a Intrinsics,
        free: &'a [bool],
        opts: &CoarseOptions,
    ) -> Self {
        let level = pyramids[0].levels.len() - 1;
        Self {
            pyramids,
            pairs,
            q0,
            k,
            free,
            base: opts.base_image,
            level,
            range: opts.range_deg.to_radians(),
            refine_levels: (level.saturating_sub(1)..=level).rev().collect(),
            size: (pyramids[0].levels[0].width, pyramids[0].levels[0].height),
            init: q0.iter().map(|&q| quat_to_mat(q)).collect(),
        }
    }

    /// Photo `i` takes part (free, or the base).
    pub fn usable(&self, i: usize) -> bool {
        self.free[i] || i == self.base
    }

    pub fn n(&self) -> usize {
        self.q0.len()
    }

    /// The coarsest level's texture of every photo.
    pub fn texture(&self) -> Texture {
        let of: Vec<f64> = (0..self.n())
            .map(|i| self.pyramids[i].texture[self.level])
            .collect();
        let mut sorted = of.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[self.n() / 2];
        Texture { of, median }
    }

    /// Steps 1–2 for the pairs of `todo` from rotations `q` at intrinsics `kk` (in parallel
    /// natively): the distinct peaks of each pair's exhaustive search, each refined locally.
    pub fn search_pairs(
        &self,
        q: &[Quat],
        kk: &Intrinsics,
        todo: &[Job],
    ) -> Vec<(usize, PairMatch)> {
        let one = |job: &Job| self.search_one(q, kk, job);
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        {
            use rayon::prelude::*;
            todo.par_iter().filter_map(one).collect()
        }
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        todo.iter().filter_map(one).collect()
    }

    fn search_one(
        &self,
        q: &[Quat],
        kk: &Intrinsics,
        &(e, box_rad, fr): &Job,
    ) -> Option<(usize, PairMatch)> {
        let [a, b] = self.pairs[e];
        if !(self.usable(a) && self.usable(b)) {
            return None;
        }
        let (pa, pb) = (&self.pyramids[a], &self.pyramids[b]);
        let level = self.level;
        let apart = angle_of(quat_to_mat(q[b]) * quat_to_mat(q[a]).transpose());
        let found = search_pair(
            &pa.levels[level],
            &pb.levels[level],
            q[a],
            q[b],
            kk,
            level,
            box_rad + fr * apart,
            box_rad,
        );
        let (w, h) = self.size;
        let candidates: Vec<Candidate> = found
            .into_iter()
            .map(|(m0, zncc)| {
                let m = refine_pair(pa, pb, q[a], m0, kk, &self.refine_levels);
                // The refinement is local: one that runs away (to a sliver of overlap) is undone.
                let moved = angle_of(m.transpose() * m0) * kk.at_level(level).f;
                let m = if moved < 8.0 { m } else { m0 };
                Candidate {
                    relative: m,
                    zncc,
                    corr: correspondences(m, kk, w, h),
                }
            })
            .collect();
        (!candidates.is_empty()).then_some((
            e,
            PairMatch {
                pair: [a, b],
                candidates,
                chosen: 0,
            },
        ))
    }

    /// One search of every pair over ±2·range at focal length `fs`: its matches (with their pair
    /// indices), the focal length their loops close best at (2 % steps over ±`span` steps, then
    /// 1 % steps with the best candidates chosen; only when `r > 0`), and how well they agree.
    fn search_at(&self, fs: f64, span: i32, r: f64) -> (f64, f64, Vec<usize>, Vec<PairMatch>) {
        let (k, base, init) = (self.k, self.base, &self.init);
        // Measured on Jordan Pond, growing the box with the focal uncertainty in this first
        // search found more chance peaks than it recovered: it uses 0.
        let todo: Vec<Job> = (0..self.pairs.len())
            .map(|e| (e, 2.0 * self.range, 0.0))
            .collect();
        let ks = Intrinsics { f: fs, ..*k };
        let found = self.search_pairs(self.q0, &ks, &todo);
        let index: Vec<usize> = found.iter().map(|(e, _)| *e).collect();
        let mut matches: Vec<PairMatch> = found.into_iter().map(|(_, m)| m).collect();
        let mut f = fs;
        if r > 0.0 {
            let coarse = (-span, span);
            f = best_focal(
                &matches,
                init,
                &ks,
                base,
                fs,
                1.02,
                coarse,
                4f64.to_radians(),
            )
            .unwrap_or(fs);
            let kf = Intrinsics { f, ..*k };
            let avg = average_rotations(init, &measure(&matches, &kf), base, 1f64.to_radians());
            select_candidates(&mut matches, &avg.rotations, &kf);
            let kf = Intrinsics { f, ..kf };
            f = best_focal(
                &matches,
                init,
                &kf,
                base,
                f,
                1.01,
                (-6, 6),
                1f64.to_radians(),
            )
            .unwrap_or(f);
        }
        let kf = Intrinsics { f, ..*k };
        let avg = average_rotations(init, &measure(&matches, &kf), base, 1f64.to_radians());
        (
            agreeing_weight(&measure(&matches, &kf), &avg),
            f,
            index,
            matches,
        )
    }

    /// Steps 1–3, the first pass: the search and refinement are done at a focal length, and a
    /// wrong one (beyond ~5 %) both weakens the peaks and biases the measured angles (the warp is
    /// right only near the overlap's centre), so the loops close at a focal length between the
    /// searched one and the truth. Hence searches at focal lengths 10 % apart over the relative
    /// range `r`, the one whose pairs agree best kept, then searches again at its estimate while
    /// it moves by more than 1.5 %. Returns the pair indices, the matches and the focal length.
    pub fn first_pass(&self, r: f64) -> (Vec<usize>, Vec<PairMatch>, f64) {
        if r <= 0.0 {
            let (_, f, index, matches) = self.search_at(self.k.f, 0, r);
            return (index, matches, f);
        }
        let j = ((1.0 + r).ln() / 1.1f64.ln()).round() as i32;
        let best = (-j..=j)
            .map(|s| self.search_at(self.k.f * 1.1f64.powi(s), 5, r))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|p| p.1)
            .unwrap_or(self.k.f);
        // Each search nearer the truth moves the estimate nearer it.
        let (mut fs, mut p) = (best, self.search_at(best, 3, r));
        for _ in 0..2 {
            if (p.1 / fs).ln().abs() < 0.015 {
                break;
            }
            fs = p.1;
            p = self.search_at(fs, 3, r);
        }
        (p.2, p.3, p.1)
    }

    /// The second pass: the pairs of photos the first could not place by consensus are searched
    /// again from the averaged rotations of their placed neighbours (a box of ±(range + 1°)
    /// instead of ±2·range: a quarter of the area, so fewer chance peaks on weak texture such as
    /// sky), the box growing by 5 % of the angle apart now the focal length is estimated. Updates
    /// the matches; returns the rotations the second pass started from.
    pub fn second_pass(
        &self,
        kf: &Intrinsics,
        index: &mut Vec<usize>,
        matches: &mut Vec<PairMatch>,
    ) -> Vec<DMat3> {
        let (n, base, range) = (self.n(), self.base, self.range);
        let avg = average_rotations(&self.init, &measure(matches, kf), base, 1f64.to_radians());
        let (sig, agree) = agreement(matches, &avg, n);
        let placed: Vec<bool> = (0..n)
            .map(|i| i == base || consensus(sig[i], agree[i]))
            .collect();
        let q1: Vec<Quat> = (0..n)
            .map(|i| {
                if placed[i] {
                    mat_to_quat(avg.rotations[i])
                } else {
                    self.q0[i]
                }
            })
            .collect();
        let slack = |i: usize| if placed[i] { 1f64.to_radians() } else { range };
        let pairs = self.pairs;
        let todo: Vec<Job> = (0..pairs.len())
            .filter(|&e| !(placed[pairs[e][0]] && placed[pairs[e][1]]))
            .map(|e| (e, slack(pairs[e][0]) + slack(pairs[e][1]), 0.05))
            .collect();
        let init1: Vec<DMat3> = q1.iter().map(|&q| quat_to_mat(q)).collect();
        if !todo.is_empty() {
            for (e, m) in self.search_pairs(&q1, kf, &todo) {
                match index.iter().position(|&x| x == e) {
                    Some(j) => matches[j] = m,
                    None => {
                        index.push(e);
                        matches.push(m);
                    }
                }
            }
            let avg = average_rotations(&init1, &measure(matches, kf), base, 1f64.to_radians());
            select_candidates(matches, &avg.rotations, kf);
        }
        init1
    }

    /// Step 6, first half: which photos the averaged rotations `avg` (of the measurements `meas`
    /// from `init1`) place by consensus, why the others are held out, and the rotations the
    /// resection starts from.
    pub fn place_by_consensus(
        &self,
        matches: &[PairMatch],
        meas: &[Measurement],
        avg: &Averaged,
        init1: &[DMat3],
        tex: &Texture,
    ) -> Placed {
        let (n, base, init) = (self.n(), self.base, &self.init);
        let (sig, agree) = agreement(matches, avg, n);
        // How far the placed images moved from their start (with the base held): the initial error.
        let mut moves: Vec<f64> = (0..n)
            .filter(|&i| i != base && consensus(sig[i], agree[i]))
            .map(|i| angle_of(avg.rotations[i] * init[i].transpose()))
            .collect();
        moves.sort_by(f64::total_cmp);
        let moved = moves.get(moves.len() / 2).copied().unwrap_or(0.0);
        // From a large initial error an image the search could not pin down would only pull its
        // neighbours in the fine alignment; from a small one the fine alignment can still place
        // it (the weakly textured sky views of a set).
        let large = moved > 5f64.to_radians();
        // Weak images agree with each other by chance (smooth sky): count the agreeing pairs with
        // a textured neighbour.
        let mut agree_textured = vec![0usize; n];
        for (p, &ok) in matches.iter().zip(&avg.inlier) {
            let [a, b] = p.pair;
            if ok && p.is_significant() {
                agree_textured[a] += !tex.weak(b) as usize;
                agree_textured[b] += !tex.weak(a) as usize;
            }
        }
        let jumped = |i: usize| {
            angle_of(avg.rotations[i] * init[i].transpose()) > 2.0 * moved + 2f64.to_radians()
        };
        let unplaced: Vec<Option<String>> = (0..n)
            .map(|i| {
                if i == base || !self.free[i] {
                    return None;
                }
                let weak = tex.weak(i);
                // A textured photo is judged by the residual check later (contradicting peaks
                // alone also happen to photos that belong, measured); a weak one by consensus.
                let enough = if weak {
                    consensus(sig[i], agree[i])
                } else {
                    sig[i] >= 1
                };
                if enough && !(weak && (jumped(i) || (large && agree_textured[i] == 0))) {
                    return None;
                }
                if weak {
                    return large.then(|| TOO_WEAK.to_string());
                }
                Some(if sig[i] == 0 {
                    "no overlap matches a neighbour (no correlation peak above the noise)"
                        .to_string()
                } else {
                    "its matches with the neighbours contradict each other (not part of the \
                     scene?)"
                        .to_string()
                })
            })
            .collect();
        // Re-averaged without the held-out images, so they cannot pull the others.
        let without = without_photos(meas, |i| unplaced[i].is_some());
        let avg2 = average_rotations(init1, &without, base, 1f64.to_radians());
        let rotations: Vec<Quat> = (0..n)
            .map(|i| {
                if unplaced[i].is_some() || !self.usable(i) {
                    self.q0[i]
                } else if agree[i] == 0 || jumped(i) || (large && agree_textured[i] == 0) {
                    // No agreeing pair (weak texture), or a consensus of chance peaks that moved
                    // it far more than the others: the best guess is where it started.
                    self.q0[i]
                } else {
                    mat_to_quat(avg2.rotations[i])
                }
            })
            .collect();
        Placed {
            unplaced,
            rotations,
            meas: without,
        }
    }

    /// The neighbours of photo `i` that take part and are not held out.
    fn neighbours(&self, i: usize, unplaced: &[Option<String>]) -> Vec<usize> {
        self.pairs
            .iter()
            .filter_map(|&[a, b]| (a == i).then_some(b).or((b == i).then_some(a)))
            .filter(|&j| self.usable(j) && unplaced[j].is_none())
            .collect()
    }

    /// Step 5 and the residual check: every photo resected against its neighbours (the base
    /// first), then the photos whose band-passed luminance explains none of their neighbours'
    /// are judged. A photo of another scene, still in while its neighbours are resected, pulls
    /// them off too: up to two more rounds hold out every unexplained photo, re-average and
    /// resect the others without them, resect the held ones against those, and judge them again.
    pub fn resect_and_judge(
        &self,
        placed: Placed,
        init1: &[DMat3],
        kf: &Intrinsics,
        tex: &Texture,
    ) -> (Vec<Quat>, Vec<Option<String>>) {
        let Placed {
            unplaced: unplaced_start,
            mut rotations,
            meas,
        } = placed;
        let mut unplaced = unplaced_start.clone();
        let rot_start: Vec<DMat3> = rotations.iter().map(|&q| quat_to_mat(q)).collect();
        let mut held: Vec<usize> = Vec::new();
        for round in 0..3 {
            let mut rot: Vec<DMat3> = rot_start.clone();
            unplaced.clone_from(&unplaced_start);
            for &i in &held {
                unplaced[i] = Some(UNEXPLAINED.to_string());
            }
            if !held.is_empty() {
                // Re-averaged without the held photos, so they cannot pull their neighbours.
                let without = without_photos(&meas, |i| held.contains(&i));
                let avg_h = average_rotations(init1, &without, self.base, 1f64.to_radians());
                for i in 0..self.n() {
                    if !held.contains(&i) && rot_start[i] != self.init[i] {
                        rot[i] = avg_h.rotations[i];
                    }
                }
            }
            self.resect_base(&mut rot, &unplaced, kf);
            for _ in 0..2 {
                self.resect_each(&mut rot, &mut unplaced, &held, kf, tex);
            }
            for (q, r) in rotations.iter_mut().zip(&rot) {
                *q = mat_to_quat(*r);
            }
            // The held photos, resected against the others alone, are judged again.
            for &i in &held {
                unplaced[i] = None;
            }
            let flagged = self.unexplained_photos(&rotations, &unplaced, kf, tex);
            if round < 2 && !flagged.is_empty() {
                held = flagged;
                continue;
            }
            for i in flagged {
                unplaced[i] = Some(UNEXPLAINED.to_string());
                rotations[i] = self.q0[i];
            }
            break;
        }
        for &i in &held {
            rotations[i] = self.q0[i];
        }
        (rotations, unplaced)
    }

    /// The base resected first: a wrong pair of the base can put every other photo off by a
    /// common rotation; then the gauge is re-set.
    fn resect_base(&self, rot: &mut [DMat3], unplaced: &[Option<String>], kf: &Intrinsics) {
        let (base, level) = (self.base, self.level);
        let check = level.saturating_sub(1);
        let kc = kf.at_level(check);
        let nb = self.neighbours(base, unplaced);
        let (old, _) = joint_zncc(self.pyramids, base, rot[base], &nb, rot, &kc, check, 1);
        // Every other photo may be off by up to twice the range relative to the base.
        let wide = 2.0 * self.range + 2f64.to_radians();
        if let Some((r0, s)) = resect(self.pyramids, base, &nb, rot, &[rot[base]], kf, wide) {
            if s > old + 0.02 {
                let gauge = r0.transpose() * rot[base];
                for (i, r) in rot.iter_mut().enumerate() {
                    if unplaced[i].is_none() || weak_only(&unplaced[i]) {
                        *r *= gauge;
                    }
                }
                rot[base] = self.init[base];
            }
        }
    }

    /// Every other photo resected against its neighbours (in parallel natively), from where the
    /// averaging put it and from where it started (the averaging can move a photo of chance
    /// peaks further off).
    fn resect_each(
        &self,
        rot: &mut [DMat3],
        unplaced: &mut [Option<String>],
        held: &[usize],
        kf: &Intrinsics,
        tex: &Texture,
    ) {
        let (base, level, init) = (self.base, self.level, &self.init);
        let check = level.saturating_sub(1);
        let kc = kf.at_level(check);
        let slack = self.range + 2f64.to_radians();
        let todo: Vec<usize> = (0..self.n())
            .filter(|&i| {
                i != base
                    && self.usable(i)
                    && (unplaced[i].is_none() || weak_only(&unplaced[i]) || held.contains(&i))
            })
            .collect();
        let (rot_now, unplaced_now): (&[DMat3], &[Option<String>]) = (rot, unplaced);
        let one = |&i: &usize| {
            let nb = self.neighbours(i, unplaced_now);
            let (old, _) = joint_zncc(self.pyramids, i, rot_now[i], &nb, rot_now, &kc, check, 1);
            let start = init[i] * init[base].transpose() * rot_now[base];
            let starts = if angle_of(start * rot_now[i].transpose()) > 2f64.to_radians() {
                vec![rot_now[i], start]
            } else {
                vec![rot_now[i]]
            };
            // A weakly textured photo's own rotation is no better than a guess: any finite score.
            // A textured one needs a clear gain: its pooled score can be dominated by the
            // horizon, an edge that matches as well shifted along itself (a view of a ridge,
            // measured, moved 8° off from 1° for a gain of 0.02–0.04; true corrections gain
            // 0.15 and more).
            let (floor, margin) = if weak_only(&unplaced_now[i]) {
                (-1.0, 0.0)
            } else if tex.weak(i) {
                (0.3, 0.0)
            } else {
                (0.3, 0.05)
            };
            resect(self.pyramids, i, &nb, rot_now, &starts, kf, slack)
                .filter(|(_, s)| *s > (old + margin).max(floor) || (old.is_nan() && *s > floor))
                .map(|(r, s)| (i, r, s))
        };
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        let found: Vec<(usize, DMat3, f64)> = {
            use rayon::prelude::*;
            todo.par_iter().filter_map(one).collect()
        };
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        let found: Vec<(usize, DMat3, f64)> = todo.iter().filter_map(one).collect();
        for (i, r, s) in found {
            rot[i] = r;
            // Chance peaks of plain sky reach a pooled ZNCC of ~0.25 (measured on Jordan Pond).
            if weak_only(&unplaced[i]) && s > 0.35 {
                unplaced[i] = None;
            }
        }
    }

    /// The residual check: at the placed rotations, band-passed luminance of a photo that belongs
    /// explains its neighbours' (normalised SSD `Σe² / (n (σ_a² + σ_b²))` well below 1); one of
    /// another scene leaves them unexplained in every pair (≈ 1, or at least several times the
    /// others' best), whatever its peaks said. Returns the textured photos it rejects.
    fn unexplained_photos(
        &self,
        rotations: &[Quat],
        unplaced: &[Option<String>],
        kf: &Intrinsics,
        tex: &Texture,
    ) -> Vec<usize> {
        let n = self.n();
        let check = self.level.saturating_sub(1);
        let opts_t = TermOptions {
            intrinsics: false,
            ..Default::default()
        };
        let mut best_nssd = vec![f64::INFINITY; n];
        for &[a, b] in self.pairs {
            if !(self.usable(a) && self.usable(b)) || unplaced[a].is_some() || unplaced[b].is_some()
            {
                continue;
            }
            let (pa, pb) = (&self.pyramids[a], &self.pyramids[b]);
            let ps = accumulate_pair(
                &pa.levels[check],
                &pb.levels[check],
                rotations[a],
                rotations[b],
                kf,
                check,
                &opts_t,
            );
            let var = pa.texture[check].powi(2) + pb.texture[check].powi(2);
            if ps.count() > 0 && var > 0.0 {
                let nssd = ps.sse() / (ps.count() as f64 * var);
                best_nssd[a] = best_nssd[a].min(nssd);
                best_nssd[b] = best_nssd[b].min(nssd);
            }
        }
        let mut finite: Vec<f64> = best_nssd
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        finite.sort_by(f64::total_cmp);
        let median_nssd = finite.get(finite.len() / 2).copied().unwrap_or(0.0);
        (0..n)
            .filter(|&i| {
                i != self.base
                    && self.usable(i)
                    && unplaced[i].is_none()
                    && !tex.weak(i)
                    && unexplained(best_nssd[i], median_nssd)
            })
            .collect()
    }
}

/// Whether a photo is held out only for being too weakly textured (it may still be placed).
fn weak_only(u: &Option<String>) -> bool {
    u.as_deref() == Some(TOO_WEAK)
}

/// `meas` with the measurements touching a photo for which `out` holds weighted 0.
fn without_photos(meas: &[Measurement], out: impl Fn(usize) -> bool) -> Vec<Measurement> {
    meas.iter()
        .map(|m| {
            if out(m.a) || out(m.b) {
                Measurement { weight: 0.0, ..*m }
            } else {
                *m
            }
        })
        .collect()
}
