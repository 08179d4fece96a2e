//! The interactive viewer: a winit window, the slice renderer, an egui panel.
//!
//! [`Viewer`] is what the panel and the controls change: the shared [`Session`], the render
//! settings and the viewer's own state (held, panel shown, requests). It knows no window, so
//! the panel's tests (egui_kittest) and the input tests drive it headless; [`app`] puts it in
//! a window.
//!
//! Live, the session steps on its own thread ([`live`]) and the window draws the newest
//! finished frame; with [`Viewer::whole_frames`] each tick simulates one whole frame on the
//! caller's thread (tests, `--exit-after-frames`), so what a tick does depends on frames
//! and states only.

pub mod app;
pub mod controls;
pub mod headless;
pub mod live;
pub mod pace;
pub mod panel;
pub mod quality;
pub mod resolution;
pub mod script;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use glam::Vec3A;
use parking_lot::{Mutex, MutexGuard};

use crate::gpu::GpuContext;
use crate::render::RenderSettings;
use crate::session::{Backend, CutWhat, Event, Picture, Replay, Session, Setup, Snapshot};
use crate::sim::stability::StabilityBound;

pub use controls::{Action, Controls};
pub use live::{SharedSession, SimThread};
pub use pace::{Mark, Pace, PaceWindow};
pub use quality::AdaptiveQuality;

/// What the panel asks for that needs more than an event: done by [`Viewer::tick`].
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Build the scene again with this setup (scene, beads, connections).
    Rebuild(Box<Setup>),
    StartRecording,
    /// Stop recording and save the take here.
    SaveRecording(PathBuf),
    /// Play this replay file.
    Replay(PathBuf),
}

/// Frame statistics the panel shows (wall clock, this machine).
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameStats {
    /// Frames drawn per second, over the last second.
    pub fps: f32,
    /// Simulated frames completed per second.
    pub sim_fps: f32,
    /// Wall ms of the tick: one whole simulated frame with whole frames, else taking the
    /// simulation thread's newest frame.
    pub ms_sim: f64,
    pub ms_upload: f64,
    pub ms_gradient: f64,
    pub ms_slices: f64,
    pub ms_ui: f64,
    pub ms_present: f64,
    pub ms_frame: f64,
}

/// Everything the viewer shows and changes.
pub struct Viewer {
    /// The running scene. Lock it briefly: live, the simulation thread steps it between
    /// the window's uses.
    pub session: SharedSession,
    /// The finished frame the window draws.
    pub shown: Snapshot,
    /// The camera the window draws with: the mouse moves it, a replay's keyframes (seen in
    /// a new frame's camera) set it.
    pub camera: crate::render::camera::Camera,
    /// What draws [`Viewer::shown`] (the window's, or a test's).
    pub picture: Option<Picture>,
    pub settings: RenderSettings,
    pub quality: AdaptiveQuality,
    /// Held by the person (space): no frames advance. Distinct from a replay's `pause`.
    pub held: bool,
    /// Advance one frame while held (the `.` key).
    pub step_once: bool,
    pub show_panel: bool,
    /// Each tick that simulates completes exactly one whole simulated frame on the caller's
    /// thread, however long it takes: what a tick does then depends on frames and states
    /// only, never on the machine's speed or load (tests and scripted runs such as
    /// `--exit-after-frames`). Off, the simulation runs live on its own thread.
    pub whole_frames: bool,
    /// Worker threads of the live simulation.
    pub sim_threads: usize,
    pub stats: FrameStats,
    /// The simulation's pace over the last two seconds.
    pub pace: Option<Pace>,
    pace_window: PaceWindow,
    pub requests: Vec<Request>,
    pub screenshot_requested: bool,
    /// A line for the panel (errors, saved files).
    pub message: Option<String>,
    /// The stability bound of the springs and parameters of the frame shown.
    pub bound: Option<StabilityBound>,
    pub controls: Controls,
    /// The panel's editable copies (bead count, connections, paths).
    pub edit: panel::Edits,
    /// The window's adapter: a rebuild may simulate there (the panel offers it when it is
    /// a hardware one and the simulation is behind real time).
    pub window_gpu: Option<Arc<GpuContext>>,
    live: Option<SimThread>,
    frames_drawn: u64,
    fps_window: (Instant, u64, u64),
    started: Instant,
    /// Whether the slices must be drawn again (the camera, a render setting).
    pub dirty: bool,
    /// Whether [`Viewer::shown`] is a state whose volume is not made yet.
    pub new_state: bool,
    /// Something the panel shows changed outside it (a key, a request's message): the
    /// window runs the panel at the next redraw.
    pub panel_stale: bool,
    /// The settings the frame on screen was drawn with (the adaptive quality's included).
    pub drawn_with: RenderSettings,
    /// The panel's stats lines and when they were written.
    pub stats_text: (Option<Instant>, Vec<(String, panel::LineStyle)>),
    /// The pace the panel's lines and offers were written from.
    pub panel_pace: Option<Pace>,
    /// The count the viewer chose to keep real time, and what the scene's own costs here.
    pub fit: Option<resolution::Fit>,
}

