//! `springbead bench stability`: the measured critical time step of each explicit
//! integrator against the predicted one (`sim::stability`), over spring stiffness and
//! connections per bead.

use crate::body::{self, Body};
use crate::scene::registry;
use crate::sim::stability::AUTO_DT_ITERATIONS;
use crate::sim::{IntegratorKind, Params, Simulation};

/// The methods that have a bound to measure.
pub const BOUNDED: [IntegratorKind; 4] = [
    IntegratorKind::ExplicitEuler,
    IntegratorKind::SymplecticEuler,
    IntegratorKind::VelocityVerlet,
    IntegratorKind::Rk4,
];

/// One line of `stability.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct StabilityRow {
    pub case: &'static str,
    pub integrator: IntegratorKind,
    pub stiffness: f32,
    pub connections: u32,
    pub dt_predicted: f64,
    pub dt_measured: f64,
}

/// The largest kinetic energy (J) of a run of `steps` steps at `dt`, or infinity when a
/// value stops being finite. Cutting is off (an unstable run would otherwise tear itself
/// apart before it blows up) and so is the guard.
pub fn peak_kinetic_energy(
    body: &Body,
    params: Params,
    kind: IntegratorKind,
    dt: f64,
    steps: u64,
) -> f64 {
    let mut p = params;
    p.dt_s = dt as f32;
    p.cutting = false;
    let Ok(mut sim) = Simulation::new(body, p, kind) else {
        return f64::INFINITY;
    };
    sim.guard.enabled = false;
    let mut peak = 0.0f64;
    for _ in 0..steps.div_ceil(100) {
        sim.run(100);
        if !sim.finite() {
            return f64::INFINITY;
        }
        peak = peak.max(sim.kinetic_energy());
    }
    peak
}

/// The measured critical time step: a geometric bisection, to 1 %, between a step whose run
/// of `steps` steps stays within ten times the peak kinetic energy of a run at half the
/// guess (the same motion, surely stable) and one that exceeds it or stops being finite.
pub fn measure_critical_dt(
    body: &Body,
    params: Params,
    kind: IntegratorKind,
    guess: f64,
    steps: u64,
) -> f64 {
    let limit = 10.0 * peak_kinetic_energy(body, params, kind, 0.5 * guess, steps).max(1e-12);
    let blows_up = |dt: f64| peak_kinetic_energy(body, params, kind, dt, steps) > limit;
    let (mut lo, mut hi) = (guess * 0.7, guess * 1.4);
    for _ in 0..8 {
        if !blows_up(lo) {
            break;
        }
        hi = lo;
        lo *= 0.5;
    }
    for _ in 0..8 {
        if blows_up(hi) {
            break;
        }
        lo = hi;
        hi *= 2.0;
    }
    while hi / lo > 1.01 {
        let mid = (lo * hi).sqrt();
        if blows_up(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (lo * hi).sqrt()
}

/// The bunny with `beads` beads, `connections` per bead and springs of `stiffness` N/m, in
/// the per-bead form (the bench is about a spring's stiffness): beads of 0.01 kg, dashpots
/// of 1.2 N s/m (the scene's 20k-bead values).
pub fn bunny(beads: u32, connections: u32, stiffness: f32) -> (Body, Params) {
    let mut scene = registry::scene("bunny").expect("the bunny scene is built in");
    scene.beads = beads;
    scene.materials[0].connections = connections;
    scene.materials[0].set_per_bead(0.01, stiffness, 1.2);
    scene.solver.pressure_n_m = Some(0.002);
    scene.solver.bulk_modulus_pa = None;
    let body = body::build(&scene).expect("the bunny builds");
    let p = Params::from_scene(&scene, &body);
    (body, p)
}

/// Predicted and measured critical steps over the stiffness × connections grid.
pub fn run(quick: bool, mut progress: impl FnMut(&str)) -> Vec<StabilityRow> {
    let (beads, steps, stiffnesses, connections): (u32, u64, &[f32], &[u32]) = if quick {
        (1_000, 1_500, &[1500.0], &[8, 20])
    } else {
        (2_000, 2_000, &[500.0, 1500.0, 4500.0], &[8, 20])
    };
    let mut rows = Vec::new();
    for &k in stiffnesses {
        for &c in connections {
            let (body, p) = bunny(beads, c, k);
            let sim =
                Simulation::new(&body, p, IntegratorKind::ExplicitEuler).expect("valid parameters");
            let bound = sim.stability_bound(AUTO_DT_ITERATIONS);
            for kind in BOUNDED {
                let predicted = bound.critical_dt(kind).unwrap_or(0.0);
                let measured = measure_critical_dt(&body, p, kind, predicted.max(1e-6), steps);
                progress(&format!(
                    "k = {k} N/m, {c} connections, {kind}: predicted {predicted:.3e} s, measured {measured:.3e} s"
                ));
                rows.push(StabilityRow {
                    case: "bunny",
                    integrator: kind,
                    stiffness: k,
                    connections: c,
                    dt_predicted: predicted,
                    dt_measured: measured,
                });
            }
        }
    }
    rows
}

/// Writes `stability.csv` and `stability.png` (measured against predicted critical step,
/// log-log, a colour per integrator, y = x in black) into `dir`.
pub fn write_outputs(rows: &[StabilityRow], dir: &std::path::Path) -> anyhow::Result<()> {
    use super::charts::{Panel, Series, draw, palette};
    let mut lines =
        vec!["case,integrator,stiffness,connections,dt_predicted,dt_measured".to_string()];
    lines.extend(rows.iter().map(|r| {
        format!(
            "{},{},{},{},{:e},{:e}",
            r.case,
            r.integrator.name(),
            r.stiffness,
            r.connections,
            r.dt_predicted,
            r.dt_measured
        )
    }));
    crate::output::write_lines(dir, "stability.csv", &lines)?;
    let mut series: Vec<Series> = BOUNDED
        .iter()
        .enumerate()
        .map(|(i, kind)| Series {
            name: kind.name().to_string(),
            points: rows
                .iter()
                .filter(|r| r.integrator == *kind)
                .map(|r| (r.dt_predicted, r.dt_measured))
                .collect(),
            color: palette(i),
            joined: false,
            emphasis: false,
        })
        .collect();
    let (lo, hi) = rows
        .iter()
        .flat_map(|r| [r.dt_predicted, r.dt_measured])
        .filter(|v| *v > 0.0)
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo <= hi {
        series.push(Series {
            name: "measured = predicted".into(),
            points: vec![(lo * 0.8, lo * 0.8), (hi * 1.25, hi * 1.25)],
            color: plotters::style::RGBColor(0, 0, 0),
            joined: true,
            emphasis: false,
        });
    }
    let panel = Panel {
        title: "critical time step of the bunny: measured against predicted".into(),
        x_label: "predicted critical dt, s".into(),
        y_label: "measured critical dt, s".into(),
        series,
    };
    draw(&dir.join("stability.png"), (900, 750), 1, &[panel])
}
