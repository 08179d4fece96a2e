//! What the command line must never do: delete a file it did not write, hang, report a
//! success that was not one, or print NaN. Each case runs the release binary in a sandbox
//! folder with a deadline.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The longest any case here may take on a busy machine; past it the run is killed and the
/// test fails as a hang. Generous: the cases finish in seconds.
const DEADLINE: Duration = Duration::from_secs(240);

struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

/// Runs springbead in `dir` with `args`, killed (and the test failed) past [`DEADLINE`].
fn springbead_in(dir: &Path, args: &[&str]) -> Run {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_springbead"));
    cmd.args(args);
    run_in(dir, cmd)
}

/// Runs `cmd` in `dir` as [`springbead_in`] does.
fn run_in(dir: &Path, mut cmd: Command) -> Run {
    let mut child = cmd
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("springbead runs");
    let args: Vec<_> = cmd.get_args().collect();
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let _ = child.wait();
            panic!("springbead {args:?} still ran after {DEADLINE:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().expect("output");
    Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A fresh sandbox folder holding a planted file of the user's.
fn sandbox(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("springbead-safety-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("child")).expect("sandbox");
    std::fs::write(dir.join("thesis.txt"), "years of work").expect("plant");
    std::fs::write(dir.join("child/notes.txt"), "more work").expect("plant");
    dir
}

fn planted_files_intact(dir: &Path) {
    assert_eq!(
        std::fs::read_to_string(dir.join("thesis.txt")).expect("thesis.txt is gone"),
        "years of work"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("child/notes.txt")).expect("notes.txt is gone"),
        "more work"
    );
}

/// A replay of a few frames of a small bunny (no pictures needed).
fn short_replay(dir: &Path) -> PathBuf {
    let file = dir.join("short.toml");
    std::fs::write(
        &file,
        "scene = \"bunny\"\nbeads = 1500\nframes = 2\nbackend = \"cpu\"\n",
    )
    .expect("replay file");
    file
}

#[test]
fn output_folders_that_hold_the_current_or_parent_folder_are_refused() {
    let dir = sandbox("dots");
    let replay = short_replay(&dir);
    let replay = replay.to_str().expect("utf-8");
    for (cwd, out) in [
        (dir.clone(), "."),
        (dir.join("child"), ".."),
        (dir.clone(), "child/.."),
        (dir.join("child"), "../child/.."),
    ] {
        let r = springbead_in(&cwd, &["replay", replay, "--no-frames", "--out", out]);
        assert_eq!(r.code, 2, "replay --out {out} in {cwd:?}: {}", r.stderr);
        assert_eq!(r.stderr.lines().count(), 1, "one line: {}", r.stderr);
        assert!(r.stderr.contains(&format!("--out {out}")), "{}", r.stderr);
        let r = springbead_in(
            &cwd,
            &[
                "build",
                "--scene",
                "bunny",
                "--beads",
                "500",
                "--raw-out",
                out,
            ],
        );
        assert_eq!(r.code, 2, "build --raw-out {out}: {}", r.stderr);
        planted_files_intact(&dir);
    }
}

#[test]
fn an_existing_folder_is_replaced_only_when_springbead_wrote_all_of_it() {
    let dir = sandbox("existing");
    let replay = short_replay(&dir);
    let replay = replay.to_str().expect("utf-8");
    let args = |out: &'static str| ["replay", replay, "--no-frames", "--out", out];
    // The user's own folder (here: the sandbox's child, and a `.partial`-named one).
    std::fs::create_dir(dir.join("keep.partial")).expect("mkdir");
    std::fs::write(dir.join("keep.partial/data.txt"), "mine").expect("plant");
    for out in ["child", "keep.partial"] {
        let r = springbead_in(&dir, &args(out));
        assert_eq!(r.code, 2, "{out}: {}", r.stderr);
        assert!(r.stderr.contains("did not write"), "{}", r.stderr);
    }
    planted_files_intact(&dir);
    assert!(dir.join("keep.partial/data.txt").exists());
    // A springbead output is replaced by the next run, and nothing is left beside it.
    for _ in 0..2 {
        let r = springbead_in(&dir, &args("run"));
        assert_eq!(r.code, 0, "{}", r.stderr);
        assert!(dir.join("run/state.bin").exists());
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["child", "keep.partial", "run", "short.toml", "thesis.txt"]
    );
    // --force keeps the user's folder under another name.
    let r = springbead_in(
        &dir,
        &["replay", replay, "--no-frames", "--out", "child", "--force"],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(dir.join("child/state.bin").exists());
    assert_eq!(
        std::fs::read_to_string(dir.join("child.old-1/notes.txt")).expect("kept aside"),
        "more work"
    );
}

#[test]
fn two_runs_at_once_write_their_own_folders() {
    let dir = sandbox("race");
    let replay = short_replay(&dir);
    let spawn = |out: &str| {
        Command::new(env!("CARGO_BIN_EXE_springbead"))
            .args(["replay", replay.to_str().expect("utf-8"), "--no-frames"])
            .args(["--out", out])
            .current_dir(&dir)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn")
    };
    let (mut a, mut b) = (spawn("run.a"), spawn("run.b"));
    assert!(a.wait().expect("a").success());
    assert!(b.wait().expect("b").success());
    for out in ["run.a", "run.b"] {
        let marker =
            std::fs::read_to_string(dir.join(out).join(".springbead-output")).expect("marker");
        let listed: Vec<&str> = marker.lines().skip(1).collect();
        assert_eq!(
            listed,
            ["material.u8", "state.bin", "stats.csv", "summary.json"],
            "{out}"
        );
        let rows = std::fs::read_to_string(dir.join(out).join("stats.csv")).expect("stats");
        assert_eq!(rows.lines().count(), 4, "{out}: a header and frames 0 to 2");
    }
}

#[test]
fn an_unwritable_output_is_refused_before_the_run() {
    let dir = sandbox("unwritable");
    // A folder below a file cannot be made, not even by root. The body asked for would take
    // minutes to build: the refusal must come first.
    let r = springbead_in(
        &dir,
        &[
            "render",
            "--scene",
            "bunny",
            "--beads",
            "16000000",
            "--out",
            "thesis.txt/frames",
        ],
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("thesis.txt/frames"), "{}", r.stderr);
    assert!(
        !r.stderr.contains("built"),
        "it built the body first: {}",
        r.stderr
    );
    planted_files_intact(&dir);
}

#[test]
fn the_guard_gives_up_with_one_line_naming_the_sphere() {
    let dir = sandbox("guard");
    let r = springbead_in(
        &dir,
        &[
            "sim",
            "--scene",
            "bunny",
            "--beads",
            "2000",
            "--steps",
            "300",
            "--sphere-push",
            "1000",
            "--json",
        ],
    );
    assert_eq!(r.code, 2, "a run the guard could not save is no success");
    let error: Vec<&str> = r
        .stderr
        .lines()
        .filter(|l| l.starts_with("springbead:"))
        .collect();
    assert_eq!(error.len(), 1, "{}", r.stderr);
    assert!(error[0].contains("the sphere moves at"), "{}", error[0]);
    // Warnings are counted, not printed for every restore.
    let restores = r.stderr.matches("blow-up guard: restored").count();
    let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect("summary");
    assert!(restores <= 3, "{restores} restore lines: {}", r.stderr);
    assert!(summary["guard_restores"].as_u64().expect("restores") > 3);
    assert!(summary["halted"].is_string());
    assert!(summary["finite"].as_bool().expect("finite"));
    let dt = summary["dt"].as_f64().expect("dt");
    assert!(dt >= 1e-7, "dt {dt} went below the guard's floor");
}

#[test]
fn a_replay_the_guard_cannot_save_stops_and_keeps_its_last_good_state() {
    let dir = sandbox("replay-guard");
    for (name, params, cause) in [
        ("pressure", "pressure_n_m = 1e6", "pressure"),
        (
            "stiff",
            "stiffness_n_per_m = 1e9\nmass_kg = 1e-9",
            "too stiff",
        ),
    ] {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(
            &file,
            format!(
                "scene = \"bunny\"\nbeads = 1500\nframes = 4\nbackend = \"cpu\"\n[params]\n{params}\n"
            ),
        )
        .expect("replay");
        let out = format!("out-{name}");
        let r = springbead_in(
            &dir,
            &[
                "replay",
                file.to_str().expect("utf-8"),
                "--no-frames",
                "--out",
                &out,
                "--json",
            ],
        );
        assert_eq!(r.code, 2, "{name}: {}", r.stderr);
        let error: Vec<&str> = r
            .stderr
            .lines()
            .filter(|l| l.starts_with("springbead:"))
            .collect();
        assert_eq!(error.len(), 1, "{}", r.stderr);
        assert!(error[0].contains(cause), "{name}: {}", error[0]);
        let state = std::fs::read(dir.join(&out).join("state.bin")).expect("state.bin kept");
        assert!(!state.is_empty());
        // Positions and velocities (three floats each) come first, then the partners.
        let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect("summary");
        let beads = summary["beads"].as_u64().expect("beads") as usize;
        assert!(summary["halted"].is_string());
        let floats: Vec<f32> = state
            .chunks_exact(4)
            .take(beads * 6)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert!(
            floats.iter().all(|v| v.is_finite()),
            "{name}: the kept state is not finite"
        );
    }
}

#[test]
fn the_gpu_sim_is_guarded_like_replays() {
    if let Err(e) = springbead::sim::gpu::GpuContext::new() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter: {e}"
        );
        eprintln!("\n*** SKIPPED: no GPU adapter ({e}); the GPU sim guard is NOT tested ***\n");
        return;
    }
    let dir = sandbox("gpu-guard");
    let r = springbead_in(
        &dir,
        &[
            "sim",
            "--scene",
            "bunny",
            "--beads",
            "1500",
            "--steps",
            "400",
            "--backend",
            "gpu",
            "--dt",
            "0.01",
            "--json",
        ],
    );
    let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect(&r.stderr);
    // At 10x the bound the body used to fly 10 km at 30 km/s and report success.
    assert!(
        summary["guard_restores"].as_u64().expect("restores") > 0,
        "{summary}"
    );
    let speed = summary["max_speed"].as_f64().expect("speed");
    assert!(speed < 50.0, "the GPU body reached {speed} m/s: {summary}");
    assert!(summary["dt"].as_f64().expect("dt") < 0.01);
}

#[test]
fn stats_have_no_nan_and_absurd_bench_counts_are_refused() {
    let dir = sandbox("nan");
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demos/egg_drop.toml");
    let r = springbead_in(
        &dir,
        &[
            "replay",
            demo.to_str().expect("utf-8"),
            "--beads",
            "1500",
            "--no-frames",
            "--out",
            "egg",
        ],
    );
    // The demo's whole length is not needed: its first frames have no sphere already.
    assert_eq!(r.code, 0, "{}", r.stderr);
    let stats = std::fs::read_to_string(dir.join("egg/stats.csv")).expect("stats");
    assert!(!stats.to_lowercase().contains("nan"), "NaN in stats.csv");
    let header: Vec<&str> = stats.lines().next().expect("header").split(',').collect();
    let row: Vec<&str> = stats.lines().nth(1).expect("row").split(',').collect();
    assert_eq!(header.len(), row.len());
    let x = header
        .iter()
        .position(|h| *h == "sphere_x_m")
        .expect("column");
    assert_eq!(row[x], "", "no sphere: an empty field");
    for bad in [["--steps", "0"], ["--repeats", "0"], ["--sizes", "0"]] {
        let r = springbead_in(
            &dir,
            &[
                "bench", "speed", "--out", "speed", "--no-gpu", bad[0], bad[1],
            ],
        );
        assert_eq!(r.code, 2, "{bad:?}: {}", r.stderr);
        assert!(r.stderr.contains("out of range"), "{}", r.stderr);
        assert!(!dir.join("speed").exists());
    }
}

#[test]
fn export_says_what_it_wrote_when_beads_fly_onto_a_huge_sphere() {
    let dir = sandbox("export");
    let scene = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bunny.toml"),
    )
    .expect("bunny.toml")
    .replace("beads = 20000", "beads = 3000")
    .replace("center_m = [0.6, 0.95, 0.0]", "center_m = [0.0, 0.5, 0.0]")
    .replace("radius_m = 0.2", "radius_m = 1e4");
    assert!(scene.contains("radius_m = 1e4"));
    std::fs::write(dir.join("big.toml"), scene).expect("scene");
    let r = springbead_in(
        &dir,
        &[
            "export", "--scene", "big.toml", "--steps", "40", "--format", "ply", "--out", "mesh",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let files: Vec<_> = std::fs::read_dir(dir.join("mesh"))
        .expect("mesh folder")
        .map(|e| e.expect("entry").file_name())
        .filter(|n| n != ".springbead-output")
        .collect();
    // The beads end on the sphere's surface, along rays from its centre. Beads on one ray
    // land on one point, and splashsurf (since #22) makes small closed blobs of such piles
    // where our own marching cubes found no surface; either way the export must finish and
    // be truthful: no file and that line, or the frame's files and no such line.
    if files.is_empty() {
        assert!(
            r.stderr.contains("no surface; no file written"),
            "{}",
            r.stderr
        );
    } else {
        // The files are the material's meshes of the frame asked for, and nothing warns
        // of a missing surface (the run logs at warn).
        assert!(
            files
                .iter()
                .all(|f| f.to_string_lossy().starts_with("step_0000040_")),
            "{files:?}"
        );
        assert!(!r.stderr.contains("no surface"), "{files:?}: {}", r.stderr);
    }
}

/// A scene file of the bunny at `beads` beads with `edit` applied to its text.
fn bunny_scene(dir: &Path, name: &str, beads: u32, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bunny.toml"),
    )
    .expect("bunny.toml")
    .replace("beads = 20000", &format!("beads = {beads}"));
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, edit(text)).expect("scene");
    file
}

