//! The three parsers (scene TOML, replay TOML, OBJ) on random and mutated input: never a
//! panic, never a hang, and an error is one line naming the input. A fixed number of cases
//! from a fixed seed, so a failure is reproducible; every case runs on a worker thread that
//! the test watches with a deadline, and a panic is caught and reported with its input.
//! Also the inputs the parsers must refuse without reading them (a FIFO, a device, a huge
//! file).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use springbead::body::{self, mesh::TriMesh};
use springbead::scene::{Scene, ShapeDesc};
use springbead::session::Replay;

const SCENES: &[&str] = &[
    include_str!("../assets/scenes/bunny.toml"),
    include_str!("../assets/scenes/egg.toml"),
    include_str!("../assets/scenes/chain.toml"),
];
const REPLAYS: &[&str] = &[
    include_str!("../assets/demos/bunny_melt.toml"),
    include_str!("../assets/demos/bunny_poke.toml"),
    include_str!("../assets/demos/egg_drop.toml"),
];
const CUBE_OBJ: &str = "# a cube\no cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\n\
v 1 1 1\nv 0 1 1\nvn 0 0 1\nvt 0.5 0.5\nf 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1/1 2/1 6/1\n\
f 1 6 5\nf 3//1 4//1 8//1\nf 3 8 7\nf 2 3 7\nf 2 7 6\nf 1 5 8 4\n";
const OCTAHEDRON_OBJ: &str = "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n\
f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n";

/// Numbers that break careless code: huge, tiny, negative, not numbers, integer edges.
const NASTY_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e39",
    "-1e39",
    "1e300",
    "1e-45",
    "1e-320",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "NaN",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775808",
    "9999999999999999999999999",
    "65",
    "64",
    "255",
    "256",
    "3.4028236e38",
    "0.5",
    "2",
    "0x10",
    "1_000",
    "1e",
    ".",
    "-",
];

/// Fragments spliced in: TOML syntax, OBJ statements, multi-byte text.
const FRAGMENTS: &[&str] = &[
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    "=",
    "\"",
    "'",
    "'''",
    "\"\"\"",
    ",",
    "#",
    "\n",
    "\r\n",
    "\t",
    "\\",
    "\\u{0}",
    "é",
    "€",
    "𝄞",
    "\u{feff}",
    "\u{0}",
    "[[event]]\nframe = 1\nreset = true\n",
    "[[bodies]]\nmaterial = \"rubber\"\nshape = { kind = \"chain\", beads = 3, spacing_m = 0.1 }\n",
    "[[materials]]\nname = \"x\"\nconnections = 3\nstiffness_n_per_m = 1\ndamping_n_s_per_m = 1\nmass_kg = 1\n",
    "shape = { kind = \"mesh\", path = \"builtin:bunny.obj\", size_m = 1.0 }\n",
    "f 1 2 3\n",
    "f 1 1 1\n",
    "f -1 -2 -3\n",
    "f 0 0 0\n",
    "f 99 100 101\n",
    "f 1/2/3 4/5/6 7/8/9\n",
    "f 1\n",
    "v 1e39 0 0\n",
    "v nan nan nan\n",
    "v 1e-44 1e-44 1e-44\n",
    "v\n",
    "vt\n",
    "vn 1\n",
    "o\n",
    "g a b\n",
    "mtllib x.mtl\n",
    "usemtl m\n",
    "l 1 2\n",
    "p 1\n",
];

/// Input fed to one parser.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Scene,
    Replay,
    Obj,
}

