//! The offline renderer: the iso-surface meshes of [`crate::surface`] (one per material,
//! in the material's colour), the sphere and the floor, with diffuse and specular light
//! and shadows from a shadow map of the directional light (`shaders/render/mesh.wgsl`).
//!
//! Like the slice renderer it renders into a `wgpu::TextureView` and never sees a window;
//! [`MeshCapture`] ties it to a simulation and the same [`Offscreen`] target and PNG
//! readback for `springbead render --offline` and the tests.

use std::ops::Range;
use std::time::Instant;

use glam::{Mat4, Vec3};

use super::stages::STAGES;
use super::{BeadView, Camera, DEPTH, FORMAT, Offscreen, RenderSettings, Solids, Vertex};
use crate::gpu::stages::{Mirror, Stage, mirror, pipeline_layout};
use crate::gpu::{GpuContext, GpuError, Needs};
use crate::scene::MAX_MATERIALS;
use crate::surface::{FieldSettings, SurfaceMesh};

pub use crate::gpu::SHADOW_SIZE;
const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The sphere, the floor, then one mesh per material.
const INSTANCES: usize = 2 + MAX_MATERIALS;
const SHININESS: f32 = 32.0;
const AMBIENT: f32 = 0.25;

/// Keep in sync with `MeshUniforms` in shaders/render/mesh.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MeshUniforms {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light: [f32; 4],
    shadow: [f32; 4],
}

/// Keep in sync with `Instance` in shaders/render/mesh.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Instance {
    place: [f32; 4],
    color: [f32; 4],
}

pub(super) const MESH_UNIFORMS: Mirror = mirror!(
    "MeshUniforms",
    MeshUniforms,
    [view_proj, light_view_proj, eye, light, shadow]
);
pub(super) const MESH_INSTANCE: Mirror = mirror!("Instance", Instance, [place, color]);

/// Milliseconds of one offline frame's stages.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeshFrameTimes {
    /// Field and marching cubes, all materials.
    pub surface_ms: f64,
    pub upload_ms: f64,
    pub shadow_ms: f64,
    pub draw_ms: f64,
    pub readback_ms: f64,
}

struct Draw {
    indices: Range<u32>,
    base_vertex: i32,
    instance: u32,
    casts_shadow: bool,
    /// Drawn after the opaque draws, blended over them by its opacity.
    translucent: bool,
}

/// The frame code: meshes, a shadow pass and a shaded pass, for targets of one size.
pub struct MeshRenderer {
    width: u32,
    height: u32,
    depth: wgpu::TextureView,
    shadow_view: wgpu::TextureView,
    pipeline: wgpu::RenderPipeline,
    /// The translucent meshes' pass: blended, depth-tested but not written.
    blend_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    uniforms: wgpu::Buffer,
    instances: wgpu::Buffer,
    scene_bind: wgpu::BindGroup,
    shadow_bind: wgpu::BindGroup,
    geometry: Option<(wgpu::Buffer, wgpu::Buffer)>,
    draws: Vec<Draw>,
}

/// The light's view and orthographic projection, framing a sphere of `radius` at `center`.
fn light_view_proj(toward_light: Vec3, center: Vec3, radius: f32) -> Mat4 {
    let dir = toward_light.normalize_or(Vec3::Y);
    let up = if dir.y.abs() > 0.99 { Vec3::Z } else { Vec3::Y };
    let view = glam::camera::rh::view::look_at_mat4(center + dir * 2.0 * radius, center, up);
    let proj = glam::camera::rh::proj::directx::orthographic(
        -radius,
        radius,
        -radius,
        radius,
        0.0,
        4.0 * radius,
    );
    proj * view
}

/// Which of the mesh pipelines.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    Shadow,
    Opaque,
    Translucent,
}

