//! The bead builder: counts, connections, one chain per material, determinism, inside the
//! mesh, and rejected meshes.

use glam::Vec3;
use springbead::body::{self, NO_PARTNER};
use springbead::scene::{ShapeDesc, registry};

/// Follows the alpha springs from one chain end; returns the beads visited in order.
fn walk_alpha_chain(b: &body::Body, start: usize) -> Vec<usize> {
    let mut order = vec![start];
    let mut prev = usize::MAX;
    let mut cur = start;
    loop {
        let next = (0..b.alpha_count[cur] as usize)
            .map(|s| b.table.partner[b.table.slot(cur, s)] as usize)
            .find(|&j| j != prev);
        match next {
            Some(j) => {
                prev = cur;
                cur = j;
                order.push(j);
            }
            None => return order,
        }
    }
}

fn chains_of(b: &body::Body) -> Vec<Vec<usize>> {
    (0..b.positions.len())
        .filter(|&i| b.alpha_count[i] == 1)
        .map(|i| walk_alpha_chain(b, i))
        .filter(|c| c[0] < c[c.len() - 1])
        .collect()
}

#[test]
fn bunny_has_the_papers_counts_and_one_chain() {
    let scene = registry::scene("bunny").expect("bunny scene");
    let b = body::build(&scene).expect("bunny builds");
    let r = &b.report;
    let n = r.beads as f64;
    assert!((n - 20_000.0).abs() <= 0.02 * 20_000.0, "beads {n}");
    assert!(
        (r.connections_mean - 20.0).abs() <= 0.5,
        "connections mean {}",
        r.connections_mean
    );
    assert!(r.connections_max <= 20);
    // One chain through all beads: N-1 alpha springs, two ends, every bead visited once.
    assert_eq!(r.chains, 1);
    assert_eq!(r.alpha_springs, r.beads - 1);
    let chains = chains_of(&b);
    assert_eq!(chains.len(), 1);
    assert_eq!(chains[0].len(), r.beads);
    let mut seen = vec![false; r.beads];
    for &i in &chains[0] {
        assert!(!seen[i], "bead {i} is on the chain twice");
        seen[i] = true;
    }
    // The table is symmetric and its alive count matches the report; each bead's beta
    // slots come after its alpha ones, in their partners' order (what the spring kernels'
    // gathers are fastest on).
    assert!(b.table.is_symmetric());
    let mut beta_slots = 0;
    for i in 0..r.beads {
        let betas: Vec<u32> = (b.alpha_count[i] as usize..b.table.width)
            .map(|s| b.table.partner[b.table.slot(i, s)])
            .filter(|&j| j != NO_PARTNER)
            .collect();
        assert!(
            betas.windows(2).all(|w| w[0] < w[1]),
            "bead {i}'s beta partners out of order: {betas:?}"
        );
        beta_slots += betas.len();
    }
    assert_eq!(
        beta_slots,
        2 * r.beta_springs,
        "a beta spring has two slots"
    );
    assert_eq!(b.table.alive(), r.alpha_springs + r.beta_springs);
    // Rest length is the initial distance, rounded to a half float (ten bits after the
    // point, so within 2^-11 of it) times the table's power of two.
    let scale = b.table.rest_scale();
    assert_eq!(scale.to_bits() & 0x007f_ffff, 0, "a power of two");
    for i in (0..r.beads).step_by(97) {
        for slot in b.table.row(i) {
            let j = b.table.partner[slot];
            if j != NO_PARTNER {
                let d = b.positions[i].distance(b.positions[j as usize]);
                let rest = b.table.rest_m[slot];
                assert!((rest - d).abs() <= d * 2f32.powi(-11), "{rest} for {d}");
                let half = half::f16::from_f32(rest / scale);
                assert_eq!(half.to_f32() * scale, rest, "{rest} is no half float");
            }
        }
    }
    // The consecutive alpha springs turn by random angles, not along lattice axes only.
    let c = &chains[0];
    let mut cosines: Vec<f32> = (1..c.len() - 1)
        .step_by(7)
        .map(|k| {
            let a = (b.positions[c[k]] - b.positions[c[k - 1]]).normalize();
            let bb = (b.positions[c[k + 1]] - b.positions[c[k]]).normalize();
            a.dot(bb)
        })
        .collect();
    cosines.sort_by(f32::total_cmp);
    let spread = cosines[cosines.len() * 9 / 10] - cosines[cosines.len() / 10];
    assert!(
        spread > 0.8,
        "alpha angles barely vary: 10-90% cosine spread {spread}"
    );
}

