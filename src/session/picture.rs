//! What a session draws: its optional [`Picture`], drawn by [`Session::draw`] into any
//! `wgpu::TextureView` (the window's frame, or an [`Offscreen`] target read back as a PNG).
//!
//! The slices show the bead density made on the CPU from the session's positions or, when
//! the GPU simulates, made on the GPU from the GPU solver's (no positions leave the GPU
//! for it); the meshes are each material's iso-surface with shadows (`render --offline`).

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use glam::Vec3;

use super::Session;
use crate::render::gpu_volume::GpuVolume;
use crate::render::mesh::MeshRenderer;
use crate::render::{Offscreen, RenderSettings, Solids, VolumeRenderer};
use crate::sim::gpu::{GpuContext, GpuError};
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
}

enum Draw {
    Slices(VolumeRenderer),
    Meshes {
        renderer: MeshRenderer,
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
            PictureKind::Slices => Draw::Slices(VolumeRenderer::new(&ctx, width, height)?),
            PictureKind::Meshes => Draw::Meshes {
                renderer: MeshRenderer::new(&ctx, width, height)?,
                field: FieldSettings::default(),
            },
        };
        Ok(Self {
            ctx,
            draw,
            gpu_volume: None,
            stale: true,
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
        let ctx = &pic.ctx;
        // The CPU copy's parameters are current at every frame's end (the GPU's state comes
        // down for the blow-up guard), so the sphere is where the solver left it.
        let solids = Solids::of(&self.sim.params);
        let spacing = self.body.spacing_m;
        let t = Instant::now();
        let times = match &mut pic.draw {
            Draw::Slices(renderer) => {
                // When the GPU simulates on this device, the volume is made there.
                match &self.gpu {
                    Some(g) if Arc::ptr_eq(g.context(), ctx) => {
                        let generation = self.gpu_generation;
                        if pic.gpu_volume.as_ref().map(|v| v.1) != Some(generation) {
                            pic.gpu_volume = Some((GpuVolume::new(ctx, g)?, generation));
                            pic.stale = true;
                        }
                        if let (true, Some((v, _))) = (pic.stale, &pic.gpu_volume) {
                            v.build(ctx, g, renderer, spacing)?;
                        }
                    }
                    _ if pic.stale => renderer.upload_beads(ctx, &self.sim, spacing)?,
                    _ => {}
                }
                renderer.update_view(ctx, &self.camera, &solids, settings);
                let upload_ms = t.elapsed().as_secs_f64() * 1e3;
                let ft = renderer.render(ctx, target, settings)?;
                [upload_ms, ft.gradient_ms, ft.slices_ms, 0.0]
            }
            Draw::Meshes { renderer, field } => {
                let surfaces = crate::surface::surfaces(
                    &self.sim.state.pos,
                    &self.sim.material,
                    self.scene.materials.len(),
                    spacing,
                    field,
                );
                let surface_ms = t.elapsed().as_secs_f64() * 1e3;
                let t = Instant::now();
                let meshes: Vec<(&SurfaceMesh, Vec3, f32)> = surfaces
                    .iter()
                    .map(|s| {
                        let m = s.material as usize;
                        let color = Vec3::from(self.scene.material_color(m));
                        (&s.mesh, color, self.scene.material_opacity(m))
                    })
                    .collect();
                renderer.update(ctx, &meshes, &self.camera, &solids, settings);
                let upload_ms = t.elapsed().as_secs_f64() * 1e3;
                let ft = renderer.render(ctx, target, settings)?;
                [surface_ms, upload_ms + ft.shadow_ms, ft.draw_ms, 0.0]
            }
        };
        pic.stale = false;
        Ok(times)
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
