//! The model against exact properties and closed-form solutions.

use glam::Vec3A;
use rand::{Rng as _, SeedableRng as _};
use springbead::body::{self, Body, NO_PARTNER};
use springbead::model::grid::SPLAT_ONE;
use springbead::scene::registry;
use springbead::sim::cpu::Histogram;
use springbead::sim::{IntegratorKind, Params, Simulation};

fn bunny(beads: u32) -> (springbead::scene::Scene, Body) {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.beads = beads;
    let b = body::build(&scene).expect("builds");
    (scene, b)
}

use springbead::bench::accuracy::springs_only;

#[test]
fn histogram_sums_to_the_bead_count_in_any_order() {
    let (scene, b) = bunny(20_000);
    let p = Params::from_scene(&scene, &b);
    let mut h = Histogram::default();
    h.update(&b.positions, p.cell_m);
    let total: u64 = h.counts.iter().map(|&c| c as u64).sum();
    assert_eq!(total, b.positions.len() as u64 * SPLAT_ONE as u64);
    // Integer weights make the grid independent of the order beads are added in.
    let mut shuffled = b.positions.clone();
    shuffled.reverse();
    shuffled.swap(0, 1234);
    let mut h2 = Histogram::default();
    h2.update(&shuffled, p.cell_m);
    assert_eq!(h.counts, h2.counts);
    assert_eq!(h.gradient, h2.gradient);
    // The cell follows the bead spacing, and the grid the body.
    assert_eq!(p.cell_m, scene.solver.cell_spacings * b.spacing_m);
    let span = h.grid.dims.map(|d| d as f32 * h.grid.cell_m);
    assert!(
        span[1] < 1.0 + 6.0 * p.cell_m,
        "grid is not fitted to the body: {span:?}"
    );
}

#[test]
fn springs_alone_conserve_momentum_to_f32_rounding() {
    let (scene, b) = bunny(5000);
    let p = springs_only(Params::from_scene(&scene, &b));
    // XPBD is in: its velocity is state, changed by equal and opposite corrections / h.
    for kind in IntegratorKind::ALL {
        let mut sim = Simulation::new(&b, p, *kind).expect("valid");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for v in &mut sim.state.vel {
            *v = Vec3A::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
        }
        let mass = p.materials[0].mass_kg as f64;
        let momentum = |s: &Simulation| {
            s.state
                .vel
                .iter()
                .fold(glam::DVec3::ZERO, |a, v| a + v.as_dvec3() * mass)
        };
        let scale: f64 = sim.state.vel.iter().map(|v| v.length() as f64 * mass).sum();
        let p0 = momentum(&sim);
        let steps = 400;
        sim.run(steps);
        let drift = (momentum(&sim) - p0).length();
        // Rounding bound: each of the N velocity updates per step rounds to f32 (relative
        // 2^-24), so the momentum may drift by at most about eps * sum(m|v|) per step, summed
        // linearly over the steps (a pessimistic bound; random rounding grows as sqrt).
        // A force that is not equal and opposite on both ends breaks it by orders more.
        let bound = f32::EPSILON as f64 * scale * steps as f64;
        assert!(
            drift < bound,
            "{kind}: momentum drifted by {drift:e}, rounding bound {bound:e}"
        );
        assert!(sim.finite());
    }
}

