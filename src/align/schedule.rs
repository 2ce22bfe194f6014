use super::evaluate::{build_compensated, photo_options};
use super::*;

impl Aligner {
    /// Splits every evaluation pass over `count` replicas of this alignment (e.g. Web Workers,
    /// each with its own wasm instance): this one, replica `index`, accumulates pairs `index`,
    /// `index + count`, … and `exchange` swaps the sums with the others. Every replica must be
    /// built from the same photos, cameras and options and stepped in lock-step; since each then
    /// combines the same sums in the same order, all take the same steps and reach the same
    /// cameras, bit for bit. Everything but the pair sums (the photometric model, the Huber scale,
    /// the solve) runs on every replica.
    pub fn set_split(
        &mut self,
        index: usize,
        count: usize,
        exchange: Box<dyn Exchange>,
    ) -> Result<()> {
        if count == 0 || index >= count {
            return Err(Error::BadOption(format!(
                "replica {index} of {count} does not exist; use 0 ≤ index < count"
            )));
        }
        self.split = Some(Split {
            index,
            count,
            exchange,
        });
        Ok(())
    }

    /// Prepares an alignment of `lumas` (luminance planes, in the order of `cams.images`) from the
    /// initial cameras. Errors on inconsistent input (see [`Error`]).
    pub fn new(lumas: Vec<Plane>, cams: &CameraSet, opts: AlignOptions) -> Result<Self> {
        // (Options first: their errors do not depend on the photos.)
        opts.validate()?;
        let sizes: Vec<(usize, usize)> = lumas.iter().map(|p| (p.width, p.height)).collect();
        let CheckedInput {
            cams,
            pairs,
            width: w,
            height: h,
            uniform,
        } = check_input_with(
            &sizes,
            cams,
            opts.base_image,
            // Two photos each off by the search range; the focal length off by its uncertainty.
            (2.0 * opts.search_range_deg).to_radians() * (1.0 + opts.fov_uncertainty),
        )?;
        if opts.search_range_deg > 0.0 && !uniform {
            return Err(Error::BadOption(
                "the coarse search (search range) needs photos of one size; start from a closer \
                 grid or cameras.json instead"
                    .into(),
            ));
        }
        let n = lumas.len();
        let k = cams.intrinsics;
        let q = cams.rotations();
        // A start with per-photo focal lengths (e.g. a peer's cameras) keeps them.
        let zoom: Vec<f64> = cams
            .images
            .iter()
            .map(|e| match e.focal {
                Some(f) if opts.per_photo_focal => f / k.f,
                _ => 1.0,
            })
            .collect();
        let names = cams.names();
        let levels = resolve_levels(opts.levels, w, h, opts.min_level_side, opts.finest_level)?;
        let mut template = cams.clone();
        template.adjacency = Some(pairs.clone());
        // Reduced luminance: for the photometric model, and to find flat images (the
        // compensation would give a flat photo a faint radial texture).
        let working: Vec<WorkingImage> = lumas
            .iter()
            .map(|p| WorkingImage::new(vec![p.clone()], crate::photometric::PHOTO_MAX_SIDE))
            .collect();
        let photo = if opts.photometric {
            estimate(&working, &template, &pairs, &photo_options(&opts, n))?
        } else {
            PhotometricModel::identity(n)
        };
        // The searches over the whole sphere (the coarse search, placing left-out photos again)
        // run on the coarsest level: at least as coarse as the automatic depth even when fewer
        // levels are aligned (`--levels 1` would search at full size, for minutes).
        let depth = levels.max(auto_levels(w, h, opts.min_level_side));
        let pyramids = build_compensated(lumas, &photo, depth, opts.band_pass);
        // Hold textureless images: their band-passed luminance carries no information.
        let texture: Vec<f64> = working
            .iter()
            .map(|w| band_pass(&w.channels[0], 1.0, 4.0).mean_std().1)
            .collect();
        let mut tex = texture.clone();
        tex.sort_by(f64::total_cmp);
        let median = tex[n / 2];
        // (Photos the start left out stay out.)
        let held_out: Vec<Option<String>> = cams
            .images
            .iter()
            .map(|e| e.placement.reason().map(str::to_string))
            .collect();
        let free: Vec<bool> = (0..n)
            .map(|i| {
                i != opts.base_image
                    && texture[i] > 1e-3 * median
                    && texture[i] > 1e-7
                    && held_out[i].is_none()
            })
            .collect();
        Ok(Self {
            held_out,
            final_pairs: None,
            relocated: None,
            shaded: None,
            distortion: opts.refine_distortion,
            names,
            pyramids,
            pairs,
            q,
            k,
            free,
            mu_rot: opts.initial_damping,
            mu_int: opts.initial_damping,
            opts,
            levels,
            phase: Phase::Start,
            iter_in_level: 0,
            recent: Vec::new(),
            total_iters: 0,
            eval: None,
            coarse: None,
            terms: 0,
            template,
            photo,
            working,
            huber_delta: f32::INFINITY,
            sizes: cams.sizes(),
            split: None,
            zoom,
        })
    }

