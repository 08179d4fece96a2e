//! The live viewer's simulation thread, without a window: its frames reach the window's
//! side in order and never ahead of real time, a held viewer stops it, and an input a
//! person gives while it runs is recorded at the frame it applies to, so the take replays
//! the live run state for state.
//!
//! These tests decide by frames and states. The wall clock only guards against a hang
//! (a generous limit that a busy machine stays far inside) and bounds the simulated time
//! from above (a slow machine is further behind real time, never ahead of it).

use std::time::{Duration, Instant};

use springbead::session::{Event, ParamSet, Replay, Session, Setup};
use springbead::viewer::Viewer;

/// Wall time after which a test gives up waiting (a hang, not a slow machine).
const HANG: Duration = Duration::from_secs(300);

fn live_viewer(beads: u32) -> Viewer {
    let setup = Setup {
        beads: Some(beads),
        ..Setup::for_scene("bunny")
    };
    let mut v = Viewer::new(Session::new(&setup, None, None).expect("session"));
    v.whole_frames = false;
    v.sim_threads = 1;
    v
}

/// Ticks until `done` holds; panics after [`HANG`].
fn tick_until(
    v: &mut Viewer,
    mut done: impl FnMut(&Viewer) -> bool,
    mut each: impl FnMut(&Viewer),
) {
    let start = Instant::now();
    while !done(v) {
        assert!(start.elapsed() < HANG, "no progress in {HANG:?}: a hang");
        v.tick().expect("tick");
        each(v);
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn the_simulation_threads_frames_reach_the_window_in_order_and_never_ahead_of_real_time() {
    let mut v = live_viewer(1000);
    let start = Instant::now();
    let mut seen = vec![v.shown.frame];
    let mut ahead = Vec::new();
    tick_until(
        &mut v,
        |v| v.shown.frame >= 20,
        |v| {
            if seen.last() != Some(&v.shown.frame) {
                seen.push(v.shown.frame);
                // A frame's simulated time never runs ahead of the wall clock by more than
                // the frame it finishes.
                let frame_s = v.shown.steps_per_frame as f64 * v.shown.params.dt_s as f64;
                let wall = start.elapsed().as_secs_f64();
                if v.shown.time_s > wall + frame_s + 0.05 {
                    ahead.push((v.shown.frame, v.shown.time_s, wall));
                }
            }
        },
    );
    assert!(
        v.is_live(),
        "the viewer did not start its simulation thread"
    );
    assert!(
        seen.windows(2).all(|w| w[0] < w[1]),
        "frames out of order: {seen:?}"
    );
    assert!(ahead.is_empty(), "ahead of real time: {ahead:?}");
    // Each frame shown is a whole frame of the session's: frame k ends at the step nearest
    // k frame times.
    let frame_s = f64::from(v.session().setup.frame_time_s);
    let want = (v.shown.frame as f64 * frame_s / f64::from(v.shown.params.dt_s)).round();
    assert_eq!(v.shown.steps, want as u64);
    assert!(v.pace.is_some(), "no pace measured");
}

#[test]
fn held_the_simulation_thread_finishes_its_frame_and_stops() {
    let mut v = live_viewer(1000);
    tick_until(&mut v, |v| v.shown.frame >= 2, |_| {});
    v.held = true;
    // The frame under way finishes, then nothing begins: two ticks a while apart agree.
    tick_until(&mut v, |v| !v.session().frame_open(), |_| {});
    let frame = v.session().frame;
    for _ in 0..20 {
        v.tick().expect("tick");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(v.session().frame, frame, "held, yet frames went on");
    // A step once while held: exactly one more frame.
    v.step_once = true;
    tick_until(&mut v, |v| v.shown.frame == frame + 1, |_| {});
    for _ in 0..20 {
        v.tick().expect("tick");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(
        v.session().frame,
        frame + 1,
        "a step once ran more than one frame"
    );
}

#[test]
fn an_input_given_live_is_recorded_at_the_frame_it_applies_to_and_the_take_replays() {
    let mut v = live_viewer(1000);
    v.session().start_recording().expect("recording");
    tick_until(&mut v, |v| v.shown.frame >= 3, |_| {});
    // A person moves the pressure slider while the thread runs: the input takes the frame
    // that begins next.
    let stamped = {
        let mut s = v.session();
        let f = s.input_frame();
        s.input(Event {
            set: Some(ParamSet {
                pressure_n_m: Some(0.006),
                ..Default::default()
            }),
            ..Default::default()
        });
        f
    };
    // Seen applied in the frame shown once that frame is done.
    tick_until(&mut v, |v| v.shown.frame > stamped, |_| {});
    assert!((v.shown.params.pressure_n_m - 0.006).abs() < 1e-9);
    tick_until(&mut v, |v| v.shown.frame >= stamped + 3, |_| {});
    v.held = true;
    tick_until(&mut v, |v| !v.session().frame_open(), |_| {});
    let (take, live_state) = {
        let mut s = v.session();
        (s.stop_recording().expect("a take"), s.state_bytes())
    };
    let recorded: Vec<u64> = take
        .events
        .iter()
        .filter(|e| {
            e.set
                .as_ref()
                .is_some_and(|p| p.pressure_n_m == Some(0.006))
        })
        .filter_map(|e| e.frame)
        .collect();
    assert_eq!(
        recorded,
        vec![stamped],
        "the input is recorded at another frame"
    );
    let text = take.to_toml().expect("toml");
    let back = Replay::from_toml(&text, "take.toml", None).expect("parses");
    let mut replayed = Session::for_replay(&back, None).expect("session");
    for _ in 0..back.frames {
        replayed.step_frame().expect("frame");
    }
    assert!(
        replayed.state_bytes() == live_state,
        "the live take replays differently"
    );
}
