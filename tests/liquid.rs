//! The pressure and the liquid terms against Newton's third law and the nature of a liquid:
//! internal forces that sum to zero, no force from a bead's own deposit, a liquid that keeps
//! its volume and holds together.

use glam::{DVec3, Vec3A};
use rand::{Rng as _, SeedableRng as _};
use springbead::body::{self, Body};
use springbead::scene::Scene;
use springbead::sim::cpu::Histogram;
use springbead::sim::{IntegratorKind, Params, Simulation};

/// A ball of `beads` beads (radius 0.2 m) of one material, with pressure, in zero gravity.
fn ball(beads: u32, connections: u32) -> (Scene, Body) {
    let text = format!(
        r#"
name = "ball"
beads = {beads}
seed = 11

[[materials]]
name = "ball"
connections = {connections}
stiffness_n_per_m = 400.0
damping_n_s_per_m = 0.6
strain_threshold = 1000.0
mass_kg = 0.01

[[bodies]]
material = "ball"
center_m = [0.0, 2.0, 0.0]
shape = {{ kind = "sphere", radius_m = 0.2 }}

[solver]
integrator = "explicit-euler"
gravity_m_s2 = [0.0, 0.0, 0.0]
pressure_n_m = 0.02
cutting = false
"#
    );
    let scene = Scene::from_toml(&text, "ball").expect("valid scene");
    let body = body::build(&scene).expect("builds");
    (scene, body)
}

fn momentum(sim: &Simulation) -> DVec3 {
    let m = sim.params.materials[0].mass_kg as f64;
    sim.state
        .vel
        .iter()
        .fold(DVec3::ZERO, |a, v| a + v.as_dvec3() * m)
}

/// Pressure alone, the liquid's state equation, and the state equation with its viscosity:
/// a free body in zero gravity keeps its total momentum to f32 rounding over 1000 steps,
/// whichever integrator moves it. (Before the gather used the splat's own weights, the
/// paper's pressure alone pushed such a ball along (1, 1, 1) at 0.46 m/s² at k_p = 0.02.)
#[test]
fn a_free_body_with_pressure_and_the_liquid_terms_keeps_its_momentum() {
    let (scene, b) = ball(1500, 20);
    let base = Params::from_scene(&scene, &b);
    let rest = Simulation::new(&b, base, IntegratorKind::ExplicitEuler)
        .expect("valid")
        .body_density();
    assert!(rest > 1.0, "the ball's density {rest} beads per cell");
    let mut terms = vec![("pressure", base)];
    let mut eos = base;
    eos.rest_density = rest;
    terms.push(("state equation", eos));
    let mut viscous = eos;
    viscous.materials[0].viscosity_n_s_per_m = 0.05;
    terms.push(("state equation and viscosity", viscous));
    let mut pairs = viscous;
    pairs.materials[0].liquid_pressure_n = 5.0;
    pairs.materials[0].liquid_near_pressure_n = 5.0;
    pairs.materials[0].liquid_rest_density =
        Simulation::new(&b, base, IntegratorKind::ExplicitEuler)
            .expect("valid")
            .liquid_body_density()[0];
    assert!(pairs.materials[0].liquid_rest_density > 1.0);
    terms.push(("the liquid's pair pressure", pairs));
    for (what, p) in terms {
        for kind in IntegratorKind::ALL
            .iter()
            .filter(|k| **k != IntegratorKind::Xpbd)
        {
            let mut params = p;
            params.dt_s = 2e-4;
            let mut sim = Simulation::new(&b, params, *kind).expect("valid");
            // Random velocities about a zero mean: the springs and the pressure work hard,
            // and any force that is not equal and opposite shows as a drift.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            for v in &mut sim.state.vel {
                *v = Vec3A::new(
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.3..0.3),
                );
            }
            let m = params.materials[0].mass_kg as f64;
            let scale: f64 = sim.state.vel.iter().map(|v| v.length() as f64 * m).sum();
            let p0 = momentum(&sim);
            let steps = 1000;
            sim.run(steps);
            assert!(sim.finite(), "{what}, {kind}: not finite");
            let drift = (momentum(&sim) - p0).length();
            // Rounding bound, as for the springs alone (tests/physics.rs): each velocity
            // update rounds to f32 (relative 2^-24) per step, summed linearly over the
            // steps. The broken gather drifted by about 0.46 m/s² × 0.2 s × 15 kg = 1.4
            // kg m/s here, five orders above it.
            let bound = f32::EPSILON as f64 * scale * steps as f64;
            assert!(
                drift < bound,
                "{what}, {kind}: momentum drifted by {drift:e} kg m/s, rounding bound {bound:e}"
            );
        }
    }
}

