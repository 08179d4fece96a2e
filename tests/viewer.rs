//! The viewer without a person: the panel through egui_kittest, the mouse through winit
//! events fed to the controls, and (under Xvfb) the real window's screenshot.

use std::process::{Command, Stdio};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use glam::Vec3A;
use springbead::session::{MAX_SPHERE_SPEED, Session, Setup};
use springbead::viewer::{Action, Viewer, panel::panel};
use winit::event::{DeviceId, ElementState, MouseButton, WindowEvent};
use winit::keyboard::Key;

fn viewer(beads: u32) -> Viewer {
    let setup = Setup {
        beads: Some(beads),
        ..Setup::for_scene("bunny")
    };
    let mut v = Viewer::new(Session::new(&setup, None, None).expect("session"));
    // One whole simulated frame per tick on the test's thread, so the tests count frames,
    // not wall-clock time (live, the simulation runs on its own thread).
    v.whole_frames = true;
    v
}

fn harness(v: Viewer) -> Harness<'static, Viewer> {
    Harness::builder()
        .with_size([420.0, 1600.0])
        .build_ui_state(
            |ui, v: &mut Viewer| {
                panel(ui, v);
            },
            v,
        )
}

fn tick(h: &mut Harness<'_, Viewer>, n: usize) {
    for _ in 0..n {
        h.state_mut().tick().expect("tick");
        h.run();
    }
}

/// The frame and the step count a viewer is at.
fn at(v: &Viewer) -> (u64, u64) {
    let s = v.session();
    (s.frame, s.sim.steps)
}

/// The steps `frames` whole frames take: frame k ends at the step nearest k frame times.
fn steps_of(v: &Viewer, frames: u64) -> u64 {
    let s = v.session();
    let (frame_s, dt) = (
        f64::from(s.setup.frame_time_s),
        f64::from(s.sim.params.dt_s),
    );
    (frames as f64 * frame_s / dt).round() as u64
}

#[test]
fn in_whole_frame_mode_every_tick_is_one_whole_frame() {
    let mut h = harness(viewer(1500));
    let steps: Vec<u64> = (0..=4).map(|k| steps_of(h.state(), k)).collect();
    for k in 1..=3 {
        tick(&mut h, 1);
        assert!(
            !h.state().session().frame_open(),
            "tick {k} left a frame open"
        );
        assert_eq!(at(h.state()), (k, steps[k as usize]), "after tick {k}");
    }
    // Held: a tick does nothing, a step once does one whole frame.
    h.state_mut().act(Action::TogglePause);
    tick(&mut h, 2);
    assert_eq!(at(h.state()), (3, steps[3]));
    h.state_mut().act(Action::Step);
    tick(&mut h, 2);
    assert_eq!(at(h.state()), (4, steps[4]));
}

#[test]
fn the_pause_button_stops_the_steps() {
    let mut h = harness(viewer(1500));
    let steps: Vec<u64> = (0..=3).map(|k| steps_of(h.state(), k)).collect();
    tick(&mut h, 2);
    assert_eq!(
        at(h.state()),
        (2, steps[2]),
        "the viewer steps when not paused"
    );
    h.get_by_label("Pause").click();
    h.run();
    assert!(h.state().held);
    tick(&mut h, 3);
    assert_eq!(at(h.state()), (2, steps[2]), "paused, yet it stepped");
    h.get_by_label("Resume").click();
    h.run();
    assert!(!h.state().held);
    tick(&mut h, 1);
    assert_eq!(at(h.state()), (3, steps[3]));
}

#[test]
fn the_strain_threshold_slider_reaches_the_solver() {
    let mut h = harness(viewer(1500));
    tick(&mut h, 1);
    let old = h.state().session().sim.params.materials[0].strain_threshold;
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "strain threshold")
        .set_value_accesskit(0.123);
    h.run();
    tick(&mut h, 1);
    assert_eq!(h.state().session().frame, 2);
    let now = h.state().session().sim.params.materials[0].strain_threshold;
    assert!(
        (now - 0.123).abs() < 1e-6,
        "the solver's strain threshold is {now} (was {old}), not the slider's 0.123"
    );
}

