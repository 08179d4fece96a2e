//! Stage `histogram_gradient`: central differences of the histogram, in beads per cell per m.
//! CPU twin of `shaders/histogram_gradient.wgsl`.

use glam::Vec3A;
use rayon::prelude::*;

use crate::sim::grid::{GridSpec, SPLAT_ONE};

/// Writes ∇ρ at every interior cell centre (the border layer stays zero: no bead samples it,
/// see [`GridSpec::locate`]).
pub fn histogram_gradient(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>) {
    // Small grids are faster on one thread than split (the bunny's 20k beads make 16.6k
    // cells, which two threads already share with gain).
    gradient_into(grid, counts, gradient, grid.cells() >= 1 << 13);
}

/// [`histogram_gradient`] on the calling thread alone (for work that runs beside other
/// work).
pub fn histogram_gradient_serial(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>) {
    gradient_into(grid, counts, gradient, false);
}

fn gradient_into(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>, parallel: bool) {
    gradient.clear();
    gradient.resize(grid.cells(), Vec3A::ZERO);
    let [nx, ny, nz] = grid.dims.map(|d| d as usize);
    let [_, sy, sz] = grid.strides();
    if nx < 3 || ny < 3 || nz < 3 {
        return;
    }
    // Integer differences first, so the result is exact before the one scaling.
    let scale = 1.0 / (SPLAT_ONE as f32 * 2.0 * grid.cell_m);
    let slab = |z: usize, out: &mut [Vec3A]| {
        for y in 1..ny - 1 {
            let row = z * sz + y * sy;
            for x in 1..nx - 1 {
                let i = row + x;
                let d = |a: usize, b: usize| counts[a] as i64 - counts[b] as i64;
                out[y * sy + x] = Vec3A::new(
                    d(i + 1, i - 1) as f32,
                    d(i + sy, i - sy) as f32,
                    d(i + sz, i - sz) as f32,
                ) * scale;
            }
        }
    };
    if !parallel {
        for (z, out) in gradient.chunks_mut(sz).enumerate().take(nz - 1).skip(1) {
            slab(z, out);
        }
    } else {
        gradient
            .par_chunks_mut(sz)
            .enumerate()
            .take(nz - 1)
            .skip(1)
            .for_each(|(z, out)| slab(z, out));
    }
}
