//! Replays: determinism, the GPU against the CPU, record then replay, the shipped demos and
//! bad replay files.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::Vec3A;
use springbead::session::{CutWhat, Event, ParamSet, Replay, Session, Setup};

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

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("springbead-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn demo(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/demos")
        .join(format!("{name}.toml"))
}

/// A short replay with every kind of event that changes the simulation.
const SHORT: &str = r#"
scene = "bunny"
beads = 2500
frame_time_s = 0.02
frames = 12

[params]
pressure_n_m = 0.003

[[event]]
frame = 0
sphere = { center_m = [0.0, 1.2, 0.0], radius_m = 0.2 }

[[event]]
frame = 8
sphere = { center_m = [0.0, 0.75, 0.0] }
set = { strain_threshold = 0.2 }

[[event]]
time_s = 0.18
cut = "sphere"
melt = 0.5

[[event]]
frame = 10
snapshot = "late"
"#;

/// The columns of stats.csv that come from the simulation (all but the wall-clock ones).
fn sim_columns(stats: &str) -> Vec<String> {
    let mut lines = stats.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !header[i].starts_with("ms_"))
        .collect();
    assert!(keep.len() >= 12, "{header:?}");
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| v[i]).collect::<Vec<_>>().join(",")
        })
        .collect()
}

fn play(file: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "replay",
        file.to_str().expect("path"),
        "--no-frames",
        "--json",
        "--out",
        out.to_str().expect("path"),
    ];
    args.extend_from_slice(extra);
    let (code, stdout, err) = springbead(&args);
    assert_eq!(code, 0, "{err}");
    stdout
}

#[test]
fn a_replay_run_twice_on_the_cpu_is_identical() {
    let dir = temp_dir("twice");
    let file = dir.join("short.toml");
    std::fs::write(&file, SHORT).expect("write");
    let (a, b) = (dir.join("a"), dir.join("b"));
    play(&file, &a, &[]);
    play(&file, &b, &[]);
    let stats = |d: &Path| std::fs::read_to_string(d.join("stats.csv")).expect("stats.csv");
    let (sa, sb) = (sim_columns(&stats(&a)), sim_columns(&stats(&b)));
    // Frames 0 (the body as built) to 11: a row each.
    assert_eq!(sa.len(), 13);
    assert_eq!(sa, sb, "simulation columns differ between two runs");
    let state = |d: &Path| std::fs::read(d.join("state.bin")).expect("state.bin");
    assert_eq!(state(&a), state(&b), "final states differ");
    // The events did something: the sphere cut springs, and the snapshot was written.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).expect("summary"))
            .expect("json");
    assert!(
        summary["springs_cut"].as_u64().expect("cut") > 0,
        "{summary}"
    );
    assert!(a.join("snapshot_late.json").exists());
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["a", "b", "short.toml"],
        "a working folder was left beside them"
    );
}

/// A replay whose last event is at frame = frames: a snapshot of the final state.
const END_SNAPSHOT: &str = r#"
scene = "bunny"
beads = 1500
frame_time_s = 0.02
frames = 4

[[event]]
frame = 0
sphere = { center_m = [0.0, 1.2, 0.0], radius_m = 0.2 }

[[event]]
frame = 1
snapshot = "early"

[[event]]
frame = 4
snapshot = "end"
"#;

