//! The slice-based volume renderer (Tamura et al. 2006): the bead density in a 3D texture,
//! axis-aligned slices drawn back to front with premultiplied alpha, shaded with the density
//! gradient as the normal, over the opaque sphere and floor; the floor darkens under the
//! body by the density above it (a soft contact shadow, from the same volume texture).
//!
//! Frame code renders into a `wgpu::TextureView` and never sees a window: the headless
//! capture here and a window share it.

pub mod camera;
pub mod gpu_volume;
pub mod mesh;
pub mod stages;
pub mod volume;

use std::time::Instant;

use glam::{Mat4, Vec3};
use wgpu::util::DeviceExt as _;

pub use camera::Camera;
pub use volume::Volume;

use crate::sim::gpu::stages::{Mirror, Stage, mirror, pipeline_layout};
use crate::sim::gpu::{GpuContext, GpuError, Needs};
use stages::STAGES;

/// Colour format of every render target.
pub use crate::sim::gpu::FORMAT;
/// [`FORMAT`] without the sRGB encoding (a view format of every target on adapters with
/// `DownlevelFlags::VIEW_FORMATS`; GL has none).
pub const LINEAR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub(crate) const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The smallest [`RenderSettings::render_scale`]: a quarter of the width and the height.
pub const MIN_RENDER_SCALE: f32 = 0.25;

/// Render settings a user tunes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Slices through the volume. Default 128.
    pub slices: u32,
    /// Opacity scale of the transfer function. Default 1.
    pub opacity: f32,
    /// Opacity of each material, 0 (clear) to 1 (opaque), the scene's `opacity`: the slices
    /// absorb [`slice_absorption`] of it, the offline meshes blend by it. Default [1, 1].
    pub material_opacity: [f32; 2],
    /// Direction towards the light. Default (0.4, 1, 0.3).
    pub light_dir: Vec3,
    /// Colour of material 0 and of material 1 (linear RGB).
    pub colors: [Vec3; 2],
    /// Specular strength. Default 0.35.
    pub specular: f32,
    /// How dark the contact shadow under the body makes the floor at most, 0 (none) to 1
    /// (black). Default 0.7.
    pub contact_shadow: f32,
    /// Background colour (linear RGB).
    pub background: Vec3,
    /// Horizontal shift of the picture in clip space (-1 moves the centre half a frame
    /// left): the viewer centres the body in the part of the window its panel leaves free.
    /// Default 0.
    pub view_shift: f32,
    /// Share of the target's width and height the frame is drawn into, from its top-left
    /// corner (0.25 to 1): the viewer's adaptive quality draws smaller and upscales that
    /// part (the viewer's blit). Default 1.
    pub render_scale: f32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            slices: 128,
            opacity: 1.0,
            material_opacity: [1.0; 2],
            light_dir: Vec3::new(0.4, 1.0, 0.3),
            colors: [Vec3::new(0.85, 0.62, 0.45), Vec3::new(0.95, 0.6, 0.1)],
            specular: 0.35,
            contact_shadow: 0.7,
            background: Vec3::new(0.06, 0.07, 0.09),
            view_shift: 0.0,
            render_scale: 1.0,
        }
    }
}

impl RenderSettings {
    /// The defaults in the scene's material colours (a scene of one material: both its).
    pub fn for_scene(scene: &crate::scene::Scene) -> Self {
        let color = |i: usize| Vec3::from(scene.material_color(i));
        Self {
            colors: [color(0), color(1)],
            material_opacity: [scene.material_opacity(0), scene.material_opacity(1)],
            ..Default::default()
        }
    }
}

/// The slices' absorption scale of a material of `opacity` (0..1): 1 for an opaque one, as
/// before opacities, and the cube below, so that a low opacity lets most of the light
/// through the depth of a body (the slices absorb along the whole depth, where an offline
/// mesh blends once per front face).
pub fn slice_absorption(opacity: f32) -> f32 {
    opacity.clamp(0.0, 1.0).powi(3)
}

/// What is in the picture besides the body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Solids {
    pub sphere: Option<(Vec3, f32)>,
    pub floor: Option<f32>,
}

impl Solids {
    /// The sphere and the floor of `params`.
    pub fn of(params: &crate::sim::Params) -> Self {
        Self {
            sphere: params.sphere.map(|s| (Vec3::from(s.center_m), s.radius_m)),
            floor: params.floor.map(|f| f.height_m),
        }
    }
}

/// Milliseconds of one frame's stages.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTimes {
    pub upload_ms: f64,
    pub gradient_ms: f64,
    pub slices_ms: f64,
    pub readback_ms: f64,
}

/// Keep in sync with `SliceUniforms` in shaders/render/slices.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SliceUniforms {
    view_proj: [[f32; 4]; 4],
    box_min: [f32; 4],
    box_max: [f32; 4],
    eye: [f32; 4],
    light: [f32; 4],
    color0: [f32; 4],
    color1: [f32; 4],
    transfer: [f32; 4],
}

/// Keep in sync with `SolidUniforms` in shaders/render/solids.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SolidUniforms {
    view_proj: [[f32; 4]; 4],
    light: [f32; 4],
    map: [f32; 4],
}

