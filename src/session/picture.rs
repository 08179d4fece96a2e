//! What a session draws: its optional [`Picture`], drawn by [`Session::draw`] into any
//! `wgpu::TextureView` (the window's frame, or an [`Offscreen`] target read back as a PNG).
//!
//! The slices show the bead density made on the CPU from the session's positions or, when
//! the GPU simulates, made on the GPU from the GPU solver's (no positions leave the GPU
//! for it); the meshes are each material's iso-surface with shadows (`render --offline`).

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use glam::{Vec3, Vec3A};

use super::Session;
use crate::gpu::{GpuContext, GpuError};
use crate::render::camera::Camera;
use crate::render::gpu_volume::GpuVolume;
use crate::render::mesh::MeshRenderer;
use crate::render::volume::Volume;
use crate::render::{Offscreen, RenderSettings, Solids, VolumeRenderer};
use crate::sim::gpu::GpuSolver;
use crate::sim::{Params, Simulation};
use crate::surface::{FieldSettings, SurfaceMesh};

/// How a session draws its frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PictureKind {
    /// The slice renderer (Tamura et al. 2006).
    Slices,
    /// Each material's iso-surface mesh with diffuse and specular light and shadows.
    Meshes,
}

/// Milliseconds of one frame's four stages, named by [`Picture::stages`].
pub type StageTimes = [f64; 4];

/// A renderer of one size on one GPU, and what it last drew.
pub struct Picture {
    ctx: Arc<GpuContext>,
    draw: Draw,
    /// The GPU-made volume's passes, for the GPU solver of this generation.
    gpu_volume: Option<(GpuVolume, u64)>,
    /// The simulation changed since the volume or the meshes were last made.
    stale: bool,
    /// The sphere and the floor of the state [`Picture::prepare_volume`] made last.
    prepared: Solids,
}

enum Draw {
    // Boxed: each renderer holds many pipelines and textures.
    Slices(Box<VolumeRenderer>),
    Meshes {
        renderer: Box<MeshRenderer>,
        field: FieldSettings,
    },
}

impl Picture {
    /// A picture of `kind` for targets of `width` × `height` in [`crate::render::FORMAT`].
    pub fn new(
        ctx: Arc<GpuContext>,
        kind: PictureKind,
        width: u32,
        height: u32,
    ) -> Result<Self, GpuError> {
        let draw = match kind {
            PictureKind::Slices => {
                Draw::Slices(Box::new(VolumeRenderer::new(&ctx, width, height)?))
            }
            PictureKind::Meshes => Draw::Meshes {
                renderer: Box::new(MeshRenderer::new(&ctx, width, height)?),
                field: FieldSettings::default(),
            },
        };
        Ok(Self {
            ctx,
            draw,
            gpu_volume: None,
            stale: true,
            prepared: Solids::default(),
        })
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    pub fn kind(&self) -> PictureKind {
        match self.draw {
            Draw::Slices(_) => PictureKind::Slices,
            Draw::Meshes { .. } => PictureKind::Meshes,
        }
    }

    /// The four timed stages of a frame, as stats.csv names them.
    pub fn stages(&self) -> [&'static str; 4] {
        match self.draw {
            Draw::Slices(_) => ["upload", "gradient", "slices", "readback"],
            // "surface": field and marching cubes; "shadow": the upload and the shadow map.
            Draw::Meshes { .. } => ["surface", "shadow", "draw", "readback"],
        }
    }

    /// New target size (0 × 0, a minimised window: nothing changes).
    pub fn resize(&mut self, width: u32, height: u32) {
        match &mut self.draw {
            Draw::Slices(r) => r.resize(&self.ctx, width, height),
            Draw::Meshes { renderer, .. } => renderer.resize(&self.ctx, width, height),
        }
    }

    /// How the meshes are reconstructed (a slice picture has none to make).
    pub fn set_surface_settings(&mut self, settings: FieldSettings) {
        if let Draw::Meshes { field, .. } = &mut self.draw {
            *field = settings;
        }
        self.stale = true;
    }

    /// Makes the volume or the meshes again at the next frame (what the simulation shows
    /// changed some other way than by stepping).
    pub fn mark_stale(&mut self) {
        self.stale = true;
    }
}

/// A finished frame as a window draws it: what the picture needs of the simulation, and
/// what the panel says of its pace, copied out of the session, so that drawing does not hold
/// the session while the live viewer's simulation thread goes on.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Frames completed (this is the state after frame `frame - 1`).
    pub frame: u64,
    pub time_s: f64,
    pub steps: u64,
    pub pos: Vec<Vec3A>,
    pub material: Vec<u8>,
    pub params: Params,
    pub spacing_m: f32,
    /// Wall-clock ms the last frame's steps took.
    pub frame_sim_ms: f64,
    pub steps_per_frame: u64,
    pub beads: usize,
    /// The slices' volume of these beads and its normals, when made ahead
    /// ([`Snapshot::make_volume`]).
    pub volume: Option<(Volume, Vec<u8>)>,
    /// The session's camera at this frame (a replay's keyframes move it).
    pub camera: Camera,
    /// The stability bound of the springs as they are.
    pub bound: crate::sim::stability::StabilityBound,
}