#[test]
fn the_reset_button_restores_the_initial_state() {
    let mut fresh = viewer(1500);
    fresh.tick().expect("tick");
    let mut h = harness(viewer(1500));
    tick(&mut h, 4);
    assert_eq!(h.state().session().frame, 4);
    assert!(h.state().session().state_bytes() != fresh.session().state_bytes());
    h.get_by_label("Reset").click();
    h.run();
    tick(&mut h, 1);
    // Reset, then one frame: the same state as one frame of a fresh start.
    let guard = h.state().session();
    let s = &guard.sim;
    assert_eq!(guard.frame, 5, "the reset keeps the frame count");
    assert_eq!(s.steps, fresh.session().sim.steps);
    assert_eq!(s.steps, steps_of(&fresh, 1));
    // (`assert!`, not `assert_eq!`: a failure would print the whole state twice.)
    assert!(
        guard.state_bytes() == fresh.session().state_bytes(),
        "the reset did not restore the initial state"
    );
}

fn device() -> DeviceId {
    DeviceId::dummy()
}

#[test]
fn simulated_mouse_input_moves_the_sphere_and_cuts_springs() {
    let mut v = viewer(3000);
    v.session().start_recording().expect("recording");
    let size = (960u32, 540u32);
    let sphere0 = v.sphere().expect("the bunny scene has a sphere");
    let body: Vec3A = v.session().sim.centroid().map(|c| c as f32).into();
    let cam = v.camera;
    let from = cam
        .project(sphere0.into(), size.0, size.1)
        .expect("the sphere is in view");
    let to = cam
        .project(body.into(), size.0, size.1)
        .expect("the body is in view");
    let feed = |v: &mut Viewer, e: WindowEvent| {
        let mut camera = v.camera;
        let sphere = v.sphere();
        if let Some(t) = v.controls.window_event(&e, size, &mut camera, sphere) {
            v.steer(t);
        }
        v.camera = camera;
    };
    let at = |x: f32, y: f32| WindowEvent::CursorMoved {
        device_id: device(),
        position: winit::dpi::PhysicalPosition::new(x as f64, y as f64),
    };
    feed(&mut v, at(from.0, from.1));
    feed(
        &mut v,
        WindowEvent::MouseInput {
            device_id: device(),
            state: ElementState::Pressed,
            button: MouseButton::Left,
        },
    );
    let frame_s = {
        let s = v.session();
        s.steps_per_frame() as f32 * s.sim.params.dt_s
    };
    let mut last = sphere0;
    for k in 1..=30 {
        let t = k as f32 / 30.0;
        feed(
            &mut v,
            at(from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t),
        );
        v.tick().expect("tick");
        let now = v.sphere().expect("sphere");
        assert!(
            now.distance(last) <= MAX_SPHERE_SPEED * frame_s * 1.001,
            "the sphere jumped {} m in one frame",
            now.distance(last)
        );
        last = now;
    }
    // Let it catch up with the cursor.
    v.tick().expect("tick");
    let moved = v.sphere().expect("sphere").distance(sphere0);
    assert!(moved > 0.3, "the drag moved the sphere only {moved} m");
    assert!(
        v.sphere().expect("sphere").distance(body) < sphere0.distance(body) - 0.3,
        "the sphere did not go towards the body"
    );
    feed(
        &mut v,
        WindowEvent::MouseInput {
            device_id: device(),
            state: ElementState::Released,
            button: MouseButton::Left,
        },
    );
    let cut_before = v.session().sim.springs_cut;
    let a = v.controls.key(&Key::Character("c".into()));
    assert_eq!(a, Some(Action::CutUnderSphere));
    v.act(a.expect("c cuts"));
    v.tick().expect("tick");
    assert!(
        v.session().sim.springs_cut > cut_before + 50,
        "the C key cut {} springs",
        v.session().sim.springs_cut - cut_before
    );
    // What was recorded from these events replays the same simulation.
    let take = v.session().recorded().expect("a take");
    let text = take.to_toml().expect("toml");
    let back = springbead::session::Replay::from_toml(&text, "take.toml", None).expect("parses");
    let mut replayed = Session::for_replay(&back, None).expect("session");
    for _ in 0..v.session().frame {
        replayed.step_frame().expect("frame");
    }
    assert!(
        replayed.state_bytes() == v.session().state_bytes(),
        "the take replays differently"
    );
    // Right-drag orbits the camera.
    let yaw = v.camera.yaw_deg;
    feed(
        &mut v,
        WindowEvent::MouseInput {
            device_id: device(),
            state: ElementState::Pressed,
            button: MouseButton::Right,
        },
    );
    feed(&mut v, at(to.0 + 100.0, to.1));
    assert!((v.camera.yaw_deg - yaw).abs() > 10.0);
}

