//! The window: winit's `ApplicationHandler`, the surface, egui, and one frame per redraw.
//!
//! Each redraw draws the newest finished simulated frame into an offscreen target (the
//! same frame code as the headless commands) when it changed: at the adaptive quality's
//! scale, into the target's top-left part. egui paints the panel into a transparent
//! overlay, again only when the panel's picture changed. One pass (`blit`) stretches the
//! drawn part over the window and lays the overlay on it. A screenshot runs that pass into
//! an offscreen target and reads it back, so it is exactly what the window shows.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use super::script::{FrameRecord, Script};
use super::{AdaptiveQuality, Viewer};
use crate::gpu::stages::{Stage, pipeline_layout};
use crate::gpu::{GpuContext, GpuError};
use crate::render::{
    BlitUniforms, FORMAT, LINEAR_FORMAT, Offscreen, RenderSettings, color_pass, save_png,
};
use crate::session::{Picture, PictureKind, Replay, Session, Setup};

/// Shortest time between two redraws: the window draws at most 60 frames a second, and
/// leaves the rest of the machine to the simulation.
pub(super) const MIN_FRAME: Duration = Duration::from_micros(16_667);
/// Without input the panel runs (and its stats are written) at least this often; in
/// between, a redraw shows the panel painted before (egui's layout alone costs a software
/// GPU's machine milliseconds a frame).
const PANEL_REFRESH: Duration = Duration::from_millis(250);
/// Longest the panel waits for the session before it leaves the panel as it was.
const PANEL_LOCK_WAIT: Duration = Duration::from_millis(2);
/// The overlay's format: egui paints sRGB-space colour into a plain texture.
const OVERLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// What `springbead view` was asked for.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    pub setup: Setup,
    pub base: Option<PathBuf>,
    /// Play this replay instead of the setup.
    pub replay: Option<Replay>,
    /// Draw this many frames, then exit (0: run until the window closes). Each of them
    /// simulates one whole frame ([`Viewer::whole_frames`]), so the run ends at simulated
    /// frame N however fast the machine is.
    pub exit_after_frames: u64,
    /// Save the last frame here when exiting after N frames.
    pub screenshot: Option<PathBuf>,
    pub size: (u32, u32),
    /// Live (not with `exit_after_frames`): hold the frame rate by the render quality.
    pub adaptive_quality: bool,
    /// A scripted live run (`bench interactive`): its phases set the frames drawn and the
    /// quality; every frame is recorded.
    pub script: Option<Script>,
}

/// What a run of the window leaves: the frames a script recorded, and its adapter.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    pub frames: Vec<FrameRecord>,
    pub adapter: String,
}

