//! What the commands write, read as another tool would read it (doc/formats.md): `state.bin`
//! with `summary.json` and `material.u8`, `build --raw-out`'s `body.json`, exported meshes
//! and the floor; and what they print on stderr (no driver noise, no library news).

use std::path::{Path, PathBuf};
use std::process::Command;

use springbead::bench::rheology::fit::Fit;
use springbead::bench::rheology::rheometer::Curve;
use springbead::bench::rheology::{MaterialSpec, SampleResult, fit_warnings};
use springbead::surface::{self, FieldSettings};

struct Run {
    pid: u32,
    code: i32,
    stdout: String,
    stderr: String,
}

/// Runs springbead with `RUST_LOG=warn` unless `env` says otherwise (`None`: removed).
fn springbead_with(args: &[&str], env: &[(&str, Option<&str>)]) -> Run {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_springbead"));
    cmd.args(args).env("RUST_LOG", "warn");
    for (k, v) in env {
        match v {
            Some(v) => cmd.env(k, v),
            None => cmd.env_remove(k),
        };
    }
    let child = cmd
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("springbead runs");
    let pid = child.id();
    let out = child.wait_with_output().expect("springbead ends");
    Run {
        pid,
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn springbead(args: &[&str]) -> Run {
    springbead_with(args, &[])
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("springbead-outputs-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The egg (two materials) falling onto its floor, its yolk off centre (`lopsided_egg`) and
/// made four times heavier than the white, so that a plain and a mass-weighted centroid
/// differ.
const EGG_REPLAY: &str = r#"
scene = "egg.toml"
backend = "cpu"
beads = 2000
frame_time_s = 0.02
frames = 12

[[event]]
frame = 0
set = { material = "yolk", mass_kg = 0.04 }
"#;

/// The egg scene with its yolk moved 0.12 m along x, inside the white.
fn lopsided_egg() -> String {
    let egg = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/egg.toml"
    ))
    .expect("egg.toml");
    let yolk = "material = \"yolk\"\ncenter_m = [0.0, 0.5, 0.0]";
    assert!(egg.contains(yolk), "the egg's yolk body moved in egg.toml");
    egg.replace(yolk, "material = \"yolk\"\ncenter_m = [0.12, 0.5, 0.0]")
}

/// `state.bin` read with nothing but doc/formats.md and the summary's `partner_slots`:
/// little-endian f32 positions (N x 3), f32 velocities (N x 3), u32 partners (N x K, bead by
/// bead, empty 0xFFFFFFFF); with `material.u8` and the summary's masses, the centroid
/// (mass-weighted) and the kinetic energy are the summary's.
#[test]
fn state_bin_read_as_documented_gives_the_summary_s_centroid_and_energy() {
    let dir = temp_dir("state");
    std::fs::write(dir.join("egg.toml"), lopsided_egg()).expect("write");
    let file = dir.join("egg_replay.toml");
    std::fs::write(&file, EGG_REPLAY).expect("write");
    let out = dir.join("run");
    let r = springbead(&[
        "replay",
        file.to_str().expect("utf-8"),
        "--no-frames",
        "--json",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let summary = json(&out.join("summary.json"));
    let printed: serde_json::Value = serde_json::from_str(&r.stdout).expect("--json");
    assert_eq!(printed["partner_slots"], summary["partner_slots"]);
    let n = summary["beads"].as_u64().expect("beads") as usize;
    let k = summary["partner_slots"].as_u64().expect("partner_slots") as usize;
    assert_eq!(n, 2000);
    assert_eq!(
        k, 20,
        "the egg's widest material, the yolk, has 20 connections"
    );
    let materials = summary["materials"].as_array().expect("materials");
    let names: Vec<&str> = materials
        .iter()
        .map(|m| m["name"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["white", "yolk"]);
    let mass: Vec<f64> = materials
        .iter()
        .map(|m| m["mass_kg"].as_f64().expect("mass"))
        .collect();
    // The white's bead: the egg's density (1030 kg/m³ in egg.toml) times a 2000th of the
    // white's ellipsoid (radii 0.32, 0.24, 0.28 m), within the 2 % of the lattice's surface;
    // the yolk's as the event set it.
    let bead_volume = 4.0 / 3.0 * std::f64::consts::PI * 0.32 * 0.24 * 0.28 / 2000.0;
    assert!(
        (mass[0] / (1030.0 * bead_volume) - 1.0).abs() < 0.02 && (mass[1] - 0.04).abs() < 1e-9,
        "{mass:?}"
    );

    let bytes = std::fs::read(out.join("state.bin")).expect("state.bin");
    assert_eq!(
        bytes.len(),
        n * (3 + 3 + k) * 4,
        "N x 3 + N x 3 floats, N x K u32"
    );
    let floats = f32s(&bytes[..n * 6 * 4]);
    let (pos, vel) = floats.split_at(n * 3);
    let partner: Vec<u32> = bytes[n * 6 * 4..]
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let material = std::fs::read(out.join("material.u8")).expect("material.u8");
    assert_eq!(material.len(), n);
    assert!(material.contains(&0) && material.contains(&1));

    // Row i holds bead i's partners: every spring is in both rows, an empty slot is the
    // marker, and a white bead uses at most its own 4 slots.
    let row = |i: usize| &partner[i * k..(i + 1) * k];
    for (i, &mat) in material.iter().enumerate() {
        for &j in row(i) {
            if j == u32::MAX {
                continue;
            }
            assert!((j as usize) < n, "bead {i}: partner {j} of {n} beads");
            assert!(
                row(j as usize).contains(&(i as u32)),
                "spring {i}-{j} in one row only"
            );
        }
        let used = row(i).iter().filter(|&&j| j != u32::MAX).count();
        let most = if mat == 0 { 4 } else { 20 };
        assert!(used <= most, "bead {i} (material {mat}): {used} springs");
    }

    let m = |i: usize| mass[material[i] as usize];
    let total: f64 = (0..n).map(m).sum();
    let centroid: Vec<f64> = (0..3)
        .map(|c| (0..n).map(|i| m(i) * pos[3 * i + c] as f64).sum::<f64>() / total)
        .collect();
    let plain_x = (0..n).map(|i| pos[3 * i] as f64).sum::<f64>() / n as f64;
    let kinetic: f64 = (0..n)
        .map(|i| {
            let v2: f64 = (0..3).map(|c| (vel[3 * i + c] as f64).powi(2)).sum();
            0.5 * m(i) * v2
        })
        .sum();
    let want: Vec<f64> = summary["centroid"]
        .as_array()
        .expect("centroid")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect();
    for c in 0..3 {
        assert!(
            (centroid[c] - want[c]).abs() < 1e-6,
            "centroid {c}: {} from state.bin, {} in the summary",
            centroid[c],
            want[c]
        );
    }
    // The check tells the two centroids apart: the heavy yolk sits off centre.
    assert!(
        (plain_x - want[0]).abs() > 1e-3,
        "plain {plain_x}, weighted {}",
        want[0]
    );
    let want_ke = summary["kinetic_energy"].as_f64().expect("kinetic_energy");
    assert!(want_ke > 1e-6, "the egg is moving: {want_ke} J");
    assert!(
        (kinetic - want_ke).abs() <= 1e-6 * want_ke,
        "kinetic energy {kinetic} J from state.bin, {want_ke} J in the summary"
    );
}

/// `build --raw-out`'s `body.json` for the egg: K is the widest material's, and each of the
/// two materials has its own connections and constants (the scene's), its bead count
/// matching `material.u8`.
#[test]
fn body_json_gives_each_material_of_the_egg_its_own_connections_and_constants() {
    let dir = temp_dir("body");
    let out = dir.join("raw");
    let r = springbead(&[
        "build",
        "--scene",
        "egg",
        "--beads",
        "2000",
        "--raw-out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let body = json(&out.join("body.json"));
    assert_eq!(body["beads"], 2000);
    assert_eq!(body["connections"], 20, "K: the largest over the materials");
    assert_eq!(body["splat_axis"], 64);
    let materials = body["materials"].as_array().expect("materials");
    assert_eq!(materials.len(), 2, "{body}");
    let num = |m: &serde_json::Value, f: &str| m[f].as_f64().unwrap_or_else(|| panic!("{f}: {m}"));
    // (name, connections, stiffness, damping, strain threshold, mass): the scene's, in
    // physical units, as `build --json` converts them for this body.
    let r = springbead(&["build", "--scene", "egg", "--beads", "2000", "--json"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let built: serde_json::Value = serde_json::from_str(&r.stdout).expect("--json");
    let units = built["units"].as_array().expect("units");
    let f = |i: usize, k: &str| units[i][k].as_f64().unwrap_or_else(|| panic!("{k}"));
    let want = [
        (
            "white",
            4.0,
            f(0, "stiffness_n_per_m"),
            f(0, "damping_n_s_per_m"),
            1.5,
            f(0, "mass_kg"),
        ),
        (
            "yolk",
            20.0,
            f(1, "stiffness_n_per_m"),
            f(1, "damping_n_s_per_m"),
            1.0,
            f(1, "mass_kg"),
        ),
    ];
    // And those are the scene's: a 0.002 s and 0.0015 s retardation time.
    assert!((want[0].3 / want[0].2 - 0.002).abs() < 1e-6, "{want:?}");
    assert!((want[1].3 / want[1].2 - 0.0015).abs() < 1e-6, "{want:?}");
    let material = std::fs::read(out.join("material.u8")).expect("material.u8");
    for (i, (m, w)) in materials.iter().zip(want).enumerate() {
        assert_eq!(m["index"], i);
        assert_eq!(m["name"], w.0);
        let close = |f: &str, v: f64| {
            assert!((num(m, f) - v).abs() <= 1e-6 * v.abs(), "{}: {f} {m}", w.0);
        };
        close("connections", w.1);
        close("stiffness_n_per_m", w.2);
        close("damping_n_s_per_m", w.3);
        close("strain_threshold", w.4);
        close("mass_kg", w.5);
        let beads = material.iter().filter(|&&b| b as usize == i).count();
        assert!(beads > 0);
        assert_eq!(num(m, "beads") as usize, beads, "{}", w.0);
    }
    // The top-level constants stay material 0's, for the one-material peer benchmarks.
    let white = want[0].2;
    assert!((num(&body, "stiffness_n_per_m") - white).abs() <= 1e-6 * white);
}

/// Min y over the `v` lines of an OBJ file.
fn obj_min_y(path: &Path) -> f32 {
    std::fs::read_to_string(path)
        .expect("obj")
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            l.split_whitespace()
                .nth(1)
                .expect("y")
                .parse::<f32>()
                .expect("number")
        })
        .fold(f32::MAX, f32::min)
}

/// The egg's surfaces after 12 frames (resting on its floor at y = 0) with the scene's floor
/// in the settings, as `export` and the offline pictures make them: they do not reach into
/// the floor, and they stay closed.
#[test]
fn the_egg_s_surfaces_on_its_floor_stay_above_it_and_closed() {
    use springbead::session::{FrameSink, Session, Setup};
    struct Nothing;
    impl FrameSink for Nothing {
        fn frame(&mut self, _: &mut Session) -> anyhow::Result<()> {
            Ok(())
        }
    }
    let setup = Setup {
        beads: Some(3000),
        frame_time_s: 1.0 / 30.0,
        ..Setup::for_scene("egg")
    };
    let mut session = Session::new(&setup, None, None).expect("the egg");
    session.run(12, &mut Nothing, "frames").expect("12 frames");
    let floor = session
        .scene
        .floor
        .as_ref()
        .expect("the egg has a floor")
        .height_m;
    let surfaces = |floor_m: Option<f32>| {
        surface::surfaces(
            &session.sim.state.pos,
            &session.sim.material,
            session.scene.materials.len(),
            session.body.spacing_m,
            &FieldSettings {
                floor_m,
                ..FieldSettings::default()
            },
        )
    };
    let (free, clipped) = (surfaces(None), surfaces(Some(floor)));
    assert_eq!(clipped.len(), 2, "white and yolk");
    for (f, c) in free.iter().zip(&clipped) {
        let (lo_free, lo) = (
            f.mesh.bounds().expect("mesh").0.y,
            c.mesh.bounds().expect("mesh").0.y,
        );
        eprintln!(
            "material {}: min y {lo_free} m unclipped, {lo} m clipped",
            c.material
        );
        assert!(
            lo_free < floor - 0.005,
            "material {}: the egg is on its floor",
            c.material
        );
        assert!(
            lo >= floor - 1e-6,
            "material {}: the mesh reaches {lo} m",
            c.material
        );
        assert_eq!(
            c.mesh.open_edges(),
            f.mesh.open_edges(),
            "clipping keeps the mesh as closed"
        );
    }
}

/// The egg rests on its floor (y = 0) after 12 frames: its exported meshes do not reach
/// into the floor.
#[test]
fn exported_meshes_of_the_egg_on_its_floor_stay_above_the_floor() {
    let dir = temp_dir("floor");
    let out = dir.join("meshes");
    let r = springbead(&[
        "export",
        "--scene",
        "egg",
        "--beads",
        "3000",
        "--frames",
        "12..12",
        "--format",
        "obj",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    for name in ["white", "yolk"] {
        let y = obj_min_y(&out.join(format!("frame_00012_{name}.obj")));
        assert!(
            y >= -1e-5,
            "{name}: the mesh reaches {y} m, below the floor at 0"
        );
        assert!(
            y < 0.02,
            "{name}: the egg should rest on the floor, its lowest vertex at {y} m"
        );
    }
}

/// A ball of beads half sunk into a floor: with the floor in the settings its surface stays
/// above it and closed, without it the surface reaches below.
#[test]
fn a_surface_clipped_at_the_floor_stays_closed_and_above_it() {
    let h = 0.02f32;
    let mut beads = Vec::new();
    for x in -6i32..=6 {
        for y in -6i32..=6 {
            for z in -6i32..=6 {
                let p = glam::Vec3A::new(x as f32, y as f32, z as f32) * h;
                if p.length() <= 6.0 * h {
                    beads.push(p + glam::Vec3A::new(0.0, 0.05, 0.0));
                }
            }
        }
    }
    let material = vec![0u8; beads.len()];
    let free = surface::surfaces(&beads, &material, 1, h, &FieldSettings::default());
    let floored = surface::surfaces(
        &beads,
        &material,
        1,
        h,
        &FieldSettings {
            floor_m: Some(0.0),
            ..FieldSettings::default()
        },
    );
    let (free, floored) = (&free[0].mesh, &floored[0].mesh);
    let min_y = |m: &surface::SurfaceMesh| m.bounds().expect("vertices").0.y;
    assert!(min_y(free) < -0.05, "unclipped: {}", min_y(free));
    assert!(min_y(floored) >= 0.0, "clipped: {}", min_y(floored));
    assert_eq!(free.open_edges(), 0);
    assert_eq!(floored.open_edges(), 0, "clipping keeps the mesh closed");
    assert!(floored.volume_m3() < free.volume_m3());
    assert!(floored.normals.iter().all(|n| n.is_finite()));
}

fn no_xdg_line(what: &str, stderr: &str) {
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("XDG_RUNTIME_DIR"))
        .collect();
    assert!(lines.is_empty(), "{what}: {lines:?}");
}

/// Without `XDG_RUNTIME_DIR` the drivers complain on stderr: a CPU run touches no GPU, and a
/// GPU run gets a private runtime folder (gone when it ends).
#[test]
fn without_xdg_runtime_dir_neither_cpu_nor_gpu_runs_print_its_warning() {
    let dir = temp_dir("xdg");
    let r = springbead_with(
        &[
            "sim",
            "--scene",
            "bunny",
            "--beads",
            "1000",
            "--steps",
            "5",
            "--backend",
            "cpu",
        ],
        &[("XDG_RUNTIME_DIR", None)],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    no_xdg_line("sim --backend cpu", &r.stderr);

    let out = dir.join("frames");
    let r = springbead_with(
        &[
            "render",
            "--scene",
            "bunny",
            "--beads",
            "1000",
            "--frames",
            "2",
            "--width",
            "64",
            "--height",
            "48",
            "--slices",
            "16",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        &[("XDG_RUNTIME_DIR", None)],
    );
    if r.code != 0 && r.stderr.contains("adapter") {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter: {}",
            r.stderr
        );
        eprintln!("\n*** SKIPPED: no GPU adapter; render without XDG_RUNTIME_DIR NOT tested ***\n");
        return;
    }
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(out.join("frame_00001.png").exists());
    no_xdg_line("render", &r.stderr);
    // The private folder went with the process.
    let left: Vec<String> = std::fs::read_dir(std::env::temp_dir())
        .expect("temp dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("springbead-runtime-{}-", r.pid)))
        .collect();
    assert!(left.is_empty(), "runtime folders left behind: {left:?}");
}

/// splashsurf reports each mesh at info: without `RUST_LOG` only its warnings show, and
/// `RUST_LOG` still brings its news back.
#[test]
fn export_prints_no_splashsurf_lines_unless_rust_log_asks() {
    let dir = temp_dir("logs");
    let export = |out: &str, rust_log: Option<&str>| {
        let out = dir.join(out);
        springbead_with(
            &[
                "export",
                "--scene",
                "egg",
                "--beads",
                "2000",
                "--frames",
                "0..2",
                "--format",
                "obj",
                "--out",
                out.to_str().expect("utf-8"),
            ],
            &[("RUST_LOG", rust_log)],
        )
    };
    let r = export("quiet", None);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let noisy: Vec<&str> = r
        .stderr
        .lines()
        .filter(|l| l.contains("splashsurf"))
        .collect();
    assert!(noisy.is_empty(), "{noisy:?}");
    assert!(
        r.stderr.contains("wrote 6 mesh files"),
        "springbead's own news stays: {}",
        r.stderr
    );
    let r = export("loud", Some("info"));
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(
        r.stderr.contains("splashsurf"),
        "RUST_LOG=info: {}",
        r.stderr
    );
}

fn sample(relaxation: Option<Vec<f64>>, creep: Option<Vec<f64>>) -> SampleResult {
    let fit = |params: Vec<f64>| Fit {
        errors: vec![0.01; params.len()],
        params,
        rms: 0.1,
    };
    let curve = Curve {
        t: vec![0.0, 1.0],
        v: vec![5.0, 4.0],
    };
    SampleResult {
        spec: MaterialSpec {
            name: "c12".into(),
            connections: 12,
            stiffness_n_per_m: 400.0,
            damping_n_s_per_m: 0.6,
            melted: false,
        },
        beads: 10,
        dt_s: 1e-4,
        relaxation: curve.clone(),
        relaxation_fit: relaxation.map(fit),
        relaxation_fit2: None,
        creep_stress_pa: 1.0,
        creep: curve,
        creep_fit: creep.map(fit),
        sweep: Vec::new(),
        sweep_tau_s: f64::NAN,
    }
}

/// `bench rheology` warns, one line per fit, where a fit it logs has a negative modulus or
/// time, naming the connection count and the value.
#[test]
fn negative_fit_values_are_warned_with_their_connection_count() {
    let good = sample(Some(vec![0.5, 2.0, 0.1]), Some(vec![0.1, 0.2, 0.3, 0.4]));
    assert!(fit_warnings(&good).is_empty(), "{:?}", fit_warnings(&good));
    assert!(fit_warnings(&sample(None, None)).is_empty());
    let bad = sample(Some(vec![-0.25, 2.0, 0.1]), Some(vec![0.1, 0.2, 0.3, -0.4]));
    let w = fit_warnings(&bad);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(
        w[0].contains("12 connections") && w[0].contains("G_e = -2.5000e-1 Pa"),
        "{}",
        w[0]
    );
    assert!(!w[0].contains("G_0"), "G_0 = 1.75 Pa is positive: {}", w[0]);
    assert!(
        w[1].contains("12 connections") && w[1].contains("1/eta = -4.0000e-1"),
        "{}",
        w[1]
    );
}
