//! Integrators against their textbook orders and analytic truth; stability bounds measured
//! against predicted; the blow-up guard at and past the bounds.

use springbead::bench::accuracy::{harmonic_chain, oscillator, rouse};
use springbead::bench::stability::{bunny, measure_critical_dt};
use springbead::sim::stability::AUTO_DT_ITERATIONS;
use springbead::sim::{IntegratorKind, Simulation};

/// Least-squares slope of log(error) against log(dt).
fn order(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (sx, sy, sxx, sxy) = points.iter().fold((0.0, 0.0, 0.0, 0.0), |a, (h, e)| {
        let (x, y) = (h.ln(), e.ln());
        (a.0 + x, a.1 + y, a.2 + x * x, a.3 + x * y)
    });
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

#[test]
fn convergence_orders_on_the_damped_oscillator() {
    let w = oscillator::omega0();
    // ωh ladders in each method's asymptotic range: errors well above f32 rounding (about
    // 1e-6 of u0 over these runs) and well below 1.
    for (kind, expected, wh) in [
        (IntegratorKind::ExplicitEuler, 1.0, [0.004, 0.002, 0.001]),
        (IntegratorKind::SymplecticEuler, 1.0, [0.01, 0.005, 0.0025]),
        (IntegratorKind::VelocityVerlet, 2.0, [0.04, 0.02, 0.01]),
        (IntegratorKind::Rk4, 4.0, [0.4, 0.4 / 2f64.sqrt(), 0.2]),
        (IntegratorKind::ImplicitEuler, 1.0, [0.004, 0.002, 0.001]),
    ] {
        let points: Vec<(f64, f64)> = wh
            .iter()
            .map(|x| {
                let dt = x / w;
                let (error, _, stable) = oscillator::run(kind, dt);
                assert!(stable, "{kind} at ωh = {x}");
                (dt, error)
            })
            .collect();
        let p = order(&points);
        eprintln!("{kind}: measured order {p:.3} (theory {expected})");
        assert!(
            (p - expected).abs() <= 0.15,
            "{kind}: order {p:.3}, expected {expected} ({points:?})"
        );
    }
}

#[test]
fn harmonic_chain_first_three_modes_within_half_a_percent_at_the_default_dt() {
    let scene = springbead::scene::registry::scene("chain").expect("chain");
    let dt = scene.solver.dt_s.expect("the chain scene sets its dt") as f64;
    for p in 1..=3 {
        let (w, _, stable) = harmonic_chain::measure(scene.solver.integrator, dt, p);
        let err = (w / harmonic_chain::omega(p) - 1.0).abs();
        eprintln!(
            "chain mode {p}: {w:.5} rad/s against {:.5} ({:.4} %)",
            harmonic_chain::omega(p),
            err * 100.0
        );
        assert!(
            stable && err < 0.005,
            "mode {p}: {w} rad/s against {} ({:.3} %)",
            harmonic_chain::omega(p),
            err * 100.0
        );
    }
}

#[test]
fn rouse_relaxation_times_within_two_percent() {
    // Implicit Euler at a step of a hundredth of τ_3: first-order error about dt/(2τ) < 1 %.
    let dt = rouse::tau(3) / 100.0;
    for p in 1..=3 {
        let (tau, _, stable) = rouse::measure(IntegratorKind::ImplicitEuler, dt, p);
        let err = (tau / rouse::tau(p) - 1.0).abs();
        eprintln!(
            "Rouse τ_{p}: {tau:.5} s against {:.5} ({:.3} %)",
            rouse::tau(p),
            err * 100.0
        );
        assert!(
            stable && err < 0.02,
            "τ_{p}: {tau} s against {} ({:.2} %)",
            rouse::tau(p),
            err * 100.0
        );
    }
}

#[test]
fn symplectic_euler_critical_dt_on_the_bunny_matches_the_prediction() {
    // A 5000-bead bunny keeps the bisection (about ten runs of 4000 steps) short; the bound is a
    // property of the local spring network, which the bead count does not change.
    let (body, p) = bunny(5000, 20, 1500.0);
    let sim = Simulation::new(&body, p, IntegratorKind::SymplecticEuler).expect("valid");
    let predicted = sim
        .stability_bound(AUTO_DT_ITERATIONS)
        .critical_dt(IntegratorKind::SymplecticEuler)
        .expect("symplectic Euler has a bound");
    let measured = measure_critical_dt(&body, p, IntegratorKind::SymplecticEuler, predicted, 4000);
    let ratio = measured / predicted;
    eprintln!("symplectic Euler on the bunny: measured {measured:e} s, predicted {predicted:e} s");
    assert!(
        (ratio - 1.0).abs() < 0.10,
        "measured {measured:e} s, predicted {predicted:e} s"
    );
}

#[test]
fn the_guard_catches_every_bounded_method_past_its_bound_and_implicit_ones_hold_at_ten_times() {
    let (body, mut p) = bunny(3000, 20, 1500.0);
    p.cutting = false;
    let probe = Simulation::new(&body, p, IntegratorKind::SymplecticEuler).expect("valid");
    let bound = probe.stability_bound(AUTO_DT_ITERATIONS);
    for kind in [
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
        IntegratorKind::Rk4,
    ] {
        let critical = bound.critical_dt(kind).expect("bounded");
        let mut q = p;
        q.dt_s = (1.3 * critical) as f32;
        let mut sim = Simulation::new(&body, q, kind).expect("valid");
        for _ in 0..1500 {
            sim.step();
            assert!(sim.finite(), "{kind}: a non-finite value escaped the guard");
        }
        assert!(
            sim.guard.restores >= 1,
            "{kind} at 1.3x its bound never tripped the guard"
        );
        assert!(sim.params.dt_s < q.dt_s, "{kind}: dt was not reduced");
    }
    let ten_times = 10.0
        * bound
            .critical_dt(IntegratorKind::SymplecticEuler)
            .expect("bounded");
    for kind in [IntegratorKind::ImplicitEuler, IntegratorKind::Xpbd] {
        let mut q = p;
        q.dt_s = ten_times as f32;
        let mut sim = Simulation::new(&body, q, kind).expect("valid");
        sim.run(150);
        assert!(sim.finite(), "{kind}");
        assert_eq!(
            sim.guard.restores, 0,
            "{kind} at 10x the explicit bound needed the guard"
        );
    }
}
