//! Which photos overlap: capture grids ([`Grid`]), pairs from the view overlap, connectivity, and
//! the cycles of the pair graph with their loop closure.

pub(crate) mod adjacency;
pub(crate) mod grid;
pub(crate) mod loops;

pub use adjacency::{
    check_connected, components, from_view_overlap, from_view_overlap_sized, overlap_fraction,
    validate_pairs,
};
pub use grid::{Grid, GridRow};
pub use loops::{
    bfs_tree, fundamental_cycles, loop_closures, relative_from_absolute, summary, LoopClosure,
};
