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

/// Sums over one tile: `Σe²`, `Σ(a² + b²)`, `Σa²` (the source photo's own), samples.
#[derive(Clone, Copy, Default)]
struct Sums {
    e2: f64,
    energy: f64,
    own: f64,
    n: u64,
}

impl Sums {
    fn add(&mut self, o: &Sums) {
        self.e2 += o.e2;
        self.energy += o.energy;
        self.own += o.own;
        self.n += o.n;
    }

    /// The source photo's mean own energy per sample, over `tiles`.
    fn own_texture(tiles: &[Sums]) -> f64 {
        let mut all = Sums::default();
        tiles.iter().for_each(|t| all.add(t));
        if all.n > 0 {
            all.own / all.n as f64
        } else {
            0.0
        }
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
                let back = self.direction_tiles(b, a);
                let texture = [Sums::own_texture(&tiles), Sums::own_texture(&back)];
                tiles.extend(back);
                let mut stats = pair_figures([a, b], &tiles);
                stats.texture = Some(texture);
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
            tile.own += a * a;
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
        texture: None,
    }
}

/// A photo whose best pair's `nssd` is above this lines up with no neighbour.
pub const MISMATCH: f64 = 0.6;

/// … or above this and [`MISMATCH_FACTOR`] × the set's median best (a set whose photos all
/// agree well shows a wrong one by contrast).
pub const MISMATCH_FLOOR: f64 = 0.15;
pub const MISMATCH_FACTOR: f64 = 4.0;

/// A photo whose overlaps all hold, on both sides, less band-passed energy per sample than this
/// fraction of the typical photo's most textured overlap is plain on plain (sky against sky):
/// its `nssd` is ≈ 1 in place too, so the test cannot judge it (held by the grid or its
/// neighbours, it is weakly constrained, not mismatched). A plain photo whose partner shows
/// texture in the overlap is judged: it sees another scene. Measured (the photo's own texture,
/// as a fraction of the typical): plain sky in place 0.007, the least textured photos judged
/// correctly 0.08, the photos placed wrongly 0.16 and more.
pub const MISMATCH_MIN_TEXTURE: f64 = 0.02;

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
/// the photo is in place), and while some overlap holds texture on either side
/// ([`MISMATCH_MIN_TEXTURE`]: plain sky against plain sky is noise against noise, ≈ 1 in place). The wrong-minimum test of the coarse search's revisit, applied to the
/// final cameras: the verdict names these photos, the aligner leaves them out. `None` when no
/// photo is mismatched (or no pair was measured).
pub fn mismatched_photos(n: usize, pairs: &[PairStats]) -> Option<Mismatched> {
    let mut best = vec![f64::INFINITY; n];
    let mut tiles = vec![f64::INFINITY; n];
    let mut plain = vec![true; n];
    let floor = texture_floor(n, pairs);
    for p in pairs.iter().filter(|p| p.images.iter().all(|&i| i < n)) {
        let Some(v) = p.nssd else { continue };
        for i in p.images {
            best[i] = best[i].min(v);
            tiles[i] = tiles[i].min(p.nssd_best_tiles.unwrap_or(f64::INFINITY));
            plain[i] &= is_plain(p, floor);
        }
    }
    let typical = median(best.iter().copied())?;
    let photos: Vec<(usize, f64)> = (0..n)
        .filter(|&i| {
            let b = best[i];
            b.is_finite()
                && !plain[i]
                && tiles[i] > MISMATCH_FLOOR
                && (b > MISMATCH || (b > MISMATCH_FLOOR && b > MISMATCH_FACTOR * typical))
        })
        .map(|i| (i, best[i]))
        .collect();
    (!photos.is_empty()).then_some(Mismatched { photos, typical })
}

