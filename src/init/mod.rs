pub mod coarse;
pub mod local;
