//! A small ball of beads and springs falling from 2 m, without pressure, floor or sphere,
//! against the closed forms of free fall and of fall with linear bead drag: every CPU
//! integrator, and the GPU's three (skipped loudly where there is no adapter, never under
//! `CI`), at dt = 0.4 ms and 0.1 ms.
//!
//! The springs start at rest and gravity and drag act alike on every bead, so the ball moves
//! as one rigid body and its centre of mass follows the one-bead equations exactly; what the
//! tests catch is a method that loses (or gains) part of the external acceleration, such as
//! one whose per-substep change of an f32 position is below the position's rounding.

use std::sync::Arc;

use springbead::body::{self, Body};
use springbead::scene::Scene;
use springbead::sim::gpu::{GpuContext, GpuSolver};
use springbead::sim::{IntegratorKind, Params, Simulation};

/// Height of the ball's centre at the start, m.
const Y0_M: f64 = 2.0;
/// Length of the fall, s.
const FALL_S: f64 = 0.6;
/// Gravity, m/s² (downwards).
const G_M_S2: f64 = 9.81;
/// Mass of one bead, kg.
const MASS_KG: f64 = 0.01;
/// Bead drag ζ, N·s/m: m/ζ = 0.5 s, so over the 0.6 s the drag takes about a third of the
/// free fall's distance and the exponential is far from its small-t expansion.
const DRAG_N_S_PER_M: f64 = 0.02;
/// The step sizes of the issue: 0.4 ms (near the scenes' automatic steps) and 0.1 ms.
const DTS_S: [f32; 2] = [4e-4, 1e-4];
/// Largest relative error of the fall distance. Every method is at least first order, and
/// a first-order method's error on uniform acceleration is about dt/t = 0.07 % at 0.4 ms;
/// the f32 positions near 2 m round to 1.2e-7 m per step, at most 1500-6000 steps of which
/// (systematic in the worst case) is below 0.05 % of the 1.2-1.8 m fall. 0.5 % leaves room
/// for both and still fails a method that loses a fraction of gravity (XPBD lost 38-100 %).
const TOLERANCE: f64 = 5e-3;

fn scene() -> Scene {
    let toml = format!(
        r#"
name = "free_fall_ball"
beads = 300
seed = 3

[[materials]]
name = "rubber"
connections = 12
stiffness_n_per_m = 400.0
damping_n_s_per_m = 0.6
strain_threshold = 10.0
mass_kg = {MASS_KG}

[[bodies]]
material = "rubber"
center_m = [0.0, {Y0_M}, 0.0]
shape = {{ kind = "sphere", radius_m = 0.1 }}

[solver]
gravity_m_s2 = [0.0, -{G_M_S2}, 0.0]
pressure_n_m = 0.0
cutting = false
"#
    );
    Scene::from_toml(&toml, "free-fall ball").expect("the free-fall scene is valid")
}

/// The ball and its parameters: no pressure, floor or sphere, bead drag `drag`, step `dt`.
fn ball(drag: f64, dt: f32) -> (Body, Params) {
    let scene = scene();
    let b = body::build(&scene).expect("builds");
    let mut p = Params::from_scene(&scene, &b);
    p.pressure_n_m = 0.0;
    p.floor = None;
    p.sphere = None;
    p.cutting = false;
    p.melt_rate_per_s = 0.0;
    p.drag_n_s_per_m = drag as f32;
    p.dt_s = dt;
    (b, p)
}

/// The distance the centre of mass falls in `t` seconds under drag ζ (0: free fall):
/// y0 - y = g t²/2, or (g m/ζ)(t - (m/ζ)(1 - exp(-ζ t/m))).
fn exact_fall_m(drag: f64, t: f64) -> f64 {
    if drag == 0.0 {
        return G_M_S2 * t * t / 2.0;
    }
    let tau = MASS_KG / drag;
    G_M_S2 * tau * (t - tau * (1.0 - (-t / tau).exp()))
}

/// Height of the centre of mass (every bead has the same mass), m.
fn centre_y(pos: &[glam::Vec3A]) -> f64 {
    pos.iter().map(|p| p.y as f64).sum::<f64>() / pos.len() as f64
}

fn steps_for(dt: f32, fall_s: f64) -> u64 {
    (fall_s / dt as f64).round() as u64
}

/// Compares the fall after `steps` steps of `dt` from `y_start` with the closed form: the
/// failure, if any, as one line (every run is checked before the test fails, so its output
/// shows all of them).
fn check_fall(
    label: &str,
    drag: f64,
    dt: f32,
    steps: u64,
    y_start: f64,
    y_end: f64,
) -> Option<String> {
    let t = steps as f64 * dt as f64;
    let want = exact_fall_m(drag, t);
    let got = y_start - y_end;
    let rel = (got - want) / want;
    eprintln!(
        "{label}: dt {dt:e} s, drag {drag} N s/m: fell {got:.6} m in {t:.3} s, closed form {want:.6} m, error {:+.4} %",
        rel * 100.0
    );
    (rel.abs() >= TOLERANCE).then(|| {
        format!(
            "{label}: dt {dt:e} s, drag {drag} N s/m: fell {got:.6} m, the closed form {want:.6} m ({:+.3} %)",
            rel * 100.0
        )
    })
}