/// Opens the window and runs until it closes.
pub fn run(opts: ViewOptions) -> anyhow::Result<RunReport> {
    let event_loop = EventLoop::new().map_err(|e| {
        let headless = "or run headless with `springbead render` or `springbead replay`";
        let no_display = ["DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"]
            .iter()
            .all(|v| std::env::var_os(v).is_none());
        if no_display {
            anyhow::anyhow!(
                "cannot open a window: there is no display (DISPLAY and WAYLAND_DISPLAY are not set); start a virtual one with `Xvfb :99 -screen 0 1920x1080x24 &` and `export DISPLAY=:99` (Debian: apt-get install xvfb), {headless}"
            )
        } else {
            // winit's OS errors begin with its own source path: keep only what went wrong.
            let text = e.to_string();
            let what = text.split_once(": ").map_or(text.as_str(), |(_, w)| w);
            anyhow::anyhow!("cannot open a window ({what}), {headless}")
        }
    })?;
    let mut app = App {
        opts,
        gfx: None,
        error: None,
    };
    let start = Instant::now();
    event_loop
        .run_app(&mut app)
        .context("the window's event loop failed")?;
    let mut report = RunReport::default();
    if let Some(g) = &mut app.gfx {
        let frames = g.viewer.frames_drawn();
        let secs = start.elapsed().as_secs_f64();
        let s = &g.viewer.stats;
        let pace = g.viewer.pace_over_run().map_or_else(
            || "no simulated frame".to_string(),
            |p| {
                format!(
                    "real time ×{:.3} ({:.0} steps/s; steps {:.2} ms × {} per {:.1} ms frame{})",
                    p.real_time_factor,
                    p.steps_per_s,
                    p.step_ms,
                    p.steps_per_frame,
                    p.frame_s * 1e3,
                    p.step_limit()
                        .map_or(String::new(), |l| format!(": at most ×{l:.3}"))
                )
            },
        );
        log::info!(
            "drew {frames} frames in {secs:.1} s, simulated frame {} ({:.1} fps over the run, {:.1} fps over the last second; {pace}; last frame: tick {:.1} ms, volume {:.1} ms, gradient {:.1} ms, slices {:.1} ms, panel {:.1} ms, to the window {:.1} ms; render scale {:.2}, {} slices)",
            g.viewer.shown.frame,
            frames as f64 / secs.max(1e-9),
            s.fps,
            s.ms_sim,
            s.ms_upload,
            s.ms_gradient,
            s.ms_slices,
            s.ms_ui,
            s.ms_present,
            g.viewer.quality.render_scale(),
            g.viewer.quality.slices(g.viewer.settings.slices),
        );
        report.frames = std::mem::take(&mut g.records);
        report.adapter = format!("{} ({})", g.ctx.adapter.name, g.ctx.adapter.backend);
    }
    match app.error {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

struct App {
    opts: ViewOptions,
    gfx: Option<Gfx>,
    error: Option<anyhow::Error>,
}

struct Gfx {
    window: Arc<Window>,
    instance: wgpu::Instance,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: Arc<GpuContext>,
    /// What the volume is drawn into (at full quality all of it, else its top-left part),
    /// or, while the volume is drawn smaller, the sphere and the floor at full resolution.
    frame: Offscreen,
    /// The volume drawn smaller, over transparent (laid over `frame` by the blit).
    layer: Offscreen,
    /// The panel, transparent elsewhere.
    overlay: Overlay,
    blit: Blit,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    /// What the overlay holds (`None`: nothing yet, or made again since).
    painted: Option<Vec<egui::ClippedPrimitive>>,
    /// An event egui wants to see came since the panel last ran.
    ui_input: bool,
    /// When the panel runs next without input (what egui asked for, at most
    /// [`PANEL_REFRESH`] away).
    ui_due: Option<Instant>,
    viewer: Viewer,
    /// When the last redraw began.
    last_redraw: Option<Instant>,
    script: Option<Script>,
    records: Vec<FrameRecord>,
}

/// The adaptive quality a window on `ctx` starts with: on a software adapter from the
/// lowest level, on a hardware one from full quality; or off.
pub(super) fn adaptive(on: bool, ctx: &GpuContext) -> AdaptiveQuality {
    match (on, ctx.adapter.device_type.as_str()) {
        (false, _) => AdaptiveQuality::off(),
        (true, "Cpu") => AdaptiveQuality::from_lowest(),
        (true, _) => AdaptiveQuality::default(),
    }
}

/// What a redraw did to the frame target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum VolumeWork {
    /// Nothing: the window shows the frame drawn before.
    None,
    /// Made a new state's volume, to draw next frame.
    Prepared,
    /// Drew the slices.
    Drawn,
}

/// A window-sized texture egui paints the panel into.
struct Overlay {
    view: wgpu::TextureView,
    /// Left of this column of pixels the overlay is transparent.
    left_px: u32,
}

impl Overlay {
    fn new(ctx: &GpuContext, width: u32, height: u32) -> Self {
        let texture = crate::render::texture_2d(
            &ctx.device,
            "panel overlay",
            (width, height),
            OVERLAY_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            &[],
        );
        Self {
            view: texture.create_view(&Default::default()),
            left_px: width,
        }
    }
}

/// The `blit` stage: a pipeline for the window's surface, one for screenshots.
struct Blit {
    layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    sampler: wgpu::Sampler,
    surface_format: wgpu::TextureFormat,
    /// With the overlay and without, then the same layered, then the same where the layer
    /// is clear ([`Blit::run`]), for the surface and for a screenshot.
    to_surface: [wgpu::RenderPipeline; 6],
    to_offscreen: [wgpu::RenderPipeline; 6],
    offscreen_format: wgpu::TextureFormat,
}

impl Blit {
    fn new(ctx: &GpuContext, surface: wgpu::TextureFormat) -> Result<Self, GpuError> {
        let d = &ctx.device;
        let stage = Stage::find(crate::render::stages::STAGES, "blit")?;
        let layout = stage.bind_group_layout(d, 0, false)?;
        let uniforms = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("blit uniforms"),
            size: std::mem::size_of::<BlitUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let sampler = d.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        // A screenshot is written through the offscreen target's plain view where there is
        // one (no conversion), else through its sRGB view.
        let offscreen_format = if ctx.has(wgpu::DownlevelFlags::VIEW_FORMATS) {
            LINEAR_FORMAT
        } else {
            FORMAT
        };
        Ok(Self {
            to_surface: blit_pipelines(ctx, &layout, surface)?,
            to_offscreen: blit_pipelines(ctx, &layout, offscreen_format)?,
            surface_format: surface,
            offscreen_format,
            layout,
            uniforms,
            sampler,
        })
    }

    /// The drawn part of `frame` (at `scale`) and the overlay, into `target`: the
    /// window's surface, or else an offscreen target's view in `offscreen_format`. The
    /// overlay is read only right of its left edge. With `layer` (the volume drawn apart,
    /// at `scale`, and the pixels it may cover), `frame` holds the solids at full
    /// resolution and the layer is laid over them there; elsewhere the solids are copied.
    #[expect(
        clippy::too_many_arguments,
        reason = "one pass's inputs, each distinct"
    )]
    fn run(
        &self,
        ctx: &GpuContext,
        frame: &Offscreen,
        layer: Option<(&Offscreen, [u32; 4])>,
        scale: f32,
        overlay: &Overlay,
        target: &wgpu::TextureView,
        to_surface: bool,
    ) -> Result<(), GpuError> {
        let left = overlay.left_px.min(frame.width);
        let (source, srgb_source) = match &frame.linear_view {
            Some(v) => (v, false),
            None => (&frame.view, true),
        };
        // The layer is read the same way as the frame.
        let layer_view = layer.map_or(source, |(l, _)| {
            if srgb_source {
                &l.view
            } else {
                l.linear_view.as_ref().unwrap_or(&l.view)
            }
        });
        let (pipelines, format) = if to_surface {
            (&self.to_surface, self.surface_format)
        } else {
            (&self.to_offscreen, self.offscreen_format)
        };
        let u = BlitUniforms::new(
            frame.width,
            frame.height,
            scale,
            srgb_source,
            format.is_srgb(),
        );
        ctx.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));
        let bind = Stage::find(crate::render::stages::STAGES, "blit")?.bind_group(
            &ctx.device,
            0,
            false,
            &self.layout,
            &[
                ("u", self.uniforms.as_entire_binding()),
                ("frame", wgpu::BindingResource::TextureView(source)),
                ("linear", wgpu::BindingResource::Sampler(&self.sampler)),
                ("overlay", wgpu::BindingResource::TextureView(&overlay.view)),
                ("layer", wgpu::BindingResource::TextureView(layer_view)),
            ],
        )?;
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = color_pass(&mut enc, "blit", target, wgpu::Color::BLACK);
            pass.set_bind_group(0, &bind, &[]);
            let (fw, fh) = (frame.width, frame.height);
            // Left of the panel and under it; layered, the solids everywhere and then the
            // layer laid over them where it covers anything.
            for (with_panel, x0, x1) in [(false, 0, left), (true, left, fw)] {
                let k = usize::from(!with_panel);
                let draws = match layer {
                    None => vec![(k, [x0, 0, x1, fh])],
                    // The layer over the solids where it covers anything; the solids alone
                    // around that (where the volume fills most of the picture, all of it
                    // is laid over: one pass, not five).
                    Some((_, c)) => {
                        let [a, b] = [c[0].clamp(x0, x1), c[1].min(fh)];
                        let [cx, d] = [c[2].clamp(a, x1), c[3].clamp(b, fh)];
                        let covered = u64::from(cx - a) * u64::from(d - b);
                        let whole = u64::from(x1 - x0) * u64::from(fh);
                        if 2 * covered > whole {
                            vec![(2 + k, [x0, 0, x1, fh])]
                        } else {
                            vec![
                                (2 + k, [a, b, cx, d]),
                                (4 + k, [x0, 0, x1, b]),
                                (4 + k, [x0, d, x1, fh]),
                                (4 + k, [x0, b, a, d]),
                                (4 + k, [cx, b, x1, d]),
                            ]
                        }
                    }
                };
                for (p, [a, b, c, d]) in draws {
                    if c > a && d > b {
                        pass.set_scissor_rect(a, b, c - a, d - b);
                        pass.set_pipeline(&pipelines[p]);
                        pass.draw(0..3, 0..1);
                    }
                }
            }
        }
        ctx.queue.submit([enc.finish()]);
        Ok(())
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match Gfx::new(event_loop, &self.opts) {
            Ok(g) => self.gfx = Some(g),
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(g) = &mut self.gfx else {
            return;
        };
        let response = g.egui_state.on_window_event(&g.window, &event);
        // egui asks to repaint on every redraw request too: only other events are input.
        g.ui_input |= response.repaint && !matches!(event, WindowEvent::RedrawRequested);
        match &event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Err(e) = g.resize(size.width, size.height) {
                    self.error = Some(e);
                    event_loop.exit();
                }
            }
            WindowEvent::RedrawRequested => match g.redraw() {
                Ok(()) => {
                    let n = match &g.script {
                        Some(s) => s.frames(),
                        None => self.opts.exit_after_frames,
                    };
                    if n > 0 && g.viewer.frames_drawn() >= n {
                        if let Some(path) = &self.opts.screenshot
                            && let Err(e) = g.screenshot(path)
                        {
                            self.error = Some(e);
                        }
                        event_loop.exit();
                    }
                }
                Err(e) => {
                    self.error = Some(e);
                    event_loop.exit();
                }
            },
            WindowEvent::KeyboardInput { event: key, .. } => {
                if key.state == ElementState::Pressed
                    && !response.consumed
                    && !g.egui_ctx.egui_wants_keyboard_input()
                    && let Some(a) = g.viewer.controls.key(&key.logical_key)
                {
                    g.viewer.act(a);
                }
            }
            _ => {
                let pointer_free = !response.consumed && !g.egui_ctx.egui_is_using_pointer();
                let over_panel = g.egui_ctx.is_pointer_over_egui();
                if pointer_free && !over_panel || !is_press(&event) {
                    let size = (g.config.width, g.config.height);
                    let sphere = g.viewer.sphere();
                    let before = g.viewer.camera;
                    let mut camera = before;
                    let moved = g
                        .viewer
                        .controls
                        .window_event(&event, size, &mut camera, sphere);
                    if camera != before {
                        g.viewer.camera = camera;
                        g.viewer.dirty = true;
                    }
                    if let Some(t) = moved {
                        g.viewer.steer(t);
                    }
                }
            }
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(g) = &self.gfx {
            // With adaptive quality, no faster than its target: what a frame leaves of it
            // goes to the simulation and the display server, not to a frame no one needs.
            let q = &g.viewer.quality;
            let min = if q.on {
                MIN_FRAME.max(Duration::from_secs_f32(q.target_ms.max(1.0) / 1e3))
            } else {
                MIN_FRAME
            };
            match g.last_redraw.map(|t| t + min) {
                Some(next) if Instant::now() < next => {
                    event_loop.set_control_flow(ControlFlow::WaitUntil(next));
                }
                _ => {
                    event_loop.set_control_flow(ControlFlow::Wait);
                    g.window.request_redraw();
                }
            }
        }
    }
}

