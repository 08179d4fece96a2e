//! `springbead replay`: a replay file played headless.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context as _, bail};
use clap::Args;

use super::render::FrameFiles;
use super::{BACKEND_HELP, check_ranges};
use crate::gpu::GpuContext;
use crate::output::OutputDir;
use crate::render::{Offscreen, RenderSettings};
use crate::session::{Backend, Picture, PictureKind, Replay, Session, gpu_for};

#[derive(Args)]
pub(super) struct ReplayArgs {
    /// The replay file (.toml; see README, "Replays").
    file: PathBuf,
    /// Output folder for frames, stats.csv, summary.json, state.bin and material.u8
    /// (written beside it under a temporary name, renamed to DIR when complete). Without it
    /// only the summary is printed.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an existing output folder even when it holds files springbead did not
    /// write (that folder is kept beside it under another name, never deleted).
    #[arg(long)]
    force: bool,
    /// Picture width, pixels.
    #[arg(long, allow_negative_numbers = true, default_value_t = 640)]
    width: u32,
    /// Picture height, pixels.
    #[arg(long, allow_negative_numbers = true, default_value_t = 360)]
    height: u32,
    /// Slices through the volume.
    #[arg(long, allow_negative_numbers = true, default_value_t = 128)]
    slices: u32,
    /// Write every K-th frame's picture (snapshots are always written).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1)]
    every: u64,
    /// No pictures at all (stats, summary and state only; needs no GPU).
    #[arg(long)]
    no_frames: bool,
    /// Draw each material's surface mesh with light and shadows instead of the slices.
    #[arg(long)]
    offline: bool,
    /// Instead of the replay's `backend` (see --help for the meanings).
    #[arg(long, value_enum, long_help = BACKEND_HELP)]
    backend: Option<Backend>,
    /// Beads, instead of the replay's (or its scene's) count.
    #[arg(long, allow_negative_numbers = true)]
    beads: Option<u32>,
    /// Print the summary as one JSON line.
    #[arg(long)]
    json: bool,
}

pub(super) fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    check_ranges(&[
        ("--width", args.width, 16, 8192),
        ("--height", args.height, 16, 8192),
        ("--slices", args.slices, 1, 4096),
    ])?;
    if args.every == 0 {
        bail!("--every 0: out of range (allowed: 1 or more)");
    }
    let mut replay = Replay::from_file(&args.file)?;
    if let Some(b) = args.backend {
        replay.setup.backend = b;
    }
    if let Some(n) = args.beads {
        replay.setup.beads = Some(n);
    }
    let dir = args
        .out
        .as_deref()
        .map(|out| OutputDir::create("--out", out, args.force))
        .transpose()?;
    let file = args.file.display().to_string();
    let gpu = gpu_for(replay.setup.backend).with_context(|| format!("{file}: backend"))?;
    let mut session = Session::for_replay(&replay, gpu.clone()).with_context(|| file.clone())?;
    let pictures = dir.is_some() && !args.no_frames;
    let render_ctx = match (&gpu, pictures) {
        (_, false) => None,
        (Some(ctx), true) => Some(ctx.clone()),
        (None, true) => Some(Arc::new(GpuContext::new().map_err(|e| {
            anyhow::anyhow!("pictures need a GPU adapter ({e}); give --no-frames for stats only")
        })?)),
    };
    // The session draws each wanted frame into this target.
    let target = match &render_ctx {
        Some(ctx) => {
            let kind = if args.offline {
                PictureKind::Meshes
            } else {
                PictureKind::Slices
            };
            let picture = Picture::new(ctx.clone(), kind, args.width, args.height)?;
            session.set_picture(Some(picture));
            Some(Offscreen::new(ctx, args.width, args.height)?)
        }
        None => None,
    };
    let settings = RenderSettings {
        slices: args.slices,
        ..RenderSettings::for_scene(&session.scene)
    };
    let picture = target.as_ref().map(|t| (t, settings));
    let mut files = FrameFiles::new(dir.as_ref().map(OutputDir::path), picture, args.every);
    let end = session
        .run(replay.frames, &mut files, "replay: frames")
        .with_context(|| file.clone())?;
    let summary = session.summary();
    if let (Some(dir), Some(out)) = (dir, &args.out) {
        files.write_stats()?;
        crate::output::write_lines(
            dir.path(),
            "summary.json",
            &[serde_json::to_string_pretty(&summary)?],
        )?;
        crate::output::write_file(&dir.path().join("state.bin"), &session.state_bytes())?;
        // Which material each bead is, for reading state.bin with the summary's masses.
        crate::output::write_file(&dir.path().join("material.u8"), &session.sim.material)?;
        dir.finish()?;
        log::info!(
            "played {} frames of {}: wrote {}",
            session.frame,
            file,
            out.display()
        );
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    match end.halted {
        Some(why) => bail!("{file}: {why}"),
        None => Ok(()),
    }
}
