use super::*;

impl Aligner {
    pub(super) fn intrinsics_mask(&self) -> [bool; 5] {
        let pp = self.opts.refine_principal_point;
        let [k1, k2] = self.distortion.mask();
        [self.opts.refine_focal, pp, pp, k1, k2]
    }

    /// One damped step over the unknowns selected by `rot` / `int`; retries with more damping until
    /// the normalised objective decreases (at most a few times). Returns (accepted, relative
    /// decrease, largest rotation step in degrees, the same weighted by the hold, see
    /// [`Hold::turn`]).
    pub(super) fn lm_step(&mut self, rot: bool, int: bool) -> Result<Stepped> {
        let free: Vec<bool> = if rot {
            self.free.clone()
        } else {
            vec![false; self.q.len()]
        };
        let imask = if int {
            self.intrinsics_mask()
        } else {
            [false; 5]
        };
        // Per-photo focal lengths go with the intrinsics, for the photos whose rotation is free.
        let zoom_free: Vec<bool> = if int && self.zoom_refined() {
            self.free.clone()
        } else {
            Vec::new()
        };
        let layout = Layout::with_zoom(&free, imask, &zoom_free);
        if layout.dim == 0 {
            return Ok(Stepped::default());
        }
        let cur = self.eval.take().expect("evaluation present");
        let focals = Focals {
            f: self.k.f,
            zoom: &self.zoom,
        };
        let ne = NormalEquations::assemble_with(layout.clone(), &self.pairs, &cur.pairs, &focals);
        let hold = Hold::new(&self.pairs, &cur.pairs, &self.free);
        let mut mu = if rot { self.mu_rot } else { self.mu_int };
        let mut result = Stepped::default();
        let mut next = cur;
        // The last step that failed to lower the objective.
        let mut failed: Option<Vec<f64>> = None;
        // Up to 8 tries (μ × 10 each): from the small μ of a converging level, 4 tries never reach
        // a damping that shortens the step (μ ≈ 1), so a level whose Gauss–Newton step overshoots
        // once ended there (Jordan Pond's sky view img_022 0.009° short of its place).
        for _ in 0..8 {
            let Some((x, mu_step)) = self.solve_within_trust_radius(&ne, &layout, mu) else {
                mu *= 10.0;
                continue;
            };
            let mut q = self.q.clone();
            for (i, v) in layout.rot_var.iter().enumerate() {
                if let Some(v) = *v {
                    q[i] = retract(q[i], DVec3::new(x[v], x[v + 1], x[v + 2]));
                }
            }
            let max_step = longest_turn(&layout, &x);
            let held_step = hold.turn(&layout, &x);
            let mut k = self.k;
            let params = [&mut k.f, &mut k.cx, &mut k.cy, &mut k.k1, &mut k.k2];
            for (c, p) in params.into_iter().enumerate() {
                if let Some(v) = layout.int_var[c] {
                    *p += x[v];
                }
            }
            let mut zoom = self.zoom.clone();
            let mut max_dz: f64 = 0.0;
            for (z, v) in zoom.iter_mut().zip(&layout.zoom_var) {
                if let Some(v) = *v {
                    *z *= x[v].exp();
                    max_dz = max_dz.max(x[v].abs());
                }
            }
            // When the step moves no pixel by `step_tolerance_px`, or the Gauss–Newton model
            // promises (almost) nothing, the level has converged: don't spend an evaluation pass
            // (or four, with rising damping) to find that out.
            // (× (1 + μ): Marquardt's damping shortens the step by about that; a short step
            // from heavy damping is not convergence.) A weakly held photo's step counts as far as
            // its hold makes it matter (see [`Hold`]).
            let step_px = self.step_pixels(held_step, &k, max_dz) * (1.0 + mu_step);
            if step_px < self.opts.step_tolerance_px
                || ne.predicted_decrease(&x) < 1e-3 * self.opts.tolerance * next.sse
            {
                break;
            }
            // More damping changes the step only once μ nears the curvature's scale (μ ≈ 1e-2–1
            // of Marquardt's diagonal): from a converging level's μ ≈ 1e-7 the first five tries
            // are the same step. Evaluated again, each cost a pass over all pairs to fail again,
            // on Jordan Pond's finest level seven of its eleven passes.
            if failed.as_ref().is_some_and(|f| nearly_the_same(&x, f)) {
                mu *= 10.0;
                continue;
            }
            let full = &self.pyramids[0].levels[0];
            // (A photo's focal length more than 30 % from the others' is no zoom but a runaway.)
            if !(k.f.is_finite() && k.f > 0.0)
                || k.validate_for_size(full.width, full.height).is_err()
                || !zoom.iter().all(|z| z.ln().abs() < 0.3)
            {
                mu *= 10.0;
                continue;
            }
            let trial = self.evaluate(&q, &k, &zoom)?;
            let (old, new) = (next.objective(), trial.objective());
            if new.is_finite() && new < old {
                self.q = q;
                self.k = k;
                self.zoom = zoom;
                result = Stepped {
                    accepted: true,
                    rel: (old - new) / old.max(1e-300),
                    step_deg: max_step.to_degrees(),
                    held_step_deg: held_step.to_degrees(),
                };
                next = trial;
                mu = (mu * 0.3).max(1e-10);
                break;
            }
            // A step this small that still fails is at the objective's noise floor: more damping
            // would only shorten it further.
            if step_px < self.opts.step_tolerance_px {
                break;
            }
            failed = Some(x);
            mu *= 10.0;
        }
        if rot {
            self.mu_rot = mu.min(1e6);
        } else {
            self.mu_int = mu.min(1e6);
        }
        self.eval = Some(next);
        Ok(result)
    }

