//! Input files and arguments that once failed late, unclearly or silently: each now gives
//! one line on stderr naming the file, the field and what is allowed (exit code 2), or
//! works. Each case runs the release binary in a sandbox folder with a deadline.

use std::io::Read as _;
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
    /// The child's peak resident memory (VmHWM), bytes, as last seen while it ran (0 where
    /// /proc does not tell).
    peak_rss: u64,
}

/// Runs springbead in `dir` with `args` and `RUST_LOG=warn`, killed (and the test failed)
/// past [`DEADLINE`].
fn springbead_in(dir: &Path, args: &[&str]) -> Run {
    run_logged(dir, args, "warn")
}

/// [`springbead_in`] with `RUST_LOG=rust_log`, watching the child's peak memory.
fn run_logged(dir: &Path, args: &[&str], rust_log: &str) -> Run {
    let mut child = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args(args)
        .current_dir(dir)
        .env("RUST_LOG", rust_log)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("springbead runs");
    // Read on threads, so a chatty child never blocks on a full pipe.
    let drain = |mut pipe: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = pipe.read_to_string(&mut text);
            text
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("stdout")));
    let err = drain(Box::new(child.stderr.take().expect("stderr")));
    let start = Instant::now();
    let mut peak_rss = 0;
    let status = loop {
        // Read before asking whether it ended: the high-water mark only grows.
        peak_rss = peak_rss.max(vm_hwm(child.id()));
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let _ = child.wait();
            panic!("springbead {args:?} still ran after {DEADLINE:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    Run {
        code: status.code().unwrap_or(-1),
        stdout: out.join().expect("stdout"),
        stderr: err.join().expect("stderr"),
        peak_rss,
    }
}

