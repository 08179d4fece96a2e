//! `springbead export`: each frame's iso-surface, one mesh file per material.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;

use super::{BodyArgs, OutArgs, check_frame_time, load_scene};
use crate::body;
use crate::output::{OutputDir, Progress};
use crate::scene::Scene;
use crate::session::{Backend, Replay, Session};
use crate::sim::Simulation;
use crate::surface::{self, FieldSettings, MaterialSurface, MeshFormat};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ExportFormat {
    Obj,
    Ply,
}

#[derive(Args)]
pub(super) struct ExportArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// A replay file instead of a scene: its frames (with its own frame time) are exported.
    #[arg(long, conflicts_with_all = ["scene", "mesh", "steps"])]
    replay: Option<PathBuf>,
    /// Simulate this many steps and write the final surface (`step_N_MATERIAL.EXT`).
    #[arg(long, allow_negative_numbers = true, conflicts_with = "frames")]
    steps: Option<u64>,
    /// Write frames A to B inclusive (`frame_0000A_MATERIAL.EXT`), frame f at f × frame time.
    /// Without --steps or --frames: frame 0, the body as built.
    #[arg(long, value_name = "A..B")]
    frames: Option<String>,
    /// Simulated seconds per frame.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0 / 30.0)]
    frame_time: f32,
    #[arg(long, value_enum)]
    format: ExportFormat,
    #[command(flatten)]
    out: OutArgs,
}

/// Most frames one `export --frames` may write.
const MAX_EXPORT_FRAME: u32 = 1_000_000;

/// `--frames A..B` → (A, B), with 0 ≤ A ≤ B ≤ [`MAX_EXPORT_FRAME`].
fn parse_frames(text: &str) -> anyhow::Result<(u32, u32)> {
    let range = text.split_once("..").and_then(|(a, b)| {
        let a: u32 = a.trim().parse().ok()?;
        let b: u32 = b.trim().parse().ok()?;
        (a <= b && b <= MAX_EXPORT_FRAME).then_some((a, b))
    });
    range.ok_or_else(|| {
        anyhow::anyhow!(
            "--frames {text}: expected A..B with 0 <= A <= B <= {MAX_EXPORT_FRAME} (frames A to B inclusive)"
        )
    })
}

pub(super) fn run(args: &ExportArgs) -> anyhow::Result<()> {
    check_frame_time(args.frame_time)?;
    let frames = args.frames.as_deref().map(parse_frames).transpose()?;
    let format = match args.format {
        ExportFormat::Obj => MeshFormat::Obj,
        ExportFormat::Ply => MeshFormat::Ply,
    };
    let dir = OutputDir::create("--out", &args.out.out, args.out.force)?;
    if let Some(file) = &args.replay {
        return export_replay(args, file, frames, format, dir);
    }
    let scene = load_scene(&args.body)?;
    let built = body::build(&scene)?;
    let mut sim = Simulation::for_scene(&scene, &built, scene.solver.integrator)?;
    // What to write: (file stem, steps to simulate before it).
    let substeps = sim.substeps_per_frame(args.frame_time) as u64;
    let schedule: Vec<(String, u64)> = match (args.steps, frames) {
        (Some(n), _) => vec![(format!("step_{n:07}"), n)],
        (None, Some((a, b))) => (a..=b)
            .map(|f| {
                let before = if f == a {
                    a as u64 * substeps
                } else {
                    substeps
                };
                (format!("frame_{f:05}"), before)
            })
            .collect(),
        (None, None) => vec![("frame_00000".to_string(), 0)],
    };
    let settings = FieldSettings::default();
    let total_steps: u64 = schedule.iter().map(|(_, n)| n).sum();
    let mut progress = Progress::new("export: steps", total_steps.max(1));
    let (mut field_ms, mut extract_ms, mut write_ms) = (0.0, 0.0, 0.0);
    let mut files = 0;
    let mut halted = None;
    for (stem, steps) in &schedule {
        sim.run_with(*steps, |_, _| progress.inc(1));
        if let Some(why) = sim.halted() {
            halted = Some(format!("{stem}: {why}"));
            break;
        }
        let made = surface::surfaces(
            &sim.state.pos,
            &sim.material,
            scene.materials.len(),
            built.spacing_m,
            &settings,
        );
        let t = std::time::Instant::now();
        files += write_surfaces(&made, &scene, dir.path(), stem, format)?;
        let write = t.elapsed().as_secs_f64() * 1e3;
        let field: f64 = made.iter().map(|s| s.field_ms).sum();
        let extract: f64 = made.iter().map(|s| s.extract_ms).sum();
        let triangles: Vec<String> = made
            .iter()
            .map(|s| {
                let name = &scene.materials[s.material as usize].name;
                format!("{name} {}", s.mesh.triangles.len())
            })
            .collect();
        log::debug!(
            "{stem}: field {field:.1} ms, extraction {extract:.1} ms, write {write:.1} ms ({} triangles)",
            triangles.join(", ")
        );
        field_ms += field;
        extract_ms += extract;
        write_ms += write;
    }
    drop(progress);
    dir.finish()?;
    let out = args.out.out.display();
    if let Some(why) = halted {
        bail!("{why} (wrote {files} mesh files to {out})");
    }
    let n = schedule.len().max(1) as f64;
    log::info!(
        "wrote {files} mesh files ({} frames) of {} beads to {out}: per frame field {:.1} ms, extraction {:.1} ms, write {:.1} ms ({} threads)",
        schedule.len(),
        sim.beads(),
        field_ms / n,
        extract_ms / n,
        write_ms / n,
        rayon::current_num_threads()
    );
    Ok(())
}