    /// The damped step `(H + μ D) x = −g`, and the damping it took: μ raised (×10, at most 8
    /// times) while the step would turn some photo by more than the trust radius, then shortened
    /// to it as a last resort. Damping, unlike shortening, curbs mostly the weakly determined
    /// directions: on Jordan Pond the coarse levels otherwise let the sky view jump 10° per
    /// iteration down a nearly flat valley (whether it came back depended on 1e-7 details of the
    /// photometric estimate). The raised μ is for this step only: kept, it would shrink the next
    /// steps until the level looked converged. `None` when the system cannot be solved.
    pub(super) fn solve_within_trust_radius(
        &self,
        ne: &NormalEquations,
        layout: &Layout,
        mut mu: f64,
    ) -> Option<(Vec<f64>, f64)> {
        // After the coarse search a photo may still be off by up to its range: let it move so far
        // (in the first pass; the second, and the pass without the mismatched photos, start from
        // accurate rotations).
        let cap = match self.opts.max_step_deg {
            m if m > 0.0
                && matches!(
                    self.pass(),
                    Some(Pass::Second { .. } | Pass::Pruned { .. } | Pass::Replaced { .. })
                ) =>
            {
                m.to_radians()
            }
            m if m > 0.0 => m.max(self.opts.search_range_deg).to_radians(),
            _ => 0.0,
        };
        let longest = |x: &[f64]| longest_turn(layout, x);
        let mut x = ne.solve(mu).ok()?;
        if cap <= 0.0 {
            return Some((x, mu));
        }
        for _ in 0..8 {
            if longest(&x) <= cap {
                return Some((x, mu));
            }
            mu *= 10.0;
            x = ne.solve(mu).ok()?;
        }
        let l = longest(&x);
        if l > cap {
            x.iter_mut().for_each(|v| *v *= cap / l);
        }
        Some((x, mu))
    }

    /// One LM iteration per the intrinsics mode.
    pub(super) fn iterate(&mut self) -> Result<Stepped> {
        Ok(match self.opts.intrinsics {
            IntrinsicsMode::Fixed => self.lm_step(true, false)?,
            IntrinsicsMode::Joint => self.lm_step(true, true)?,
            IntrinsicsMode::Alternate => {
                let a = self.lm_step(true, false)?;
                let b = self.lm_step(false, true)?;
                Stepped {
                    accepted: a.accepted || b.accepted,
                    rel: a.rel.max(b.rel),
                    ..a
                }
            }
        })
    }

