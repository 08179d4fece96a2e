//! `springbead material`: connections, stiffness and damping for a target relaxation time
//! (and modulus), from the rheometer's measured curves, then measured (and the damping
//! corrected where it missed). Prints one answer, as a `[[materials]]` table to paste into a
//! scene; the curves go to stderr.

use clap::Args;

use crate::bench::rheology::{CONNECTIONS, MaterialSpec, RheologyConfig, inverse};

#[derive(Args)]
pub(super) struct MaterialArgs {
    /// Target relaxation time, s (the decay time of the stress after a step strain).
    #[arg(long, allow_negative_numbers = true)]
    relaxation_time: f64,
    /// Target equilibrium shear modulus, Pa (default: keep the yolk's stiffness).
    #[arg(long, allow_negative_numbers = true)]
    modulus: Option<f64>,
}

pub(super) fn run(args: &MaterialArgs) -> anyhow::Result<()> {
    if !(args.relaxation_time.is_finite() && args.relaxation_time > 0.0) {
        anyhow::bail!(
            "--relaxation-time {}: out of range (allowed: above 0 s)",
            args.relaxation_time
        );
    }
    if let Some(g) = args.modulus
        && !(g.is_finite() && g > 0.0)
    {
        anyhow::bail!("--modulus {g}: out of range (allowed: above 0 Pa)");
    }
    // The curves are measured on the bench's quick samples, and so is the suggestion.
    // The target is checked against the curves of the quick hold first, so a target out of
    // range costs no long hold.
    let quick = RheologyConfig::new(true);
    inverse::measure_curves(&CONNECTIONS, &quick)?.suggest(args.relaxation_time, args.modulus)?;
    let cfg = inverse::config_for(&quick, args.relaxation_time);
    eprintln!(
        "measuring the curves: the egg's yolk at {CONNECTIONS:?} connections, {} beads, the step held {} s",
        cfg.beads, cfg.hold_s
    );
    let curves = inverse::measure_curves(&CONNECTIONS, &cfg)?;
    eprintln!(
        "measured (stiffness {} N/m, damping {} N s/m):",
        curves.stiffness_n_per_m, curves.damping_n_s_per_m
    );
    for p in &curves.points {
        eprintln!(
            "  {:>2} connections: equilibrium modulus {:>9.1} Pa, relaxation time {:.4} s",
            p.connections, p.equilibrium_pa, p.relaxation_time_s
        );
    }
    let s = curves.suggest(args.relaxation_time, args.modulus)?;
    let rounds = inverse::measure_suggestion(&s, &curves, &cfg)?;
    for (spec, m) in &rounds {
        log::debug!(
            "damping {:.4} N s/m: relaxation time {:.4} s",
            spec.damping_n_s_per_m,
            m.relaxation_time_s
        );
    }
    // The answer: the material measured nearest the target (the corrected one, where the
    // first missed).
    let miss = |m: &inverse::Measured| (m.relaxation_time_s / args.relaxation_time - 1.0).abs();
    let (spec, m) = rounds
        .iter()
        .min_by(|a, b| miss(&a.1).total_cmp(&miss(&b.1)))
        .ok_or_else(|| anyhow::anyhow!("no material measured"))?;
    print!("{}", scene_lines(args, spec, m, cfg.beads));
    Ok(())
}

/// The answer as scene lines to paste: comments saying what was measured, then one
/// `[[materials]]` table (valid TOML as a whole) of the rheometer's yolk (its bead mass and
/// strain threshold, as the samples of `beads` beads had) with the springs of `spec`.
fn scene_lines(
    args: &MaterialArgs,
    spec: &MaterialSpec,
    m: &inverse::Measured,
    beads: u32,
) -> String {
    let percent = |v: f64, target: f64| 100.0 * (v / target - 1.0);
    let modulus = match args.modulus {
        Some(g) => format!(
            "{:.1} Pa ({:+.1} % of the target {g} Pa)",
            m.equilibrium_pa,
            percent(m.equilibrium_pa, g)
        ),
        None => format!("{:.1} Pa", m.equilibrium_pa),
    };
    format!(
        "# measured: relaxation time {:.4} s ({:+.1} % of the target {} s), equilibrium modulus {modulus}\n\
         # (the rheometer's yolk sample with these springs, per bead, at the sample's\n\
         # {} beads: the per-bead form changes with the bead count); paste into a scene:\n\
         [[materials]]\n\
         name = \"relaxes-in-{}s\"\n\
         connections = {}\n\
         stiffness_n_per_m = {:?}\n\
         damping_n_s_per_m = {:?}\n\
         strain_threshold = {:?}\n\
         mass_kg = {:?}\n",
        m.relaxation_time_s,
        percent(m.relaxation_time_s, args.relaxation_time),
        args.relaxation_time,
        beads,
        args.relaxation_time,
        spec.connections,
        spec.stiffness_n_per_m,
        spec.damping_n_s_per_m,
        crate::bench::rheology::YOLK_STRAIN_THRESHOLD,
        crate::bench::rheology::YOLK_MASS_KG,
    )
}
