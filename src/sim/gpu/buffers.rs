//! The solver's buffers on the GPU: one body's state, springs, grids and parameters, and
//! the GPU form of the parameters ([`sim_params`]).

use glam::Vec3A;
use wgpu::util::DeviceExt as _;

use super::layout::{
    Clock, FLAG_CUTTING, FLAG_FLOOR, FLAG_PAIRS, FLAG_PRESSURE, FLAG_SPHERE, FLAG_VISCOSITY, Grid,
    Pair, SimParams,
};
use super::stages::STAGES;
use crate::gpu::{GpuError, Stage};
use crate::model::MAX_MATERIALS;
use crate::model::grid::SPLAT_ONE;
use crate::sim::{Coefficients, Params, Simulation};

/// Buffers of one body on the GPU.
pub(super) struct Buffers {
    pub(super) params: wgpu::Buffer,
    pub(super) clock: wgpu::Buffer,
    pub(super) grid: wgpu::Buffer,
    pub(super) bounds: wgpu::Buffer,
    pub(super) pos: wgpu::Buffer,
    pub(super) vel: wgpu::Buffer,
    pub(super) vel_est: wgpu::Buffer,
    pub(super) acc: wgpu::Buffer,
    pub(super) partner: wgpu::Buffer,
    pub(super) rest: wgpu::Buffer,
    pub(super) material: wgpu::Buffer,
    pub(super) counts: wgpu::Buffer,
    pub(super) gradient: wgpu::Buffer,
    pub(super) liquid: wgpu::Buffer,
}

/// The GPU form of the parameters.
pub(super) fn sim_params(p: &Params, beads: u32, width: u32, capacity: u32) -> SimParams {
    let coef = Coefficients::new(p);
    let mut pairs = [Pair::default(); 16];
    for a in 0..MAX_MATERIALS {
        for b in 0..MAX_MATERIALS {
            let c = coef.pair[a][b];
            pairs[a * 4 + b] = Pair {
                stiffness: c.stiffness,
                damping: c.damping,
                strain_threshold: c.strain_threshold,
                _pad: 0.0,
            };
        }
    }
    let mut flags = 0;
    if p.cutting {
        flags |= FLAG_CUTTING;
    }
    if p.sphere.is_some() {
        flags |= FLAG_SPHERE;
    }
    if p.floor.is_some() {
        flags |= FLAG_FLOOR;
    }
    if p.pressure_n_m > 0.0 {
        flags |= FLAG_PRESSURE;
    }
    if p.has_viscosity() {
        flags |= FLAG_VISCOSITY;
    }
    if p.has_liquid_pairs() {
        flags |= FLAG_PAIRS;
    }
    let liquid = crate::sim::cpu::liquid_pairs::PairConstants::new(p);
    let sphere = p.sphere.unwrap_or(crate::sim::SphereObstacle {
        center_m: Vec3A::ZERO,
        radius_m: 0.0,
        velocity_m_per_s: Vec3A::ZERO,
    });
    let floor = p.floor.unwrap_or(crate::sim::FloorObstacle {
        height_m: 0.0,
        friction: 0.0,
    });
    SimParams {
        gravity: p.gravity_m_s2.extend(0.0).to_array(),
        sphere_velocity: sphere.velocity_m_per_s.extend(sphere.radius_m).to_array(),
        beads,
        width,
        capacity,
        flags,
        dt: p.dt_s,
        pressure: p.pressure_n_m,
        drag: p.drag_n_s_per_m,
        cell: p.cell_m,
        inv_cell: 1.0 / p.cell_m,
        floor_height: floor.height_m,
        floor_friction: floor.friction,
        melt_threshold: crate::sim::cpu::springs::melt_cut_threshold(p),
        max_cells: capacity,
        gradient_scale: 1.0 / (SPLAT_ONE as f32 * 2.0 * p.cell_m),
        rest_density: p.rest_density,
        half_inv_cell: 1.0 / (2.0 * p.cell_m),
        mass: coef.mass,
        inv_mass: coef.inv_mass,
        viscosity: coef.viscosity,
        viscosity_weight: coef.viscosity_weight,
        liquid_pressure: liquid.pressure,
        liquid_near: liquid.near,
        liquid_rest: liquid.rest,
        liquid_h: liquid.h,
        liquid_inv_h: 1.0 / liquid.h,
        liquid_mask: crate::sim::cpu::liquid_pairs::table_mask(beads as usize),
        liquid_pad: 0,
        pairs,
    }
}