    /// How far a step (largest rotation `rot_rad`, intrinsics `self.k` → `k`, largest per-photo
    /// `|Δ ln z|` `dz`) moves any pixel of the current level, at most: rotation × f plus the
    /// intrinsics' displacement at the corner.
    pub(super) fn step_pixels(&self, rot_rad: f64, k: &Intrinsics, dz: f64) -> f64 {
        let (w, h) = self.largest_size();
        let old = &self.k;
        let r2 = old.corner_radius2(w as f64, h as f64);
        let r = r2.sqrt();
        let int = ((k.f - old.f).abs() + dz * old.f) * r * old.radial_factor(r2)
            + (k.cx - old.cx).abs().max((k.cy - old.cy).abs())
            + old.f * r * ((k.k1 - old.k1).abs() * r2 + (k.k2 - old.k2).abs() * r2 * r2);
        (rot_rad * old.f + int) * 0.5f64.powi(self.level() as i32)
    }

    /// The focal length's basin is narrow (a ring of photos locks into a wrong-focal local minimum
    /// beyond ~5 % error), so on the coarsest level, where an iteration is cheap, try focal lengths
    /// 6 % apart over ±`focal_sweep` and keep the one that converges to the lowest objective.
    pub(super) fn sweep_focal(&mut self) -> Result<()> {
        let (q0, k0) = (self.q.clone(), self.k);
        let r = self.opts.focal_sweep.clamp(0.0, 0.9);
        let steps = ((1.0 + r).ln() / 1.06f64.ln()).floor() as i32;
        let low = -((1.0 / (1.0 - r)).ln() / 1.06f64.ln()).floor() as i32;
        let mut best: Option<(f64, Vec<Quat>, Intrinsics, Evaluation)> = None;
        for s in low..=steps {
            self.q = q0.clone();
            self.k = Intrinsics {
                f: k0.f * 1.06f64.powi(s),
                ..k0
            };
            self.eval = None;
            self.mu_rot = self.opts.initial_damping;
            self.mu_int = self.opts.initial_damping;
            if self.ensure_evaluation().is_err() {
                continue;
            }
            for _ in 0..self.opts.max_iterations {
                let s = self.iterate()?;
                let step_px = s.held_step_deg.to_radians() * self.k.at_level(self.level()).f;
                if !s.accepted
                    || (s.rel < self.opts.tolerance && step_px < self.opts.step_tolerance_px)
                {
                    break;
                }
            }
            let Some(e) = self.eval.take() else { continue };
            if best.as_ref().is_none_or(|b| e.objective() < b.0) {
                best = Some((e.objective(), self.q.clone(), self.k, e));
            }
        }
        let (_, q, k, e) = best.ok_or_else(|| {
            Error::Diverged(
                "no focal length in the sweep gave any overlap; check the field of view".into(),
            )
        })?;
        self.q = q;
        self.k = k;
        self.eval = Some(e);
        self.mu_rot = self.opts.initial_damping;
        self.mu_int = self.opts.initial_damping;
        Ok(())
    }
}

/// The largest rotation, in radians, that the step `x` (tangent increments, see
/// [`crate::geometry::rotation::retract`]) gives any photo.
pub(super) fn longest_turn(layout: &Layout, x: &[f64]) -> f64 {
    layout
        .rot_var
        .iter()
        .flatten()
        .map(|&v| 2.0 * DVec3::new(x[v], x[v + 1], x[v + 2]).length())
        .fold(0.0f64, f64::max)
}

/// Whether the step `x` is within 10 % (Euclidean) of the step `failed` that did not lower the
/// objective: the same step, not worth an evaluation.
fn nearly_the_same(x: &[f64], failed: &[f64]) -> bool {
    let d2: f64 = x.iter().zip(failed).map(|(a, b)| (a - b) * (a - b)).sum();
    let f2: f64 = failed.iter().map(|b| b * b).sum();
    d2 <= 0.01 * f2
}

/// What one LM step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Stepped {
    pub accepted: bool,
    /// Relative decrease of the objective.
    pub rel: f64,
    /// Largest rotation of any photo, degrees.
    pub step_deg: f64,
    /// Largest rotation weighted by how firmly each photo is held ([`Hold::turn`]), degrees.
    pub held_step_deg: f64,
}

