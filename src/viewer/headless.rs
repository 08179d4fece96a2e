//! The scripted viewer without a window (`bench interactive --headless`): the same viewer,
//! simulation thread, adaptive quality and frame code as the window's, drawing into an
//! offscreen target at the window's pace, for a machine with a GPU and no display (the
//! device script in `benches/gpu/`). No panel and no present: what it measures is the
//! simulation's pace and the frame code's cost.

use std::time::{Duration, Instant};

use anyhow::Context as _;

use super::app::{MIN_FRAME, RunReport, ViewOptions, VolumeWork, begin_phase_frame};
use crate::render::Offscreen;
use crate::session::Backend;

/// Runs `opts.script` headless; the report is the window's.
pub fn run(opts: ViewOptions) -> anyhow::Result<RunReport> {
    let script = opts
        .script
        .clone()
        .context("a headless viewer runs a script only")?;
    let ctx = crate::session::gpu_for(Backend::Gpu)?
        .context("no GPU adapter to draw with (a headless run needs one)")?;
    log::info!(
        "headless on {} ({}, {})",
        ctx.adapter.name,
        ctx.adapter.backend,
        ctx.adapter.device_type
    );
    let (w, h) = opts.size;
    let mut viewer = super::app::start_viewer(&opts, &ctx, (w, h))?;
    let frame = Offscreen::new(&ctx, w, h)?;
    let layer = Offscreen::new(&ctx, w, h)?;
    let mut records = Vec::new();
    let mut last: Option<Instant> = None;
    while viewer.frames_drawn() < script.frames() {
        let t0 = Instant::now();
        let interval_ms = last
            .replace(t0)
            .map(|t| t0.duration_since(t).as_secs_f64() * 1e3);
        begin_phase_frame(&mut viewer, &script, &ctx);
        viewer.tick()?;
        let work = super::app::draw_volume(&mut viewer, &frame, &layer)?;
        ctx.wait()?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        viewer.stats.ms_frame = ms;
        if work == VolumeWork::Drawn {
            viewer.quality.update(ms as f32);
        }
        let r = super::app::record(&viewer, &script, &records, interval_ms.unwrap_or(ms));
        records.push(r);
        // As the window: no faster than the quality's target (or 60 fps without it).
        let q = &viewer.quality;
        let min = if q.on {
            MIN_FRAME.max(Duration::from_secs_f32(q.target_ms.max(1.0) / 1e3))
        } else {
            MIN_FRAME
        };
        if let Some(rest) = (t0 + min).checked_duration_since(Instant::now()) {
            std::thread::sleep(rest);
        }
    }
    // The last frame as it stands, at full quality in one target (the frames drawn smaller
    // hold only the solids in `frame`).
    if let Some(path) = &opts.screenshot {
        let settings = crate::render::RenderSettings {
            render_scale: 1.0,
            ..viewer.settings
        };
        if let Some(pic) = &mut viewer.picture {
            pic.draw_volume(&frame.view, None, &viewer.camera, &settings)?;
        }
        crate::render::save_png(&frame.read(&ctx)?, path)?;
    }
    Ok(RunReport {
        frames: records,
        adapter: format!("{} ({})", ctx.adapter.name, ctx.adapter.backend),
    })
}
