//! Each adjacent pair's agreement at the solution ([`PairStats`]), the evidence the verdict
//! weighs ([`crate::pipeline::verdict`]): the normalised band-passed residual of the overlap,
//! `nssd = Σe² / Σ(a² + b²)` over both directions (`e = a − b`, `a`, `b` the band-passed
//! luminance of the two photos at one point of the overlap) — ≈ 0 where they agree, ≈ 1 for
//! unrelated content, whatever the texture's contrast — and the same over the best-agreeing
//! quarter of a 4 × 4 grid of tiles per direction, which tells an overlap that fits in part
//! (parallax, moving things) from one that fits nowhere (a wrong minimum, another scene).

use super::evaluate::photo_intrinsics;
use super::*;

/// Samples per direction (the grid is strided to about this many; each is an f64 warp).
const SAMPLES: usize = 20_000;

/// Tiles per side of the grid on the source photo of each direction.
const TILES: usize = 4;

/// A tile with fewer samples in the overlap is left out of the best-tiles figure.
const MIN_TILE_SAMPLES: u64 = 24;

/// Sums over one tile: `Σe²`, `Σ(a² + b²)`, samples.
#[derive(Clone, Copy, Default)]
struct Sums {
    e2: f64,
    energy: f64,
    n: u64,
}

impl Sums {
    fn add(&mut self, o: &Sums) {
        self.e2 += o.e2;
        self.energy += o.energy;
        self.n += o.n;
    }

    fn ratio(&self) -> Option<f64> {
        (self.energy > 0.0).then(|| self.e2 / self.energy)
    }
}

impl Aligner {
    /// Every pair's figures at the current cameras on the current level (pairs of a photo not
    /// placed: no figures, 0 terms).
    pub fn pair_stats(&self) -> Vec<PairStats> {
        let placed: Vec<bool> = (0..self.q.len())
            .map(|i| self.unplaced_reason(i).is_none())
            .collect();
        let terms = |e: usize| {
            self.eval
                .as_ref()
                .and_then(|v| v.pairs.get(e))
                .map(|p| p.count())
        };
        self.pairs
            .iter()
            .enumerate()
            .map(|(e, &[a, b])| {
                if !(placed[a] && placed[b]) {
                    return PairStats {
                        images: [a, b],
                        ..PairStats::default()
                    };
                }
                let mut tiles = self.direction_tiles(a, b);
                tiles.extend(self.direction_tiles(b, a));
                let mut stats = pair_figures([a, b], &tiles);
                stats.terms = terms(e).unwrap_or(stats.terms);
                stats
            })
            .collect()
    }

    /// The tile sums of the direction `s → t` (residuals of `s`'s samples against `t`).
    fn direction_tiles(&self, s: usize, t: usize) -> Vec<Sums> {
        let level = self.level();
        let (src, dst) = (
            &self.pyramids[s].levels[level],
            &self.pyramids[t].levels[level],
        );
        let ks = photo_intrinsics(&self.k, &self.zoom, &self.sizes, s);
        let kt = photo_intrinsics(&self.k, &self.zoom, &self.sizes, t);
        let (w, h) = (src.width, src.height);
        let stride = ((w * h) as f64 / SAMPLES as f64).sqrt().ceil().max(1.0) as usize;
        let r =
            residuals_direction_between(src, dst, self.q[s], self.q[t], &ks, &kt, level, stride);
        let cols = w.div_ceil(stride);
        let mut tiles = vec![Sums::default(); TILES * TILES];
        for (k, e) in r.iter().enumerate() {
            let Some(e) = e else { continue };
            let (u, v) = ((k % cols) * stride, (k / cols) * stride);
            let a = src.data[v * w + u][0] as f64;
            let b = a - *e as f64;
            let tile = &mut tiles[(v * TILES / h) * TILES + u * TILES / w];
            tile.e2 += (*e as f64).powi(2);
            tile.energy += a * a + b * b;
            tile.n += 1;
        }
        tiles
    }
}

/// A pair's figures from its tiles (both directions): the whole overlap's normalised residual
/// and that of its best-agreeing quarter of tiles (by count of tiles, at least one).
fn pair_figures(images: [usize; 2], tiles: &[Sums]) -> PairStats {
    let mut all = Sums::default();
    tiles.iter().for_each(|t| all.add(t));
    let mut usable: Vec<&Sums> = tiles
        .iter()
        .filter(|t| t.n >= MIN_TILE_SAMPLES && t.energy > 0.0)
        .collect();
    usable.sort_by(|x, y| (x.e2 / x.energy).total_cmp(&(y.e2 / y.energy)));
    let mut best = Sums::default();
    usable
        .iter()
        .take(usable.len().div_ceil(4))
        .for_each(|t| best.add(t));
    PairStats {
        images,
        terms: all.n,
        nssd: all.ratio(),
        nssd_best_tiles: best.ratio(),
    }
}

/// A photo whose best pair's `nssd` is above this lines up with no neighbour.
pub const MISMATCH: f64 = 0.6;

/// … or above this and [`MISMATCH_FACTOR`] × the set's median best (a set whose photos all
/// agree well shows a wrong one by contrast).
pub const MISMATCH_FLOOR: f64 = 0.15;
pub const MISMATCH_FACTOR: f64 = 4.0;

/// The photos that line up with no neighbour ([`mismatched_photos`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatched {
    /// Each photo (ascending) with its best pair's `nssd`.
    pub photos: Vec<(usize, f64)>,
    /// The median photo's best pair's `nssd`.
    pub typical: f64,
}

impl Mismatched {
    /// Whether they are half or more of the `placed` photos: then the alignment as a whole
    /// failed (a wrong start, a wrong focal length), and leaving them out would not mend it.
    pub fn most_of(&self, placed: usize) -> bool {
        2 * self.photos.len() >= placed
    }
}

/// The photos of a set of `n` whose best pair (of `pairs`, the figures at the solution) lines up
/// no better than unrelated content — above [`MISMATCH`], or above [`MISMATCH_FLOOR`] and
/// [`MISMATCH_FACTOR`] × the typical photo's best — while even their best tiles fit poorly (a
/// textureless overlap's residual is noise, ≈ 1 as well, yet part of an overlap that fits says
/// the photo is in place). The wrong-minimum test of the coarse search's revisit, applied to the
/// final cameras: the verdict names these photos, the aligner leaves them out. `None` when no
/// photo is mismatched (or no pair was measured).
pub fn mismatched_photos(n: usize, pairs: &[PairStats]) -> Option<Mismatched> {
    let mut best = vec![f64::INFINITY; n];
    let mut tiles = vec![f64::INFINITY; n];
    for p in pairs.iter().filter(|p| p.images.iter().all(|&i| i < n)) {
        let Some(v) = p.nssd else { continue };
        for i in p.images {
            best[i] = best[i].min(v);
            tiles[i] = tiles[i].min(p.nssd_best_tiles.unwrap_or(f64::INFINITY));
        }
    }
    let mut finite: Vec<f64> = best.iter().copied().filter(|v| v.is_finite()).collect();
    finite.sort_by(f64::total_cmp);
    let typical = *finite.get(finite.len() / 2)?;
    let photos: Vec<(usize, f64)> = (0..n)
        .filter(|&i| {
            let b = best[i];
            b.is_finite()
                && tiles[i] > MISMATCH_FLOOR
                && (b > MISMATCH || (b > MISMATCH_FLOOR && b > MISMATCH_FACTOR * typical))
        })
        .map(|i| (i, best[i]))
        .collect();
    (!photos.is_empty()).then_some(Mismatched { photos, typical })
}
