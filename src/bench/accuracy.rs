//! `springbead bench accuracy`: every integrator over a ladder of time steps, against
//! analytic truth (a damped oscillator, a free harmonic chain, an overdamped Rouse chain) and
//! against a reference run (the bunny poked by the sphere, RK4 at a tiny step): error against
//! cost, and whether the run stayed stable.

use std::f64::consts::PI;
use std::time::Instant;

use glam::Vec3A;

use crate::body::{self, Body};
use crate::scene::{Scene, ShapeDesc, registry};
use crate::sim::stability::{self, StabilityBound};
use crate::sim::{IntegratorKind, MaterialParams, Params, Simulation};

/// One line of `accuracy.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct AccuracyRow {
    /// `oscillator`, `chain`, `rouse` or `bunny`.
    pub case: &'static str,
    pub integrator: IntegratorKind,
    pub backend: &'static str,
    pub dt: f64,
    /// Relative error of the case's measure (see each case).
    pub error: f64,
    /// Wall-clock ms per simulated second.
    pub cost_ms_per_sim_s: f64,
    pub stable: bool,
}

impl AccuracyRow {
    /// A CPU row; a measure that came out non-finite counts as error 1 and unstable.
    pub fn measured(
        case: &'static str,
        integrator: IntegratorKind,
        dt: f64,
        error: f64,
        cost_ms_per_sim_s: f64,
        stable: bool,
    ) -> Self {
        Self {
            case,
            integrator,
            backend: "cpu",
            dt,
            error: if error.is_finite() { error } else { 1.0 },
            cost_ms_per_sim_s,
            stable: stable && error.is_finite(),
        }
    }
}

/// How much to measure.
#[derive(Clone, Copy, Debug)]
pub struct AccuracyConfig {
    /// Fewer time steps, smaller bodies and shorter runs (for CI).
    pub quick: bool,
}

/// Parameters with springs alone (no gravity, pressure, drag, floor, sphere or cutting).
pub fn springs_only(mut p: Params) -> Params {
    p.gravity_m_s2 = Vec3A::ZERO;
    p.pressure_n_m = 0.0;
    p.drag_n_s_per_m = 0.0;
    p.floor = None;
    p.sphere = None;
    p.cutting = false;
    p.melt_rate_per_s = 0.0;
    p
}

/// A straight chain of `n` beads `spacing_m` apart with one material.
pub fn chain_body(n: u32, spacing_m: f32, material: MaterialParams) -> (Body, Params) {
    let mut scene = registry::scene("chain").expect("the chain scene is built in");
    if let ShapeDesc::Chain {
        beads,
        spacing_m: s,
    } = &mut scene.bodies[0].shape
    {
        *beads = n;
        *s = spacing_m;
    }
    let m = &mut scene.materials[0];
    m.stiffness_n_per_m = Some(material.stiffness_n_per_m);
    m.damping_n_s_per_m = Some(material.damping_n_s_per_m);
    m.mass_kg = Some(material.mass_kg);
    m.strain_threshold = material.strain_threshold;
    let body = body::build(&scene).expect("a chain always builds");
    let mut p = springs_only(Params::from_scene(&scene, &body));
    p.materials[0] = material;
    (body, p)
}

/// Runs `sim` for `steps` steps with `each(step, sim)` after every step; returns the wall ms.
fn timed(sim: &mut Simulation, steps: u64, each: impl FnMut(u64, &Simulation) + Send) -> f64 {
    let t = Instant::now();
    sim.run_with(steps, each);
    t.elapsed().as_secs_f64() * 1e3
}

/// A straight chain displaced along its axis in the shape of normal mode p of a free chain,
/// u_q = A cos(p π (q + ½) / N), and the projection that reads the mode back.
pub struct ChainMode {
    order: Vec<usize>,
    shape: Vec<f64>,
    norm: f64,
}

