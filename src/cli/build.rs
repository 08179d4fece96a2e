//! `springbead build`: a body built and reported, optionally written as raw arrays.

use std::path::PathBuf;

use clap::Args;

use super::{BodyArgs, load_scene};
use crate::body;
use crate::output::OutputDir;
use crate::sim::{IntegratorKind, Simulation};

#[derive(Args)]
pub(super) struct BuildArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// Print the report as one JSON line.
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
}

pub(super) fn run(args: &BuildArgs) -> anyhow::Result<()> {
    let scene = load_scene(&args.body)?;
    let dir = args
        .raw_out
        .as_deref()
        .map(|out| OutputDir::create("--raw-out", out, args.force))
        .transpose()?;
    let built = body::build(&scene)?;
    if let Some(dir) = dir {
        let sim = Simulation::for_scene(&scene, &built, IntegratorKind::ExplicitEuler)?;
        crate::bench::raw_body::write(dir.path(), &sim, &scene)?;
        dir.finish()?;
    }
    let r = &built.report;
    if args.json {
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
