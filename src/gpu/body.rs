//! What the renderer reads of a body whose state lives on the GPU: the solver's buffers and
//! counts, behind a trait that the GPU solver (`sim::gpu::GpuSolver`) implements, so that
//! the renderer draws it without naming the solver.

use crate::model::Params;

use super::GpuError;

/// The grid a [`GpuBody`] computed for its current positions: its origin (m), its cells
/// along x, y and z, and its cells in all (the solver's `Grid` of `shaders/common.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyGrid {
    pub origin: [f32; 3],
    pub dims: [u32; 3],
    pub cells: u32,
}

/// A body simulating on the GPU, as the GPU-made volume (`render::gpu_volume`) reads it.
pub trait GpuBody {
    /// Beads of the body.
    fn beads(&self) -> u32;

    /// Cells the GPU grid may hold.
    fn capacity(&self) -> u32;

    /// The parameters the body was last given (the sphere where it was then).
    fn params(&self) -> &Params;

    /// The parameters with the sphere where the GPU has moved it (reads the clock back).
    fn params_now(&self) -> Result<Params, GpuError>;

    /// The buffers the renderer reads: parameters (`SimParams`), grid (`Grid`), positions
    /// (`vec4<f32>` each) and materials (`u32` each), in the layout of `shaders/common.wgsl`.
    fn render_inputs(&self) -> [&wgpu::Buffer; 4];

    /// Computes the grid of the current positions on the GPU and reads it back.
    fn grid(&self) -> Result<BodyGrid, GpuError>;
}