impl ChainMode {
    /// A simulation of `body` (guard off) started in mode `p` with amplitude `amp` (m).
    pub fn start(
        body: &Body,
        params: Params,
        kind: IntegratorKind,
        p: u32,
        amp: f32,
    ) -> Option<(Simulation, Self)> {
        let mut sim = Simulation::new(body, params, kind).ok()?;
        sim.guard.enabled = false;
        let n = body.positions.len();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| body.positions[a].x.total_cmp(&body.positions[b].x));
        let shape: Vec<f64> = (0..n)
            .map(|q| (p as f64 * PI * (q as f64 + 0.5) / n as f64).cos())
            .collect();
        for (q, &i) in order.iter().enumerate() {
            sim.state.pos[i].x += amp * shape[q] as f32;
        }
        let norm = shape.iter().map(|s| s * s).sum();
        Some((sim, Self { order, shape, norm }))
    }

    /// The mode's coordinate (m) in the simulation's current state.
    pub fn coordinate(&self, sim: &Simulation, body: &Body) -> f64 {
        self.order
            .iter()
            .enumerate()
            .map(|(q, &i)| (sim.state.pos[i].x - body.positions[i].x) as f64 * self.shape[q])
            .sum::<f64>()
            / self.norm
    }
}

/// The damped oscillator: two beads joined by one spring, stretched by u0 and let go.
pub mod oscillator {
    use super::*;

    pub const K: f64 = 100.0;
    pub const C: f64 = 0.05;
    pub const M: f64 = 0.01;
    pub const U0: f64 = 0.01;
    /// Simulated time, s (about two periods).
    pub const T: f64 = 0.1;

    /// ω0 of the relative coordinate (reduced mass m/2).
    pub fn omega0() -> f64 {
        (2.0 * K / M).sqrt()
    }

    /// The closed-form stretch at time t.
    pub fn exact(t: f64) -> f64 {
        let w0 = omega0();
        let gamma = 2.0 * C / M;
        let wd = (w0 * w0 - gamma * gamma / 4.0).sqrt();
        (-gamma * t / 2.0).exp() * U0 * ((wd * t).cos() + gamma / (2.0 * wd) * (wd * t).sin())
    }

    /// Largest |u(t) - exact(t)| / u0 over the run, the cost, and whether |u| stayed below 2 u0.
    pub fn run(kind: IntegratorKind, dt: f64) -> (f64, f64, bool) {
        let material = MaterialParams {
            stiffness_n_per_m: K as f32,
            damping_n_s_per_m: C as f32,
            strain_threshold: 1e6,
            mass_kg: M as f32,
            ..MaterialParams::default()
        };
        let (body, mut p) = chain_body(2, 0.05, material);
        p.dt_s = dt as f32;
        let Ok(mut sim) = Simulation::new(&body, p, kind) else {
            return (f64::INFINITY, 0.0, false);
        };
        sim.guard.enabled = false;
        let rest = body.table.rest_m[0] as f64;
        let (l, r) = if sim.state.pos[0].x < sim.state.pos[1].x {
            (0, 1)
        } else {
            (1, 0)
        };
        sim.state.pos[l].x -= (U0 / 2.0) as f32;
        sim.state.pos[r].x += (U0 / 2.0) as f32;
        let steps = (T / dt).round().max(1.0) as u64;
        let mut worst = 0.0f64;
        let mut bounded = true;
        let ms = timed(&mut sim, steps, |s, sim| {
            let u = (sim.state.pos[r] - sim.state.pos[l]).length() as f64 - rest;
            if !u.is_finite() || u.abs() > 2.0 * U0 {
                bounded = false;
            }
            worst = worst.max((u - exact(s as f64 * dt)).abs() / U0);
        });
        let error = if bounded { worst } else { worst.max(1.0) };
        (error, ms / (steps as f64 * dt), bounded && sim.finite())
    }
}

/// A free harmonic chain in its lowest normal mode: ω_p = 2 sqrt(k/m) sin(p π / 2N).
pub mod harmonic_chain {
    use super::*;

    pub const N: u32 = 64;
    pub const K: f32 = 100.0;
    pub const M: f32 = 0.01;

    pub fn omega(p: u32) -> f64 {
        2.0 * (K as f64 / M as f64).sqrt() * (p as f64 * PI / (2.0 * N as f64)).sin()
    }

