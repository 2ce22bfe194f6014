//! Starting cameras for the dense alignment: placement from the photos alone ([`auto`]), the
//! coarse pairwise search that widens the dense aligner's basin from a rough start ([`coarse`]),
//! and the local baseline the global method is measured against ([`local`]).

pub mod auto;
pub mod coarse;
pub mod local;
