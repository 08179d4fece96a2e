//! The one frame loop: the viewer, `render`, `replay`, `export`, the demo and the tests
//! drive it.
//!
//! A [`Session`] holds a built scene, its simulation (on the CPU, or on the GPU with the CPU
//! copy refreshed after every frame), the camera and a timeline of [`replay::Event`]s. One
//! frame is a fixed simulated time (`frame_time_s`): [`Session::begin_frame`] applies the
//! frame's events and places the sphere and the camera from their keyframes, then
//! [`Session::advance`] runs the frame's steps, all at once or within a time budget (the
//! viewer). The viewer's inputs become events of the same timeline ([`Session::input`]), so
//! a recording of them replays the same simulation.
//!
//! The clock: frame k ends at k × `frame_time_s` of simulated time (within half a step), on
//! every backend, whatever the blow-up guard did: a frame runs until the simulated time
//! reaches its end, not for a count of steps, so a restore that goes back in time is made up
//! within the frame. Pauses and `reset` events hold or restart the clock.
//!
//! [`Session::run`] (`driver.rs`) is the one outer frame loop: `render`, `replay`, `export`,
//! `sim` and the demo hand it a [`FrameSink`] (PNGs, snapshots, meshes, stats).
//!
//! A session may own a [`Picture`] and draw each frame into a `wgpu::TextureView`
//! ([`Session::draw`]): `render`, `replay`, `export`, the viewer and the demo are only event
//! sources (a replay's timeline, a person's input, `--sphere-push`) and sinks (PNGs, mesh
//! files, a window) around this one frame loop.

mod driver;
pub mod picture;
pub mod replay;
mod scene_setup;
pub use scene_setup::resolution;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use glam::{Vec3, Vec3A};

use crate::body::{self, Body};
use crate::gpu::{GpuContext, GpuError};
use crate::render::camera::Camera;
use crate::scene::Scene;
use crate::sim::gpu::GpuSolver;
pub use crate::sim::{IntegratorKind, Simulation};
use crate::sim::{SphereObstacle, Summary};
pub use driver::{FrameSink, FromFrame, RunEnd};
pub use picture::{Picture, PictureKind, Snapshot, StageTimes};
pub use replay::{Backend, CameraKey, CutWhat, Event, ParamSet, Replay, Setup, SphereKey};

/// Fastest the viewer moves the sphere, m/s: at the bunny's time step a bead-spacing takes
/// about 20 steps, so a drag cannot carry the sphere through the body between two steps.
pub const MAX_SPHERE_SPEED: f32 = 2.0;

/// Most steps the GPU runs before the CPU's blow-up guard checks its state (also at the end
/// of every frame): a run that blows up on the GPU costs at most this many steps a halving.
pub const GPU_GUARD_STEPS: u64 = 256;

/// Most CPU steps run between two looks at the clock and at a signal to stop.
const CPU_CHUNK: u64 = 64;

/// What the open frame runs to.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Goal {
    /// No steps (paused).
    Rest,
    /// Until the simulated time is nearest this, s: the frame's end.
    Time(f64),
    /// Until this many steps in all (`export --steps`, `sim --steps`).
    Steps(u64),
}

/// `cut = "sphere"` (the C key) cuts springs with an end within this many sphere radii of
/// its centre: the sphere pushes beads out of itself, so the reach goes a little beyond it.
pub const CUT_REACH: f32 = 1.25;

impl Backend {
    /// Whether the model runs on the open adapter `ctx`: `cpu` never; `gpu` always; `auto`
    /// when `ctx` is a hardware adapter with what the solver needs (a software GPU such as
    /// lavapipe steps a body several times slower than the CPU path and shares its cores).
    /// Says why when `auto` stays on the CPU.
    pub fn simulates_on(self, ctx: &GpuContext) -> bool {
        match self {
            Backend::Cpu => false,
            Backend::Gpu => true,
            Backend::Auto => {
                let a = &ctx.adapter;
                if a.device_type == "Cpu" {
                    log::info!(
                        "backend auto: {} is a software adapter; simulating on the CPU",
                        a.name
                    );
                    return false;
                }
                match ctx.require(&crate::gpu::Needs::SOLVER) {
                    Ok(()) => true,
                    Err(e) => {
                        log::warn!("backend auto: {e}; simulating on the CPU");
                        false
                    }
                }
            }
        }
    }
}