/// The peak resident memory of process `pid` so far, bytes (0 where it is not known).
fn vm_hwm(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// A fresh sandbox folder.
fn sandbox(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("springbead-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("sandbox");
    dir
}

/// A refusal: exit code 2, one line on stderr, naming `file` and each of `words`.
fn assert_refused(r: &Run, file: &str, words: &[&str]) {
    assert_eq!(r.code, 2, "exit code: {}", r.stderr);
    assert_eq!(r.stderr.lines().count(), 1, "one line: {}", r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(r.stderr.contains(file), "names {file}: {}", r.stderr);
    for w in words {
        assert!(r.stderr.contains(w), "says {w:?}: {}", r.stderr);
    }
}

const REPLAY_HEAD: &str = "scene = \"bunny\"\nbeads = 1500\nframes = 2\nbackend = \"cpu\"\n";

/// Writes a replay of [`REPLAY_HEAD`] and `events` into `dir`.
fn replay_file(dir: &Path, name: &str, events: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, format!("{REPLAY_HEAD}{events}")).expect("replay file");
    path.to_str().expect("utf-8").to_string()
}

fn replay(dir: &Path, file: &str) -> Run {
    springbead_in(dir, &["replay", file, "--no-frames", "--out", "out"])
}

#[test]
fn an_event_time_past_the_end_is_reported_on_time_s_with_its_range_in_seconds() {
    let dir = sandbox("time");
    let file = replay_file(
        &dir,
        "late.toml",
        "\n[[event]]\ntime_s = 100\npause = true\n",
    );
    let r = replay(&dir, &file);
    // The replay is 2 frames of the default 1/30 s; 100 s would be frame 3000.
    let frame_time = 1.0f32 / 30.0;
    let frame = (100.0 / frame_time as f64).round();
    let end = (2.0 * frame_time as f64) as f32;
    assert_refused(
        &r,
        "late.toml",
        &[
            "line 6",
            "field `time_s` = 100",
            &format!("allowed: 0 to {end} s"),
            &format!("frame {frame}"),
        ],
    );
    assert!(!r.stderr.contains("field `frame`"), "{}", r.stderr);
    assert!(!dir.join("out").exists());
    // Within the range it plays.
    let file = replay_file(
        &dir,
        "ok.toml",
        "\n[[event]]\ntime_s = 0.05\npause = true\n",
    );
    let r = replay(&dir, &file);
    assert_eq!(r.code, 0, "{}", r.stderr);
}

#[test]
fn two_snapshots_of_one_name_are_refused_before_the_run() {
    let dir = sandbox("twice");
    let file = replay_file(
        &dir,
        "twice.toml",
        "\n[[event]]\nframe = 1\nsnapshot = \"pushed\"\n\n[[event]]\nframe = 2\nsnapshot = \"pushed\"\n",
    );
    let r = replay(&dir, &file);
    assert_refused(
        &r,
        "twice.toml",
        &["field `snapshot`", "\"pushed\"", "line 6", "line 10"],
    );
    assert!(
        !dir.join("out").exists(),
        "refused before anything is written"
    );
}

#[test]
fn a_snapshot_name_is_capped_when_the_replay_is_read() {
    let dir = sandbox("long");
    let limit = springbead::session::replay::MAX_SNAPSHOT_NAME;
    let event = |name: &str| format!("\n[[event]]\nframe = 1\nsnapshot = \"{name}\"\n");
    let file = replay_file(&dir, "long.toml", &event(&"a".repeat(300)));
    let r = replay(&dir, &file);
    assert_refused(
        &r,
        "long.toml",
        &[
            "line 6",
            "field `snapshot`",
            "300",
            &format!("1 to {limit}"),
        ],
    );
    assert!(!dir.join("out").exists(), "refused before the run");
    let file = replay_file(&dir, "over.toml", &event(&"b".repeat(limit + 1)));
    assert_refused(&replay(&dir, &file), "over.toml", &["field `snapshot`"]);
    // The longest allowed name writes its snapshot.
    let name = "c".repeat(limit);
    let file = replay_file(&dir, "longest.toml", &event(&name));
    let r = replay(&dir, &file);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(dir.join(format!("out/snapshot_{name}.json")).exists());
}

/// The egg scene with `extra` inserted after the line starting with `after`.
fn egg_with(dir: &Path, name: &str, after: &str, extra: &str) -> (String, usize) {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/egg.toml"),
    )
    .expect("egg.toml");
    let mut out = String::new();
    let mut line = None;
    for (i, l) in text.lines().enumerate() {
        out.push_str(l);
        out.push('\n');
        if line.is_none() && l.starts_with(after) {
            out.push_str(extra);
            out.push('\n');
            line = Some(i + 2);
        }
    }
    let path = dir.join(name);
    std::fs::write(&path, out).expect("scene file");
    (
        path.to_str().expect("utf-8").to_string(),
        line.expect("anchor line"),
    )
}

#[test]
fn a_rest_density_that_is_no_number_nor_name_says_what_is_allowed() {
    let dir = sandbox("rest");
    let max = springbead::scene::MAX_REST_DENSITY;
    let allowed = format!("0 to {max}");
    for (name, after, extra, field) in [
        (
            "solver.toml",
            "bulk_modulus_pa",
            "rest_density = \"foo\"",
            "solver.rest_density",
        ),
        (
            "material.toml",
            "opacity",
            "liquid_rest_density = \"foo\"",
            "materials[0].liquid_rest_density",
        ),
        (
            "second.toml",
            "color = [0.95",
            "liquid_rest_density = true",
            "materials[1].liquid_rest_density",
        ),
    ] {
        let (file, line) = egg_with(&dir, name, after, extra);
        let r = springbead_in(&dir, &["build", "--scene", &file]);
        assert_refused(
            &r,
            name,
            &[
                &format!("line {line}, column "),
                &format!("field `{field}`"),
                &allowed,
                "\"body\"",
            ],
        );
        assert!(!r.stderr.contains("untagged"), "{}", r.stderr);
    }
    // The same fields of a replay's parameters and events.
    let file = replay_file(&dir, "params.toml", "[params]\nrest_density = \"foo\"\n");
    assert_refused(
        &replay(&dir, &file),
        "params.toml",
        &["line 6, column", "field `params.rest_density`", &allowed],
    );
    let file = replay_file(
        &dir,
        "set.toml",
        "\n[[event]]\nframe = 1\nset = { material = \"white\", liquid_rest_density = \"bdy\" }\n",
    );
    assert_refused(
        &replay(&dir, &file),
        "set.toml",
        &[
            "line 8, column",
            "field `event[0].set.liquid_rest_density`",
            &allowed,
        ],
    );
    // The accepted forms still build: a number and "body".
    for (name, extra) in [
        ("number.toml", "rest_density = 3"),
        ("body.toml", "rest_density = \"body\""),
    ] {
        let (file, _) = egg_with(&dir, name, "bulk_modulus_pa", extra);
        let r = springbead_in(&dir, &["build", "--scene", &file, "--beads", "2000"]);
        assert_eq!(r.code, 0, "{name}: {}", r.stderr);
    }
}

#[test]
fn a_sphere_of_a_few_beads_gets_exactly_its_count() {
    let dir = sandbox("few");
    let scene = |beads: u32, seed: u64| {
        format!(
            "name = \"few\"\nbeads = {beads}\nseed = {seed}\n\n[[materials]]\nname = \"m\"\n\
             connections = 4\nstiffness_n_per_m = 200.0\ndamping_n_s_per_m = 0.4\nmass_kg = 0.01\n\n\
             [[bodies]]\nmaterial = \"m\"\ncenter_m = [0.0, 0.5, 0.0]\n\
             shape = {{ kind = \"sphere\", radius_m = 0.13 }}\n"
        )
    };
    // Seeds 5, 7 and 8 once failed at one bead, and every seed at some counts up to 40.
    for seed in [1, 5, 7, 8] {
        for beads in 1..=40 {
            let path = dir.join(format!("few-{seed}-{beads}.toml"));
            std::fs::write(&path, scene(beads, seed)).expect("scene");
            let r = springbead_in(
                &dir,
                &["build", "--scene", path.to_str().expect("utf-8"), "--json"],
            );
            assert_eq!(r.code, 0, "{beads} beads, seed {seed}: {}", r.stderr);
            let report: serde_json::Value = serde_json::from_str(&r.stdout).expect("json");
            assert_eq!(report["beads"], beads, "seed {seed}: {}", r.stdout);
        }
    }
}

/// A scene filling the mesh `obj` (in the scene's folder).
fn mesh_scene(dir: &Path, obj: &str) -> String {
    let path = dir.join(format!("{obj}.toml"));
    std::fs::write(
        &path,
        format!(
            "name = \"mesh\"\nbeads = 2000\n\n[[materials]]\nname = \"m\"\nconnections = 4\n\
             stiffness_n_per_m = 200.0\ndamping_n_s_per_m = 0.4\nmass_kg = 0.01\n\n\
             [[bodies]]\nmaterial = \"m\"\nshape = {{ kind = \"mesh\", path = \"{obj}\", size_m = 0.5 }}\n"
        ),
    )
    .expect("scene");
    path.to_str().expect("utf-8").to_string()
}

/// The closed cube [-1, 1]^3, each face an `n` x `n` grid of quads made two triangles each
/// (the vertices along the cube's edges repeated per face, as exporters write them).
fn cube_obj(n: usize) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let mut base = 1;
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = [0.0f32; 3];
                    p[axis] = sign;
                    p[(axis + 1) % 3] = -1.0 + 2.0 * i as f32 / n as f32;
                    p[(axis + 2) % 3] = -1.0 + 2.0 * j as f32 / n as f32;
                    let _ = writeln!(s, "v {:.6} {:.6} {:.6}", p[0], p[1], p[2]);
                }
            }
            for i in 0..n {
                for j in 0..n {
                    let v00 = base + i * (n + 1) + j;
                    let (v10, v01) = (v00 + n + 1, v00 + 1);
                    let v11 = v10 + 1;
                    let _ = if sign > 0.0 {
                        writeln!(s, "f {v00} {v10} {v11}\nf {v00} {v11} {v01}")
                    } else {
                        writeln!(s, "f {v00} {v11} {v10}\nf {v00} {v01} {v11}")
                    };
                }
            }
            base += (n + 1) * (n + 1);
        }
    }
    s
}