/// [`MISMATCH_MIN_TEXTURE`] × the typical photo's most textured overlap (the texture of an
/// overlap: the larger of its two photos'), for [`is_plain`]; 0 without texture figures.
pub fn texture_floor(n: usize, pairs: &[PairStats]) -> f64 {
    let mut most = vec![f64::NAN; n];
    for p in pairs.iter().filter(|p| p.images.iter().all(|&i| i < n)) {
        if let (Some(_), Some([a, b])) = (p.nssd, p.texture) {
            for i in p.images {
                most[i] = most[i].max(a.max(b));
            }
        }
    }
    MISMATCH_MIN_TEXTURE * median(most.into_iter()).unwrap_or(0.0)
}

/// Whether pair `p`'s overlap is plain on both sides (below `floor`, [`texture_floor`]): noise
/// against noise, which no residual judges. Figures without texture (an older cameras.json) are
/// not plain.
pub fn is_plain(p: &PairStats, floor: f64) -> bool {
    p.texture.is_some_and(|[a, b]| a.max(b) < floor)
}

/// Per photo of `n`: whether it has measured overlaps in `pairs` and all are plain on both
/// sides ([`is_plain`]) and do not line up better than [`MISMATCH_FLOOR`]: noise against
/// noise, nothing in its pixels holds it. (Faint sky without noise lines up — nssd 0.05–0.07
/// on Jordan Pond's noise-free set, its place 0.009° from the truth — and holds.)
pub fn plain_only(n: usize, pairs: &[PairStats]) -> Vec<bool> {
    let floor = texture_floor(n, pairs);
    let (mut any, mut plain) = (vec![false; n], vec![true; n]);
    for p in pairs.iter() {
        let Some(nssd) = p.nssd else { continue };
        for &i in p.images.iter().filter(|&&i| i < n) {
            any[i] = true;
            plain[i] &= is_plain(p, floor) && nssd > MISMATCH_FLOOR;
        }
    }
    (0..n).map(|i| any[i] && plain[i]).collect()
}

/// The median of the finite values (the upper one of an even count).
fn median(v: impl Iterator<Item = f64>) -> Option<f64> {
    let mut f: Vec<f64> = v.filter(|v| v.is_finite()).collect();
    f.sort_by(f64::total_cmp);
    f.get(f.len() / 2).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring of `n` photos, every pair agreeing (nssd 0.02, texture 0.005 both sides), but the
    /// pairs of photo 3 at `nssd` 1 with textures `[photo 3's, its partner's]`.
    fn ring(n: usize, odd: [f64; 2]) -> Vec<PairStats> {
        (0..n)
            .map(|i| {
                let images = [i, (i + 1) % n];
                let three = images.iter().position(|&k| k == 3);
                let (nssd, texture) = match three {
                    Some(0) => (1.0, odd),
                    Some(_) => (1.0, [odd[1], odd[0]]),
                    None => (0.02, [0.005, 0.005]),
                };
                PairStats {
                    images,
                    terms: 1000,
                    nssd: Some(nssd),
                    nssd_best_tiles: Some(nssd * 0.9),
                    texture: Some(texture),
                }
            })
            .collect()
    }

    #[test]
    fn plain_against_plain_is_not_judged_plain_against_texture_is() {
        // Sky in place: both sides at the noise floor (0.007 of the typical, as measured).
        assert_eq!(mismatched_photos(8, &ring(8, [3.5e-5, 3.5e-5])), None);
        // A grey card where the scene has texture: judged, and mismatched.
        let m = mismatched_photos(8, &ring(8, [5e-6, 0.004])).expect("the grey card");
        assert_eq!(m.photos.iter().map(|p| p.0).collect::<Vec<_>>(), vec![3]);
        // Textured and wrong, as before.
        let m = mismatched_photos(8, &ring(8, [0.004, 0.004])).expect("another scene");
        assert_eq!(m.photos.len(), 1);
        // Figures without texture (an older cameras.json) are judged as before.
        let mut old = ring(8, [3.5e-5, 3.5e-5]);
        old.iter_mut().for_each(|p| p.texture = None);
        assert!(mismatched_photos(8, &old).is_some());
    }
}
