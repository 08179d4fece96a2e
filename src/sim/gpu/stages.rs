//! The solver's GPU stages, declared once: each WGSL file of `shaders/` with its entry
//! points, on the one bind group they share ([`SOLVER_BINDINGS`]), and the Rust mirrors of
//! `shaders/common.wgsl`'s structs. The machinery ([`Stage`], [`Binding`], [`Mirror`]) is
//! [`crate::gpu::stages`]'s; `tests/shaders.rs` checks the WGSL against these tables.

use std::mem::{offset_of, size_of};

use super::layout::{Clock, Grid, Pair, SimParams, WORKGROUP};
use crate::gpu::Needs;
use crate::gpu::stages::BindingKind::{
    StorageRead as Read, StorageReadWrite as ReadWrite, Uniform,
};
use crate::gpu::stages::{Binding, Entry, Mirror, Stage, VEC4, mirror, storage_buffers};

pub const PAIR: Mirror = mirror!("Pair", Pair, [stiffness, damping, strain_threshold, _pad]);
pub const SIM_PARAMS: Mirror = mirror!(
    "SimParams",
    SimParams,
    [
        gravity,
        sphere_velocity,
        beads,
        width,
        capacity,
        flags,
        dt,
        pressure,
        drag,
        cell,
        inv_cell,
        floor_height,
        floor_friction,
        melt_threshold,
        max_cells,
        gradient_scale,
        rest_density,
        half_inv_cell,
        mass,
        inv_mass,
        viscosity,
        viscosity_weight,
        liquid_pressure,
        liquid_near,
        liquid_rest,
        liquid_h,
        liquid_inv_h,
        liquid_mask,
        liquid_pad,
        pairs,
    ]
);
pub const CLOCK: Mirror = mirror!(
    "Clock",
    Clock,
    [step_lo, step_hi, springs_cut, cuts_this_step, sphere_center]
);
pub const GRID: Mirror = mirror!("Grid", Grid, [origin, dims, first]);
/// Every struct of `shaders/common.wgsl` and its Rust mirror in [`super::layout`].
pub const MIRRORS: &[&Mirror] = &[&PAIR, &SIM_PARAMS, &CLOCK, &GRID];

const _: () =
    assert!(offset_of!(SimParams, pairs) + size_of::<[Pair; 16]>() == size_of::<SimParams>());

const C: wgpu::ShaderStages = wgpu::ShaderStages::COMPUTE;

/// The one bind group every solver stage shares (each declares the bindings it uses).
pub const SOLVER_BINDINGS: &[Binding] = &[
    Binding::new("params", 0, Uniform, C).mirrors(&SIM_PARAMS),
    Binding::new("clock", 1, ReadWrite, C).mirrors(&CLOCK),
    Binding::new("grid", 2, ReadWrite, C).mirrors(&GRID),
    // Atomic bounds of the positions, in grid units.
    Binding::new("bounds", 3, ReadWrite, C),
    Binding::new("pos", 4, ReadWrite, C).mirrors(&VEC4),
    Binding::new("vel", 5, ReadWrite, C).mirrors(&VEC4),
    Binding::new("vel_est", 6, ReadWrite, C).mirrors(&VEC4),
    Binding::new("acc", 7, ReadWrite, C).mirrors(&VEC4),
    Binding::new("partner", 8, ReadWrite, C),
    Binding::new("rest", 9, Read, C),
    Binding::new("material", 10, Read, C),
    Binding::new("counts", 11, ReadWrite, C),
    Binding::new("gradient", 12, ReadWrite, C).mirrors(&VEC4),
    // The liquid pair stage's buckets, order, cells, densities and forces (u32 words).
    Binding::new("liquid", 13, ReadWrite, C),
];

// The adapter checks of the solver (in the layer below it) name these counts.
const _: () = assert!(storage_buffers(SOLVER_BINDINGS) == Needs::SOLVER.storage_buffers);
const _: () = assert!(WORKGROUP == Needs::SOLVER.workgroup);

/// A solver stage: `shaders/<name>.wgsl` after common.wgsl, on [`SOLVER_BINDINGS`].
macro_rules! solver {
    ($name:literal, [$($entry:literal),* $(,)?]) => {
        Stage {
            name: $name,
            file: concat!($name, ".wgsl"),
            source: include_str!(concat!("../../../shaders/", $name, ".wgsl")),
            common: true,
            entries: &[$(Entry::new($entry)),*],
            groups: &[SOLVER_BINDINGS],
            shared_layout: true,
        }
    };
}

/// Every compute stage of the solver (a file `shaders/<name>.wgsl` each).
pub const STAGES: &[Stage] = &[
    solver!("grid", ["bounds_reset", "bounds_beads", "grid_finish"]),
    solver!("histogram_clear", ["histogram_clear"]),
    solver!(
        "histogram_splat",
        [
            "histogram_splat",
            "momentum_splat",
            "momentum_splat_estimated"
        ]
    ),
    solver!("histogram_gradient", ["histogram_gradient", "cell_flow"]),
    solver!(
        "springs",
        ["cut", "forces", "forces_estimated", "forces_if_cut"]
    ),
    solver!(
        "liquid_pairs",
        [
            "pair_clear",
            "pair_count",
            "pair_scan",
            "pair_scatter",
            "pair_sort",
            "pair_density",
            "pair_force"
        ]
    ),
    solver!("explicit_euler", ["explicit_euler"]),
    solver!("symplectic_euler", ["symplectic_euler"]),
    solver!("velocity_verlet", ["kick_drift", "kick"]),
    solver!("obstacles", ["obstacles", "advance"]),
];