impl Snapshot {
    /// Makes the slices' volume of the beads and its normals on the CPU (the gradient
    /// pass's twin), so that drawing the snapshot only uploads them.
    pub fn make_volume(&mut self) {
        let volume = bead_volume(&self.pos, &self.material, &self.params, self.spacing_m);
        let normals = crate::render::volume::volume_gradient(&volume);
        self.volume = Some((volume, normals));
    }
}

/// The slices' density volume of beads at `spacing_m` on the histogram's cells
/// ([`Volume::of_beads`]).
fn bead_volume(pos: &[Vec3A], material: &[u8], params: &Params, spacing_m: f32) -> Volume {
    let beads = crate::render::BeadView {
        pos,
        material,
        params,
    };
    Volume::of_beads(&beads, spacing_m)
}

/// What the renderer draws of a simulation: its positions, materials and parameters.
impl<'a> From<&'a Simulation> for crate::render::BeadView<'a> {
    fn from(sim: &'a Simulation) -> Self {
        Self {
            pos: &sim.state.pos,
            material: &sim.material,
            params: &sim.params,
        }
    }
}

/// Bead positions and what colours them, borrowed from a session.
struct Beads<'a> {
    pos: &'a [Vec3A],
    material: &'a [u8],
    params: &'a Params,
    spacing_m: f32,
    looks: &'a [(Vec3, f32)],
}

fn material_looks(scene: &crate::scene::Scene) -> Vec<(Vec3, f32)> {
    (0..scene.materials.len())
        .map(|m| {
            (
                Vec3::from(scene.material_color(m)),
                scene.material_opacity(m),
            )
        })
        .collect()
}

impl Picture {
    /// Makes the slices' volume of `snap` (its density and its normals, uploaded when the
    /// snapshot has them made, else made here) for the next [`Picture::draw_volume`],
    /// without drawing: a slow GPU spreads a new state's work over two frames. Returns the
    /// upload's and the gradient's ms. Slice pictures only.
    pub fn prepare_volume(&mut self, snap: &Snapshot) -> anyhow::Result<[f64; 2]> {
        let Draw::Slices(renderer) = &mut self.draw else {
            anyhow::bail!("only a slice picture draws in parts");
        };
        let t = Instant::now();
        match &snap.volume {
            Some((volume, normals)) => {
                renderer.upload_volume_with_normals(&self.ctx, volume, normals)?;
            }
            None => {
                let volume = bead_volume(&snap.pos, &snap.material, &snap.params, snap.spacing_m);
                renderer.upload_volume(&self.ctx, &volume)?;
            }
        }
        let upload_ms = t.elapsed().as_secs_f64() * 1e3;
        let gradient_ms = renderer.update_normals(&self.ctx)?;
        self.prepared = Solids::of(&snap.params);
        self.stale = false;
        Ok([upload_ms, gradient_ms])
    }

