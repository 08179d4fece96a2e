//! The density volume made on the GPU when the GPU simulates: the GPU backend's positions
//! and grid go straight into the renderer's 3D texture, with no positions read back
//! (`shaders/render/render_volume.wgsl`). Only the grid (48 bytes) comes back, to size the
//! texture and the dispatch.

use glam::Vec3;

use super::VolumeRenderer;
use super::volume::{RANGE, SOLID_LEVEL};
use crate::sim::gpu::{COMMON, GpuContext, GpuError, GpuSolver, Needs};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct VolumeUniforms {
    full: f32,
    _pad: [f32; 3],
}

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
    pub fn new(ctx: &GpuContext, solver: &GpuSolver) -> Result<Self, GpuError> {
        ctx.require(&Needs::GPU_VOLUME)?;
        let d = &ctx.device;
        let staged = super::staged_3d_writes(ctx);
        ctx.scoped("creating the GPU volume", || {
            let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
            let uniform = |binding: u32| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
            let layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("render volume"),
                entries: &[
                    uniform(0),
                    storage(1, true),
                    storage(2, true),
                    storage(3, true),
                    storage(4, false),
                    if staged {
                        storage(7, false)
                    } else {
                        wgpu::BindGroupLayoutEntry {
                            binding: 5,
                            visibility: wgpu::ShaderStages::COMPUTE,
                            ty: wgpu::BindingType::StorageTexture {
                                access: wgpu::StorageTextureAccess::WriteOnly,
                                format: wgpu::TextureFormat::Rgba8Unorm,
                                view_dimension: wgpu::TextureViewDimension::D3,
                            },
                            count: None,
                        }
                    },
                    uniform(6),
                ],
            });
            let source = super::SHADERS
                .iter()
                .find(|(n, _, _)| *n == "render_volume")
                .map(|(_, s, _)| format!("{COMMON}\n{s}"))
                .unwrap_or_default();
            let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("render volume"),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            let pl = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("render volume"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipe = |entry: &str| {
                d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pl),
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
            };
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
            Self {
                clear: pipe("volume_clear"),
                splat: pipe("volume_splat"),
                write: pipe(if staged {
                    "volume_write_staged"
                } else {
                    "volume_write"
                }),
                layout,
                staged,
                accum,
                uniforms,
            }
        })
    }

    /// Makes the renderer's volume from the solver's current state, on the GPU, on the
    /// solver's grid; `spacing_m` is the body's bead spacing (for the rest density).
    pub fn build(
        &self,
        ctx: &GpuContext,
        solver: &GpuSolver,
        renderer: &mut VolumeRenderer,
        spacing_m: f32,
    ) -> Result<(), GpuError> {
        let grid = solver.refresh_grid()?;
        let dims = [grid.dims[0], grid.dims[1], grid.dims[2]];
        let cell = solver.params().cell_m;
        let origin = Vec3::new(grid.origin[0], grid.origin[1], grid.origin[2]);
        let box_max = origin + Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * cell;
        let Some(target) = renderer.gpu_volume_target(ctx, dims, origin, box_max, SOLID_LEVEL)?
        else {
            return Ok(());
        };
        let beads_per_cell = (cell / spacing_m.max(1e-9)).powi(3);
        let u = VolumeUniforms {
            full: RANGE * beads_per_cell,
            _pad: [0.0; 3],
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
                Some(buffer) => wgpu::BindGroupEntry {
                    binding: 7,
                    resource: buffer.as_entire_binding(),
                },
                None => wgpu::BindGroupEntry {
                    binding: 5,
                    resource: wgpu::BindingResource::TextureView(&target.view),
                },
            };
            let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("render volume"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: grid_buf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: pos.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: material.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: self.accum.as_entire_binding(),
                    },
                    out,
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: self.uniforms.as_entire_binding(),
                    },
                ],
            });
            let mut enc = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, &bind, &[]);
                pass.set_pipeline(&self.clear);
                pass.dispatch_workgroups((2 * grid.dims[3]).div_ceil(64).max(1), 1, 1);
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
        })?;
        ctx.wait()
    }
}
