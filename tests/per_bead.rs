//! Scenes written in the paper's per-bead form (a mass per bead, a stiffness per spring)
//! still give the body and the parameters they gave before materials had physical units.
//!
//! The fixtures in `tests/fixtures/per_bead` are the shipped scenes and demos as they were
//! at commit fcec6eb, before they moved to physical units. The hashes below were printed by
//! this test at that commit (`cargo test --test per_bead -- --nocapture`), on the builder
//! and parameter code as it was then: a change to how a per-bead scene is built or read
//! shows here as a different hash. The builder is scalar code without fused multiply-adds,
//! so its bits are the same on every x86-64 CPU.

use std::path::{Path, PathBuf};

use springbead::body::Body;
use springbead::scene::registry;
use springbead::session::{Replay, Session};
use springbead::sim::{Params, Simulation};

/// The fixtures are built at this size: small enough for CI, with every material present.
const BEADS: u32 = 2000;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/per_bead")
}

/// FNV-1a over bytes.
struct Hash(u64);

impl Hash {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f32s(&mut self, v: impl IntoIterator<Item = f32>) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    fn u32s(&mut self, v: impl IntoIterator<Item = u32>) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
}

/// The body's bits (positions, materials, springs and rest lengths, chain marks, order,
/// spacing) and the parameters' (their `Debug` form prints every f32 so that it reads back
/// to the same bits) with the chosen step.
fn fingerprint(body: &Body, params: &Params, dt: f32) -> u64 {
    let mut h = Hash::new();
    h.f32s(body.positions.iter().flat_map(|p| p.to_array()));
    h.bytes(&body.material);
    h.u32s(body.table.partner.iter().copied());
    h.f32s(body.table.rest_m.iter().copied());
    h.bytes(&body.alpha_count);
    h.u32s(body.original_id.iter().copied());
    h.f32s([body.spacing_m, dt]);
    h.bytes(format!("{params:?}").as_bytes());
    h.0
}

fn scene_fingerprint(file: &str) -> u64 {
    let path = fixtures().join(file);
    let mut scene = registry::scene_by_name_or_file(&path.display().to_string())
        .unwrap_or_else(|e| panic!("{file}: {e}"));
    if !scene
        .bodies
        .iter()
        .all(|b| matches!(b.shape, springbead::scene::ShapeDesc::Chain { .. }))
    {
        scene.beads = BEADS;
    }
    let body = springbead::body::build(&scene).expect("the scene builds");
    let sim =
        Simulation::for_scene(&scene, &body, scene.solver.integrator).expect("the scene simulates");
    fingerprint(&body, &sim.params, sim.params.dt_s)
}

fn replay_fingerprint(file: &str) -> u64 {
    let mut replay = Replay::from_file(&fixtures().join(file)).expect("the replay file reads");
    replay.setup.beads = Some(BEADS);
    let s = Session::for_replay(&replay, None).expect("the replay starts");
    fingerprint(&s.body, &s.sim.params, s.sim.params.dt_s)
}

fn check(name: &str, got: u64, expected: u64) {
    println!("{name}: {got:#018x}");
    assert_eq!(
        got, expected,
        "{name}: the per-bead form no longer gives the body and parameters it gave at fcec6eb"
    );
}

#[test]
fn per_bead_scenes_give_the_same_body_and_parameters_as_before() {
    check(
        "bunny.toml",
        scene_fingerprint("bunny.toml"),
        0xd9f555f96e5358b7,
    );
    check(
        "egg.toml",
        scene_fingerprint("egg.toml"),
        0x32cd0f5ebdc6a677,
    );
    check(
        "chain.toml",
        scene_fingerprint("chain.toml"),
        0xc30700a5144e050f,
    );
}

#[test]
fn per_bead_demos_give_the_same_body_and_parameters_as_before() {
    check(
        "bunny_poke.toml",
        replay_fingerprint("bunny_poke.toml"),
        0x28c3ee38dfa4357e,
    );
    check(
        "egg_drop.toml",
        replay_fingerprint("egg_drop.toml"),
        0x0c96d26fdf4c3c92,
    );
    // Re-taken at the commit after 987f0b3, the only hash not from fcec6eb: this demo's
    // `rest_density = "body"` is its beads' mean pair density as built, measured with the
    // pair kernel, whose rounding changed there (q = 1 - r·(1/h) where it divided by h; see
    // doc/decisions.md, #34). With the kernel's old division this test gave the fcec6eb
    // hash, 0xfe5baa9d17aa196b, on the same code.
    check(
        "bunny_melt.toml",
        replay_fingerprint("bunny_melt.toml"),
        0xdfcacfdf26de31c8,
    );
}