    /// The measured frequency of mode p (zero crossings of its modal coordinate over 2.5
    /// periods), the cost, and whether the amplitude stayed bounded.
    pub fn measure(kind: IntegratorKind, dt: f64, p: u32) -> (f64, f64, bool) {
        let material = MaterialParams {
            stiffness_n_per_m: K,
            damping_n_s_per_m: 0.0,
            strain_threshold: 1e6,
            mass_kg: M,
            ..MaterialParams::default()
        };
        let (body, mut params) = chain_body(N, 0.05, material);
        params.dt_s = dt as f32;
        let amp = 0.002f32;
        let Some((mut sim, mode)) = ChainMode::start(&body, params, kind, p, amp) else {
            return (f64::NAN, 0.0, false);
        };
        let modal = |s: &Simulation| mode.coordinate(s, &body);
        let steps = ((2.5 * 2.0 * PI / omega(p)) / dt).ceil() as u64;
        let mut crossings = Vec::new();
        let mut prev = modal(&sim);
        let mut bounded = true;
        let ms = timed(&mut sim, steps, |s, sim| {
            let q = modal(sim);
            if !q.is_finite() || q.abs() > 4.0 * amp as f64 {
                bounded = false;
            }
            if prev.signum() != q.signum() && q != 0.0 && q.is_finite() {
                crossings.push((s as f64 - 1.0 + prev / (prev - q)) * dt);
            }
            prev = q;
        });
        let measured = if crossings.len() >= 3 {
            PI * (crossings.len() - 1) as f64 / (crossings[crossings.len() - 1] - crossings[0])
        } else {
            f64::NAN
        };
        (measured, ms / (steps as f64 * dt), bounded && sim.finite())
    }
}

/// An overdamped Rouse chain: each mode decays with τ_p = ζ / (4 k sin²(p π / 2N)).
pub mod rouse {
    use super::*;

    // Overdamped down to the stiffest mode (ζ² > 16 m k), and inertia shifts τ_3 by only
    // m κ_3 / ζ² = 0.3 %; τ_1 = 0.26 s keeps each step's change far above f32 resolution.
    pub const N: u32 = 16;
    pub const K: f32 = 100.0;
    pub const M: f32 = 1e-4;
    pub const ZETA: f32 = 1.0;

    pub fn tau(p: u32) -> f64 {
        ZETA as f64 / (4.0 * K as f64 * (p as f64 * PI / (2.0 * N as f64)).sin().powi(2))
    }

    /// The measured relaxation time of mode p (log-linear fit of its modal coordinate over
    /// 0.1 τ to 1.5 τ), the cost, and whether it decayed without blowing up.
    pub fn measure(kind: IntegratorKind, dt: f64, p: u32) -> (f64, f64, bool) {
        let material = MaterialParams {
            stiffness_n_per_m: K,
            damping_n_s_per_m: 0.0,
            strain_threshold: 1e6,
            mass_kg: M,
            ..MaterialParams::default()
        };
        let (body, mut params) = chain_body(N, 0.05, material);
        params.dt_s = dt as f32;
        params.drag_n_s_per_m = ZETA;
        let amp = 0.004f32;
        let Some((mut sim, mode)) = ChainMode::start(&body, params, kind, p, amp) else {
            return (f64::NAN, 0.0, false);
        };
        let modal = |s: &Simulation| mode.coordinate(s, &body);
        let tau = tau(p);
        let steps = ((1.5 * tau) / dt).ceil() as u64;
        let (mut sx, mut sy, mut sxx, mut sxy, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut bounded = true;
        let ms = timed(&mut sim, steps, |s, sim| {
            let t = s as f64 * dt;
            let q = modal(sim);
            if !q.is_finite() || q.abs() > 2.0 * amp as f64 {
                bounded = false;
                return;
            }
            if t >= 0.1 * tau && q > 0.0 {
                let y = q.ln();
                sx += t;
                sy += y;
                sxx += t * t;
                sxy += t * y;
                count += 1.0;
            }
        });
        let slope = (count * sxy - sx * sy) / (count * sxx - sx * sx);
        let measured = if count >= 2.0 && slope < 0.0 {
            -1.0 / slope
        } else {
            f64::NAN
        };
        (measured, ms / (steps as f64 * dt), bounded && sim.finite())
    }
}

/// The bunny poked by the sphere, against a reference run.
pub mod bunny {
    use super::*;

