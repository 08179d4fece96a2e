//! Stage `histogram_clear`: zero the counts of the grid the next splat fills.
//! CPU twin of `shaders/histogram_clear.wgsl`.

use crate::model::grid::GridSpec;

/// Resizes `counts` to the grid and zeroes it. The buffer only grows, so a running
/// simulation stops allocating once its grid has reached its largest size.
pub fn histogram_clear(grid: &GridSpec, counts: &mut Vec<u32>) {
    counts.clear();
    counts.resize(grid.cells(), 0);
}
