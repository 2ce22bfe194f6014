use super::evaluate::photo_options;
use super::*;
use crate::graph::components;

impl Aligner {
    /// Whether the per-photo focal lengths are refined now: on the two finest levels of the last
    /// pass. (After a coarse search, not in the first pass: the revisit judges the photos with
    /// one shared focal length.)
    pub(super) fn zoom_refined(&self) -> bool {
        self.opts.per_photo_focal
            && self.opts.intrinsics != IntrinsicsMode::Fixed
            && self.level() <= self.opts.finest_level + 1
            && (self.coarse.is_none()
                || matches!(
                    self.pass(),
                    Some(
                        Pass::Second { .. }
                            | Pass::Focal
                            | Pass::Pruned { .. }
                            | Pass::Replaced { .. }
                    )
                ))
    }

    /// After a coarse search that needed no second pass, with per-photo focal lengths: the two
    /// finest levels again, now with each photo's focal length free. Returns whether it starts.
    pub(super) fn start_focal_pass(&mut self) -> bool {
        // (At the finest level: refined already unless it is the first pass after a search.)
        if !self.opts.per_photo_focal
            || self.opts.intrinsics == IntrinsicsMode::Fixed
            || self.zoom_refined()
        {
            return false;
        }
        // (Its fine levels were prepared in the first pass.)
        self.phase = Phase::Level {
            pass: Pass::Focal,
            stage: self.levels - 1 - (self.opts.finest_level + 1).min(self.levels - 1),
            fine_prepared: true,
        };
        self.iter_in_level = 0;
        self.eval = None;
        true
    }

    /// Before the two finest levels: a lens whose distortion moves the image corners by less than
    /// 0.05 px is taken as distortion-free (k = 0, pinhole kernel from here on).
    pub(super) fn freeze_negligible_distortion(&mut self) {
        if self.distortion == RadialTerms::None {
            return;
        }
        let (w, h) = self.largest_size();
        let r = (w as f64 / 2.0).hypot(h as f64 / 2.0) / self.k.f;
        let r2 = r * r;
        let disp = self.k.f * r * (self.k.k1 * r2 + self.k.k2 * r2 * r2).abs();
        if disp < 0.05 {
            self.k.k1 = 0.0;
            self.k.k2 = 0.0;
            self.distortion = RadialTerms::None;
            self.eval = None;
        }
    }

    /// Re-estimates the photometric model at the current cameras and, when it changed noticeably
    /// (> 0.2 % in a gain or in the vignetting at the corners), rescales the pyramids by old / new
    /// compensation (exact for the gains; the vignetting ratio is smooth, see
    /// [`Pyramid::scale_by`]) instead of filtering every photo again.
    pub(super) fn refine_photometric(&mut self) -> Result<()> {
        if !self.opts.photometric {
            return Ok(());
        }
        let cams = self.camera_set(&self.q, &self.k, &self.zoom);
        let m = estimate(
            &self.working,
            &cams,
            &self.pairs,
            &photo_options(&self.opts, self.q.len()),
        )?;
        let dg = m
            .gains
            .iter()
            .zip(&self.photo.gains)
            .map(|(a, b)| (a[1] / b[1]).ln().abs())
            .fold(0.0, f64::max);
        let dv = (crate::photometric::vignetting_factor(&m.vignetting, 1.0)
            / crate::photometric::vignetting_factor(&self.photo.vignetting, 1.0))
        .ln()
        .abs();
        if dg > 2e-3 || dv > 2e-3 {
            let (old, new) = (self.photo.vignetting, m.vignetting);
            // r = V_old / V_new, shared by the photos of one size.
            let mut fields: Vec<((usize, usize), ScaleField)> = Vec::new();
            for i in 0..self.pyramids.len() {
                let size = self.sizes[i];
                if !fields.iter().any(|(s, _)| *s == size) {
                    let (w, h) = size;
                    let inv = inv_half_diag2(w, h);
                    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
                    let p = |b: &[f64; 3], s: f64| s * (b[0] + s * (b[1] + s * b[2]));
                    let dp = |b: &[f64; 3], s: f64| b[0] + s * (2.0 * b[1] + s * 3.0 * b[2]);
                    let field = scale_field(&self.pyramids[i], |x, y| {
                        let (dx, dy) = (x - cx, y - cy);
                        let s = (dx * dx + dy * dy) * inv;
                        let r = (p(&old, s) - p(&new, s)).exp();
                        let ds = r * (dp(&old, s) - dp(&new, s)) * 2.0 * inv;
                        (r, ds * dx, ds * dy)
                    });
                    fields.push((size, field));
                }
                let field = &fields.iter().find(|(s, _)| *s == size).expect("added").1;
                let gain = self.photo.luma_gain(i) / m.luma_gain(i);
                self.pyramids[i].scale_by(gain as f32, field);
            }
            self.eval = None;
        }
        self.photo = m;
        Ok(())
    }

