//! The `springbead` command line: a thin layer over the library.
//! `--json` output is one line on stdout; logs and progress go to stderr.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use clap::{Args, Parser, Subcommand};
use glam::Vec3A;

use springbead::body;
use springbead::output::{OutputDir, Progress};
use springbead::scene::{BodyDesc, Scene, ShapeDesc, registry};
use springbead::sim::gpu::{GpuContext, GpuSolver};
use springbead::sim::{IntegratorKind, Simulation};

#[derive(Parser)]
#[command(
    name = "springbead",
    version,
    about = "Spring-bead animation of viscoelastic materials (Tamura et al. 2006)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in scenes.
    Scenes {
        #[arg(long)]
        json: bool,
    },
    /// Build a bead body and report its beads and springs.
    Build {
        #[command(flatten)]
        body: BodyArgs,
        #[arg(long)]
        json: bool,
        /// Also write the built body as raw little-endian arrays (pos.f32, partner.u32,
        /// rest.f32, material.u8) and its parameters (body.json) into this folder, for
        /// other tools and the peer benchmarks in benches/peers.
        #[arg(long)]
        raw_out: Option<PathBuf>,
        /// Replace an existing output folder even when it holds files springbead did not
        /// write (that folder is kept beside it under another name, never deleted).
        #[arg(long)]
        force: bool,
    },
    /// Simulate a body on the CPU and report what happened.
    Sim(SimArgs),
    /// Render frames headless: PNGs of the slice renderer (or, with --offline, of the
    /// iso-surface meshes with shadows) and stats.csv.
    Render(RenderArgs),
    /// The interactive viewer: a window with the body, a sphere to push with the mouse and
    /// a panel of every parameter.
    View(ViewArgs),
    /// Play a replay file headless: frames, stats.csv, summary.json and the final state.
    Replay(ReplayArgs),
    /// Write each frame's iso-surface, one mesh file per material (OBJ or PLY).
    Export(ExportArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Error against cost of every integrator over a ladder of time steps, on analytic
    /// cases and the poked bunny (accuracy.csv, accuracy.png).
    Accuracy {
        #[arg(long)]
        out: PathBuf,
        /// Fewer steps, smaller bodies, shorter runs (for CI).
        #[arg(long)]
        quick: bool,
        /// Replace an existing output folder even when it holds files springbead did not
        /// write (that folder is kept beside it under another name, never deleted).
        #[arg(long)]
        force: bool,
    },
    /// Measured against predicted critical time step over stiffness and connections
    /// (stability.csv, stability.png).
    Stability {
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        quick: bool,
        /// Replace an existing output folder even when it holds files springbead did not
        /// write (that folder is kept beside it under another name, never deleted).
        #[arg(long)]
        force: bool,
    },
    /// Milliseconds per full step and per stage at several bead counts (speed.csv).
    Speed {
        #[arg(long)]
        out: PathBuf,
        /// Bead counts, comma separated.
        #[arg(long, allow_negative_numbers = true, value_delimiter = ',', default_values_t = [20_000u32, 100_000, 1_000_000])]
        sizes: Vec<u32>,
        #[arg(long, allow_negative_numbers = true, default_value_t = 20)]
        connections: u32,
        /// Steps per timed run.
        #[arg(long, allow_negative_numbers = true, default_value_t = 20)]
        steps: u64,
        /// Timed runs per measurement (median, min and max are reported).
        #[arg(long, allow_negative_numbers = true, default_value_t = 5)]
        repeats: usize,
        /// Integrators, comma separated (default: all).
        #[arg(long, value_delimiter = ',')]
        integrator: Vec<IntegratorKind>,
        /// Leave the GPU columns out.
        #[arg(long)]
        no_gpu: bool,
        /// Replace an existing output folder even when it holds files springbead did not
        /// write (that folder is kept beside it under another name, never deleted).
        #[arg(long)]
        force: bool,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    Cpu,
    Gpu,
    Auto,
}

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

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// Frames to write (the first shows the body as built).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1)]
    frames: u32,
    #[arg(long, allow_negative_numbers = true, default_value_t = 640)]
    width: u32,
    #[arg(long, allow_negative_numbers = true, default_value_t = 360)]
    height: u32,
    /// Slices through the volume.
    #[arg(long, allow_negative_numbers = true, default_value_t = 128)]
    slices: u32,
    /// Opacity scale of the transfer function.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    opacity: f32,
    /// Simulated seconds between frames.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0 / 30.0)]
    frame_time: f32,
    /// Where the model runs between frames.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// Drive the scene's sphere at this speed (m/s) towards the body's centre.
    #[arg(long, allow_negative_numbers = true)]
    sphere_push: Option<f32>,
    /// Draw each material's iso-surface mesh (marching cubes) with diffuse and specular
    /// light and shadows, instead of the volume slices (--slices and --opacity unused).
    #[arg(long)]
    offline: bool,
    /// Output folder (written beside it under a temporary name, renamed to DIR when
    /// complete).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output folder even when it holds files springbead did not
    /// write (that folder is kept beside it under another name, never deleted).
    #[arg(long)]
    force: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ExportFormat {
    Obj,
    Ply,
}

#[derive(Args)]
struct ExportArgs {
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
    /// Output folder (written beside it under a temporary name, renamed to DIR when
    /// complete).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output folder even when it holds files springbead did not
    /// write (that folder is kept beside it under another name, never deleted).
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
struct ViewArgs {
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
    /// Where the model runs: `auto` is the window's GPU unless it is a software one.
    #[arg(long, value_enum, default_value_t = springbead::session::Backend::Auto)]
    backend: springbead::session::Backend,
    /// Play this replay file in the window.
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
}

#[derive(Args)]
struct ReplayArgs {
    /// The replay file (.toml; see README, "Replays").
    file: PathBuf,
    /// Output folder for frames, stats.csv, summary.json and state.bin (written beside it
    /// under a temporary name, renamed to DIR when complete). Without it only the summary
    /// is printed.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an existing output folder even when it holds files springbead did not
    /// write (that folder is kept beside it under another name, never deleted).
    #[arg(long)]
    force: bool,

    #[arg(long, allow_negative_numbers = true, default_value_t = 640)]
    width: u32,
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
    /// Where the model runs, instead of the replay's `backend`.
    #[arg(long, value_enum)]
    backend: Option<springbead::session::Backend>,
    /// Beads, instead of the replay's (or its scene's) count.
    #[arg(long, allow_negative_numbers = true)]
    beads: Option<u32>,
    /// Print the summary as one JSON line.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SimArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// Steps to simulate.
    #[arg(long, allow_negative_numbers = true)]
    steps: u64,
    /// explicit-euler (the paper's), symplectic-euler or velocity-verlet; default: the scene's.
    #[arg(long)]
    integrator: Option<IntegratorKind>,
    /// Time step in seconds; default: the scene's.
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f32>,
    /// Where the model runs: `cpu`, `gpu`, or `auto` (the GPU when an adapter exists).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// Drive the scene's sphere at this speed (m/s) towards the body's centre.
    #[arg(long, allow_negative_numbers = true)]
    sphere_push: Option<f32>,
    /// Fraction of alive springs cut per second by melting.
    #[arg(long, allow_negative_numbers = true)]
    melt_rate: Option<f32>,
    /// Pick the cheapest integrator and time step whose positions stay within this relative
    /// error (RMS over the body size) of a reference run on this scene.
    #[arg(long, allow_negative_numbers = true)]
    tolerance: Option<f32>,
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info"))
        .format_timestamp(None)
        .init();
    // Usage errors keep clap's own report (the error, the usage line, a hint; exit code 2);
    // the one-line rule is for errors about files, fields and ranges.
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("springbead: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => demo(),
        Some(Command::Scenes { json }) => {
            if json {
                let list: Vec<_> = registry::SCENES
                    .iter()
                    .map(|e| serde_json::json!({ "name": e.name, "summary": e.summary }))
                    .collect();
                println!("{}", serde_json::to_string(&list)?);
            } else {
                for e in registry::SCENES {
                    println!("{:<8} {}", e.name, e.summary);
                }
            }
            Ok(())
        }
        Some(Command::Build {
            body,
            json,
            raw_out,
            force,
        }) => {
            let scene = load_scene(&body)?;
            let dir = raw_out
                .as_deref()
                .map(|out| OutputDir::create("--raw-out", out, force))
                .transpose()?;
            let built = body::build(&scene)?;
            if let Some(dir) = dir {
                let sim = Simulation::for_scene(&scene, &built, IntegratorKind::ExplicitEuler)?;
                springbead::bench::raw_body::write(dir.path(), &sim)?;
                dir.finish()?;
            }
            let r = &built.report;
            if json {
                println!("{}", serde_json::to_string(r)?);
            } else {
                println!(
                    "{} beads, {} alpha + {} beta springs, {} chains ({} jumps), connections {:.2} (min {}, max {}), built in {:.0} ms",
                    r.beads,
                    r.alpha_springs,
                    r.beta_springs,
                    r.chains,
                    r.chain_jumps,
                    r.connections_mean,
                    r.connections_min,
                    r.connections_max,
                    r.build_ms
                );
            }
            Ok(())
        }
        Some(Command::Render(args)) => render(&args),
        Some(Command::Replay(args)) => replay(&args),
        Some(Command::View(args)) => view(&args),
        Some(Command::Export(args)) => export(&args),
        Some(Command::Sim(args)) => {
            let summary = simulate(&args)?;
            if args.json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            }
            match summary.halted {
                Some(why) => bail!("{why}"),
                None => Ok(()),
            }
        }
        Some(Command::Bench { which }) => match which {
            BenchCommand::Accuracy { out, quick, force } => {
                let dir = OutputDir::create("--out", &out, force)?;
                let cfg = springbead::bench::accuracy::AccuracyConfig { quick };
                let rows = springbead::bench::accuracy::run(cfg, |l| log::info!("{l}"));
                springbead::bench::accuracy::write_outputs(&rows, dir.path())?;
                dir.finish()?;
                log::info!("wrote {}/accuracy.csv and accuracy.png", out.display());
                Ok(())
            }
            BenchCommand::Stability { out, quick, force } => {
                let dir = OutputDir::create("--out", &out, force)?;
                let rows = springbead::bench::stability::run(quick, |l| log::info!("{l}"));
                springbead::bench::stability::write_outputs(&rows, dir.path())?;
                dir.finish()?;
                log::info!("wrote {}/stability.csv and stability.png", out.display());
                Ok(())
            }
            BenchCommand::Speed {
                out,
                sizes,
                connections,
                steps,
                repeats,
                integrator,
                no_gpu,
                force,
            } => {
                if steps == 0 || repeats == 0 || sizes.contains(&0) {
                    bail!(
                        "--steps {steps}, --repeats {repeats}, --sizes {sizes:?}: out of range (allowed: 1 or more each)"
                    );
                }
                let dir = OutputDir::create("--out", &out, force)?;
                let cfg = springbead::bench::speed::SpeedConfig {
                    sizes,
                    connections,
                    steps,
                    repeats,
                    integrators: if integrator.is_empty() {
                        IntegratorKind::ALL.to_vec()
                    } else {
                        integrator
                    },
                    gpu: !no_gpu,
                    ..Default::default()
                };
                log::info!(
                    "bench speed on {} threads; timings are wall clock, median of {} runs",
                    rayon::current_num_threads(),
                    cfg.repeats
                );
                let rows = springbead::bench::speed::run(&cfg, |line| log::info!("{line}"))?;
                springbead::bench::speed::write_csv(&rows, dir.path())?;
                springbead::bench::speed::write_chart(&rows, dir.path())?;
                dir.finish()?;
                log::info!("wrote {}/speed.csv and speed.png", out.display());
                Ok(())
            }
        },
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

fn simulate(args: &SimArgs) -> anyhow::Result<springbead::sim::Summary> {
    let mut scene = load_scene(&args.body)?;
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && (1e-7..=0.1).contains(&dt)) {
            bail!("--dt {dt}: out of range (allowed: 1e-7 to 0.1 s)");
        }
        // The given step, not an automatic one (which some bodies cannot have).
        scene.solver.dt_s = Some(dt);
    }
    let built = body::build(&scene)?;
    log::info!(
        "built {} beads ({} springs) in {:.0} ms",
        built.report.beads,
        built.table.alive(),
        built.report.build_ms
    );
    let kind = args.integrator.unwrap_or(scene.solver.integrator);
    let mut sim = Simulation::for_scene(&scene, &built, kind)?;
    let mut params = sim.params;
    if let Some(dt) = args.dt {
        params.dt_s = dt;
        if let Some(c) = &mut sim.dt_choice {
            c.dt_s = dt;
            c.source = "command line";
        }
    }
    if let Some(rate) = args.melt_rate {
        if !(rate.is_finite() && (0.0..=1e3).contains(&rate)) {
            bail!("--melt-rate {rate}: out of range (allowed: 0 to 1000 per s)");
        }
        params.melt_rate_per_s = rate;
    }
    if let Some(speed) = args.sphere_push {
        check_sphere_push(speed)?;
        let Some(sphere) = params.sphere.as_mut() else {
            bail!("--sphere-push: scene `{}` has no sphere", scene.name);
        };
        let n = built.positions.len().max(1) as f32;
        let centre = built.positions.iter().fold(Vec3A::ZERO, |a, p| a + *p) / n;
        let dir = (centre - sphere.center_m).normalize_or_zero();
        sphere.velocity_m_per_s = dir * speed;
    }
    sim.set_params(params)?;
    if let Some(tol) = args.tolerance.or(scene.solver.tolerance) {
        if !(tol.is_finite() && (1e-6..=1.0).contains(&tol)) {
            bail!("--tolerance {tol}: out of range (allowed: 1e-6 to 1)");
        }
        let Some((kind, dt, error, cost)) =
            springbead::bench::accuracy::choose_for_tolerance(&built, sim.params, tol as f64)
        else {
            bail!("--tolerance {tol}: no integrator and time step tried on this scene meets it");
        };
        log::info!(
            "tolerance {tol}: chose {kind} at dt = {dt:e} s (measured error {error:.2e}, {cost:.0} ms per simulated s)"
        );
        let mut p = sim.params;
        p.dt_s = dt as f32;
        sim.set_integrator(kind);
        sim.set_params(p)?;
        let bound = sim.stability_bound(springbead::sim::stability::AUTO_DT_ITERATIONS);
        if let Some(c) = &mut sim.dt_choice {
            c.dt_s = dt as f32;
            c.source = "tolerance";
            c.critical_dt_s = bound.critical_dt(kind);
        }
    }
    let kind = sim.integrator();
    log::info!(
        "{}: dt = {:e} s ({}), predicted critical dt {}",
        kind,
        sim.params.dt_s,
        sim.dt_choice.map_or("given", |c| c.source),
        sim.dt_choice
            .and_then(|c| c.critical_dt_s)
            .map_or("none (unconditionally stable)".to_string(), |c| format!(
                "{c:e} s"
            ))
    );
    let gpu = match args.backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(GpuContext::new()?),
        Backend::Auto => match GpuContext::new()
            .and_then(|c| c.require(&springbead::sim::gpu::Needs::SOLVER).map(|()| c))
        {
            Ok(ctx) => Some(ctx),
            Err(e) => {
                log::warn!("--backend auto: {e}; simulating on the CPU");
                None
            }
        },
    };
    let mut progress = Progress::new("sim: steps", args.steps);
    let Some(ctx) = gpu else {
        sim.run_with(args.steps, |_, _| progress.inc(1));
        return Ok(sim.summary_with_bound());
    };
    log::info!(
        "simulating on the GPU: {} ({}, {})",
        ctx.adapter.name,
        ctx.adapter.backend,
        ctx.adapter.device_type
    );
    let mut solver = GpuSolver::new(std::sync::Arc::new(ctx), &sim)?;
    let t = std::time::Instant::now();
    // Several steps per submission, then the CPU's blow-up guard on the state they made (as
    // a replay does once a frame): a run that went wrong goes back to its last good state.
    let per_check = 200;
    while sim.steps < args.steps && sim.halted().is_none() {
        let n = (args.steps - sim.steps).min(per_check);
        let before = sim.steps;
        solver.run(n)?;
        springbead::session::guard_gpu(&mut solver, &mut sim)?;
        progress.inc(sim.steps.saturating_sub(before));
    }
    let ms = t.elapsed().as_secs_f64() * 1e3;
    solver.download_into(&mut sim)?;
    let mut summary = sim.summary_with_bound();
    summary.backend = "gpu".into();
    summary.ms_per_step = ms / sim.steps.max(1) as f64;
    summary.adapter = Some(solver.adapter().clone());
    Ok(summary)
}

