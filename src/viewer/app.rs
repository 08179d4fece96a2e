//! The window: winit's `ApplicationHandler`, the surface, egui, and one frame per redraw.
//!
//! Each frame the session draws into an offscreen target (the same frame code as the
//! headless commands), egui paints the panel over it, and a blit copies it to the surface;
//! screenshots read the offscreen target, so they are exactly what the window shows.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::window::{Window, WindowId};

use super::Viewer;
use crate::render::{Offscreen, save_png};
use crate::session::{Picture, PictureKind, Replay, Session, Setup};
use crate::sim::gpu::GpuContext;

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
}

/// Opens the window and runs until it closes.
pub fn run(opts: ViewOptions) -> anyhow::Result<()> {
    let event_loop = EventLoop::new().map_err(|e| {
        anyhow::anyhow!("cannot open a window ({e}); without a display, use `springbead render` or `springbead replay`")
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
    if let Some(g) = &app.gfx {
        let frames = g.viewer.frames_drawn();
        let secs = start.elapsed().as_secs_f64();
        let s = &g.viewer.stats;
        log::info!(
            "drew {frames} frames in {secs:.1} s, simulated frame {} ({:.1} fps over the run, {:.1} fps over the last second; last frame: sim {:.1} ms, volume {:.1} ms, gradient {:.1} ms, slices {:.1} ms, panel {:.1} ms)",
            g.viewer.session.frame,
            frames as f64 / secs.max(1e-9),
            s.fps,
            s.ms_sim,
            s.ms_upload,
            s.ms_gradient,
            s.ms_slices,
            s.ms_ui
        );
    }
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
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
    frame: Offscreen,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    viewer: Viewer,
    /// How the blit reads the frame for this surface.
    blit_source: BlitSource,
}

/// What the blit reads: the frame's sRGB view for an sRGB surface (decoded, then encoded
/// again on write); its linear view for a plain one; without view formats (GL) the sRGB
/// view, encoded in the shader (`fs_encode`) for a plain surface.
#[derive(Clone, Copy, Debug, PartialEq)]
enum BlitSource {
    Srgb,
    Linear,
    SrgbEncoded,
}

impl BlitSource {
    fn for_surface(format: wgpu::TextureFormat, frame: &Offscreen) -> Self {
        match (format.is_srgb(), frame.linear_view.is_some()) {
            (true, _) => Self::Srgb,
            (false, true) => Self::Linear,
            (false, false) => Self::SrgbEncoded,
        }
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
                    let n = self.opts.exit_after_frames;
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
                    let mut camera = g.viewer.session.camera;
                    let moved = g
                        .viewer
                        .controls
                        .window_event(&event, size, &mut camera, sphere);
                    g.viewer.session.camera = camera;
                    if let Some(t) = moved {
                        g.viewer.steer(t);
                    }
                }
            }
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(g) = &self.gfx {
            g.window.request_redraw();
        }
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
        // The surface's own formats (GL offers its sRGB and plain RGBA8 only): an sRGB one
        // if any, else the first, which the blit encodes for.
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| {
                matches!(
                    f,
                    wgpu::TextureFormat::Bgra8UnormSrgb | wgpu::TextureFormat::Rgba8UnormSrgb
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
        let backend = opts
            .replay
            .as_ref()
            .map_or(opts.setup.backend, |r| r.setup.backend);
        let sim_gpu = backend.simulates_on(&ctx).then(|| ctx.clone());
        let mut session = match &opts.replay {
            Some(r) => Session::for_replay(r, sim_gpu)?,
            None => Session::new(&opts.setup, opts.base.as_deref(), sim_gpu)?,
        };
        let (w, h) = (config.width, config.height);
        session.set_picture(Some(Picture::new(ctx.clone(), PictureKind::Slices, w, h)?));
        let frame = Offscreen::new(&ctx, w, h)?;
        let blit_source = BlitSource::for_surface(format, &frame);
        let (blit, blit_layout) = blit_pipeline(&ctx, format, blit_source);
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
            frame.paint_target().1,
            egui_wgpu::RendererOptions::default(),
        );
        log::debug!(
            "surface {format:?}, frame painted through {:?}, blit {blit_source:?}",
            frame.paint_target().1
        );
        Ok(Self {
            blit_source,
            window,
            instance,
            surface,
            config,
            ctx,
            frame,
            blit,
            blit_layout,
            egui_ctx,
            egui_state,
            egui_renderer,
            viewer: Viewer {
                whole_frames: opts.exit_after_frames > 0,
                ..Viewer::new(session)
            },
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
        if let Some(p) = self.viewer.session.picture_mut() {
            p.resize(width, height);
        }
        self.frame = Offscreen::new(&self.ctx, width, height)?;
        self.viewer.dirty = true;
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
        if let Err(e) = self.viewer.tick() {
            // A failed step (a GPU error, a bad parameter) is shown, not fatal.
            self.viewer.message = Some(format!("{e:#}"));
            self.viewer.held = true;
        }
        self.draw_volume()?;
        let t = Instant::now();
        self.draw_panel();
        self.viewer.stats.ms_ui = t.elapsed().as_secs_f64() * 1e3;
        self.present();
        if self.viewer.screenshot_requested {
            self.viewer.screenshot_requested = false;
            let path = PathBuf::from(format!(
                "springbead-screenshot-{:05}.png",
                self.viewer.session.frame
            ));
            match self.screenshot(&path) {
                Ok(()) => self.viewer.message = Some(format!("saved {}", path.display())),
                Err(e) => self.viewer.message = Some(format!("{e:#}")),
            }
        }
        self.viewer.stats.ms_frame = t0.elapsed().as_secs_f64() * 1e3;
        Ok(())
    }

    /// The session's frame, into the offscreen target.
    fn draw_volume(&mut self) -> anyhow::Result<()> {
        let v = &mut self.viewer;
        if std::mem::take(&mut v.dirty)
            && let Some(p) = v.session.picture_mut()
        {
            p.mark_stale();
        }
        let [upload, gradient, slices, _] = v.session.draw(&self.frame.view, &v.settings)?;
        v.stats.ms_upload = upload;
        v.stats.ms_gradient = gradient;
        v.stats.ms_slices = slices;
        Ok(())
    }

    fn draw_panel(&mut self) {
        let raw = self.egui_state.take_egui_input(&self.window);
        let viewer = &mut self.viewer;
        let mut panel_points = 0.0;
        let out = self.egui_ctx.run_ui(raw, |ui| {
            if viewer.show_panel {
                panel_points = super::panel::panel(ui, viewer);
            }
        });
        // Centre the body in what the panel leaves free (from the next frame on).
        let panel_px = panel_points * out.pixels_per_point;
        viewer.settings.view_shift = -panel_px / self.frame.width.max(1) as f32;
        self.egui_state
            .handle_platform_output(&self.window, out.platform_output);
        let prims = self.egui_ctx.tessellate(out.shapes, out.pixels_per_point);
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [self.frame.width, self.frame.height],
            pixels_per_point: out.pixels_per_point,
        };
        let (d, q) = (&self.ctx.device, &self.ctx.queue);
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
            let pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("panel"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: self.frame.paint_target().0,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.egui_renderer
                .render(&mut pass.forget_lifetime(), &prims, &screen);
        }
        q.submit(extra.into_iter().chain([enc.finish()]));
        for id in &out.textures_delta.free {
            self.egui_renderer.free_texture(id);
        }
    }

    /// Copies the frame to the window; a lost or outdated surface is configured again.
    fn present(&mut self) {
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) => t,
            wgpu::CurrentSurfaceTexture::Suboptimal(t) => {
                self.surface.configure(&self.ctx.device, &self.config);
                t
            }
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Validation => {
                self.surface.configure(&self.ctx.device, &self.config);
                return;
            }
            wgpu::CurrentSurfaceTexture::Lost => {
                match self.instance.create_surface(self.window.clone()) {
                    Ok(s) => {
                        self.surface = s;
                        self.surface.configure(&self.ctx.device, &self.config);
                    }
                    Err(e) => log::warn!("the window's surface was lost: {e}"),
                }
                return;
            }
        };
        let target = texture.texture.create_view(&Default::default());
        let source = match (self.blit_source, &self.frame.linear_view) {
            (BlitSource::Linear, Some(linear)) => linear,
            _ => &self.frame.view,
        };
        let bind = self
            .ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("blit"),
                layout: &self.blit_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(source),
                }],
            });
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("blit"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.blit);
            pass.set_bind_group(0, &bind, &[]);
            pass.draw(0..3, 0..1);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.window.pre_present_notify();
        self.ctx.queue.present(texture);
    }

    /// Saves the last frame (what the window shows) as a PNG, atomically.
    fn screenshot(&self, path: &Path) -> anyhow::Result<()> {
        let img = self.frame.read(&self.ctx)?;
        save_png(&img, path)?;
        log::info!("saved {}", path.display());
        Ok(())
    }
}

fn blit_pipeline(
    ctx: &GpuContext,
    format: wgpu::TextureFormat,
    source: BlitSource,
) -> (wgpu::RenderPipeline, wgpu::BindGroupLayout) {
    let d = &ctx.device;
    let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("blit"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/render/blit.wgsl").into()),
    });
    let layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("blit"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        }],
    });
    let pipeline_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("blit"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("blit"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(if source == BlitSource::SrgbEncoded {
                "fs_encode"
            } else {
                "fs"
            }),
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
    });
    (pipeline, layout)
}
