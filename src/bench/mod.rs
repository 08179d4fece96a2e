//! Benchmarks that write CSV and charts (never timed assertions in tests).

pub mod accuracy;
pub mod charts;
pub mod raw_body;
pub mod speed;
pub mod stability;

use std::io::Write as _;
use std::path::Path;

use anyhow::Context as _;

/// Writes `lines` (a header first) to `dir/name` through a temporary file renamed when
/// complete, so a reader never sees half a file.
pub fn write_atomic(
    dir: &Path,
    name: &str,
    lines: &[String],
) -> anyhow::Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?,
    );
    for l in lines {
        writeln!(f, "{l}")?;
    }
    f.into_inner()?.sync_all()?;
    std::fs::rename(&tmp, &path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}
