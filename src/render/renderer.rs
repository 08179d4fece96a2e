//! The slice renderer, [`VolumeRenderer`]: its pipelines (slices, solids, contact shadow,
//! the volume's gradient pass), buffers and textures. Uploading a volume is in
//! `volume_upload.rs`, drawing a frame in `layered.rs`.

use glam::Vec3;

use super::contact::{CONTACT_FORMAT, CONTACT_MAP_TEXELS, ContactUniforms};
use super::geometry::{Vertex, geometry_buffers, meshes};
use super::stages::STAGES;
use super::textures::{depth_view, staged_3d_writes, texture_2d};
use super::uniforms::{SliceUniforms, SolidInstance, SolidUniforms};
use super::{DEPTH, FORMAT};
use crate::gpu::stages::{Stage, pipeline_layout};
use crate::gpu::{GpuContext, GpuError, Needs};

/// The frame code: one renderer of one volume, for any target view of its size.
pub struct VolumeRenderer {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) depth: wgpu::TextureView,
    pub(super) slice_pipeline: wgpu::RenderPipeline,
    pub(super) solid_pipeline: wgpu::RenderPipeline,
    /// The solids without the contact shadow (drawn apart at the window's resolution).
    pub(super) sharp_pipeline: wgpu::RenderPipeline,
    /// The solids' depth and the contact shadow (the volume's layer).
    pub(super) shadow_pipeline: wgpu::RenderPipeline,
    /// What the sharp solids were last drawn from (their uniforms, instances and the
    /// background), into the target of the last layered frame; `None`: never, or that
    /// target was drawn over since. A layered frame draws them again only when it changed.
    pub(super) sharp_drawn: std::cell::RefCell<Option<Vec<u8>>>,
    /// What the next sharp solids are to be drawn from ([`Self::update_view`]).
    pub(super) sharp_next: Vec<u8>,
    /// The pixels of the target the volume and its contact shadow may cover
    /// ([`Self::update_view`]): x0, y0, x1, y1 (x1 and y1 past the last).
    pub(super) cover: [u32; 4],
    /// The view of the frame before the last [`Self::update_view`]'s, and whether the last
    /// one kept it: while the camera moves, a layered frame would draw the full-resolution
    /// solids anew every frame (on lavapipe at 1280x720 that halved the frame rate of a
    /// turning camera, 21 to 10 fps), so it draws one frame at the smaller scale instead.
    pub(super) last_view: Option<[f32; 16]>,
    pub(super) view_still: bool,
    /// Whether the last frame was drawn layered.
    pub(super) layered_last: std::cell::Cell<bool>,
    pub(super) gradient_pipeline: wgpu::ComputePipeline,
    pub(super) slice_uniforms: wgpu::Buffer,
    pub(super) solid_uniforms: wgpu::Buffer,
    pub(super) instances: wgpu::Buffer,
    pub(super) vertices: wgpu::Buffer,
    pub(super) indices: wgpu::Buffer,
    pub(super) sphere_range: std::ops::Range<u32>,
    pub(super) floor_range: std::ops::Range<u32>,
    pub(super) sampler: wgpu::Sampler,
    pub(super) volume: Option<VolumeTextures>,
    pub(super) slice_layout: wgpu::BindGroupLayout,
    pub(super) gradient_layout: wgpu::BindGroupLayout,
    pub(super) contact_layout: wgpu::BindGroupLayout,
    pub(super) contact_pipeline: wgpu::RenderPipeline,
    pub(super) contact_uniforms: wgpu::Buffer,
    /// The contact shadow's map ([`CONTACT_MAP_TEXELS`] a side), which the floor reads.
    pub(super) contact_map: wgpu::TextureView,
    /// What the map was last drawn from; `None`: the density changed since, or it was never
    /// drawn. The next frame draws it again (a frame drawn again of the same state and
    /// light does not).
    pub(super) contact_drawn: std::cell::Cell<Option<ContactUniforms>>,
    /// What the next map is to be drawn from ([`Self::update_view`]).
    pub(super) contact_next: ContactUniforms,
    /// The gradient pass writes the normals through a buffer ([`staged_3d_writes`]).
    pub(super) staged: bool,
    pub(super) solid_bind: wgpu::BindGroup,
    pub(super) draw_solids: [bool; 2],
    /// The current volume's box (m) and surface level.
    pub(super) volume_box: (Vec3, Vec3, f32),
    /// The density changed since the normals were last made from it: the next frame makes
    /// them again (a picture drawn again of the same state skips the gradient pass).
    pub(super) normals_stale: std::cell::Cell<bool>,
}