/// Two beads joined by one damped spring, pulled apart and let go.
#[test]
fn a_single_damped_spring_follows_its_closed_form() {
    let mut scene = registry::scene("chain").expect("chain");
    let springbead::scene::ShapeDesc::Chain { beads, .. } = &mut scene.bodies[0].shape else {
        panic!("chain scene is a chain")
    };
    *beads = 2;
    let (k, c, m) = (100.0f64, 0.05f64, 0.01f64);
    scene.materials[0].stiffness_n_per_m = Some(k as f32);
    scene.materials[0].damping_n_s_per_m = Some(c as f32);
    scene.materials[0].mass_kg = Some(m as f32);
    let b = body::build(&scene).expect("builds");
    let rest = b.table.rest_m[0] as f64;
    let u0 = 0.01f64;
    // Relative coordinate u = stretch: reduced mass m/2, so u'' = -(2k/m) u - (2c/m) u'.
    let w0 = (2.0 * k / m).sqrt();
    let gamma = 2.0 * c / m;
    let wd = (w0 * w0 - gamma * gamma / 4.0).sqrt();
    let exact = |t: f64| {
        (-gamma * t / 2.0).exp() * u0 * ((wd * t).cos() + gamma / (2.0 * wd) * (wd * t).sin())
    };
    let h = 1e-5f32;
    let steps = 10_000; // 0.1 s, about two periods
    for (kind, tol) in [
        // First-order methods: the undamped part alone changes the amplitude by a factor
        // (1 + (w0 h)^2 / 2) per step, exp(N (w0 h)^2 / 2) = exp(0.01) over these steps:
        // about 1 % of u0, so 2 % is their error budget here.
        (IntegratorKind::ExplicitEuler, 0.02),
        (IntegratorKind::SymplecticEuler, 0.02),
        // Second order: the phase error N (w0 h)^3 / 24 is ~1e-6; f32 positions of beads
        // 0.05 m apart resolve the stretch to about 4e-9 m = 4e-7 u0.
        (IntegratorKind::VelocityVerlet, 1e-3),
    ] {
        let mut p = springs_only(Params::default());
        p.dt_s = h;
        p.materials[0] = springbead::sim::MaterialParams {
            stiffness_n_per_m: k as f32,
            damping_n_s_per_m: c as f32,
            strain_threshold: 1e3,
            mass_kg: m as f32,
            ..Default::default()
        };
        let mut sim = Simulation::new(&b, p, kind).expect("valid");
        // Stretch the spring symmetrically by u0.
        let (left, right) = if sim.state.pos[0].x < sim.state.pos[1].x {
            (0, 1)
        } else {
            (1, 0)
        };
        sim.state.pos[left].x -= (u0 / 2.0) as f32;
        sim.state.pos[right].x += (u0 / 2.0) as f32;
        let mut worst = 0.0f64;
        for s in 1..=steps {
            sim.step();
            if s % 100 == 0 {
                let u = (sim.state.pos[right] - sim.state.pos[left]).length() as f64 - rest;
                worst = worst.max((u - exact(s as f64 * h as f64)).abs());
            }
        }
        assert!(
            worst < tol * u0,
            "{kind}: worst error {:.3e} of u0",
            worst / u0
        );
    }
}

/// A free chain's normal modes: omega_p = 2 sqrt(k/m) sin(p pi / 2N), with the chain scene's
/// own integrator and time step.
#[test]
fn free_harmonic_chain_modes_match_within_one_percent() {
    use springbead::bench::accuracy::harmonic_chain;
    let scene = registry::scene("chain").expect("chain");
    let dt = scene.solver.dt_s.expect("the chain scene sets its dt") as f64;
    for p in 1..=3 {
        let (measured, _, stable) = harmonic_chain::measure(scene.solver.integrator, dt, p);
        let expected = harmonic_chain::omega(p);
        let err = (measured / expected - 1.0).abs();
        assert!(
            stable && err < 0.01,
            "mode {p}: {measured} rad/s, expected {expected} ({:.3} %)",
            err * 100.0
        );
    }
}