/// The viewer of `opts` on `ctx`, drawing `size` frames: the session (at the count that
/// keeps real time on a software GPU, see [`super::resolution`]), its simulation's workers
/// and the adaptive quality. The window and the headless bench share it.
pub(super) fn start_viewer(
    opts: &ViewOptions,
    ctx: &Arc<GpuContext>,
    (w, h): (u32, u32),
) -> anyhow::Result<Viewer> {
    let backend = opts
        .replay
        .as_ref()
        .map_or(opts.setup.backend, |r| r.setup.backend);
    let sim_gpu = backend.simulates_on(ctx).then(|| ctx.clone());
    let whole_frames = opts.exit_after_frames > 0 && opts.script.is_none();
    // Beside a software GPU the simulation gets half the cores (the rasterizer runs on
    // them too); beside a hardware one all but the window's.
    let software = ctx.adapter.device_type == "Cpu";
    let sim_threads = if software {
        super::live::software_gpu_threads(super::live::cores())
    } else {
        super::live::default_threads()
    };
    // On a software GPU a scene that keeps its material at any count starts at the
    // largest count that keeps real time here (unless the count was given, or the run
    // is a replay, or whole frames, whose frames must not depend on this machine).
    let mut setup = opts.setup.clone();
    let mut fit = None;
    if software
        && sim_gpu.is_none()
        && opts.replay.is_none()
        && setup.beads.is_none()
        && !whole_frames
    {
        let scene = setup.load_scene(opts.base.as_deref())?;
        if scene.same_material_at_any_count() {
            let f = super::resolution::fit(&setup, opts.base.as_deref(), sim_threads)?;
            if f.reduced() {
                setup.beads = Some(f.chosen.beads);
            }
            fit = Some(f);
        }
    }
    let mut session = match &opts.replay {
        Some(r) => Session::for_replay(r, sim_gpu)?,
        None => Session::new(&setup, opts.base.as_deref(), sim_gpu)?,
    };
    if let Some((speed, until)) = opts.script.as_ref().and_then(|s| s.sphere_push) {
        session.push_sphere(speed, until)?;
    }
    let mut viewer = Viewer::new(session);
    viewer.whole_frames = whole_frames;
    viewer.sim_threads = sim_threads;
    viewer.fit = fit;
    viewer.picture = Some(Picture::new(ctx.clone(), PictureKind::Slices, w, h)?);
    viewer.window_gpu = Some(ctx.clone());
    viewer.quality = adaptive(opts.adaptive_quality && !whole_frames, ctx);
    Ok(viewer)
}

