pub mod adjacency;
pub mod loops;