/// What `springbead` alone does in this version: the bunny demo, rendered headless (there is
/// no window yet); without any GPU adapter, simulated alone.
fn demo() -> anyhow::Result<()> {
    let display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    let out = PathBuf::from("springbead-demo");
    if display {
        let args = ViewArgs {
            scene: "bunny".into(),
            beads: None,
            connections: None,
            seed: None,
            backend: springbead::session::Backend::Auto,
            replay: None,
            exit_after_frames: None,
            screenshot: None,
            width: 1280,
            height: 720,
        };
        match view(&args) {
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
    let body = BodyArgs {
        scene: Some("bunny".into()),
        mesh: None,
        beads: None,
        connections: None,
        seed: None,
    };
    let args = RenderArgs {
        body: body.clone(),
        frames: 30,
        width: 640,
        height: 360,
        slices: 96,
        opacity: 1.0,
        frame_time: 1.0 / 30.0,
        backend: Backend::Cpu,
        sphere_push: Some(0.6),
        offline: false,
        out: out.clone(),
        force: false,
    };
    // Pictures where the GPU can draw them; where it cannot (no adapter, or one that lacks
    // what the renderer needs), one line and the simulation without them.
    let drawn = match GpuContext::new() {
        Ok(_) => render(&args),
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
        Err(e)
            if e.downcast_ref::<springbead::output::OutputError>()
                .is_some() =>
        {
            Err(e)
        }
        Err(e) => {
            log::warn!("{e:#}: no pictures; simulating the bunny demo without them");
            let sim = SimArgs {
                body,
                steps: 2500,
                integrator: None,
                dt: None,
                backend: Backend::Cpu,
                sphere_push: Some(0.6),
                melt_rate: None,
                tolerance: None,
                json: false,
            };
            let s = simulate(&sim)?;
            println!("{}", serde_json::to_string(&s)?);
            Ok(())
        }
    }
}

/// `springbead render`: frames of the slice renderer, headless.
fn render(args: &RenderArgs) -> anyhow::Result<()> {
    use springbead::render::{Capture, mesh::MeshCapture, save_png};
    check_ranges(&[
        ("--width", args.width, 16, 8192),
        ("--height", args.height, 16, 8192),
        ("--slices", args.slices, 1, 4096),
    ])?;
    if !(args.opacity.is_finite() && (0.01..=100.0).contains(&args.opacity)) {
        bail!(
            "--opacity {}: out of range (allowed: 0.01 to 100)",
            args.opacity
        );
    }
    if !(args.frame_time.is_finite() && args.frame_time > 0.0 && args.frame_time <= 10.0) {
        bail!(
            "--frame-time {}: out of range (allowed: above 0 to 10 s)",
            args.frame_time
        );
    }
    let dir = OutputDir::create("--out", &args.out, args.force)?;
    let scene = load_scene(&args.body)?;
    let built = body::build(&scene)?;
    let mut sim = Simulation::for_scene(&scene, &built, scene.solver.integrator)?;
    if let Some(speed) = args.sphere_push {
        check_sphere_push(speed)?;
        let mut p = sim.params;
        let Some(sphere) = p.sphere.as_mut() else {
            bail!("--sphere-push: scene `{}` has no sphere", scene.name);
        };
        let n = built.positions.len().max(1) as f32;
        let centre = built.positions.iter().fold(Vec3A::ZERO, |a, p| a + *p) / n;
        sphere.velocity_m_per_s = (centre - sphere.center_m).normalize_or_zero() * speed;
        sim.set_params(p)?;
    }
    let ctx = std::sync::Arc::new(
        GpuContext::new().map_err(|e| anyhow::anyhow!("render needs a GPU adapter: {e}"))?,
    );
    log::info!(
        "rendering on {} ({}, {})",
        ctx.adapter.name,
        ctx.adapter.backend,
        ctx.adapter.device_type
    );
    let mut solver = match args.backend {
        Backend::Cpu => None,
        _ => Some(GpuSolver::new(ctx.clone(), &sim)?),
    };
    let volume_of = |s: &Option<GpuSolver>| match s {
        Some(s) if !args.offline => {
            springbead::render::gpu_volume::GpuVolume::new(&ctx, s).map(Some)
        }
        _ => Ok(None),
    };
    let mut gpu_volume = volume_of(&solver)?;
    // The slice renderer, or with --offline the mesh renderer; the rest of the frame loop
    // (simulation, PNG, stats.csv) is the same for both.
    let mut pictures = if args.offline {
        Pictures::Meshes(MeshCapture::new(&ctx, &scene, args.width, args.height)?)
    } else {
        let mut c = Capture::new(&ctx, &scene, args.width, args.height, args.slices)?;
        c.settings.opacity = args.opacity;
        Pictures::Slices(c)
    };
    let stages = pictures.stages();
    let mut stats = vec![format!(
        "frame,sim_time_s,beads,springs_cut,ms_sim,ms_render,{}",
        stages.map(|s| format!("ms_{s}")).join(",")
    )];
    let substeps = sim.substeps_per_frame(args.frame_time) as u64;
    let mut progress = Progress::new("render: frames", args.frames as u64);
    let mut totals = [0.0f64; 4];
    let mut halted = None;
    let mut written = 0;
    for f in 0..args.frames {
        let t = std::time::Instant::now();
        if f > 0 {
            match &mut solver {
                Some(s) => {
                    s.run(substeps)?;
                    // The CPU's blow-up guard, once a frame; the volume reads the new
                    // solver's buffers.
                    if springbead::session::guard_gpu(s, &mut sim)? {
                        gpu_volume = volume_of(&solver)?;
                    }
                }
                None => sim.run(substeps),
            }
            if let Some(why) = sim.halted() {
                halted = Some(format!("frame {f}: {why}"));
                break;
            }
        }
        let ms_sim = t.elapsed().as_secs_f64() * 1e3;
        let (img, mut times) = match (&mut pictures, &solver, &gpu_volume) {
            // When the GPU simulates, its positions go to the slices without leaving the GPU.
            (Pictures::Slices(capture), Some(s), Some(v)) => {
                let clock = s.download_clock()?;
                sim.time_s = s.time_s;
                sim.springs_cut = clock.springs_cut as u64 / 2;
                let (img, t) = capture.frame_gpu(&ctx, s, v, built.spacing_m)?;
                (
                    img,
                    [t.upload_ms, t.gradient_ms, t.slices_ms, t.readback_ms],
                )
            }
            (Pictures::Slices(capture), _, _) => {
                let (img, t) = capture.frame(&ctx, &sim, built.spacing_m)?;
                (
                    img,
                    [t.upload_ms, t.gradient_ms, t.slices_ms, t.readback_ms],
                )
            }
            // The surface is extracted on the CPU: the GPU's positions come down first.
            (Pictures::Meshes(capture), s, _) => {
                if let Some(s) = s {
                    s.download_into(&mut sim)?;
                }
                let (img, t) = capture.frame(&ctx, &sim, built.spacing_m)?;
                (
                    img,
                    [
                        t.surface_ms,
                        t.upload_ms + t.shadow_ms,
                        t.draw_ms,
                        t.readback_ms,
                    ],
                )
            }
        };
        let t = std::time::Instant::now();
        save_png(&img, &dir.path().join(format!("frame_{f:05}.png")))?;
        written += 1;
        times[3] += t.elapsed().as_secs_f64() * 1e3;
        let ms_render: f64 = times.iter().sum();
        stats.push(format!(
            "{f},{:.6},{},{},{ms_sim:.3},{ms_render:.3},{}",
            sim.time_s,
            sim.beads(),
            sim.springs_cut,
            times.map(|t| format!("{t:.3}")).join(",")
        ));
        for (total, t) in totals.iter_mut().zip(times) {
            *total += t;
        }
        progress.inc(1);
    }
    drop(progress);
    springbead::output::write_lines(dir.path(), "stats.csv", &stats)?;
    dir.finish()?;
    if let Some(why) = halted {
        bail!(
            "{why} (wrote frames 0 to {} to {})",
            written.max(1) - 1,
            args.out.display()
        );
    }
    let n = args.frames.max(1) as f64;
    let per_stage: Vec<String> = stages
        .iter()
        .zip(totals)
        .map(|(s, t)| format!("{s} {:.1} ms", t / n))
        .collect();
    log::info!(
        "wrote {} frames to {}: per frame {}",
        args.frames,
        args.out.display(),
        per_stage.join(", ")
    );
    Ok(())
}

/// What `render` draws with.
enum Pictures {
    Slices(springbead::render::Capture),
    Meshes(springbead::render::mesh::MeshCapture),
}

impl Pictures {
    /// The four timed stages of a frame, as stats.csv names them.
    fn stages(&self) -> [&'static str; 4] {
        match self {
            Pictures::Slices(_) => ["upload", "gradient", "slices", "readback"],
            // "surface": field and marching cubes; "shadow": the upload and the shadow map.
            Pictures::Meshes(_) => ["surface", "shadow", "draw", "readback"],
        }
    }
}

/// Most frames one `export --frames` may write.
const MAX_EXPORT_FRAME: u32 = 1_000_000;

/// `--frames A..B` → (A, B), with 0 ≤ A ≤ B ≤ [`MAX_EXPORT_FRAME`].
/// `export --replay`: the replay's frames A..B (default: all), frame f being the state after
/// f frames of the replay (0: as built).
fn export_replay(
    args: &ExportArgs,
    file: &std::path::Path,
    frames: Option<(u32, u32)>,
    format: springbead::surface::MeshFormat,
    dir: OutputDir,
) -> anyhow::Result<()> {
    use springbead::session::{Replay, Session};
    use springbead::surface::{self, FieldSettings};
    let mut replay = Replay::from_file(file)?;
    replay.setup.backend = springbead::session::Backend::Cpu;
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
    if let Some(e) = halted {
        return Err(e.context(format!(
            "{}: wrote {files} mesh files to {}",
            file.display(),
            args.out.display()
        )));
    }
    log::info!(
        "wrote {files} mesh files of frames {a} to {b} of {} to {}",
        file.display(),
        args.out.display()
    );
    Ok(())
}

/// Writes each material's surface as `STEM_MATERIAL.EXT` into `dir`; returns the files
/// written (a material without a surface is named in a warning).
fn write_surfaces(
    made: &[springbead::surface::MaterialSurface],
    scene: &Scene,
    dir: &std::path::Path,
    stem: &str,
    format: springbead::surface::MeshFormat,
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
        springbead::surface::write_mesh(&s.mesh, &path, format)?;
    }
    Ok(made.len())
}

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

/// `springbead export`: each frame's iso-surface, one mesh file per material.
fn export(args: &ExportArgs) -> anyhow::Result<()> {
    use springbead::surface::{self, FieldSettings, MeshFormat};
    if !(args.frame_time.is_finite() && args.frame_time > 0.0 && args.frame_time <= 10.0) {
        bail!(
            "--frame-time {}: out of range (allowed: above 0 to 10 s)",
            args.frame_time
        );
    }
    let frames = args.frames.as_deref().map(parse_frames).transpose()?;
    let format = match args.format {
        ExportFormat::Obj => MeshFormat::Obj,
        ExportFormat::Ply => MeshFormat::Ply,
    };
    let dir = OutputDir::create("--out", &args.out, args.force)?;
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
    if let Some(why) = halted {
        bail!("{why} (wrote {files} mesh files to {})", args.out.display());
    }
    let n = schedule.len().max(1) as f64;
    log::info!(
        "wrote {files} mesh files ({} frames) of {} beads to {}: per frame field {:.1} ms, extraction {:.1} ms, write {:.1} ms ({} threads)",
        schedule.len(),
        sim.beads(),
        args.out.display(),
        field_ms / n,
        extract_ms / n,
        write_ms / n,
        rayon::current_num_threads()
    );
    Ok(())
}

/// `springbead view`: the window.
fn view(args: &ViewArgs) -> anyhow::Result<()> {
    use springbead::session::{Replay, Setup};
    check_ranges(&[
        ("--width", args.width, 64, 8192),
        ("--height", args.height, 64, 8192),
    ])?;
    if args.exit_after_frames == Some(0) {
        bail!("--exit-after-frames 0: out of range (allowed: 1 or more)");
    }
    let setup = Setup {
        backend: args.backend,
        seed: args.seed,
        beads: args.beads,
        connections: args.connections,
        ..Setup::for_scene(&args.scene)
    };
    // Check the scene before a window opens.
    setup.load_scene(None)?;
    let replay = match &args.replay {
        Some(f) => Some(Replay::from_file(f)?),
        None => None,
    };
    springbead::viewer::app::run(springbead::viewer::app::ViewOptions {
        setup,
        base: None,
        replay,
        exit_after_frames: args.exit_after_frames.unwrap_or(0),
        screenshot: args.screenshot.clone(),
        size: (args.width, args.height),
    })
}

/// `springbead replay`: a replay file played headless.
fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    use springbead::render::{Capture, save_png};
    use springbead::session::{Replay, Session, gpu_for};
    check_ranges(&[
        ("--width", args.width, 16, 8192),
        ("--height", args.height, 16, 8192),
        ("--slices", args.slices, 1, 4096),
    ])?;
    if args.every == 0 {
        bail!("--every 0: out of range (allowed: 1 or more)");
    }
    /// Writes `snapshot_NAME.json` (the summary of the state now) for each name.
    fn snapshot_summaries(
        dir: &std::path::Path,
        session: &Session,
        names: &[String],
    ) -> anyhow::Result<()> {
        for name in names {
            springbead::output::write_lines(
                dir,
                &format!("snapshot_{name}.json"),
                &[serde_json::to_string(&session.sim.summary())?],
            )?;
        }
        Ok(())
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
        (None, true) => Some(std::sync::Arc::new(GpuContext::new().map_err(|e| {
            anyhow::anyhow!("pictures need a GPU adapter ({e}); give --no-frames for stats only")
        })?)),
    };
    let mut capture = match &render_ctx {
        Some(ctx) => Some(Capture::new(
            ctx,
            &session.scene,
            args.width,
            args.height,
            args.slices,
        )?),
        None => None,
    };
    let mut stats = vec![format!("{},ms_render", Session::STATS_HEADER)];
    let mut progress = Progress::new("replay: frames", replay.frames);
    // A run the blow-up guard stopped keeps what it made up to its last good state.
    let mut halted = None;
    for _ in 0..replay.frames {
        session.begin_frame()?;
        let snapshots = session.snapshots.clone();
        if let Err(e) = session.step_frame() {
            if session.sim.halted().is_none() {
                return Err(e.context(file));
            }
            halted = Some(e);
            break;
        }
        let f = session.frame - 1;
        let mut ms_render = 0.0;
        if let (Some(ctx), Some(cap), Some(dir)) = (&render_ctx, &mut capture, &dir) {
            let wanted = f % args.every == 0 || !snapshots.is_empty();
            if wanted {
                let t = std::time::Instant::now();
                cap.camera = session.camera;
                let (img, _) = cap.frame(ctx, &session.sim, session.body.spacing_m)?;
                if f % args.every == 0 {
                    save_png(&img, &dir.path().join(format!("frame_{f:05}.png")))?;
                }
                for name in &snapshots {
                    save_png(&img, &dir.path().join(format!("snapshot_{name}.png")))?;
                }
                ms_render = t.elapsed().as_secs_f64() * 1e3;
            }
        }
        if let Some(dir) = &dir {
            snapshot_summaries(dir.path(), &session, &snapshots)?;
        }
        stats.push(format!("{},{ms_render:.3}", session.stats_row()));
        if !session.sim.finite() {
            bail!("{file}: frame {f}: the simulation blew up (positions are not finite)");
        }
        progress.inc(1);
    }
    drop(progress);
    // The events at frame = frames come once the last frame is complete: a snapshot there
    // is of the final state.
    if halted.is_none() {
        session.end_frames().with_context(|| file.clone())?;
        let snapshots = session.snapshots.clone();
        if let (Some(dir), false) = (&dir, snapshots.is_empty()) {
            if let (Some(ctx), Some(cap)) = (&render_ctx, &mut capture) {
                cap.camera = session.camera;
                let (img, _) = cap.frame(ctx, &session.sim, session.body.spacing_m)?;
                for name in &snapshots {
                    save_png(&img, &dir.path().join(format!("snapshot_{name}.png")))?;
                }
            }
            snapshot_summaries(dir.path(), &session, &snapshots)?;
        }
    }
    let summary = session.summary();
    if let (Some(dir), Some(out)) = (dir, &args.out) {
        springbead::output::write_lines(dir.path(), "stats.csv", &stats)?;
        springbead::output::write_lines(
            dir.path(),
            "summary.json",
            &[serde_json::to_string_pretty(&summary)?],
        )?;
        springbead::output::write_file(&dir.path().join("state.bin"), &session.state_bytes())?;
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
    match halted {
        Some(e) => Err(e.context(file)),
        None => Ok(()),
    }
}

/// Checks `--sphere-push`: towards the body, at most 10 km/s (past a few m/s the blow-up
/// guard will say the sphere is too fast).
fn check_sphere_push(speed: f32) -> anyhow::Result<()> {
    if !(speed.is_finite() && (0.0..=1e4).contains(&speed)) {
        bail!("--sphere-push {speed}: out of range (allowed: 0 to 10000 m/s)");
    }
    Ok(())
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