/// The GPU context a backend choice simulates on (see [`Backend::simulates_on`]): `None` for
/// the CPU; `gpu` without any adapter is an error, `auto` the CPU with one line.
pub fn gpu_for(backend: Backend) -> Result<Option<Arc<GpuContext>>, GpuError> {
    // The CPU backend touches no GPU: making a context loads the drivers, which probe the
    // display (and complain on stderr where there is none).
    if backend == Backend::Cpu {
        return Ok(None);
    }
    let ctx = match (backend, GpuContext::new()) {
        (_, Ok(ctx)) => ctx,
        (Backend::Auto, Err(e)) => {
            log::warn!("backend auto: {e}; simulating on the CPU");
            return Ok(None);
        }
        (_, Err(e)) => return Err(e),
    };
    Ok(backend.simulates_on(&ctx).then(|| Arc::new(ctx)))
}

/// The scene's body, built, with one log line of what was built.
pub fn build_logged(scene: &Scene) -> Result<body::Body, body::BuildError> {
    let built = body::build(scene)?;
    log::info!(
        "built {} beads ({} springs) in {:.0} ms",
        built.report.beads,
        built.table.alive(),
        built.report.build_ms
    );
    Ok(built)
}

/// The velocity that drives a sphere at `center_m` at `speed_m_per_s` towards the centre
/// (the plain mean) of `positions`: `--sphere-push`'s direction (zero where they coincide).
pub fn push_velocity(center_m: Vec3A, positions: &[Vec3A], speed_m_per_s: f32) -> Vec3A {
    let n = positions.len().max(1) as f32;
    let centre = positions.iter().fold(Vec3A::ZERO, |a, p| a + *p) / n;
    (centre - center_m).normalize_or_zero() * speed_m_per_s
}

/// The CPU's blow-up guard on the state the GPU made: the state comes down into `sim`; one
/// that went wrong is replaced by the last good one (dt halved, or the run stopped where the
/// guard gives up) and the GPU starts again from it. Returns whether it went back.
fn guard_gpu(gpu: &mut GpuSolver, sim: &mut Simulation) -> anyhow::Result<bool> {
    gpu.download_into(sim).context("reading the GPU's state")?;
    if !(sim.guard.enabled && sim.guard_check()) {
        return Ok(false);
    }
    *gpu = GpuSolver::new(gpu.context().clone(), sim)?;
    Ok(true)
}

#[derive(Clone, Copy, Debug)]
struct SphereKeyAt {
    frame: u64,
    center: Vec3A,
    radius: f32,
}

/// The running scene: everything a frame needs but the pixels.
pub struct Session {
    pub setup: Setup,
    pub base_dir: Option<PathBuf>,
    pub scene: Scene,
    pub body: Body,
    /// What turns the physical fields of events into the solver's for this body.
    resolution: crate::body::units::Resolution,
    pub sim: Simulation,
    gpu: Option<GpuSolver>,
    /// The camera of the current frame.
    pub camera: Camera,
    /// Frames completed.
    pub frame: u64,
    /// Set by `pause` events: frames go on, the simulation does not.
    pub paused: bool,
    timeline: Vec<Event>,
    next_event: usize,
    sphere_keys: Vec<SphereKeyAt>,
    camera_keys: Vec<(u64, Camera)>,
    initial_sphere: Option<SphereObstacle>,
    steer: Option<Vec3A>,
    /// What the open frame runs to.
    goal: Goal,
    /// The simulated time at which the last completed frame ended, s.
    clock_s: f64,
    /// GPU steps since the blow-up guard last looked at the GPU's state.
    gpu_unchecked: u64,
    /// The sphere-faster-than-its-radius warning was given.
    warned_fast_sphere: bool,
    /// The step-longer-than-a-frame warning was given.
    warned_long_step: bool,
    open: bool,
    /// Every input given to [`Session::input`] (with its frame), when recording.
    pub recording: Option<Vec<Event>>,
    /// Snapshot markers of the frame begun last.
    pub snapshots: Vec<String>,
    /// Wall-clock ms spent stepping in the last completed frame.
    pub last_frame_sim_ms: f64,
    frame_sim_ms: f64,
    total_sim_ms: f64,
    gpu_steps: u64,
    /// Bumped whenever the GPU solver is made again (a picture's GPU volume reads its
    /// buffers).
    gpu_generation: u64,
    picture: Option<Picture>,
    step_progress: Option<crate::output::Progress>,
}

impl Session {
    /// Builds the scene of `setup` and starts it. `gpu` is where the model runs (see
    /// [`gpu_for`]); `base` is the folder scene files are relative to.
    pub fn new(
        setup: &Setup,
        base: Option<&Path>,
        gpu: Option<Arc<GpuContext>>,
    ) -> anyhow::Result<Self> {
        let scene = setup.load_scene(base)?;
        Self::with_scene(setup, base, scene, gpu)
    }