/// A bead alone in the grid, anywhere within a cell, feels no force from its own deposit,
/// plain or with the state equation.
#[test]
fn a_lone_bead_feels_no_pressure_force() {
    let cell = 0.05;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for rest in [0.0, 0.5, 3.0] {
        for _ in 0..200 {
            let p = Vec3A::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let mut h = Histogram {
                rest_density: rest,
                ..Default::default()
            };
            h.update(&[p], cell);
            let f = springbead::sim::cpu::test_knobs::pressure_force(&h.grid, &h.gradient, 1.0, p);
            // Exactly zero: the gather's weights are the splat's, and the differences of one
            // bead's deposit cancel in pairs. (An exact sample point gave up to k_p × 64
            // counts' worth of force before.)
            assert!(
                f.length() <= 1e-6 * h.gradient.iter().map(|g| g.length()).fold(0.0, f32::max),
                "rest {rest}: a lone bead at {p} feels {f}"
            );
        }
    }
}

/// The liquid's pair pressure against its closed form on two beads, and Newton's third law
/// on a cloud: two beads at r < h push each other apart with exactly opposite forces of
/// ½ (P₁ + P₂) q + ½ (Pⁿ₁ + Pⁿ₂) q², q = 1 - r/h, where each bead's ρ = q², ρⁿ = q³; a lone
/// bead, and two beads farther apart than h, feel nothing; on a random cloud of two
/// materials the forces sum to zero to their rounding.
#[test]
fn the_pair_pressure_is_equal_and_opposite_and_as_its_formula() {
    use springbead::sim::cpu::test_knobs::{LiquidPairs, PairConstants};
    let c = PairConstants {
        pressure: [3.0, 0.5, 0.0, 0.0],
        near: [2.0, 4.0, 0.0, 0.0],
        rest: [0.3, 0.1, 0.0, 0.0],
        h: 0.05,
    };
    let mut pairs = LiquidPairs::default();
    for r in [0.001f32, 0.01, 0.03, 0.049] {
        let a = Vec3A::new(0.3, -0.2, 0.7);
        let pos = [a, a + Vec3A::new(0.6, -0.8, 0.0) * r];
        pairs.update(&pos, &[0, 1], &c);
        // The pair as the f32 positions hold it.
        let d = (pos[0].as_dvec3() - pos[1].as_dvec3()).length();
        let q = 1.0 - d / 0.05f32 as f64;
        let p = [3.0 * (q * q - 0.3), 0.5 * (q * q - 0.1)];
        let pn = [2.0 * q * q * q, 4.0 * q * q * q];
        let push = 0.5 * (p[0] + p[1]) * q + 0.5 * (pn[0] + pn[1]) * q * q;
        let f = pairs.force[0].as_dvec3();
        let want = (pos[0].as_dvec3() - pos[1].as_dvec3()) / d * push;
        // f32 rounding: q = 1 - r/h loses digits as q gets small (relative error about
        // 2^-24 / q), and the force is a cubic in q.
        let tol = 4.0 * 2f64.powi(-24) / q * 3.0;
        assert!(
            (f - want).length() <= tol * want.length(),
            "r {r}: {f} against {want}"
        );
        assert_eq!(pairs.force[0], -pairs.force[1], "r {r}");
    }
    let far = [Vec3A::ZERO, Vec3A::new(0.0, 0.0501, 0.0)];
    pairs.update(&far, &[0, 0], &c);
    assert_eq!(pairs.force, vec![Vec3A::ZERO; 2]);
    pairs.update(&[Vec3A::new(0.01, 0.02, 0.03)], &[0], &c);
    assert_eq!(pairs.force, vec![Vec3A::ZERO]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let cloud: Vec<Vec3A> = (0..4000)
        .map(|_| Vec3A::new(rng.random(), rng.random(), rng.random()) * 0.3)
        .collect();
    let material: Vec<u8> = (0..cloud.len()).map(|i| (i % 2) as u8).collect();
    pairs.update(&cloud, &material, &c);
    let sum = pairs
        .force
        .iter()
        .fold(DVec3::ZERO, |s, f| s + f.as_dvec3());
    // The CPU bins into the beads' box of cells, the GPU into a hash table: the same
    // neighbours in the same order, so the same forces, bit for bit.
    let mut hashed = LiquidPairs::default();
    hashed.update_hashed(&cloud, &material, &c);
    assert!(
        hashed.force == pairs.force,
        "the hashed binning gives other forces"
    );
    assert!(
        hashed.density == pairs.density,
        "the hashed binning gives other densities"
    );
    let scale: f64 = pairs.force.iter().map(|f| f.length() as f64).sum();
    assert!(
        scale > 1.0,
        "the cloud's beads push each other ({scale} N in all)"
    );
    assert!(
        sum.length() <= 1e-6 * scale,
        "the pair forces sum to {sum} N ({scale} N in all)"
    );
}

/// How a body's beads sit: the share in near-empty neighbourhoods (fewer than 15 % of the
/// built body's typical neighbour count within `radius`), the 90th-percentile speed, and the
/// highest bead above the floor. Counted by brute force on a hash grid here, not with the
/// solver's histogram.
struct Spread {
    gas_share: f64,
    p90_speed: f32,
    top_above_floor: f32,
}

fn neighbour_counts(pos: &[Vec3A], radius: f32) -> Vec<usize> {
    use std::collections::HashMap;
    let key = |p: Vec3A| (p / radius).floor().as_ivec3().to_array();
    let mut cells: HashMap<[i32; 3], Vec<usize>> = HashMap::new();
    for (i, p) in pos.iter().enumerate() {
        cells.entry(key(*p)).or_default().push(i);
    }
    pos.iter()
        .map(|p| {
            let k = key(*p);
            let mut n = 0;
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        if let Some(c) = cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                            n += c
                                .iter()
                                .filter(|&&j| pos[j].distance_squared(*p) <= radius * radius)
                                .count();
                        }
                    }
                }
            }
            n
        })
        .collect()
}

