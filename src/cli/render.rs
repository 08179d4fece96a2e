//! `springbead render`: frames drawn headless, PNGs and stats.csv.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::session::{FrameSink, FromFrame};

use anyhow::bail;
use clap::Args;

use super::export::{FRAMES_HELP, parse_frames};
use super::{
    BACKEND_HELP, BodyArgs, OutArgs, SolverArgs, check_frame_time, check_ranges, check_sphere_push,
    load_scene,
};
use crate::gpu::GpuContext;
use crate::output::OutputDir;
use crate::render::{Offscreen, RenderSettings, save_png};
use crate::scene::Scene;
use crate::session::{Backend, Picture, PictureKind, Session, Setup};

#[derive(Args)]
pub(super) struct RenderArgs {
    #[command(flatten)]
    body: BodyArgs,
    #[command(flatten)]
    solver: SolverArgs,
    #[arg(long, value_name = "N|A..B", default_value = "1", help = FRAMES_HELP)]
    frames: String,
    /// Picture width, pixels.
    #[arg(long, allow_negative_numbers = true, default_value_t = RenderJob::default().width)]
    width: u32,
    /// Picture height, pixels.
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
    /// The first and last frame written (see [`parse_frames`]).
    pub frames: (u32, u32),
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
            frames: (0, 0),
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
        frames: parse_frames(&args.frames)?,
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
    let mut scene = load_scene(&args.body)?;
    args.solver.apply(&mut scene)?;
    render(scene, &job, &args.out.out, args.out.force)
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
        let (first, last) = self.frames;
        if first > last || last > super::export::MAX_FRAME {
            bail!("frames {first} to {last}: out of range");
        }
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
    let (first, last) = (u64::from(job.frames.0), u64::from(job.frames.1));
    if let Some(speed) = job.sphere_push {
        // The push lasts until the last frame written.
        session.push_sphere(speed, last.max(1))?;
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
    let mut files = FrameFiles::new(Some(dir.path()), Some((&target, settings)), 1);
    // Frames 0 to `last` are simulated; `first` to `last` written.
    let mut sink = FromFrame::new(first, &mut files);
    let end = session.run(last, &mut sink, "render: frames")?;
    files.write_stats()?;
    dir.finish()?;
    if let Some(why) = end.halted {
        bail!(
            "{why} (wrote frames {first} to {} to {})",
            end.last_frame,
            out.display()
        );
    }
    log::info!(
        "wrote {} frames to {}: {:.1} ms a frame to draw",
        files.pictures,
        out.display(),
        files.render_ms / files.pictures.max(1) as f64
    );
    Ok(())
}

/// The files of a run's frames (`render`, `replay`): frame k's picture `frame_0000k.png`
/// (every `every`-th frame), each snapshot's picture and summary, and a row of stats.csv
/// for every frame, all of one state for one k.
pub(super) struct FrameFiles<'a> {
    dir: Option<PathBuf>,
    picture: Option<(&'a Offscreen, RenderSettings)>,
    every: u64,
    stats: Vec<String>,
    /// The picture a snapshot drew, of frame `.0`: that frame's own picture is the same.
    drawn: Option<(u64, image::RgbaImage)>,
    /// Frame pictures written.
    pub pictures: u64,
    /// Wall-clock ms spent drawing and writing them.
    pub render_ms: f64,
}

impl<'a> FrameFiles<'a> {
    /// Files into `dir` (none without it: the stats are kept for [`FrameFiles::write_stats`]
    /// only), pictures drawn into `picture`'s target.
    pub fn new(
        dir: Option<&Path>,
        picture: Option<(&'a Offscreen, RenderSettings)>,
        every: u64,
    ) -> Self {
        Self {
            dir: dir.map(Path::to_path_buf),
            picture,
            every: every.max(1),
            stats: vec![format!("{},ms_render", Session::STATS_HEADER)],
            drawn: None,
            pictures: 0,
            render_ms: 0.0,
        }
    }

    /// Writes stats.csv into the folder.
    pub fn write_stats(&self) -> anyhow::Result<()> {
        if let Some(dir) = &self.dir {
            crate::output::write_lines(dir, "stats.csv", &self.stats)?;
        }
        Ok(())
    }
}

impl FrameSink for FrameFiles<'_> {
    fn frame(&mut self, session: &mut Session) -> anyhow::Result<()> {
        let k = session.frame;
        let mut ms_render = 0.0;
        if let (Some(dir), Some((target, settings)), true) =
            (&self.dir, &self.picture, k.is_multiple_of(self.every))
        {
            let t = Instant::now();
            let img = match self.drawn.take() {
                Some((f, img)) if f == k => img,
                _ => session.draw_image(target, settings)?.0,
            };
            save_png(&img, &dir.join(format!("frame_{k:05}.png")))?;
            ms_render = t.elapsed().as_secs_f64() * 1e3;
            self.pictures += 1;
            self.render_ms += ms_render;
        }
        self.stats
            .push(format!("{},{ms_render:.3}", session.stats_row()));
        Ok(())
    }

    fn snapshot(&mut self, session: &mut Session, names: &[String]) -> anyhow::Result<()> {
        let Some(dir) = &self.dir else {
            return Ok(());
        };
        if let Some((target, settings)) = &self.picture {
            let (img, _) = session.draw_image(target, settings)?;
            for name in names {
                save_png(&img, &dir.join(format!("snapshot_{name}.png")))?;
            }
            self.drawn = Some((session.frame, img));
        }
        let summary = serde_json::to_string(&session.sim.summary())?;
        for name in names {
            crate::output::write_lines(
                dir,
                &format!("snapshot_{name}.json"),
                std::slice::from_ref(&summary),
            )?;
        }
        Ok(())
    }
}