    /// The wide basin ([`crate::init::coarse`]): new starting rotations and focal length, and the
    /// images that cannot be placed are held out (their pairs dropped).
    pub(super) fn coarse_stage(&mut self) {
        let fit_f = self.opts.refine_focal && self.opts.intrinsics != IntrinsicsMode::Fixed;
        let opts = CoarseOptions {
            range_deg: self.opts.search_range_deg,
            focal_range: if fit_f {
                self.opts.fov_uncertainty
            } else {
                0.0
            },
            base_image: self.opts.base_image,
        };
        let r = coarse_align(
            &self.pyramids,
            &self.pairs,
            &self.q,
            &self.k,
            &self.free,
            &opts,
        );
        self.q.clone_from(&r.rotations);
        self.k.f = r.focal;
        for (free, u) in self.free.iter_mut().zip(&r.unplaced) {
            *free &= u.is_none();
        }
        let out = &r.unplaced;
        self.pairs
            .retain(|&[a, b]| out[a].is_none() && out[b].is_none());
        self.eval = None;
        self.coarse = Some(r);
    }

    /// After the first pass with a coarse search: revisits the photos it may have left in a wrong
    /// place ([`crate::init::coarse::revisit`]; the held-out weak ones come back), then restarts the
    /// schedule at the coarsest level for the second pass, whose trust radius is the plain
    /// `max_step_deg` (the search's errors are corrected by now) — if the revisit moved a photo.
    /// Measured on Jordan Pond from 10° / ±25 %: a group of photos tied 15° off by one wrong pair
    /// comes back in this pass, as do the sky views. Returns whether the second pass starts.
    pub(super) fn start_second_pass(&mut self) -> Result<bool> {
        let Some(c) = &mut self.coarse else {
            return Ok(false);
        };
        let base = self.opts.base_image;
        // (The coarse stage judges free photos only, and clears `free` of those it holds out.)
        let usable: Vec<bool> = (0..self.q.len())
            .map(|i| self.free[i] || i == base || c.unplaced[i].is_some())
            .collect();
        let all = self.template.adjacency.clone().unwrap_or_default();
        let init: Vec<DMat3> = self
            .template
            .images
            .iter()
            .map(|e| quat_to_mat(e.q))
            .collect();
        let first = Snapshot {
            q: self.q.clone(),
            k: self.k,
            zoom: self.zoom.clone(),
        };
        let before: Vec<DMat3> = self.q.iter().map(|&q| quat_to_mat(q)).collect();
        let mut rot = before.clone();
        let check = (self.opts.finest_level + 1).min(self.levels - 1);
        let input = RevisitInput {
            pyramids: &self.pyramids,
            pairs: &all,
            init: &init,
            k: &self.k,
            usable: &usable,
            base,
            check,
            range: self.opts.search_range_deg.to_radians(),
        };
        let r = revisit(&input, &mut rot, &mut c.unplaced);
        for &i in &r.admitted {
            self.free[i] = true;
        }
        // Nothing moved (0.05° is ~0.3 px of a 640-px photo): the first pass stands.
        let moved = rot.iter().zip(&before).any(|(a, b)| {
            crate::geometry::rotation::angle_of(*a * b.transpose()) > 0.05f64.to_radians()
        });
        let admitted = !r.admitted.is_empty();
        c.revisited = r;
        if !moved && !admitted {
            return Ok(false);
        }
        self.q = rot.into_iter().map(mat_to_quat).collect();
        let out = &c.unplaced;
        self.pairs = all
            .into_iter()
            .filter(|&[a, b]| out[a].is_none() && out[b].is_none())
            .collect();
        // Gains of the photos back in: estimated without their pairs in the first pass.
        self.refine_photometric()?;
        // (A photo back in was held at its start by the first pass: that pass cannot win then.)
        // The two finest levels are prepared again: the photometric model with the photos back.
        self.phase = Phase::Level {
            pass: Pass::Second {
                first: (!admitted).then_some(first),
            },
            stage: 0,
            fine_prepared: false,
        };
        self.iter_in_level = 0;
        self.eval = None;
        self.mu_rot = self.opts.initial_damping;
        self.mu_int = self.opts.initial_damping;
        Ok(true)
    }

