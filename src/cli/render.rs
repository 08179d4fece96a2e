//! `springbead render`: frames drawn headless, PNGs and stats.csv.

use std::path::Path;

use anyhow::bail;
use clap::Args;

use super::{
    BACKEND_HELP, BodyArgs, OutArgs, check_frame_time, check_ranges, check_sphere_push, load_scene,
};
use crate::body;
use crate::output::{OutputDir, Progress};
use crate::render::{Capture, mesh::MeshCapture, save_png};
use crate::scene::Scene;
use crate::session::{Backend, guard_gpu, push_velocity};
use crate::sim::Simulation;
use crate::sim::gpu::{GpuContext, GpuSolver};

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
    /// Draw each material's iso-surface mesh (marching cubes) with diffuse and specular
    /// light and shadows, instead of the volume slices (--slices and --opacity unused).
    #[arg(long)]
    offline: bool,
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
/// `--force`).
pub(super) fn render(scene: Scene, job: &RenderJob, out: &Path, force: bool) -> anyhow::Result<()> {
    job.check()?;
    let dir = OutputDir::create("--out", out, force)?;
    let built = body::build(&scene)?;
    let mut sim = Simulation::for_scene(&scene, &built, scene.solver.integrator)?;
    if let Some(speed) = job.sphere_push {
        let mut p = sim.params;
        let Some(sphere) = p.sphere.as_mut() else {
            bail!("--sphere-push: scene `{}` has no sphere", scene.name);
        };
        sphere.velocity_m_per_s = push_velocity(sphere.center_m, &built.positions, speed);
        sim.set_params(p)?;
    }
    let ctx = std::sync::Arc::new(
        GpuContext::new().map_err(|e| anyhow::anyhow!("render needs a GPU adapter: {e}"))?,
    );
    log::info!(
        "rendering on {} ({}, {})",
        ctx.adapter.name,
        ctx.adapter.backend,
        ctx.adapter.device_type
    );
    let mut solver = match job.backend.simulates_on(&ctx) {
        false => None,
        true => Some(GpuSolver::new(ctx.clone(), &sim)?),
    };
    let volume_of = |s: &Option<GpuSolver>| match s {
        Some(s) if !job.offline => crate::render::gpu_volume::GpuVolume::new(&ctx, s).map(Some),
        _ => Ok(None),
    };
    let mut gpu_volume = volume_of(&solver)?;
    // The slice renderer, or with --offline the mesh renderer; the rest of the frame loop
    // (simulation, PNG, stats.csv) is the same for both.
    let mut pictures = if job.offline {
        Pictures::Meshes(MeshCapture::new(&ctx, &scene, job.width, job.height)?)
    } else {
        let mut c = Capture::new(&ctx, &scene, job.width, job.height, job.slices)?;
        c.settings.opacity = job.opacity;
        Pictures::Slices(c)
    };
    let stages = pictures.stages();
    let mut stats = vec![format!(
        "frame,sim_time_s,beads,springs_cut,ms_sim,ms_render,{}",
        stages.map(|s| format!("ms_{s}")).join(",")
    )];
    let substeps = sim.substeps_per_frame(job.frame_time_s) as u64;
    let mut progress = Progress::new("render: frames", job.frames as u64);
    let mut totals = [0.0f64; 4];
    let mut halted = None;
    let mut written = 0;
    for f in 0..job.frames {
        let t = std::time::Instant::now();
        if f > 0 {
            match &mut solver {
                Some(s) => {
                    s.run(substeps)?;
                    // The CPU's blow-up guard, once a frame; the volume reads the new
                    // solver's buffers.
                    if guard_gpu(s, &mut sim)? {
                        gpu_volume = volume_of(&solver)?;
                    }
                }
                None => sim.run(substeps),
            }
            if let Some(why) = sim.halted() {
                halted = Some(format!("frame {f}: {why}"));
                break;
            }
        }
        let ms_sim = t.elapsed().as_secs_f64() * 1e3;
        let (img, mut times) = match (&mut pictures, &solver, &gpu_volume) {
            // When the GPU simulates, its positions go to the slices without leaving the GPU.
            (Pictures::Slices(capture), Some(s), Some(v)) => {
                let clock = s.download_clock()?;
                sim.time_s = s.time_s;
                sim.springs_cut = clock.springs_cut as u64 / 2;
                let (img, t) = capture.frame_gpu(&ctx, s, v, built.spacing_m)?;
                (
                    img,
                    [t.upload_ms, t.gradient_ms, t.slices_ms, t.readback_ms],
                )
            }
            (Pictures::Slices(capture), _, _) => {
                let (img, t) = capture.frame(&ctx, &sim, built.spacing_m)?;
                (
                    img,
                    [t.upload_ms, t.gradient_ms, t.slices_ms, t.readback_ms],
                )
            }
            // The surface is extracted on the CPU: the GPU's positions come down first.
            (Pictures::Meshes(capture), s, _) => {
                if let Some(s) = s {
                    s.download_into(&mut sim)?;
                }
                let (img, t) = capture.frame(&ctx, &sim, built.spacing_m)?;
                (
                    img,
                    [
                        t.surface_ms,
                        t.upload_ms + t.shadow_ms,
                        t.draw_ms,
                        t.readback_ms,
                    ],
                )
            }
        };
        let t = std::time::Instant::now();
        save_png(&img, &dir.path().join(format!("frame_{f:05}.png")))?;
        written += 1;
        times[3] += t.elapsed().as_secs_f64() * 1e3;
        let ms_render: f64 = times.iter().sum();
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

/// What `render` draws with.
enum Pictures {
    Slices(Capture),
    Meshes(MeshCapture),
}

impl Pictures {
    /// The four timed stages of a frame, as stats.csv names them.
    fn stages(&self) -> [&'static str; 4] {
        match self {
            Pictures::Slices(_) => ["upload", "gradient", "slices", "readback"],
            // "surface": field and marching cubes; "shadow": the upload and the shadow map.
            Pictures::Meshes(_) => ["surface", "shadow", "draw", "readback"],
        }
    }
}