#[test]
fn a_snapshot_at_the_last_frame_is_written_with_the_final_state() {
    let dir = temp_dir("end-snapshot");
    let file = dir.join("end.toml");
    std::fs::write(&file, END_SNAPSHOT).expect("write");
    let out = dir.join("out");
    play(&file, &out, &[]);
    let json = |name: &str| -> serde_json::Value {
        let path = out.join(name);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).expect("json")
    };
    let (end, early, summary) = (
        json("snapshot_end.json"),
        json("snapshot_early.json"),
        json("summary.json"),
    );
    for key in [
        "steps",
        "sim_time_s",
        "centroid",
        "kinetic_energy",
        "springs_alive",
    ] {
        assert_eq!(
            end[key], summary[key],
            "{key}: the end snapshot is not the final state"
        );
    }
    // The earlier snapshot, at frame 1, is the state after one frame's steps (frame k is
    // the state after k frames, events at k come before frame k's steps).
    let steps = summary["steps"].as_u64().expect("steps");
    assert!(steps > 0 && steps % 4 == 0, "{summary}");
    assert_eq!(early["steps"].as_u64(), Some(steps / 4), "{early}");

    // With pictures: snapshot_end.png is the last frame's picture.
    if let Err(e) = springbead::sim::gpu::GpuContext::new() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter: {e}"
        );
        eprintln!("\n*** SKIPPED: no GPU adapter ({e}); the snapshot's picture NOT tested ***\n");
        return;
    }
    let pictures = dir.join("pictures");
    let (code, _, err) = springbead(&[
        "replay",
        file.to_str().expect("path"),
        "--json",
        "--width",
        "96",
        "--height",
        "64",
        "--slices",
        "16",
        "--every",
        "2",
        "--out",
        pictures.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    let png = |name: &str| {
        image::open(pictures.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .to_rgba8()
    };
    assert!(
        png("snapshot_end.png") == png("frame_00004.png"),
        "snapshot_end.png differs from the last frame's picture"
    );
    assert!(pictures.join("snapshot_early.png").exists());
}

#[test]
fn a_replay_on_the_gpu_matches_the_cpu() {
    if let Err(e) = springbead::sim::gpu::GpuContext::new() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter: {e}"
        );
        eprintln!("\n*** SKIPPED: no GPU adapter ({e}); replay parity NOT tested ***\n");
        return;
    }
    let dir = temp_dir("gpu");
    let file = dir.join("short.toml");
    std::fs::write(&file, SHORT).expect("write");
    play(&file, &dir.join("cpu"), &["--backend", "cpu"]);
    let out = play(&file, &dir.join("gpu"), &["--backend", "gpu"]);
    assert!(out.contains("\"backend\":\"gpu\""), "{out}");
    let floats = |d: &str| -> Vec<f32> {
        let bytes = std::fs::read(dir.join(d).join("state.bin")).expect("state.bin");
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let (c, g) = (floats("cpu"), floats("gpu"));
    assert_eq!(c.len(), g.len());
    // Positions come first (4 floats per bead); the tolerance is the GPU issue's: 1e-5 of the
    // body size (about 1 m).
    let beads = 2500;
    let worst = (0..beads * 4)
        .map(|i| (c[i] - g[i]).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "GPU and CPU positions differ by {worst} m");
}

/// Plays `frames` frames of a session.
fn run(s: &mut Session, frames: u64) {
    for _ in 0..frames {
        s.step_frame().expect("frame");
    }
}

#[test]
fn a_recording_replays_the_run_it_came_from() {
    let setup = Setup {
        beads: Some(2500),
        frame_time_s: 0.02,
        ..Setup::for_scene("bunny")
    };
    let mut live = Session::new(&setup, None, None).expect("session");
    live.start_recording().expect("recording starts");
    // Synthetic input: the sphere dragged into the body, a parameter changed, the C key.
    let start = live
        .sim
        .params
        .sphere
        .expect("the bunny has a sphere")
        .center_m;
    for f in 0..14u64 {
        let target = start + Vec3A::new(-0.05, -0.06, 0.0) * f as f32;
        live.steer_sphere(target);
        if f == 5 {
            live.input(Event {
                set: Some(ParamSet {
                    strain_threshold: Some(0.25),
                    ..Default::default()
                }),
                ..Default::default()
            });
        }
        if f == 9 {
            live.input(Event {
                cut: Some(CutWhat::Sphere),
                ..Default::default()
            });
        }
        run(&mut live, 1);
    }
    let rec = live.recorded().expect("recording");
    assert!(rec.events.iter().filter(|e| e.sphere.is_some()).count() >= 10);
    let text = rec.to_toml().expect("toml");
    let back = Replay::from_toml(&text, "recording.toml", None).expect("the recording parses");
    assert_eq!(back.frames, 14);
    let mut replayed = Session::for_replay(&back, None).expect("session");
    run(&mut replayed, back.frames);
    assert!(live.sim.springs_cut > 0, "the input cut nothing");
    assert_eq!(replayed.sim.springs_cut, live.sim.springs_cut);
    assert_eq!(
        replayed.state_bytes(),
        live.state_bytes(),
        "the replayed state differs from the recorded run"
    );
    // Saving is atomic and the file reads back.
    let dir = temp_dir("record");
    let path = dir.join("take.toml");
    rec.save(&path).expect("save");
    assert!(Replay::from_file(&path).is_ok());
    let names: Vec<_> = std::fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names, ["take.toml"], "a temporary file was left beside it");
}

/// A shipped demo at a small size.
fn small_demo(name: &str, beads: u32) -> (Session, Replay) {
    let mut r = Replay::from_file(&demo(name)).expect("the demo parses");
    r.setup.beads = Some(beads);
    (Session::for_replay(&r, None).expect("session"), r)
}