#[test]
fn sphere_driven_into_the_bunny_cuts_springs_on_both_ends() {
    let (scene, b) = bunny(20_000);
    let mut p = Params::from_scene(&scene, &b);
    let sphere = p.sphere.as_mut().expect("bunny has a sphere");
    sphere.velocity_m_per_s =
        springbead::session::push_velocity(sphere.center_m, &b.positions, 0.6);
    let mut sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let alive0 = sim.table().alive();
    let empty0 = sim
        .table()
        .partner
        .iter()
        .filter(|&&j| j == NO_PARTNER)
        .count();
    sim.run(2500); // 1 s: the sphere goes 0.6 m, well into the body
    let s = sim.summary();
    assert!(s.finite);
    assert!(s.springs_cut > 100, "only {} springs cut", s.springs_cut);
    assert_eq!(s.springs_alive as u64 + s.springs_cut, alive0 as u64);
    // Both ends agree: every cut spring left two empty slots, and the table is symmetric.
    let empty = sim
        .table()
        .partner
        .iter()
        .filter(|&&j| j == NO_PARTNER)
        .count();
    assert_eq!(empty - empty0, 2 * s.springs_cut as usize);
    assert!(sim.table().is_symmetric());
    // No bead is inside the sphere or under the floor.
    let sp = sim.params.sphere.expect("sphere");
    let r = sp.radius_m * (1.0 - 1e-5);
    assert!(
        sim.state
            .pos
            .iter()
            .all(|x| x.distance(sp.center_m - sp.velocity_m_per_s * p.dt_s) >= r)
    );
    assert!(sim.state.pos.iter().all(|x| x.y >= 0.0));
}

#[test]
fn melting_cuts_springs_over_time_on_both_ends() {
    let (scene, b) = bunny(5000);
    let mut p = Params::from_scene(&scene, &b);
    p.melt_rate_per_s = 2.0;
    // Strain cutting off, so every cut is the melt's.
    p.cutting = false;
    let mut sim = Simulation::new(&b, p, IntegratorKind::SymplecticEuler).expect("valid");
    let alive0 = sim.table().alive() as f64;
    sim.run(500);
    // Each spring survives a step with probability 1 - rate × dt, so the cut fraction after
    // time t is 1 - exp(-rate × t) (the hash draws are uniform; 5 % covers their spread).
    let expected = 1.0 - (-2.0 * sim.time_s).exp();
    let cut = sim.springs_cut as f64 / alive0;
    assert!(
        (cut - expected).abs() < 0.05,
        "cut fraction {cut}, expected {expected}"
    );
    assert!(sim.table().is_symmetric());
}

#[test]
fn cpu_runs_are_bit_identical_and_reset_restores() {
    let (scene, b) = bunny(5000);
    let p = Params::from_scene(&scene, &b);
    for kind in IntegratorKind::ALL {
        let mut a = Simulation::new(&b, p, *kind).expect("valid");
        let mut c = Simulation::new(&b, p, *kind).expect("valid");
        a.run(300);
        c.run(300);
        assert_eq!(a.state, c.state, "{kind}");
        assert_eq!(a.table(), c.table());
        a.reset();
        assert_eq!(a.state.pos, b.positions);
        assert_eq!(a.steps, 0);
    }
}

/// The blow-up guard copies the table into its snapshot, and back, only where it changed in
/// between: a restore after springs were cut brings back the snapshot's uncut table, and a
/// snapshot taken after the cuts keeps them (on the fast path, which cuts its packed copy
/// too, and on the plain one).
#[test]
fn the_guard_restores_the_table_of_its_snapshot() {
    let (scene, b) = bunny(3000);
    let p = Params::from_scene(&scene, &b);
    let center = b.positions[b.positions.len() / 2];
    for fused in [true, false] {
        let mut sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
        sim.fused = fused;
        sim.run(1); // the first step is snapshotted
        let uncut = sim.table().clone();
        assert!(sim.cut_springs_near(center, 0.15) > 0);
        let blow_up = |sim: &mut Simulation| {
            let restores = sim.guard.restores;
            sim.run(2);
            sim.state.vel[7] = Vec3A::NAN;
            sim.step();
            assert_eq!(
                sim.guard.restores,
                restores + 1,
                "fused {fused}: not restored"
            );
            assert!(sim.state.vel.iter().all(|v| v.is_finite()));
        };
        blow_up(&mut sim);
        assert!(sim.table() == &uncut, "fused {fused}: the cut table kept");
        sim.cut_springs_near(center, 0.15);
        // Back at the snapshot's step: on to the next snapshot.
        sim.step();
        while sim.steps % sim.guard.every != 1 {
            sim.step();
        }
        let snapshotted = sim.table().clone();
        assert!(snapshotted.alive() < uncut.alive());
        blow_up(&mut sim);
        assert!(
            sim.table() == &snapshotted,
            "fused {fused}: the snapshot's cuts lost"
        );
        assert_eq!(sim.guard.restores, 2);
    }
    // Springs the step itself cuts (melting) are restored too.
    let mut p = p;
    p.melt_rate_per_s = 20.0;
    for fused in [true, false] {
        let mut sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
        sim.fused = fused;
        sim.run(1);
        let snapshotted = sim.table().clone();
        sim.run(30);
        assert!(sim.table().alive() < snapshotted.alive(), "nothing melted");
        sim.state.vel[7] = Vec3A::NAN;
        sim.step();
        assert_eq!(sim.guard.restores, 1);
        assert!(
            sim.table() == &snapshotted,
            "fused {fused}: the melted springs stayed cut"
        );
    }
}

