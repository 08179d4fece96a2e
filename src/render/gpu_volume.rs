//! The density volume made on the GPU when the GPU simulates: the GPU backend's positions
//! and grid go straight into the renderer's 3D texture, with no positions read back
//! (`shaders/render/render_volume.wgsl`). Only the grid (48 bytes) comes back, to size the
//! texture and the dispatch. The solver is a [`GpuBody`] here: its buffers and counts.

use glam::Vec3;

use super::VolumeRenderer;
use super::stages::STAGES;
use super::volume::{RANGE, SOLID_LEVEL};
use crate::gpu::stages::{Mirror, Stage, mirror, pipeline_layout};
use crate::gpu::{GpuBody, GpuContext, GpuError, Needs};

/// Keep in sync with `VolumeUniforms` in shaders/render/render_volume.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct VolumeUniforms {
    full: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

pub(super) const VOLUME_UNIFORMS: Mirror = mirror!(
    "VolumeUniforms",
    VolumeUniforms,
    [full, _pad0, _pad1, _pad2]
);

pub struct GpuVolume {
    layout: wgpu::BindGroupLayout,
    /// The texels go through a buffer copied into the texture ([`super::staged_3d_writes`]).
    staged: bool,
    clear: wgpu::ComputePipeline,
    splat: wgpu::ComputePipeline,
    write: wgpu::ComputePipeline,
    accum: wgpu::Buffer,
    uniforms: wgpu::Buffer,
}

impl GpuVolume {
    pub fn new(ctx: &GpuContext, solver: &dyn GpuBody) -> Result<Self, GpuError> {
        ctx.require(&Needs::GPU_VOLUME)?;
        let d = &ctx.device;
        let staged = super::staged_3d_writes(ctx);
        ctx.scoped("creating the GPU volume", || {
            let stage = Stage::find(STAGES, "render_volume")?;
            let layout = stage.bind_group_layout(d, 0, staged)?;
            let module = stage.module(d);
            let pl = pipeline_layout(d, "render volume", &[&layout]);
            let pipe = |entry: &str| stage.compute_pipeline(d, &pl, &module, entry, staged);
            let accum = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render volume accumulator"),
                size: solver.capacity() as u64 * 8,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            });
            let uniforms = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render volume uniforms"),
                size: std::mem::size_of::<VolumeUniforms>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            Ok(Self {
                clear: pipe("volume_clear")?,
                splat: pipe("volume_splat")?,
                write: pipe(if staged {
                    "volume_write_staged"
                } else {
                    "volume_write"
                })?,
                layout,
                staged,
                accum,
                uniforms,
            })
        })?
    }

    /// Makes the renderer's volume from the solver's current state, on the GPU, on the
    /// solver's grid; `spacing_m` is the body's bead spacing (for the rest density).
    pub fn build(
        &self,
        ctx: &GpuContext,
        solver: &dyn GpuBody,
        renderer: &mut VolumeRenderer,
        spacing_m: f32,
    ) -> Result<(), GpuError> {
        let grid = solver.grid()?;
        let dims = grid.dims;
        let cell = solver.params().cell_m;
        let origin = Vec3::from(grid.origin);
        let box_max = origin + Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * cell;
        let Some(target) = renderer.gpu_volume_target(ctx, dims, origin, box_max, SOLID_LEVEL)?
        else {
            return Ok(());
        };
        let beads_per_cell = (cell / spacing_m.max(1e-9)).powi(3);
        let u = VolumeUniforms {
            full: RANGE * beads_per_cell,
            _pad0: 0.0,
            _pad1: 0.0,
            _pad2: 0.0,
        };
        ctx.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));
        let [params, grid_buf, pos, material] = solver.render_inputs();
        let staged = self
            .staged
            .then(|| super::staged_buffer(ctx, "staged GPU volume", dims))
            .transpose()?;
        ctx.scoped("making the GPU volume", || {
            let out = match &staged {
                Some(buffer) => ("staged", buffer.as_entire_binding()),
                None => ("volume", wgpu::BindingResource::TextureView(&target.view)),
            };
            let bind = Stage::find(STAGES, "render_volume")?.bind_group(
                &ctx.device,
                0,
                self.staged,
                &self.layout,
                &[
                    ("params", params.as_entire_binding()),
                    ("grid", grid_buf.as_entire_binding()),
                    ("pos", pos.as_entire_binding()),
                    ("material", material.as_entire_binding()),
                    ("accum", self.accum.as_entire_binding()),
                    out,
                    ("vol", self.uniforms.as_entire_binding()),
                ],
            )?;
            let mut enc = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, &bind, &[]);
                pass.set_pipeline(&self.clear);
                pass.dispatch_workgroups((2 * grid.cells).div_ceil(64).max(1), 1, 1);
                pass.set_pipeline(&self.splat);
                pass.dispatch_workgroups(solver.beads().div_ceil(64).max(1), 1, 1);
                pass.set_pipeline(&self.write);
                pass.dispatch_workgroups(
                    dims[0].div_ceil(4),
                    dims[1].div_ceil(4),
                    dims[2].div_ceil(4),
                );
            }
            if let Some(buffer) = &staged {
                super::copy_staged(&mut enc, buffer, &target.texture, target.dims);
            }
            ctx.queue.submit([enc.finish()]);
            Ok::<_, GpuError>(())
        })??;
        ctx.wait()
    }
}
