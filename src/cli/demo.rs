//! `springbead` alone: the bunny demo.

use std::path::Path;

use super::render::{RenderJob, render};
use super::sim::{SimJob, print_summary, simulate};
use super::view::open;
use crate::output::OutputError;
use crate::scene::registry;
use crate::session::{Backend, Setup};
use crate::sim::gpu::GpuContext;
use crate::viewer::app::ViewOptions;

/// The sphere's speed towards the bunny, m/s.
const PUSH: f32 = 0.6;

/// The bunny demo: in a window when there is a display; else (or when the window cannot
/// open) 30 frames rendered headless into `springbead-demo/`; without a GPU that can draw
/// them, the same run simulated alone and its summary printed.
pub(super) fn run() -> anyhow::Result<()> {
    let display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    let out = Path::new("springbead-demo");
    if display {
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
            Err(e) => log::warn!(
                "{e:#}: rendering the bunny demo headless into {}/ instead",
                out.display()
            ),
        }
    } else {
        log::info!(
            "no display: rendering the bunny demo headless into {}/",
            out.display()
        );
    }
    let job = RenderJob {
        frames: 30,
        slices: 96,
        sphere_push: Some(PUSH),
        ..RenderJob::default()
    };
    // Pictures where the GPU can draw them; where it cannot (no adapter, or one that lacks
    // what the renderer needs), one line and the simulation without them.
    let drawn = match GpuContext::new() {
        Ok(_) => render(registry::scene("bunny")?, &job, out, false),
        Err(e) => Err(e.into()),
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
        Err(e) => {
            log::warn!("{e:#}: no pictures; simulating the bunny demo without them");
            let sim = SimJob {
                sphere_push: Some(PUSH),
                ..SimJob::steps(2500)
            };
            let summary = simulate(registry::scene("bunny")?, &sim)?;
            print_summary(&summary, true)
        }
    }
}