    /// A scene of the bunny for accuracy runs: no cutting (a cut is a discontinuity that
    /// makes nearby runs diverge), the sphere starting 5 cm closer and moving in at 1 m/s.
    pub fn scene(beads: u32) -> (Scene, Body, Params) {
        let mut scene = registry::scene("bunny").expect("the bunny scene is built in");
        scene.beads = beads;
        let body = body::build(&scene).expect("the bunny builds");
        let mut p = Params::from_scene(&scene, &body);
        p.cutting = false;
        if let Some(s) = p.sphere.as_mut() {
            let dir = crate::session::push_velocity(s.center_m, &body.positions, 1.0);
            s.center_m += dir * 0.05;
            s.velocity_m_per_s = dir;
        }
        (scene, body, p)
    }

    /// Positions after `horizon_s`, the wall ms, and whether the run stayed finite and bounded.
    pub fn run(
        body: &Body,
        p: Params,
        kind: IntegratorKind,
        dt: f64,
        horizon_s: f64,
    ) -> (Vec<Vec3A>, f64, bool) {
        // A whole number of steps lands exactly on the horizon: runs are compared at the
        // same time, or the poke's own motion would count as error.
        let steps = (horizon_s / dt).round().max(1.0) as u64;
        let mut p = p;
        p.dt_s = (horizon_s / steps as f64) as f32;
        let Ok(mut sim) = Simulation::new(body, p, kind) else {
            return (Vec::new(), 0.0, false);
        };
        sim.guard.enabled = false;
        let ms = timed(&mut sim, steps, |_, _| {});
        let bounded = sim.finite() && sim.summary().max_speed < 100.0;
        (sim.state.pos, ms, bounded)
    }

    /// RMS distance between two runs' positions over the body's size.
    pub fn relative_error(a: &[Vec3A], b: &[Vec3A], size_m: f32) -> f64 {
        if a.len() != b.len() || a.is_empty() {
            return f64::INFINITY;
        }
        let sum: f64 = a
            .iter()
            .zip(b)
            .map(|(x, y)| x.distance_squared(*y) as f64)
            .sum();
        (sum / a.len() as f64).sqrt() / size_m as f64
    }

