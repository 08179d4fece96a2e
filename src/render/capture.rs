//! One scene's frames into an offscreen target, for the tests that look at the renderer
//! without a session.

use std::time::Instant;

use super::gpu_volume::GpuVolume;
use super::volume::BeadView;
use super::{Camera, FrameTimes, Offscreen, RenderSettings, Solids, VolumeRenderer};
use crate::gpu::{GpuBody, GpuContext, GpuError};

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

    /// Renders the beads as they are now (a simulation's: `&sim`; `spacing_m`: the body's
    /// bead spacing) with the volume made on the CPU, and reads the picture back. A session
    /// draws the same frame ([`crate::session::Session::draw`]).
    pub fn frame<'a>(
        &mut self,
        ctx: &GpuContext,
        beads: impl Into<BeadView<'a>>,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, FrameTimes), GpuError> {
        let t = Instant::now();
        let beads = beads.into();
        self.renderer.upload_beads(ctx, &beads, spacing_m)?;
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(beads.params), &self.settings);
        self.draw_and_read(ctx, t.elapsed().as_secs_f64() * 1e3)
    }

    /// [`Capture::frame`] as the viewer draws it smaller ([`VolumeRenderer::render_layered`],
    /// at the settings' render scale): the solids at full resolution and the volume's layer
    /// (premultiplied, transparent where nothing covers), both read back.
    pub fn frame_layered<'a>(
        &mut self,
        ctx: &GpuContext,
        beads: impl Into<BeadView<'a>>,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, image::RgbaImage), GpuError> {
        let beads = beads.into();
        self.renderer.upload_beads(ctx, &beads, spacing_m)?;
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(beads.params), &self.settings);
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
    /// positions and grid (see [`super::gpu_volume`]); only the grid and the clock are read
    /// back.
    pub fn frame_gpu(
        &mut self,
        ctx: &GpuContext,
        solver: &dyn GpuBody,
        volume: &GpuVolume,
        spacing_m: f32,
    ) -> Result<(image::RgbaImage, FrameTimes), GpuError> {
        let t = Instant::now();
        volume.build(ctx, solver, &mut self.renderer, spacing_m)?;
        let params = solver.params_now()?;
        self.renderer
            .update_view(ctx, &self.camera, &Solids::of(&params), &self.settings);
        self.draw_and_read(ctx, t.elapsed().as_secs_f64() * 1e3)
    }
}
