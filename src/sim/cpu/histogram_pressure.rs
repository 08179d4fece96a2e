//! The pressure force that replaces collision detection (Tamura et al. 2006): beads are
//! pushed down the gradient of the histogram, sampled trilinearly at the bead.
//! Evaluated inside the `springs` stage (`shaders/springs.wgsl`).

use glam::Vec3A;

use crate::sim::grid::GridSpec;

/// -k_p ∇ρ at `p`; zero outside the grid.
#[inline]
pub fn pressure_force(grid: &GridSpec, gradient: &[Vec3A], pressure_n_m: f32, p: Vec3A) -> Vec3A {
    let Some((c, f)) = grid.locate(p) else {
        return Vec3A::ZERO;
    };
    let i000 = grid.index(c[0], c[1], c[2]);
    let sx = 1;
    let sy = grid.dims[0] as usize;
    let sz = sy * grid.dims[1] as usize;
    let g = |o: usize| gradient[i000 + o];
    let x00 = g(0).lerp(g(sx), f.x);
    let x10 = g(sy).lerp(g(sy + sx), f.x);
    let x01 = g(sz).lerp(g(sz + sx), f.x);
    let x11 = g(sz + sy).lerp(g(sz + sy + sx), f.x);
    let y0 = x00.lerp(x10, f.y);
    let y1 = x01.lerp(x11, f.y);
    y0.lerp(y1, f.z) * -pressure_n_m
}