    /// Runs one LM iteration (a rotation step and, per the intrinsics mode, an intrinsics step) and
    /// advances the schedule. Call until `done`.
    pub fn step(&mut self) -> Result<Progress> {
        match self.phase {
            Phase::Done { .. } => return Ok(self.progress(0.0, false)),
            Phase::Start => {
                self.initial_stages()?;
                self.phase = Phase::Level {
                    pass: Pass::First,
                    stage: 0,
                    fine_prepared: false,
                };
            }
            Phase::Level { .. } => {}
        }
        self.prepare_fine_levels_when_due()?;
        self.ensure_evaluation()?;
        let super::lm::Stepped {
            accepted,
            rel,
            step_deg,
            held_step_deg,
        } = self.iterate()?;
        if !self.q.iter().all(|q| q.iter().all(|v| v.is_finite())) {
            return Err(Error::Diverged("rotations became non-finite".into()));
        }
        self.iter_in_level += 1;
        self.total_iters += 1;
        let level = self.level();
        let tol = self.level_tolerance();
        // Converged when the objective stalls AND no image still moves by more than `step_tolerance`
        // pixels of this level (weakly textured images move while the total barely changes: their
        // steps count as far as their hold makes them matter, see [`super::lm::Hold`]).
        let px = |deg: f64| deg.to_radians() * self.k.at_level(level).f;
        let step_px = px(step_deg);
        if self.iter_in_level == 1 {
            self.recent.clear();
        }
        self.recent.push((rel, step_px));
        // Or when it only crawls along a weakly held direction (see [`super::stall`]).
        let converged = !accepted
            || (rel < tol && px(held_step_deg) < self.opts.step_tolerance_px)
            || super::stall::crawls(&self.recent, self.opts.tolerance)
            || self.iter_in_level >= self.opts.max_iterations;
        let p = self.progress(step_deg, accepted);
        if converged {
            return self.end_level(p);
        }
        Ok(p)
    }

    /// Before the first iteration: the coarse search and the focal sweep, when asked for.
    fn initial_stages(&mut self) -> Result<()> {
        if self.opts.search_range_deg > 0.0 {
            self.coarse_stage();
        }
        if self.opts.focal_sweep > 0.0
            && self.opts.refine_focal
            && self.opts.intrinsics != IntrinsicsMode::Fixed
        {
            self.sweep_focal()?;
        }
        Ok(())
    }

    /// On reaching the two finest levels of a pass (not at its first level): negligible
    /// distortion frozen, then the photometric model re-estimated at the refined cameras.
    fn prepare_fine_levels_when_due(&mut self) -> Result<()> {
        let due = self.level() <= self.opts.finest_level + 1;
        let Phase::Level {
            stage,
            fine_prepared,
            ..
        } = &mut self.phase
        else {
            return Ok(());
        };
        if *fine_prepared || !due || *stage == 0 {
            return Ok(());
        }
        *fine_prepared = true;
        // (Freeze first: the photometric samples then warp through a pinhole lens.)
        self.freeze_negligible_distortion();
        self.refine_photometric()
    }

