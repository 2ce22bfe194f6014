//! Whether a photo is placed (module doc, step 6): consensus of its pairs, and whether its
//! band-passed luminance explains its neighbours'.

use super::*;

/// Per image: the number of significant pairs, and of those that are inliers of `avg`.
pub(super) fn agreement(
    matches: &[PairMatch],
    avg: &Averaged,
    n: usize,
) -> (Vec<usize>, Vec<usize>) {
    let mut sig = vec![0usize; n];
    let mut agree = vec![0usize; n];
    for (p, &ok) in matches.iter().zip(&avg.inlier) {
        if p.is_significant() {
            for i in p.pair {
                sig[i] += 1;
                agree[i] += ok as usize;
            }
        }
    }
    (sig, agree)
}

/// Placed by consensus: two pairs agree, or its only clear pair does.
pub(super) fn consensus(sig: usize, agree: usize) -> bool {
    agree >= 2 || (agree == 1 && sig == 1)
}

/// Whether a photo whose best pair has normalised SSD `nssd` leaves its neighbours unexplained,
/// when the median photo's best is `median` (a photo that belongs: well below 0.1).
pub(super) fn unexplained(nssd: f64, median: f64) -> bool {
    nssd > 0.8 || (nssd > 0.1 && nssd > 4.0 * median)
}
