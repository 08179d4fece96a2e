//! The `springbead` command line: the clap types and one file per subcommand, each a thin
//! layer over the library. `--json` output is one line on stdout; logs and progress go to
//! stderr.
//!
//! It is a library module (the top layer, nothing imports it) rather than a part of the
//! binary so that the tests can check the clap definitions (`Cli::command().debug_assert()`)
//! and the help text without running the program, and so that `src/main.rs` is only the
//! process around it: parse, run, one error line, the exit code.

mod bench;
mod build;
mod demo;
mod export;
mod material;
mod render;
mod replay;
mod scenes;
mod sim;
mod view;

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::{Args, Parser, Subcommand};

use crate::scene::{BodyDesc, Scene, ShapeDesc, registry};
use crate::session::Backend;

#[derive(Parser)]
#[command(
    name = "springbead",
    version,
    about = "Spring-bead animation of viscoelastic materials (Tamura et al. 2006)",
    long_about = "Spring-bead animation of viscoelastic materials (Tamura et al. 2006).\n\n\
        Without a command: the bunny demo, in a window when there is a display, else rendered \
        headless into springbead-demo/ (simulated alone when there is no GPU adapter)."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in scenes.
    Scenes(scenes::ScenesArgs),
    /// Build a bead body and report its beads and springs.
    Build(build::BuildArgs),
    /// Simulate a body (on the CPU unless --backend says otherwise) and report what happened.
    Sim(sim::SimArgs),
    /// Render frames headless: PNGs of the slice renderer (or, with --offline, of the
    /// iso-surface meshes with shadows) and stats.csv.
    Render(render::RenderArgs),
    /// The interactive viewer: a window with the body, a sphere to push with the mouse and
    /// a panel of every parameter.
    View(view::ViewArgs),
    /// Play a replay file headless: frames, stats.csv, summary.json and the final state.
    Replay(replay::ReplayArgs),
    /// Write each frame's iso-surface, one mesh file per material (OBJ or PLY).
    Export(export::ExportArgs),
    /// Connections, stiffness and damping for a target relaxation time (and modulus), from
    /// the virtual rheometer's curves, then measured.
    Material(material::MaterialArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: bench::BenchCommand,
    },
}

/// Runs what the command line asks for; without a command, the demo.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => demo::run(),
        Some(Command::Scenes(args)) => scenes::run(&args),
        Some(Command::Build(args)) => build::run(&args),
        Some(Command::Sim(args)) => sim::run(&args),
        Some(Command::Render(args)) => render::run(&args),
        Some(Command::View(args)) => view::run(&args),
        Some(Command::Replay(args)) => replay::run(&args),
        Some(Command::Export(args)) => export::run(&args),
        Some(Command::Material(args)) => material::run(&args),
        Some(Command::Bench { which }) => bench::run(which),
    }
}

/// The one meaning of `--backend` (and of a replay's `backend`), shown in every command's
/// help.
const BACKEND_HELP: &str = "Where the model runs: `cpu`; `gpu`, any adapter (a software one such as lavapipe too); `auto`, the GPU when a hardware adapter with what the solver needs exists, else the CPU";

// The command line's names for the backends; the session knows nothing of clap.
impl clap::ValueEnum for Backend {
    fn value_variants<'a>() -> &'a [Self] {
        &[Backend::Cpu, Backend::Gpu, Backend::Auto]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(match self {
            Backend::Cpu => clap::builder::PossibleValue::new("cpu"),
            Backend::Gpu => clap::builder::PossibleValue::new("gpu"),
            Backend::Auto => clap::builder::PossibleValue::new("auto"),
        })
    }
}

/// What a command simulates: a scene or a mesh, with overrides.
#[derive(Args, Clone)]
struct BodyArgs {
    /// A built-in scene name (see `springbead scenes`) or a scene file (.toml).
    // Without either, `load_scene` says to give one (`export --replay` needs neither).
    #[arg(long, conflicts_with = "mesh")]
    scene: Option<String>,
    /// A closed OBJ mesh to fill with beads (with the bunny scene's materials and solver).
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Beads to fill the bodies with.
    #[arg(long, allow_negative_numbers = true)]
    beads: Option<u32>,
    /// Connections per bead, for every material.
    #[arg(long, allow_negative_numbers = true)]
    connections: Option<u32>,
    /// Seed of the builder's random choices.
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
}