fn mesh_pipeline(
    d: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    stage: &Stage,
    module: &wgpu::ShaderModule,
    pass: Pass,
) -> Result<wgpu::RenderPipeline, GpuError> {
    let shadow = pass == Pass::Shadow;
    let blend = pass == Pass::Translucent;
    let vertex = stage.entry(if shadow { "vs_shadow" } else { "vs_mesh" }, false)?;
    let fragment = stage.entry("fs_mesh", false)?;
    let buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
    })];
    let targets = [Some(wgpu::ColorTargetState {
        format: FORMAT,
        blend: blend.then_some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
        write_mask: wgpu::ColorWrites::ALL,
    })];
    Ok(d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(match pass {
            Pass::Shadow => "mesh shadow",
            Pass::Opaque => "mesh",
            Pass::Translucent => "translucent mesh",
        }),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(vertex),
            compilation_options: Default::default(),
            buffers: &buffers,
        },
        // The shadow pass writes depth only.
        fragment: (!shadow).then(|| wgpu::FragmentState {
            module,
            entry_point: Some(fragment),
            compilation_options: Default::default(),
            targets: &targets,
        }),
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: if shadow { SHADOW_FORMAT } else { DEPTH },
            // Translucent faces hide nothing behind them.
            depth_write_enabled: Some(!blend),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            // Slope-scaled bias keeps surfaces at a grazing angle to the light from
            // shadowing themselves (shadow acne).
            bias: if shadow {
                wgpu::DepthBiasState {
                    constant: 0,
                    slope_scale: 2.0,
                    clamp: 0.0,
                }
            } else {
                Default::default()
            },
        }),
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    }))
}

