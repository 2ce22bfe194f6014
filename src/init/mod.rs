//! Starting cameras for the dense alignment: the coarse pairwise search that widens its basin
//! ([`coarse`]), and the local baseline the global method is measured against ([`local`]).

pub mod coarse;
pub mod local;