/// A running Xvfb, stopped with SIGTERM when dropped (so it removes its socket and lock
/// file), also when the test fails.
struct Xvfb {
    child: std::process::Child,
    display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        let _ = self.child.wait();
    }
}

/// Starts Xvfb on a free display; None (skipped loudly) where there is none, except in CI.
///
/// `-displayfd 1` lets Xvfb pick a free display and write its number to stdout only once it
/// accepts connections. Waiting for the socket file instead raced: a server killed earlier
/// leaves its socket behind, so the wait ended before the new server listened.
fn xvfb() -> Option<Xvfb> {
    use std::io::BufRead;
    let child = Command::new("Xvfb")
        .args(["-displayfd", "1", "-screen", "0", "1280x800x24"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn();
    let Ok(mut child) = child else {
        assert!(std::env::var_os("CI").is_none(), "CI must have Xvfb");
        eprintln!("\n*** SKIPPED: no Xvfb; the window is NOT tested on this machine ***\n");
        return None;
    };
    let stdout = child.stdout.take().expect("piped stdout");
    let mut x = Xvfb {
        child,
        display: String::new(),
    };
    // Xvfb closes stdout if it fails to start; a server that neither starts nor fails is
    // given 30 s.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let read = std::io::BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(read.map(|_| line));
    });
    let line = rx
        .recv_timeout(std::time::Duration::from_secs(30))
        .expect("Xvfb printed no display number in 30 s")
        .expect("read Xvfb's display number");
    let n: u32 = line
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("Xvfb did not start (it printed {line:?})"));
    x.display = format!(":{n}");
    Some(x)
}

