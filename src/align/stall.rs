//! A level that crawls: the stopping rule beside "the objective stalls and no pixel moves".
//!
//! On a weakly held direction the Gauss–Newton model can overstate the curvature many times (large
//! residuals: on the boat set, 6 photos of one partial row with moving water, the focal length
//! and k1 trade against each other). Then every iteration takes about the same short step along
//! it and buys about the same small decrease: on the boat's finest level 0.077 px and 4e-6 of the
//! objective per iteration, for all 30 iterations the level allows, f moving 0.05 px each, with
//! no sign of an end (and as many on the level before). Where the cap stops such a crawl is arbitrary, and each iteration of the
//! finest level is the run's dearest. A converging level looks different: its steps shrink
//! (by half or more per iteration on the synthetic and Jordan Pond sets).

/// Iterations in a row that make a crawl.
pub(super) const CRAWL_RUN: usize = 3;

/// Whether the last [`CRAWL_RUN`] iterations of a level, `(relative decrease, step in level
/// pixels)` oldest first in `recent`, crawl: each decreased the objective by less than ten times
/// the tolerance `tol` (the coarse levels' one, also on the finest level: there the crawl buys
/// 1.5e-5 per iteration), and no step was shorter than 85 % of the one before (the steps do not
/// shrink: the level is not converging, only sliding). Where the crawl leads is no better
/// either: on the boat it drifts f away from the EXIF focal length (4369 px; lens-corrected
/// photos, k1 ≈ 0): 4412 px, k1 −0.011 when the crawls stop; 4503 px, k1 +0.003 after 30
/// iterations on each level.
pub(super) fn crawls(recent: &[(f64, f64)], tol: f64) -> bool {
    let Some(run) = recent.len().checked_sub(CRAWL_RUN).map(|s| &recent[s..]) else {
        return false;
    };
    run.iter().all(|&(rel, _)| rel < 10.0 * tol) && run.windows(2).all(|w| w[1].1 >= 0.85 * w[0].1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The boat's finest level (iterations 3–6, tolerance 1e-5): a crawl.
    #[test]
    fn same_short_steps_for_the_same_small_decrease_crawl() {
        let boat = [
            (1.5e-4, 0.2378),
            (4.0e-5, 0.1585),
            (2.2e-5, 0.1559),
            (1.9e-5, 0.1585),
        ];
        assert!(crawls(&boat, 1e-5));
        // Not before three such iterations in a row (the first one decreased by 1.5e-4).
        assert!(!crawls(&boat[..3], 1e-5));
    }

    /// Jordan Pond's level 1 (tolerance 1e-5): steps halve, the level converges by itself.
    #[test]
    fn shrinking_steps_do_not_crawl() {
        let jp = [(1.2e-3, 0.12), (1.5e-4, 0.066), (1.3e-5, 0.012)];
        assert!(!crawls(&jp, 1e-5));
        // Small decreases with steps that halve: converging, not crawling.
        let halving = [(5e-6, 0.08), (4e-6, 0.04), (3e-6, 0.02)];
        assert!(!crawls(&halving, 1e-5));
    }

    #[test]
    fn steady_steps_that_still_pay_do_not_crawl() {
        // The synthetic set's level 1: steady steps of ~1 px and 1e-3 of the objective each.
        let syn = [(7.9e-4, 0.97), (1.1e-3, 0.85), (9.9e-4, 0.84)];
        assert!(!crawls(&syn, 1e-5));
        assert!(!crawls(&[], 1e-5));
    }
}