/// Keep in sync with `ContactUniforms` in shaders/render/contact_shadow.wgsl.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
struct ContactUniforms {
    map: [f32; 4],
    box_min: [f32; 4],
    box_max: [f32; 4],
    column: [f32; 4],
    shadow: [f32; 4],
    spread: [f32; 4],
}

/// Texels a side of the contact shadow's map. The shadow is soft (blurred by a cell and a
/// half at least), so a map this coarse over the floor around the body, filtered, shows no
/// texels; and its cost is the same at any window size.
const CONTACT_MAP_TEXELS: u32 = 64;
/// The contact map's format: renderable and filterable everywhere (GL too).
const CONTACT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// How far the contact shadow's taps spread sideways per metre of height (45 degrees): a
/// wall of the body shades the floor beside it about as far out as it is high, as the sky
/// it hides would.
const CONTACT_CONE: f32 = 1.0;
/// The share of the way the column above a floor point leans towards the light: mostly
/// under the body (a contact shadow, not a cast one), yet more on the side away from it.
const CONTACT_LEAN: f32 = 0.5;

/// What the contact shadow's map is drawn from: the volume (its box, cells and surface
/// level), the floor's height and the light and opacities of `settings`. The shadow fades
/// to a half a fifth of the body's width above the floor and is blurred by a cell and a
/// half at it: scaled to the body, it reads alike at any size. Past six fade heights
/// (under 3 % left) the column is not followed, which keeps the map close round the body.
fn contact_uniforms(
    (box_min, box_max, solid_level): (Vec3, Vec3, f32),
    dims: [u32; 3],
    floor_m: f32,
    settings: &RenderSettings,
) -> ContactUniforms {
    let size = box_max - box_min;
    let cell_m = (0..3)
        .map(|a| size[a] / dims[a].max(1) as f32)
        .fold(0.0, f32::max);
    let fade_m = (0.1 * (size.x + size.z)).max(2.0 * cell_m).max(1e-4);
    let blur_m = 1.5 * cell_m;
    let l = settings.light_dir.normalize_or(Vec3::Y);
    // A low light leans the column no further than one at 45 degrees would.
    let lean = CONTACT_LEAN * Vec3::new(l.x, 0.0, l.z) / l.y.max(std::f32::consts::FRAC_1_SQRT_2);
    let column = lean + Vec3::Y;
    let top_m = (box_max.y - floor_m).clamp(0.0, 6.0 * fade_m);
    let bottom_m = (box_min.y - floor_m).clamp(0.0, top_m);
    // The floor points whose column (and its spread) meets the volume.
    let reach = blur_m + CONTACT_CONE * top_m;
    let lo = Vec3::new(box_min.x, 0.0, box_min.z);
    let hi = Vec3::new(box_max.x, 0.0, box_max.z);
    let (a, b) = (lo - lean * bottom_m, lo - lean * top_m);
    let (c, d) = (hi - lean * bottom_m, hi - lean * top_m);
    let map_lo = a.min(b) - Vec3::splat(reach);
    let map_hi = c.max(d) + Vec3::splat(reach);
    ContactUniforms {
        map: [map_lo.x, map_lo.z, map_hi.x, map_hi.z],
        box_min: box_min.extend(solid_level.max(1e-3)).to_array(),
        box_max: box_max.extend(floor_m).to_array(),
        column: column.extend(top_m).to_array(),
        shadow: [
            settings.opacity * slice_absorption(settings.material_opacity[0]),
            settings.opacity * slice_absorption(settings.material_opacity[1]),
            fade_m,
            blur_m,
        ],
        spread: [CONTACT_MAP_TEXELS as f32, CONTACT_CONE, 0.0, 0.0],
    }
}

/// Keep in sync with `Instance` in shaders/render/solids.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SolidInstance {
    place: [f32; 4],
    color: [f32; 4],
}

const SLICE_UNIFORMS: Mirror = mirror!(
    "SliceUniforms",
    SliceUniforms,
    [
        view_proj, box_min, box_max, eye, light, color0, color1, transfer
    ]
);
const SOLID_UNIFORMS: Mirror = mirror!("SolidUniforms", SolidUniforms, [view_proj, light, map]);
const CONTACT_UNIFORMS: Mirror = mirror!(
    "ContactUniforms",
    ContactUniforms,
    [map, box_min, box_max, column, shadow, spread]
);
const SOLID_INSTANCE: Mirror = mirror!("Instance", SolidInstance, [place, color]);

/// Keep in sync with `BlitUniforms` in shaders/render/blit.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BlitUniforms {
    pub part: [f32; 4],
    pub convert: [f32; 4],
}

