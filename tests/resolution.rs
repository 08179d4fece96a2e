//! Bead count is a resolution: the demos are the same event at a small bead count and at a
//! larger one (issue #37's part 3, at sizes CI can run; the demos' own sizes are measured
//! by `bench convergence` and in the closing note).

use springbead::bench::events::{egg_shape, play_poke};
use springbead::session::{Replay, Session};

fn demo(name: &str, beads: u32) -> (Session, u64) {
    // `SPRINGBEAD_DEMOS=DIR` plays that folder's copies instead (for trying a change).
    let dir = std::env::var("SPRINGBEAD_DEMOS").map_or_else(
        |_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demos"),
        std::path::PathBuf::from,
    );
    let path = dir.join(format!("{name}.toml"));
    let mut replay = Replay::from_file(&path).expect("the replay file reads");
    replay.setup.beads = Some(beads);
    let frames = replay.frames;
    (
        Session::for_replay(&replay, None).expect("the replay starts"),
        frames,
    )
}

/// Sizes from the environment (`SPRINGBEAD_SIZES=3000,20000`), for measuring the demos at
/// their own sizes; else CI's.
fn sizes(default: &[u32]) -> Vec<u32> {
    std::env::var("SPRINGBEAD_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

/// The poke at two bead counts is one event: the sphere sinks into the back and tears the
/// same share of the springs, pushing with the same peak force, and the body stays where it
/// was (no bead thrown). The centroid's travel is not compared within 25 %, as the issue
/// first asked: over the centroid it is 0.1 to 0.3 m, and the random network alone (the
/// seed, at one bead count) moves it by ±50 % (`bench convergence`: 0.145 ± 0.068 m over
/// three seeds at 20k beads, 0.140 ± 0.023 at 40k), so a single run's travel says nothing
/// of the bead count; it is held under 0.5 m (it was 2.9 m at 3000 beads, doc/decisions.md).
#[test]
fn the_poke_is_the_same_event_at_two_bead_counts() {
    let sizes = sizes(&[3000, 9000]);
    let mut runs = Vec::new();
    for &n in &sizes {
        let (mut s, frames) = demo("bunny_poke", n);
        let o = play_poke(&mut s, frames).expect("the poke plays");
        println!("bunny_poke at {n} beads: {o:?}");
        assert!(
            o.p99_speed_m_s < 1.5,
            "{n} beads: p99 speed {} m/s at the end: beads thrown",
            o.p99_speed_m_s
        );
        assert!(o.centroid_travel_m < 0.5, "{n} beads: {o:?}");
        runs.push(o);
    }
    let finest = *runs.last().expect("at least one size");
    for (n, o) in sizes.iter().zip(&runs) {
        let near = |a: f32, b: f32| (a - b).abs() <= 0.25 * b;
        assert!(
            near(o.springs_cut_share, finest.springs_cut_share),
            "{n} beads: {o:?} against {finest:?}"
        );
        assert!(
            near(o.peak_sphere_force_n, finest.peak_sphere_force_n),
            "{n} beads: {o:?} against {finest:?}"
        );
    }
}

#[test]
fn the_egg_lands_as_a_fried_egg_at_two_bead_counts() {
    for n in sizes(&[2000, 4000]) {
        let (mut s, frames) = demo("egg_drop", n);
        s.run(frames, &mut springbead::bench::events::Nothing, "egg")
            .expect("the drop plays");
        let white = s
            .scene
            .material_index("white")
            .expect("the egg has this material") as u8;
        let yolk = s
            .scene
            .material_index("yolk")
            .expect("the egg has this material") as u8;
        let e = egg_shape(&s, white, yolk);
        println!("egg_drop at {n} beads: {e:?}");
        assert!(e.thrown_share < 0.01, "{n} beads: {e:?}");
        assert!(e.hole_share < 0.10, "{n} beads: {e:?}");
        assert!(e.yolk_above_m > 0.0, "{n} beads: {e:?}");
        assert!(e.yolk_together_share > 0.95, "{n} beads: {e:?}");
    }
}

/// The bunny scene (physical units) at `beads`: its body and solver parameters.
fn bunny(beads: u32) -> (springbead::body::Body, springbead::sim::Simulation) {
    let mut scene = springbead::scene::registry::scene("bunny").expect("a built-in scene");
    scene.beads = beads;
    let body = springbead::body::build(&scene).expect("the scene builds");
    let sim = springbead::sim::Simulation::for_scene(&scene, &body, scene.solver.integrator)
        .expect("the scene simulates");
    (body, sim)
}

#[test]
fn a_finer_body_of_one_material_weighs_the_same_and_its_constants_scale() {
    let (coarse_body, coarse) = bunny(2000);
    let (fine_body, fine) = bunny(16000);
    let mass = |b: &springbead::body::Body, s: &springbead::sim::Simulation| -> f64 {
        b.material
            .iter()
            .map(|&m| s.params.materials[m as usize].mass_kg as f64)
            .sum()
    };
    let (mc, mf) = (mass(&coarse_body, &coarse), mass(&fine_body, &fine));
    // The bunny's volume is 0.2 m³ at the scene's 1000 kg/m³; each body's beads stand for
    // the lattice cells inside the mesh, which differ at the surface by a fraction of a
    // cell: within 2 %.
    assert!((mc - mf).abs() < 0.02 * mf, "{mc} kg against {mf} kg");
    assert!((150.0..250.0).contains(&mf), "{mf} kg");
    // Stiffness per spring scales with the spacing (k = 15 G V / Σ L², V ∝ N h³,
    // Σ L² ∝ N h²), and the mass with its cube.
    let k = |s: &springbead::sim::Simulation| s.params.materials[0].stiffness_n_per_m as f64;
    let h = coarse_body.spacing_m as f64 / fine_body.spacing_m as f64;
    let ratio = k(&coarse) / k(&fine);
    assert!(
        (ratio / h - 1.0).abs() < 0.05,
        "k ratio {ratio}, spacing ratio {h}"
    );
    // The pressure's k_p ∝ v² / ℓ³ ∝ h³.
    let kp = coarse.params.pressure_n_m as f64 / fine.params.pressure_n_m as f64;
    assert!(
        (kp / h.powi(3) - 1.0).abs() < 0.05,
        "k_p ratio {kp}, h³ {}",
        h.powi(3)
    );
}

#[test]
fn the_affine_modulus_is_the_sum_over_the_springs() {
    // Σ k L² / (15 V) computed here from the table, each spring once (i < j), against the
    // builder's conversion, which counts half a spring in each of its ends' rows.
    let (body, sim) = bunny(3000);
    let t = &body.table;
    let mut sum = 0.0f64;
    for i in 0..t.beads() {
        for s in t.row(i) {
            let j = t.partner[s];
            if j != springbead::body::NO_PARTNER && (i as u32) < j {
                sum += (t.rest_m[s] as f64).powi(2);
            }
        }
    }
    let k = sim.params.materials[0].stiffness_n_per_m as f64;
    let v = body.bead_volume_m3 * body.material.len() as f64;
    let scene = springbead::scene::registry::scene("bunny").expect("a built-in scene");
    let res = springbead::session::resolution(&scene, &body);
    let affine = k * sum / (15.0 * v);
    let built = res.affine_modulus_pa(0, k);
    assert!(
        (affine - built).abs() < 1e-6 * affine,
        "{affine} Pa against {built} Pa"
    );
}

#[test]
fn a_material_takes_one_form() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bunny.toml"),
    )
    .expect("bunny.toml reads");
    let mixed = text.replace("density_kg_m3 = 1000.0", "mass_kg = 0.01");
    let e = springbead::scene::Scene::from_toml(&mixed, "mixed.toml")
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("mixed.toml") && e.contains("materials[0].mass_kg"),
        "{e}"
    );
    let none = text.replace("shear_modulus_pa = 123000.0", "");
    let e = springbead::scene::Scene::from_toml(&none, "none.toml")
        .expect_err("refused")
        .to_string();
    assert!(e.contains("materials[0].shear_modulus_pa"), "{e}");
    let both = text.replace(
        "bulk_modulus_pa = 1560.0",
        "bulk_modulus_pa = 1560.0\npressure_n_m = 0.002",
    );
    let e = springbead::scene::Scene::from_toml(&both, "both.toml")
        .expect_err("refused")
        .to_string();
    assert!(e.contains("solver.bulk_modulus_pa"), "{e}");
}