pub(super) struct VolumeTextures {
    pub(super) dims: [u32; 3],
    pub(super) density: wgpu::Texture,
    pub(super) normals: wgpu::Texture,
    /// The normals on their way to `normals`, when staged.
    pub(super) staged_normals: Option<wgpu::Buffer>,
    pub(super) slice_bind: wgpu::BindGroup,
    pub(super) gradient_bind: wgpu::BindGroup,
    /// The contact shadow's bindings: it reads the density.
    pub(super) contact_bind: wgpu::BindGroup,
}

/// The density texture that a GPU pass writes, and its view.
pub struct VolumeTarget {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub dims: [u32; 3],
}

impl VolumeRenderer {
    /// Frame code for targets of `width` × `height` in [`FORMAT`].
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Self, GpuError> {
        ctx.require(&Needs::SLICES)?;
        let d = &ctx.device;
        let staged = staged_3d_writes(ctx);
        ctx.scoped("creating the renderer", || {
            let slices = Stage::find(STAGES, "slices")?;
            let solids = Stage::find(STAGES, "solids")?;
            let gradient = Stage::find(STAGES, "volume_gradient")?;
            let contact = Stage::find(STAGES, "contact_shadow")?;
            let slice_layout = slices.bind_group_layout(d, 0, staged)?;
            let gradient_layout = gradient.bind_group_layout(d, 0, staged)?;
            let solid_layout = solids.bind_group_layout(d, 0, staged)?;
            let contact_layout = contact.bind_group_layout(d, 0, staged)?;
            let slices_src = slices.module(d);
            let solids_src = solids.module(d);
            let gradient_src = gradient.module(d);
            let contact_src = contact.module(d);
            let slice_pipeline = d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("slices"),
                layout: Some(&pipeline_layout(d, "slices", &[&slice_layout])),
                vertex: wgpu::VertexState {
                    module: &slices_src,
                    entry_point: Some(slices.entry("vs_slice", staged)?),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                fragment: Some(wgpu::FragmentState {
                    module: &slices_src,
                    entry_point: Some(slices.entry("fs_slice", staged)?),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: FORMAT,
                        blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(false),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                multiview_mask: None,
                cache: None,
            });
            // The solids as the frame shows them; drawn apart at the window's resolution
            // (without the contact shadow); and in the volume's smaller layer (their depth,
            // and the contact shadow as a darkening).
            let vs_solid = solids.entry("vs_solid", staged)?;
            let solid_pipeline_with = |fs_entry| {
                d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some("solids"),
                    layout: Some(&pipeline_layout(d, "solids", &[&solid_layout])),
                    vertex: wgpu::VertexState {
                        module: &solids_src,
                        entry_point: Some(vs_solid),
                        compilation_options: Default::default(),
                        buffers: &[Some(wgpu::VertexBufferLayout {
                            array_stride: std::mem::size_of::<Vertex>() as u64,
                            step_mode: wgpu::VertexStepMode::Vertex,
                            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
                        })],
                    },
                    fragment: Some(wgpu::FragmentState {
                        module: &solids_src,
                        entry_point: Some(fs_entry),
                        compilation_options: Default::default(),
                        targets: &[Some(wgpu::ColorTargetState {
                            format: FORMAT,
                            blend: None,
                            write_mask: wgpu::ColorWrites::ALL,
                        })],
                    }),
                    primitive: wgpu::PrimitiveState::default(),
                    depth_stencil: Some(wgpu::DepthStencilState {
                        format: DEPTH,
                        depth_write_enabled: Some(true),
                        depth_compare: Some(wgpu::CompareFunction::Less),
                        stencil: Default::default(),
                        bias: Default::default(),
                    }),
                    multisample: Default::default(),
                    multiview_mask: None,
                    cache: None,
                })
            };
            let solid_pipeline = solid_pipeline_with(solids.entry("fs_solid", staged)?);
            let sharp_pipeline = solid_pipeline_with(solids.entry("fs_solid_sharp", staged)?);
            let shadow_pipeline = solid_pipeline_with(solids.entry("fs_solid_shadow", staged)?);
            let contact_pipeline = d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("contact shadow"),
                layout: Some(&pipeline_layout(d, "contact shadow", &[&contact_layout])),
                vertex: wgpu::VertexState {
                    module: &contact_src,
                    entry_point: Some(contact.entry("vs_contact", staged)?),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                fragment: Some(wgpu::FragmentState {
                    module: &contact_src,
                    entry_point: Some(contact.entry("fs_contact", staged)?),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: CONTACT_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: Default::default(),
                multiview_mask: None,
                cache: None,
            });
            let gradient_pipeline = gradient.compute_pipeline(
                d,
                &pipeline_layout(d, "volume gradient", &[&gradient_layout]),
                &gradient_src,
                if staged {
                    "volume_gradient_staged"
                } else {
                    "volume_gradient"
                },
                staged,
            )?;
            let (verts, idx, sphere_range, floor_range) = meshes();
            let (vertices, indices) = geometry_buffers(d, "solid", &verts, &idx);
            let uniform_buffer = |label: &str, size: usize| {
                d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            let slice_uniforms =
                uniform_buffer("slice uniforms", std::mem::size_of::<SliceUniforms>());
            let solid_uniforms =
                uniform_buffer("solid uniforms", std::mem::size_of::<SolidUniforms>());
            let instances = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("solid instances"),
                size: 2 * std::mem::size_of::<SolidInstance>() as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let sampler = d.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("volume"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            });
            let contact_uniforms =
                uniform_buffer("contact uniforms", std::mem::size_of::<ContactUniforms>());
            let contact_map = texture_2d(
                d,
                "contact shadow",
                (CONTACT_MAP_TEXELS, CONTACT_MAP_TEXELS),
                CONTACT_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                &[],
            )
            .create_view(&Default::default());
            let solid_bind = solids.bind_group(
                d,
                0,
                staged,
                &solid_layout,
                &[
                    ("u", solid_uniforms.as_entire_binding()),
                    ("instances", instances.as_entire_binding()),
                    ("contact", wgpu::BindingResource::TextureView(&contact_map)),
                    ("linear", wgpu::BindingResource::Sampler(&sampler)),
                ],
            )?;
            Ok(Self {
                width,
                height,
                depth: depth_view(d, width, height),
                slice_pipeline,
                solid_pipeline,
                sharp_pipeline,
                shadow_pipeline,
                sharp_drawn: std::cell::RefCell::new(None),
                sharp_next: Vec::new(),
                cover: [0, 0, width, height],
                last_view: None,
                view_still: false,
                layered_last: std::cell::Cell::new(false),
                gradient_pipeline,
                slice_uniforms,
                solid_uniforms,
                instances,
                vertices,
                indices,
                sphere_range,
                floor_range,
                sampler,
                volume: None,
                slice_layout,
                gradient_layout,
                contact_layout,
                contact_pipeline,
                contact_uniforms,
                contact_map,
                contact_drawn: std::cell::Cell::new(None),
                contact_next: bytemuck::Zeroable::zeroed(),
                staged,
                solid_bind,
                draw_solids: [false; 2],
                volume_box: (Vec3::ZERO, Vec3::ONE, 0.2),
                normals_stale: std::cell::Cell::new(true),
            })
        })?
    }

    /// New target size (a minimised window is 0 × 0: nothing to do until it returns).
    pub fn resize(&mut self, ctx: &GpuContext, width: u32, height: u32) {
        if width == 0 || height == 0 || (width, height) == (self.width, self.height) {
            return;
        }
        self.width = width;
        self.height = height;
        self.depth = depth_view(&ctx.device, width, height);
        *self.sharp_drawn.get_mut() = None;
    }
}