impl BlitUniforms {
    /// For a frame of `width` × `height` drawn at `scale` (its top-left part, a whole
    /// number of pixels as the viewport rounds it); `srgb_source`: the frame is read
    /// through its sRGB view; `srgb_target`: the target is sRGB.
    pub fn new(width: u32, height: u32, scale: f32, srgb_source: bool, srgb_target: bool) -> Self {
        let scale = scale.clamp(MIN_RENDER_SCALE, 1.0);
        let (w, h) = (width.max(1) as f32, height.max(1) as f32);
        Self {
            part: [
                (w * scale).round().max(1.0) / w,
                (h * scale).round().max(1.0) / h,
                0.5 / w,
                0.5 / h,
            ],
            convert: [
                f32::from(u8::from(srgb_source)),
                f32::from(u8::from(srgb_target)),
                0.0,
                0.0,
            ],
        }
    }
}

const BLIT_UNIFORMS: Mirror = mirror!("BlitUniforms", BlitUniforms, [part, convert]);

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub(crate) position: [f32; 3],
    pub(crate) normal: [f32; 3],
}

/// A unit UV sphere (positions double as normals) followed by a floor quad.
pub(crate) fn meshes() -> (
    Vec<Vertex>,
    Vec<u32>,
    std::ops::Range<u32>,
    std::ops::Range<u32>,
) {
    let (rings, segments) = (24u32, 48u32);
    let mut v = Vec::new();
    let mut idx = Vec::new();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let p = [
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ];
            v.push(Vertex {
                position: p,
                normal: p,
            });
        }
    }
    for r in 0..rings {
        for s in 0..segments {
            let a = r * (segments + 1) + s;
            let b = a + segments + 1;
            idx.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    let sphere = 0..idx.len() as u32;
    let base = v.len() as u32;
    for (x, z) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        v.push(Vertex {
            position: [x, 0.0, z],
            normal: [0.0, 1.0, 0.0],
        });
    }
    let start = idx.len() as u32;
    idx.extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
    let floor = start..idx.len() as u32;
    (v, idx, sphere, floor)
}

/// Whether compute passes write 3D textures through a buffer copied into them instead of
/// as storage textures. wgpu 30's GL backend binds a 3D storage texture as one layer
/// (wgpu-hal's GLES `create_bind_group` gives a D3 view an `array_layer`, so
/// `glBindImageTexture` gets `layered = false`): every write outside the first layer is
/// lost, and the volume's normals (and a GPU-made density) come out empty. Elsewhere the
/// storage texture is written directly, as before.
pub(crate) fn staged_3d_writes(ctx: &GpuContext) -> bool {
    ctx.backend() == wgpu::Backend::Gl
}

/// Bytes per row of a staged 3D texture `width` RGBA8 texels wide: rows padded to a
/// buffer-to-texture copy's alignment (256 bytes, 64 texels; the shaders pad alike).
pub(crate) fn staged_row_bytes(width: u32) -> u32 {
    (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// A storage buffer holding a staged RGBA8 3D texture of `dims`, or the error naming the
/// limit it passes.
pub(crate) fn staged_buffer(
    ctx: &GpuContext,
    what: &str,
    dims: [u32; 3],
) -> Result<wgpu::Buffer, GpuError> {
    let size = staged_row_bytes(dims[0]) as u64 * dims[1] as u64 * dims[2] as u64;
    let limit = ctx.limits.max_storage_buffer_binding_size;
    if size > limit {
        return Err(ctx.missing(
            what,
            &format!(
                "a {size}-byte storage buffer for a {} × {} × {} volume (max_storage_buffer_binding_size is {limit})",
                dims[0], dims[1], dims[2]
            ),
        ));
    }
    Ok(ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(what),
        size: size.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    }))
}