/// How firmly the evaluation holds each photo's rotation, for the tests that end a level: a
/// photo held by plain sky slides on a nearly flat valley (Jordan Pond's img_025, λ_min 0.002 of
/// the median photo's) by steps of a pixel or more that lower the objective by nothing. Counted
/// at full length, such a step kept every converged level of that set from ending by its step
/// size: the level ended only when eight ever more damped tries had each failed to lower the
/// objective — eight evaluation passes, at the finest level half its time.
pub(super) struct Hold {
    /// Each photo's rotation block of the Gauss–Newton Hessian, `Σ Jᵀ J` over its pairs.
    info: Vec<DMat3>,
    /// The median over the free photos of the smallest eigenvalue of their block: the curvature
    /// of a firmly held photo.
    reference: f64,
}

impl Hold {
    pub(super) fn new(pairs: &[[usize; 2]], sums: &[PairSystem], free: &[bool]) -> Self {
        let mut info = vec![DMat3::ZERO; free.len()];
        for (&[a, b], s) in pairs.iter().zip(sums) {
            let (_, _, h_aa, _, h_bb) = s.rotation_blocks();
            info[a] += h_aa;
            info[b] += h_bb;
        }
        let mut eig: Vec<f64> = (0..free.len())
            .filter(|&i| free[i])
            .map(|i| min_eigenvalue(info[i]))
            .collect();
        eig.sort_by(f64::total_cmp);
        let reference = eig.get(eig.len() / 2).copied().unwrap_or(0.0);
        Self { info, reference }
    }

    /// The largest rotation (radians) of the step `x`, each photo's weighted by
    /// `min(1, √(c / c_ref))`, `c` its curvature along its own step and `c_ref` the reference:
    /// the turn of a firmly held photo that would change the objective as much. A firmly held
    /// photo's turn counts in full.
    pub(super) fn turn(&self, layout: &Layout, x: &[f64]) -> f64 {
        layout
            .rot_var
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| (i, DVec3::new(x[v], x[v + 1], x[v + 2]))))
            .map(|(i, t)| {
                let len2 = t.length_squared();
                if len2 == 0.0 || self.reference <= 0.0 {
                    return 2.0 * len2.sqrt();
                }
                let c = t.dot(self.info[i] * t) / len2;
                2.0 * len2.sqrt() * (c / self.reference).sqrt().min(1.0)
            })
            .fold(0.0f64, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two free photos: 0 held firmly about every axis, 1 only about x (plain sky: its y and z
    /// curvature 1e-4 of photo 0's).
    fn hold() -> (Hold, Layout) {
        let firm = DMat3::from_diagonal(DVec3::splat(1.0));
        let weak = DMat3::from_diagonal(DVec3::new(1.0, 1e-4, 1e-4));
        let hold = Hold {
            info: vec![firm, weak],
            reference: 1.0,
        };
        (hold, Layout::new(&[true, true], [false; 5]))
    }

    #[test]
    fn a_weakly_held_photo_turn_counts_by_its_hold() {
        let (hold, layout) = hold();
        // Photo 1 slides 0.01 rad along its weak axis, photo 0 turns 0.001 rad.
        let x = [0.0005, 0.0, 0.0, 0.0, 0.005, 0.0];
        assert!((longest_turn(&layout, &x) - 0.01).abs() < 1e-12);
        // Weighted by √(1e-4): 1e-4 rad; photo 0's 1e-3 rad is the largest that counts.
        assert!((hold.turn(&layout, &x) - 0.001).abs() < 1e-12);
        // Along its firm axis photo 1's turn counts in full.
        let x = [0.0, 0.0, 0.0, 0.005, 0.0, 0.0];
        assert!((hold.turn(&layout, &x) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn a_step_within_a_tenth_of_the_failed_one_is_the_same() {
        let failed = [1.0, 2.0, 2.0];
        assert!(nearly_the_same(&[1.0, 2.0, 2.0], &failed));
        assert!(nearly_the_same(&[1.0, 1.8, 2.0], &failed));
        assert!(!nearly_the_same(&[0.9, 1.8, 1.5], &failed));
        assert!(!nearly_the_same(&[0.5, 1.0, 1.0], &failed));
    }
}
