//! `springbead bench`: accuracy, stability and speed, each a CSV and a chart.

use anyhow::bail;
use clap::Subcommand;

use super::OutArgs;

use crate::bench::{accuracy, rheology, speed, stability};
use crate::sim::IntegratorKind;

#[derive(Subcommand)]
pub(super) enum BenchCommand {
    /// Error against cost of every integrator over a ladder of time steps, on analytic
    /// cases and the poked bunny (accuracy.csv, accuracy.png).
    Accuracy {
        #[command(flatten)]
        out: OutArgs,
        /// Fewer steps, smaller bodies, shorter runs (for CI).
        #[arg(long)]
        quick: bool,
    },
    /// Convergence in space: the bunny (physical units) at 2500 to 40,000 beads, three
    /// seeds each, its sag at rest, lowest frequency, poke travel and peak force on the
    /// sphere against the finest size, with observed orders and cost (convergence.csv,
    /// convergence_seeds.csv, convergence_orders.csv, convergence_series.csv,
    /// convergence.png).
    Convergence {
        #[command(flatten)]
        out: OutArgs,
        /// 1500 to 12,000 beads (for CI).
        #[arg(long)]
        quick: bool,
        /// Bead counts, comma separated, coarsest first (default: the ladder above).
        #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
        sizes: Vec<u32>,
        /// An accuracy.csv (`bench accuracy`) whose bunny rows the chart's cost panel adds:
        /// error against cost over the time step too.
        #[arg(long)]
        accuracy: Option<std::path::PathBuf>,
    },
    /// Measured against predicted critical time step over stiffness and connections
    /// (stability.csv, stability.png).
    Stability {
        #[command(flatten)]
        out: OutArgs,
        /// Fewer stiffnesses and connection counts, smaller bodies (for CI).
        #[arg(long)]
        quick: bool,
    },
    /// A virtual rheometer: stress relaxation, creep and a frequency sweep of a sample at
    /// 4 to 20 connections per bead and melted, each fitted (rheology.csv, rheology.png).
    Rheology {
        #[command(flatten)]
        out: OutArgs,
        /// Smaller samples, shorter tests, three frequencies (for CI).
        #[arg(long)]
        quick: bool,
        /// Also write the calibration: per connection count the measured equilibrium shear
        /// modulus over the affine modulus of the sample's springs (`--out-file`).
        #[arg(long)]
        calibrate: bool,
        /// Where `--calibrate` writes the calibration (TOML, written through a temporary
        /// file and renamed).
        #[arg(
            long,
            default_value = "assets/calibration.toml",
            requires = "calibrate"
        )]
        out_file: std::path::PathBuf,
    },
    /// The live viewer in a window (under Xvfb where there is no display): the sphere
    /// driven into the bunny while it draws `--frames` frames with adaptive quality on,
    /// then as many with it off, the camera still, then both again with the camera turning
    /// (every frame draws the volume anew); drawn fps, frame-time percentiles, render
    /// scale and real-time factor of each (interactive.csv, frames.csv, and the window's
    /// last frame, last_frame.png). Timings of this machine now.
    Interactive {
        #[command(flatten)]
        out: OutArgs,
        /// A built-in scene name (see `springbead scenes`) or a scene file (.toml).
        #[arg(long, default_value = "bunny")]
        scene: String,
        /// Beads to fill the bodies with (default: the scene's).
        #[arg(long, allow_negative_numbers = true)]
        beads: Option<u32>,
        /// Frames drawn in each phase.
        #[arg(long, allow_negative_numbers = true, default_value_t = 300)]
        frames: u64,
        /// Window width, pixels.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1280)]
        width: u32,
        /// Window height, pixels.
        #[arg(long, allow_negative_numbers = true, default_value_t = 720)]
        height: u32,
        /// Only the phases with adaptive quality on.
        #[arg(long)]
        adaptive_only: bool,
        /// Degrees the camera turns per frame in the turning phases (0: no such phases).
        #[arg(long, allow_negative_numbers = true, default_value_t = 2.0)]
        orbit: f32,
        /// No window: the same viewer draws into an offscreen target at the window's pace
        /// (a GPU machine without a display; no panel, no present).
        #[arg(long)]
        headless: bool,
    },
    /// Milliseconds per full step and per stage at several bead counts (speed.csv,
    /// speed.png).
    Speed {
        #[command(flatten)]
        out: OutArgs,
        /// Bead counts, comma separated.
        #[arg(
            long,
            allow_negative_numbers = true,
            value_delimiter = ',',
            default_value = "20000,100000,1000000"
        )]
        sizes: Vec<u32>,
        /// Connections per bead of the bodies timed.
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
    },
}