fn median(mut v: Vec<usize>) -> usize {
    v.sort_unstable();
    v[v.len() / 2]
}

fn spread(
    pos: &[Vec3A],
    vel: &[Vec3A],
    radius: f32,
    built_neighbours: usize,
    floor: f32,
) -> Spread {
    let counts = neighbour_counts(pos, radius);
    let thin = counts
        .iter()
        .filter(|&&c| (c as f64) < 0.15 * built_neighbours as f64)
        .count();
    let mut speeds: Vec<f32> = vel.iter().map(|v| v.length()).collect();
    speeds.sort_by(f32::total_cmp);
    Spread {
        gas_share: thin as f64 / pos.len() as f64,
        p90_speed: speeds[speeds.len() * 9 / 10],
        top_above_floor: pos.iter().map(|p| p.y - floor).fold(f32::MIN, f32::max),
    }
}

fn demo(name: &str, beads: u32) -> (springbead::session::Session, springbead::session::Replay) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/demos")
        .join(format!("{name}.toml"));
    let mut r = springbead::session::Replay::from_file(&path).expect("the demo parses");
    r.setup.beads = Some(beads);
    (
        springbead::session::Session::for_replay(&r, None).expect("session"),
        r,
    )
}

/// Beads of the demo tests: `LIQUID_BEADS` (the note measures 20k), else a size CI affords.
/// 8000: with the melt in physical units (#37) the puddle settles more slowly the coarser it
/// is (p90 speed at 3 s: 0.236 m/s at 4000 beads, 0.178 at 8000, 0.137 at 20k), and at 4000
/// it is still spreading at the end of the demo.
fn demo_beads() -> u32 {
    std::env::var("LIQUID_BEADS").map_or(8000, |v| v.parse().expect("a bead count"))
}

