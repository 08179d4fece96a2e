//! Benchmarks that write CSV and charts (never timed assertions in tests).

pub mod accuracy;
pub mod charts;
pub mod convergence;
pub mod events;
pub mod raw_body;
pub mod rheology;
pub mod speed;
pub mod stability;