/// A large mesh file is refused by the count of triangles its faces make before the OBJ
/// loader builds them, so the memory stays near the file's size; before, a file of faces
/// of many corners (each a fan of triangles, two bytes a triangle) took some fifteen times
/// its size before it was refused. A closed mesh within the allowance still builds, within
/// a few times its size.
#[cfg(target_os = "linux")]
#[test]
fn a_large_obj_is_refused_or_loaded_within_a_few_times_its_size() {
    let dir = sandbox("obj");
    // Polygons of 200 corners over nine vertices: about 40 MB making 20 million triangles.
    let mut fan = String::from(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nv 0.5 0.5 2\n",
    );
    let face: String = std::iter::once("f".to_string())
        .chain((0..200).map(|k| (k % 9 + 1).to_string()))
        .collect::<Vec<_>>()
        .join(" ")
        + "\n";
    while fan.len() < 40 << 20 {
        fan.push_str(&face);
    }
    std::fs::write(dir.join("fan.obj"), &fan).expect("obj");
    let size = fan.len() as u64;
    drop(fan);
    let r = run_logged(
        &dir,
        &["build", "--scene", &mesh_scene(&dir, "fan.obj")],
        "warn",
    );
    assert_refused(&r, "fan.obj", &["triangles", "allowed: up to"]);
    assert!(r.peak_rss > 0, "no VmHWM in /proc");
    assert!(
        r.peak_rss < size * 5 / 2,
        "peak {} MB for a file of {} MB",
        r.peak_rss >> 20,
        size >> 20
    );
    let _ = std::fs::remove_file(dir.join("fan.obj"));

    // A closed cube of 480 000 triangles (about 17 MB) builds.
    let cube = cube_obj(200);
    std::fs::write(dir.join("cube.obj"), &cube).expect("obj");
    let size = cube.len() as u64;
    drop(cube);
    let r = run_logged(
        &dir,
        &["build", "--scene", &mesh_scene(&dir, "cube.obj")],
        "warn",
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.starts_with("2000 beads"), "{}", r.stdout);
    assert!(
        r.peak_rss < size * 8,
        "peak {} MB for a file of {} MB",
        r.peak_rss >> 20,
        size >> 20
    );
    let _ = std::fs::remove_file(dir.join("cube.obj"));
}

