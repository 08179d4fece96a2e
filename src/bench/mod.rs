//! Benchmarks that write CSV (never timed assertions in tests).

pub mod speed;