    /// A session of `scene` as given (a `--mesh` body, command-line overrides) rather
    /// than the one `setup` names; `setup` gives the rest (the frame time, `[params]`).
    pub fn with_scene(
        setup: &Setup,
        base: Option<&Path>,
        scene: Scene,
        gpu: Option<Arc<GpuContext>>,
    ) -> anyhow::Result<Self> {
        let body = build_logged(&scene)?;
        let resolution = scene_setup::resolution(&scene, &body);
        let mut sim = Simulation::for_scene(&scene, &body, scene.solver.integrator)?;
        if !setup.params.is_empty() {
            let mut p = sim.params;
            setup
                .params
                .apply(
                    &mut p,
                    &material_names(&scene),
                    &resolution,
                    || sim.body_density(),
                    || sim.liquid_body_density(),
                )
                .map_err(|m| anyhow::anyhow!("[params]: {m}"))?;
            if let Some(k) = setup.params.integrator {
                sim.set_integrator(k);
            }
            sim.set_params(p)?;
            sim.keep_params_on_reset();
            if let Some(c) = &mut sim.dt_choice
                && setup.params.dt_s.is_some()
            {
                c.dt_s = p.dt_s;
                c.source = "replay";
            }
        }
        let gpu = match gpu {
            Some(ctx) => {
                log::info!(
                    "simulating on the GPU: {} ({}, {})",
                    ctx.adapter.name,
                    ctx.adapter.backend,
                    ctx.adapter.device_type
                );
                Some(GpuSolver::new(ctx, &sim)?)
            }
            None => None,
        };
        Ok(Self {
            setup: setup.clone(),
            base_dir: base.map(Path::to_path_buf),
            camera: Camera::from(&scene.camera),
            initial_sphere: sim.params.sphere,
            scene,
            body,
            resolution,
            sim,
            gpu,
            frame: 0,
            paused: false,
            timeline: Vec::new(),
            next_event: 0,
            sphere_keys: Vec::new(),
            camera_keys: Vec::new(),
            steer: None,
            goal: Goal::Rest,
            clock_s: 0.0,
            gpu_unchecked: 0,
            warned_fast_sphere: false,
            warned_long_step: false,
            open: false,
            recording: None,
            snapshots: Vec::new(),
            last_frame_sim_ms: 0.0,
            frame_sim_ms: 0.0,
            total_sim_ms: 0.0,
            gpu_steps: 0,
            gpu_generation: 0,
            picture: None,
            step_progress: None,
        })
    }

    /// A session that plays `replay`'s events.
    pub fn for_replay(replay: &Replay, gpu: Option<Arc<GpuContext>>) -> anyhow::Result<Self> {
        let mut s = Self::new(&replay.setup, replay.base_dir.as_deref(), gpu)?;
        for e in &replay.events {
            s.schedule(e.clone());
        }
        Ok(s)
    }

    /// Moves the model onto the GPU `ctx` from the state and parameters it has now (a
    /// session made on the CPU and then set up, as `sim` does).
    pub fn attach_gpu(&mut self, ctx: Arc<GpuContext>) -> anyhow::Result<()> {
        self.gpu = Some(GpuSolver::new(ctx, &self.sim)?);
        self.gpu_generation += 1;
        self.gpu_unchecked = 0;
        Ok(())
    }

    /// The GPU solver, when the model runs on the GPU.
    pub fn gpu(&self) -> Option<&GpuSolver> {
        self.gpu.as_ref()
    }

    /// Steps one frame takes at the current time step (the most; a frame runs to its time).
    pub fn steps_per_frame(&self) -> u64 {
        self.sim.substeps_per_frame(self.setup.frame_time_s) as u64
    }

    /// The simulated time and the steps taken, s, on the backend that runs the model.
    pub fn clock(&self) -> (f64, u64) {
        match &self.gpu {
            Some(g) => (g.time_s, g.steps),
            None => (self.sim.time_s, self.sim.steps),
        }
    }

    /// Steps the open frame still needs to reach its goal.
    fn steps_left(&self) -> u64 {
        let (time_s, steps) = self.clock();
        match self.goal {
            Goal::Rest => 0,
            Goal::Time(end_s) => {
                let dt = f64::from(self.sim.params.dt_s);
                let left = ((end_s - time_s) / dt).round();
                if left > 0.0 { left as u64 } else { 0 }
            }
            Goal::Steps(n) => n.saturating_sub(steps),
        }
    }

    /// Whether a frame has begun and not finished.
    pub fn frame_open(&self) -> bool {
        self.open
    }