    /// Draws the volume made last by [`Picture::prepare_volume`] with `camera`; returns
    /// the slices' ms. With a `layer`, a render scale below 1 draws the solids into
    /// `target` at full resolution and the volume into the layer
    /// ([`crate::render::VolumeRenderer::render_layered`]).
    pub fn draw_volume(
        &mut self,
        target: &wgpu::TextureView,
        layer: Option<&wgpu::TextureView>,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> anyhow::Result<f64> {
        let Draw::Slices(renderer) = &mut self.draw else {
            anyhow::bail!("only a slice picture draws in parts");
        };
        renderer.update_view(&self.ctx, camera, &self.prepared, settings);
        Ok(renderer
            .render_layered(&self.ctx, target, layer, settings)?
            .slices_ms)
    }

    /// The pixels the volume may cover in the last frame drawn in parts, where it was
    /// drawn layered: [`crate::render::VolumeRenderer::cover`].
    pub fn cover(&self) -> Option<[u32; 4]> {
        match &self.draw {
            Draw::Slices(renderer) => renderer.cover(),
            Draw::Meshes { .. } => None,
        }
    }

    /// Draws `beads`; `gpu` is the GPU solver that holds the same state, with its
    /// generation, whose buffers the volume is made from when it runs on this device.
    fn draw_beads(
        &mut self,
        target: &wgpu::TextureView,
        beads: &Beads<'_>,
        gpu: Option<(&GpuSolver, u64)>,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> anyhow::Result<StageTimes> {
        let ctx = &self.ctx;
        let solids = Solids::of(beads.params);
        let spacing = beads.spacing_m;
        let t = Instant::now();
        let times = match &mut self.draw {
            Draw::Slices(renderer) => {
                // When the GPU simulates on this device, the volume is made there.
                match gpu {
                    Some((g, generation)) if Arc::ptr_eq(g.context(), ctx) => {
                        if self.gpu_volume.as_ref().map(|v| v.1) != Some(generation) {
                            self.gpu_volume = Some((GpuVolume::new(ctx, g)?, generation));
                            self.stale = true;
                        }
                        if let (true, Some((v, _))) = (self.stale, &self.gpu_volume) {
                            v.build(ctx, g, renderer, spacing)?;
                        }
                    }
                    _ if self.stale => {
                        let volume = bead_volume(beads.pos, beads.material, beads.params, spacing);
                        renderer.upload_volume(ctx, &volume)?;
                    }
                    _ => {}
                }
                renderer.update_view(ctx, camera, &solids, settings);
                let upload_ms = t.elapsed().as_secs_f64() * 1e3;
                let ft = renderer.render(ctx, target, settings)?;
                [upload_ms, ft.gradient_ms, ft.slices_ms, 0.0]
            }
            Draw::Meshes { renderer, field } => {
                // Clipped at the floor, as `export` writes them.
                let field = FieldSettings {
                    floor_m: beads.params.floor.map(|f| f.height_m),
                    ..*field
                };
                let surfaces = crate::surface::surfaces(
                    beads.pos,
                    beads.material,
                    beads.looks.len(),
                    spacing,
                    &field,
                );
                let surface_ms = t.elapsed().as_secs_f64() * 1e3;
                let t = Instant::now();
                let meshes: Vec<(&SurfaceMesh, Vec3, f32)> = surfaces
                    .iter()
                    .map(|s| {
                        let (color, opacity) = beads.looks[s.material as usize];
                        (&s.mesh, color, opacity)
                    })
                    .collect();
                renderer.update(ctx, &meshes, camera, &solids, settings);
                let upload_ms = t.elapsed().as_secs_f64() * 1e3;
                let ft = renderer.render(ctx, target, settings)?;
                [surface_ms, upload_ms + ft.shadow_ms, ft.draw_ms, 0.0]
            }
        };
        self.stale = false;
        Ok(times)
    }
}

impl Session {
    /// Gives the session a picture to draw (the old one, if any, is returned).
    pub fn set_picture(&mut self, picture: Option<Picture>) -> Option<Picture> {
        let old = std::mem::replace(&mut self.picture, picture);
        if let Some(p) = &mut self.picture {
            p.gpu_volume = None;
            p.stale = true;
        }
        old
    }

    /// Takes the picture away (to give it to another session of the same window).
    pub fn take_picture(&mut self) -> Option<Picture> {
        self.set_picture(None)
    }

    pub fn picture(&self) -> Option<&Picture> {
        self.picture.as_ref()
    }

    pub fn picture_mut(&mut self) -> Option<&mut Picture> {
        self.picture.as_mut()
    }

    /// Draws the current state into `target` (a view of a [`crate::render::FORMAT`]
    /// texture of the picture's size) with the session's camera; returns the stages' ms
    /// (the readback's is 0: see [`Session::draw_image`]).
    pub fn draw(
        &mut self,
        target: &wgpu::TextureView,
        settings: &RenderSettings,
    ) -> anyhow::Result<StageTimes> {
        let Some(pic) = &mut self.picture else {
            anyhow::bail!("the session has no picture to draw");
        };
        // The CPU copy's parameters are current at every frame's end (the GPU's state comes
        // down for the blow-up guard), so the sphere is where the solver left it.
        let colors = material_looks(&self.scene);
        let beads = Beads {
            pos: &self.sim.state.pos,
            material: &self.sim.material,
            params: &self.sim.params,
            spacing_m: self.body.spacing_m,
            looks: &colors,
        };
        let gpu = self.gpu.as_ref().map(|g| (g, self.gpu_generation));
        pic.draw_beads(target, &beads, gpu, &self.camera, settings)
    }

    /// The state of the frame completed last, copied out for drawing elsewhere
    /// ([`Picture::prepare_volume`]); `&mut` for the bound's cache.
    pub fn snapshot(&mut self) -> Snapshot {
        let bound = self.sim.current_bound();
        let s = &self.sim;
        Snapshot {
            frame: self.frame,
            time_s: s.time_s,
            steps: s.steps,
            pos: s.state.pos.clone(),
            material: s.material.clone(),
            params: s.params,
            spacing_m: self.body.spacing_m,
            frame_sim_ms: self.last_frame_sim_ms,
            steps_per_frame: self.steps_per_frame(),
            beads: s.beads(),
            volume: None,
            camera: self.camera,
            bound,
        }
    }

    /// Draws the current state into `target` and reads it back (the readback's ms in the
    /// fourth stage).
    pub fn draw_image(
        &mut self,
        target: &Offscreen,
        settings: &RenderSettings,
    ) -> anyhow::Result<(image::RgbaImage, StageTimes)> {
        let mut times = self.draw(&target.view, settings)?;
        let t = Instant::now();
        let ctx = self
            .picture
            .as_ref()
            .map(|p| p.ctx.clone())
            .context("the session has no picture to read")?;
        let img = target.read(&ctx)?;
        times[3] = t.elapsed().as_secs_f64() * 1e3;
        Ok((img, times))
    }
}