#[test]
fn the_window_under_xvfb_shows_the_panel_and_the_body() {
    let Some(x) = xvfb() else {
        return;
    };
    let display = x.display.clone();
    let dir = std::env::temp_dir().join(format!("springbead-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let shot = dir.join("shot.png");
    let out = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args([
            "view",
            "--scene",
            "bunny",
            "--beads",
            "4000",
            "--exit-after-frames",
            "6",
            "--screenshot",
            shot.to_str().expect("path"),
            "--width",
            "800",
            "--height",
            "450",
        ])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("springbead runs");
    // A replay plays in the window too.
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demos/egg_drop.toml");
    let replayed = Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args([
            "view",
            "--replay",
            demo.to_str().expect("path"),
            "--exit-after-frames",
            "3",
        ])
        .args(["--width", "320", "--height", "240"])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("springbead runs");
    drop(x);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "view failed: {err}");
    eprintln!("{err}");
    let replay_err = String::from_utf8_lossy(&replayed.stderr);
    assert!(
        replayed.status.success(),
        "view --replay failed: {replay_err}"
    );
    // Counted in frames: each drawn frame of such a run is one whole simulated frame.
    assert!(
        err.contains("drew 6 frames") && err.contains("simulated frame 6 "),
        "the window did not draw and simulate 6 frames: {err}"
    );
    assert!(
        replay_err.contains("drew 3 frames") && replay_err.contains("simulated frame 3 "),
        "the replay did not draw and simulate 3 frames: {replay_err}"
    );
    let img = image::open(&shot)
        .expect("the screenshot is a PNG")
        .to_rgba8();
    assert_eq!(img.dimensions(), (800, 450));
    // The panel: the right side is egui's dark grey with light text on it.
    let (w, h) = img.dimensions();
    let region = |x0: u32, x1: u32, f: &dyn Fn(&image::Rgba<u8>) -> bool| {
        let mut n = 0u32;
        for y in 0..h {
            for x in x0..x1 {
                n += u32::from(f(img.get_pixel(x, y)));
            }
        }
        n as f32 / ((x1 - x0) * h) as f32
    };
    let grey = |p: &image::Rgba<u8>| {
        p[0].abs_diff(p[1]) < 6 && p[1].abs_diff(p[2]) < 6 && p[0] > 15 && p[0] < 60
    };
    let text = |p: &image::Rgba<u8>| p[0] > 140 && p[1] > 140 && p[2] > 140;
    let panel_grey = region(w - 200, w, &grey);
    let panel_text = region(w - 200, w, &text);
    assert!(
        panel_grey > 0.4,
        "no panel: {panel_grey} of the right side is panel grey"
    );
    assert!(panel_text > 0.005, "no text on the panel: {panel_text}");
    // The body: the bunny's warm colour in the picture left of the panel.
    let warm = |p: &image::Rgba<u8>| p[0] as i32 > p[2] as i32 + 40 && p[0] > 120;
    let body = region(0, w - 300, &warm);
    assert!(
        body > 0.02,
        "no body: {body} of the picture is the bunny's colour"
    );
}

#[test]
fn the_record_buttons_save_a_take_that_replays_the_run() {
    let mut h = harness(viewer(1500));
    tick(&mut h, 2);
    h.get_by_label("Record and replay").click();
    h.run();
    let dir = std::env::temp_dir().join(format!("springbead-take-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let take = dir.join("take.toml");
    h.state_mut().edit.record_path = take.display().to_string();
    h.get_by_label("Record").click();
    h.run();
    tick(&mut h, 1);
    assert!(
        h.state().session().recording.is_some(),
        "Record did not start a take"
    );
    assert_eq!(h.state().session().frame, 1, "a take starts from frame 0");
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "pressure (N·m)")
        .set_value_accesskit(0.004);
    h.run();
    tick(&mut h, 2);
    let sphere = h.state().sphere().expect("sphere");
    h.state_mut().steer(sphere + Vec3A::new(-0.1, -0.05, 0.0));
    tick(&mut h, 2);
    h.get_by_label("Stop and save").click();
    h.run();
    // The next tick saves first, then simulates on: keep the state the take ends with.
    let (live_frame, live_state) = {
        let s = h.state().session();
        (s.frame, s.state_bytes())
    };
    h.state_mut().tick().expect("tick");
    assert!(take.exists(), "no take saved: {:?}", h.state().message);
    let replay = springbead::session::Replay::from_file(&take).expect("the take parses");
    assert_eq!(replay.frames, live_frame);
    assert!(replay.events.iter().any(|e| {
        e.set
            .as_ref()
            .is_some_and(|s| s.pressure_n_m == Some(0.004))
    }));
    let mut again = Session::for_replay(&replay, None).expect("session");
    for _ in 0..replay.frames {
        again.step_frame().expect("frame");
    }
    assert!(
        again.state_bytes() == live_state,
        "the saved take replays differently"
    );
    assert!((again.sim.params.pressure_n_m - 0.004).abs() < 1e-9);
}

#[test]
fn the_panel_shows_the_stability_bound_and_warns_past_it() {
    let mut h = harness(viewer(1500));
    tick(&mut h, 1);
    let kind = h.state().session().sim.integrator();
    let bound = h
        .state()
        .bound
        .and_then(|b| b.critical_dt(kind))
        .expect("explicit Euler has a bound");
    assert!(h.query_by_label_contains("stability bound: dt <").is_some());
    assert!(h.query_by_label_contains("past the bound").is_none());
    let dt = bound * 1.2;
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "dt (s)")
        .set_value_accesskit(dt);
    h.run();
    h.state_mut().held = true;
    h.state_mut().step_once = true;
    tick(&mut h, 1);
    assert_eq!(h.state().session().frame, 2, "a step once is one frame");
    let guard = h.state().session();
    let sim = &guard.sim;
    assert_eq!(
        sim.guard.restores, 0,
        "one frame at 1.2x the bound needed no restore"
    );
    assert!((sim.params.dt_s as f64 - dt).abs() < dt * 1e-6);
    assert!(
        h.query_by_label_contains("past the bound").is_some(),
        "dt {dt:e} past the bound {bound:e}, and no warning"
    );
}

#[test]
fn the_stats_stay_in_view_in_a_720_pixel_window() {
    let screen = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1280.0, 720.0));
    let mut h = Harness::builder().with_size(screen.size()).build_ui_state(
        |ui, v: &mut Viewer| {
            panel(ui, v);
        },
        viewer(1500),
    );
    tick(&mut h, 1);
    let stats = h.get_by_label("Stats").rect();
    // Without scrolling: every stats line, the per-stage times among them, lies in the
    // window, on the panel, below the Stats heading.
    for label in [
        "simulated frames/s",
        "per step (ms)",
        "springs alive",
        "kinetic",
    ] {
        let r = h.get_by_label_contains(label).rect();
        assert!(
            screen.contains_rect(r) && r.min.x >= stats.min.x - 1.0 && r.min.y > stats.min.y,
            "{label:?} at {r:?} is not in view (window {screen:?}, Stats heading at {stats:?})"
        );
    }
    // The controls scroll above the stats: the last one comes into view above them.
    let last = h.get_by_label("Record and replay");
    last.scroll_to_me();
    h.run();
    let r = h.get_by_label("Record and replay").rect();
    assert!(
        screen.contains_rect(r) && r.max.y <= h.get_by_label("Stats").rect().min.y,
        "the last control is at {r:?}, not in view above the stats"
    );
}

