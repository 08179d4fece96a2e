//! `springbead export`: each frame's iso-surface, one mesh file per material.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;

use super::{BodyArgs, OutArgs, SolverArgs, check_frame_time, load_scene};
use crate::output::OutputDir;
use crate::scene::Scene;
use crate::session::{Backend, FrameSink, FromFrame, Replay, Session, Setup};
use crate::surface::{self, FieldSettings, MaterialSurface, MeshFormat};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ExportFormat {
    /// Text: `v`, `vn`, `f a//a b//b c//c`.
    Obj,
    /// Binary little-endian: x y z nx ny nz per vertex, uchar-counted int faces.
    Ply,
}

#[derive(Args)]
pub(super) struct ExportArgs {
    #[command(flatten)]
    body: BodyArgs,
    #[command(flatten)]
    solver: SolverArgs,
    /// A replay file instead of a scene: its frames (with its own frame time) are exported
    /// (--beads, --connections, --seed, --integrator and --dt override the file's).
    #[arg(long, conflicts_with_all = ["scene", "mesh", "steps", "frame_time"])]
    replay: Option<PathBuf>,
    /// Simulate this many steps and write the final surface (`step_N_MATERIAL.EXT`).
    #[arg(long, allow_negative_numbers = true, conflicts_with = "frames")]
    steps: Option<u64>,
    #[arg(long, value_name = "N|A..B", help = FRAMES_HELP)]
    frames: Option<String>,
    /// Simulated seconds per frame.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0 / 30.0)]
    frame_time: f32,
    /// The mesh files' format.
    #[arg(long, value_enum)]
    format: ExportFormat,
    #[command(flatten)]
    surface: SurfaceArgs,
    #[command(flatten)]
    out: OutArgs,
}

/// How the surfaces are reconstructed (splashsurf_lib), in bead spacings: shared by
/// `export` and `render --offline`.
#[derive(Args, Clone, Debug)]
pub(super) struct SurfaceArgs {
    /// Smoothing length of the density kernel, in bead spacings (the kernel reaches twice
    /// as far).
    #[arg(long, allow_negative_numbers = true, default_value_t = FieldSettings::default().radius_spacings / 2.0)]
    pub smoothing_length: f32,
    /// Marching-cubes cell, in bead spacings.
    #[arg(long, allow_negative_numbers = true, default_value_t = FieldSettings::default().cell_spacings)]
    pub cell_size: f32,
    /// Rounds of Laplacian smoothing of the mesh (the volume restored after).
    #[arg(long, allow_negative_numbers = true, default_value_t = FieldSettings::default().smoothing_iterations as i64)]
    pub smoothing_iterations: i64,
}

impl SurfaceArgs {
    /// The settings, or one line naming the flag out of range.
    pub fn settings(&self) -> anyhow::Result<FieldSettings> {
        let check = |flag: &str, v: f32, lo: f32, hi: f32| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(anyhow::anyhow!(
                    "{flag} {v}: out of range (allowed: {lo} to {hi} bead spacings)"
                ))
            }
        };
        check("--smoothing-length", self.smoothing_length, 0.5, 8.0)?;
        check("--cell-size", self.cell_size, 0.1, 4.0)?;
        if !(0..=1000).contains(&self.smoothing_iterations) {
            bail!(
                "--smoothing-iterations {}: out of range (allowed: 0 to 1000)",
                self.smoothing_iterations
            );
        }
        Ok(FieldSettings {
            radius_spacings: 2.0 * self.smoothing_length,
            cell_spacings: self.cell_size,
            smoothing_iterations: self.smoothing_iterations as usize,
            ..FieldSettings::default()
        })
    }
}

/// The last frame `render --frames` and `export --frames` may write.
pub(super) const MAX_FRAME: u32 = 1_000_000;

/// The one meaning of `--frames` in `render` and `export`.
pub(super) const FRAMES_HELP: &str = "Frames to write: N is frames 0 to N - 1, A..B frames A to B inclusive (frame k is the state after k frames, at k × frame time; frame 0 the body as built)";

/// `--frames N` → (0, N - 1) and `--frames A..B` → (A, B): the first and last frame, with
/// 1 ≤ N, 0 ≤ A ≤ B ≤ [`MAX_FRAME`].
pub(super) fn parse_frames(text: &str) -> anyhow::Result<(u32, u32)> {
    let number = |t: &str| t.trim().parse::<u32>().ok();
    let range = match text.split_once("..") {
        Some((a, b)) => number(a).zip(number(b)),
        None => number(text).and_then(|n| Some((0, n.checked_sub(1)?))),
    };
    range
        .filter(|&(a, b)| a <= b && b <= MAX_FRAME)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--frames {text}: expected N (frames 0 to N - 1, 1 <= N <= {}) or A..B (frames A to B inclusive, 0 <= A <= B <= {MAX_FRAME})",
                MAX_FRAME + 1
            )
        })
}