/// A chain fills no volume: its material in physical units is refused, naming the body.
#[test]
fn a_chain_of_a_material_in_physical_units_is_refused() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bunny.toml"),
    )
    .expect("bunny.toml reads");
    let chain = text.replace(
        "shape = { kind = \"mesh\", path = \"builtin:bunny.obj\", size_m = 1.0 }",
        "shape = { kind = \"chain\", beads = 10, spacing_m = 0.05 }",
    );
    assert_ne!(chain, text, "the bunny's shape line moved in bunny.toml");
    let e = springbead::scene::Scene::from_toml(&chain, "chain.toml")
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("chain.toml") && e.contains("bodies[0].material") && e.contains("per-bead"),
        "{e}"
    );
}

#[test]
fn an_event_in_physical_units_sets_what_the_scene_form_sets() {
    // The scene's own modulus, set again by an event, gives the scene's stiffness (and the
    // damping keeps its retardation time).
    let (body, sim) = bunny(2000);
    let scene = springbead::scene::registry::scene("bunny").expect("a built-in scene");
    let res = springbead::session::resolution(&scene, &body);
    let set: springbead::session::ParamSet = toml::from_str(
        "shear_modulus_pa = 246000.0\nviscosity_pa_s = 2.0\nbulk_modulus_pa = 3120.0",
    )
    .expect("a parameter set");
    let mut p = sim.params;
    set.apply(&mut p, &["rubber".into()], &res, || 1.0, || [0.0; 4])
        .expect("the set applies");
    let (k0, k1) = (
        sim.params.materials[0].stiffness_n_per_m,
        p.materials[0].stiffness_n_per_m,
    );
    assert!((k1 / k0 - 2.0).abs() < 1e-3, "{k0} -> {k1}");
    let tau = |m: &springbead::sim::MaterialParams| m.damping_n_s_per_m / m.stiffness_n_per_m;
    assert!((tau(&p.materials[0]) / tau(&sim.params.materials[0]) - 1.0).abs() < 1e-4);
    assert!((p.pressure_n_m / sim.params.pressure_n_m - 2.0).abs() < 1e-3);
    assert!(p.materials[0].viscosity_n_s_per_m > 0.0);
    let both: springbead::session::ParamSet =
        toml::from_str("shear_modulus_pa = 1.0\nstiffness_n_per_m = 1.0").expect("a parameter set");
    let e = both
        .apply(&mut p, &["rubber".into()], &res, || 1.0, || [0.0; 4])
        .expect_err("refused");
    assert!(
        e.contains("stiffness_n_per_m") && e.contains("shear_modulus_pa"),
        "{e}"
    );
}
