//! `springbead material`: connections, stiffness and damping for a target relaxation time
//! (and modulus), from the rheometer's measured curves, then measured.

use clap::Args;

use crate::bench::rheology::{CONNECTIONS, RheologyConfig, inverse};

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
    println!(
        "measured (stiffness {} N/m, damping {} N s/m):",
        curves.stiffness_n_per_m, curves.damping_n_s_per_m
    );
    for p in &curves.points {
        println!(
            "  {:>2} connections: equilibrium modulus {:>9.1} Pa, relaxation time {:.4} s",
            p.connections, p.equilibrium_pa, p.relaxation_time_s
        );
    }
    let s = curves.suggest(args.relaxation_time, args.modulus)?;
    println!(
        "suggested: connections {}, stiffness {:.1} N/m, damping {:.4} N s/m",
        s.spec.connections, s.spec.stiffness_n_per_m, s.spec.damping_n_s_per_m
    );
    println!(
        "predicted: relaxation time {:.4} s, equilibrium modulus {:.1} Pa",
        s.predicted_time_s, s.predicted_modulus_pa
    );
    for (spec, m) in inverse::measure_suggestion(&s, &curves, &cfg)? {
        println!(
            "measured with damping {:.4} N s/m: relaxation time {:.4} s ({:+.1} % of the target), equilibrium modulus {:.1} Pa{}",
            spec.damping_n_s_per_m,
            m.relaxation_time_s,
            100.0 * (m.relaxation_time_s / args.relaxation_time - 1.0),
            m.equilibrium_pa,
            args.modulus.map_or(String::new(), |g| format!(
                " ({:+.1} % of the target)",
                100.0 * (m.equilibrium_pa / g - 1.0)
            ))
        );
    }
    Ok(())
}
