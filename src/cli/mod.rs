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
use crate::session::{Backend, Setup};
use crate::sim::IntegratorKind;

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

/// How long a run has, after SIGINT or SIGTERM, to stop by itself at its next frame (and
/// remove its unfinished output as it unwinds) before the signal's thread removes it and
/// ends the process; a second signal ends it at once.
const STOP_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

/// Catches SIGINT and SIGTERM: the frame loops stop at their next frame and return
/// [`crate::output::Interrupted`]; a run that does not stop within `STOP_GRACE` (a long
/// build, a benchmark), or a second signal, has its working folders removed and the process
/// ends with 128 + the signal. Call once, first.
pub fn catch_signals() {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let mut signals = match signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) {
            Ok(s) => s,
            Err(e) => {
                log::warn!(
                    "signals are not caught ({e}): an interrupted run may leave its unfinished output"
                );
                return;
            }
        };
        std::thread::spawn(move || {
            let Some(signal) = signals.forever().next() else {
                return;
            };
            crate::output::interrupt(signal);
            let deadline = std::time::Instant::now() + STOP_GRACE;
            while std::time::Instant::now() < deadline {
                if signals.pending().next().is_some() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            crate::output::remove_working_folders();
            let stopped = crate::output::Interrupted { signal };
            eprintln!("springbead: error: {stopped}");
            std::process::exit(i32::from(stopped.exit_code()));
        });
    }
}

/// The exit code of a failed run: 128 + the signal for one a signal stopped, else 2.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    e.chain()
        .find_map(|c| c.downcast_ref::<crate::output::Interrupted>())
        .map_or(2, |i| i.exit_code())
}

/// The private runtime folder [`private_runtime_dir`] made; removed when dropped.
pub struct RuntimeDir(Option<PathBuf>);

impl Drop for RuntimeDir {
    fn drop(&mut self) {
        if let Some(dir) = self.0.take() {
            // Made empty by this process and private to it: whatever is in it, its
            // libraries put there.
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

/// Where `XDG_RUNTIME_DIR` is unset (a service, a container, `env -i`), gives the process a
/// private runtime folder (mode 0700, in the temporary folder) and points the variable at
/// it, so that the graphics drivers, which look for a display there, do not print
/// "XDG_RUNTIME_DIR is invalid" to stderr. The folder goes when the returned value is
/// dropped, or by the signal's thread. Call in `main` while the process
/// has one thread (before [`catch_signals`]).
#[cfg_attr(
    unix,
    expect(
        unsafe_code,
        reason = "std::env::set_var is unsafe in edition 2024: sound here, with one thread"
    )
)]
pub fn private_runtime_dir() -> RuntimeDir {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt as _, PermissionsExt as _};
        if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|v| !v.is_empty()) {
            return RuntimeDir(None);
        }
        let base = std::env::temp_dir();
        let pid = std::process::id();
        for n in 0..100u32 {
            let dir = base.join(format!("springbead-runtime-{pid}-{n}"));
            // `create` fails where the name exists: the folder is this process's own.
            if std::fs::DirBuilder::new().mode(0o700).create(&dir).is_err() {
                continue;
            }
            // The mode above is masked by the umask; the folder must be exactly 0700.
            if std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).is_err() {
                let _ = std::fs::remove_dir(&dir);
                return RuntimeDir(None);
            }
            // SAFETY: called in `main` before any other thread exists, so nothing reads the
            // environment while it changes.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
            // The signal's thread ends the process without unwinding `main`: it removes
            // the folder with the working folders.
            crate::output::remove_at_signal(&dir);
            return RuntimeDir(Some(dir));
        }
    }
    RuntimeDir(None)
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

impl BodyArgs {
    /// The body overrides onto a replay's (or the viewer's) setup: beads, connections, seed.
    fn apply_to_setup(&self, setup: &mut Setup) {
        setup.beads = self.beads.or(setup.beads);
        setup.connections = self.connections.or(setup.connections);
        setup.seed = self.seed.or(setup.seed);
    }
}

/// The solver overrides of a command that simulates a scene or a replay (`sim` has its own,
/// beside `--tolerance`).
#[derive(Args, Clone, Default)]
struct SolverArgs {
    /// explicit-euler (the paper's), symplectic-euler, velocity-verlet, rk4,
    /// implicit-euler or xpbd; default: the scene's (or the replay's).
    #[arg(long)]
    integrator: Option<IntegratorKind>,
    /// Time step in seconds; default: the scene's (or the replay's), else automatic.
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f32>,
}

impl SolverArgs {
    /// Checks `--dt` against the range of a scene's `dt_s`.
    fn check(&self) -> anyhow::Result<()> {
        self.dt.map_or(Ok(()), check_dt)
    }

    /// Onto a scene, before its body is built (the automatic step is the integrator's).
    fn apply(&self, scene: &mut Scene) -> anyhow::Result<()> {
        self.check()?;
        if let Some(k) = self.integrator {
            scene.solver.integrator = k;
        }
        if let Some(dt) = self.dt {
            scene.solver.dt_s = Some(dt);
        }
        Ok(())
    }

    /// Onto a replay's (or the viewer's) setup: its integrator and its `[params]` time step.
    fn apply_to_setup(&self, setup: &mut Setup) -> anyhow::Result<()> {
        self.check()?;
        setup.integrator = self.integrator.or(setup.integrator);
        setup.params.dt_s = self.dt.or(setup.params.dt_s);
        Ok(())
    }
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

/// Checks `--dt` against the range of a scene's `dt_s`.
fn check_dt(dt: f32) -> anyhow::Result<()> {
    if !(dt.is_finite() && (1e-7..=0.1).contains(&dt)) {
        bail!("--dt {dt}: out of range (allowed: 1e-7 to 0.1 s)");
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