#[test]
fn the_bunny_stands_on_the_floor_at_rest() {
    let (scene, b) = bunny(20_000);
    let p = Params::from_scene(&scene, &b);
    let mut sim = Simulation::new(&b, p, scene.solver.integrator).expect("valid");
    let c0 = sim.centroid();
    sim.run(2500); // 1 s
    let s = sim.summary();
    assert!(s.finite);
    assert_eq!(s.springs_cut, 0, "the bunny tore under its own weight");
    // It sags under gravity but keeps its shape: the centre drops by less than 20 %.
    assert!(
        s.centroid[1] > 0.8 * c0[1] && s.centroid[1] < c0[1],
        "{:?} -> {:?}",
        c0,
        s.centroid
    );
    assert!(sim.state.pos.iter().all(|x| x.y >= 0.0));
}

#[test]
fn bad_parameters_are_rejected_with_the_field_named() {
    let (scene, b) = bunny(2000);
    let mut p = Params::from_scene(&scene, &b);
    p.dt_s = f32::NAN;
    let err = Simulation::new(&b, p, IntegratorKind::ExplicitEuler)
        .err()
        .expect("NaN dt rejected")
        .to_string();
    assert!(err.contains("dt_s") && err.contains("allowed"), "{err}");
    p.dt_s = 1e-3;
    p.materials[0].mass_kg = -1.0;
    let err = Simulation::new(&b, p, IntegratorKind::ExplicitEuler)
        .err()
        .expect("negative mass rejected")
        .to_string();
    assert!(err.contains("materials[0].mass_kg"), "{err}");
}

#[test]
fn cutting_near_a_point_cuts_both_ends_and_counts_each_spring_once() {
    let (scene, b) = bunny(3000);
    let mut sim =
        Simulation::for_scene(&scene, &b, IntegratorKind::ExplicitEuler).expect("simulation");
    let before = sim.table().alive();
    let center = b.positions[b.positions.len() / 2];
    let cut = sim.cut_springs_near(center, 0.15);
    assert!(cut > 100, "cut only {cut}");
    assert!(
        sim.table().is_symmetric(),
        "a cut spring is left in one row"
    );
    assert_eq!(sim.table().alive() + cut as usize, before);
    assert_eq!(sim.springs_cut, cut);
    // No spring with an end that near is left.
    for i in 0..sim.beads() {
        for slot in sim.table().row(i) {
            let j = sim.table().partner[slot];
            if j != NO_PARTNER {
                assert!(b.positions[i].distance(center) > 0.15);
                assert!(b.positions[j as usize].distance(center) > 0.15);
            }
        }
    }
    let all = sim.cut_all_springs();
    assert_eq!(all as usize, before - cut as usize);
    assert_eq!(sim.table().alive(), 0);
}
