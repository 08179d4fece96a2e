//! Stage `histogram_gradient`: central differences of the histogram, in beads per cell per m.
//! CPU twin of `shaders/histogram_gradient.wgsl`.

use glam::Vec3A;
use rayon::prelude::*;

use crate::sim::grid::{GridSpec, SPLAT_ONE};

/// Writes ∇ρ at every cell centre; cells outside the grid count as empty.
pub fn histogram_gradient(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>) {
    gradient.clear();
    gradient.resize(grid.cells(), Vec3A::ZERO);
    let [nx, ny, nz] = grid.dims.map(|d| d as usize);
    // Integer differences first, so the result is exact before the one scaling.
    let scale = 1.0 / (SPLAT_ONE as f32 * 2.0 * grid.cell_m);
    let at = |x: usize, y: usize, z: usize| counts[(z * ny + y) * nx + x] as i64;
    gradient
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(z, slab)| {
            for y in 0..ny {
                for x in 0..nx {
                    let dx = if x + 1 < nx { at(x + 1, y, z) } else { 0 }
                        - if x > 0 { at(x - 1, y, z) } else { 0 };
                    let dy = if y + 1 < ny { at(x, y + 1, z) } else { 0 }
                        - if y > 0 { at(x, y - 1, z) } else { 0 };
                    let dz = if z + 1 < nz { at(x, y, z + 1) } else { 0 }
                        - if z > 0 { at(x, y, z - 1) } else { 0 };
                    slab[y * nx + x] = Vec3A::new(dx as f32, dy as f32, dz as f32) * scale;
                }
            }
        });
}