/// Brings the frame target up to the newest finished frame, the camera and the
/// settings (at the adaptive quality's scale and slice count). A new state's volume is
/// made in one frame and drawn in the next while the quality is below full (a slow
/// GPU: neither frame then costs both); at full quality, or with whole frames, both
/// happen at once.
pub(super) fn draw_volume(
    v: &mut Viewer,
    frame: &Offscreen,
    layer: &Offscreen,
) -> anyhow::Result<VolumeWork> {
    let scale = v.quality.render_scale();
    let settings = RenderSettings {
        slices: v.quality.slices(v.settings.slices),
        render_scale: scale,
        ..v.settings
    };
    let Some(pic) = &mut v.picture else {
        return Ok(VolumeWork::None);
    };
    v.stats.ms_upload = 0.0;
    v.stats.ms_gradient = 0.0;
    v.stats.ms_slices = 0.0;
    // A volume made and not drawn yet is drawn before a newer one is made.
    let draw_pending = v.dirty || settings != v.drawn_with;
    if std::mem::take(&mut v.new_state) {
        let pipelined = !v.whole_frames && v.quality.level() < 1.0;
        if pipelined && draw_pending {
            v.new_state = true;
        } else {
            let [upload, gradient] = pic.prepare_volume(&v.shown)?;
            v.stats.ms_upload = upload;
            v.stats.ms_gradient = gradient;
            v.dirty = true;
            if pipelined {
                return Ok(VolumeWork::Prepared);
            }
        }
    }
    if !(std::mem::take(&mut v.dirty) || settings != v.drawn_with) {
        return Ok(VolumeWork::None);
    }
    v.stats.ms_slices = pic.draw_volume(&frame.view, Some(&layer.view), &v.camera, &settings)?;
    v.drawn_with = settings;
    Ok(VolumeWork::Drawn)
}

