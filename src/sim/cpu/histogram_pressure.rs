//! The pressure force that replaces collision detection (Tamura et al. 2006): beads are
//! pushed down the gradient of the histogram (or of the liquid's state equation, see
//! `histogram_gradient`), sampled trilinearly at the bead with the weights its splat used;
//! and the liquid viscosity, which pulls a bead toward its cells' mean velocity.
//! Evaluated inside the `springs` stage (`shaders/springs.wgsl`).

use glam::Vec3A;

use crate::model::grid::GridSpec;

/// -k_p ∇ρ at `p`; zero outside the grid.
#[inline(always)]
pub fn pressure_force(grid: &GridSpec, gradient: &[Vec3A], pressure_n_m: f32, p: Vec3A) -> Vec3A {
    let Some((base, _, f)) = grid.locate(p) else {
        return Vec3A::ZERO;
    };
    pressure_at(grid, gradient, pressure_n_m, base, f)
}

/// -k_p ∇ρ at a bead that [`GridSpec::locate`] put at cell `base` with offsets `f` (cells).
#[inline(always)]
pub fn pressure_at(
    grid: &GridSpec,
    gradient: &[Vec3A],
    pressure_n_m: f32,
    base: usize,
    f: Vec3A,
) -> Vec3A {
    trilinear(grid, gradient, base, f) * -pressure_n_m
}

/// The viscous force on a bead of velocity `v` and viscosity `mu` that
/// [`GridSpec::locate`] put at cell `base` with offsets `f`: mu (ū - v), ū the cells' mean
/// velocity (`flow`) at the bead.
#[inline(always)]
pub fn viscous_at(
    grid: &GridSpec,
    flow: &[Vec3A],
    mu: f32,
    base: usize,
    f: Vec3A,
    v: Vec3A,
) -> Vec3A {
    (trilinear(grid, flow, base, f) - v) * mu
}

/// The field's trilinear sample at offsets `f` (cells) past cell `base`.
#[inline(always)]
fn trilinear(grid: &GridSpec, field: &[Vec3A], base: usize, f: Vec3A) -> Vec3A {
    let o = grid.corner_offsets();
    let g = |k: usize| field[base + o[k]];
    let x00 = g(0).lerp(g(1), f.x);
    let x10 = g(2).lerp(g(3), f.x);
    let x01 = g(4).lerp(g(5), f.x);
    let x11 = g(6).lerp(g(7), f.x);
    let y0 = x00.lerp(x10, f.y);
    let y1 = x01.lerp(x11, f.y);
    y0.lerp(y1, f.z)
}
