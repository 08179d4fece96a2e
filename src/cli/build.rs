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
    // Each material in both forms: as the solver takes it, per bead and per spring, and
    // in physical units for the beads and springs this body has.
    let params = crate::sim::Params::from_scene(&scene, &built);
    let res = crate::session::resolution(&scene, &built);
    let cal = crate::body::units::Calibration::shipped();
    let units: Vec<_> = scene
        .materials
        .iter()
        .enumerate()
        .map(|(i, d)| res.report(i, d, &params.materials[i], cal))
        .collect();
    if args.json {
        let mut v = serde_json::to_value(r)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("bead_volume_m3".into(), built.bead_volume_m3.into());
            o.insert("cell_m".into(), f64::from(params.cell_m).into());
            o.insert("pressure_n_m".into(), f64::from(params.pressure_n_m).into());
            o.insert(
                "bulk_modulus_pa".into(),
                res.bulk_modulus_pa(params.pressure_n_m as f64).into(),
            );
            o.insert("units".into(), serde_json::to_value(&units)?);
        }
        println!("{}", serde_json::to_string(&v)?);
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
        for u in &units {
            println!(
                "  {} ({}): {:.4e} kg a bead ({:.0} kg/m³), springs {:.4e} N/m ({:.4e} Pa shear modulus), dashpots {:.4e} N s/m ({:.3e} s)",
                u.name,
                u.given,
                u.mass_kg,
                u.density_kg_m3,
                u.stiffness_n_per_m,
                u.shear_modulus_pa,
                u.damping_n_s_per_m,
                u.retardation_time_s
            );
        }
    }
    Ok(())
}
