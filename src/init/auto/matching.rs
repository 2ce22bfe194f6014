//! Descriptor matching of one pair: exhaustive Hamming nearest neighbours both ways, kept when
//! mutual, below an absolute distance and passing Lowe's ratio test.
//!
//! Why exhaustive: with ≤ 500 descriptors a photo a brute-force pass is a few hundred thousand
//! XOR-popcounts per pair, cheaper and more predictable than an index at this size, and exact.
//! Mutual + ratio removes most false matches before the geometry sees them; RANSAC removes the rest.

use super::descriptor::{hamming, Descriptor};

/// Matching thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchOptions {
    /// Largest accepted Hamming distance (of 256 bits).
    pub max_distance: u32,
    /// Best distance must be below `ratio ×` the second best.
    pub ratio: f32,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self {
            max_distance: 72,
            ratio: 0.85,
        }
    }
}

/// Matches `a` to `b`: pairs of indices `(ia, ib)`.
///
/// The inner loop is branch-free: each distance is packed with its index into one `u32` key
/// (`d << 16 | index`), so the best of a column and the best two of a row are plain `min`/`max`
/// updates (ties go to the lower index).
pub fn match_pair(a: &[Descriptor], b: &[Descriptor], opt: &MatchOptions) -> Vec<(u32, u32)> {
    if a.is_empty() || b.is_empty() || a.len() > 65535 || b.len() > 65535 {
        return Vec::new();
    }
    let mut col = vec![u32::MAX; b.len()];
    let mut rows = vec![(u32::MAX, u32::MAX); a.len()];
    // Four rows at a time: each b descriptor is loaded once for four distances.
    let mut ia0 = 0;
    while ia0 < a.len() {
        let n = (a.len() - ia0).min(4);
        let mut da = [[0u64; 4]; 4];
        da[..n].copy_from_slice(&a[ia0..ia0 + n]);
        let mut m1 = [u32::MAX; 4];
        let mut m2 = [u32::MAX; 4];
        for (ib, (db, c)) in b.iter().zip(col.iter_mut()).enumerate() {
            let mut best = u32::MAX;
            for r in 0..4 {
                let d = hamming(&da[r], db);
                let k = (d << 16) | ib as u32;
                let lo = m1[r].min(k);
                let hi = m1[r].max(k);
                m1[r] = lo;
                m2[r] = m2[r].min(hi);
                // Padding rows (r ≥ n) must not win a column: their key is above any real one.
                let kc = if r < n {
                    (d << 16) | (ia0 + r) as u32
                } else {
                    u32::MAX
                };
                best = best.min(kc);
            }
            *c = (*c).min(best);
        }
        for r in 0..n {
            rows[ia0 + r] = (m1[r], m2[r]);
        }
        ia0 += n;
    }
    rows.iter()
        .enumerate()
        .filter_map(|(ia, &(m1, m2))| {
            let (d1, j) = (m1 >> 16, m1 & 0xFFFF);
            let d2 = m2 >> 16;
            let ok = d1 <= opt.max_distance
                && (d1 as f32) < opt.ratio * d2 as f32
                && (col[j as usize] & 0xFFFF) == ia as u32;
            ok.then_some((ia as u32, j))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::auto::descriptor::Rng;

    #[test]
    fn finds_planted_matches_and_rejects_noise() {
        let mut rng = Rng::new(9);
        let mut rand_desc = || {
            [
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
            ]
        };
        let a: Vec<Descriptor> = (0..200).map(|_| rand_desc()).collect();
        let mut b: Vec<Descriptor> = (0..200).map(|_| rand_desc()).collect();
        // Plant 30 matches with 20 flipped bits.
        for k in 0..30 {
            let mut d = a[k * 3];
            for bit in 0..20 {
                d[bit % 4] ^= 1 << (bit * 7 % 64);
            }
            b[k * 5] = d;
        }
        let m = match_pair(&a, &b, &MatchOptions::default());
        assert_eq!(m.len(), 30, "{m:?}");
        assert!(m.iter().all(|&(i, j)| i % 3 == 0 && j == i / 3 * 5));
    }
}

#[cfg(test)]
mod bench {
    use super::*;
    use crate::init::auto::descriptor::Rng;

    /// `cargo test --release -- --ignored --nocapture match_speed`
    #[test]
    #[ignore]
    fn match_speed() {
        let mut rng = Rng::new(1);
        let mut d = || {
            [
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
            ]
        };
        let a: Vec<Descriptor> = (0..1000).map(|_| d()).collect();
        let b: Vec<Descriptor> = (0..1000).map(|_| d()).collect();
        let t = std::time::Instant::now();
        let mut n = 0;
        for _ in 0..20 {
            n += match_pair(&a, &b, &MatchOptions::default()).len();
        }
        let s = t.elapsed().as_secs_f64();
        eprintln!("{:.2} ns per comparison ({n})", s / 20e6 * 1e9);
    }
}