/// The scripted run's record of the frame `v` just drew (`frame_ms`: since the one before;
/// `records`: those of the frames before).
pub(super) fn record(
    v: &Viewer,
    script: &Script,
    records: &[FrameRecord],
    frame_ms: f64,
) -> FrameRecord {
    let snap = &v.shown;
    let n = snap.pos.len().max(1) as f64;
    let sum = snap.pos.iter().fold([0.0f64; 3], |a, p| {
        [a[0] + p.x as f64, a[1] + p.y as f64, a[2] + p.z as f64]
    });
    let phase = script.phase_of(v.frames_drawn().saturating_sub(1));
    // A phase's first frame: its own time (the interval spans the phase change).
    let first_of_phase = records.last().is_none_or(|r| r.phase != phase);
    FrameRecord {
        phase,
        frame_ms: if first_of_phase {
            v.stats.ms_frame
        } else {
            frame_ms
        },
        render_scale: v.quality.render_scale(),
        slices: v.quality.slices(v.settings.slices),
        wall_s: v.started_s(),
        sim_frame: snap.frame,
        sim_s: snap.time_s,
        steps: snap.steps,
        step_ms: snap.frame_sim_ms / snap.steps_per_frame.max(1) as f64,
        steps_per_frame: snap.steps_per_frame,
        centroid_m: sum.map(|c| (c / n) as f32),
        sphere_m: snap.params.sphere.map(|s| s.center_m.to_array()),
        stages_ms: {
            let st = &v.stats;
            [
                st.ms_sim,
                st.ms_upload,
                st.ms_gradient,
                st.ms_slices,
                st.ms_ui,
                st.ms_present,
            ]
        },
    }
}