/// A mutated copy of one of `seeds` (or, now and then, random bytes).
fn mutate(rng: &mut ChaCha8Rng, seeds: &[&str]) -> Vec<u8> {
    if rng.random_ratio(1, 40) {
        let len = rng.random_range(0..400);
        return (0..len).map(|_| rng.random()).collect();
    }
    let mut bytes = seeds[rng.random_range(0..seeds.len())].as_bytes().to_vec();
    let mutations = match rng.random_range(0..10) {
        0..5 => 1,
        5..8 => 2,
        _ => rng.random_range(3..=6),
    };
    for _ in 0..mutations {
        let len = bytes.len();
        let at = |rng: &mut ChaCha8Rng| rng.random_range(0..=len);
        // Weighted: numbers most, since they reach the validators past the syntax.
        let op =
            [0, 1, 2, 2, 3, 3, 3, 4, 4, 4, 4, 5, 5, 6, 6, 6, 7, 7, 7, 8][rng.random_range(0..20)];
        match op {
            // Flip a bit, or set a byte.
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                if rng.random() {
                    bytes[i] ^= 1 << rng.random_range(0..8);
                } else {
                    bytes[i] = rng.random();
                }
            }
            // Delete a range.
            1 if len > 0 => {
                let a = rng.random_range(0..len);
                let b = (a + rng.random_range(1..=64)).min(len);
                bytes.drain(a..b);
            }
            // Duplicate a range.
            2 if len > 0 => {
                let a = rng.random_range(0..len);
                let b = (a + rng.random_range(1..=200)).min(len);
                let copy = bytes[a..b].to_vec();
                let i = at(rng);
                bytes.splice(i..i, copy);
            }
            // Splice in a line of any seed, at a line start.
            3 => {
                let other = seeds[rng.random_range(0..seeds.len())];
                let lines: Vec<&str> = other.lines().collect();
                let line = format!("{}\n", lines[rng.random_range(0..lines.len())]);
                let starts: Vec<usize> = std::iter::once(0)
                    .chain(
                        bytes
                            .iter()
                            .enumerate()
                            .filter(|(_, b)| **b == b'\n')
                            .map(|(i, _)| i + 1),
                    )
                    .collect();
                let i = starts[rng.random_range(0..starts.len())];
                bytes.splice(i..i, line.into_bytes());
            }
            // Replace a number with a nasty one.
            4 => {
                let numbers = number_spans(&bytes);
                if !numbers.is_empty() {
                    let (a, b) = numbers[rng.random_range(0..numbers.len())];
                    let n = NASTY_NUMBERS[rng.random_range(0..NASTY_NUMBERS.len())];
                    bytes.splice(a..b, n.bytes());
                }
            }
            // A random number in place of one.
            5 | 6 => {
                let numbers = number_spans(&bytes);
                if !numbers.is_empty() {
                    let (a, b) = numbers[rng.random_range(0..numbers.len())];
                    let v: f64 = match rng.random_range(0..3) {
                        0 => rng.random_range(-10.0..10.0),
                        1 => rng.random_range(-1e6..1e6),
                        _ => 10f64.powi(rng.random_range(-60..60)) * rng.random_range(-1.0..1.0),
                    };
                    let text = if rng.random() {
                        format!("{}", v.round() as i64)
                    } else {
                        format!("{v:e}")
                    };
                    bytes.splice(a..b, text.into_bytes());
                }
            }
            // Insert a fragment.
            7 => {
                let f = FRAGMENTS[rng.random_range(0..FRAGMENTS.len())];
                let i = at(rng);
                bytes.splice(i..i, f.bytes());
            }
            // Swap two lines.
            _ => {
                let text = String::from_utf8_lossy(&bytes).into_owned();
                let mut lines: Vec<&str> = text.split('\n').collect();
                if lines.len() > 1 {
                    let a = rng.random_range(0..lines.len());
                    let b = rng.random_range(0..lines.len());
                    lines.swap(a, b);
                }
                bytes = lines.join("\n").into_bytes();
            }
        }
    }
    bytes
}

