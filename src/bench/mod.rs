//! Benchmarks that write CSV and charts (never timed assertions in tests).

pub mod accuracy;
pub mod charts;
pub mod raw_body;
pub mod speed;
pub mod stability;

use std::path::Path;

/// Writes `lines` (a header first) to `dir/name` through a temporary file renamed when
/// complete, so a reader never sees half a file.
pub fn write_atomic(
    dir: &Path,
    name: &str,
    lines: &[String],
) -> anyhow::Result<std::path::PathBuf> {
    Ok(crate::output::write_lines(dir, name, lines)?)
}