/// The bunny melts into a puddle, not a gas: under 5 % of the beads in near-empty
/// neighbourhoods, the 90th-percentile speed under 0.2 m/s, no bead more than 0.3 m above
/// the floor at the end of the demo. (With the paper's pure repulsion: 20 % of the beads
/// near-empty, 1 % above 2 m, 0.5 m/s at 20k beads.) And the puddle keeps the body's volume:
/// its beads' median count of neighbours within two spacings stays within 0.6 to 1.4 times
/// the built body's. The band is wide because the built count is a random chain's (a settled
/// liquid at the same rest density counts about 12 % fewer) and a puddle a few beads thick
/// loses neighbours at its surfaces; with the cell state equation alone the puddle was
/// pressed to 2.35 times the count at 20k beads (2.5 at 4k).
#[test]
fn the_melted_bunny_ends_as_a_puddle() {
    let (mut s, r) = demo("bunny_melt", demo_beads());
    assert!(s.sim.params.rest_density > 0.0 && s.sim.params.has_viscosity());
    let radius = 2.0 * s.sim.params.cell_m / s.scene.solver.cell_spacings;
    let built = median(neighbour_counts(&s.sim.state.pos, radius));
    let alive = s.sim.table().alive();
    for _ in 0..r.frames {
        s.step_frame().expect("frame");
    }
    assert!(s.sim.finite());
    assert_eq!(s.sim.halted(), None, "the blow-up guard stopped the melt");
    assert!(
        s.sim.table().alive() * 10 < alive,
        "the bunny should have melted: {} of {alive} springs alive",
        s.sim.table().alive()
    );
    let floor = s.sim.params.floor.expect("floor").height_m;
    let m = spread(&s.sim.state.pos, &s.sim.state.vel, radius, built, floor);
    let after = median(neighbour_counts(&s.sim.state.pos, radius));
    eprintln!(
        "bunny_melt at {} beads: neighbours {built} -> {after}, {:.2} % near-empty, p90 speed {:.4} m/s, top {:.3} m above the floor, {:.1} s",
        s.sim.beads(),
        m.gas_share * 100.0,
        m.p90_speed,
        m.top_above_floor,
        s.sim.time_s
    );
    assert!(
        m.gas_share < 0.05,
        "{:.1} % of the beads are a gas",
        m.gas_share * 100.0
    );
    assert!(m.p90_speed < 0.2, "p90 speed {} m/s", m.p90_speed);
    assert!(
        m.top_above_floor < 0.3,
        "a bead {} m above the floor",
        m.top_above_floor
    );
    let kept = after as f64 / built as f64;
    assert!(
        (0.6..=1.4).contains(&kept),
        "the puddle's neighbour count is {kept:.2} times the built body's"
    );
}

/// Per material: the beads' positions and velocities.
fn of_material(s: &springbead::session::Session, m: u8) -> (Vec<Vec3A>, Vec<Vec3A>) {
    (0..s.sim.beads())
        .filter(|&i| s.sim.material[i] == m)
        .map(|i| (s.sim.state.pos[i], s.sim.state.vel[i]))
        .unzip()
}

/// RMS horizontal distance from the beads' centre.
fn rms_radius(pos: &[Vec3A]) -> f32 {
    let c = pos.iter().fold(Vec3A::ZERO, |a, p| a + *p) / pos.len() as f32;
    (pos.iter()
        .map(|p| (p.x - c.x).powi(2) + (p.z - c.z).powi(2))
        .sum::<f32>()
        / pos.len() as f32)
        .sqrt()
}