pub(super) fn run(args: &ExportArgs) -> anyhow::Result<()> {
    check_frame_time(args.frame_time)?;
    args.solver.check()?;
    let surface_settings = args.surface.settings()?;
    let frames = args.frames.as_deref().map(parse_frames).transpose()?;
    let format = match args.format {
        ExportFormat::Obj => MeshFormat::Obj,
        ExportFormat::Ply => MeshFormat::Ply,
    };
    let dir = args.out.create()?;
    // The session to export: a replay's (its events and its own frame time), or the scene's.
    let (mut session, what) = match &args.replay {
        Some(file) => {
            let mut replay = Replay::from_file(file)?;
            replay.setup.backend = Backend::Cpu;
            args.body.apply_to_setup(&mut replay.setup);
            args.solver.apply_to_setup(&mut replay.setup)?;
            let last = replay.frames.min(u64::from(MAX_FRAME)) as u32;
            if let (Some((_, b)), Some(text)) = (frames, &args.frames)
                && u64::from(b) > replay.frames
            {
                bail!(
                    "--frames {text}: out of range (allowed: frames 0 to {}, the replay's)",
                    replay.frames
                );
            }
            let session =
                Session::for_replay(&replay, None).with_context(|| file.display().to_string())?;
            let what = What::Frames(frames.unwrap_or((0, last)));
            (session, (what, format!("{}: ", file.display())))
        }
        None => {
            let mut scene = load_scene(&args.body)?;
            args.solver.apply(&mut scene)?;
            let setup = Setup {
                frame_time_s: args.frame_time,
                ..Setup::for_scene(&scene.name)
            };
            let what = match (args.steps, frames) {
                (Some(n), _) => What::Steps(n),
                (None, Some(range)) => What::Frames(range),
                (None, None) => What::Frames((0, 0)),
            };
            (
                Session::with_scene(&setup, None, scene, None)?,
                (what, String::new()),
            )
        }
    };
    let (what, prefix) = what;
    let mut sink = MeshSink {
        dir: &dir,
        format,
        files: 0,
        settings: surface_settings,
    };
    let halted = match what {
        What::Steps(n) => match session.step_frame_of(n) {
            Ok(()) => sink
                .write(&session, &format!("step_{n:07}"))
                .map(|()| None)?,
            Err(e) => halt(&session, e, &format!("step_{n:07}"))?,
        },
        What::Frames((a, b)) => {
            let mut from = FromFrame::new(u64::from(a), &mut sink);
            session
                .run(u64::from(b), &mut from, "export: frames")?
                .halted
        }
    };
    let files = sink.files;
    dir.finish()?;
    let out = args.out.out.display();
    if let Some(why) = halted {
        bail!("{prefix}{why} (wrote {files} mesh files to {out})");
    }
    log::info!(
        "{prefix}wrote {files} mesh files of {} beads to {out} ({} threads)",
        session.sim.beads(),
        rayon::current_num_threads()
    );
    Ok(())
}

/// What `export` writes: the state after N steps, or frames A to B.
enum What {
    Steps(u64),
    Frames((u32, u32)),
}

/// A frame the blow-up guard stopped: why, for the error after the files so far; any other
/// error as it is.
fn halt(session: &Session, e: anyhow::Error, stem: &str) -> anyhow::Result<Option<String>> {
    match session.sim.halted() {
        Some(why) => Ok(Some(format!("{stem}: {why}"))),
        None => Err(e),
    }
}

/// The mesh files of a session's frames.
struct MeshSink<'a> {
    dir: &'a OutputDir,
    format: MeshFormat,
    files: usize,
    settings: FieldSettings,
}

impl FrameSink for MeshSink<'_> {
    fn frame(&mut self, session: &mut Session) -> anyhow::Result<()> {
        self.write(session, &format!("frame_{:05}", session.frame))
    }
}

impl MeshSink<'_> {
    /// Each material's surface of the session's state now, as `STEM_MATERIAL.EXT`.
    fn write(&mut self, session: &Session, stem: &str) -> anyhow::Result<()> {
        let sim = &session.sim;
        // Meshes stop at the floor (the beads' surface reaches a little below it).
        let settings = FieldSettings {
            floor_m: sim.params.floor.map(|f| f.height_m),
            ..self.settings
        };
        let made = surface::surfaces(
            &sim.state.pos,
            &sim.material,
            session.scene.materials.len(),
            session.body.spacing_m,
            &settings,
        );
        let t = std::time::Instant::now();
        self.files += write_surfaces(&made, &session.scene, self.dir.path(), stem, self.format)?;
        let field: f64 = made.iter().map(|s| s.field_ms).sum();
        let extract: f64 = made.iter().map(|s| s.extract_ms).sum();
        let smooth: f64 = made.iter().map(|s| s.smooth_ms).sum();
        let triangles: Vec<String> = made
            .iter()
            .map(|s| {
                let name = &session.scene.materials[s.material as usize].name;
                format!("{name} {}", s.mesh.triangles.len())
            })
            .collect();
        log::debug!(
            "{stem}: field {field:.1} ms, extraction {extract:.1} ms, smoothing {smooth:.1} ms, write {:.1} ms ({} triangles)",
            t.elapsed().as_secs_f64() * 1e3,
            triangles.join(", ")
        );
        Ok(())
    }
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