    /// Puts an event on the timeline (after those already there for its frame).
    fn schedule(&mut self, e: Event) {
        let frame = e.frame.unwrap_or(self.frame);
        if let Some(s) = e.sphere {
            let radius = s.radius_m.unwrap_or_else(|| {
                self.sphere_keys
                    .iter()
                    .rev()
                    .find(|k| k.frame <= frame)
                    .map(|k| k.radius)
                    .or(self.sim.params.sphere.map(|s| s.radius_m))
                    .unwrap_or(0.1)
            });
            let at = self.sphere_keys.partition_point(|k| k.frame <= frame);
            self.sphere_keys.insert(
                at,
                SphereKeyAt {
                    frame,
                    center: s.center_m.into(),
                    radius,
                },
            );
        }
        if let Some(c) = e.camera {
            let base = self
                .camera_keys
                .iter()
                .rev()
                .find(|k| k.0 <= frame)
                .map_or(Camera::from(&self.scene.camera), |k| k.1);
            let cam = Camera {
                yaw_deg: c.yaw_deg.unwrap_or(base.yaw_deg),
                pitch_deg: c.pitch_deg.unwrap_or(base.pitch_deg),
                distance_m: c.distance_m.unwrap_or(base.distance_m),
                target: c.target_m.map_or(base.target, Vec3::from),
                fov_deg: base.fov_deg,
            };
            let at = self.camera_keys.partition_point(|k| k.0 <= frame);
            self.camera_keys.insert(at, (frame, cam));
        }
        let at = self.next_event
            + self.timeline[self.next_event..].partition_point(|t| t.frame.unwrap_or(0) <= frame);
        self.timeline.insert(at, e);
    }

    /// The frame an input given now takes effect at: the next frame to begin.
    pub fn input_frame(&self) -> u64 {
        self.frame + u64::from(self.open)
    }

    /// An input from a person (the viewer): scheduled at the next frame to begin, and
    /// recorded when recording.
    pub fn input(&mut self, mut e: Event) {
        e.frame = Some(self.input_frame());
        e.time_s = None;
        if let Some(r) = &mut self.recording {
            r.push(e.clone());
        }
        self.schedule(e);
    }

    /// Moves the sphere towards `target` from the next frame on, at most
    /// [`MAX_SPHERE_SPEED`]; the motion becomes sphere keyframes (recorded).
    pub fn steer_sphere(&mut self, target: Vec3A) {
        self.steer = Some(target);
    }

    /// Drives the sphere at `speed_m_per_s` towards the body's centre (see
    /// [`push_velocity`]) from the next frame to begin until frame `until`: two sphere
    /// keyframes on the timeline (`render --sphere-push`).
    pub fn push_sphere(&mut self, speed_m_per_s: f32, until: u64) -> anyhow::Result<()> {
        let Some(sphere) = self.sim.params.sphere else {
            anyhow::bail!("--sphere-push: scene `{}` has no sphere", self.scene.name);
        };
        let from = self.input_frame();
        let until = until.max(from + 1);
        let v = push_velocity(sphere.center_m, &self.sim.state.pos, speed_m_per_s);
        let span_s = (until - from) as f32 * self.frame_sim_time();
        for (frame, center) in [
            (from, sphere.center_m),
            (until, sphere.center_m + v * span_s),
        ] {
            self.schedule(Event {
                sphere: Some(SphereKey {
                    center_m: center.into(),
                    radius_m: Some(sphere.radius_m),
                }),
                ..Event::at(frame)
            });
        }
        Ok(())
    }

    /// Turns a pending steer into keyframes for the frame about to begin.
    fn apply_steer(&mut self) {
        let Some(target) = self.steer.take() else {
            return;
        };
        let Some(sphere) = self.sim.params.sphere else {
            return;
        };
        let f = self.frame;
        let now = self.sphere_at(f).map_or(sphere.center_m, |(c, _, _)| c);
        let reach = MAX_SPHERE_SPEED * self.frame_sim_time();
        let delta = target - now;
        if delta.length() < 1e-6 {
            return;
        }
        let next = now + delta.clamp_length_max(reach);
        if !self.sphere_keys.iter().any(|k| k.frame == f) {
            self.input(Event {
                sphere: Some(SphereKey {
                    center_m: now.into(),
                    radius_m: Some(sphere.radius_m),
                }),
                ..Event::at(f)
            });
        }
        let e = Event {
            frame: Some(f + 1),
            sphere: Some(SphereKey {
                center_m: next.into(),
                radius_m: Some(sphere.radius_m),
            }),
            ..Default::default()
        };
        if let Some(r) = &mut self.recording {
            r.push(e.clone());
        }
        self.schedule(e);
    }

    /// Simulated seconds one frame covers.
    fn frame_sim_time(&self) -> f32 {
        self.setup.frame_time_s
    }