/// An output folder that a command writes whole or not at all.
#[derive(Args, Clone)]
struct OutArgs {
    /// Output folder (written beside it under a temporary name, renamed to DIR when
    /// complete).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output folder even when it holds files springbead did not
    /// write (that folder is kept beside it under another name, never deleted).
    #[arg(long)]
    force: bool,
}

impl OutArgs {
    /// The working folder of `--out` (see [`crate::output::OutputDir::create`]).
    fn create(&self) -> anyhow::Result<crate::output::OutputDir> {
        Ok(crate::output::OutputDir::create(
            "--out", &self.out, self.force,
        )?)
    }
}

/// The scene a command names, with its command-line overrides applied and checked.
fn load_scene(args: &BodyArgs) -> anyhow::Result<Scene> {
    let mut scene = match (&args.scene, &args.mesh) {
        (Some(name), _) => registry::scene_by_name_or_file(name)?,
        (None, Some(mesh)) => {
            let mut s = registry::scene("bunny")?;
            let path = std::fs::canonicalize(mesh)
                .with_context(|| format!("{}: cannot read the mesh", mesh.display()))?;
            s.name = "mesh".into();
            s.origin = format!("--mesh {}", mesh.display());
            s.bodies = vec![BodyDesc {
                material: s.materials[0].name.clone(),
                shape: ShapeDesc::Mesh {
                    path: path.display().to_string(),
                    size_m: 1.0,
                },
                center_m: [0.0, 0.55, 0.0],
            }];
            s
        }
        (None, None) => bail!("give --scene NAME or --mesh FILE"),
    };
    let mut overridden = false;
    if let Some(b) = args.beads {
        scene.beads = b;
        overridden = true;
    }
    if let Some(k) = args.connections {
        for m in &mut scene.materials {
            m.connections = k;
        }
        overridden = true;
    }
    if let Some(s) = args.seed {
        scene.seed = s;
    }
    if overridden {
        scene.origin = format!("{} (with command-line overrides)", scene.origin);
        scene.validate()?;
    }
    Ok(scene)
}

/// Checks integer flags: (flag, value, lowest, highest).
fn check_ranges(flags: &[(&str, u32, u32, u32)]) -> anyhow::Result<()> {
    for &(name, v, lo, hi) in flags {
        if !(lo..=hi).contains(&v) {
            bail!("{name} {v}: out of range (allowed: {lo} to {hi})");
        }
    }
    Ok(())
}

/// Checks `--frame-time` against the range a replay's `frame_time_s` has.
fn check_frame_time(seconds: f32) -> anyhow::Result<()> {
    let range = crate::session::replay::FRAME_TIME_S;
    if !(seconds.is_finite() && range.contains(&seconds)) {
        bail!(
            "--frame-time {seconds}: out of range (allowed: {} to {} s)",
            range.start(),
            range.end()
        );
    }
    Ok(())
}

/// Checks `--sphere-push`: towards the body, at most 10 km/s (past a few m/s the blow-up
/// guard will say the sphere is too fast).
fn check_sphere_push(speed: f32) -> anyhow::Result<()> {
    if !(speed.is_finite() && (0.0..=1e4).contains(&speed)) {
        bail!("--sphere-push {speed}: out of range (allowed: 0 to 10000 m/s)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory as _;

    #[test]
    fn the_command_line_is_well_formed_and_says_what_auto_means() {
        super::Cli::command().debug_assert();
        let mut cmd = super::Cli::command();
        for name in ["sim", "render", "view", "replay"] {
            let sub = cmd.find_subcommand_mut(name).expect("the subcommand");
            let help = sub.render_long_help().to_string();
            assert!(help.contains("a hardware adapter"), "{name}: {help}");
        }
    }
}