    pub fn size(body: &Body) -> f32 {
        let (lo, hi) = crate::model::grid::bounds(&body.positions);
        (hi - lo).max_element()
    }
}

/// The time steps an integrator is tried at on a case whose stiffest mode is (κ, γ): from
/// well inside its predicted bound to past it; methods without a bound go as far past
/// symplectic Euler's.
fn ladder(kind: IntegratorKind, kappa: f64, gamma: f64, quick: bool) -> Vec<f64> {
    let base = stability::critical_dt(kind, kappa, gamma)
        .filter(|c| *c > 0.0 && c * kappa.sqrt() > 1e-2)
        .or_else(|| stability::critical_dt(IntegratorKind::SymplecticEuler, kappa, gamma))
        .unwrap_or(1e-3);
    let fractions: &[f64] = if quick {
        &[0.03, 0.12, 0.5, 1.3]
    } else {
        &[0.015, 0.03, 0.06, 0.12, 0.25, 0.5, 0.9, 1.3, 2.0]
    };
    let mut f: Vec<f64> = fractions.to_vec();
    if matches!(kind, IntegratorKind::ImplicitEuler | IntegratorKind::Xpbd) {
        f.extend_from_slice(if quick { &[4.0][..] } else { &[4.0, 10.0][..] });
    }
    f.into_iter().map(|x| x * base).collect()
}

/// Runs the accuracy benchmark; `progress` hears a line per case.
pub fn run(cfg: AccuracyConfig, mut progress: impl FnMut(&str)) -> Vec<AccuracyRow> {
    let mut rows = Vec::new();
    let quick = cfg.quick;
    // (a) The damped oscillator: worst error over the run, relative to u0.
    let (k, g) = (
        oscillator::omega0().powi(2),
        2.0 * oscillator::C / oscillator::M,
    );
    for &kind in IntegratorKind::ALL {
        for dt in ladder(kind, k, g, quick) {
            let (error, cost, stable) = oscillator::run(kind, dt);
            rows.push(AccuracyRow::measured(
                "oscillator",
                kind,
                dt,
                error,
                cost,
                stable,
            ));
        }
    }
    progress("oscillator done");
    // (b) The free chain: relative error of the lowest mode's frequency.
    let k = 4.0 * harmonic_chain::K as f64 / harmonic_chain::M as f64;
    for &kind in IntegratorKind::ALL {
        for dt in ladder(kind, k, 0.0, quick) {
            let (w, cost, stable) = harmonic_chain::measure(kind, dt, 1);
            let error = (w / harmonic_chain::omega(1) - 1.0).abs();
            rows.push(AccuracyRow::measured(
                "chain", kind, dt, error, cost, stable,
            ));
        }
    }
    progress("chain done");
    // (c) The Rouse chain: relative error of τ_1.
    let k = 4.0 * rouse::K as f64 / rouse::M as f64;
    let g = rouse::ZETA as f64 / rouse::M as f64;
    for &kind in IntegratorKind::ALL {
        for dt in ladder(kind, k, g, quick) {
            let (tau, cost, stable) = rouse::measure(kind, dt, 1);
            let error = (tau / rouse::tau(1) - 1.0).abs();
            rows.push(AccuracyRow::measured(
                "rouse", kind, dt, error, cost, stable,
            ));
        }
    }
    progress("rouse done");
    // (d) The bunny poked by the sphere: RMS position error over the body size after a short
    // horizon, against RK4 at a twentieth of its own bound.
    let (beads, horizon) = if quick { (2_000, 0.01) } else { (20_000, 0.04) };
    let (_, body, p) = bunny::scene(beads);
    let mut probe =
        Simulation::new(&body, p, IntegratorKind::Rk4).expect("bunny parameters are valid");
    probe.guard.enabled = false;
    let bound: StabilityBound = probe.stability_bound(stability::AUTO_DT_ITERATIONS);
    let (k, g) = (bound.omega_max_rad_s.powi(2), bound.gamma_per_s);
    let ref_dt = bound.critical_dt(IntegratorKind::Rk4).unwrap_or(1e-4) / 20.0;
    let (reference, _, _) = bunny::run(&body, p, IntegratorKind::Rk4, ref_dt, horizon);
    let size = bunny::size(&body);
    for &kind in IntegratorKind::ALL {
        // The smallest fractions of the bound are the slowest runs at 20k beads and add
        // nothing the analytic cases do not show.
        let base = ladder(kind, k, g, quick);
        let smallest = base.iter().copied().fold(f64::MAX, f64::min);
        for dt in base.into_iter().filter(|dt| quick || *dt >= 4.0 * smallest) {
            let (pos, ms, stable) = bunny::run(&body, p, kind, dt, horizon);
            let error = bunny::relative_error(&pos, &reference, size);
            rows.push(AccuracyRow::measured(
                "bunny",
                kind,
                dt,
                error,
                ms / horizon,
                stable,
            ));
        }
        progress(&format!("bunny {kind} done"));
    }
    rows
}

/// The cheapest (integrator, dt) of a scene whose positions stay within `tolerance` (RMS
/// over the body size) of a reference run over a short horizon, measured on the scene
/// itself: its own front. Returns the choice and its measured error and cost. Only steps
/// within `safety` of an integrator's predicted critical step are tried (a short horizon
/// does not show a slow growth): the choice never needs the blow-up guard.
pub fn choose_for_tolerance(
    body: &Body,
    params: Params,
    tolerance: f64,
    safety: f32,
) -> Option<(IntegratorKind, f64, f64, f64)> {
    let mut probe = Simulation::new(body, params, IntegratorKind::Rk4).ok()?;
    let bound = probe.stability_bound(stability::AUTO_DT_ITERATIONS);
    probe.guard.enabled = false;
    let (k, g) = (bound.omega_max_rad_s.powi(2), bound.gamma_per_s);
    let horizon = 0.01;
    let ref_dt = bound.critical_dt(IntegratorKind::Rk4).unwrap_or(1e-4) / 20.0;
    let (reference, _, _) = bunny::run(body, params, IntegratorKind::Rk4, ref_dt, horizon);
    let size = bunny::size(body);
    let mut best: Option<(IntegratorKind, f64, f64, f64)> = None;
    for &kind in IntegratorKind::ALL {
        let critical = bound.critical_dt(kind);
        for dt in ladder(kind, k, g, true) {
            if critical.is_some_and(|c| dt > c * f64::from(safety)) {
                continue;
            }
            let (pos, ms, stable) = bunny::run(body, params, kind, dt, horizon);
            let error = bunny::relative_error(&pos, &reference, size);
            let cost = ms / horizon;
            if stable && error <= tolerance && best.is_none_or(|b| cost < b.3) {
                best = Some((kind, dt, error, cost));
            }
        }
    }
    best
}

/// Points of `rows` (one case) on the Pareto front of error against cost, cheapest first.
pub fn pareto_front(rows: &[&AccuracyRow]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.stable && r.error > 0.0 && r.cost_ms_per_sim_s > 0.0)
        .map(|r| (r.cost_ms_per_sim_s, r.error))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for (c, e) in pts {
        if e < best {
            best = e;
            front.push((c, e));
        }
    }
    front
}