/// Records the copy of a staged buffer (see [`staged_3d_writes`]) into `texture`.
pub(crate) fn copy_staged(
    enc: &mut wgpu::CommandEncoder,
    staged: &wgpu::Buffer,
    texture: &wgpu::Texture,
    dims: [u32; 3],
) {
    enc.copy_buffer_to_texture(
        wgpu::TexelCopyBufferInfo {
            buffer: staged,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(staged_row_bytes(dims[0])),
                rows_per_image: Some(dims[1]),
            },
        },
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// The frame code: one renderer of one volume, for any target view of its size.
pub struct VolumeRenderer {
    width: u32,
    height: u32,
    depth: wgpu::TextureView,
    slice_pipeline: wgpu::RenderPipeline,
    solid_pipeline: wgpu::RenderPipeline,
    /// The solids without the contact shadow (drawn apart at the window's resolution).
    sharp_pipeline: wgpu::RenderPipeline,
    /// The solids' depth and the contact shadow (the volume's layer).
    shadow_pipeline: wgpu::RenderPipeline,
    /// What the sharp solids were last drawn from (their uniforms, instances and the
    /// background), into the target of the last layered frame; `None`: never, or that
    /// target was drawn over since. A layered frame draws them again only when it changed.
    sharp_drawn: std::cell::RefCell<Option<Vec<u8>>>,
    /// What the next sharp solids are to be drawn from ([`Self::update_view`]).
    sharp_next: Vec<u8>,
    /// The pixels of the target the volume and its contact shadow may cover
    /// ([`Self::update_view`]): x0, y0, x1, y1 (x1 and y1 past the last).
    cover: [u32; 4],
    /// The view of the frame before the last [`Self::update_view`]'s, and whether the last
    /// one kept it: while the camera moves, a layered frame would draw the full-resolution
    /// solids anew every frame (on lavapipe at 1280x720 that halved the frame rate of a
    /// turning camera, 21 to 10 fps), so it draws one frame at the smaller scale instead.
    last_view: Option<[f32; 16]>,
    view_still: bool,
    /// Whether the last frame was drawn layered.
    layered_last: std::cell::Cell<bool>,
    gradient_pipeline: wgpu::ComputePipeline,
    slice_uniforms: wgpu::Buffer,
    solid_uniforms: wgpu::Buffer,
    instances: wgpu::Buffer,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    sphere_range: std::ops::Range<u32>,
    floor_range: std::ops::Range<u32>,
    sampler: wgpu::Sampler,
    volume: Option<VolumeTextures>,
    slice_layout: wgpu::BindGroupLayout,
    gradient_layout: wgpu::BindGroupLayout,
    contact_layout: wgpu::BindGroupLayout,
    contact_pipeline: wgpu::RenderPipeline,
    contact_uniforms: wgpu::Buffer,
    /// The contact shadow's map ([`CONTACT_MAP_TEXELS`] a side), which the floor reads.
    contact_map: wgpu::TextureView,
    /// What the map was last drawn from; `None`: the density changed since, or it was never
    /// drawn. The next frame draws it again (a frame drawn again of the same state and
    /// light does not).
    contact_drawn: std::cell::Cell<Option<ContactUniforms>>,
    /// What the next map is to be drawn from ([`Self::update_view`]).
    contact_next: ContactUniforms,
    /// The gradient pass writes the normals through a buffer ([`staged_3d_writes`]).
    staged: bool,
    solid_bind: wgpu::BindGroup,
    draw_solids: [bool; 2],
    /// The current volume's box (m) and surface level.
    volume_box: (Vec3, Vec3, f32),
    /// The density changed since the normals were last made from it: the next frame makes
    /// them again (a picture drawn again of the same state skips the gradient pass).
    normals_stale: std::cell::Cell<bool>,
}

struct VolumeTextures {
    dims: [u32; 3],
    density: wgpu::Texture,
    normals: wgpu::Texture,
    /// The normals on their way to `normals`, when staged.
    staged_normals: Option<wgpu::Buffer>,
    slice_bind: wgpu::BindGroup,
    gradient_bind: wgpu::BindGroup,
    /// The contact shadow's bindings: it reads the density.
    contact_bind: wgpu::BindGroup,
}

/// The density texture that a GPU pass writes, and its view.
pub struct VolumeTarget {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub dims: [u32; 3],
}

/// A vertex and an index buffer holding `verts` and `idx`.
pub(crate) fn geometry_buffers(
    d: &wgpu::Device,
    label: &str,
    verts: &[Vertex],
    idx: &[u32],
) -> (wgpu::Buffer, wgpu::Buffer) {
    let vertices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(&format!("{label} vertices")),
        contents: bytemuck::cast_slice(verts),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let indices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(&format!("{label} indices")),
        contents: bytemuck::cast_slice(idx),
        usage: wgpu::BufferUsages::INDEX,
    });
    (vertices, indices)
}

/// A 2D texture of one mip level and one sample.
pub(crate) fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    view_formats: &[wgpu::TextureFormat],
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats,
    })
}