#[test]
fn all_beads_lie_inside_the_bunny_mesh() {
    let scene = registry::scene("bunny").expect("bunny scene");
    let b = body::build(&scene).expect("bunny builds");
    let desc = &scene.bodies[0];
    let solid = body::solid(&scene, &desc.shape, Vec3::from(desc.center_m))
        .expect("mesh loads")
        .expect("a volumetric shape");
    let outside = b
        .positions
        .iter()
        .filter(|p| !solid.contains(Vec3::from(**p)))
        .count();
    assert_eq!(outside, 0);
    // And the beads fill it: their box is close to the mesh's box.
    let (lo, hi) = solid.bounds();
    let (blo, bhi) = b.positions.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(a, c), p| (a.min(Vec3::from(*p)), c.max(Vec3::from(*p))),
    );
    let tol = 2.0 * b.spacing_m;
    assert!((blo - lo).abs().max_element() < tol && (bhi - hi).abs().max_element() < tol);
}

#[test]
fn same_seed_same_body_other_seed_other_body() {
    let mut scene = registry::scene("bunny").expect("bunny scene");
    scene.beads = 5000;
    let a = body::build(&scene).expect("builds");
    let b = body::build(&scene).expect("builds");
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.table, b.table);
    assert_eq!(a.report.chain_jumps, b.report.chain_jumps);
    scene.seed += 1;
    let c = body::build(&scene).expect("builds");
    assert_ne!(a.table, c.table);
}

#[test]
fn egg_has_a_chain_per_material_and_its_connection_counts() {
    let scene = registry::scene("egg").expect("egg scene");
    let b = body::build(&scene).expect("egg builds");
    let r = &b.report;
    assert_eq!(r.chains, 2);
    assert_eq!(chains_of(&b).len(), 2);
    let white = &r.materials[0];
    let yolk = &r.materials[1];
    assert_eq!(white.name, "white");
    assert!((white.connections_mean - 4.0).abs() <= 0.5, "{white:?}");
    assert!((yolk.connections_mean - 20.0).abs() <= 0.5, "{yolk:?}");
    assert_eq!(white.beads + yolk.beads, r.beads);
    // Each chain stays within one material.
    for c in chains_of(&b) {
        let m = b.material[c[0]];
        assert!(c.iter().all(|&i| b.material[i] == m));
    }
    // The yolk beads are the ones inside the yolk sphere.
    let ShapeDesc::Sphere { radius_m } = scene.bodies[1].shape else {
        panic!("yolk is a sphere")
    };
    let centre = glam::Vec3A::from(scene.bodies[1].center_m);
    for (p, &m) in b.positions.iter().zip(&b.material) {
        assert_eq!(m == 1, p.distance(centre) <= radius_m, "bead at {p:?}");
    }
}

#[test]
fn mesh_and_connections_overrides_build_any_closed_obj() {
    let dir = tempdir();
    let path = dir.join("cube.obj");
    std::fs::write(&path, CUBE_OBJ).expect("write");
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.bodies[0].shape = ShapeDesc::Mesh {
        path: path.display().to_string(),
        size_m: 0.5,
    };
    scene.beads = 3000;
    scene.materials[0].connections = 10;
    let b = body::build(&scene).expect("cube builds");
    assert_eq!(b.report.beads, 3000);
    assert!((b.report.connections_mean - 10.0).abs() <= 0.5);
}

#[test]
fn open_and_empty_meshes_are_rejected_with_the_file_named() {
    let dir = tempdir();
    let open = dir.join("open.obj");
    // The cube without its last face: the 3 edges of that triangle are open (one is the
    // diagonal, the others border the missing triangle).
    let text: Vec<&str> = CUBE_OBJ.lines().collect();
    std::fs::write(&open, text[..text.len() - 1].join("\n")).expect("write");
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.bodies[0].shape = ShapeDesc::Mesh {
        path: open.display().to_string(),
        size_m: 0.5,
    };
    let err = body::build(&scene)
        .expect_err("open mesh must fail")
        .to_string();
    assert!(err.contains("open.obj"), "{err}");
    assert!(err.contains("3 open edges"), "{err}");
    let empty = dir.join("empty.obj");
    std::fs::write(&empty, "# nothing\nv 0 0 0\n").expect("write");
    scene.bodies[0].shape = ShapeDesc::Mesh {
        path: empty.display().to_string(),
        size_m: 0.5,
    };
    let err = body::build(&scene)
        .expect_err("empty mesh must fail")
        .to_string();
    assert!(
        err.contains("empty.obj") && err.contains("no triangles"),
        "{err}"
    );
}

