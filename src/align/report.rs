use super::*;

impl Aligner {
    /// Per-image statistics at the current rotations (from the last evaluation).
    pub fn image_stats(&self) -> Vec<ImageStats> {
        let n = self.q.len();
        let mut sse = vec![0.0; n];
        let mut cnt = vec![0u64; n];
        let mut info = vec![DMat3::ZERO; n];
        if let Some(e) = &self.eval {
            for (&[a, b], s) in self.pairs.iter().zip(&e.pairs) {
                for i in [a, b] {
                    sse[i] += s.sse();
                    cnt[i] += s.count();
                }
                let (_, _, h_aa, _, h_bb) = s.rotation_blocks();
                info[a] += h_aa;
                info[b] += h_bb;
            }
        }
        let min_eig: Vec<f64> = info.iter().map(|m| min_eigenvalue(*m)).collect();
        let mut sorted = min_eig.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[n / 2];
        (0..n)
            .map(|i| ImageStats {
                name: self.names[i].clone(),
                residual_rms: if cnt[i] > 0 {
                    (sse[i] / cnt[i] as f64).sqrt()
                } else {
                    0.0
                },
                overlap_terms: cnt[i],
                weakly_constrained: min_eig[i] < 0.01 * median
                    || (!self.free[i] && i != self.opts.base_image),
                held_fixed: !self.free[i],
                placed: self.unplaced_reason(i).is_none(),
                unplaced_reason: self.unplaced_reason(i),
            })
            .collect()
    }

    /// Why image `i` is not placed: the coarse stage's reason, or no texture at all.
    pub(super) fn unplaced_reason(&self, i: usize) -> Option<String> {
        if self.is_shaded(i) {
            return None;
        }
        if let Some(why) = &self.held_out[i] {
            return Some(why.clone());
        }
        if let Some(Some(why)) = self.coarse.as_ref().map(|c| &c.unplaced[i]) {
            return Some(why.clone());
        }
        (!self.free[i] && i != self.opts.base_image)
            .then(|| "no texture: nothing to align it by".to_string())
    }

    /// The cameras now, with each photo's figures and the run's report.
    pub fn cameras(&self) -> CameraSet {
        // Per-photo focal lengths are reported around their geometric mean over the placed photos
        // (the shared f then is a typical one; the mosaic is the same).
        let stats = self.image_stats();
        let mut k = self.k;
        let mut zoom = self.zoom.clone();
        if self.opts.per_photo_focal {
            let placed: Vec<f64> = (0..zoom.len())
                .filter(|&i| stats[i].placed)
                .map(|i| zoom[i].ln())
                .collect();
            let mean = (placed.iter().sum::<f64>() / placed.len().max(1) as f64).exp();
            k.f *= mean;
            zoom.iter_mut().for_each(|z| *z /= mean);
        }
        let mut out = self.camera_set(&self.q, &k, &zoom);
        #[cfg(not(target_arch = "wasm32"))]
        let t0 = std::time::Instant::now();
        // At the solution: how firmly each photo is held, and how well each pair agrees (measured
        // when the last pass ended, for the leave-out check).
        let conf = self.is_done().then(|| self.confidence()).flatten();
        let (pairs, pairs_s) = match (&self.final_pairs, self.is_done()) {
            (Some((p, s)), true) => (p.clone(), *s),
            (None, true) => (self.pair_stats(), 0.0),
            (_, false) => (Vec::new(), 0.0),
        };
        #[cfg(not(target_arch = "wasm32"))]
        let check_wall_s = self.is_done().then(|| t0.elapsed().as_secs_f64() + pairs_s);
        #[cfg(target_arch = "wasm32")]
        let _ = pairs_s;
        let sigma = |i: usize| conf.as_ref().and_then(|c| c.rotation_sigma_deg[i]);
        let plain = plain_only(self.q.len(), &pairs);
        for (i, (e, s)) in out.images.iter_mut().zip(stats).enumerate() {
            e.stats = Some(PhotoStats {
                residual_rms: s.residual_rms,
                overlap_terms: s.overlap_terms,
                // Plain sky against plain sky everywhere: its σ (noise against noise) is no hold.
                weakly_constrained: s.weakly_constrained || plain[i],
                unreachable: false,
                rotation_sigma_deg: sigma(i),
            });
            e.placement = match s.unplaced_reason {
                Some(why) => Placement::Unplaced(why),
                None => Placement::Placed,
            };
        }
        if self.opts.photometric {
            self.photo.store(&mut out);
        }
        out.report = self.report();
        out.report.pairs = pairs;
        #[cfg(not(target_arch = "wasm32"))]
        {
            out.report.check_wall_s = check_wall_s;
        }
        if let Some(c) = &conf {
            out.report.focal_sigma_px = c.focal_sigma_px;
            out.report.focal_floor_sigma_px = c.focal_floor_sigma_px;
            out.report.focal_spread_deg = c.focal_spread_deg;
            out.report.residual_correlation_area = Some(c.correlation_area);
        }
        out
    }

    /// The run's figures (loop closure and wall time are the caller's: see
    /// [`crate::pipeline`]).
    fn report(&self) -> AlignReport {
        let names =
            |v: &[usize]| -> Vec<String> { v.iter().map(|&i| self.names[i].clone()).collect() };
        let coarse = self.coarse.as_ref().map(|c| CoarseSummary {
            pairs_searched: c.pairs_searched,
            pairs_significant: c.pairs_significant,
            pairs_consistent: c.pairs_consistent,
            focal: c.focal,
            wall_s: c.wall_s,
            revisit: RevisitSummary {
                admitted: names(&c.revisited.admitted),
                resected: names(&c.revisited.resected),
                weak: names(&c.revisited.weak),
                first_pass_kept: c.revisited.first_pass_kept,
            },
        });
        let (objective, robust_downweighted) = match &self.eval {
            Some(e) => {
                let heavy: u64 = e
                    .pairs
                    .iter()
                    .map(|p| p.ab.downweighted + p.ba.downweighted)
                    .sum();
                (
                    Some(e.objective()),
                    Some(heavy as f64 / e.count.max(1) as f64),
                )
            }
            None => (None, None),
        };
        AlignReport {
            method: Some(Method::Global),
            iterations: Some(self.total_iters),
            levels: Some(self.levels),
            terms_evaluated: Some(self.terms),
            objective,
            robust_downweighted,
            photometric_downweighted: self.opts.photometric.then_some(self.photo.downweighted),
            coarse,
            placement: self.template.report.placement.clone(),
            relocated: self
                .relocated
                .iter()
                .flatten()
                .filter(|r| self.unplaced_reason(r.photo).is_none())
                .map(|r| self.names[r.photo].clone())
                .collect(),
            placed_by_shading: self
                .shaded
                .iter()
                .flatten()
                .map(|&i| self.names[i].clone())
                .collect(),
            ..AlignReport::default()
        }
    }
}
