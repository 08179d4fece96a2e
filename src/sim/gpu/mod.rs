//! The GPU backend: the same model in WGSL compute shaders, one file per stage in
//! `shaders/`, each the twin of a CPU stage of the same name.
//!
//! State stays on the GPU between steps; a call to [`GpuSolver::run`] records all its
//! steps into one submission, and nothing is read back unless asked for. Histogram and grid
//! bounds use integer atomics, so the grid is the same in every run and, for the same
//! positions, bit-identical to the CPU's. GPU errors (validation, out of memory, a lost
//! device) come back as [`GpuError`] values, never as a panic in the step loop.

mod buffers;
pub mod layout;
mod pipelines;
mod readback;
pub mod stages;
mod step;

use std::sync::Arc;

use glam::Vec3A;

use super::Params;
use super::Simulation;
use super::integrators::IntegratorKind;
use super::terms::Terms;
use crate::model::grid::MAX_CELLS;
use buffers::{Buffers, liquid_words, sim_params};
use layout::{Clock, WORKGROUP};
use pipelines::Pipelines;

/// The GPU layer's types, also at their old paths here (the tests and the benchmarks name
/// them so).
pub use crate::gpu::{
    AdapterDesc, FORMAT, FormatNeed, GpuContext, GpuError, Needs, SHADOW_SIZE, adapter_rank,
};
use crate::gpu::{BodyGrid, GpuBody};
pub use stages::STAGES;

/// A body simulating on the GPU.
pub struct GpuSolver {
    ctx: Arc<GpuContext>,
    kind: IntegratorKind,
    beads: u32,
    width: u32,
    capacity: u32,
    params: Params,
    buffers: Buffers,
    bind_group: wgpu::BindGroup,
    pipelines: Pipelines,
    acc_valid: bool,
    /// Springs cut before the body came to the GPU.
    springs_cut_before: u64,
    /// Steps taken on the GPU.
    pub steps: u64,
    /// Seconds simulated on the GPU.
    pub time_s: f64,
}