/// Byte ranges of the numbers in `bytes` (digits with signs, points and exponents).
fn number_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        // Not the digits of a name (`gravity_m_s2`).
        let in_name = i > 0 && (bytes[i - 1].is_ascii_alphabetic() || bytes[i - 1] == b'_');
        if bytes[i].is_ascii_digit() && !in_name {
            let mut a = i;
            if a > 0 && (bytes[a - 1] == b'-' || bytes[a - 1] == b'+') {
                a -= 1;
            }
            let mut b = i;
            while b < bytes.len()
                && (bytes[b].is_ascii_digit() || matches!(bytes[b], b'.' | b'e' | b'E' | b'_'))
            {
                b += 1;
            }
            out.push((a, b));
            i = b;
        } else {
            i += 1;
        }
    }
    out
}

fn assets() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets"))
}

/// Small enough to build in the loop: few beads, short chains.
fn small(mut scene: Scene) -> Scene {
    scene.beads = scene.beads.min(300);
    for b in &mut scene.bodies {
        if let ShapeDesc::Chain { beads, .. } = &mut b.shape {
            *beads = (*beads).min(300);
        }
    }
    scene
}

/// Runs one case; an error must be one line naming the input (`origin`).
/// Cases that parsed, per kind, and scenes built: the mutations must reach past the syntax.
static PARSED: [AtomicUsize; 3] = [const { AtomicUsize::new(0) }; 3];
static BUILT: AtomicUsize = AtomicUsize::new(0);

fn run_case(kind: Kind, bytes: &[u8], origin: &str, build: bool) -> Result<(), String> {
    let one_line = |e: String| {
        if e.contains('\n') || !e.contains(origin) {
            Err(format!(
                "the error is not one line naming `{origin}`: {e:?}"
            ))
        } else {
            Ok(())
        }
    };
    match kind {
        Kind::Scene => {
            let text = String::from_utf8_lossy(bytes);
            match Scene::from_toml(&text, origin) {
                Ok(scene) => {
                    PARSED[0].fetch_add(1, Relaxed);
                    scene
                        .validate()
                        .map_err(|e| format!("parsed but invalid: {e}"))?;
                    if build {
                        let scene = small(scene);
                        if scene.validate().is_ok() {
                            BUILT.fetch_add(1, Relaxed);
                            if let Err(e) = body::build(&scene) {
                                // A mesh's errors name the mesh file, the others the scene.
                                let e = e.to_string();
                                if e.contains('\n') {
                                    return Err(format!(
                                        "build error of more than one line: {e:?}"
                                    ));
                                }
                            }
                        }
                    }
                    Ok(())
                }
                Err(e) => one_line(e.to_string()),
            }
        }
        Kind::Replay => {
            let text = String::from_utf8_lossy(bytes);
            let demos = assets().join("demos");
            match Replay::from_toml(&text, origin, Some(&demos)) {
                Ok(r) => {
                    PARSED[1].fetch_add(1, Relaxed);
                    if build && let Ok(scene) = r.setup.load_scene(Some(&demos)) {
                        let scene = small(scene);
                        if scene.validate().is_ok() {
                            let _ = body::build(&scene);
                        }
                    }
                    Ok(())
                }
                Err(e) => one_line(e.to_string()),
            }
        }
        Kind::Obj => match TriMesh::from_obj_bytes(bytes, origin) {
            Ok(mut mesh) => {
                PARSED[2].fetch_add(1, Relaxed);
                mesh.check_volume(origin)
                    .map_err(|e| format!("loaded but {e}"))?;
                mesh.fit(1.0, glam::Vec3::ZERO);
                if mesh.vertices.iter().any(|v| !v.is_finite()) {
                    return Err("a fitted vertex is not finite".into());
                }
                let tester = body::mesh::InsideTester::new(&mesh);
                let _ = tester.contains(glam::Vec3::splat(0.01));
                if build {
                    // The placement gives up (bounded) or places exactly the count.
                    BUILT.fetch_add(1, Relaxed);
                    let solids = [body::placement::Solid::Mesh(Box::new((mesh, tester)))];
                    if let Ok(p) = body::placement::fill(&solids, 200, 1)
                        && p.positions.len() != 200
                    {
                        return Err(format!("placed {} beads of 200", p.positions.len()));
                    }
                }
                Ok(())
            }
            Err(e) => one_line(e.to_string()),
        },
    }
}