#[test]
fn below_real_time_the_panel_says_so_and_offers_the_beads_that_fit() {
    use springbead::viewer::{Pace, Request};
    let mut v = viewer(1500);
    // Live (no tick here: the panel alone), 0.2 of real time, the steps allowing 0.25.
    v.whole_frames = false;
    v.pace = Some(Pace {
        real_time_factor: 0.2,
        steps_per_s: 400.0,
        step_ms: 4.0,
        steps_per_frame: 33,
        frame_s: 0.033,
        beads: 1500,
    });
    let mut h = harness(v);
    h.run();
    assert!(h.query_by_label_contains("below real time").is_some());
    assert!(h.query_by_label_contains("real time ×0.20").is_some());
    // 1500 × 0.25 × 0.8 = 300: the floor of 500 beads.
    h.get_by_label("Rebuild with 500 beads (real time here)")
        .click();
    h.run();
    let asked: Vec<Option<u32>> = h
        .state()
        .requests
        .iter()
        .map(|r| match r {
            Request::Rebuild(setup) => setup.beads,
            _ => None,
        })
        .collect();
    assert_eq!(asked, vec![Some(500)]);
    // No hardware GPU under the window here: no GPU offer.
    assert!(h.query_by_label_contains("Simulate on the GPU").is_none());
}

/// A live viewer running below real time (as the offers' test has it), its panel in a
/// window of `size` points; also the panel's width as `panel` returns it.
fn behind_real_time(
    size: egui::Vec2,
) -> (Harness<'static, Viewer>, std::rc::Rc<std::cell::Cell<f32>>) {
    use springbead::viewer::Pace;
    let mut v = viewer(1500);
    v.whole_frames = false;
    v.pace = Some(Pace {
        real_time_factor: 0.2,
        steps_per_s: 400.0,
        step_ms: 4.0,
        steps_per_frame: 33,
        frame_s: 0.033,
        beads: 1500,
    });
    let width = std::rc::Rc::new(std::cell::Cell::new(0.0));
    let w = width.clone();
    let mut h = Harness::builder().with_size(size).build_ui_state(
        move |ui, v: &mut Viewer| {
            w.set(panel(ui, v));
        },
        v,
    );
    // The stats' foot takes the height it had the frame before: a few frames settle it.
    for _ in 0..3 {
        h.run();
    }
    (h, width)
}