/// `export --replay`: the replay's frames A..B (default: all), frame f being the state after
/// f frames of the replay (0: as built).
fn export_replay(
    args: &ExportArgs,
    file: &Path,
    frames: Option<(u32, u32)>,
    format: MeshFormat,
    dir: OutputDir,
) -> anyhow::Result<()> {
    let mut replay = Replay::from_file(file)?;
    replay.setup.backend = Backend::Cpu;
    let body = &args.body;
    replay.setup.beads = body.beads.or(replay.setup.beads);
    replay.setup.connections = body.connections.or(replay.setup.connections);
    replay.setup.seed = body.seed.or(replay.setup.seed);
    let (a, b) = frames.unwrap_or((0, replay.frames.min(u32::MAX as u64) as u32));
    if b as u64 > replay.frames {
        bail!(
            "--frames {a}..{b}: out of range (allowed: 0 to {}, the replay's frames)",
            replay.frames
        );
    }
    let mut session =
        Session::for_replay(&replay, None).with_context(|| file.display().to_string())?;
    let settings = FieldSettings::default();
    let mut progress = Progress::new("export: frames", (b + 1) as u64);
    let mut files = 0;
    let mut halted = None;
    for f in 0..=b {
        if f > 0
            && let Err(e) = session.step_frame()
        {
            if session.sim.halted().is_none() {
                return Err(e);
            }
            halted = Some(e);
            break;
        }
        progress.inc(1);
        if f < a {
            continue;
        }
        let made = surface::surfaces(
            &session.sim.state.pos,
            &session.sim.material,
            session.scene.materials.len(),
            session.body.spacing_m,
            &settings,
        );
        files += write_surfaces(
            &made,
            &session.scene,
            dir.path(),
            &format!("frame_{f:05}"),
            format,
        )?;
    }
    drop(progress);
    dir.finish()?;
    let out = args.out.out.display();
    if let Some(e) = halted {
        return Err(e.context(format!(
            "{}: wrote {files} mesh files to {out}",
            file.display()
        )));
    }
    log::info!(
        "wrote {files} mesh files of frames {a} to {b} of {} to {out}",
        file.display()
    );
    Ok(())
}

/// Writes each material's surface as `STEM_MATERIAL.EXT` into `dir`; returns the files
/// written (a material without a surface is named in a warning).
fn write_surfaces(
    made: &[MaterialSurface],
    scene: &Scene,
    dir: &Path,
    stem: &str,
    format: MeshFormat,
) -> anyhow::Result<usize> {
    for (i, m) in scene.materials.iter().enumerate() {
        if !made.iter().any(|s| s.material as usize == i) {
            log::warn!(
                "{stem}: material `{}` has no surface; no file written",
                m.name
            );
        }
    }
    for s in made {
        let name = &scene.materials[s.material as usize].name;
        let path = dir.join(format!("{stem}_{name}.{}", format.extension()));
        surface::write_mesh(&s.mesh, &path, format)?;
    }
    Ok(made.len())
}
