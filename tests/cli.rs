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
            "export", "--scene", "egg", "--frames", "0", "--format", "obj", "--out", &os,
        ],
        &["--frames 0", "1 <= N"],
    );
}

/// Every command of the tree, with its path (`["bench", "speed"]`), the root first.
fn commands(cmd: &clap::Command, path: Vec<String>, out: &mut Vec<(Vec<String>, clap::Command)>) {
    out.push((path.clone(), cmd.clone()));
    for sub in cmd.get_subcommands() {
        let mut p = path.clone();
        p.push(sub.get_name().to_string());
        commands(sub, p, out);
    }
}

fn command_tree() -> Vec<(Vec<String>, clap::Command)> {
    use clap::CommandFactory as _;
    let mut cmd = springbead::cli::Cli::command();
    // Builds the tree as clap shows it (the auto help and version arguments included).
    cmd.build();
    let mut out = Vec::new();
    commands(&cmd, Vec::new(), &mut out);
    out
}

fn takes(cmd: &clap::Command, flag: &str) -> bool {
    cmd.get_arguments()
        .any(|a| a.get_long().is_some_and(|l| format!("--{l}") == flag))
}

#[test]
fn the_readme_says_which_commands_take_each_shared_flag() {
    let readme = include_str!("../README.md");
    assert!(readme.len() < 15_000, "README.md is {} bytes", readme.len());
    let tree = command_tree();
    let find = |path: &[String]| {
        tree.iter()
            .find(|(p, _)| p.as_slice() == path)
            .map(|(_, c)| c)
            .unwrap_or_else(|| panic!("README names a command springbead lacks: {path:?}"))
    };
    let backticked = |cell: &str| -> Vec<String> {
        cell.split('`')
            .skip(1)
            .step_by(2)
            .map(|s| s.replace('\u{1}', "|"))
            .collect()
    };
    let mut lines = readme
        .lines()
        .skip_while(|l| !l.starts_with("| option | commands |"));
    assert!(
        lines.next().is_some(),
        "README has no `| option | commands |` table"
    );
    let mut rows = 0;
    for row in lines.skip(1).take_while(|l| l.starts_with('|')) {
        // `\|` is a | inside a cell.
        let row = row.replace("\\|", "\u{1}");
        let cells: Vec<&str> = row.split('|').collect();
        // The commands: the words before any `:`.
        let named: Vec<String> = cells[2]
            .split(':')
            .next()
            .expect("a cell")
            .split_whitespace()
            .map(str::to_string)
            .collect();
        let flags = backticked(cells[1]);
        assert!(!flags.is_empty() && !named.is_empty(), "{row}");
        for flag in &flags {
            let flag = flag.split_whitespace().next().expect("a flag");
            assert!(flag.starts_with("--"), "{row}");
            for c in &named {
                assert!(
                    takes(find(std::slice::from_ref(c)), flag),
                    "README: `{c}` takes {flag}, but it does not"
                );
            }
            // And exactly those, among the top-level commands (bench's have their own).
            for (path, cmd) in tree.iter().filter(|(p, _)| p.len() == 1) {
                let name = &path[0];
                if takes(cmd, flag) {
                    assert!(
                        named.iter().any(|c| c == name),
                        "README: {flag} is not said of `{name}`, which takes it"
                    );
                }
            }
        }
        rows += 1;
    }
    assert!(rows >= 5, "{rows} rows");
}

#[test]
fn every_argument_of_every_command_has_help() {
    let mut missing = Vec::new();
    for (path, cmd) in command_tree() {
        if path.last().is_some_and(|n| n == "help") {
            continue;
        }
        if !path.is_empty()
            && cmd
                .get_about()
                .is_none_or(|a| a.to_string().trim().is_empty())
        {
            missing.push(format!("{}: the command", path.join(" ")));
        }
        for a in cmd.get_arguments() {
            if ["help", "version"].contains(&a.get_id().as_str()) {
                continue;
            }
            let help = a.get_help().or(a.get_long_help()).map(|h| h.to_string());
            if help.is_none_or(|h| h.trim().is_empty()) {
                missing.push(format!("{} --{}", path.join(" "), a.get_id()));
            }
        }
    }
    assert!(missing.is_empty(), "no help: {missing:?}");
}

#[test]
fn every_shown_default_is_an_accepted_value() {
    use clap::{CommandFactory as _, Parser as _};
    for (path, cmd) in command_tree() {
        for a in cmd.get_arguments() {
            // Several defaults are shown space-separated, which a delimited list refuses.
            assert!(
                a.get_default_values().len() <= 1,
                "{} --{}: shows its default as {:?}",
                path.join(" "),
                a.get_id(),
                a.get_default_values()
            );
        }
    }
    let mut speed = springbead::cli::Cli::command();
    let help = speed
        .find_subcommand_mut("bench")
        .and_then(|b| b.find_subcommand_mut("speed"))
        .expect("bench speed")
        .render_help()
        .to_string();
    let shown = help
        .split("Bead counts")
        .nth(1)
        .and_then(|t| t.split("[default: ").nth(1))
        .and_then(|t| t.split(']').next())
        .unwrap_or_else(|| panic!("no shown default for --sizes: {help}"));
    assert_eq!(shown, "20000,100000,1000000");
    let parsed = springbead::cli::Cli::try_parse_from([
        "springbead",
        "bench",
        "speed",
        "--out",
        "x",
        "--sizes",
        shown,
    ]);
    assert!(parsed.is_ok(), "{:?}", parsed.err());
    let spaced = springbead::cli::Cli::try_parse_from([
        "springbead",
        "bench",
        "speed",
        "--out",
        "x",
        "--sizes",
        "20000 100000",
    ]);
    assert!(spaced.is_err(), "a space-separated list parses");
}