/// The names in `dir`, sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Whether a GPU adapter is there (CI must have one); says so when it is not.
fn gpu_or_skip(what: &str) -> bool {
    match springbead::sim::gpu::GpuContext::new() {
        Ok(_) => true,
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must have a GPU adapter: {e}"
            );
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}); {what} is NOT tested ***\n");
            false
        }
    }
}

const MARKER: &str = ".springbead-output";
const HEADER: &str = "springbead output: the files below were written by springbead";

#[test]
fn a_forged_marker_deletes_nothing_outside_its_folder() {
    let dir = sandbox("forged");
    let outside = dir.join("victim.txt");
    std::fs::write(&outside, "precious").expect("plant");
    std::fs::write(dir.join("victim_rel.txt"), "precious").expect("plant");
    for force in [false, true] {
        std::fs::create_dir_all(dir.join("out")).expect("out");
        std::fs::write(
            dir.join("out").join(MARKER),
            format!(
                "{HEADER}\n{}\n../victim_rel.txt\nchild/notes.txt\n.\n..\n",
                outside.display()
            ),
        )
        .expect("marker");
        let mut args = vec!["build", "--scene", "chain", "--raw-out", "out"];
        if force {
            args.push("--force");
        }
        let r = springbead_in(&dir, &args);
        if force {
            // --force keeps the forged folder aside, whole.
            assert_eq!(r.code, 0, "{}", r.stderr);
            let kept = dir.join("out.old-1").join(MARKER);
            assert!(kept.exists(), "{:?}", names_in(&dir));
        } else {
            assert_eq!(r.code, 2, "{}", r.stderr);
            assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
            assert!(r.stderr.contains("did not write"), "{}", r.stderr);
        }
        for f in [&outside, &dir.join("victim_rel.txt")] {
            assert_eq!(
                std::fs::read_to_string(f).expect("a victim is gone"),
                "precious"
            );
        }
        planted_files_intact(&dir);
    }
    // A run of ours replaces its own output and removes only what that marker lists.
    let r = springbead_in(&dir, &["build", "--scene", "chain", "--raw-out", "out"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(!names_in(&dir).iter().any(|n| n.contains("springbead-")));
}

#[test]
fn a_marker_that_is_a_fifo_a_device_or_huge_is_refused_at_once() {
    let dir = sandbox("marker-kinds");
    let out = dir.join("out");
    type Plant = fn(&Path);
    let cases: [(&str, Plant); 3] = [
        ("fifo", |m| {
            let made = Command::new("mkfifo").arg(m).status().expect("mkfifo");
            assert!(made.success());
        }),
        ("/dev/zero", |m| {
            std::os::unix::fs::symlink("/dev/zero", m).expect("symlink");
        }),
        ("3 GB sparse", |m| {
            let f = std::fs::File::create(m).expect("file");
            f.set_len(3 << 30).expect("sparse");
        }),
    ];
    for (what, plant) in cases {
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir(&out).expect("out");
        plant(&out.join(MARKER));
        // Under a 1 GiB address-space limit: reading the marker whole would abort.
        let bin = env!("CARGO_BIN_EXE_springbead");
        let mut cmd = Command::new("sh");
        cmd.arg("-c").arg(format!(
            "ulimit -v 1048576; exec {bin} build --scene chain --raw-out out"
        ));
        let r = run_in(&dir, cmd);
        assert_eq!(r.code, 2, "{what}: {}", r.stderr);
        assert!(r.stderr.contains("did not write"), "{what}: {}", r.stderr);
        assert!(
            std::fs::symlink_metadata(out.join(MARKER)).is_ok(),
            "{what}: the marker is gone"
        );
    }
}

/// The hidden working folders beside an output named `out` in `dir`.
fn working_folders(dir: &Path, out: &str) -> Vec<PathBuf> {
    names_in(dir)
        .into_iter()
        .filter(|n| n.starts_with(&format!(".{out}.springbead-")))
        .map(|n| dir.join(n))
        .collect()
}

/// Starts springbead in `dir`, waits until its working folder for `out` holds at least one
/// file of its own (a frame, a mesh), then sends it `signal`; returns how it ended.
fn interrupted_run(dir: &Path, args: &[&str], out: &str, signal: &str) -> Run {
    let mut child = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args(args)
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("springbead runs");
    let start = Instant::now();
    loop {
        let written = working_folders(dir, out).iter().any(|w| {
            std::fs::read_dir(w).is_ok_and(|d| {
                d.flatten()
                    .any(|e| !e.file_name().to_string_lossy().starts_with('.'))
            })
        });
        if written {
            break;
        }
        assert!(
            child.try_wait().expect("wait").is_none(),
            "{args:?} ended before it wrote a file"
        );
        assert!(start.elapsed() < DEADLINE, "{args:?}: no file written");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent = Command::new("kill")
        .args(["-s", signal, &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success());
    let stopped = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        assert!(
            stopped.elapsed() < Duration::from_secs(60),
            "{args:?} did not stop after SIG{signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("output");
    Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::new(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

#[test]
fn sigint_and_sigterm_stop_a_run_and_leave_nothing_behind() {
    let dir = sandbox("signals");
    let long = dir.join("long.toml");
    std::fs::write(
        &long,
        "scene = \"bunny\"\nbeads = 1500\nframes = 100000\nbackend = \"cpu\"\n",
    )
    .expect("replay");
    let long = long.to_str().expect("utf-8");
    let mut cases: Vec<(&str, Vec<&str>, &str, i32)> = vec![(
        "export",
        vec![
            "export",
            "--scene",
            "bunny",
            "--beads",
            "1500",
            "--frames",
            "0..100000",
            "--format",
            "obj",
        ],
        "INT",
        130,
    )];
    if gpu_or_skip("SIGINT and SIGTERM during replay and render") {
        cases.push((
            "replay",
            vec![
                "replay", long, "--width", "64", "--height", "64", "--slices", "8",
            ],
            "INT",
            130,
        ));
        cases.push((
            "render",
            vec![
                "render", "--scene", "bunny", "--beads", "1500", "--frames", "100000", "--width",
                "64", "--height", "64", "--slices", "8",
            ],
            "TERM",
            143,
        ));
    }
    for (what, mut args, signal, code) in cases {
        let out = format!("out-{what}");
        args.extend(["--out", out.as_str()]);
        let r = interrupted_run(&dir, &args, &out, signal);
        assert_eq!(r.code, code, "{what}: {}", r.stderr);
        let lines: Vec<&str> = r.stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{what}: {}", r.stderr);
        assert!(lines[0].contains(&format!("SIG{signal}")), "{}", lines[0]);
        assert!(
            working_folders(&dir, &out).is_empty(),
            "{what}: left {:?}",
            names_in(&dir)
        );
        assert!(!dir.join(&out).exists(), "{what}: a half output");
        planted_files_intact(&dir);
    }
}

#[test]
fn a_later_run_sweeps_what_a_killed_run_left_and_nothing_else() {
    let dir = sandbox("sweep");
    let long = dir.join("long.toml");
    std::fs::write(
        &long,
        "scene = \"bunny\"\nbeads = 1500\nframes = 100000\nbackend = \"cpu\"\n",
    )
    .expect("replay");
    // SIGKILL cannot be caught: the working folder stays.
    let mut child = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args([
            "export",
            "--scene",
            "bunny",
            "--beads",
            "1500",
            "--frames",
            "0..100000",
        ])
        .args(["--format", "obj"])
        .args(["--out", "out"])
        .current_dir(&dir)
        .env("RUST_LOG", "warn")
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    while working_folders(&dir, "out").is_empty() {
        assert!(start.elapsed() < DEADLINE, "no working folder");
        assert!(
            child.try_wait().expect("wait").is_none(),
            "export ended early"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill().expect("kill");
    child.wait().expect("wait");
    let left = working_folders(&dir, "out");
    assert_eq!(left.len(), 1, "{:?}", names_in(&dir));
    // A folder of the same form that springbead did not make is not swept.
    let dead = child.id();
    let forged = dir.join(format!(".out.springbead-partial-{dead}-0-00000000"));
    std::fs::create_dir(&forged).expect("forged");
    std::fs::write(forged.join("mine.txt"), "mine").expect("plant");
    let r = springbead_in(
        &dir,
        &[
            "replay",
            short_replay(&dir).to_str().expect("utf-8"),
            "--no-frames",
            "--out",
            "out",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(!left[0].exists(), "the killed run's folder is still there");
    assert_eq!(
        std::fs::read_to_string(forged.join("mine.txt")).expect("the forged folder was swept"),
        "mine"
    );
    planted_files_intact(&dir);
}

#[test]
fn output_errors_name_the_os_error_once_and_long_names_and_mount_points_are_handled() {
    let dir = sandbox("os-errors");
    let replay = short_replay(&dir);
    let replay = replay.to_str().expect("utf-8");
    let r = springbead_in(
        &dir,
        &[
            "replay",
            replay,
            "--no-frames",
            "--out",
            "/proc/self/newout",
        ],
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
    assert_eq!(r.stderr.matches("os error").count(), 1, "{}", r.stderr);
    // A valid folder name of 250 bytes: the hidden working name beside it must fit too.
    let long = "n".repeat(250);
    let r = springbead_in(&dir, &["replay", replay, "--no-frames", "--out", &long]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(dir.join(&long).join("state.bin").exists());
    // A mount point cannot be renamed: say so, not that another run keeps writing it.
    let mnt = dir.join("mnt");
    std::fs::create_dir(&mnt).expect("mnt");
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!(
            "\n*** SKIPPED: cannot mount a tmpfs here; the mount-point case is NOT tested ***\n"
        );
        return;
    }
    let r = springbead_in(&dir, &["replay", replay, "--no-frames", "--out", "mnt"]);
    let _ = Command::new("umount").arg(&mnt).status();
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
    assert!(r.stderr.contains("cannot be moved aside"), "{}", r.stderr);
    assert!(!r.stderr.contains("keeps writing"), "{}", r.stderr);
    assert!(
        working_folders(&dir, "mnt").is_empty(),
        "{:?}",
        names_in(&dir)
    );
}

/// stats.csv's `sim_time_s` column, row k being frame k.
fn sim_times(stats: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(stats).expect("stats.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let (f, t) = (
        header.iter().position(|h| *h == "frame").expect("frame"),
        header
            .iter()
            .position(|h| *h == "sim_time_s")
            .expect("sim_time_s"),
    );
    lines
        .enumerate()
        .map(|(k, l)| {
            let cols: Vec<&str> = l.split(',').collect();
            assert_eq!(cols[f], k.to_string(), "row {k} is frame {}", cols[f]);
            cols[t].parse().expect("time")
        })
        .collect()
}

/// Frame k ends at k frame times, within `step_s`, and the last within `last_s`; time never
/// runs backwards.
fn assert_clock(what: &str, times: &[f64], frame_s: f64, step_s: f64, last_s: f64) {
    for (k, t) in times.iter().enumerate() {
        let want = k as f64 * frame_s;
        assert!(
            (t - want).abs() <= step_s + 1e-6,
            "{what}: frame {k} at {t} s, not {want} s: {times:?}"
        );
    }
    assert!(
        times.windows(2).all(|w| w[1] >= w[0]),
        "{what}: time ran backwards: {times:?}"
    );
    let k = times.len() - 1;
    let end = *times.last().expect("frames");
    assert!(
        (end - k as f64 * frame_s).abs() <= last_s,
        "{what}: the last frame at {end} s: {times:?}"
    );
}

#[test]
fn frame_k_ends_at_k_frame_times_after_the_guard_went_back() {
    let dir = sandbox("clock");
    // A step of 0.1 s from frame 1: the guard halves it (going back in time) until it holds.
    std::fs::write(
        dir.join("dt.toml"),
        "scene = \"bunny\"\nbeads = 2000\nframes = 20\nbackend = \"cpu\"\n\
         [[event]]\nframe = 1\nset = { dt_s = 0.1 }\n",
    )
    .expect("replay");
    let mut backends = vec!["cpu"];
    if gpu_or_skip("the GPU clock after a restore") {
        backends.push("gpu");
    }
    for backend in &backends {
        let out = format!("dt-{backend}");
        let start = Instant::now();
        let r = springbead_in(
            &dir,
            &[
                "replay",
                "dt.toml",
                "--no-frames",
                "--backend",
                backend,
                "--out",
                &out,
                "--json",
            ],
        );
        assert_eq!(r.code, 0, "{backend}: {}", r.stderr);
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "{backend}: too slow"
        );
        let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect("summary");
        assert!(summary["guard_restores"].as_u64().expect("restores") > 0);
        let dt = summary["dt"].as_f64().expect("dt");
        let times = sim_times(&dir.join(&out).join("stats.csv"));
        assert_eq!(times.len(), 21, "frames 0 to 20");
        assert_clock(backend, &times, 1.0 / 30.0, 0.1, dt);
    }
    // A scene's own step of 0.1 s (allowed), rendered: the same rule.
    let scene = bunny_scene(&dir, "long-step", 2000, |t| {
        t.replace(
            "integrator = \"explicit-euler\"",
            "integrator = \"explicit-euler\"\ndt_s = 0.1",
        )
    });
    if backends.len() == 2 {
        for backend in &backends {
            let out = format!("render-{backend}");
            let r = springbead_in(
                &dir,
                &[
                    "render",
                    "--scene",
                    scene.to_str().expect("utf-8"),
                    "--frames",
                    "8",
                    "--width",
                    "32",
                    "--height",
                    "32",
                    "--slices",
                    "4",
                    "--backend",
                    backend,
                    "--out",
                    &out,
                ],
            );
            assert_eq!(r.code, 0, "render {backend}: {}", r.stderr);
            assert!(r.stderr.contains("longer than a frame"), "{}", r.stderr);
            let times = sim_times(&dir.join(&out).join("stats.csv"));
            assert_eq!(times.len(), 8);
            // After the guard's halvings the step is at most 0.025 s.
            assert_clock(backend, &times, 1.0 / 30.0, 0.1, 0.0125 + 1e-6);
        }
    }
    // `sim --steps N` runs N steps, whatever the guard went back over.
    let r = springbead_in(
        &dir,
        &[
            "sim", "--scene", "bunny", "--beads", "2000", "--dt", "0.01", "--steps", "200",
            "--json",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect("summary");
    assert!(summary["guard_restores"].as_u64().expect("restores") > 0);
    assert_eq!(summary["steps"].as_u64(), Some(200), "{summary}");
}

#[test]
fn a_gpu_run_the_guard_cannot_save_stops_within_a_minute() {
    if !gpu_or_skip("the GPU guard's give-up") {
        return;
    }
    let dir = sandbox("gpu-give-up");
    std::fs::write(
        dir.join("press.toml"),
        "scene = \"bunny\"\nbeads = 2000\nframes = 20\nbackend = \"gpu\"\n\
         [[event]]\nframe = 1\nset = { pressure_n_m = 1e6 }\n",
    )
    .expect("replay");
    let start = Instant::now();
    let r = springbead_in(
        &dir,
        &["replay", "press.toml", "--no-frames", "--out", "out"],
    );
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    let error: Vec<&str> = r
        .stderr
        .lines()
        .filter(|l| l.starts_with("springbead:"))
        .collect();
    assert_eq!(error.len(), 1, "{}", r.stderr);
    assert!(
        error[0].contains("gave up") && error[0].contains("pressure"),
        "{}",
        error[0]
    );
    let times = sim_times(&dir.join("out").join("stats.csv"));
    assert_eq!(
        times.len(),
        2,
        "frames 0 and 1, then the guard gave up: {times:?}"
    );
    assert_clock("gpu", &times, 1.0 / 30.0, 1e-3, 1e-3);
}

#[test]
fn a_sphere_too_fast_for_its_step_is_named_not_run_for_minutes() {
    let dir = sandbox("fast-sphere");
    // Keyframed through the body at 180 m/s: the guard gives up at once, naming the sphere.
    std::fs::write(
        dir.join("fast.toml"),
        "scene = \"bunny\"\nbeads = 2000\nframes = 3\nbackend = \"cpu\"\n\
         [[event]]\nframe = 0\nsphere = { center_m = [-3.0, 0.45, 0.0] }\n\
         [[event]]\nframe = 1\nsphere = { center_m = [3.0, 0.45, 0.0] }\n",
    )
    .expect("replay");
    let r = springbead_in(
        &dir,
        &["replay", "fast.toml", "--no-frames", "--out", "out"],
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("the sphere moves at"), "{}", r.stderr);
    // One that moves past its radius a step (0.36 m at 900 m/s, radius 0.2 m): a warning
    // that it can tunnel, whatever the guard then says.
    let r = springbead_in(
        &dir,
        &[
            "sim",
            "--scene",
            "bunny",
            "--beads",
            "1500",
            "--steps",
            "3",
            "--sphere-push",
            "900",
        ],
    );
    assert_eq!(
        r.stderr.matches("more than its radius").count(),
        1,
        "{}",
        r.stderr
    );
}

#[test]
fn a_step_chosen_for_a_tolerance_needs_no_restore() {
    let dir = sandbox("tolerance");
    let r = springbead_in(
        &dir,
        &[
            "sim",
            "--scene",
            "bunny",
            "--beads",
            "2000",
            "--tolerance",
            "1e-3",
            "--steps",
            "400",
            "--json",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let summary: serde_json::Value = serde_json::from_str(&r.stdout).expect("summary");
    assert_eq!(summary["guard_restores"].as_u64(), Some(0), "{summary}");
    assert_eq!(summary["steps"].as_u64(), Some(400));
}

#[test]
fn render_and_replay_write_one_stats_schema_and_one_frame_numbering() {
    if !gpu_or_skip("render's and replay's stats.csv") {
        return;
    }
    let dir = sandbox("schema");
    let small = ["--width", "32", "--height", "32", "--slices", "4"];
    let mut render = vec![
        "render", "--scene", "bunny", "--beads", "1500", "--frames", "3",
    ];
    render.extend(small);
    render.extend(["--out", "render"]);
    let r = springbead_in(&dir, &render);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let mut replay = vec!["replay", "short.toml"];
    short_replay(&dir);
    replay.extend(small);
    replay.extend(["--out", "replay"]);
    let r = springbead_in(&dir, &replay);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let header = |out: &str| {
        let text = std::fs::read_to_string(dir.join(out).join("stats.csv")).expect("stats");
        text.lines().next().expect("header").to_string()
    };
    assert_eq!(header("render"), header("replay"));
    // Frames 0 to 2 of each: a picture and a row per frame, one number for both.
    for out in ["render", "replay"] {
        let times = sim_times(&dir.join(out).join("stats.csv"));
        assert_eq!(times.len(), 3, "{out}");
        for k in 0..3 {
            assert!(
                dir.join(out).join(format!("frame_{k:05}.png")).exists(),
                "{out} {k}"
            );
        }
    }
}

#[test]
fn a_window_without_a_display_says_how_to_get_one() {
    let dir = sandbox("no-display");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_springbead"));
    cmd.args(["bench", "interactive", "--out", "bench"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET");
    let r = run_in(&dir, cmd);
    assert_eq!(r.code, 2, "{}", r.stderr);
    let error: Vec<&str> = r
        .stderr
        .lines()
        .filter(|l| l.starts_with("springbead:"))
        .collect();
    assert_eq!(error.len(), 1, "{}", r.stderr);
    assert!(
        error[0].contains("Xvfb") && error[0].contains("DISPLAY"),
        "{}",
        error[0]
    );
    assert!(!error[0].contains(".rs:"), "a source path: {}", error[0]);
    assert!(!dir.join("bench").exists());
}

#[test]
fn the_headless_bench_draws_its_frames_without_a_display() {
    let dir = sandbox("headless-bench");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_springbead"));
    cmd.args([
        "bench",
        "interactive",
        "--headless",
        "--adaptive-only",
        "--orbit",
        "0",
        "--frames",
        "4",
        "--beads",
        "500",
        "--width",
        "160",
        "--height",
        "90",
        "--out",
        "bench",
    ])
    .env_remove("DISPLAY")
    .env_remove("WAYLAND_DISPLAY")
    .env_remove("WAYLAND_SOCKET");
    let r = run_in(&dir, cmd);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let csv = std::fs::read_to_string(dir.join("bench/interactive.csv")).expect("csv");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(rows[1].starts_with("0,on,0,4,"), "{csv}");
    let frames = std::fs::read_to_string(dir.join("bench/frames.csv")).expect("frames");
    assert_eq!(frames.lines().count(), 5, "{frames}");
    assert!(dir.join("bench/last_frame.png").exists());
}