    /// A level has converged: on to the next finer one, or at the finest level of a pass to the
    /// second pass (after a coarse search whose revisit moved a photo), the per-photo focal
    /// pass, or the end.
    fn end_level(&mut self, p: Progress) -> Result<Progress> {
        let finest = self.opts.finest_level;
        let levels = self.levels;
        let Phase::Level { pass, stage, .. } = &mut self.phase else {
            return Ok(p);
        };
        if levels - 1 - *stage > finest {
            *stage += 1;
            self.iter_in_level = 0;
            self.eval = None;
            // A new level starts with moderate damping.
            self.mu_rot = self.mu_rot.min(self.opts.initial_damping * 10.0);
            self.mu_int = self.mu_int.min(self.opts.initial_damping * 10.0);
            return Ok(p);
        }
        if *pass == Pass::First && self.start_second_pass()? {
            return Ok(p);
        }
        if self.start_focal_pass() {
            return Ok(p);
        }
        self.keep_the_better_pass()?;
        if self.judge_relocated() || self.leave_out_mismatched() || self.place_left_out() {
            return Ok(p);
        }
        self.place_by_brightness();
        let pass = self.pass().cloned().unwrap_or(Pass::First);
        self.phase = Phase::Done { pass };
        Ok(Progress { done: true, ..p })
    }

    /// The pass running now, or the last one at the end (`None` before the first iteration).
    pub(super) fn pass(&self) -> Option<&Pass> {
        match &self.phase {
            Phase::Level { pass, .. } | Phase::Done { pass } => Some(pass),
            Phase::Start => None,
        }
    }

    /// The progress report of the iteration just run.
    pub(super) fn progress(&self, step_deg: f64, accepted: bool) -> Progress {
        Progress {
            level: self.level(),
            levels: self.levels,
            iteration: self.iter_in_level,
            total_iterations: self.total_iters,
            objective: self.eval.as_ref().map_or(f64::NAN, |e| e.objective()),
            step_deg,
            focal: self.k.f,
            damping: self.mu_rot,
            accepted,
            terms: self.terms,
            done: self.is_done(),
            pass: self.pass().map_or(1, Pass::number),
        }
    }

    /// Runs to the end; `on_progress` returning `false` cancels (→ [`Error::Cancelled`]).
    pub fn run(&mut self, mut on_progress: impl FnMut(&Progress) -> bool) -> Result<()> {
        while !self.is_done() {
            let p = self.step()?;
            if !on_progress(&p) {
                return Err(Error::Cancelled);
            }
        }
        Ok(())
    }

    /// Current pyramid level.
    pub fn level(&self) -> usize {
        match &self.phase {
            Phase::Start => self.levels - 1,
            Phase::Level { stage, .. } => self.levels - 1 - stage,
            Phase::Done { .. } => self.opts.finest_level,
        }
    }

    /// The coarsest pyramid level, where the searches over the whole sphere run (deeper than the
    /// levels aligned when fewer were asked for than the automatic depth).
    pub(super) fn search_top(&self) -> usize {
        self.pyramids.first().map_or(0, |p| p.levels.len() - 1)
    }

    /// The photo whose rotation defines the world frame.
    pub fn base_image(&self) -> usize {
        self.opts.base_image
    }

    /// Number of pyramid levels.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// The adjacent pairs in use (pairs with a textureless image are left out).
    pub fn pairs(&self) -> &[[usize; 2]] {
        &self.pairs
    }

    /// Current rotations.
    pub fn rotations(&self) -> &[Quat] {
        &self.q
    }

    /// Current intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        self.k
    }

    /// Whether the finest level has converged.
    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done { .. })
    }

    /// Per-photo focal lengths, `f_i / f` (all 1 unless [`AlignOptions::per_photo_focal`]).
    pub fn zooms(&self) -> &[f64] {
        &self.zoom
    }

    /// The photometric model in use.
    pub fn photometric(&self) -> &PhotometricModel {
        &self.photo
    }

    /// The coarse stage's findings, once it has run.
    pub fn coarse_report(&self) -> Option<&CoarseReport> {
        self.coarse.as_ref()
    }

    /// The relative decrease that ends the current level (the finest level asks for a tenth).
    pub(super) fn level_tolerance(&self) -> f64 {
        if self.level() == self.opts.finest_level {
            self.opts.tolerance * 0.1
        } else {
            self.opts.tolerance
        }
    }

    /// The largest width and the largest height among the photos (full resolution).
    pub(super) fn largest_size(&self) -> (usize, usize) {
        self.sizes
            .iter()
            .fold((0, 0), |(a, b), &(w, h)| (a.max(w), b.max(h)))
    }
}
