use super::*;

impl Aligner {
    pub(super) fn term_options(&self, level: usize) -> TermOptions {
        TermOptions {
            stride: if level == 0 { self.opts.stride } else { 1 },
            intrinsics: self.opts.intrinsics != IntrinsicsMode::Fixed,
            principal_point: self.opts.refine_principal_point,
            margin: self.opts.margin,
            huber_delta: self.huber_delta,
            distortion: self.distortion,
            zoom: self.zoom_refined(),
        }
    }

    pub(super) fn evaluate(
        &mut self,
        q: &[Quat],
        k: &Intrinsics,
        zoom: &[f64],
    ) -> Result<Evaluation> {
        let level = self.level();
        let opts = self.term_options(level);
        let pyr = &self.pyramids;
        let sizes = &self.sizes;
        let k_of = |i: usize| photo_intrinsics(k, zoom, sizes, i);
        let one = |&[a, b]: &[usize; 2]| {
            let (ka, kb) = (k_of(a), k_of(b));
            accumulate_pair_between(
                &pyr[a].levels[level],
                &pyr[b].levels[level],
                q[a],
                q[b],
                &ka,
                &kb,
                level,
                &opts,
            )
        };
        let (index, count) = self.split.as_ref().map_or((0, 1), |s| (s.index, s.count));
        let mine: Vec<[usize; 2]> = self
            .pairs
            .iter()
            .copied()
            .skip(index)
            .step_by(count)
            .collect();
        #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
        let mine: Vec<PairSystem> = {
            use rayon::prelude::*;
            mine.par_iter().map(one).collect()
        };
        #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
        let mine: Vec<PairSystem> = mine.iter().map(one).collect();
        let pairs = match &mut self.split {
            None => mine,
            Some(split) => {
                let mut flat = Vec::with_capacity(mine.len() * 2 * DirectionSums::FLAT_LEN);
                for p in &mine {
                    p.ab.to_flat(&mut flat);
                    p.ba.to_flat(&mut flat);
                }
                let all = split.exchange.exchange(flat)?;
                let n = DirectionSums::FLAT_LEN;
                let bad = || {
                    Error::Diverged("a replica of the split alignment sent malformed sums".into())
                };
                if all.len() != count {
                    return Err(bad());
                }
                // Pair p was evaluated by replica p mod count, as its (p div count)-th.
                (0..self.pairs.len())
                    .map(|p| {
                        let x = all[p % count].get((p / count) * 2 * n..(p / count + 1) * 2 * n);
                        let x = x
                            .filter(|x| x.iter().all(|v| v.is_finite()))
                            .ok_or_else(bad)?;
                        Ok(PairSystem {
                            ab: DirectionSums::from_flat(&x[..n]).ok_or_else(bad)?,
                            ba: DirectionSums::from_flat(&x[n..]).ok_or_else(bad)?,
                        })
                    })
                    .collect::<Result<Vec<_>>>()?
            }
        };
        let sse = pairs.iter().map(|p| p.sse()).sum();
        let count = pairs.iter().map(|p| p.count()).sum();
        self.terms += count;
        Ok(Evaluation { pairs, sse, count })
    }

    /// The Huber δ for the current level: `huber` × the robust σ of the residuals at the current
    /// cameras (a strided sample of every pair, both directions).
    pub(super) fn robust_delta(&self) -> f32 {
        if self.opts.huber.is_nan() || self.opts.huber <= 0.0 {
            return f32::INFINITY;
        }
        let level = self.level();
        let pyr = &self.pyramids;
        let w = pyr[0].levels[level].width;
        // ~20 samples across a photo: ~1.5e4 in the overlaps of a 28-photo set, plenty for a
        // median (each is an f64 warp with Newton undistortion: 40 across were 4 % of wasm time).
        let stride = (w / 20).max(1);
        let k_of = |i: usize| photo_intrinsics(&self.k, &self.zoom, &self.sizes, i);
        let mut abs: Vec<f32> = Vec::new();
        for &[a, b] in &self.pairs {
            for (i, j) in [(a, b), (b, a)] {
                let r = residuals_direction_between(
                    &pyr[i].levels[level],
                    &pyr[j].levels[level],
                    self.q[i],
                    self.q[j],
                    &k_of(i),
                    &k_of(j),
                    level,
                    stride,
                );
                abs.extend(r.into_iter().flatten().map(f32::abs));
            }
        }
        if abs.len() < 100 {
            return f32::INFINITY;
        }
        let mid = abs.len() / 2;
        let (_, med, _) = abs.select_nth_unstable_by(mid, f32::total_cmp);
        let sigma = 1.4826 * *med as f64;
        if sigma > 0.0 {
            (self.opts.huber * sigma) as f32
        } else {
            f32::INFINITY
        }
    }

