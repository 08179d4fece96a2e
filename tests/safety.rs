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
    let mut child = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args(args)
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("springbead runs");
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
        assert_eq!(listed, ["state.bin", "stats.csv", "summary.json"], "{out}");
        let rows = std::fs::read_to_string(dir.join(out).join("stats.csv")).expect("stats");
        assert_eq!(rows.lines().count(), 3, "{out}: a header and two frames");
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