    /// The sphere's centre, radius and velocity at the start of `frame` from the keyframes.
    fn sphere_at(&self, frame: u64) -> Option<(Vec3A, f32, Vec3A)> {
        let keys = &self.sphere_keys;
        if keys.is_empty() {
            return None;
        }
        let after = keys.partition_point(|k| k.frame <= frame);
        let before = after.checked_sub(1).map(|i| keys[i]).or_else(|| {
            self.initial_sphere.map(|s| SphereKeyAt {
                frame: 0,
                center: s.center_m,
                radius: s.radius_m,
            })
        });
        let next = keys.get(after).copied();
        match (before, next) {
            (Some(a), Some(b)) if b.frame > a.frame => {
                let t = (frame - a.frame) as f32 / (b.frame - a.frame) as f32;
                let span_s = (b.frame - a.frame) as f32 * self.frame_sim_time();
                Some((
                    a.center + (b.center - a.center) * t,
                    a.radius + (b.radius - a.radius) * t,
                    (b.center - a.center) / span_s,
                ))
            }
            (Some(a), _) => Some((a.center, a.radius, Vec3A::ZERO)),
            // No sphere before the first keyframe of a scene without one.
            (None, _) => None,
        }
    }

    fn camera_at(&self, frame: u64) -> Option<Camera> {
        let keys = &self.camera_keys;
        let after = keys.partition_point(|k| k.0 <= frame);
        let before = after.checked_sub(1).map(|i| keys[i]);
        match (before, keys.get(after)) {
            (Some(a), Some(b)) => {
                let t = (frame - a.0) as f32 / (b.0 - a.0) as f32;
                let lerp = |x: f32, y: f32| x + (y - x) * t;
                Some(Camera {
                    yaw_deg: lerp(a.1.yaw_deg, b.1.yaw_deg),
                    pitch_deg: lerp(a.1.pitch_deg, b.1.pitch_deg),
                    distance_m: lerp(a.1.distance_m, b.1.distance_m),
                    target: a.1.target.lerp(b.1.target, t),
                    fov_deg: a.1.fov_deg,
                })
            }
            (Some(a), None) => Some(a.1),
            (None, Some(_)) | (None, None) => None,
        }
    }

    /// Starts the next frame: its events, the sphere and the camera. Does nothing while a
    /// frame is open.
    pub fn begin_frame(&mut self) -> Result<(), anyhow::Error> {
        if self.open {
            return Ok(());
        }
        self.apply_steer();
        self.snapshots.clear();
        let f = self.frame;
        let (rebuild_gpu, mut params_changed) = self.apply_due_events()?;
        if let Some((center, radius, velocity)) = self.sphere_at(f) {
            self.sim.params.sphere = Some(SphereObstacle {
                center_m: center,
                radius_m: radius,
                velocity_m_per_s: velocity,
            });
            params_changed = true;
            if let Some(g) = &mut self.gpu {
                g.set_sphere_center(center);
            }
        }
        if let Some(c) = self.camera_at(f) {
            self.camera = c;
        }
        self.sync_gpu(rebuild_gpu, params_changed)?;
        self.warn_once();
        self.goal = if self.paused {
            Goal::Rest
        } else {
            Goal::Time(self.clock_s + f64::from(self.setup.frame_time_s))
        };
        self.frame_sim_ms = 0.0;
        self.open = true;
        Ok(())
    }

    /// Says once when a step is longer than a frame (frames then repeat a state until a
    /// step is due), and once when the sphere moves more than its radius in one step (it
    /// can then pass through a thin body between two steps without touching it).
    fn warn_once(&mut self) {
        let dt = self.sim.params.dt_s;
        if !self.warned_long_step && dt > self.setup.frame_time_s {
            self.warned_long_step = true;
            log::warn!(
                "frame {}: the time step ({dt} s) is longer than a frame ({} s): a frame ends at the step nearest its time, so some frames show the same state",
                self.frame,
                self.setup.frame_time_s
            );
        }
        let Some(s) = self.sim.params.sphere else {
            return;
        };
        let per_step = s.velocity_m_per_s.length() * self.sim.params.dt_s;
        if self.warned_fast_sphere || per_step <= s.radius_m || per_step.is_nan() {
            return;
        }
        self.warned_fast_sphere = true;
        log::warn!(
            "frame {}: the sphere moves {per_step:.3} m a step ({:.1} m/s), more than its radius ({} m): it can pass through the body without pushing it; move it slower or lower dt_s",
            self.frame,
            s.velocity_m_per_s.length(),
            s.radius_m
        );
    }

    /// Applies the timeline's events up to the current frame; returns whether the GPU
    /// solver must be rebuilt and whether the parameters changed.
    fn apply_due_events(&mut self) -> anyhow::Result<(bool, bool)> {
        let mut rebuild_gpu = false;
        let mut params_changed = false;
        while let Some(e) = self.timeline.get(self.next_event) {
            if e.frame.unwrap_or(0) > self.frame {
                break;
            }
            let e = e.clone();
            self.next_event += 1;
            self.apply(&e, &mut rebuild_gpu, &mut params_changed)?;
        }
        Ok((rebuild_gpu, params_changed))
    }