/// The offer and the Pause button in view without scrolling (and the dt slider too where
/// `solver_in_view`, else reachable by scrolling), and the last section (Record and replay)
/// and the last stats line reachable by scrolling, in a panel no wider than `share` of a
/// window of `size` points.
fn check_panel_fits(size: egui::Vec2, share: f32, solver_in_view: bool) {
    let screen = egui::Rect::from_min_size(egui::Pos2::ZERO, size);
    let (mut h, width) = behind_real_time(size);
    let w = width.get();
    assert!(
        w > 0.0 && w <= share * size.x,
        "at {size:?} the panel is {w} points wide, more than {share} of the window"
    );
    let panel = egui::Rect::from_min_max(egui::pos2(size.x - w, 0.0), size.to_pos2());
    let in_view = |r: egui::Rect| panel.expand(0.5).contains_rect(r) && screen.contains_rect(r);
    let stats = h.get_by_label("Stats").rect();
    let offer = h
        .get_by_label("Rebuild with 500 beads (real time here)")
        .rect();
    assert!(
        in_view(offer) && offer.min.y > stats.min.y,
        "at {size:?} the offer is at {offer:?}, not in view under the Stats heading at {stats:?} (panel {panel:?})"
    );
    for label in ["Pause", "Stats"] {
        let r = h.get_by_label(label).rect();
        assert!(in_view(r), "at {size:?} {label:?} is at {r:?}, not in view");
    }
    let slider = |h: &Harness<'static, Viewer>| {
        h.get_by_role_and_label(egui::accesskit::Role::Slider, "dt (s)")
            .rect()
    };
    if !solver_in_view {
        h.get_by_role_and_label(egui::accesskit::Role::Slider, "dt (s)")
            .scroll_to_me();
        h.run();
    }
    let dt = slider(&h);
    assert!(
        in_view(dt) && dt.max.y <= stats.min.y,
        "at {size:?} the dt slider is at {dt:?}, not in view above the stats at {stats:?}"
    );
    // The last section: scrolled to, in view above the stats.
    h.get_by_label("Record and replay").scroll_to_me();
    h.run();
    let last = h.get_by_label("Record and replay").rect();
    let stats = h.get_by_label("Stats").rect();
    assert!(
        in_view(last) && last.max.y <= stats.min.y + 0.5,
        "at {size:?} the last section is at {last:?}, not in view above the stats at {stats:?}"
    );
    // The last stats line: scrolled to, in view under the Stats heading.
    h.get_by_label_contains("kinetic").scroll_to_me();
    h.run();
    let line = h.get_by_label_contains("kinetic").rect();
    let stats = h.get_by_label("Stats").rect();
    assert!(
        in_view(line) && line.min.y > stats.min.y,
        "at {size:?} the last stats line is at {line:?}, not in view under the Stats heading at {stats:?}"
    );
}

#[test]
fn the_whole_panel_is_reachable_and_the_offer_in_view_at_1280x720() {
    check_panel_fits(egui::vec2(1280.0, 720.0), 0.25, true);
}

#[test]
fn the_whole_panel_is_reachable_and_the_offer_in_view_at_640x360() {
    check_panel_fits(egui::vec2(640.0, 360.0), 0.32, false);
}

/// Started at fewer beads than the scene's to keep real time (on a software GPU), the
/// panel names both counts and what the scene's own would cost here, and one click asks
/// for the scene's own count back (the scene's material held: it is in physical units).
#[test]
fn at_the_count_that_keeps_real_time_the_panel_offers_the_scenes_own_back() {
    use springbead::viewer::Request;
    use springbead::viewer::resolution::{Fit, Probe};
    let mut v = viewer(1500);
    v.whole_frames = false;
    v.fit = Some(Fit {
        scene: Probe {
            beads: 20_000,
            step_ms: 2.0,
            dt_s: 4e-4,
        },
        chosen: Probe {
            beads: 1500,
            step_ms: 0.15,
            dt_s: 4e-4,
        },
    });
    let mut h = harness(v);
    h.run();
    assert!(
        h.query_by_label_contains("1500 beads of the scene's 20000")
            .is_some()
    );
    // 0.4 ms of simulated time per 2 ms step: ×0.20.
    assert!(
        h.query_by_label_contains("the scene's 20000 beads: ×0.20 here")
            .is_some()
    );
    h.get_by_label("Rebuild with the scene's 20000 beads")
        .click();
    h.run();
    let asked: Vec<Option<u32>> = h
        .state()
        .requests
        .iter()
        .map(|r| match r {
            Request::Rebuild(setup) => setup.beads,
            _ => Some(0),
        })
        .collect();
    assert_eq!(asked, vec![None], "the scene's own count is no override");
    // The bunny is the same material at any count; a per-bead scene is not.
    let bunny = springbead::scene::registry::scene("bunny").expect("scene");
    assert!(bunny.same_material_at_any_count());
    let chain = springbead::scene::registry::scene("chain").expect("scene");
    assert!(!chain.same_material_at_any_count());
    let mut per_bead = bunny.clone();
    per_bead.materials[0].set_per_bead(0.01, 1500.0, 1.2);
    assert!(!per_bead.same_material_at_any_count());
}