impl MeshRenderer {
    /// Frame code for targets of `width` × `height` in [`FORMAT`].
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Self, GpuError> {
        ctx.require(&Needs::MESH)?;
        let d = &ctx.device;
        ctx.scoped("creating the mesh renderer", || {
            let stage = Stage::find(STAGES, "mesh")?;
            let scene_layout = stage.bind_group_layout(d, 0, false)?;
            let shadow_layout = stage.bind_group_layout(d, 1, false)?;
            let module = stage.module(d);
            // The shadow pass binds only the scene group: the shadow map is its target.
            let shadow_layout_p = pipeline_layout(d, "mesh shadow", &[&scene_layout]);
            let main_layout = pipeline_layout(d, "mesh", &[&scene_layout, &shadow_layout]);
            let pipeline = mesh_pipeline(d, &main_layout, stage, &module, Pass::Opaque)?;
            let blend_pipeline = mesh_pipeline(d, &main_layout, stage, &module, Pass::Translucent)?;
            let shadow_pipeline = mesh_pipeline(d, &shadow_layout_p, stage, &module, Pass::Shadow)?;
            let uniforms = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("mesh uniforms"),
                size: std::mem::size_of::<MeshUniforms>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let instances = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("mesh instances"),
                size: (INSTANCES * std::mem::size_of::<Instance>()) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let scene_bind = stage.bind_group(
                d,
                0,
                false,
                &scene_layout,
                &[
                    ("u", uniforms.as_entire_binding()),
                    ("instances", instances.as_entire_binding()),
                ],
            )?;
            let shadow_view = d
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("shadow map"),
                    size: wgpu::Extent3d {
                        width: SHADOW_SIZE,
                        height: SHADOW_SIZE,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: SHADOW_FORMAT,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                })
                .create_view(&Default::default());
            let sampler = d.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("shadow"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                compare: Some(wgpu::CompareFunction::LessEqual),
                ..Default::default()
            });
            let shadow_bind = stage.bind_group(
                d,
                1,
                false,
                &shadow_layout,
                &[
                    (
                        "shadow_map",
                        wgpu::BindingResource::TextureView(&shadow_view),
                    ),
                    ("shadow_sampler", wgpu::BindingResource::Sampler(&sampler)),
                ],
            )?;
            Ok(Self {
                width,
                height,
                depth: super::depth_view(d, width, height),
                shadow_view,
                pipeline,
                blend_pipeline,
                shadow_pipeline,
                uniforms,
                instances,
                scene_bind,
                shadow_bind,
                geometry: None,
                draws: Vec::new(),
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
        self.depth = super::depth_view(&ctx.device, width, height);
    }

    /// Uploads the meshes (each with its linear colour and opacity, 0..1; at most one per
    /// material), the camera, the solids and the light for the next frame.
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        meshes: &[(&SurfaceMesh, Vec3, f32)],
        camera: &Camera,
        solids: &Solids,
        settings: &RenderSettings,
    ) {
        let meshes = &meshes[..meshes.len().min(MAX_MATERIALS)];
        let (mut verts, mut idx, sphere_range, floor_range) = super::meshes();
        let mut instances = [Instance::default(); INSTANCES];
        self.draws.clear();
        if let Some((c, r)) = solids.sphere {
            instances[0] = Instance {
                place: c.extend(r).to_array(),
                color: [0.55, 0.6, 0.7, 1.0],
            };
            self.draws.push(Draw {
                indices: sphere_range,
                base_vertex: 0,
                instance: 0,
                casts_shadow: true,
                translucent: false,
            });
        }
        if let Some(h) = solids.floor {
            instances[1] = Instance {
                place: [0.0, h, 0.0, 6.0],
                color: [0.42, 0.44, 0.47, 1.0],
            };
            // Nothing lies below the floor for it to shadow.
            self.draws.push(Draw {
                indices: floor_range,
                base_vertex: 0,
                instance: 1,
                casts_shadow: false,
                translucent: false,
            });
        }
        // What the light's view must hold: the meshes and the sphere.
        let mut bounds: Option<(Vec3, Vec3)> = solids.sphere.map(|(c, r)| (c - r, c + r));
        for (k, (mesh, color, opacity)) in meshes.iter().enumerate() {
            let opacity = opacity.clamp(0.0, 1.0);
            let translucent = opacity < 1.0;
            let base = verts.len() as i32;
            let start = idx.len() as u32;
            verts.extend(
                mesh.positions
                    .iter()
                    .zip(&mesh.normals)
                    .map(|(p, n)| Vertex {
                        position: p.to_array(),
                        normal: n.to_array(),
                    }),
            );
            idx.extend(mesh.triangles.iter().flatten());
            instances[2 + k] = Instance {
                place: [0.0, 0.0, 0.0, 1.0],
                color: color.extend(opacity).to_array(),
            };
            // A translucent mesh casts no shadow: the light it lets through would otherwise
            // leave what it holds (the yolk in the white) in its shadow.
            self.draws.push(Draw {
                indices: start..idx.len() as u32,
                base_vertex: base,
                instance: 2 + k as u32,
                casts_shadow: !translucent,
                translucent,
            });
            if let Some((lo, hi)) = mesh.bounds() {
                bounds = Some(bounds.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
            }
        }
        let (lo, hi) = bounds.unwrap_or((camera.target - 1.0, camera.target + 1.0));
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-3) * 1.05;
        let aspect = self.width as f32 / self.height.max(1) as f32;
        let u = MeshUniforms {
            view_proj: camera.view_proj(aspect).to_cols_array_2d(),
            light_view_proj: light_view_proj(settings.light_dir, center, radius).to_cols_array_2d(),
            eye: camera.eye().extend(settings.specular).to_array(),
            light: settings.light_dir.extend(SHININESS).to_array(),
            // About two texels of depth: the depth range is 4 radii, a texel 2 radii / size.
            shadow: [
                1.0 / SHADOW_SIZE as f32,
                1.0 / SHADOW_SIZE as f32,
                AMBIENT,
                0.0,
            ],
        };
        ctx.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));
        ctx.queue
            .write_buffer(&self.instances, 0, bytemuck::cast_slice(&instances));
        self.geometry = Some(super::geometry_buffers(&ctx.device, "mesh", &verts, &idx));
    }

    /// Draws what `keep` selects.
    fn draw_some(&self, pass: &mut wgpu::RenderPass<'_>, keep: impl Fn(&Draw) -> bool) {
        let Some((vertices, indices)) = &self.geometry else {
            return;
        };
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        for d in self.draws.iter().filter(|d| keep(d)) {
            pass.draw_indexed(d.indices.clone(), d.base_vertex, d.instance..d.instance + 1);
        }
    }

    /// Renders the frame into `target` (a view of a [`FORMAT`] texture of the renderer's
    /// size); returns the shadow and draw times (each pass waits for the GPU).
    pub fn render(
        &self,
        ctx: &GpuContext,
        target: &wgpu::TextureView,
        settings: &RenderSettings,
    ) -> Result<MeshFrameTimes, GpuError> {
        let shadow_ms = super::timed_submit(ctx, "drawing the shadow map", |enc| {
            let mut pass = super::clear_pass(enc, "shadow", None, &self.shadow_view);
            pass.set_pipeline(&self.shadow_pipeline);
            pass.set_bind_group(0, &self.scene_bind, &[]);
            self.draw_some(&mut pass, |d| d.casts_shadow);
        })?;
        let draw_ms = super::timed_submit(ctx, "drawing the meshes", |enc| {
            let target = Some((target, settings.background));
            let mut pass = super::clear_pass(enc, "meshes", target, &self.depth);
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.scene_bind, &[]);
            pass.set_bind_group(1, &self.shadow_bind, &[]);
            self.draw_some(&mut pass, |d| !d.translucent);
            // Then the translucent meshes over everything opaque, their front faces only
            // (the shader drops the rest), so each blends once where it is one layer.
            pass.set_pipeline(&self.blend_pipeline);
            self.draw_some(&mut pass, |d| d.translucent);
        })?;
        Ok(MeshFrameTimes {
            shadow_ms,
            draw_ms,
            ..Default::default()
        })
    }
}