    /// Brings the GPU solver, when there is one, up to the CPU copy's edits.
    fn sync_gpu(&mut self, rebuild: bool, params_changed: bool) -> anyhow::Result<()> {
        if rebuild && let Some(g) = &self.gpu {
            let ctx = g.context().clone();
            self.gpu = Some(GpuSolver::new(ctx, &self.sim)?);
            self.gpu_generation += 1;
        } else if params_changed && let Some(g) = &mut self.gpu {
            g.set_params(&self.sim.params);
        }
        Ok(())
    }

    /// Ends a run of `self.frame` frames: applies the events scheduled at the frame that
    /// would come next (a replay's events at `frame = frames`) with no step after them, so
    /// a snapshot there (in [`Session::snapshots`]) sees the final state, and takes the
    /// camera from its keyframes for that frame. The sphere stays where the last step left
    /// it. Does nothing while a frame is open.
    pub fn end_frames(&mut self) -> anyhow::Result<()> {
        if self.open {
            return Ok(());
        }
        self.snapshots.clear();
        let (rebuild_gpu, params_changed) = self.apply_due_events()?;
        if let Some(c) = self.camera_at(self.frame) {
            self.camera = c;
        }
        self.picture_changed();
        self.sync_gpu(rebuild_gpu, params_changed)
    }

    /// What the picture shows changed: its volume or meshes are made again when drawn.
    fn picture_changed(&mut self) {
        if let Some(p) = &mut self.picture {
            p.mark_stale();
        }
    }

    fn apply(
        &mut self,
        e: &Event,
        rebuild_gpu: &mut bool,
        params_changed: &mut bool,
    ) -> anyhow::Result<()> {
        let names = material_names(&self.scene);
        if e.reset == Some(true) {
            self.sim.reset();
            self.clock_s = 0.0;
            *rebuild_gpu = true;
        }
        if let Some(set) = &e.set {
            let mut p = self.sim.params;
            set.apply(
                &mut p,
                &names,
                &self.resolution,
                || self.sim.body_density(),
                || self.sim.liquid_body_density(),
            )
            .map_err(|m| anyhow::anyhow!("frame {}: set: {m}", self.frame))?;
            if let Some(k) = set.integrator {
                if self.gpu.is_some() && !GpuSolver::supports(k) {
                    log::warn!("{k} runs on the CPU only; the GPU keeps its integrator");
                } else {
                    self.sim.set_integrator(k);
                    *rebuild_gpu |= self.gpu.is_some();
                }
            }
            self.sim.set_params(p)?;
            *params_changed = true;
        }
        if let Some(rate) = e.melt {
            let mut p = self.sim.params;
            p.melt_rate_per_s = rate;
            self.sim.set_params(p)?;
            *params_changed = true;
        }
        if let Some(what) = e.cut {
            match what {
                CutWhat::Sphere => {
                    if let Some(s) = self.sim.params.sphere {
                        self.sim
                            .cut_springs_near(s.center_m, s.radius_m * CUT_REACH);
                    }
                }
                CutWhat::All => {
                    self.sim.cut_all_springs();
                }
            }
            *rebuild_gpu = true;
        }
        if e.pause == Some(true) {
            self.paused = true;
        }
        if e.resume == Some(true) {
            self.paused = false;
        }
        if let Some(name) = &e.snapshot {
            self.snapshots.push(name.clone());
        }
        Ok(())
    }

