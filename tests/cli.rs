//! The command line: its JSON contract and its answers to bad input.

use std::process::Command;

fn springbead(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("springbead runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(stdout: &str) -> serde_json::Value {
    assert_eq!(
        stdout.lines().count(),
        1,
        "--json prints one line: {stdout}"
    );
    serde_json::from_str(stdout).expect("valid JSON")
}

fn temp(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("springbead-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

#[test]
fn scenes_lists_the_registry() {
    let (code, out, _) = springbead(&["scenes"]);
    assert_eq!(code, 0);
    for name in ["bunny", "egg", "chain"] {
        assert!(out.lines().any(|l| l.starts_with(name)), "{out}");
    }
}

#[test]
fn build_json_has_every_field() {
    let (code, out, err) = springbead(&[
        "build", "--scene", "bunny", "--beads", "3000", "--seed", "5", "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    for f in [
        "beads",
        "alpha_springs",
        "beta_springs",
        "chains",
        "chain_jumps",
        "connections_mean",
        "connections_min",
        "connections_max",
        "materials",
        "build_ms",
    ] {
        assert!(v.get(f).is_some(), "missing {f}: {out}");
    }
    assert_eq!(v["beads"], 3000);
    assert_eq!(v["materials"][0]["name"], "rubber");
    assert!(v["materials"][0]["connections_mean"].as_f64().is_some());
}

#[test]
fn sim_json_has_every_field_and_the_sphere_push_cuts() {
    let (code, out, err) = springbead(&[
        "sim",
        "--scene",
        "bunny",
        "--beads",
        "4000",
        "--steps",
        "3000",
        "--integrator",
        "symplectic-euler",
        "--sphere-push",
        "0.8",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    for f in [
        "steps",
        "sim_time_s",
        "beads",
        "springs_alive",
        "springs_cut",
        "kinetic_energy",
        "spring_energy",
        "centroid",
        "max_speed",
        "finite",
        "ms_per_step",
        "backend",
        "integrator",
        "dt",
    ] {
        assert!(v.get(f).is_some(), "missing {f}: {out}");
    }
    assert_eq!(v["steps"], 3000);
    assert_eq!(v["backend"], "cpu");
    assert_eq!(v["integrator"], "symplectic-euler");
    assert_eq!(v["finite"], true);
    assert!(v["springs_cut"].as_u64().expect("count") > 0, "{out}");
}

/// Bad input: one line on stderr naming the file and the field, exit code 2, nothing on stdout.
fn assert_rejected(args: &[&str], must_contain: &[&str]) {
    let (code, out, err) = springbead(args);
    assert_eq!(code, 2, "{args:?} should fail: {out} {err}");
    assert!(out.is_empty(), "{out}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    for s in must_contain {
        assert!(err.contains(s), "{args:?}: expected {s:?} in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// A usage error: clap's own report (the error, the usage line), exit code 2.
fn assert_usage_error(args: &[&str], must_contain: &[&str]) {
    let (code, out, err) = springbead(args);
    assert_eq!(code, 2, "{args:?} should fail: {out} {err}");
    assert!(out.is_empty(), "{out}");
    assert!(err.starts_with("error:"), "clap's report: {err}");
    assert!(
        err.contains("For more information, try '--help'."),
        "not clap's report: {err}"
    );
    for s in must_contain {
        assert!(err.contains(s), "{args:?}: expected {s:?} in {err}");
    }
}

#[test]
fn usage_errors_keep_clap_report_and_negative_numbers_reach_the_range_check() {
    assert_usage_error(
        &["render", "--scene", "bunny"],
        &[
            "the following required arguments were not provided",
            "--out <OUT>",
        ],
    );
    assert_usage_error(&["sim", "--scene", "chain", "--wobble"], &["--wobble"]);
    // A negative number is a value, not a flag: the range check answers in one line.
    for (flag, value) in [
        ("--dt", "-0.001"),
        ("--sphere-push", "-2"),
        ("--melt-rate", "-1"),
    ] {
        let scene = if flag == "--sphere-push" {
            "bunny"
        } else {
            "chain"
        };
        assert_rejected(
            &["sim", "--scene", scene, "--steps", "1", flag, value],
            &[&format!("{flag} {value}"), "out of range"],
        );
    }
    assert_rejected(
        &[
            "render",
            "--scene",
            "chain",
            "--opacity",
            "-1",
            "--out",
            "never",
        ],
        &["--opacity -1", "out of range"],
    );
    assert_usage_error(
        &["build", "--scene", "bunny", "--beads", "-5"],
        &["invalid value '-5' for '--beads <BEADS>'"],
    );
}

#[test]
fn bad_scene_files_name_file_field_and_range() {
    let bunny = include_str!("../assets/scenes/bunny.toml");
    let p = temp(
        "many.toml",
        &bunny.replace("connections = 20", "connections = 100"),
    );
    let ps = p.display().to_string();
    assert_rejected(
        &["build", "--scene", &ps],
        &["many.toml", "materials[0].connections", "1 to 64"],
    );
    let p = temp(
        "syntax.toml",
        &bunny.replace("beads = 20000", "beads = = 3"),
    );
    let ps = p.display().to_string();
    assert_rejected(
        &["build", "--scene", &ps],
        &["syntax.toml", "line 9, column 9"],
    );
    let p = temp("unknown.toml", &format!("{bunny}\nwobble = 3\n"));
    let ps = p.display().to_string();
    assert_rejected(&["build", "--scene", &ps], &["unknown.toml", "wobble"]);
    let p = temp(
        "dt.toml",
        &bunny.replace("[solver]\n", "[solver]\ndt_s = 5.0\n"),
    );
    let ps = p.display().to_string();
    assert_rejected(
        &["sim", "--scene", &ps, "--steps", "1"],
        &["dt.toml", "solver.dt_s", "0.1"],
    );
    let p = temp(
        "nomat.toml",
        &bunny.replace("material = \"rubber\"", "material = \"steel\""),
    );
    let ps = p.display().to_string();
    assert_rejected(
        &["build", "--scene", &ps],
        &["nomat.toml", "bodies[0].material", "rubber"],
    );
}

#[test]
fn bad_meshes_and_parameters_are_rejected() {
    let open = temp("open.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let os = open.display().to_string();
    assert_rejected(&["build", "--mesh", &os], &["open.obj", "3 open edges"]);
    assert_rejected(&["build", "--mesh", "/nonexistent/x.obj"], &["x.obj"]);
    assert_rejected(
        &["build", "--scene", "bunny", "--beads", "0"],
        &["beads", "1 to"],
    );
    assert_rejected(
        &["build", "--scene", "bunny", "--connections", "500"],
        &["connections", "1 to 64"],
    );
    assert_rejected(
        &["sim", "--scene", "chain", "--steps", "1", "--dt", "NaN"],
        &["--dt NaN", "out of range"],
    );
    assert_rejected(
        &[
            "sim",
            "--scene",
            "chain",
            "--steps",
            "1",
            "--sphere-push",
            "1",
        ],
        &["sphere"],
    );
    assert_usage_error(
        &[
            "sim",
            "--scene",
            "chain",
            "--steps",
            "1",
            "--backend",
            "tpu",
        ],
        &["--backend", "cpu, gpu, auto"],
    );
    assert_rejected(
        &["build", "--scene", "nosuch"],
        &["nosuch", "springbead scenes"],
    );
}

#[test]
fn export_writes_a_mesh_per_material_and_rejects_bad_formats_and_ranges() {
    let out = std::env::temp_dir().join(format!("springbead-cli-export-{}", std::process::id()));
    let os = out.display().to_string();
    let (code, _, err) = springbead(&[
        "export", "--scene", "egg", "--beads", "3000", "--frames", "0..1", "--format", "ply",
        "--out", &os,
    ]);
    assert_eq!(code, 0, "{err}");
    for f in [
        "frame_00000_white.ply",
        "frame_00000_yolk.ply",
        "frame_00001_white.ply",
        "frame_00001_yolk.ply",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    assert_usage_error(
        &["export", "--scene", "egg", "--format", "stl", "--out", &os],
        &["--format", "obj, ply"],
    );
    assert_rejected(
        &[
            "export", "--scene", "egg", "--frames", "5..2", "--format", "obj", "--out", &os,
        ],
        &["--frames 5..2", "0 <= A <= B"],
    );
    assert_rejected(
        &[
            "export", "--scene", "egg", "--frames", "3", "--format", "obj", "--out", &os,
        ],
        &["--frames 3", "A..B"],
    );
}