/// What went wrong in one case.
struct Failure {
    case: usize,
    kind: Kind,
    input: Vec<u8>,
    what: String,
}

fn describe(f: &Failure) -> String {
    let text = String::from_utf8_lossy(&f.input);
    let shown: String = text.chars().take(3000).collect();
    format!(
        "case {} ({:?}): {}\n--- input ({} bytes) ---\n{shown}\n--- end ---",
        f.case,
        f.kind,
        f.what,
        f.input.len()
    )
}

/// Cases per parser (release: about 7 s for all three on one core), and the seed; the
/// environment's `FUZZ_CASES` and `FUZZ_SEED` change them for a longer hunt.
const CASES: usize = 4000;
const SEED: u64 = 19;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
/// One case in this many that parses is also built (few beads).
const BUILD_EVERY: usize = 2;
/// The longest one case may take before it counts as a hang.
const CASE_DEADLINE: Duration = Duration::from_secs(20);

#[test]
fn mutated_scenes_replays_and_meshes_never_panic_or_hang() {
    let (started_tx, started_rx) = mpsc::channel::<(usize, Kind, Vec<u8>)>();
    let (done_tx, done_rx) = mpsc::channel::<Vec<Failure>>();
    let cases = env_or("FUZZ_CASES", CASES);
    let seed = env_or("FUZZ_SEED", SEED);
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut failures = Vec::new();
        let objs = [CUBE_OBJ, OCTAHEDRON_OBJ];
        for case in 0..3 * cases {
            let kind = [Kind::Scene, Kind::Replay, Kind::Obj][case % 3];
            let input = match kind {
                Kind::Scene => mutate(&mut rng, SCENES),
                Kind::Replay => mutate(&mut rng, REPLAYS),
                Kind::Obj => mutate(&mut rng, &objs),
            };
            let _ = started_tx.send((case, kind, input.clone()));
            let origin = format!(
                "fuzz-{case}.{}",
                if kind == Kind::Obj { "obj" } else { "toml" }
            );
            let build = case / 3 % BUILD_EVERY == 0;
            let result = catch_unwind(AssertUnwindSafe(|| run_case(kind, &input, &origin, build)));
            let what = match result {
                Ok(Ok(())) => continue,
                Ok(Err(e)) => e,
                Err(panic) => format!(
                    "PANIC: {}",
                    panic
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default()
                ),
            };
            failures.push(Failure {
                case,
                kind,
                input,
                what,
            });
        }
        let _ = done_tx.send(failures);
    });
    let start = Instant::now();
    let mut current: Option<(usize, Kind, Vec<u8>)> = None;
    loop {
        match started_rx.recv_timeout(CASE_DEADLINE) {
            Ok(c) => current = Some(c),
            // The worker is through: its report follows.
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let (case, kind, input) = current.take().unwrap_or((0, Kind::Scene, Vec::new()));
                panic!(
                    "{}",
                    describe(&Failure {
                        case,
                        kind,
                        input,
                        what: format!("HANG: no result after {CASE_DEADLINE:?}"),
                    })
                );
            }
        }
    }
    let failures = done_rx
        .recv_timeout(CASE_DEADLINE)
        .unwrap_or_else(|_| panic!("the fuzz worker died after {current:?}"));
    let report: Vec<String> = failures.iter().take(5).map(describe).collect();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed; the first:\n{}",
        failures.len(),
        3 * cases,
        report.join("\n\n")
    );
    let parsed = PARSED.each_ref().map(|p| p.load(Relaxed));
    eprintln!(
        "{} cases (seed {seed}) in {:.1} s: parsed {} scenes, {} replays, {} meshes; built {} scenes and meshes",
        3 * cases,
        start.elapsed().as_secs_f64(),
        parsed[0],
        parsed[1],
        parsed[2],
        BUILT.load(Relaxed)
    );
    assert!(
        parsed.iter().all(|&p| p * 20 >= cases),
        "fewer than 1 in 20 mutated inputs parse ({parsed:?} of {cases} each): the mutations no longer reach the validators"
    );
}

