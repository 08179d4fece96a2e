//! `springbead` alone: the bunny demo.

use std::path::Path;

use super::render::{RenderJob, render};
use super::sim::{SimJob, print_summary, simulate};
use super::view::open;
use crate::gpu::GpuContext;
use crate::output::OutputError;
use crate::scene::registry;
use crate::session::{Backend, Setup};
use crate::viewer::app::ViewOptions;

/// The sphere's speed towards the bunny, m/s.
const PUSH: f32 = 0.6;

/// The bunny demo: in a window when there is a display; else (or when the window cannot
/// open) 30 frames rendered headless into `springbead-demo/`; without a GPU adapter, said
/// first, the same run simulated alone and its summary printed.
pub(super) fn run() -> anyhow::Result<()> {
    let display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    let out = Path::new("springbead-demo");
    let why_headless = if display {
        let opts = ViewOptions {
            setup: Setup {
                backend: Backend::Auto,
                ..Setup::for_scene("bunny")
            },
            base: None,
            replay: None,
            exit_after_frames: 0,
            screenshot: None,
            size: (1280, 720),
            adaptive_quality: true,
            script: None,
        };
        match open(opts) {
            Ok(()) => return Ok(()),
            Err(e) => format!("{e:#}"),
        }
    } else {
        "no display".to_string()
    };
    // The adapter first: without one there are no pictures, and that is said before anything
    // else is.
    let adapter = GpuContext::new().map(|ctx| ctx.adapter.name.clone());
    let drawn = match adapter {
        Ok(name) => {
            log::info!(
                "{why_headless}: rendering the bunny demo headless on {name} into {}/",
                out.display()
            );
            let job = RenderJob {
                frames: (0, 29),
                slices: 96,
                sphere_push: Some(PUSH),
                ..RenderJob::default()
            };
            render(registry::scene("bunny")?, &job, out, false)
        }
        Err(e) => {
            log::warn!(
                "{why_headless}, and {e}: simulating the bunny demo without pictures (nothing is written)"
            );
            return simulate_alone();
        }
    };
    match drawn {
        Ok(()) => {
            println!(
                "springbead: wrote {}/frame_00000.png .. frame_00029.png and stats.csv (the sphere pushes into the bunny for 1 s)",
                out.display()
            );
            Ok(())
        }
        Err(e) if e.downcast_ref::<OutputError>().is_some() => Err(e),
        // An adapter that lacks what the renderer needs.
        Err(e) => {
            log::warn!("{e:#}: no pictures; simulating the bunny demo without them");
            simulate_alone()
        }
    }
}

/// The demo's run without pictures: its summary on stdout.
fn simulate_alone() -> anyhow::Result<()> {
    let sim = SimJob {
        sphere_push: Some(PUSH),
        ..SimJob::steps(2500)
    };
    let summary = simulate(registry::scene("bunny")?, &sim)?;
    print_summary(&summary, true)
}