pub(super) fn run(which: BenchCommand) -> anyhow::Result<()> {
    match which {
        BenchCommand::Accuracy { out, quick } => {
            let dir = out.create()?;
            let rows = accuracy::run(accuracy::AccuracyConfig { quick }, |l| log::info!("{l}"));
            accuracy::write_outputs(&rows, dir.path())?;
            dir.finish()?;
            log::info!("wrote {}/accuracy.csv and accuracy.png", out.out.display());
        }
        BenchCommand::Convergence {
            out,
            quick,
            sizes,
            accuracy,
        } => convergence(&out, quick, sizes, accuracy.as_deref())?,
        BenchCommand::Stability { out, quick } => {
            let dir = out.create()?;
            let rows = stability::run(quick, |l| log::info!("{l}"));
            stability::write_outputs(&rows, dir.path())?;
            dir.finish()?;
            log::info!(
                "wrote {}/stability.csv and stability.png",
                out.out.display()
            );
        }
        BenchCommand::Rheology {
            out,
            quick,
            calibrate,
            out_file,
        } => {
            let dir = out.create()?;
            let start = std::time::Instant::now();
            let cfg = rheology::RheologyConfig::new(quick);
            let runs = rheology::run_with_affine(&cfg, |l| log::info!("{l}"))?;
            // Checked before anything is written: a calibration that cannot be made fails
            // the command whole.
            let points = if calibrate {
                Some(rheology::calibration_points(&runs)?)
            } else {
                None
            };
            let results: Vec<_> = runs.into_iter().map(|(r, _)| r).collect();
            rheology::write_outputs(&results, dir.path())?;
            dir.finish()?;
            log::info!(
                "wrote {}/rheology.csv and rheology.png ({:.0} s)",
                out.out.display(),
                start.elapsed().as_secs_f64()
            );
            if let Some(points) = points {
                let command = format!(
                    "springbead bench rheology --calibrate{} ({} beads per sample, the step held {} s, {} frequencies)",
                    if quick { " --quick" } else { "" },
                    cfg.beads,
                    cfg.hold_s,
                    cfg.frequencies
                );
                rheology::write_calibration(&out_file, &points, &command, &cfg)?;
                for p in &points {
                    log::info!(
                        "{} connections: G {:.4e} Pa{}, affine {:.4e} Pa, ratio {:.4}",
                        p.count,
                        p.g_measured_pa,
                        if p.floored {
                            " (floor: G' at the lowest frequency)"
                        } else {
                            ""
                        },
                        p.g_affine_pa,
                        p.ratio
                    );
                }
                log::info!("wrote {}", out_file.display());
            }
        }
        BenchCommand::Interactive {
            out,
            scene,
            beads,
            frames,
            width,
            height,
            adaptive_only,
            orbit,
            headless,
        } => interactive(
            &out,
            &scene,
            beads,
            frames,
            (width, height),
            (adaptive_only, headless),
            orbit,
        )?,
        BenchCommand::Speed {
            out,
            sizes,
            connections,
            steps,
            repeats,
            integrator,
            no_gpu,
        } => {
            if steps == 0 || repeats == 0 || sizes.contains(&0) {
                bail!(
                    "--steps {steps}, --repeats {repeats}, --sizes {sizes:?}: out of range (allowed: 1 or more each)"
                );
            }
            let dir = out.create()?;
            let cfg = speed::SpeedConfig {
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
            let rows = speed::run(&cfg, |line| log::info!("{line}"))?;
            speed::write_csv(&rows, dir.path())?;
            speed::write_chart(&rows, dir.path())?;
            dir.finish()?;
            log::info!("wrote {}/speed.csv and speed.png", out.out.display());
        }
    }
    Ok(())
}

/// `bench convergence`: the ladder, its CSV files and chart.
fn convergence(
    out: &OutArgs,
    quick: bool,
    sizes: Vec<u32>,
    accuracy: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use crate::bench::convergence::{self, ConvergenceConfig};
    let mut cfg = if quick {
        ConvergenceConfig::quick()
    } else {
        ConvergenceConfig::full()
    };
    if !sizes.is_empty() {
        if sizes.len() < 2 || sizes.iter().any(|&n| !(100..=2_000_000).contains(&n)) {
            bail!(
                "--sizes {sizes:?}: out of range (allowed: two or more counts, 100 to 2000000 each)"
            );
        }
        cfg.sizes = sizes;
    }
    // Read first: a bad file fails before the runs.
    let accuracy = accuracy.map(convergence::read_accuracy_bunny).transpose()?;
    let dir = out.create()?;
    let start = std::time::Instant::now();
    log::info!(
        "bench convergence over {:?} beads on {} threads",
        cfg.sizes,
        rayon::current_num_threads()
    );
    let (result, series) = convergence::run(&cfg, |l| log::info!("{l}"))?;
    for line in result.order_lines() {
        log::info!("order: {line}");
    }
    convergence::write_outputs(&result, &series, accuracy.as_deref(), dir.path())?;
    dir.finish()?;
    log::info!(
        "wrote {}/convergence.csv and convergence.png ({:.0} s)",
        out.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `bench interactive`: one window, its phases, two CSV files.
fn interactive(
    out: &OutArgs,
    scene: &str,
    beads: Option<u32>,
    frames: u64,
    size: (u32, u32),
    (adaptive_only, headless): (bool, bool),
    orbit: f32,
) -> anyhow::Result<()> {
    use crate::viewer::script::{Phase, PhaseSummary, Script, frames_csv};
    super::check_ranges(&[(
        "--frames",
        u32::try_from(frames).unwrap_or(u32::MAX),
        2,
        100_000,
    )])?;
    if !(orbit.is_finite() && orbit.abs() <= 90.0) {
        bail!("--orbit {orbit}: out of range (allowed: -90 to 90 degrees per frame)");
    }
    let mut phases = Vec::new();
    for orbit_deg in [0.0, orbit] {
        if orbit_deg == 0.0 && !phases.is_empty() {
            continue;
        }
        for adaptive in [true, false] {
            if adaptive || !adaptive_only {
                phases.push(Phase {
                    frames,
                    adaptive,
                    orbit_deg,
                });
            }
        }
    }
    // The sphere goes in at 0.3 m/s for 3 simulated seconds: at the pace of a slow machine
    // it is still pushing when the run ends.
    log::info!("{} phases of {frames} frames", phases.len());
    let script = Script {
        phases: phases.clone(),
        sphere_push: Some((0.3, 90)),
    };
    let dir = out.create()?;
    let opts = crate::viewer::app::ViewOptions {
        setup: crate::session::Setup {
            beads,
            ..crate::session::Setup::for_scene(scene)
        },
        base: None,
        replay: None,
        exit_after_frames: 0,
        screenshot: Some(dir.path().join("last_frame.png")),
        size,
        adaptive_quality: true,
        script: Some(script),
    };
    let report = if headless {
        super::check_ranges(&[
            ("--width", size.0, 64, 8192),
            ("--height", size.1, 64, 8192),
        ])?;
        opts.setup.load_scene(None)?;
        crate::viewer::headless::run(opts)?
    } else {
        super::view::open_report(opts)?
    };
    let mut csv = String::from(PhaseSummary::CSV_HEADER);
    csv.push('\n');
    for (i, p) in phases.iter().enumerate() {
        let Some(s) = PhaseSummary::of(&report.frames, i, p) else {
            continue;
        };
        log::info!(
            "adaptive quality {}, camera turning {}°/frame: {} frames, {:.1} fps (p50; mean {:.1}), frame time p50 {:.1} ms, p95 {:.1} ms, scale {:.2}, {} slices; real time ×{:.3} ({:.0} steps/s, {:.2} ms per step × {}), {} simulated frames, centroid moved {:.4} m, sphere {:.3} m",
            if p.adaptive { "on" } else { "off" },
            p.orbit_deg,
            s.frames,
            s.fps_p50,
            s.fps_mean,
            s.frame_ms_p50,
            s.frame_ms_p95,
            s.render_scale_p50,
            s.slices_p50,
            s.real_time_factor,
            s.steps_per_s,
            s.step_ms_p50,
            s.steps_per_frame,
            s.sim_frames,
            s.centroid_moved_m,
            s.sphere_moved_m
        );
        csv.push_str(&s.csv_row());
        csv.push('\n');
    }
    // last_frame.png: the window as it showed the last frame (written when the run ended).
    std::fs::write(dir.path().join("interactive.csv"), csv)?;
    std::fs::write(dir.path().join("frames.csv"), frames_csv(&report.frames))?;
    dir.finish()?;
    log::info!(
        "wrote {}/interactive.csv, frames.csv and last_frame.png ({} at {}x{})",
        out.out.display(),
        report.adapter,
        size.0,
        size.1
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    use super::super::{Cli, Command};
    use super::BenchCommand;

    fn sizes(args: &[&str]) -> Vec<u32> {
        let cli = Cli::try_parse_from(
            ["springbead", "bench", "speed", "--out", "x"]
                .iter()
                .chain(args),
        )
        .expect("parses");
        match cli.command {
            Some(Command::Bench {
                which: BenchCommand::Speed { sizes, .. },
            }) => sizes,
            _ => panic!("not bench speed"),
        }
    }

    #[test]
    fn the_speed_sizes_default_is_the_comma_separated_form_it_shows() {
        let default = sizes(&[]);
        assert_eq!(default, [20_000, 100_000, 1_000_000]);
        assert_eq!(sizes(&["--sizes", "20000,100000,1000000"]), default);
        assert_eq!(sizes(&["--sizes", "500"]), [500]);
    }
}