/// A scripted frame's phase settings: the quality on or off, the camera's turn.
pub(super) fn begin_phase_frame(v: &mut Viewer, script: &Script, ctx: &GpuContext) {
    let phase = script.phases[script.phase_of(v.frames_drawn())];
    if v.quality.on != phase.adaptive {
        v.quality = adaptive(phase.adaptive, ctx);
        v.dirty = true;
    }
    if phase.orbit_deg != 0.0 {
        v.camera.yaw_deg += phase.orbit_deg;
        v.dirty = true;
    }
}

/// Whether an event starts a press (those over the panel belong to the panel).
fn is_press(e: &WindowEvent) -> bool {
    matches!(
        e,
        WindowEvent::MouseInput {
            state: ElementState::Pressed,
            ..
        } | WindowEvent::MouseWheel { .. }
    )
}

impl Gfx {
    fn new(event_loop: &ActiveEventLoop, opts: &ViewOptions) -> anyhow::Result<Self> {
        let attrs = Window::default_attributes()
            .with_title("springbead")
            .with_inner_size(winit::dpi::PhysicalSize::new(opts.size.0, opts.size.1));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .context("cannot create the window")?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                Box::new(event_loop.owned_display_handle()),
            ));
        let surface = instance
            .create_surface(window.clone())
            .context("cannot draw into the window")?;
        // Vulkan, Metal or DX12 before GL; WGPU_BACKEND and WGPU_ADAPTER_NAME choose.
        let adapter = GpuContext::choose_adapter(&instance, Some(&surface))
            .map_err(|e| anyhow::anyhow!("cannot draw into the window: {e}"))?;
        let ctx = Arc::new(GpuContext::open(&adapter)?);
        log::info!(
            "window on {} ({}, {})",
            ctx.adapter.name,
            ctx.adapter.backend,
            ctx.adapter.device_type
        );
        // The surface's own formats: a plain 8-bit one if any, which the blit writes the
        // frame's sRGB-encoded bytes into as they are (no conversion on a software GPU's
        // cores); else the first, which the blit converts for.
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| {
                matches!(
                    f,
                    wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Rgba8Unorm
                )
            })
            .or_else(|| caps.formats.first().copied())
            .context("the window's surface offers no format")?;
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: if caps.present_modes.contains(&wgpu::PresentMode::Mailbox) {
                wgpu::PresentMode::Mailbox
            } else {
                wgpu::PresentMode::Fifo
            },
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&ctx.device, &config);
        let (w, h) = (config.width, config.height);
        let viewer = start_viewer(opts, &ctx, (w, h))?;
        let frame = Offscreen::new(&ctx, w, h)?;
        let layer = Offscreen::new(&ctx, w, h)?;
        let egui_ctx = egui::Context::default();
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(ctx.limits.max_texture_dimension_2d as usize),
        );
        let egui_renderer = egui_wgpu::Renderer::new(
            &ctx.device,
            OVERLAY_FORMAT,
            egui_wgpu::RendererOptions::default(),
        );
        log::debug!("surface {format:?}");
        Ok(Self {
            window,
            instance,
            surface,
            blit: Blit::new(&ctx, config.format)?,
            overlay: Overlay::new(&ctx, w, h),
            config,
            frame,
            layer,
            egui_ctx,
            egui_state,
            egui_renderer,
            painted: None,
            ui_input: true,
            ui_due: None,
            viewer,
            last_redraw: None,
            script: opts.script.clone(),
            records: Vec::new(),
            ctx,
        })
    }

    fn resize(&mut self, width: u32, height: u32) -> anyhow::Result<()> {
        // Minimised windows are 0 x 0: keep the old targets until the window comes back.
        if width == 0 || height == 0 {
            return Ok(());
        }
        self.config.width = width;
        self.config.height = height;
        self.surface.configure(&self.ctx.device, &self.config);
        if let Some(p) = &mut self.viewer.picture {
            p.resize(width, height);
        }
        self.frame = Offscreen::new(&self.ctx, width, height)?;
        self.layer = Offscreen::new(&self.ctx, width, height)?;
        self.overlay = Overlay::new(&self.ctx, width, height);
        self.painted = None;
        self.viewer.dirty = true;
        self.viewer.new_state = true;
        Ok(())
    }

    fn redraw(&mut self) -> anyhow::Result<()> {
        let size = self.window.inner_size();
        if size.width == 0 || size.height == 0 {
            return Ok(());
        }
        if (size.width, size.height) != (self.frame.width, self.frame.height) {
            self.resize(size.width, size.height)?;
        }
        let t0 = Instant::now();
        let interval_ms = self
            .last_redraw
            .replace(t0)
            .map(|t| t0.duration_since(t).as_secs_f64() * 1e3);
        if let Some(script) = &self.script {
            begin_phase_frame(&mut self.viewer, script, &self.ctx);
        }
        if let Err(e) = self.viewer.tick() {
            // A failed step (a GPU error, a bad parameter) is shown, not fatal.
            self.viewer.message = Some(format!("{e:#}"));
            self.viewer.held = true;
        }
        let work = draw_volume(&mut self.viewer, &self.frame, &self.layer)?;
        let t = Instant::now();
        self.draw_panel();
        self.viewer.stats.ms_ui = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        self.present()?;
        self.viewer.stats.ms_present = t.elapsed().as_secs_f64() * 1e3;
        if self.viewer.screenshot_requested {
            self.viewer.screenshot_requested = false;
            let path = PathBuf::from(format!(
                "springbead-screenshot-{:05}.png",
                self.viewer.shown.frame
            ));
            match self.screenshot(&path) {
                Ok(()) => self.viewer.message = Some(format!("saved {}", path.display())),
                Err(e) => self.viewer.message = Some(format!("{e:#}")),
            }
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        self.viewer.stats.ms_frame = ms;
        // The quality follows what a frame that draws the slices costs, all of it (the
        // panel and the way to the window too); frames that only show again what was
        // drawn, or make a volume, say nothing of it.
        if work == VolumeWork::Drawn {
            self.viewer.quality.update(ms as f32);
        }
        if let Some(script) = &self.script {
            let record = record(
                &self.viewer,
                script,
                &self.records,
                interval_ms.unwrap_or(ms),
            );
            self.records.push(record);
        }
        Ok(())
    }

    /// Runs the panel when it is due (input, a change in the viewer, egui's own repaint
    /// time); paints it into the overlay when its picture changed.
    fn draw_panel(&mut self) {
        let now = Instant::now();
        let due = self.ui_input
            || self.viewer.whole_frames
            || std::mem::take(&mut self.viewer.panel_stale)
            || self.ui_due.is_none_or(|t| now >= t);
        if !due {
            return;
        }
        // The simulation thread gives the session up every few ms, but at its low priority
        // a busy machine may keep it from doing so: then the panel shown stays a frame more.
        let shared = self.viewer.session.clone();
        let Some(mut session) = shared.try_lock_for(PANEL_LOCK_WAIT) else {
            return;
        };
        self.ui_input = false;
        let raw = self.egui_state.take_egui_input(&self.window);
        let viewer = &mut self.viewer;
        let mut panel_points = 0.0;
        let out = self.egui_ctx.run_ui(raw, |ui| {
            if viewer.show_panel {
                panel_points = super::panel::panel_with(ui, viewer, &mut session);
            }
        });
        drop(session);
        // Centre the body in what the panel leaves free (from the next frame on).
        let panel_px = panel_points * out.pixels_per_point;
        viewer.settings.view_shift = -panel_px / self.frame.width.max(1) as f32;
        let delay = out
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .map_or(Duration::ZERO, |v| v.repaint_delay);
        self.ui_due = Some(now + delay.min(PANEL_REFRESH));
        self.egui_state
            .handle_platform_output(&self.window, out.platform_output);
        let prims = self.egui_ctx.tessellate(out.shapes, out.pixels_per_point);
        let (d, q) = (&self.ctx.device, &self.ctx.queue);
        let unchanged = out.textures_delta.set.is_empty()
            && self
                .painted
                .as_ref()
                .is_some_and(|p| same_picture(p, &prims));
        if !unchanged {
            let screen = egui_wgpu::ScreenDescriptor {
                size_in_pixels: [self.frame.width, self.frame.height],
                pixels_per_point: out.pixels_per_point,
            };
            for (id, deltas) in &out.textures_delta.set {
                for delta in deltas {
                    self.egui_renderer.update_texture(d, q, *id, delta);
                }
            }
            let mut enc = d.create_command_encoder(&Default::default());
            let extra = self
                .egui_renderer
                .update_buffers(d, q, &mut enc, &prims, &screen);
            {
                let pass = color_pass(
                    &mut enc,
                    "panel",
                    &self.overlay.view,
                    wgpu::Color::TRANSPARENT,
                );
                self.egui_renderer
                    .render(&mut pass.forget_lifetime(), &prims, &screen);
            }
            q.submit(extra.into_iter().chain([enc.finish()]));
            // The leftmost pixel anything of the panel may cover (its popups too).
            let left = prims
                .iter()
                .map(|p| (p.clip_rect.min.x.max(0.0) * out.pixels_per_point).floor())
                .fold(self.frame.width as f32, f32::min);
            self.overlay.left_px = left as u32;
            self.painted = Some(prims);
        }
        for id in &out.textures_delta.free {
            self.egui_renderer.free_texture(id);
            self.painted = None;
        }
    }

    /// Lays the frame and the panel on the window; a lost or outdated surface is
    /// configured again.
    fn present(&mut self) -> anyhow::Result<()> {
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) => t,
            wgpu::CurrentSurfaceTexture::Suboptimal(t) => {
                self.surface.configure(&self.ctx.device, &self.config);
                t
            }
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Validation => {
                self.surface.configure(&self.ctx.device, &self.config);
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Lost => {
                match self.instance.create_surface(self.window.clone()) {
                    Ok(s) => {
                        self.surface = s;
                        self.surface.configure(&self.ctx.device, &self.config);
                    }
                    Err(e) => log::warn!("the window's surface was lost: {e}"),
                }
                return Ok(());
            }
        };
        let target = texture.texture.create_view(&Default::default());
        self.blit.run(
            &self.ctx,
            &self.frame,
            self.drawn_layer(),
            self.viewer.drawn_with.render_scale,
            &self.overlay,
            &target,
            true,
        )?;
        self.window.pre_present_notify();
        self.ctx.queue.present(texture);
        Ok(())
    }

    /// The volume's layer, where the frame on screen was drawn in two (smaller than the
    /// window: [`crate::render::VolumeRenderer::render_layered`]).
    fn drawn_layer(&self) -> Option<(&Offscreen, [u32; 4])> {
        let cover = self.viewer.picture.as_ref()?.cover()?;
        Some((&self.layer, cover))
    }

    /// Saves what the window shows as a PNG, atomically.
    fn screenshot(&self, path: &Path) -> anyhow::Result<()> {
        let shot = Offscreen::new(&self.ctx, self.frame.width, self.frame.height)?;
        let target = shot.linear_view.as_ref().unwrap_or(&shot.view);
        self.blit.run(
            &self.ctx,
            &self.frame,
            self.drawn_layer(),
            self.viewer.drawn_with.render_scale,
            &self.overlay,
            target,
            false,
        )?;
        let img = shot.read(&self.ctx)?;
        save_png(&img, path)?;
        // A script's frame goes to a temporary path that its command then moves: it says
        // where the file ends up.
        log::debug!("saved {}", path.display());
        Ok(())
    }
}

