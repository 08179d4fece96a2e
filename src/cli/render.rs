//! `springbead render`: frames drawn headless, PNGs and stats.csv.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::bail;
use clap::Args;

use super::{
    BACKEND_HELP, BodyArgs, OutArgs, check_frame_time, check_ranges, check_sphere_push, load_scene,
};
use crate::output::{OutputDir, Progress};
use crate::render::{Offscreen, RenderSettings, save_png};
use crate::scene::Scene;
use crate::session::{Backend, Picture, PictureKind, Session, Setup};
use crate::sim::gpu::GpuContext;

#[derive(Args)]
pub(super) struct RenderArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// Frames to write (the first shows the body as built).
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().frames)]
    frames: u32,
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().width)]
    width: u32,
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().height)]
    height: u32,
    /// Slices through the volume.
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().slices)]
    slices: u32,
    /// Opacity scale of the transfer function.
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().opacity)]
    opacity: f32,
    /// Simulated seconds between frames.
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().frame_time_s)]
    frame_time: f32,
    #[arg(long, value_enum, default_value_t = Backend::Cpu, help = BACKEND_HELP)]
    backend: Backend,
    /// Drive the scene's sphere at this speed (m/s) towards the body's centre.
    #[arg(long, allow_negative_numbers = true)]
    sphere_push: Option<f32>,
    /// Draw each material's surface mesh (splashsurf_lib, see --smoothing-length) with diffuse and specular
    /// light and shadows, instead of the volume slices (--slices and --opacity unused).
    #[arg(long)]
    offline: bool,
    #[command(flatten)]
    surface: super::export::SurfaceArgs,
    #[command(flatten)]
    out: OutArgs,
}

/// What to render of a scene: the command's options.
#[derive(Clone, Debug)]
pub(super) struct RenderJob {
    pub frames: u32,
    pub width: u32,
    pub height: u32,
    pub slices: u32,
    pub opacity: f32,
    pub frame_time_s: f32,
    pub backend: Backend,
    pub sphere_push: Option<f32>,
    pub offline: bool,
    /// How `offline` reconstructs the surfaces.
    pub surface: crate::surface::FieldSettings,
}

impl Default for RenderJob {
    fn default() -> Self {
        Self {
            frames: 1,
            width: 640,
            height: 360,
            slices: 128,
            opacity: 1.0,
            frame_time_s: 1.0 / 30.0,
            backend: Backend::Cpu,
            sphere_push: None,
            offline: false,
            surface: Default::default(),
        }
    }
}

pub(super) fn run(args: &RenderArgs) -> anyhow::Result<()> {
    let job = RenderJob {
        frames: args.frames,
        width: args.width,
        height: args.height,
        slices: args.slices,
        opacity: args.opacity,
        frame_time_s: args.frame_time,
        backend: args.backend,
        sphere_push: args.sphere_push,
        offline: args.offline,
        surface: args.surface.settings()?,
    };
    job.check()?;
    render(load_scene(&args.body)?, &job, &args.out.out, args.out.force)
}

impl RenderJob {
    pub fn check(&self) -> anyhow::Result<()> {
        check_ranges(&[
            ("--width", self.width, 16, 8192),
            ("--height", self.height, 16, 8192),
            ("--slices", self.slices, 1, 4096),
        ])?;
        if !(self.opacity.is_finite() && (0.01..=100.0).contains(&self.opacity)) {
            bail!(
                "--opacity {}: out of range (allowed: 0.01 to 100)",
                self.opacity
            );
        }
        check_frame_time(self.frame_time_s)?;
        if let Some(speed) = self.sphere_push {
            check_sphere_push(speed)?;
        }
        Ok(())
    }
}

/// Renders `job` of `scene` into the folder `out` (see [`OutputDir`]; `force` as
/// `--force`): a session with a picture, drawn after every frame into an offscreen target.
pub(super) fn render(scene: Scene, job: &RenderJob, out: &Path, force: bool) -> anyhow::Result<()> {
    job.check()?;
    let dir = OutputDir::create("--out", out, force)?;
    let ctx = Arc::new(
        GpuContext::new().map_err(|e| anyhow::anyhow!("render needs a GPU adapter: {e}"))?,
    );
    log::info!(
        "rendering on {} ({}, {})",
        ctx.adapter.name,
        ctx.adapter.backend,
        ctx.adapter.device_type
    );
    let setup = Setup {
        backend: job.backend,
        frame_time_s: job.frame_time_s,
        ..Setup::for_scene(&scene.name)
    };
    let gpu = job.backend.simulates_on(&ctx).then(|| ctx.clone());
    let mut session = Session::with_scene(&setup, None, scene, gpu)?;
    if let Some(speed) = job.sphere_push {
        // The push lasts until the last frame written.
        session.push_sphere(speed, u64::from(job.frames.saturating_sub(1)).max(1))?;
    }
    let kind = if job.offline {
        PictureKind::Meshes
    } else {
        PictureKind::Slices
    };
    let mut picture = Picture::new(ctx.clone(), kind, job.width, job.height)?;
    picture.set_surface_settings(job.surface);
    session.set_picture(Some(picture));
    let target = Offscreen::new(&ctx, job.width, job.height)?;
    let settings = RenderSettings {
        slices: job.slices,
        opacity: job.opacity,
        ..RenderSettings::for_scene(&session.scene)
    };
    let stages = session.picture().map_or([""; 4], Picture::stages);
    let mut stats = vec![format!(
        "frame,sim_time_s,beads,springs_cut,ms_sim,ms_render,{}",
        stages.map(|s| format!("ms_{s}")).join(",")
    )];
    let mut progress = Progress::new("render: frames", job.frames as u64);
    let mut totals = [0.0f64; 4];
    let mut halted = None;
    let mut written = 0;
    for f in 0..job.frames {
        let t = Instant::now();
        if f > 0
            && let Err(e) = session.step_frame()
        {
            match session.sim.halted() {
                Some(why) => {
                    halted = Some(format!("frame {f}: {why}"));
                    break;
                }
                None => return Err(e),
            }
        }
        let ms_sim = t.elapsed().as_secs_f64() * 1e3;
        let (img, mut times) = session.draw_image(&target, &settings)?;
        let t = Instant::now();
        save_png(&img, &dir.path().join(format!("frame_{f:05}.png")))?;
        written += 1;
        times[3] += t.elapsed().as_secs_f64() * 1e3;
        let ms_render: f64 = times.iter().sum();
        let sim = &session.sim;
        stats.push(format!(
            "{f},{:.6},{},{},{ms_sim:.3},{ms_render:.3},{}",
            sim.time_s,
            sim.beads(),
            sim.springs_cut,
            times.map(|t| format!("{t:.3}")).join(",")
        ));
        for (total, t) in totals.iter_mut().zip(times) {
            *total += t;
        }
        progress.inc(1);
    }
    drop(progress);
    crate::output::write_lines(dir.path(), "stats.csv", &stats)?;
    dir.finish()?;
    if let Some(why) = halted {
        bail!(
            "{why} (wrote frames 0 to {} to {})",
            written.max(1) - 1,
            out.display()
        );
    }
    let n = job.frames.max(1) as f64;
    let per_stage: Vec<String> = stages
        .iter()
        .zip(totals)
        .map(|(s, t)| format!("{s} {:.1} ms", t / n))
        .collect();
    log::info!(
        "wrote {} frames to {}: per frame {}",
        job.frames,
        out.display(),
        per_stage.join(", ")
    );
    Ok(())
}
