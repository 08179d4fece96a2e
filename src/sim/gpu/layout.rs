//! One `#[repr(C)]` struct per WGSL struct of `shaders/common.wgsl`; keep in sync with it.
//! `tests/shaders.rs` checks their sizes and field offsets against naga's layout.

use bytemuck::{Pod, Zeroable};

/// Keep in sync with `Pair` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Pair {
    pub stiffness: f32,
    pub damping: f32,
    pub strain_threshold: f32,
    pub _pad: f32,
}

/// Keep in sync with `SimParams` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct SimParams {
    pub gravity: [f32; 4],
    pub sphere_velocity: [f32; 4],
    pub beads: u32,
    pub width: u32,
    pub capacity: u32,
    pub flags: u32,
    pub dt: f32,
    pub pressure: f32,
    pub drag: f32,
    pub cell: f32,
    pub inv_cell: f32,
    pub floor_height: f32,
    pub floor_friction: f32,
    pub melt_threshold: u32,
    pub max_cells: u32,
    pub gradient_scale: f32,
    /// The state equation's rest density, beads per cell (0: the paper's ∇ρ).
    pub rest_density: f32,
    /// 1 / (2 cell), for the state equation's differences.
    pub half_inv_cell: f32,
    pub mass: [f32; 4],
    pub inv_mass: [f32; 4],
    /// Each material's liquid viscosity and its momentum splat weight (`Coefficients`).
    pub viscosity: [f32; 4],
    pub viscosity_weight: [u32; 4],
    /// The liquid's pair pressure per material: k, kⁿ, ρ₀ (`sim::cpu::liquid_pairs`).
    pub liquid_pressure: [f32; 4],
    pub liquid_near: [f32; 4],
    pub liquid_rest: [f32; 4],
    /// The pair kernel's reach h, m, and 1/h.
    pub liquid_h: f32,
    pub liquid_inv_h: f32,
    /// The pair stage's hash table has `liquid_mask` + 1 buckets.
    pub liquid_mask: u32,
    pub liquid_pad: u32,
    pub pairs: [Pair; 16],
}

/// Keep in sync with `Clock` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Clock {
    pub step_lo: u32,
    pub step_hi: u32,
    pub springs_cut: u32,
    pub cuts_this_step: u32,
    pub sphere_center: [f32; 4],
}

/// Keep in sync with `Grid` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Grid {
    pub origin: [f32; 4],
    pub dims: [u32; 4],
    pub first: [i32; 4],
}

pub const FLAG_CUTTING: u32 = 1;
pub const FLAG_SPHERE: u32 = 2;
pub const FLAG_FLOOR: u32 = 4;
pub const FLAG_PRESSURE: u32 = 8;
/// The liquid viscosity is on: the momentum splat and the cells' flow run, and the springs
/// stage adds the viscous force.
pub const FLAG_VISCOSITY: u32 = 16;
/// The liquid's pair pressure is on: stage liquid_pairs runs before each force evaluation.
pub const FLAG_PAIRS: u32 = 32;

/// Threads per workgroup of the per-bead and per-cell stages (WORKGROUP in common.wgsl).
pub const WORKGROUP: u32 = 64;
