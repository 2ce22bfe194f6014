use super::*;

impl Aligner {
    pub(super) fn intrinsics_mask(&self) -> [bool; 5] {
        let pp = self.opts.refine_principal_point;
        let [k1, k2] = self.distortion.mask();
        [self.opts.refine_focal, pp, pp, k1, k2]
    }

    /// One damped step over the unknowns selected by `rot` / `int`; retries with more damping until
    /// the normalised objective decreases (at most a few times). Returns (accepted, relative
    /// decrease, largest rotation step in degrees).
    pub(super) fn lm_step(&mut self, rot: bool, int: bool) -> Result<(bool, f64, f64)> {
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
            return Ok((false, 0.0, 0.0));
        }
        let cur = self.eval.take().expect("evaluation present");
        let focals = Focals {
            f: self.k.f,
            zoom: &self.zoom,
        };
        let ne = NormalEquations::assemble_with(layout.clone(), &self.pairs, &cur.pairs, &focals);
        let mut mu = if rot { self.mu_rot } else { self.mu_int };
        let mut result = (false, 0.0, 0.0);
        let mut next = cur;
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
            // from heavy damping is not convergence.)
            let step_px = self.step_pixels(max_step, &k, max_dz) * (1.0 + mu_step);
            if step_px < self.opts.step_tolerance_px
                || ne.predicted_decrease(&x) < 1e-3 * self.opts.tolerance * next.sse
            {
                break;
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
                result = (true, (old - new) / old.max(1e-300), max_step.to_degrees());
                next = trial;
                mu = (mu * 0.3).max(1e-10);
                break;
            }
            // A step this small that still fails is at the objective's noise floor: more damping
            // would only shorten it further.
            if step_px < self.opts.step_tolerance_px {
                break;
            }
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

    /// One LM iteration per the intrinsics mode: (accepted, relative decrease, step in degrees).
    pub(super) fn iterate(&mut self) -> Result<(bool, f64, f64)> {
        Ok(match self.opts.intrinsics {
            IntrinsicsMode::Fixed => self.lm_step(true, false)?,
            IntrinsicsMode::Joint => self.lm_step(true, true)?,
            IntrinsicsMode::Alternate => {
                let a = self.lm_step(true, false)?;
                let b = self.lm_step(false, true)?;
                (a.0 || b.0, a.1.max(b.1), a.2)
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
                let (accepted, rel, step_deg) = self.iterate()?;
                let step_px = step_deg.to_radians() * self.k.at_level(self.level()).f;
                if !accepted || (rel < self.opts.tolerance && step_px < self.opts.step_tolerance_px)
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