impl GpuSolver {
    /// Whether the GPU has a twin of this integrator (the explicit ones but RK4).
    pub fn supports(kind: IntegratorKind) -> bool {
        matches!(
            kind,
            IntegratorKind::ExplicitEuler
                | IntegratorKind::SymplecticEuler
                | IntegratorKind::VelocityVerlet
        )
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// Uploads a CPU simulation (its state, springs, parameters and step count) to the GPU.
    pub fn new(ctx: Arc<GpuContext>, sim: &Simulation) -> Result<Self, GpuError> {
        let kind = sim.integrator();
        if !Self::supports(kind) {
            return Err(GpuError::Unsupported { integrator: kind });
        }
        // Every term the scene has runs here, from the term table, or the solver refuses.
        if let Some(t) = Terms::enabled(&sim.params)
            .iter()
            .find(|t| t.gpu().is_none())
        {
            return Err(GpuError::Stage {
                stage: "the term table".into(),
                problem: format!(
                    "the {} term has no GPU stage (run the scene with --backend cpu)",
                    t.name()
                ),
            });
        }
        ctx.require(&Needs::SOLVER)?;
        let beads = sim.beads() as u32;
        let width = sim.table().width as u32;
        // One thread per bead along x: the bead count is bounded by one dispatch.
        let groups = beads.div_ceil(WORKGROUP);
        let max_groups = ctx.limits.max_compute_workgroups_per_dimension;
        if groups > max_groups {
            return Err(ctx.missing(
                Needs::SOLVER.what,
                &format!(
                    "max_compute_workgroups_per_dimension >= {groups} for {beads} beads (it has {max_groups})"
                ),
            ));
        }
        // The grid may grow to four times the body's first grid (and at most to what one
        // dispatch covers); past that it shrinks around the middle, like the CPU's at
        // MAX_CELLS. A run that stays within it has the CPU's grid exactly.
        let first = sim.histogram_grid_for(&sim.state.pos);
        let max_dispatch = ctx.limits.max_compute_workgroups_per_dimension.min(65_535) as usize
            * WORKGROUP as usize;
        let capacity = (first.cells() * 4).clamp(1 << 16, MAX_CELLS.min(max_dispatch)) as u32;
        let limit = ctx.limits.max_storage_buffer_binding_size;
        for (what, bytes) in [
            ("neighbour table", sim.table().partner.len() as u64 * 4),
            ("positions", beads as u64 * 16),
            // The gradient, then the cells' flow (the liquid viscosity's).
            ("gradient grid", capacity as u64 * 32),
            // The counts, then four words of momentum per cell.
            ("histogram", capacity as u64 * 20),
            ("liquid pairs", liquid_words(beads) * 4),
        ] {
            if bytes > limit {
                return Err(GpuError::TooLarge {
                    what,
                    needed: bytes,
                    limit,
                });
            }
        }
        let (buffers, bind_group, pipelines) = ctx.scoped("setting up the solver", || {
            let buffers = Buffers::new(&ctx.device, sim, beads, width, capacity);
            let (layout, bind_group) = buffers.bind_group(&ctx.device)?;
            let pipelines = Pipelines::new(&ctx.device, &layout)?;
            Ok::<_, GpuError>((buffers, bind_group, pipelines))
        })??;
        Ok(Self {
            ctx,
            kind,
            beads,
            width,
            capacity,
            params: sim.params,
            buffers,
            bind_group,
            pipelines,
            acc_valid: false,
            springs_cut_before: sim.springs_cut,
            steps: sim.steps,
            time_s: sim.time_s,
        })
    }

    /// Cells the GPU grid may hold.
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    pub fn beads(&self) -> u32 {
        self.beads
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn adapter(&self) -> &AdapterDesc {
        &self.ctx.adapter
    }

    pub fn integrator(&self) -> IntegratorKind {
        self.kind
    }

    /// Replaces the parameters (the sphere keeps the position it has on the GPU). Like the
    /// CPU twin, a change of the sphere alone keeps Verlet's start-of-step acceleration.
    pub fn set_params(&mut self, p: &Params) {
        let forces_changed = Params {
            sphere: None,
            ..self.params
        } != Params { sphere: None, ..*p };
        self.params = *p;
        let gp = sim_params(p, self.beads, self.width, self.capacity);
        self.ctx
            .queue
            .write_buffer(&self.buffers.params, 0, bytemuck::bytes_of(&gp));
        if forces_changed {
            self.acc_valid = false;
        }
    }

    /// Moves the sphere (its centre lives in the GPU's clock).
    pub fn set_sphere_center(&mut self, center: Vec3A) {
        let offset = std::mem::offset_of!(Clock, sphere_center) as u64;
        self.ctx.queue.write_buffer(
            &self.buffers.clock,
            offset,
            bytemuck::bytes_of(&center.extend(0.0).to_array()),
        );
    }
}

impl GpuBody for GpuSolver {
    fn beads(&self) -> u32 {
        self.beads
    }

    fn capacity(&self) -> u32 {
        self.capacity
    }

    fn params(&self) -> &Params {
        &self.params
    }

    fn params_now(&self) -> Result<Params, GpuError> {
        let clock = self.download_clock()?;
        let mut params = self.params;
        if let Some(s) = &mut params.sphere {
            s.center_m = Vec3A::from_slice(&clock.sphere_center[..3]);
        }
        Ok(params)
    }

    /// The buffers the renderer reads when the GPU simulates: parameters, grid, positions,
    /// materials.
    fn render_inputs(&self) -> [&wgpu::Buffer; 4] {
        [
            &self.buffers.params,
            &self.buffers.grid,
            &self.buffers.pos,
            &self.buffers.material,
        ]
    }

    fn grid(&self) -> Result<BodyGrid, GpuError> {
        let g = self.refresh_grid()?;
        Ok(BodyGrid {
            origin: [g.origin[0], g.origin[1], g.origin[2]],
            dims: [g.dims[0], g.dims[1], g.dims[2]],
            cells: g.dims[3],
        })
    }
}