/// Whether two tessellations of the panel paint the same pixels (same clip rectangles,
/// same meshes; a paint callback never counts as the same).
fn same_picture(a: &[egui::ClippedPrimitive], b: &[egui::ClippedPrimitive]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.clip_rect == y.clip_rect
                && match (&x.primitive, &y.primitive) {
                    (egui::epaint::Primitive::Mesh(m), egui::epaint::Primitive::Mesh(n)) => m == n,
                    _ => false,
                }
        })
}

/// The blit's pipelines into `format`: with the overlay and without, then both layered,
/// then both where the layer is clear.
fn blit_pipelines(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
) -> Result<[wgpu::RenderPipeline; 6], GpuError> {
    Ok([
        blit_pipeline(ctx, layout, format, "fs")?,
        blit_pipeline(ctx, layout, format, "fs_frame")?,
        blit_pipeline(ctx, layout, format, "fs_layered")?,
        blit_pipeline(ctx, layout, format, "fs_frame_layered")?,
        blit_pipeline(ctx, layout, format, "fs_sharp")?,
        blit_pipeline(ctx, layout, format, "fs_frame_sharp")?,
    ])
}

fn blit_pipeline(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
    entry: &str,
) -> Result<wgpu::RenderPipeline, GpuError> {
    let d = &ctx.device;
    let stage = Stage::find(crate::render::stages::STAGES, "blit")?;
    let module = stage.module(d);
    let pipeline_layout = pipeline_layout(d, "blit", &[layout]);
    Ok(d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("blit"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some(stage.entry("vs", false)?),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(stage.entry(entry, false)?),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    }))
}