/// Writes `accuracy.csv` and `accuracy.png` (error against cost, log-log, a panel per case,
/// a line per integrator, the Pareto front in black) into `dir`.
pub fn write_outputs(rows: &[AccuracyRow], dir: &std::path::Path) -> anyhow::Result<()> {
    use super::charts::{Panel, Series, draw, palette};
    let mut lines = vec!["case,integrator,backend,dt,error,cost_ms_per_sim_s,stable".to_string()];
    lines.extend(rows.iter().map(|r| {
        format!(
            "{},{},{},{:e},{:e},{:.4},{}",
            r.case,
            r.integrator.name(),
            r.backend,
            r.dt,
            r.error,
            r.cost_ms_per_sim_s,
            r.stable
        )
    }));
    crate::output::write_lines(dir, "accuracy.csv", &lines)?;
    let cases = [
        ("oscillator", "damped oscillator: worst |u - exact| / u0"),
        ("chain", "harmonic chain: |ω1 / exact - 1|"),
        ("rouse", "Rouse chain: |τ1 / exact - 1|"),
        ("bunny", "bunny poked: RMS position error / size"),
    ];
    let panels: Vec<Panel> = cases
        .iter()
        .map(|(case, title)| {
            let of_case: Vec<&AccuracyRow> = rows.iter().filter(|r| r.case == *case).collect();
            let mut series: Vec<Series> = IntegratorKind::ALL
                .iter()
                .enumerate()
                .map(|(i, kind)| Series {
                    name: kind.name().to_string(),
                    points: of_case
                        .iter()
                        .filter(|r| r.integrator == *kind && r.stable)
                        .map(|r| (r.cost_ms_per_sim_s, r.error))
                        .collect(),
                    color: palette(i),
                    joined: true,
                    emphasis: false,
                })
                .collect();
            series.push(Series {
                name: "Pareto front".into(),
                points: pareto_front(&of_case),
                color: plotters::style::RGBColor(0, 0, 0),
                joined: true,
                emphasis: true,
            });
            Panel {
                title: title.to_string(),
                x_label: "cost, CPU ms per simulated s".into(),
                y_label: "error".into(),
                series,
            }
        })
        .collect();
    draw(&dir.join("accuracy.png"), (1400, 1100), 2, &panels)
}