/// The egg dropped with strain cutting on: the white spreads (RMS radius at least 1.3x) and
/// stays one liquid (under 5 % of its beads near-empty), the yolk holds together on top.
#[test]
fn the_dropped_egg_white_spreads_as_one_liquid_under_its_yolk() {
    let (mut s, r) = demo("egg_drop", demo_beads());
    assert!(s.sim.params.cutting, "the demo cuts springs");
    let white = s.scene.material_index("white").expect("white") as u8;
    let yolk = s.scene.material_index("yolk").expect("yolk") as u8;
    let radius = 2.0 * s.sim.params.cell_m / s.scene.solver.cell_spacings;
    let (white0, _) = of_material(&s, white);
    let (yolk0, _) = of_material(&s, yolk);
    let built = median(neighbour_counts(&s.sim.state.pos, radius));
    let yolk_built = median(neighbour_counts(&yolk0, radius));
    for _ in 0..r.frames {
        s.step_frame().expect("frame");
    }
    assert!(s.sim.finite());
    assert_eq!(s.sim.halted(), None, "the blow-up guard stopped the drop");
    let floor = s.sim.params.floor.expect("floor").height_m;
    let (white1, white_vel) = of_material(&s, white);
    let (yolk1, yolk_vel) = of_material(&s, yolk);
    // The white's gas measure counts its neighbours of either material.
    let all = spread(&s.sim.state.pos, &s.sim.state.vel, radius, built, floor);
    let counts = neighbour_counts(&s.sim.state.pos, radius);
    let white_thin = (0..s.sim.beads())
        .filter(|&i| s.sim.material[i] == white && (counts[i] as f64) < 0.15 * built as f64)
        .count() as f64
        / white1.len() as f64;
    let ratio = rms_radius(&white1) / rms_radius(&white0);
    let yolk_now = spread(&yolk1, &yolk_vel, radius, yolk_built, floor);
    let white_top = white1.iter().map(|p| p.y).fold(f32::MIN, f32::max);
    let yolk_mean_y = yolk1.iter().map(|p| p.y).sum::<f32>() / yolk1.len() as f32;
    let white_mean_y = white1.iter().map(|p| p.y).sum::<f32>() / white1.len() as f32;
    eprintln!(
        "egg_drop at {} beads: white RMS radius x{ratio:.2}, white near-empty {:.2} %, all near-empty {:.2} %, yolk near-empty {:.2} % of its own density, yolk mean height {yolk_mean_y:.3} m over the white's {white_mean_y:.3} m (white top {white_top:.3} m), p90 speed white {:.4} / all {:.4} m/s, springs cut {}",
        s.sim.beads(),
        white_thin * 100.0,
        all.gas_share * 100.0,
        yolk_now.gas_share * 100.0,
        spread(&white1, &white_vel, radius, built, floor).p90_speed,
        all.p90_speed,
        s.sim.springs_cut
    );
    assert!(
        s.sim.springs_cut > 0,
        "the drop should cut some of the white's springs"
    );
    assert!(ratio >= 1.3, "the white should spread: RMS radius x{ratio}");
    assert!(
        white_thin < 0.05,
        "{:.1} % of the white is a gas",
        white_thin * 100.0
    );
    assert!(
        yolk_now.gas_share < 0.05,
        "the yolk should hold together: {:.1} % of it near-empty",
        yolk_now.gas_share * 100.0
    );
    assert!(
        yolk_mean_y > white_mean_y,
        "the yolk should lie on the white: mean heights {yolk_mean_y} m and {white_mean_y} m"
    );
}

/// A 0.3 m cube of `beads` beads of one liquid material (a chain only, its springs to be
/// cut), with `material` lines added to its material and `after` after its body.
fn block_scene(beads: u32, material: &str, after: &str) -> Scene {
    let text = format!(
        r#"
name = "block"
beads = {beads}
seed = 5

[[materials]]
name = "liquid"
connections = 2
stiffness_n_per_m = 400.0
damping_n_s_per_m = 0.6
mass_kg = 0.01
{material}

[[bodies]]
material = "liquid"
center_m = [0.0, 0.151, 0.0]
shape = {{ kind = "box", half_extents_m = [0.15, 0.15, 0.15] }}
{after}
"#
    );
    Scene::from_toml(&text, "block").expect("valid scene")
}