    /// Runs the open frame's steps: all of them, or as many as fit in `budget` (at least
    /// one). Returns whether the frame is complete: its simulated time reached, checked by
    /// the blow-up guard. A signal to stop ends it with [`crate::output::Interrupted`].
    pub fn advance(&mut self, budget: Option<Duration>) -> Result<bool, anyhow::Error> {
        self.begin_frame()?;
        let t = Instant::now();
        let stopped = loop {
            if self.sim.halted().is_some() {
                break None;
            }
            if let Err(e) = crate::output::interrupted() {
                break Some(e);
            }
            let left = self.steps_left();
            if left == 0 {
                // The GPU's frame counts once the guard has seen it; a restore goes back in
                // time, and the frame goes on from there.
                if self.gpu.is_some() && self.gpu_unchecked > 0 {
                    self.check_gpu()?;
                    continue;
                }
                break None;
            }
            let unchecked = self.gpu_unchecked;
            let chunk = match &mut self.gpu {
                Some(g) => {
                    let most = if budget.is_some() {
                        16
                    } else {
                        GPU_GUARD_STEPS
                    };
                    let chunk = left.min(most).min(GPU_GUARD_STEPS - unchecked);
                    g.run(chunk)?;
                    chunk
                }
                None => {
                    let chunk = left.min(if budget.is_some() { 2 } else { CPU_CHUNK });
                    self.sim.run(chunk);
                    chunk
                }
            };
            if self.gpu.is_some() {
                self.gpu_steps += chunk;
                self.gpu_unchecked += chunk;
                if self.gpu_unchecked >= GPU_GUARD_STEPS {
                    self.check_gpu()?;
                }
            }
            self.progress_steps(chunk);
            if budget.is_some_and(|b| t.elapsed() >= b) {
                break None;
            }
        };
        self.picture_changed();
        self.frame_sim_ms += t.elapsed().as_secs_f64() * 1e3;
        if let Some(e) = stopped {
            return Err(e.into());
        }
        // The blow-up guard stopped the simulation: the frame stays open at the last good state.
        if let Some(why) = self.sim.halted() {
            anyhow::bail!("frame {}: {why}", self.frame);
        }
        if self.steps_left() > 0 || (self.gpu.is_some() && self.gpu_unchecked > 0) {
            return Ok(false);
        }
        // The guard checks every state it sees; without it, a last look per frame.
        if !self.sim.guard.enabled && !self.sim.finite() {
            anyhow::bail!(
                "frame {}: the simulation blew up (positions are not finite)",
                self.frame
            );
        }
        self.clock_s = match self.goal {
            Goal::Time(end_s) => end_s,
            Goal::Rest | Goal::Steps(_) => self.clock_s.max(self.clock().0),
        };
        self.goal = Goal::Rest;
        self.last_frame_sim_ms = self.frame_sim_ms;
        self.total_sim_ms += self.frame_sim_ms;
        self.frame += 1;
        self.open = false;
        Ok(true)
    }

    /// The CPU's blow-up guard on the GPU's state (see [`guard_gpu`]).
    fn check_gpu(&mut self) -> anyhow::Result<()> {
        let Some(g) = &mut self.gpu else {
            return Ok(());
        };
        self.gpu_unchecked = 0;
        if !guard_gpu(g, &mut self.sim)? {
            return Ok(());
        }
        self.gpu_generation += 1;
        if self.sim.guard.restores <= crate::sim::blowup_guard::LOGGED_RESTORES {
            log::warn!(
                "frame {}: the GPU simulation blew up; back to step {} with dt = {:e} s",
                self.frame,
                self.sim.steps,
                self.sim.params.dt_s
            );
        }
        Ok(())
    }

    /// Counts `n` steps on the step progress, when one is shown ([`Session::show_step_progress`]).
    fn progress_steps(&mut self, n: u64) {
        if let Some(p) = &mut self.step_progress {
            p.inc(n);
        }
    }

    /// Shows progress in steps (`sim`: one long frame of many steps) on stderr.
    pub fn show_step_progress(&mut self, what: &str, total: u64) {
        self.step_progress = Some(crate::output::Progress::new(what, total));
    }

    /// Runs one whole frame.
    pub fn step_frame(&mut self) -> anyhow::Result<()> {
        self.advance(None).map(|_| ())
    }

    /// Runs one whole frame of exactly `steps` more steps instead of the frame time's
    /// (`export --steps`, `sim --steps`): a step the guard went back over is made again, so
    /// the steps taken in all grow by `steps`. None while paused.
    pub fn step_frame_of(&mut self, steps: u64) -> anyhow::Result<()> {
        self.begin_frame()?;
        if !self.paused {
            self.goal = Goal::Steps(self.clock().1 + steps);
        }
        self.step_frame()
    }

    /// The heading of [`Session::stats_row`].
    pub const STATS_HEADER: &'static str = "frame,sim_time_s,steps,springs_alive,springs_cut,kinetic_energy_j,spring_energy_j,centroid_x_m,centroid_y_m,centroid_z_m,sphere_x_m,sphere_y_m,sphere_z_m,paused,ms_sim";

    /// One line of stats.csv for the frame completed last; every column but `ms_sim` is a
    /// function of the simulation alone.
    pub fn stats_row(&self) -> String {
        let s = &self.sim;
        let c = s.centroid();
        // No sphere: empty fields, not NaN.
        let sp = s.params.sphere.map_or_else(
            || ",,".to_string(),
            |s| {
                format!(
                    "{:.7},{:.7},{:.7}",
                    s.center_m.x, s.center_m.y, s.center_m.z
                )
            },
        );
        format!(
            "{},{:.9},{},{},{},{:.9e},{:.9e},{:.9},{:.9},{:.9},{sp},{},{:.3}",
            self.frame,
            s.time_s,
            s.steps,
            s.table().alive(),
            s.springs_cut,
            s.kinetic_energy(),
            s.spring_energy(),
            c[0],
            c[1],
            c[2],
            u8::from(self.paused),
            self.last_frame_sim_ms
        )
    }