pub(crate) fn depth_view(device: &wgpu::Device, width: u32, height: u32) -> wgpu::TextureView {
    texture_2d(
        device,
        "depth",
        (width, height),
        DEPTH,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
        &[],
    )
    .create_view(&Default::default())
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
    /// ([`volume::volume_gradient`], the gradient pass's twin): no gradient pass runs.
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

    /// Uploads the volume of the simulation's beads as they are now, made on the CPU
    /// ([`Volume::of_beads`]; `spacing_m` is the body's bead spacing).
    pub fn upload_beads(
        &mut self,
        ctx: &GpuContext,
        sim: &crate::sim::Simulation,
        spacing_m: f32,
    ) -> Result<(), GpuError> {
        self.upload_volume(ctx, &Volume::of_beads(sim, spacing_m))
    }

    /// Uploads the volume, the camera and the solids for the next frame.
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        volume: &Volume,
        camera: &Camera,
        solids: &Solids,
        settings: &RenderSettings,
    ) -> Result<(), GpuError> {
        self.upload_volume(ctx, volume)?;
        self.update_view(ctx, camera, solids, settings);
        Ok(())
    }

    /// The camera, the solids and the settings for the next frame.
    pub fn update_view(
        &mut self,
        ctx: &GpuContext,
        camera: &Camera,
        solids: &Solids,
        settings: &RenderSettings,
    ) {
        let (box_min, box_max, solid_level) = self.volume_box;
        let center = (box_min + box_max) * 0.5;
        let aspect = self.width as f32 / self.height.max(1) as f32;
        let view_proj: Mat4 = Mat4::from_translation(Vec3::new(settings.view_shift, 0.0, 0.0))
            * camera.view_proj(aspect);
        let view = view_proj.to_cols_array();
        self.view_still = self.last_view.is_none_or(|v| v == view);
        self.last_view = Some(view);
        let eye = camera.eye();
        let dir = (center - eye).normalize_or_zero();
        let axis = (0..3)
            .max_by(|&a, &b| dir[a].abs().total_cmp(&dir[b].abs()))
            .unwrap_or(2);
        // Viewed along +axis, the far end is the high coordinate: draw from high to low.
        let from_high = dir[axis] > 0.0;
        let su = SliceUniforms {
            view_proj: view_proj.to_cols_array_2d(),
            box_min: box_min.extend(settings.slices.max(1) as f32).to_array(),
            box_max: box_max.extend(axis as f32).to_array(),
            eye: eye.extend(if from_high { 1.0 } else { 0.0 }).to_array(),
            light: settings
                .light_dir
                .extend(settings.opacity * slice_absorption(settings.material_opacity[0]))
                .to_array(),
            color0: settings.colors[0].extend(1.0).to_array(),
            color1: settings.colors[1].extend(1.0).to_array(),
            transfer: [
                solid_level,
                settings.specular,
                24.0,
                settings.opacity * slice_absorption(settings.material_opacity[1]),
            ],
        };
        ctx.queue
            .write_buffer(&self.slice_uniforms, 0, bytemuck::bytes_of(&su));
        self.contact_next = contact_uniforms(
            (box_min, box_max, solid_level),
            self.volume.as_ref().map_or([1; 3], |v| v.dims),
            solids.floor.unwrap_or(0.0),
            settings,
        );
        let sol = SolidUniforms {
            view_proj: view_proj.to_cols_array_2d(),
            light: settings
                .light_dir
                .extend(settings.contact_shadow.clamp(0.0, 1.0))
                .to_array(),
            map: self.contact_next.map,
        };
        ctx.queue
            .write_buffer(&self.solid_uniforms, 0, bytemuck::bytes_of(&sol));
        let sphere = solids.sphere.map_or(
            SolidInstance {
                place: [0.0; 4],
                color: [0.0; 4],
            },
            |(c, r)| SolidInstance {
                place: c.extend(r).to_array(),
                color: [0.55, 0.6, 0.7, 0.0],
            },
        );
        let floor = SolidInstance {
            place: Vec3::new(0.0, solids.floor.unwrap_or(0.0), 0.0)
                .extend(6.0)
                .to_array(),
            // w: the floor (its checker and the contact shadow).
            color: [0.42, 0.44, 0.47, 1.0],
        };
        ctx.queue
            .write_buffer(&self.instances, 0, bytemuck::cast_slice(&[sphere, floor]));
        self.draw_solids = [solids.sphere.is_some(), solids.floor.is_some()];
        self.cover = cover(
            view_proj,
            (box_min, box_max),
            solids.floor.map(|y| (y, self.contact_next.map)),
            (self.width, self.height),
        );
        // The sharp solids' inputs: the contact shadow's map and strength are not theirs.
        let sharp_uniforms = SolidUniforms {
            light: settings.light_dir.extend(0.0).to_array(),
            map: [0.0; 4],
            ..sol
        };
        self.sharp_next.clear();
        self.sharp_next
            .extend_from_slice(bytemuck::bytes_of(&sharp_uniforms));
        self.sharp_next
            .extend_from_slice(bytemuck::cast_slice(&[sphere, floor]));
        self.sharp_next
            .extend_from_slice(bytemuck::cast_slice(&settings.background.to_array()));
        self.sharp_next.extend(self.draw_solids.map(u8::from));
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

    /// Renders the frame into `target` (a view of a [`FORMAT`] texture of the renderer's
    /// size); returns the gradient and slice times (each stage waits for the GPU).
    pub fn render(
        &self,
        ctx: &GpuContext,
        target: &wgpu::TextureView,
        settings: &RenderSettings,
    ) -> Result<FrameTimes, GpuError> {
        self.render_layered(ctx, target, None, settings)
    }

    /// [`VolumeRenderer::render`]; with a `layer` (a second [`FORMAT`] target of the same
    /// size) and a render scale below 1, the sphere and the floor go into `target` at its
    /// full resolution and the volume, smaller, into the layer's top-left part as
    /// premultiplied colour over transparent, tested against the solids' depth at its own
    /// resolution: the viewer's blit lays the layer over the solids, so their edges stay
    /// sharp while the volume is drawn small.
    pub fn render_layered(
        &self,
        ctx: &GpuContext,
        target: &wgpu::TextureView,
        layer: Option<&wgpu::TextureView>,
        settings: &RenderSettings,
    ) -> Result<FrameTimes, GpuError> {
        let mut times = FrameTimes {
            gradient_ms: self.update_normals(ctx)?,
            ..Default::default()
        };
        let Some(v) = &self.volume else {
            return Ok(times);
        };
        let scale = settings.render_scale.clamp(MIN_RENDER_SCALE, 1.0);
        // The contact shadow's map, when what it shows changed (the floor reads it).
        let contact = self.draw_solids[1]
            && settings.contact_shadow > 0.0
            && self.contact_drawn.get() != Some(self.contact_next);
        if contact {
            ctx.queue.write_buffer(
                &self.contact_uniforms,
                0,
                bytemuck::bytes_of(&self.contact_next),
            );
            self.contact_drawn.set(Some(self.contact_next));
        }
        times.slices_ms = timed_submit(ctx, "drawing the slices", |enc| {
            if contact {
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("contact shadow"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &self.contact_map,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.contact_pipeline);
                pass.set_bind_group(0, &v.contact_bind, &[]);
                pass.draw(0..3, 0..1);
            }
            let layered = layer.filter(|_| scale < 1.0 && self.view_still);
            self.layered_last.set(layered.is_some());
            let mut sharp = self.sharp_drawn.borrow_mut();
            if layered.is_none() {
                *sharp = None;
            } else if sharp.as_deref() != Some(&self.sharp_next[..]) {
                // The solids at the target's own resolution, with their own depth, when
                // they moved (the camera, the sphere) or the target was drawn over.
                let mut pass = clear_pass(
                    enc,
                    "solids",
                    Some((target, settings.background)),
                    &self.depth,
                );
                self.draw_solids_into(&mut pass, &self.sharp_pipeline);
                *sharp = Some(self.sharp_next.clone());
            }
            // The volume: into the layer (transparent where it is not, the solids' depth
            // only) or over the solids in the target, in its top-left part when smaller.
            let mut pass = match layered {
                Some(l) => clear_pass_transparent(enc, "volume layer", l, &self.depth),
                None => clear_pass(
                    enc,
                    "frame",
                    Some((target, settings.background)),
                    &self.depth,
                ),
            };
            if scale < 1.0 {
                pass.set_viewport(
                    0.0,
                    0.0,
                    (self.width as f32 * scale).round().max(1.0),
                    (self.height as f32 * scale).round().max(1.0),
                    0.0,
                    1.0,
                );
            }
            let solids = if layered.is_some() {
                &self.shadow_pipeline
            } else {
                &self.solid_pipeline
            };
            self.draw_solids_into(&mut pass, solids);
            pass.set_pipeline(&self.slice_pipeline);
            pass.set_bind_group(0, &v.slice_bind, &[]);
            pass.draw(0..6, 0..settings.slices.max(1));
        })?;
        Ok(times)
    }
}