    /// At the end of the second pass: the first pass's cameras are evaluated on the same terms
    /// (pairs, pyramids, Huber δ) and kept when they explain the photos better. Moving a sky view
    /// that was right to where the coarse levels' single-photo LM ends (2–4° off on the 2° / 5 %
    /// Jordan Pond set with gains, vignetting and noise) can leave the second pass in a worse
    /// minimum (measured: 4.6° off), which the objective shows.
    pub(super) fn keep_the_better_pass(&mut self) -> Result<()> {
        let first = match &mut self.phase {
            Phase::Level {
                pass: Pass::Second { first },
                ..
            } => first.take(),
            _ => None,
        };
        let Some(Snapshot {
            q: q1,
            k: k1,
            zoom: z1,
        }) = first
        else {
            return Ok(());
        };
        let e1 = self.evaluate(&q1, &k1, &z1)?;
        let now = self.eval.as_ref().map_or(f64::INFINITY, |e| e.objective());
        if e1.objective() < now {
            self.q = q1;
            self.k = k1;
            self.zoom = z1;
            self.eval = Some(e1);
            if let Some(c) = &mut self.coarse {
                c.revisited.first_pass_kept = true;
            }
        }
        Ok(())
    }

    /// At the end of the last pass: photos that line up with no neighbour
    /// ([`mismatched_photos`], the verdict's measure) are left out — held, their pairs dropped,
    /// reported unplaced with the reason — and the two finest levels run again without them, so
    /// the others are not pulled by their wrong overlaps (and the photometric model is fitted
    /// without them). Not when they are half or more of the photos placed (the whole alignment
    /// failed: the verdict says so), nor the base photo (it holds the world frame), nor a photo
    /// without which the others would fall apart into groups. Returns whether that pass starts;
    /// otherwise keeps the pair figures for [`Aligner::cameras`].
    pub(super) fn leave_out_mismatched(&mut self) -> bool {
        #[cfg(not(target_arch = "wasm32"))]
        let t0 = std::time::Instant::now();
        let stats = self.pair_stats();
        #[cfg(not(target_arch = "wasm32"))]
        let secs = t0.elapsed().as_secs_f64();
        #[cfg(target_arch = "wasm32")]
        let secs = 0.0;
        let n = self.q.len();
        let mut kept: Vec<bool> = (0..n).map(|i| self.unplaced_reason(i).is_none()).collect();
        let placed = kept.iter().filter(|&&k| k).count();
        let mut candidates: Vec<(usize, f64, f64)> = match mismatched_photos(n, &stats) {
            Some(m) if !m.most_of(placed) => m
                .photos
                .iter()
                .filter(|p| p.0 != self.opts.base_image && !self.relocated_weak(p.0))
                .map(|&(i, best)| (i, best, m.typical))
                .collect(),
            _ => Vec::new(),
        };
        // Worst first, each only if the photos kept stay as connected as they were: a photo that
        // alone joins two groups stays (without it they would share no frame; the verdict names it).
        candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut out = Vec::new();
        for c in candidates {
            let before = self.groups(&kept);
            kept[c.0] = false;
            if self.groups(&kept) <= before {
                out.push(c);
            } else {
                kept[c.0] = true;
            }
        }
        if out.is_empty() {
            self.final_pairs = Some((stats, secs));
            return false;
        }
        for &(i, best, typical) in &out {
            self.held_out[i] = Some(format!(
                "it does not line up with any overlapping photo after alignment (residual {:.0} % \
                 of unrelated photos', here typically {:.0} %): another scene, or a wrong place",
                100.0 * best,
                100.0 * typical
            ));
            self.free[i] = false;
        }
        self.start_pruned_pass();
        true
    }

    /// The two finest levels again without the photos held out now (their pairs dropped).
    pub(super) fn start_pruned_pass(&mut self) {
        let held = &self.held_out;
        self.pairs
            .retain(|&[a, b]| held[a].is_none() && held[b].is_none());
        let shown = self.pass().map_or(1, Pass::number);
        self.phase = Phase::Level {
            pass: Pass::Pruned { shown },
            stage: self.levels - 1 - (self.opts.finest_level + 1).min(self.levels - 1),
            fine_prepared: false,
        };
        self.iter_in_level = 0;
        self.eval = None;
    }
}

impl Aligner {
    /// Connected groups of the `kept` photos by the pairs in use.
    fn groups(&self, kept: &[bool]) -> usize {
        let pairs: Vec<[usize; 2]> = self
            .pairs
            .iter()
            .copied()
            .filter(|p| p.iter().all(|&i| kept[i]))
            .collect();
        components(&pairs, kept.len())
            .iter()
            .filter(|g| kept[g[0]])
            .count()
    }
}

impl Pass {
    /// The pass number the progress shows: 1, or 2 for the second pass after a coarse search
    /// and the per-photo focal pass after one; a pass leaving photos out shows that of the pass
    /// it finishes.
    pub(super) fn number(&self) -> u8 {
        match self {
            Pass::First => 1,
            Pass::Second { .. } | Pass::Focal => 2,
            Pass::Pruned { shown } | Pass::Replaced { shown } => *shown,
        }
    }
}