#[test]
fn the_solver_flags_are_checked_on_every_command_that_takes_them() {
    for cmd in ["render", "export"] {
        let mut args = vec![cmd, "--scene", "chain", "--dt", "5", "--out", "never"];
        if cmd == "export" {
            args.extend(["--format", "obj"]);
        }
        assert_rejected(&args, &["--dt 5", "out of range"]);
        assert_usage_error(
            &[
                cmd,
                "--scene",
                "chain",
                "--integrator",
                "leapfrog",
                "--out",
                "never",
            ],
            &["--integrator"],
        );
    }
}

/// The frame files of `dir`: their frame numbers, sorted (once each).
fn frames_in(dir: &std::path::Path, suffix: &str) -> Vec<u32> {
    let mut v: Vec<u32> = std::fs::read_dir(dir)
        .expect("the output folder")
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            let rest = name.strip_prefix("frame_")?;
            rest.ends_with(suffix).then(|| rest[..5].parse().ok())?
        })
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

#[test]
fn render_and_export_take_a_count_or_a_range_of_frames() {
    let base = std::env::temp_dir().join(format!("springbead-cli-frames-{}", std::process::id()));
    let small = [
        "--beads", "1000", "--width", "32", "--height", "32", "--slices", "4",
    ];
    let has_gpu = springbead::sim::gpu::GpuContext::new().is_ok();
    for (frames, want) in [("3", vec![0, 1, 2]), ("2..3", vec![2, 3]), ("1", vec![0])] {
        let out = base.join(format!("export-{frames}"));
        let os = out.display().to_string();
        let (code, _, err) = springbead(&[
            "export", "--scene", "bunny", "--beads", "1000", "--frames", frames, "--format", "obj",
            "--out", &os,
        ]);
        assert_eq!(code, 0, "export --frames {frames}: {err}");
        assert_eq!(
            frames_in(&out, "_rubber.obj"),
            want,
            "export --frames {frames}"
        );
        if !has_gpu {
            eprintln!("no GPU adapter: render --frames {frames} not checked");
            continue;
        }
        let out = base.join(format!("render-{frames}"));
        let os = out.display().to_string();
        let mut args = vec!["render", "--scene", "bunny", "--frames", frames];
        args.extend(small);
        args.extend(["--out", &os]);
        let (code, _, err) = springbead(&args);
        assert_eq!(code, 0, "render --frames {frames}: {err}");
        assert_eq!(frames_in(&out, ".png"), want, "render --frames {frames}");
        let stats = std::fs::read_to_string(out.join("stats.csv")).expect("stats.csv");
        let rows: Vec<u32> = stats
            .lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .next()
                    .expect("frame")
                    .parse()
                    .expect("a frame")
            })
            .collect();
        assert_eq!(rows, want, "render --frames {frames}: stats.csv");
    }
    for cmd in ["render", "export"] {
        for bad in ["0", "5..2", "x", "1..2000000"] {
            let mut args = vec![cmd, "--scene", "bunny", "--frames", bad, "--out", "never"];
            if cmd == "export" {
                args.extend(["--format", "obj"]);
            }
            assert_rejected(&args, &[&format!("--frames {bad}"), "N", "A..B"]);
        }
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn material_prints_one_answer_as_scene_lines() {
    let (code, out, err) = springbead(&["material", "--relaxation-time", "0.05"]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.contains("suggested"), "{out}");
    // stdout is the lines to paste: valid TOML, one material with its springs.
    let doc: toml::Table = toml::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    let materials = doc["materials"].as_array().expect("[[materials]]");
    assert_eq!(materials.len(), 1, "{out}");
    let m = materials[0].as_table().expect("a table");
    assert!(
        m["connections"]
            .as_integer()
            .is_some_and(|k| (1..=64).contains(&k)),
        "{out}"
    );
    for f in ["stiffness_n_per_m", "damping_n_s_per_m", "mass_kg"] {
        assert!(m[f].as_float().is_some_and(|v| v > 0.0), "{f}: {out}");
    }
    // One answer: one measured relaxation time.
    assert_eq!(out.matches("relaxation time").count(), 1, "{out}");
    // The material pasted into a scene is a valid scene.
    let egg = include_str!("../assets/scenes/egg.toml");
    let yolk_at = egg.rfind("[[materials]]").expect("the yolk");
    let yolk_end = yolk_at + egg[yolk_at..].find("\n\n").expect("the yolk's end");
    let name = m["name"].as_str().expect("a name");
    let scene = format!(
        "{}{}{}",
        &egg[..yolk_at],
        out.replace(name, "yolk"),
        &egg[yolk_end..]
    );
    let p = temp("material.toml", &scene);
    let (code, _, err) = springbead(&[
        "build",
        "--scene",
        p.to_str().expect("utf-8"),
        "--beads",
        "1000",
    ]);
    assert_eq!(code, 0, "{err}\n{scene}");
}

#[test]
fn the_demo_without_a_gpu_adapter_says_so_first_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("springbead-cli-demo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .current_dir(&dir)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-springbead")
        .env("RUST_LOG", "info")
        .output()
        .expect("springbead runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let first = err
        .lines()
        .find(|l| l.contains("springbead"))
        .unwrap_or_else(|| panic!("nothing said: {err}"));
    assert!(
        first.contains("no GPU adapter") && first.contains("without pictures"),
        "first: {first}\n{err}"
    );
    assert!(!err.contains("rendering"), "{err}");
    json(&String::from_utf8_lossy(&out.stdout));
    assert!(!dir.join("springbead-demo").exists(), "a demo folder");
    let _ = std::fs::remove_dir_all(&dir);
}