    /// The JSON summary (the same fields as `springbead sim`).
    pub fn summary(&mut self) -> Summary {
        let mut s = self.sim.summary_with_bound();
        s.materials = self
            .scene
            .materials
            .iter()
            .zip(&self.sim.params.materials)
            .map(|(m, p)| crate::sim::MaterialSummary {
                name: m.name.clone(),
                mass_kg: f64::from(p.mass_kg),
            })
            .collect();
        if let Some(g) = &self.gpu {
            s.backend = "gpu".into();
            s.adapter = Some(g.adapter().clone());
            s.ms_per_step = self.total_sim_ms / self.gpu_steps.max(1) as f64;
        }
        s
    }

    /// The state as `state.bin` holds it (doc/formats.md), for byte-for-byte comparisons of
    /// runs and for other tools: little-endian f32 positions (N x 3, m), f32 velocities
    /// (N x 3, m/s), then u32 spring partners (N x K, bead by bead, slot by slot, K the
    /// summary's `partner_slots`; an empty or cut slot is [`crate::model::NO_PARTNER`]).
    pub fn state_bytes(&self) -> Vec<u8> {
        let (state, table) = (&self.sim.state, self.sim.table());
        let n = state.pos.len();
        let mut out = Vec::with_capacity(n * (6 + table.width) * 4);
        for v in state.pos.iter().chain(&state.vel) {
            for c in v.to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        // The table keeps groups of beads interleaved (and padded); the file is row by row.
        for i in 0..n {
            for slot in table.row(i) {
                out.extend_from_slice(&table.partner[slot].to_le_bytes());
            }
        }
        out
    }

    /// Starts a take: the body goes back to its start (frame 0) and the parameters as they
    /// are now become the take's first events, so that the recording replays from a fresh
    /// build of the same setup.
    pub fn start_recording(&mut self) -> anyhow::Result<()> {
        let p = self.sim.params;
        let kind = self.sim.integrator();
        self.sim.reset();
        self.frame = 0;
        self.clock_s = 0.0;
        self.goal = Goal::Rest;
        self.open = false;
        self.paused = false;
        self.steer = None;
        self.timeline.clear();
        self.next_event = 0;
        self.sphere_keys.clear();
        self.camera_keys.clear();
        self.recording = Some(Vec::new());
        let mut events: Vec<Event> = self
            .scene
            .materials
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let mp = p.materials[i];
                Event {
                    set: Some(ParamSet {
                        material: Some(m.name.clone()),
                        stiffness_n_per_m: Some(mp.stiffness_n_per_m),
                        damping_n_s_per_m: Some(mp.damping_n_s_per_m),
                        strain_threshold: Some(mp.strain_threshold),
                        mass_kg: Some(mp.mass_kg),
                        viscosity_n_s_per_m: Some(mp.viscosity_n_s_per_m),
                        liquid_pressure_n: Some(mp.liquid_pressure_n),
                        liquid_near_pressure_n: Some(mp.liquid_near_pressure_n),
                        liquid_rest_density: Some(crate::scene::RestDensity::Value(
                            mp.liquid_rest_density,
                        )),
                        ..Default::default()
                    }),
                    ..Default::default()
                }
            })
            .collect();
        events.push(Event {
            set: Some(ParamSet {
                pressure_n_m: Some(p.pressure_n_m),
                rest_density: Some(crate::scene::RestDensity::Value(p.rest_density)),
                drag_n_s_per_m: Some(p.drag_n_s_per_m),
                melt_rate_per_s: Some(p.melt_rate_per_s),
                gravity_m_s2: Some(p.gravity_m_s2.into()),
                dt_s: Some(p.dt_s),
                cutting: Some(p.cutting),
                floor_friction: p.floor.map(|f| f.friction),
                sphere_radius_m: p.sphere.map(|s| s.radius_m),
                integrator: Some(kind),
                ..Default::default()
            }),
            ..Default::default()
        });
        for e in events {
            self.input(e);
        }
        if let Some(g) = &self.gpu {
            let ctx = g.context().clone();
            self.gpu = Some(GpuSolver::new(ctx, &self.sim)?);
            self.gpu_generation += 1;
        }
        self.picture_changed();
        Ok(())
    }

    /// Stops recording; returns the take.
    pub fn stop_recording(&mut self) -> Option<Replay> {
        let r = self.recorded();
        self.recording = None;
        r
    }

    /// The recording so far as a replay of `frames` frames (the frames played so far).
    pub fn recorded(&self) -> Option<Replay> {
        let events = self.recording.clone()?;
        Some(Replay {
            setup: self.setup.clone(),
            frames: self
                .frame
                .max(events.iter().filter_map(|e| e.frame).max().unwrap_or(0))
                .max(1),
            events,
            base_dir: self.base_dir.clone(),
        })
    }
}

fn material_names(scene: &Scene) -> Vec<String> {
    scene.materials.iter().map(|m| m.name.clone()).collect()
}