/// The pair stage's buffer for `beads` beads, in u32 words: the hash table's starts and
/// cursors, the sorted order, then four words of cell, two of densities and four of force
/// per bead (the offsets of `liquid_*_at` in shaders/common.wgsl).
pub(super) fn liquid_words(beads: u32) -> u64 {
    let b = crate::sim::cpu::liquid_pairs::table_mask(beads as usize) as u64 + 1;
    let cells = (2 * b + 1 + beads as u64).next_multiple_of(4);
    cells + 10 * beads as u64
}

fn vec4s(v: &[Vec3A]) -> Vec<[f32; 4]> {
    v.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect()
}

impl Buffers {
    /// The buffers of `sim` on the device, for a grid of `capacity` cells.
    pub(super) fn new(
        d: &wgpu::Device,
        sim: &Simulation,
        beads: u32,
        width: u32,
        capacity: u32,
    ) -> Self {
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage: storage,
                mapped_at_creation: false,
            })
        };
        let p = sim_params(&sim.params, beads, width, capacity);
        let clock = Clock {
            step_lo: sim.steps as u32,
            step_hi: (sim.steps >> 32) as u32,
            springs_cut: 0,
            cuts_this_step: 0,
            sphere_center: sim
                .params
                .sphere
                .map_or(Vec3A::ZERO, |s| s.center_m)
                .extend(0.0)
                .to_array(),
        };
        let material: Vec<u32> = sim.material.iter().map(|&m| m as u32).collect();
        Buffers {
            params: init(
                "params",
                bytemuck::bytes_of(&p),
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            ),
            clock: init("clock", bytemuck::bytes_of(&clock), storage),
            grid: zeroed("grid", std::mem::size_of::<Grid>() as u64),
            bounds: zeroed("bounds", 32),
            pos: init(
                "positions",
                bytemuck::cast_slice(&vec4s(&sim.state.pos)),
                storage,
            ),
            vel: init(
                "velocities",
                bytemuck::cast_slice(&vec4s(&sim.state.vel)),
                storage,
            ),
            vel_est: zeroed("estimated velocities", beads as u64 * 16),
            acc: zeroed("accelerations", beads as u64 * 16),
            partner: init(
                "partners",
                bytemuck::cast_slice(&sim.table().partner),
                storage,
            ),
            rest: init(
                "rest lengths",
                bytemuck::cast_slice(&sim.table().rest_m),
                storage,
            ),
            material: init("materials", bytemuck::cast_slice(&material), storage),
            counts: zeroed("histogram", capacity as u64 * 20),
            gradient: zeroed("gradient", capacity as u64 * 32),
            liquid: zeroed("liquid pairs", liquid_words(beads) * 4),
        }
    }

    /// The one bind group layout every stage shares, and its bind group of these buffers.
    pub(super) fn bind_group(
        &self,
        d: &wgpu::Device,
    ) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup), GpuError> {
        // Every stage shares one layout and one bind group.
        let table = Stage::find(STAGES, "springs")?;
        let layout = table.bind_group_layout(d, 0, false)?;
        let b = self;
        let resources = [
            ("params", b.params.as_entire_binding()),
            ("clock", b.clock.as_entire_binding()),
            ("grid", b.grid.as_entire_binding()),
            ("bounds", b.bounds.as_entire_binding()),
            ("pos", b.pos.as_entire_binding()),
            ("vel", b.vel.as_entire_binding()),
            ("vel_est", b.vel_est.as_entire_binding()),
            ("acc", b.acc.as_entire_binding()),
            ("partner", b.partner.as_entire_binding()),
            ("rest", b.rest.as_entire_binding()),
            ("material", b.material.as_entire_binding()),
            ("counts", b.counts.as_entire_binding()),
            ("gradient", b.gradient.as_entire_binding()),
            ("liquid", b.liquid.as_entire_binding()),
        ];
        let bind_group = table.bind_group(d, 0, false, &layout, &resources)?;
        Ok((layout, bind_group))
    }
}
