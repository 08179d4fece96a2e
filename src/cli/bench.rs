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
    },
    /// Milliseconds per full step and per stage at several bead counts (speed.csv,
    /// speed.png).
    Speed {
        #[command(flatten)]
        out: OutArgs,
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
        BenchCommand::Rheology { out, quick } => {
            let dir = out.create()?;
            let start = std::time::Instant::now();
            let results = rheology::run(quick, |l| log::info!("{l}"))?;
            rheology::write_outputs(&results, dir.path())?;
            dir.finish()?;
            log::info!(
                "wrote {}/rheology.csv and rheology.png ({:.0} s)",
                out.out.display(),
                start.elapsed().as_secs_f64()
            );
        }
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