#[test]
fn demo_bunny_poke_tears_springs() {
    let (mut s, r) = small_demo("bunny_poke", 3000);
    let alive = s.sim.table().alive();
    run(&mut s, r.frames);
    assert!(s.sim.finite());
    assert!(
        s.sim.springs_cut >= 10,
        "the sphere cut only {} springs",
        s.sim.springs_cut
    );
    assert_eq!(
        s.sim.table().alive() as u64 + s.sim.springs_cut,
        alive as u64
    );
}

#[test]
fn demo_bunny_melt_flows_out() {
    let (mut s, r) = small_demo("bunny_melt", 3000);
    let alive = s.sim.table().alive();
    let y0 = s.sim.centroid()[1];
    run(&mut s, r.frames);
    assert!(s.sim.finite());
    let left = s.sim.table().alive();
    assert!(
        left * 2 < alive,
        "most springs should be cut: {left} of {alive} alive"
    );
    let y1 = s.sim.centroid()[1];
    assert!(
        y1 < y0 - 0.1,
        "the body should sink: centroid {y0} -> {y1} m"
    );
}

/// Per material: lowest y and the RMS horizontal distance from the material's centre.
fn spread(s: &Session, material: u8) -> (f32, f32) {
    let beads: Vec<Vec3A> = (0..s.sim.beads())
        .filter(|&i| s.sim.material[i] == material)
        .map(|i| s.sim.state.pos[i])
        .collect();
    let c = beads.iter().fold(Vec3A::ZERO, |a, p| a + *p) / beads.len() as f32;
    let low = beads.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let rms = (beads
        .iter()
        .map(|p| (p.x - c.x).powi(2) + (p.z - c.z).powi(2))
        .sum::<f32>()
        / beads.len() as f32)
        .sqrt();
    (low, rms)
}

#[test]
fn demo_egg_drop_lands_and_the_white_spreads() {
    let beads = std::env::var("EGG_BEADS").map_or(3000, |v| v.parse().expect("n"));
    let (mut s, r) = small_demo("egg_drop", beads);
    let white = s.scene.material_index("white").expect("white") as u8;
    let yolk = s.scene.material_index("yolk").expect("yolk") as u8;
    let (_, white0) = spread(&s, white);
    run(&mut s, r.frames);
    assert!(s.sim.finite());
    let floor = s.sim.params.floor.expect("floor").height_m;
    let (white_low, white1) = spread(&s, white);
    let (yolk_low, _) = spread(&s, yolk);
    let mean_y = |m: u8| {
        let ys: Vec<f32> = (0..s.sim.beads())
            .filter(|&i| s.sim.material[i] == m)
            .map(|i| s.sim.state.pos[i].y)
            .collect();
        ys.iter().sum::<f32>() / ys.len() as f32
    };
    assert!(
        white_low < floor + 0.05,
        "the white should lie on the floor"
    );
    // Since #21 the white tears and flows out as a liquid from under the yolk, which may
    // touch the floor where the white has run thin: the yolk lies on the white, not above
    // the floor everywhere (tests/liquid.rs checks the white and yolk as liquid and solid).
    assert!(
        mean_y(yolk) > mean_y(white),
        "the yolk should lie on the white: mean heights {} and {} m (lowest yolk bead {yolk_low} m)",
        mean_y(yolk),
        mean_y(white)
    );
    assert!(
        white1 > white0 * 1.2,
        "the white should spread: RMS radius {white0} -> {white1} m"
    );
    // At rest: nine beads in ten all but still. (A few white beads whose four springs were
    // all cut are a gas that the pressure keeps stirring; the paper's white loses beads too.)
    let mut speeds: Vec<f32> = s.sim.state.vel.iter().map(|v| v.length()).collect();
    speeds.sort_by(f32::total_cmp);
    let p90 = speeds[speeds.len() * 9 / 10];
    eprintln!(
        "egg_drop: white RMS radius {white0:.3} -> {white1:.3} m, lowest yolk bead {yolk_low:.3} m, 90th-percentile speed {p90:.4} m/s"
    );
    assert!(
        p90 < 0.05,
        "the egg should be at rest: 90th-percentile speed {p90} m/s"
    );
}

