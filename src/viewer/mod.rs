//! The interactive viewer: a winit window, the slice renderer, an egui panel.
//!
//! [`Viewer`] is what the panel and the controls change: the [`Session`], the render
//! settings and the viewer's own state (held, panel shown, requests). It knows no window, so
//! the panel's tests (egui_kittest) and the input tests drive it headless; [`app`] puts it in
//! a window.

pub mod app;
pub mod controls;
pub mod panel;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use glam::Vec3A;

use crate::render::RenderSettings;
use crate::session::{CutWhat, Event, Replay, Session, Setup};
use crate::sim::stability::StabilityBound;

pub use controls::{Action, Controls};

/// What the panel asks for that needs more than an event: done by [`Viewer::tick`].
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Build the scene again with this setup (scene, beads, connections).
    Rebuild(Setup),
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
    pub ms_sim: f64,
    pub ms_upload: f64,
    pub ms_gradient: f64,
    pub ms_slices: f64,
    pub ms_ui: f64,
    pub ms_frame: f64,
}

/// Everything the viewer shows and changes.
pub struct Viewer {
    pub session: Session,
    pub settings: RenderSettings,
    /// Held by the person (space): no frames advance. Distinct from a replay's `pause`.
    pub held: bool,
    /// Advance one frame while held (the `.` key).
    pub step_once: bool,
    pub show_panel: bool,
    /// Wall-clock ms per drawn frame the simulation may use (the panel's slider keeps it
    /// within 2-100 ms); a frame that does not fit is continued on the next tick. Not used
    /// with [`Viewer::whole_frames`].
    pub budget_ms: f32,
    /// Each tick that simulates completes exactly one whole simulated frame, however long
    /// it takes: what a tick does then depends on frames and states only, never on the
    /// machine's speed or load (tests and scripted runs such as `--exit-after-frames`).
    pub whole_frames: bool,
    pub stats: FrameStats,
    pub requests: Vec<Request>,
    pub screenshot_requested: bool,
    /// A line for the panel (errors, saved files).
    pub message: Option<String>,
    /// The stability bound of the current springs and parameters.
    pub bound: Option<StabilityBound>,
    bound_key: Option<(crate::sim::Params, usize)>,
    pub controls: Controls,
    /// The panel's editable copies (bead count, connections, paths).
    pub edit: panel::Edits,
    frames_drawn: u64,
    fps_window: (Instant, u64, u64),
    /// Whether the simulation changed since the volume was last drawn.
    pub dirty: bool,
}

impl Viewer {
    pub fn new(session: Session) -> Self {
        let settings = RenderSettings {
            slices: 96,
            ..RenderSettings::for_scene(&session.scene)
        };
        let edit = panel::Edits::for_session(&session);
        Self {
            session,
            settings,
            held: false,
            step_once: false,
            show_panel: true,
            budget_ms: 25.0,
            whole_frames: false,
            stats: FrameStats::default(),
            requests: Vec::new(),
            screenshot_requested: false,
            message: None,
            bound: None,
            bound_key: None,
            controls: Controls::default(),
            edit,
            frames_drawn: 0,
            fps_window: (Instant::now(), 0, 0),
            dirty: true,
        }
    }

    /// Does what a key or button asks.
    pub fn act(&mut self, a: Action) {
        match a {
            Action::TogglePause => self.held = !self.held,
            Action::Step => {
                self.held = true;
                self.step_once = true;
            }
            Action::Reset => {
                self.session.input(Event {
                    reset: Some(true),
                    ..Default::default()
                });
                self.controls.forget_sphere();
            }
            Action::CutUnderSphere => self.session.input(Event {
                cut: Some(CutWhat::Sphere),
                ..Default::default()
            }),
            Action::TogglePanel => self.show_panel = !self.show_panel,
            Action::Screenshot => self.screenshot_requested = true,
        }
    }

    /// Steers the sphere towards where the mouse put it.
    pub fn steer(&mut self, target: Vec3A) {
        self.session.steer_sphere(target);
    }

    /// The sphere's centre now.
    pub fn sphere(&self) -> Option<Vec3A> {
        self.session.sim.params.sphere.map(|s| s.center_m)
    }

    /// One drawn frame's worth of work: requests, then simulation within the budget, or one
    /// whole frame with [`Viewer::whole_frames`].
    pub fn tick(&mut self) -> anyhow::Result<()> {
        for r in std::mem::take(&mut self.requests) {
            if let Err(e) = self.request(r) {
                self.message = Some(format!("{e:#}"));
            }
        }
        let t = Instant::now();
        if !self.held || self.step_once || self.session.frame_open() {
            let budget = (!self.whole_frames)
                .then(|| Duration::from_secs_f32(self.budget_ms.max(1.0) / 1e3));
            let done = self.session.advance(budget)?;
            self.dirty = true;
            if done {
                self.step_once = false;
                self.fps_window.2 += 1;
            }
        }
        self.stats.ms_sim = t.elapsed().as_secs_f64() * 1e3;
        self.refresh_bound();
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

    /// Frames drawn so far.
    pub fn frames_drawn(&self) -> u64 {
        self.frames_drawn
    }

    /// Estimates the bound again when the parameters or 2 % of the springs changed.
    fn refresh_bound(&mut self) {
        let sim = &self.session.sim;
        let alive = sim.table().alive();
        let stale = match &self.bound_key {
            None => true,
            Some((p, a)) => {
                let mut q = *p;
                q.sphere = sim.params.sphere;
                q != sim.params || alive.abs_diff(*a) * 50 > *a
            }
        };
        if stale {
            self.bound = Some(sim.stability_bound(40));
            self.bound_key = Some((sim.params, alive));
        }
    }

    fn request(&mut self, r: Request) -> anyhow::Result<()> {
        let gpu = self.session.gpu().map(|g| g.context().clone());
        match r {
            Request::Rebuild(setup) => {
                let base = self.session.base_dir.clone();
                let recording = self.session.recording.is_some();
                self.replace_session(Session::new(&setup, base.as_deref(), gpu)?);
                if recording {
                    self.message = Some("rebuilt: the recording starts again".into());
                    self.session.start_recording()?;
                }
            }
            Request::StartRecording => {
                self.session.start_recording()?;
                self.controls.forget_sphere();
                self.message = Some("recording from frame 0".into());
            }
            Request::SaveRecording(path) => {
                if let Some(take) = self.session.stop_recording() {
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
                self.replace_session(Session::for_replay(&replay, gpu)?);
                self.message = Some(format!("playing {}", path.display()));
            }
        }
        Ok(())
    }

    /// Puts `session` in place of the current one, with the current one's picture.
    fn replace_session(&mut self, mut session: Session) {
        session.set_picture(self.session.take_picture());
        self.session = session;
        self.reset_view();
    }

    fn reset_view(&mut self) {
        self.settings.colors = RenderSettings::for_scene(&self.session.scene).colors;
        self.controls.forget_sphere();
        self.edit = panel::Edits::for_session(&self.session);
        self.bound_key = None;
        self.dirty = true;
    }
}