impl Viewer {
    pub fn new(mut session: Session) -> Self {
        let settings = RenderSettings {
            slices: 96,
            ..RenderSettings::for_scene(&session.scene)
        };
        let edit = panel::Edits::for_session(&session);
        let shown = session.snapshot();
        Self {
            session: Arc::new(Mutex::new(session)),
            camera: shown.camera,
            bound: Some(shown.bound),
            shown,
            picture: None,
            settings,
            quality: AdaptiveQuality::default(),
            held: false,
            step_once: false,
            show_panel: true,
            whole_frames: false,
            sim_threads: live::default_threads(),
            stats: FrameStats::default(),
            pace: None,
            pace_window: PaceWindow::new(2.0),
            requests: Vec::new(),
            screenshot_requested: false,
            message: None,
            controls: Controls::default(),
            edit,
            window_gpu: None,
            live: None,
            frames_drawn: 0,
            fps_window: (Instant::now(), 0, 0),
            started: Instant::now(),
            dirty: true,
            new_state: true,
            panel_stale: true,
            drawn_with: settings,
            stats_text: (None, Vec::new()),
            panel_pace: None,
            fit: None,
        }
    }

    /// The session, locked (for as short a time as can be: live, the simulation waits).
    pub fn session(&self) -> MutexGuard<'_, Session> {
        self.session.lock()
    }

    /// Does what a key or button asks.
    pub fn act(&mut self, a: Action) {
        let shared = self.session.clone();
        let mut s = shared.lock();
        self.act_on(&mut s, a);
    }

    /// [`Viewer::act`] with the session already locked (the panel's buttons).
    pub fn act_on(&mut self, s: &mut Session, a: Action) {
        self.panel_stale = true;
        match a {
            Action::TogglePause => self.held = !self.held,
            Action::Step => {
                self.held = true;
                self.step_once = true;
            }
            Action::Reset => {
                s.input(Event {
                    reset: Some(true),
                    ..Default::default()
                });
                self.controls.forget_sphere();
            }
            Action::CutUnderSphere => s.input(Event {
                cut: Some(CutWhat::Sphere),
                ..Default::default()
            }),
            Action::TogglePanel => self.show_panel = !self.show_panel,
            Action::Screenshot => self.screenshot_requested = true,
        }
    }

    /// Steers the sphere towards where the mouse put it.
    pub fn steer(&mut self, target: Vec3A) {
        self.session().steer_sphere(target);
    }

    /// The sphere's centre now.
    pub fn sphere(&self) -> Option<Vec3A> {
        self.session().sim.params.sphere.map(|s| s.center_m)
    }

    /// Whether the simulation thread runs.
    pub fn is_live(&self) -> bool {
        self.live.is_some()
    }

    /// One drawn frame's worth of work: the requests, then one whole simulated frame with
    /// [`Viewer::whole_frames`], else the newest frame the simulation thread finished
    /// (started here when it is not running).
    pub fn tick(&mut self) -> anyhow::Result<()> {
        for r in std::mem::take(&mut self.requests) {
            self.panel_stale = true;
            if let Err(e) = self.request(r) {
                self.message = Some(format!("{e:#}"));
            }
        }
        let t = Instant::now();
        if self.whole_frames {
            self.live = None;
            let shared = self.session.clone();
            let mut s = shared.lock();
            if !self.held || self.step_once || s.frame_open() {
                let done = s.advance(None);
                self.show(s.snapshot());
                if done? {
                    self.step_once = false;
                }
            }
        } else {
            if self.live.is_none() {
                self.live = Some(SimThread::start(
                    self.session.clone(),
                    self.sim_threads,
                    self.held,
                )?);
            }
            if let Some(live) = &self.live {
                live.set_held(self.held);
                if std::mem::take(&mut self.step_once) {
                    live.step_once();
                }
                if let Some(e) = live.take_error() {
                    self.message = Some(e);
                    self.held = true;
                    self.panel_stale = true;
                }
                if let Some(snap) = live.take_latest() {
                    self.show(snap);
                }
            }
        }
        self.stats.ms_sim = t.elapsed().as_secs_f64() * 1e3;
        self.frames_drawn += 1;
        self.fps_window.1 += 1;
        let (since, drawn, simulated) = self.fps_window;
        let secs = since.elapsed().as_secs_f32();
        if secs >= 1.0 {
            self.stats.fps = drawn as f32 / secs;
            self.stats.sim_fps = simulated as f32 / secs;
            self.fps_window = (Instant::now(), 0, 0);
        }
        Ok(())
    }

    /// Makes `snap` the frame drawn, and marks the simulation's pace by it.
    fn show(&mut self, snap: Snapshot) {
        if snap.frame != self.shown.frame || snap.steps != self.shown.steps {
            self.fps_window.2 += 1;
        }
        self.pace_window.push(Mark {
            wall_s: self.started_s(),
            sim_s: snap.time_s,
            steps: snap.steps,
        });
        self.pace = self
            .pace_window
            .recent()
            .and_then(|(a, b)| self.pace_of(&snap, a, b));
        if snap.camera != self.shown.camera {
            self.camera = snap.camera;
            self.dirty = true;
        }
        self.bound = Some(snap.bound);
        self.shown = snap;
        self.new_state = true;
    }

    fn pace_of(&self, snap: &Snapshot, a: Mark, b: Mark) -> Option<Pace> {
        Pace::between(
            &a,
            &b,
            snap.frame_sim_ms / snap.steps_per_frame.max(1) as f64,
            snap.steps_per_frame,
            snap.steps_per_frame as f64 * snap.params.dt_s as f64,
            snap.beads,
        )
    }

    /// The pace since the simulation's clock last started (the exit line's).
    pub fn pace_over_run(&self) -> Option<Pace> {
        let (a, b) = self.pace_window.whole()?;
        self.pace_of(&self.shown, a, b)
    }

    /// Wall seconds since the viewer was made.
    pub fn started_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Frames drawn so far.
    pub fn frames_drawn(&self) -> u64 {
        self.frames_drawn
    }

    /// The GPU a rebuild of `setup` simulates on: the window's adapter where the setup's
    /// backend takes it, else the one the session simulates on now.
    fn gpu_for(&self, setup: &Setup, current: Option<Arc<GpuContext>>) -> Option<Arc<GpuContext>> {
        match (&self.window_gpu, setup.backend) {
            (_, Backend::Cpu) => None,
            (Some(ctx), b) if b.simulates_on(ctx) => Some(ctx.clone()),
            (Some(_), _) => None,
            (None, _) => current,
        }
    }

    fn request(&mut self, r: Request) -> anyhow::Result<()> {
        let shared = self.session.clone();
        let mut s = shared.lock();
        let gpu = s.gpu().map(|g| g.context().clone());
        match r {
            Request::Rebuild(setup) => {
                // The measured counts are of this scene (and its connections).
                if setup.scene != s.setup.scene || setup.connections != s.setup.connections {
                    self.fit = None;
                }
                let base = s.base_dir.clone();
                let recording = s.recording.is_some();
                let gpu = self.gpu_for(&setup, gpu);
                *s = Session::new(&setup, base.as_deref(), gpu)?;
                if recording {
                    self.message = Some("rebuilt: the recording starts again".into());
                    s.start_recording()?;
                }
                self.reset_view(&mut s);
            }
            Request::StartRecording => {
                s.start_recording()?;
                self.controls.forget_sphere();
                self.show(s.snapshot());
                self.message = Some("recording from frame 0".into());
            }
            Request::SaveRecording(path) => {
                if let Some(take) = s.stop_recording() {
                    take.save(&path)?;
                    self.message = Some(format!(
                        "saved {} ({} frames, {} events)",
                        path.display(),
                        take.frames,
                        take.events.len()
                    ));
                }
            }
            Request::Replay(path) => {
                let replay = Replay::from_file(&path)?;
                self.fit = None;
                *s = Session::for_replay(&replay, gpu)?;
                self.reset_view(&mut s);
                self.message = Some(format!("playing {}", path.display()));
            }
        }
        Ok(())
    }

    /// After a new session: its colours, its panel values, its first frame.
    fn reset_view(&mut self, s: &mut Session) {
        let looks = RenderSettings::for_scene(&s.scene);
        self.settings.colors = looks.colors;
        self.settings.material_opacity = looks.material_opacity;
        self.controls.forget_sphere();
        self.edit = panel::Edits::for_session(s);
        self.show(s.snapshot());
        self.camera = s.camera;
        self.dirty = true;
        self.pace = None;
    }
}