/// One scene's offline frames into an offscreen target, as `springbead render --offline`
/// and the tests use them.
pub struct MeshCapture {
    pub renderer: MeshRenderer,
    pub target: Offscreen,
    pub camera: Camera,
    pub settings: RenderSettings,
    /// Linear colour of each material, from the scene.
    pub colors: Vec<Vec3>,
    /// Opacity of each material (0..1), from the scene.
    pub opacities: Vec<f32>,
    pub field: FieldSettings,
}

impl MeshCapture {
    pub fn new(
        ctx: &GpuContext,
        scene: &crate::scene::Scene,
        width: u32,
        height: u32,
    ) -> Result<Self, GpuError> {
        let colors: Vec<Vec3> = (0..scene.materials.len())
            .map(|i| Vec3::from(scene.material_color(i)))
            .collect();
        let opacities = (0..scene.materials.len())
            .map(|i| scene.material_opacity(i))
            .collect();
        Ok(Self {
            renderer: MeshRenderer::new(ctx, width, height)?,
            target: Offscreen::new(ctx, width, height)?,
            camera: Camera::from(&scene.camera),
            settings: RenderSettings::for_scene(scene),
            colors,
            opacities,
            field: FieldSettings::default(),
        })
    }

    /// Extracts the surfaces of the beads as they are now (a simulation's: `&sim`;
    /// `spacing_m`: the body's bead spacing), renders them and reads the picture back.
    pub fn frame<'a>(
        &mut self,
        ctx: &GpuContext,
        beads: impl Into<BeadView<'a>>,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, MeshFrameTimes), GpuError> {
        let t = Instant::now();
        let beads = beads.into();
        let surfaces = crate::surface::surfaces(
            beads.pos,
            beads.material,
            self.colors.len(),
            spacing_m,
            &self.field,
        );
        let surface_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let meshes: Vec<(&SurfaceMesh, Vec3, f32)> = surfaces
            .iter()
            .map(|s| {
                let m = s.material as usize;
                let c = self.colors.get(m).copied();
                let a = self.opacities.get(m).copied();
                (&s.mesh, c.unwrap_or(Vec3::ONE), a.unwrap_or(1.0))
            })
            .collect();
        let solids = Solids {
            sphere: beads
                .params
                .sphere
                .map(|s| (Vec3::from(s.center_m), s.radius_m)),
            floor: beads.params.floor.map(|f| f.height_m),
        };
        self.renderer
            .update(ctx, &meshes, &self.camera, &solids, &self.settings);
        let upload_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut times = self
            .renderer
            .render(ctx, &self.target.view, &self.settings)?;
        times.surface_ms = surface_ms;
        times.upload_ms = upload_ms;
        let t = Instant::now();
        let img = self.target.read(ctx)?;
        times.readback_ms = t.elapsed().as_secs_f64() * 1e3;
        Ok((img, times))
    }
}