/// The pixels of a `size` target that the volume's box and the contact shadow's floor
/// rectangle (its height and x0, z0, x1, z1) cover under `view_proj`, with a margin for the
/// stretched layer's filter; the whole target where a corner is behind the eye.
fn cover(
    view_proj: Mat4,
    (lo, hi): (Vec3, Vec3),
    floor: Option<(f32, [f32; 4])>,
    size: (u32, u32),
) -> [u32; 4] {
    let whole = [0, 0, size.0, size.1];
    let mut corners: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    if let Some((y, m)) = floor {
        corners.extend([
            Vec3::new(m[0], y, m[1]),
            Vec3::new(m[2], y, m[1]),
            Vec3::new(m[0], y, m[3]),
            Vec3::new(m[2], y, m[3]),
        ]);
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for c in corners {
        let clip = view_proj * c.extend(1.0);
        if clip.w <= 1e-6 || !clip.is_finite() {
            return whole;
        }
        let (x, y) = (clip.x / clip.w, clip.y / clip.w);
        let (px, py) = (
            (x + 1.0) * 0.5 * size.0 as f32,
            (1.0 - y) * 0.5 * size.1 as f32,
        );
        (x0, y0, x1, y1) = (x0.min(px), y0.min(py), x1.max(px), y1.max(py));
    }
    // The filter reads a texel of the smaller layer beyond its edge: a few window pixels.
    const MARGIN: f32 = 8.0 / MIN_RENDER_SCALE;
    let clamp = |v: f32, max: u32| (v.max(0.0) as u32).min(max);
    [
        clamp((x0 - MARGIN).floor(), size.0),
        clamp((y0 - MARGIN).floor(), size.1),
        clamp((x1 + MARGIN).ceil(), size.0),
        clamp((y1 + MARGIN).ceil(), size.1),
    ]
}

impl VolumeRenderer {
    /// The pixels the volume and its contact shadow may cover in the last frame, where it
    /// was drawn layered (x0, y0, x1, y1): elsewhere the layer is clear, and the window
    /// shows the solids. `None`: the last frame is all in the target.
    pub fn cover(&self) -> Option<[u32; 4]> {
        self.layered_last.get().then_some(self.cover)
    }

    /// The sphere and the floor of the last [`VolumeRenderer::update_view`], with `pipeline`.
    fn draw_solids_into(&self, pass: &mut wgpu::RenderPass<'_>, pipeline: &wgpu::RenderPipeline) {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.solid_bind, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        if self.draw_solids[0] {
            pass.draw_indexed(self.sphere_range.clone(), 0, 0..1);
        }
        if self.draw_solids[1] {
            pass.draw_indexed(self.floor_range.clone(), 0, 1..2);
        }
    }
}