/// Runs `f` on a thread; its result, or a failure after `secs` seconds (a hang).
fn within<T: Send + 'static>(secs: u64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(secs)) {
        Ok(v) => v,
        Err(_) => panic!("{what}: no result after {secs} s (it hangs)"),
    }
}

fn tempdir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("springbead-parsers-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[cfg(unix)]
fn mkfifo(path: &Path) {
    let _ = std::fs::remove_file(path);
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("mkfifo runs");
    assert!(status.success(), "mkfifo {}", path.display());
}

#[cfg(unix)]
#[test]
fn a_fifo_as_scene_replay_or_mesh_is_refused_not_waited_on() {
    let dir = tempdir("fifo");
    let fifo = dir.join("input.toml");
    mkfifo(&fifo);
    let f = fifo.clone();
    let err = within(20, "Scene::from_file on a FIFO", move || {
        Scene::from_file(&f)
    })
    .expect_err("a FIFO is no scene")
    .to_string();
    assert!(err.contains("input.toml") && err.contains("FIFO"), "{err}");
    let f = fifo.clone();
    let err = within(20, "Replay::from_file on a FIFO", move || {
        Replay::from_file(&f)
    })
    .expect_err("a FIFO is no replay")
    .to_string();
    assert!(err.contains("input.toml") && err.contains("FIFO"), "{err}");
    let obj = dir.join("mesh.obj");
    mkfifo(&obj);
    let mut scene = springbead::scene::registry::scene("bunny").expect("bunny");
    scene.bodies[0].shape = ShapeDesc::Mesh {
        path: obj.display().to_string(),
        size_m: 1.0,
    };
    let err = within(20, "building a FIFO mesh", move || {
        body::build(&scene).map(|_| ())
    })
    .expect_err("a FIFO is no mesh")
    .to_string();
    assert!(err.contains("mesh.obj") && err.contains("FIFO"), "{err}");
}

/// The binary itself, on a FIFO given to each command that reads a file: one line, exit 2,
/// well before the deadline.
#[cfg(unix)]
#[test]
fn the_binary_refuses_a_fifo_within_a_deadline() {
    let dir = tempdir("fifo-bin");
    let fifo = dir.join("f.toml");
    mkfifo(&fifo);
    let obj = dir.join("f.obj");
    mkfifo(&obj);
    let f = fifo.display().to_string();
    let o = obj.display().to_string();
    for args in [
        vec!["build", "--mesh", o.as_str()],
        vec!["build", "--scene", f.as_str()],
        vec!["replay", f.as_str(), "--no-frames"],
    ] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_springbead"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("springbead runs");
        let deadline = Instant::now() + Duration::from_secs(30);
        let status = loop {
            if let Some(s) = child.try_wait().expect("wait") {
                break Some(s);
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let status = status.unwrap_or_else(|| panic!("springbead {args:?} hangs on a FIFO"));
        let out = child.wait_with_output().expect("output");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(status.code(), Some(2), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(
            lines[0].contains("FIFO") && lines[0].contains("f."),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn an_oversized_scene_file_is_refused_with_the_limit() {
    let dir = tempdir("huge");
    let path = dir.join("huge.toml");
    let limit = springbead::scene::input_file::MAX_TOML_BYTES as usize;
    let mut text = String::from("name = \"huge\"\n");
    let pad = format!("# {}\n", "x".repeat(1000));
    while text.len() <= limit {
        text.push_str(&pad);
    }
    std::fs::write(&path, &text).expect("write");
    let err = Scene::from_file(&path).expect_err("too large").to_string();
    assert!(
        err.contains("huge.toml") && err.contains("over the limit"),
        "{err}"
    );
    let err = Replay::from_file(&path).expect_err("too large").to_string();
    assert!(
        err.contains("huge.toml") && err.contains("over the limit"),
        "{err}"
    );
}
