//! Stage `histogram_splat`: the paper's 3D histogram of bead positions, by cloud-in-cell.
//! CPU twin of `shaders/histogram_splat.wgsl`.
//!
//! Each axis fraction is rounded to 1/[`SPLAT_AXIS`] and the 8 weights are integer products
//! that add up to exactly [`SPLAT_ONE`], so the histogram is an integer grid that sums to
//! `beads * SPLAT_ONE` and does not depend on the order beads are added in.

use glam::Vec3A;

use crate::sim::grid::{GridSpec, SPLAT_AXIS};

/// The 8 (cell, weight) pairs a bead at `p` adds, or None outside the grid.
#[inline]
pub fn splat_weights(grid: &GridSpec, p: Vec3A) -> Option<[(usize, u32); 8]> {
    let (c, f) = grid.locate(p)?;
    let q = (f * SPLAT_AXIS as f32)
        .as_uvec3()
        .min(glam::UVec3::splat(SPLAT_AXIS));
    let w = [
        [SPLAT_AXIS - q.x, q.x],
        [SPLAT_AXIS - q.y, q.y],
        [SPLAT_AXIS - q.z, q.z],
    ];
    let mut out = [(0usize, 0u32); 8];
    for (k, o) in out.iter_mut().enumerate() {
        let (dx, dy, dz) = (k & 1, (k >> 1) & 1, (k >> 2) & 1);
        *o = (
            grid.index(c[0] + dx as u32, c[1] + dy as u32, c[2] + dz as u32),
            w[0][dx] * w[1][dy] * w[2][dz],
        );
    }
    Some(out)
}

/// Adds every bead to `counts` (which [`super::histogram_clear`] sized and zeroed).
pub fn histogram_splat(grid: &GridSpec, pos: &[Vec3A], counts: &mut [u32]) {
    for &p in pos {
        if let Some(ws) = splat_weights(grid, p) {
            for (cell, w) in ws {
                counts[cell] = counts[cell].wrapping_add(w);
            }
        }
    }
}