#[test]
fn bad_replay_files_name_file_line_and_field() {
    let dir = temp_dir("bad");
    let cases = [
        (
            "unknown_event.toml",
            "scene = \"bunny\"\nframes = 5\n\n[[event]]\nframe = 1\nexplode = true\n",
            "line 6",
            "explode",
        ),
        (
            "backwards.toml",
            "scene = \"bunny\"\nframes = 5\n[[event]]\nframe = 3\nmelt = 1.0\n[[event]]\nframe = 2\nmelt = 0.5\n",
            "line 6",
            "backwards",
        ),
        (
            "unknown_scene.toml",
            "scene = \"teapot\"\nframes = 5\n",
            "line 1",
            "scene",
        ),
        (
            "missing.toml",
            "scene = \"bunny\"\n[[event]]\nframe = 1\nmelt = 1.0\n",
            "line 1",
            "frames",
        ),
        (
            "range.toml",
            "scene = \"bunny\"\nframes = 5\n[[event]]\nframe = 1\nset = { stiffness_n_per_m = -3.0 }\n",
            "line 3",
            "stiffness_n_per_m",
        ),
        (
            "no_time.toml",
            "scene = \"bunny\"\nframes = 5\n[[event]]\nmelt = 1.0\n",
            "line 3",
            "frame",
        ),
    ];
    for (name, text, line, field) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let (code, out, err) = springbead(&["replay", path.to_str().expect("path"), "--no-frames"]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(out.is_empty(), "{name}: {out}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
        assert!(err.contains(name), "{name}: names the file: {err}");
        assert!(err.contains(line), "{name}: names {line}: {err}");
        assert!(err.contains(field), "{name}: names `{field}`: {err}");
    }
    // A scene file given as a replay is named as one, with what to do instead.
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bunny.toml");
    let (code, _, err) = springbead(&["replay", scene.to_str().expect("path"), "--no-frames"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("is a scene file") && err.contains("--scene"),
        "{err}"
    );
    assert!(!err.contains("unknown field"), "{err}");
}

#[test]
fn export_writes_the_surfaces_of_a_replays_frames() {
    let dir = temp_dir("export");
    let file = dir.join("short.toml");
    std::fs::write(&file, SHORT).expect("write");
    let out = dir.join("meshes");
    let (code, _, err) = springbead(&[
        "export",
        "--replay",
        file.to_str().expect("path"),
        "--frames",
        "2..3",
        "--format",
        "obj",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    for f in [2, 3] {
        let path = out.join(format!("frame_{f:05}_rubber.obj"));
        let (models, _) = tobj::load_obj(&path, &tobj::LoadOptions::default()).expect("OBJ loads");
        assert!(models[0].mesh.indices.len() > 300, "{}", path.display());
    }
    assert!(!out.join("frame_00001_rubber.obj").exists());
    let (code, _, err) = springbead(&[
        "export",
        "--replay",
        file.to_str().expect("path"),
        "--frames",
        "2..30",
        "--format",
        "obj",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--frames") && err.contains("0 to 12"), "{err}");
}

#[test]
fn a_gpu_replay_past_the_stability_bound_is_caught_by_the_guard() {
    if springbead::sim::gpu::GpuContext::new().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter"
        );
        eprintln!("\n*** SKIPPED: no GPU adapter; the GPU blow-up guard is NOT tested ***\n");
        return;
    }
    // Explicit Euler at 10x its bound (about 0.8 ms here): unguarded, every spring tears
    // and the beads fly off at a kilometre per second.
    let text = "scene = \"bunny\"\nbeads = 2000\nframes = 40\n[params]\ndt_s = 0.008\n";
    let dir = temp_dir("blowup");
    let file = dir.join("fast.toml");
    std::fs::write(&file, text).expect("write");
    let out = play(&file, &dir.join("out"), &["--backend", "gpu"]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(v["guard_restores"].as_u64().expect("restores") >= 1, "{v}");
    assert!(v["dt"].as_f64().expect("dt") < 0.008, "{v}");
    assert!(v["max_speed"].as_f64().expect("speed") < 20.0, "{v}");
    assert!(v["finite"].as_bool().expect("finite"), "{v}");
}

#[test]
fn camera_keyframes_interpolate_and_pause_holds_the_simulation() {
    let text = r#"
scene = "bunny"
beads = 1000
frame_time_s = 0.01
frames = 20

[[event]]
frame = 0
camera = { yaw_deg = 0.0, distance_m = 2.0 }

[[event]]
frame = 10
camera = { yaw_deg = 100.0 }
pause = true

[[event]]
frame = 14
resume = true
"#;
    let r = Replay::from_toml(text, "camera.toml", None).expect("parses");
    let mut s = Session::for_replay(&r, None).expect("session");
    let mut steps = Vec::new();
    let mut yaw = Vec::new();
    for _ in 0..r.frames {
        s.begin_frame().expect("begin");
        yaw.push(s.camera.yaw_deg);
        s.step_frame().expect("frame");
        steps.push(s.sim.steps);
    }
    assert_eq!(yaw[0], 0.0);
    assert!((yaw[5] - 50.0).abs() < 1e-4, "yaw at frame 5: {}", yaw[5]);
    assert_eq!(yaw[15], 100.0);
    assert_eq!(
        s.camera.distance_m, 2.0,
        "absent fields keep the previous keyframe's"
    );
    let per_frame = steps[0];
    assert!(per_frame > 0);
    // Frames 10 to 13 are paused: the simulation holds while frames go on.
    assert_eq!(steps[9], 10 * per_frame);
    assert_eq!(steps[13], steps[9], "paused frames stepped");
    assert_eq!(steps[14], steps[9] + per_frame);
}

/// One frame numbering (doc/formats.md, "Frames and stats.csv"): a replay's picture k, its
/// stats.csv row k, a snapshot at frame k and `export --replay`'s frame k are one state, the
/// state after k frames.
#[test]
fn picture_row_snapshot_and_export_frame_k_are_one_state() {
    let dir = temp_dir("numbering");
    // The same events up to frame 3; the long one's sphere goes on moving after it.
    let short_text = "scene = \"bunny\"\nbeads = 1500\nbackend = \"cpu\"\n\
         [[event]]\nframe = 0\nsphere = { center_m = [0.45, 0.45, 0.0], radius_m = 0.2 }\n\
         [[event]]\nframe = 3\nsnapshot = \"k\"\n\
         sphere = { center_m = [0.3, 0.45, 0.0], radius_m = 0.2 }\n";
    let (long, short) = (dir.join("long.toml"), dir.join("short.toml"));
    std::fs::write(&short, format!("frames = 3\n{short_text}")).expect("short");
    std::fs::write(
        &long,
        format!(
            "frames = 6\n{short_text}[[event]]\nframe = 6\n\
             sphere = {{ center_m = [0.2, 0.45, 0.0], radius_m = 0.2 }}\n"
        ),
    )
    .expect("long");
    let k = 3;
    // Row k and the snapshot at k, and the state after k frames (the short replay's end).
    play(&long, &dir.join("long"), &[]);
    play(&short, &dir.join("short"), &[]);
    let json = |p: PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(&p).expect("json")).expect("parse")
    };
    let snapshot = json(dir.join("long/snapshot_k.json"));
    let after_k = json(dir.join("short/summary.json"));
    let stats = std::fs::read_to_string(dir.join("long/stats.csv")).expect("stats");
    let header: Vec<&str> = stats.lines().next().expect("header").split(',').collect();
    let row: Vec<&str> = stats
        .lines()
        .nth(k + 1)
        .expect("row k")
        .split(',')
        .collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).expect(name)];
    assert_eq!(col("frame"), k.to_string());
    for (key, want) in [("steps", &snapshot), ("steps", &after_k)] {
        assert_eq!(
            col(key).parse::<u64>().ok(),
            want[key].as_u64(),
            "row {k} against {want}"
        );
    }
    for key in ["steps", "sim_time_s", "centroid", "kinetic_energy"] {
        assert_eq!(
            snapshot[key], after_k[key],
            "{key}: the snapshot at frame {k}"
        );
    }
    let t: f64 = col("sim_time_s").parse().expect("time");
    assert!((t - k as f64 / 30.0).abs() < 1e-3, "frame {k} at {t} s");
    // Export's frame k: the same meshes as the state after k frames.
    let meshes = |replay: &Path, out: &str| {
        let out = dir.join(out);
        let (code, _, err) = springbead(&[
            "export",
            "--replay",
            replay.to_str().expect("path"),
            "--frames",
            "3..3",
            "--format",
            "obj",
            "--out",
            out.to_str().expect("path"),
        ]);
        assert_eq!(code, 0, "{err}");
        std::fs::read(out.join("frame_00003_rubber.obj")).expect("frame 3's mesh")
    };
    assert!(meshes(&long, "mesh-long") == meshes(&short, "mesh-short"));
    // With pictures: picture k is the snapshot's picture.
    if let Err(e) = springbead::sim::gpu::GpuContext::new() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have a GPU adapter: {e}"
        );
        eprintln!("\n*** SKIPPED: no GPU adapter ({e}); picture k NOT tested ***\n");
        return;
    }
    let pictures = dir.join("pictures");
    let (code, _, err) = springbead(&[
        "replay",
        long.to_str().expect("path"),
        "--width",
        "48",
        "--height",
        "32",
        "--slices",
        "8",
        "--out",
        pictures.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    let png = |name: &str| {
        image::open(pictures.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .to_rgba8()
    };
    assert!(png("snapshot_k.png") == png("frame_00003.png"));
    assert!(
        png("frame_00003.png") != png("frame_00006.png"),
        "the frames moved"
    );
}