    pub(super) fn ensure_evaluation(&mut self) -> Result<()> {
        if self.eval.is_none() {
            self.huber_delta = self.robust_delta();
            let (q, k, z) = (self.q.clone(), self.k, self.zoom.clone());
            let e = self.evaluate(&q, &k, &z)?;
            if e.count == 0 {
                return Err(Error::Diverged(
                    "no pixel of any pair overlaps at the current rotations; check the grid and field of view".into(),
                ));
            }
            self.eval = Some(e);
        }
        Ok(())
    }

    /// `template` at cameras `q`, `k`, `zoom`: rotations, shared intrinsics, and each photo's own
    /// focal length when they differ.
    pub(super) fn camera_set(&self, q: &[Quat], k: &Intrinsics, zoom: &[f64]) -> CameraSet {
        let mut cams = self.template.clone();
        cams.intrinsics = *k;
        for ((e, q), z) in cams.images.iter_mut().zip(q).zip(zoom) {
            e.q = *q;
            e.set_focal(self.opts.per_photo_focal.then_some(k.f * z));
        }
        cams
    }
}

/// Photo `i`'s intrinsics: the shared `k` for its size (`sizes`, the first is `k`'s) with its own
/// focal length `zoom[i] · f`.
pub(super) fn photo_intrinsics(
    k: &Intrinsics,
    zoom: &[f64],
    sizes: &[(usize, usize)],
    i: usize,
) -> Intrinsics {
    let (w0, h0) = sizes[0];
    Intrinsics {
        f: k.f * zoom[i],
        ..k.for_image(w0, h0, sizes[i].0, sizes[i].1)
    }
}

/// Pyramids of the luminance divided by each image's gain and the vignetting, consuming the
/// planes: each is compensated in place and dropped once its pyramid is built, so the peak holds
/// no second copy of the photos. `V(ρ)` is computed once per photo size.
pub(super) fn build_compensated(
    lumas: Vec<Plane>,
    m: &PhotometricModel,
    levels: usize,
    bp: BandPass,
) -> Vec<Pyramid> {
    // V(ρ) once per size; the division below is `compensate_plane`'s, so the planes are bit for
    // bit what it gives (the coarse search's decisions are that sensitive).
    let mut maps: Vec<((usize, usize), Vec<f64>)> = Vec::new();
    let vig = m.vignetting.iter().any(|&b| b != 0.0);
    if !m.is_identity() && vig {
        for p in &lumas {
            let (w, h) = (p.width, p.height);
            if !maps.iter().any(|(s, _)| *s == (w, h)) {
                maps.push(((w, h), vignetting_map(w, h, &m.vignetting)));
            }
        }
    }
    let build = |(i, mut p): (usize, Plane)| {
        if !m.is_identity() {
            let g_inv = 1.0 / m.luma_gain(i).max(1e-6);
            match maps.iter().find(|(s, _)| *s == (p.width, p.height)) {
                Some((_, map)) => {
                    for (l, &v) in p.data.iter_mut().zip(map) {
                        *l = (*l as f64 * (g_inv / v)) as f32;
                    }
                }
                None => p
                    .data
                    .iter_mut()
                    .for_each(|l| *l = (*l as f64 * g_inv) as f32),
            }
        }
        Pyramid::build(&p, levels, bp)
    };
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        lumas.into_par_iter().enumerate().map(build).collect()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    lumas.into_iter().enumerate().map(build).collect()
}

pub(super) fn photo_options(o: &AlignOptions, n: usize) -> PhotometricOptions {
    PhotometricOptions {
        vignetting: o.vignetting && n >= 4,
        base_image: o.base_image,
        ..Default::default()
    }
}
