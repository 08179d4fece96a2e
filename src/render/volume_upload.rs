//! Uploading the slices' volume: its 3D textures and bind groups for a size, a volume made
//! on the CPU (with or without its normals), the target a GPU pass writes, and the gradient
//! pass that makes the normals.

use glam::Vec3;

use super::passes::timed_submit;
use super::renderer::VolumeTextures;
use super::stages::STAGES;
use super::textures::{copy_staged, read_texels, staged_buffer, write_texels};
use super::volume::{BeadView, Volume};
use super::{VolumeRenderer, VolumeTarget};
use crate::gpu::stages::Stage;
use crate::gpu::{GpuContext, GpuError};

impl VolumeRenderer {
    /// Makes the volume textures for `dims` cells (when they changed); a volume larger
    /// than the adapter's 3D textures (2048 a side on GL, 4096 on lavapipe) is an error.
    fn ensure_textures(&mut self, ctx: &GpuContext, dims: [u32; 3]) -> Result<(), GpuError> {
        let d = &ctx.device;
        let side = ctx.limits.max_texture_dimension_3d;
        if dims.iter().any(|&n| n > side) {
            self.volume = None;
            return Err(ctx.missing(
                "the slice renderer",
                &format!(
                    "3D textures of {} × {} × {} texels (max_texture_dimension_3d is {side})",
                    dims[0], dims[1], dims[2]
                ),
            ));
        }
        if self.volume.as_ref().map(|v| v.dims) != Some(dims) {
            let size = wgpu::Extent3d {
                width: dims[0],
                height: dims[1],
                depth_or_array_layers: dims[2],
            };
            let make = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
                d.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D3,
                    format,
                    usage,
                    view_formats: &[],
                })
            };
            let density = make(
                "density",
                wgpu::TextureFormat::Rgba8Unorm,
                wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_DST
                    | wgpu::TextureUsages::STORAGE_BINDING,
            );
            let normals = make(
                "normals",
                wgpu::TextureFormat::Rgba8Snorm,
                // Written by the gradient pass (directly or through a buffer), or uploaded
                // from the CPU twin (`upload_volume_with_normals`); read back by tests.
                wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_DST
                    | wgpu::TextureUsages::COPY_SRC
                    | if self.staged {
                        wgpu::TextureUsages::empty()
                    } else {
                        wgpu::TextureUsages::STORAGE_BINDING
                    },
            );
            let staged_normals = self
                .staged
                .then(|| staged_buffer(ctx, "staged normals", dims))
                .transpose()?;
            let dv = density.create_view(&Default::default());
            let nv = normals.create_view(&Default::default());
            let slice_bind = Stage::find(STAGES, "slices")?.bind_group(
                d,
                0,
                self.staged,
                &self.slice_layout,
                &[
                    ("u", self.slice_uniforms.as_entire_binding()),
                    ("density", wgpu::BindingResource::TextureView(&dv)),
                    ("normals", wgpu::BindingResource::TextureView(&nv)),
                    ("linear", wgpu::BindingResource::Sampler(&self.sampler)),
                ],
            )?;
            let contact_bind = Stage::find(STAGES, "contact_shadow")?.bind_group(
                d,
                0,
                self.staged,
                &self.contact_layout,
                &[
                    ("u", self.contact_uniforms.as_entire_binding()),
                    ("density", wgpu::BindingResource::TextureView(&dv)),
                    ("linear", wgpu::BindingResource::Sampler(&self.sampler)),
                ],
            )?;
            let gradient_out = match &staged_normals {
                Some(buffer) => ("staged", buffer.as_entire_binding()),
                None => ("normals", wgpu::BindingResource::TextureView(&nv)),
            };
            let gradient_bind = Stage::find(STAGES, "volume_gradient")?.bind_group(
                d,
                0,
                self.staged,
                &self.gradient_layout,
                &[
                    ("density", wgpu::BindingResource::TextureView(&dv)),
                    gradient_out,
                ],
            )?;
            self.volume = Some(VolumeTextures {
                dims,
                density,
                normals,
                staged_normals,
                slice_bind,
                gradient_bind,
                contact_bind,
            });
        }
        Ok(())
    }

    /// Uploads a volume made on the CPU.
    pub fn upload_volume(&mut self, ctx: &GpuContext, volume: &Volume) -> Result<(), GpuError> {
        self.ensure_textures(ctx, volume.dims)?;
        self.normals_stale.set(true);
        self.contact_drawn.set(None);
        self.volume_box = (volume.box_min, volume.box_max, volume.solid_level);
        if let Some(v) = &self.volume {
            write_texels(ctx, &v.density, volume.dims, &volume.texels);
        }
        Ok(())
    }

    /// Uploads a volume made on the CPU with its normals made on the CPU too
    /// ([`super::volume::volume_gradient`], the gradient pass's twin): no gradient pass runs.
    pub fn upload_volume_with_normals(
        &mut self,
        ctx: &GpuContext,
        volume: &Volume,
        normals: &[u8],
    ) -> Result<(), GpuError> {
        self.upload_volume(ctx, volume)?;
        if let Some(v) = &self.volume
            && normals.len() == volume.texels.len()
        {
            write_texels(ctx, &v.normals, volume.dims, normals);
            self.normals_stale.set(false);
        }
        Ok(())
    }

    /// The normals texture as it is (RGBA8 snorm texels, x fastest), after any gradient
    /// pass it still needs: what the slices shade with (tests compare it with the twin).
    pub fn read_normals(&self, ctx: &GpuContext) -> Result<Vec<u8>, GpuError> {
        self.update_normals(ctx)?;
        let Some(v) = &self.volume else {
            return Ok(Vec::new());
        };
        read_texels(ctx, &v.normals, v.dims, "reading the normals")
    }

    /// The density texture for a volume of `dims` cells spanning `box_min..box_max` that
    /// the GPU writes itself (RGBA8: density over its range, second-material share).
    pub fn gpu_volume_target(
        &mut self,
        ctx: &GpuContext,
        dims: [u32; 3],
        box_min: Vec3,
        box_max: Vec3,
        solid_level: f32,
    ) -> Result<Option<VolumeTarget>, GpuError> {
        self.ensure_textures(ctx, dims)?;
        self.normals_stale.set(true);
        self.contact_drawn.set(None);
        self.volume_box = (box_min, box_max, solid_level);
        Ok(self.volume.as_ref().map(|v| VolumeTarget {
            texture: v.density.clone(),
            view: v.density.create_view(&Default::default()),
            dims,
        }))
    }

    /// Uploads the volume of the beads as they are now, made on the CPU
    /// ([`Volume::of_beads`]; `spacing_m` is the body's bead spacing).
    pub fn upload_beads(
        &mut self,
        ctx: &GpuContext,
        beads: &BeadView<'_>,
        spacing_m: f32,
    ) -> Result<(), GpuError> {
        self.upload_volume(ctx, &Volume::of_beads(beads, spacing_m))
    }

    /// Makes the normals of the density uploaded last, if not made yet; returns the ms
    /// that took (0 when they were current).
    pub fn update_normals(&self, ctx: &GpuContext) -> Result<f64, GpuError> {
        let Some(v) = &self.volume else {
            return Ok(0.0);
        };
        if !self.normals_stale.replace(false) {
            return Ok(0.0);
        }
        timed_submit(ctx, "volume gradient", |enc| {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.gradient_pipeline);
            pass.set_bind_group(0, &v.gradient_bind, &[]);
            pass.dispatch_workgroups(
                v.dims[0].div_ceil(4),
                v.dims[1].div_ceil(4),
                v.dims[2].div_ceil(4),
            );
            drop(pass);
            if let Some(staged) = &v.staged_normals {
                copy_staged(enc, staged, &v.normals, v.dims);
            }
        })
    }
}