/// A render pass that clears `view` to transparent black (a premultiplied layer) and the
/// depth to the far plane.
fn clear_pass_transparent<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    clear_pass_to(enc, label, Some((view, wgpu::Color::TRANSPARENT)), depth)
}

/// Records `record` into one submission inside an error scope, waits for the GPU, and
/// returns the milliseconds that took.
pub(crate) fn timed_submit(
    ctx: &GpuContext,
    context: &str,
    record: impl FnOnce(&mut wgpu::CommandEncoder),
) -> Result<f64, GpuError> {
    let t = Instant::now();
    ctx.scoped(context, || {
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        record(&mut enc);
        ctx.queue.submit([enc.finish()]);
    })?;
    ctx.wait()?;
    Ok(t.elapsed().as_secs_f64() * 1e3)
}

/// A render pass that clears its colour target (if any) to a linear colour and its depth
/// to the far plane.
pub(crate) fn clear_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<(&wgpu::TextureView, Vec3)>,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    let color = color.map(|(view, bg)| {
        let c = wgpu::Color {
            r: bg.x as f64,
            g: bg.y as f64,
            b: bg.z as f64,
            a: 1.0,
        };
        (view, c)
    });
    clear_pass_to(enc, label, color, depth)
}

/// [`clear_pass`] with the colour as given (alpha too).
fn clear_pass_to<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<(&wgpu::TextureView, wgpu::Color)>,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    let attachment = color.map(|(view, c)| wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: wgpu::LoadOp::Clear(c),
            store: wgpu::StoreOp::Store,
        },
    });
    // A depth-only pass (the shadow map) has no colour attachment at all, not a `None` one.
    let n = usize::from(attachment.is_some());
    let attachments = [attachment];
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &attachments[..n],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Store,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// An offscreen colour target and its readback, for headless frames and tests.
pub struct Offscreen {
    pub width: u32,
    pub height: u32,
    texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    /// The same pixels seen as plain (non-sRGB) RGBA8: egui paints through it, and the
    /// viewer copies the frame to a non-sRGB window through it. `None` on adapters without
    /// `DownlevelFlags::VIEW_FORMATS` (GL): a texture there has its one format only.
    pub linear_view: Option<wgpu::TextureView>,
}

impl Offscreen {
    /// A target of `width` × `height` in [`FORMAT`], with a [`LINEAR_FORMAT`] view where
    /// the adapter has view formats. The sRGB view is the same either way, so the frame
    /// code's pixels do not depend on it.
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Self, GpuError> {
        let side = ctx.limits.max_texture_dimension_2d;
        if width.max(height) > side {
            return Err(ctx.missing(
                "the renderer",
                &format!(
                    "frames of {width} × {height} pixels (max_texture_dimension_2d is {side})"
                ),
            ));
        }
        let linear = ctx.has(wgpu::DownlevelFlags::VIEW_FORMATS);
        let view_formats: &[wgpu::TextureFormat] = if linear { &[LINEAR_FORMAT] } else { &[] };
        ctx.scoped("creating the frame target", || {
            Self::create(ctx, width, height, view_formats)
        })
    }

    fn create(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        view_formats: &[wgpu::TextureFormat],
    ) -> Self {
        let texture = texture_2d(
            &ctx.device,
            "offscreen",
            (width, height),
            FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats,
        );
        let view = texture.create_view(&Default::default());
        let linear_view = (!view_formats.is_empty()).then(|| {
            texture.create_view(&wgpu::TextureViewDescriptor {
                format: Some(LINEAR_FORMAT),
                ..Default::default()
            })
        });
        Self {
            width,
            height,
            texture,
            view,
            linear_view,
        }
    }

    /// The view that egui (or any overlay) paints through, and its format: the
    /// [`LINEAR_FORMAT`] view where there is one (egui blends in sRGB space, as it expects),
    /// else the sRGB view itself (egui then outputs linear colour and the target encodes it;
    /// its translucent edges blend a little differently).
    pub fn paint_target(&self) -> (&wgpu::TextureView, wgpu::TextureFormat) {
        match &self.linear_view {
            Some(v) => (v, LINEAR_FORMAT),
            None => (&self.view, FORMAT),
        }
    }

    /// The target's pixels, RGBA8 (sRGB), top row first, opaque.
    pub fn read(&self, ctx: &GpuContext) -> Result<image::RgbaImage, GpuError> {
        let mut img = self.read_with_alpha(ctx)?;
        for px in img.pixels_mut() {
            px[3] = 255;
        }
        Ok(img)
    }

    /// [`Offscreen::read`] with the alpha the target holds (a layer's coverage).
    pub fn read_with_alpha(&self, ctx: &GpuContext) -> Result<image::RgbaImage, GpuError> {
        let bytes = read_texels(
            ctx,
            &self.texture,
            [self.width, self.height, 1],
            "reading the frame",
        )?;
        image::RgbaImage::from_raw(self.width, self.height, bytes).ok_or_else(|| GpuError::Wgpu {
            context: "reading the frame".into(),
            message: "fewer texels than the frame's size".into(),
        })
    }
}