fn assert_no_failures(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{} of the falls miss their closed form by more than {} %:\n{}",
        failures.len(),
        TOLERANCE * 100.0,
        failures.join("\n")
    );
}

fn cpu_fall(kind: IntegratorKind, drag: f64, dts: &[f32], fall_s: f64, failures: &mut Vec<String>) {
    for &dt in dts {
        let (b, p) = ball(drag, dt);
        let mut sim = Simulation::new(&b, p, kind).expect("valid");
        let y_start = centre_y(&sim.state.pos);
        assert!(
            (y_start - Y0_M).abs() < 0.01,
            "the ball starts at {y_start}"
        );
        let steps = steps_for(dt, fall_s);
        sim.run(steps);
        assert!(sim.finite(), "{kind}: not finite");
        assert_eq!(sim.halted(), None);
        assert_eq!(
            sim.guard.restores, 0,
            "{kind}: the blow-up guard stepped in"
        );
        failures.extend(check_fall(
            &kind.to_string(),
            drag,
            dt,
            steps,
            y_start,
            centre_y(&sim.state.pos),
        ));
    }
}

#[test]
fn every_cpu_integrator_falls_freely_as_the_closed_form() {
    let mut failures = Vec::new();
    for kind in IntegratorKind::ALL {
        cpu_fall(*kind, 0.0, &DTS_S, FALL_S, &mut failures);
    }
    assert_no_failures(&failures);
}

#[test]
fn every_cpu_integrator_falls_with_bead_drag_as_the_closed_form() {
    let mut failures = Vec::new();
    for kind in IntegratorKind::ALL {
        cpu_fall(*kind, DRAG_N_S_PER_M, &DTS_S, FALL_S, &mut failures);
    }
    assert_no_failures(&failures);
}

/// The viewer's steps go down to 1e-5 s and below, where a substep of XPBD (dt/4) moves a
/// bead at rest by g (dt/4)² = 6e-11 m, 2000 times less than the rounding of its position.
/// Over 0.05 s (5000 steps, a fall of 12 mm) a first-order method is off by dt/t = 0.02 %;
/// the rounding of each step's x + v dt is up to 1.2e-7 m but sweeps through both signs as
/// v dt grows (measured: every method within 0.04 %), so 0.5 % still holds and still fails
/// a method that loses gravity. (At 1e-6 s every method is off by about 6 %: the f32
/// positions' rounding, not the method.)
#[test]
fn every_cpu_integrator_falls_freely_at_a_step_of_ten_microseconds() {
    let mut failures = Vec::new();
    for kind in IntegratorKind::ALL {
        cpu_fall(*kind, 0.0, &[1e-5], 0.05, &mut failures);
    }
    assert_no_failures(&failures);
}

fn gpu() -> Option<Arc<GpuContext>> {
    match GpuContext::new() {
        Ok(ctx) => {
            eprintln!(
                "free fall on {} ({}, {})",
                ctx.adapter.name, ctx.adapter.backend, ctx.adapter.device_type
            );
            Some(Arc::new(ctx))
        }
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must have a GPU adapter (lavapipe): {e}"
            );
            eprintln!(
                "\n*** SKIPPED: no GPU adapter ({e}); the GPU's fall is NOT tested on this machine ***\n"
            );
            None
        }
    }
}

/// The integrators the GPU backend has.
const GPU_KINDS: [IntegratorKind; 3] = [
    IntegratorKind::ExplicitEuler,
    IntegratorKind::SymplecticEuler,
    IntegratorKind::VelocityVerlet,
];

fn gpu_fall(drag: f64) {
    let Some(ctx) = gpu() else { return };
    let mut failures = Vec::new();
    for kind in GPU_KINDS {
        for dt in DTS_S {
            let (b, p) = ball(drag, dt);
            let mut sim = Simulation::new(&b, p, kind).expect("valid");
            let y_start = centre_y(&sim.state.pos);
            let mut solver = GpuSolver::new(ctx.clone(), &sim).expect("GPU solver");
            let steps = steps_for(dt, FALL_S);
            solver.run(steps).expect("GPU steps");
            solver.download_into(&mut sim).expect("readback");
            assert!(sim.finite(), "{kind} on the GPU: not finite");
            assert_eq!(sim.steps, steps);
            failures.extend(check_fall(
                &format!("{kind} on the GPU"),
                drag,
                dt,
                steps,
                y_start,
                centre_y(&sim.state.pos),
            ));
        }
    }
    assert_no_failures(&failures);
}

#[test]
fn the_gpu_integrators_fall_freely_as_the_closed_form() {
    gpu_fall(0.0);
}

#[test]
fn the_gpu_integrators_fall_with_bead_drag_as_the_closed_form() {
    gpu_fall(DRAG_N_S_PER_M);
}
