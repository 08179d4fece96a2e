//! `springbead view`: the window.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;

use super::{BACKEND_HELP, check_ranges};
use crate::session::{Backend, Replay, Setup};
use crate::viewer::app::ViewOptions;

#[derive(Args)]
pub(super) struct ViewArgs {
    /// A built-in scene name or a scene file (.toml).
    #[arg(long, default_value = "bunny")]
    scene: String,
    #[arg(long, allow_negative_numbers = true)]
    beads: Option<u32>,
    /// Connections per bead, for every material.
    #[arg(long, allow_negative_numbers = true)]
    connections: Option<u32>,
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    #[arg(long, value_enum, default_value_t = Backend::Auto, help = BACKEND_HELP)]
    backend: Backend,
    /// Play this replay file in the window (with the replay's own backend).
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Draw this many frames, each simulating one whole frame, then exit 0.
    #[arg(long, allow_negative_numbers = true)]
    exit_after_frames: Option<u64>,
    /// With --exit-after-frames: save the last frame of the window here (PNG).
    #[arg(long, requires = "exit_after_frames")]
    screenshot: Option<PathBuf>,
    #[arg(long, allow_negative_numbers = true, default_value_t = 1280)]
    width: u32,
    #[arg(long, allow_negative_numbers = true, default_value_t = 720)]
    height: u32,
    /// Draw at full quality always (without it the live viewer draws the slices smaller
    /// and fewer to hold the panel's frame-time target, 33 ms by default).
    #[arg(long)]
    fixed_quality: bool,
}

pub(super) fn run(args: &ViewArgs) -> anyhow::Result<()> {
    if args.exit_after_frames == Some(0) {
        bail!("--exit-after-frames 0: out of range (allowed: 1 or more)");
    }
    let replay = match &args.replay {
        Some(f) => Some(Replay::from_file(f)?),
        None => None,
    };
    open(ViewOptions {
        setup: Setup {
            backend: args.backend,
            seed: args.seed,
            beads: args.beads,
            connections: args.connections,
            ..Setup::for_scene(&args.scene)
        },
        base: None,
        replay,
        exit_after_frames: args.exit_after_frames.unwrap_or(0),
        screenshot: args.screenshot.clone(),
        size: (args.width, args.height),
        adaptive_quality: !args.fixed_quality,
        script: None,
    })
}

/// Checks the window's size and the scene before a window opens, then runs the viewer.
pub(super) fn open(opts: ViewOptions) -> anyhow::Result<()> {
    open_report(opts).map(|_| ())
}

/// [`open`], with what the run recorded.
pub(super) fn open_report(opts: ViewOptions) -> anyhow::Result<crate::viewer::app::RunReport> {
    check_ranges(&[
        ("--width", opts.size.0, 64, 8192),
        ("--height", opts.size.1, 64, 8192),
    ])?;
    opts.setup.load_scene(opts.base.as_deref())?;
    crate::viewer::app::run(opts)
}