/// A build of many beads logs each phase as it ends, before the report; a small one stays
/// quiet at the same log level.
#[cfg(unix)]
#[test]
fn a_large_build_reports_its_phases_as_it_goes() {
    let dir = sandbox("progress");
    let merged = |beads: &str| {
        // stdout and stderr in one pipe, so the order of the phase lines and the report shows.
        let cmd = format!(
            "exec '{}' build --scene bunny --beads {beads} 2>&1",
            env!("CARGO_BIN_EXE_springbead")
        );
        let out = Command::new("sh")
            .args(["-c", &cmd])
            .current_dir(&dir)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .output()
            .expect("sh runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stdout)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let text = merged("400000");
    let lines: Vec<&str> = text.lines().collect();
    let report = lines
        .iter()
        .position(|l| l.starts_with("400000 beads,"))
        .unwrap_or_else(|| panic!("no report: {text}"));
    for phase in [
        "placement, try 1:",
        "placed 400000 beads",
        "walked",
        "linked",
    ] {
        let at = lines
            .iter()
            .position(|l| l.contains(phase))
            .unwrap_or_else(|| panic!("no {phase:?} line: {text}"));
        assert!(at < report, "{phase:?} after the report: {text}");
        assert!(lines[at].contains(" s"), "a time: {}", lines[at]);
    }
    let text = merged("2000");
    assert!(
        !text.contains("placed 2000 beads") && !text.contains("placement, try"),
        "{text}"
    );
}
