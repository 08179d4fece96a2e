//! The CPU solver gives the same bytes on any number of threads: every stage splits its work
//! into chunks fixed by the bead count, not by the threads, and adds in an order (or in
//! integers) that the split does not change.

use glam::Vec3A;
use springbead::body;
use springbead::scene::registry;
use springbead::sim::cpu::test_knobs::LiquidPairs;
use springbead::sim::{FloorObstacle, IntegratorKind, Params, Simulation};

/// The bunny at `beads` beads with every term on: its springs (melting and strain cutting),
/// the cell pressure with the liquid's state equation at the body's density, the viscosity,
/// the pair pressure at the body's kernel density, gravity, drag, a floor under the body and
/// the sphere driven through it.
fn every_term(beads: u32) -> (body::Body, Params) {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.beads = beads;
    let b = body::build(&scene).expect("builds");
    let mut p = Params::from_scene(&scene, &b);
    let plain = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    p.rest_density = plain.body_density();
    let d = LiquidPairs::densities_at(&b.positions, p.cell_m);
    let rest = d.iter().map(|d| d[0] as f64).sum::<f64>() / d.len() as f64;
    let m = &mut p.materials[0];
    m.viscosity_n_s_per_m = 0.05;
    m.liquid_pressure_n = 2.0;
    m.liquid_near_pressure_n = 2.0;
    m.liquid_rest_density = rest as f32;
    m.strain_threshold = 0.3;
    p.cutting = true;
    p.melt_rate_per_s = 2.0;
    p.drag_n_s_per_m = 1e-3;
    let lowest = b
        .positions
        .iter()
        .map(|x| x.y)
        .fold(f32::INFINITY, f32::min);
    p.floor = Some(FloorObstacle {
        height_m: lowest + 0.01,
        friction: 0.5,
    });
    let n = b.positions.len() as f32;
    let centre = b.positions.iter().fold(Vec3A::ZERO, |a, x| a + *x) / n;
    let s = p.sphere.as_mut().expect("the bunny has a sphere");
    s.velocity_m_per_s = (centre - s.center_m).normalize() * 2.0;
    assert!(p.has_viscosity() && p.has_liquid_pairs() && p.rest_density > 1.0);
    assert!(p.pressure_n_m > 0.0 && p.gravity_m_s2 != Vec3A::ZERO);
    (b, p)
}

/// The state's bytes: positions, velocities, then the springs' partners.
fn bytes(sim: &Simulation) -> Vec<u8> {
    let mut out = Vec::new();
    for v in sim.state.pos.iter().chain(&sim.state.vel) {
        for x in v.to_array() {
            out.extend(x.to_bits().to_le_bytes());
        }
    }
    for j in &sim.table().partner {
        out.extend(j.to_le_bytes());
    }
    out
}

/// `steps` steps of `kind` (on the fused path unless `fused` is false) in a pool of
/// `threads` threads.
fn run(
    b: &body::Body,
    p: Params,
    kind: IntegratorKind,
    fused: bool,
    threads: usize,
    steps: u64,
) -> Simulation {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let mut sim = Simulation::new(b, p, kind).expect("valid");
    sim.fused = fused;
    pool.install(|| sim.run(steps));
    sim
}

#[test]
fn every_term_gives_the_same_bytes_on_1_2_and_16_threads() {
    // 5003 beads: five chunks of beads and pair entries, the last one ragged.
    let (b, p) = every_term(5003);
    for (kind, fused) in [
        (IntegratorKind::ExplicitEuler, true),
        (IntegratorKind::SymplecticEuler, true),
        (IntegratorKind::ExplicitEuler, false),
        (IntegratorKind::VelocityVerlet, false),
    ] {
        let one = run(&b, p, kind, fused, 1, 300);
        assert!(one.finite(), "{kind} (fused {fused}) blew up");
        assert!(
            one.springs_cut > 100,
            "{kind}: only {} cut",
            one.springs_cut
        );
        let moved = one
            .state
            .pos
            .iter()
            .zip(&b.positions)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(moved, b.positions.len(), "{kind}: every bead moves");
        let want = bytes(&one);
        for threads in [2, 16] {
            let other = run(&b, p, kind, fused, threads, 300);
            assert!(
                bytes(&other) == want,
                "{kind} (fused {fused}): {threads} threads give other bytes than one"
            );
        }
        // And twice on the same number of threads.
        let again = run(&b, p, kind, fused, 2, 300);
        assert!(
            bytes(&again) == want,
            "{kind} (fused {fused}): a second run differs"
        );
    }
}