const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 3 4 8\nf 3 8 7\nf 2 3 7\nf 2 7 6\nf 1 5 8\nf 1 8 4";

fn tempdir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "springbead-test-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `f` on a thread; its result, or a failure after `secs` seconds (a hang).
fn within<T: Send + 'static>(secs: u64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(secs))
        .unwrap_or_else(|_| panic!("{what}: no result after {secs} s (it hangs)"))
}

fn mesh_scene(path: &std::path::Path, size_m: f32) -> springbead::scene::Scene {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.bodies[0].shape = ShapeDesc::Mesh {
        path: path.display().to_string(),
        size_m,
    };
    scene
}

#[test]
fn closed_meshes_of_zero_volume_are_refused_at_once() {
    let dir = tempdir();
    // One triangle listed twice passes the closedness check, in either winding.
    for (name, text) in [
        ("twice.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 3\n"),
        (
            "flipped.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 3 2\n",
        ),
        // Every vertex at one point.
        ("point.obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\nf 1 3 2\n"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let scene = mesh_scene(&path, 1.0);
        let err = within(30, name, move || body::build(&scene).map(|_| ()))
            .expect_err("no volume")
            .to_string();
        assert!(err.contains(name), "{err}");
        assert!(
            err.contains("no volume") || err.contains("no extent"),
            "{err}"
        );
    }
}

#[test]
fn placement_gives_up_on_a_solid_that_holds_nothing() {
    // Past the loader's check: a doubled triangle as a solid, straight to the placement.
    let mesh = body::mesh::TriMesh {
        vertices: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.3),
        ],
        triangles: vec![[0, 1, 2], [0, 1, 2]],
    };
    let tester = body::mesh::InsideTester::new(&mesh);
    let solids = vec![body::placement::Solid::Mesh(Box::new((mesh, tester)))];
    let err = within(60, "placement in a flat solid", move || {
        body::placement::fill(&solids, 20_000, 1).map(|p| p.positions.len())
    })
    .expect_err("nothing fits");
    assert!(err.to_string().contains("fill too little"), "{err}");
}

#[test]
fn bodies_far_apart_are_refused_after_a_bounded_effort() {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.sphere = None;
    let mut far = scene.bodies[0].clone();
    far.shape = ShapeDesc::Sphere { radius_m: 0.001 };
    far.center_m = [-9000.0, 0.0, 0.0];
    let mut other = far.clone();
    other.center_m = [9000.0, 0.0, 0.0];
    scene.bodies = vec![far, other];
    scene.validate().expect("a valid scene");
    let err = within(60, "two specks 18 km apart", move || {
        body::build(&scene).map(|_| ())
    })
    .expect_err("too sparse")
    .to_string();
    assert!(
        err.contains("bunny") && err.contains("fill too little") && err.contains("nodes"),
        "{err}"
    );
}