/// Writes `texels` (4 bytes each, x fastest, rows unpadded) into a texture of `dims`.
fn write_texels(ctx: &GpuContext, texture: &wgpu::Texture, dims: [u32; 3], texels: &[u8]) {
    ctx.queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        texels,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * dims[0]),
            rows_per_image: Some(dims[1]),
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// The texels of a 4-byte-per-texel texture of `dims` (x fastest, rows unpadded), read back
/// through a buffer.
fn read_texels(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    dims: [u32; 3],
    context: &str,
) -> Result<Vec<u8>, GpuError> {
    let [w, h, d] = dims;
    let row = staged_row_bytes(w);
    let buffer = ctx.scoped(context, || {
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (row as u64 * h as u64 * d as u64).max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: d,
            },
        );
        ctx.queue.submit([enc.finish()]);
        buffer
    })?;
    let bytes = ctx.map_read(&buffer)?;
    let mut out = Vec::with_capacity(4 * (w * h * d) as usize);
    for r in 0..(h * d) as usize {
        let start = r * row as usize;
        out.extend_from_slice(&bytes[start..start + 4 * w as usize]);
    }
    Ok(out)
}

/// Writes a PNG under a temporary name and renames it when complete.
pub fn save_png(img: &image::RgbaImage, path: &std::path::Path) -> anyhow::Result<()> {
    crate::output::write_with(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })?;
    Ok(())
}

/// One scene's frames into an offscreen target: the renderer, the target, the camera and the
/// settings, for the tests that look at the renderer without a session (the commands draw
/// through [`crate::session::Session::draw`], with the same frame functions).
pub struct Capture {
    pub renderer: VolumeRenderer,
    pub target: Offscreen,
    pub camera: Camera,
    pub settings: RenderSettings,
}

impl Capture {
    pub fn new(
        ctx: &GpuContext,
        scene: &crate::scene::Scene,
        width: u32,
        height: u32,
        slices: u32,
    ) -> Result<Self, GpuError> {
        Ok(Self {
            renderer: VolumeRenderer::new(ctx, width, height)?,
            target: Offscreen::new(ctx, width, height)?,
            camera: Camera::from(&scene.camera),
            settings: RenderSettings {
                slices,
                ..RenderSettings::for_scene(scene)
            },
        })
    }

    /// Renders the simulation as it is now (`spacing_m`: the body's bead spacing) with
    /// the volume made on the CPU, and reads the picture back. A session draws the same
    /// frame ([`crate::session::Session::draw`]).
    pub fn frame(
        &mut self,
        ctx: &GpuContext,
        sim: &crate::sim::Simulation,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, FrameTimes), GpuError> {
        let t = Instant::now();
        self.renderer.upload_beads(ctx, sim, spacing_m)?;
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(&sim.params), &self.settings);
        self.draw_and_read(ctx, t.elapsed().as_secs_f64() * 1e3)
    }

    /// [`Capture::frame`] as the viewer draws it smaller ([`VolumeRenderer::render_layered`],
    /// at the settings' render scale): the solids at full resolution and the volume's layer
    /// (premultiplied, transparent where nothing covers), both read back.
    pub fn frame_layered(
        &mut self,
        ctx: &GpuContext,
        sim: &crate::sim::Simulation,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, image::RgbaImage), GpuError> {
        self.renderer.upload_beads(ctx, sim, spacing_m)?;
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(&sim.params), &self.settings);
        let layer = Offscreen::new(ctx, self.target.width, self.target.height)?;
        self.renderer
            .render_layered(ctx, &self.target.view, Some(&layer.view), &self.settings)?;
        Ok((self.target.read(ctx)?, layer.read_with_alpha(ctx)?))
    }

    /// Draws the prepared frame and reads it back; `upload_ms` is what preparing it took.
    fn draw_and_read(
        &self,
        ctx: &GpuContext,
        upload_ms: f64,
    ) -> Result<(image::RgbaImage, FrameTimes), GpuError> {
        let mut times = self
            .renderer
            .render(ctx, &self.target.view, &self.settings)?;
        times.upload_ms = upload_ms;
        let t = Instant::now();
        let img = self.target.read(ctx)?;
        times.readback_ms = t.elapsed().as_secs_f64() * 1e3;
        Ok((img, times))
    }

    /// Renders what the GPU simulates, its volume made on the GPU from the GPU backend's
    /// positions and grid (see [`gpu_volume`]); only the grid and the clock are read back.
    pub fn frame_gpu(
        &mut self,
        ctx: &GpuContext,
        solver: &crate::sim::gpu::GpuSolver,
        volume: &gpu_volume::GpuVolume,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, FrameTimes), GpuError> {
        let t = Instant::now();
        volume.build(ctx, solver, &mut self.renderer, spacing_m)?;
        let clock = solver.download_clock()?;
        let mut params = *solver.params();
        if let Some(s) = &mut params.sphere {
            s.center_m = glam::Vec3A::from_slice(&clock.sphere_center[..3]);
        }
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(&params), &self.settings);
        self.draw_and_read(ctx, t.elapsed().as_secs_f64() * 1e3)
    }
}