/// A liquid block at its rest density, released on the floor, keeps its volume within 5 %
/// and does not fly apart: it slumps and spreads as a liquid does, its beads' median count of
/// neighbours within two spacings (its bulk density, counted here by brute force, not with
/// the solver's kernels) stays within 5 % of the block's at rest, no bead leaves the body and
/// none rises above the block's top. "At its rest density": the block's springs are cut and
/// it first settles in zero gravity with a strong drag, so the random chain's clumps are
/// relaxed before the clock starts. (With the cell pressure's state equation alone, the
/// block collapsed into a sheet on the floor: bulk density +27 %, no bead above 0 m after
/// 1.5 s.)
#[test]
fn a_liquid_block_on_the_floor_keeps_its_volume() {
    let scene = block_scene(
        2000,
        "viscosity_n_s_per_m = 0.1\nliquid_pressure_n = 40.0",
        "[floor]\nheight_m = 0.0\nfriction = 0.3\n\n[solver]\nintegrator = \"symplectic-euler\"\npressure_n_m = 0.002\ncutting = false",
    );
    let b = body::build(&scene).expect("builds");
    let mut sim =
        Simulation::for_scene(&scene, &b, scene.solver.integrator).expect("valid simulation");
    assert!(sim.params.materials[0].liquid_rest_density > 1.0);
    sim.cut_all_springs();
    let dt = sim.params.dt_s as f64;
    let steps = |s: f64| (s / dt) as u64;
    // Settle: no gravity, a drag that stops any bead within about 10 ms.
    let (gravity, drag) = (sim.params.gravity_m_s2, sim.params.drag_n_s_per_m);
    sim.params.gravity_m_s2 = Vec3A::ZERO;
    sim.params.drag_n_s_per_m = 1.0;
    sim.run(steps(0.4));
    sim.params.gravity_m_s2 = gravity;
    sim.params.drag_n_s_per_m = drag;
    sim.state.vel.iter_mut().for_each(|v| *v = Vec3A::ZERO);
    // Two and a half spacings: about 45 neighbours, so the median moves in steps of 2 %.
    let radius = 2.5 * sim.params.cell_m / scene.solver.cell_spacings;
    let before = median(neighbour_counts(&sim.state.pos, radius));
    let height = sim.state.pos.iter().map(|p| p.y).fold(f32::MIN, f32::max);
    let n = steps(1.0);
    for k in 0..10 {
        sim.run(n / 10);
        let top = sim.state.pos.iter().map(|p| p.y).fold(f32::MIN, f32::max);
        let now = median(neighbour_counts(&sim.state.pos, radius));
        eprintln!("{k}: top {top:.3} m, neighbours {now} (at rest {before})");
    }
    assert!(sim.finite());
    assert_eq!(sim.halted(), None);
    let after = median(neighbour_counts(&sim.state.pos, radius));
    let m = spread(&sim.state.pos, &sim.state.vel, radius, before, 0.0);
    let change = after as f64 / before as f64 - 1.0;
    eprintln!(
        "liquid block: neighbours {before} -> {after} ({:+.1} % density), near-empty {:.2} %, top {:.3} m (was {height:.3}), p90 speed {:.4} m/s after {n} steps of {} s",
        change * 100.0,
        m.gas_share * 100.0,
        m.top_above_floor,
        m.p90_speed,
        sim.params.dt_s
    );
    assert!(
        change.abs() <= 0.05,
        "the bulk density changed by {:+.1} %",
        change * 100.0
    );
    assert!(
        m.gas_share < 0.01,
        "{:.1} % of the beads flew off",
        m.gas_share * 100.0
    );
    assert!(
        m.top_above_floor <= height,
        "a bead rose to {} m",
        m.top_above_floor
    );
}

/// The automatic step keeps a liquid stable, and the pair pressure's stability bound is
/// near where the method fails (not a guess ten times too safe): a settled block of pure
/// pair liquid (springs cut, no gravity) stays calm for 0.1 s with symplectic Euler at 0.9
/// of the predicted critical step, and blows up at twice it. (Measured on this block: the
/// first unstable step is 1.07-1.21 times the prediction, see doc/decisions.md.)
#[test]
fn the_pair_pressure_bound_is_where_symplectic_euler_fails() {
    let scene = block_scene(
        2000,
        "liquid_pressure_n = 40.0",
        "[solver]\nintegrator = \"symplectic-euler\"\ngravity_m_s2 = [0.0, 0.0, 0.0]\npressure_n_m = 0.0\ncutting = false",
    );
    let b = body::build(&scene).expect("builds");
    let mut sim =
        Simulation::for_scene(&scene, &b, scene.solver.integrator).expect("valid simulation");
    sim.cut_all_springs();
    sim.guard.enabled = false;
    let critical = sim
        .current_bound()
        .critical_dt(IntegratorKind::SymplecticEuler)
        .expect("a bound") as f32;
    assert!(
        sim.params.dt_s < critical,
        "the automatic step is below the bound"
    );
    sim.params.drag_n_s_per_m = 1.0;
    sim.run((0.2 / sim.params.dt_s) as u64);
    sim.params.drag_n_s_per_m = 0.0;
    let settled = (sim.state.pos.clone(), sim.state.vel.clone());
    let mut energy_after = |factor: f32| {
        sim.state.pos.clone_from(&settled.0);
        sim.state.vel.clone_from(&settled.1);
        sim.params.dt_s = factor * critical;
        sim.run((0.1 / sim.params.dt_s) as u64);
        sim.kinetic_energy()
    };
    let calm = energy_after(0.9);
    let wild = energy_after(2.0);
    eprintln!(
        "pair liquid, critical step {critical} s: kinetic energy {calm} J at 0.9 of it, {wild} J at twice it"
    );
    // The settled block relaxes a little on its own (about 0.4 J over 0.1 s, whatever the
    // step); an unstable one gains thousands of joules.
    assert!(
        calm.is_finite() && calm < 2.0,
        "unstable at 0.9 of the bound: {calm} J"
    );
    assert!(
        !wild.is_finite() || wild > 100.0,
        "still stable at twice the bound: {wild} J"
    );
}
