pub mod adjacency;
pub mod grid;
pub mod loops;