#[test]
fn a_mesh_of_subnormal_coordinates_is_scaled_to_its_size() {
    let dir = tempdir();
    let tiny: String = CUBE_OBJ
        .lines()
        .map(|l| {
            if l.starts_with("v ") {
                l.replace('1', "1e-44")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(tiny.contains("v 1e-44 1e-44 1e-44"), "{tiny}");
    let path = dir.join("tiny.obj");
    std::fs::write(&path, &tiny).expect("write");
    let plain = dir.join("plain.obj");
    std::fs::write(&plain, CUBE_OBJ).expect("write");
    let mut scene = mesh_scene(&path, 1.0);
    scene.beads = 3000;
    let b = body::build(&scene).expect("the tiny cube builds");
    let mut reference = mesh_scene(&plain, 1.0);
    reference.beads = 3000;
    let r = body::build(&reference).expect("the cube builds");
    // 3000 beads in a 1 m cube: about 7 cm apart, as in the same cube at ordinary size.
    assert!(
        (b.spacing_m / r.spacing_m - 1.0).abs() < 0.05,
        "{} against {}",
        b.spacing_m,
        r.spacing_m
    );
    let (lo, hi) = b.positions.iter().fold(
        (glam::Vec3A::splat(f32::MAX), glam::Vec3A::splat(f32::MIN)),
        |(a, c), p| (a.min(*p), c.max(*p)),
    );
    assert!((hi - lo).max_element() > 0.8, "{lo:?} {hi:?}");
    // And the solver takes it.
    springbead::sim::Simulation::for_scene(
        &scene,
        &b,
        springbead::sim::IntegratorKind::ExplicitEuler,
    )
    .expect("a simulation of the tiny cube");
}

#[test]
fn connections_a_thin_slab_cannot_reach_are_reported_once() {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.bodies[0].shape = ShapeDesc::Box {
        half_extents_m: [0.5, 0.5, 0.0001],
    };
    scene.beads = 5000;
    let b = body::build(&scene).expect("the slab builds");
    let m = &b.report.materials[0];
    assert!(m.connections_mean < 18.0, "{m:?}");
    assert_eq!(b.report.warnings.len(), 1, "{:?}", b.report.warnings);
    let w = &b.report.warnings[0];
    assert!(
        w.contains("rubber")
            && w.contains("20")
            && w.contains(&format!("{:.2}", m.connections_mean)),
        "{w}"
    );
    let bunny = body::build(&registry::scene("bunny").expect("bunny")).expect("bunny");
    assert!(
        bunny.report.warnings.is_empty(),
        "{:?}",
        bunny.report.warnings
    );
}

#[test]
fn a_chain_of_tiny_spacing_beside_a_solid_builds_quickly() {
    // The neighbour grid of the lattice beads is sized by the lattice's spacing, not the
    // chain's (10 µm here: a grid of 1e13 cells over the sphere).
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.beads = 2000;
    let mut chain = scene.bodies[0].clone();
    chain.shape = ShapeDesc::Chain {
        beads: 10,
        spacing_m: 1e-5,
    };
    scene.bodies[0].shape = ShapeDesc::Sphere { radius_m: 0.3 };
    scene.bodies.push(chain);
    let b = within(60, "a sphere and a fine chain", move || body::build(&scene)).expect("builds");
    assert_eq!(b.report.beads, 2010);
    assert!(
        (b.report.materials[0].connections_mean - 20.0).abs() < 1.5,
        "{:?}",
        b.report
    );
}

#[test]
fn bodies_without_a_spring_mode_ask_for_the_time_step() {
    use springbead::sim::{IntegratorKind, Simulation};
    // One bead: no springs.
    let mut one = registry::scene("bunny").expect("bunny");
    one.bodies[0].shape = ShapeDesc::Sphere { radius_m: 0.1 };
    one.beads = 1;
    // Springs of zero stiffness.
    let mut soft = one.clone();
    soft.beads = 500;
    soft.materials[0].shear_modulus_pa = Some(0.0);
    for scene in [one, soft] {
        let b = body::build(&scene).expect("builds");
        let err = Simulation::for_scene(&scene, &b, IntegratorKind::ExplicitEuler)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("no springs") && err.contains("solver.dt_s") && !err.contains("unstable"),
            "{err}"
        );
        // With the step given, it runs.
        let mut given = scene.clone();
        given.solver.dt_s = Some(4e-4);
        let mut sim =
            Simulation::for_scene(&given, &b, IntegratorKind::ExplicitEuler).expect("a given step");
        sim.run(10);
    }
    // Heavy beads: a slow mode, but explicit Euler's step is c/k = 0.8 ms whatever the mass.
    let mut heavy = registry::scene("bunny").expect("bunny");
    heavy.beads = 500;
    // A hundred times the scene's density.
    heavy.materials[0].density_kg_m3 = Some(1e5);
    let b = body::build(&heavy).expect("builds");
    let sim = Simulation::for_scene(&heavy, &b, IntegratorKind::ExplicitEuler)
        .expect("heavy beads get a step");
    let dt = sim.params.dt_s;
    assert!((dt - 4e-4).abs() < 2e-5, "{dt}");
}
