//! The egui panel. Every control changes the running simulation (through the session's
//! timeline, so a recording catches it) or the picture; none is decorative.

use std::path::PathBuf;

use egui::{RichText, Ui};

use super::{Action, Request, Viewer};
use crate::session::{Event, ParamSet, Session};
use crate::sim::IntegratorKind;
use crate::sim::gpu::GpuSolver;

/// The panel's own editable values (applied by a button, not on every keystroke).
#[derive(Clone, Debug, Default)]
pub struct Edits {
    pub scene: String,
    pub open_path: String,
    pub beads: u32,
    pub connections: u32,
    pub material: usize,
    pub record_path: String,
    pub replay_path: String,
}

impl Edits {
    pub fn for_session(s: &Session) -> Self {
        Self {
            scene: s.setup.scene.clone(),
            open_path: String::new(),
            beads: s.scene.beads,
            connections: s.scene.materials.first().map_or(20, |m| m.connections),
            material: 0,
            record_path: "recording.toml".into(),
            replay_path: "assets/demos/bunny_poke.toml".into(),
        }
    }
}

/// The panel's width in a large window, points.
pub const PANEL_WIDTH: f32 = 300.0;
/// The narrowest the panel gets (a small window), points.
pub const PANEL_MIN_WIDTH: f32 = 180.0;
/// The largest share of the window's width the panel takes, where that is more than its
/// minimum: at 640 points it leaves the picture 70 % of the window, not half.
pub const PANEL_SHARE: f32 = 0.3;
/// The largest share of the panel's height the stats at its foot take; past it they scroll.
const STATS_SHARE: f32 = 0.5;
/// Narrower than this (points inside the panel) a slider's name goes above it, not beside it:
/// the longer names ("connections per bead") would run off the panel's edge.
const NAMES_BESIDE: f32 = 260.0;
/// Room a slider's value takes beside it, points.
const VALUE_WIDTH: f32 = 72.0;

/// The panel's width in a window `window` points wide.
pub fn panel_width(window: f32) -> f32 {
    (PANEL_SHARE * window).clamp(PANEL_MIN_WIDTH, PANEL_WIDTH)
}

/// Adds `slider` named `name`: the name beside it where the panel is wide, above it (and the
/// slider as wide as the panel) where it is narrow. Either way the name labels the slider.
fn named(ui: &mut Ui, slider: egui::Slider<'_>, name: &str) -> egui::Response {
    if ui.available_width() >= NAMES_BESIDE {
        return ui.add(slider.text(name));
    }
    let label = ui.label(name);
    ui.scope(|ui| {
        ui.spacing_mut().slider_width = (ui.available_width() - VALUE_WIDTH).max(40.0);
        ui.add(slider).labelled_by(label.id)
    })
    .inner
}

/// A slider that schedules a parameter change when moved.
fn param_slider(
    ui: &mut Ui,
    s: &mut Session,
    label: &str,
    value: f32,
    range: std::ops::RangeInclusive<f32>,
    log: bool,
    set: impl FnOnce(&mut ParamSet, f32),
) {
    let mut x = value;
    let r = named(ui, egui::Slider::new(&mut x, range).logarithmic(log), label);
    if r.changed() && x != value {
        let mut p = ParamSet::default();
        set(&mut p, x);
        s.input(Event {
            set: Some(p),
            ..Default::default()
        });
    }
}

/// The whole panel, on the right of `ui`; returns its width in points: [`panel_width`] of
/// the window's. The stats stay in view at its foot (the offers to reach real time first),
/// scrolling past half its height, and the controls above them scroll; the sections
/// collapse, the less used ones closed at first, so that in a 1280 × 720 window the buttons,
/// the solver and the offer show without scrolling.
pub fn panel(ui: &mut Ui, v: &mut Viewer) -> f32 {
    let shared = v.session.clone();
    let mut guard = shared.lock();
    panel_with(ui, v, &mut guard)
}

/// [`panel`] with the session already locked.
pub fn panel_with(ui: &mut Ui, v: &mut Viewer, s: &mut Session) -> f32 {
    let width = panel_width(ui.max_rect().width());
    egui::Panel::right("springbead-panel")
        .exact_size(width)
        .resizable(false)
        .show(ui, |ui| {
            let stats_height = STATS_SHARE * ui.available_height();
            // A bottom panel takes the height its contents had in the frame before: when
            // that changes (a line more or less), one more frame settles it.
            let stats_panel = egui::Panel::bottom("springbead-stats")
                .resizable(false)
                .frame(egui::Frame::NONE.inner_margin(egui::Margin::symmetric(0, 4)))
                .show(ui, |ui| {
                    egui::CollapsingHeader::new("Stats")
                        .default_open(true)
                        .show(ui, |ui| {
                            egui::ScrollArea::vertical()
                                .id_salt("springbead-stats-lines")
                                // As tall as the lines, up to the cap, whatever height
                                // the foot had the frame before.
                                .min_scrolled_height(stats_height)
                                .max_height(stats_height)
                                .show(ui, |ui| stats(ui, v, s));
                        });
                });
            let height = stats_panel.response.rect.height();
            let key = ui.scope_id().with("springbead-stats-height");
            if ui.data(|d| d.get_temp::<f32>(key)) != Some(height) {
                ui.data_mut(|d| d.insert_temp(key, height));
                ui.ctx().request_repaint();
            }
            egui::ScrollArea::vertical()
                .id_salt("springbead-controls")
                .scroll_bar_visibility(egui::scroll_area::ScrollBarVisibility::AlwaysVisible)
                .show(ui, |ui| contents(ui, v, s));
        })
        .response
        .rect
        .width()
}

fn contents(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    // A combo box's name beside it fits a narrow panel too.
    let combo = ui.spacing().combo_width;
    ui.spacing_mut().combo_width = combo.min(ui.available_width() - 90.0).max(60.0);
    ui.heading("springbead");
    if let Some(m) = &v.message {
        ui.label(RichText::new(m).italics());
    }
    buttons(ui, v, s);
    ui.separator();
    // Open at first: what changes the running simulation. Closed: choosing and rebuilding a
    // scene, the picture, and the takes, each a click away.
    egui::CollapsingHeader::new("Scene")
        .default_open(false)
        .show(ui, |ui| scene(ui, v, s));
    egui::CollapsingHeader::new("Solver")
        .default_open(true)
        .show(ui, |ui| solver(ui, v, s));
    egui::CollapsingHeader::new("Material")
        .default_open(true)
        .show(ui, |ui| material(ui, v, s));
    egui::CollapsingHeader::new("Render")
        .default_open(false)
        .show(ui, |ui| render(ui, v, s));
    egui::CollapsingHeader::new("Record and replay")
        .default_open(false)
        .show(ui, |ui| record(ui, v, s));
}

fn buttons(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    ui.horizontal_wrapped(|ui| {
        let label = if v.held { "Resume" } else { "Pause" };
        if ui.button(label).clicked() {
            v.act_on(s, Action::TogglePause);
        }
        if ui.button("Step").clicked() {
            v.act_on(s, Action::Step);
        }
        if ui.button("Reset").clicked() {
            v.act_on(s, Action::Reset);
        }
        if ui.button("Cut under sphere").clicked() {
            v.act_on(s, Action::CutUnderSphere);
        }
        let melting = s.sim.params.melt_rate_per_s > 0.0;
        if ui
            .button(if melting { "Stop melting" } else { "Melt" })
            .clicked()
        {
            s.input(Event {
                melt: Some(if melting { 0.0 } else { 1.0 }),
                ..Default::default()
            });
        }
        if ui.button("Screenshot").clicked() {
            v.act_on(s, Action::Screenshot);
        }
    });
}

fn scene(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    egui::ComboBox::from_label("scene")
        .selected_text(v.edit.scene.clone())
        .show_ui(ui, |ui| {
            for e in crate::scene::registry::SCENES {
                ui.selectable_value(&mut v.edit.scene, e.name.to_string(), e.name)
                    .on_hover_text(e.summary);
            }
        });
    path_edit(ui, "file", &mut v.edit.open_path);
    named(
        ui,
        egui::Slider::new(&mut v.edit.beads, 500..=200_000).logarithmic(true),
        "beads",
    );
    named(
        ui,
        egui::Slider::new(&mut v.edit.connections, 2..=40),
        "connections per bead",
    );
    if ui.button("Rebuild").clicked() {
        let mut setup = s.setup.clone();
        setup.scene = if v.edit.open_path.trim().is_empty() {
            v.edit.scene.clone()
        } else {
            v.edit.open_path.trim().to_string()
        };
        setup.beads = Some(v.edit.beads);
        setup.connections = Some(v.edit.connections);
        if setup.scene != s.setup.scene {
            setup.beads = None;
            setup.connections = None;
        }
        v.requests.push(Request::Rebuild(Box::new(setup)));
    }
    let backend = match s.gpu() {
        Some(g) => format!("GPU: {} ({})", g.adapter().name, g.adapter().backend),
        None => "CPU".into(),
    };
    ui.label(format!("simulating on the {backend}"));
}

/// A one-line text field named `name`, as wide as the panel leaves it.
fn path_edit(ui: &mut Ui, name: &str, text: &mut String) {
    ui.horizontal(|ui| {
        let label = ui.label(name);
        ui.add(egui::TextEdit::singleline(text).desired_width(f32::INFINITY))
            .labelled_by(label.id);
    });
}

fn solver(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    let current = s.sim.integrator();
    let mut choice = current;
    let on_gpu = s.gpu().is_some();
    egui::ComboBox::from_label("integrator")
        .selected_text(current.name())
        .show_ui(ui, |ui| {
            for &k in IntegratorKind::ALL {
                if !on_gpu || GpuSolver::supports(k) {
                    ui.selectable_value(&mut choice, k, k.name());
                }
            }
        });
    if choice != current {
        s.input(Event {
            set: Some(ParamSet {
                integrator: Some(choice),
                ..Default::default()
            }),
            ..Default::default()
        });
    }
    let p = s.sim.params;
    let critical = v.bound.and_then(|b| b.critical_dt(current));
    param_slider(ui, s, "dt (s)", p.dt_s, 1e-6..=5e-3, true, |s, x| {
        s.dt_s = Some(x)
    });
    let frame_time = s.setup.frame_time_s;
    let mut substeps = s.steps_per_frame() as u32;
    if named(
        ui,
        egui::Slider::new(&mut substeps, 1..=2000).logarithmic(true),
        "substeps per frame",
    )
    .changed()
    {
        s.input(Event {
            set: Some(ParamSet {
                dt_s: Some(frame_time / substeps.max(1) as f32),
                ..Default::default()
            }),
            ..Default::default()
        });
    }
    match critical {
        Some(c) => {
            let text = format!(
                "stability bound: dt < {:.3e} s ({:.2} of it)",
                c,
                p.dt_s as f64 / c
            );
            if p.dt_s as f64 > c {
                ui.colored_label(
                    egui::Color32::from_rgb(255, 90, 60),
                    format!("past the bound! {text}"),
                );
            } else {
                ui.label(text);
            }
        }
        None => {
            ui.label(format!(
                "{current}: no stability bound (unconditionally stable)"
            ));
        }
    }
    param_slider(
        ui,
        s,
        "pressure (N·m)",
        p.pressure_n_m,
        0.0..=0.05,
        false,
        |s, x| s.pressure_n_m = Some(x),
    );
    param_slider(
        ui,
        s,
        "melt rate (1/s)",
        p.melt_rate_per_s,
        0.0..=5.0,
        false,
        |s, x| s.melt_rate_per_s = Some(x),
    );
    param_slider(
        ui,
        s,
        "gravity (m/s²)",
        -p.gravity_m_s2.y,
        0.0..=30.0,
        false,
        // The slider sets the downward part; a scene's sideways gravity stays as it is.
        move |s, x| s.gravity_m_s2 = Some([p.gravity_m_s2.x, -x, p.gravity_m_s2.z]),
    );
    if let Some(sp) = p.sphere {
        param_slider(
            ui,
            s,
            "sphere radius (m)",
            sp.radius_m,
            0.02..=0.6,
            false,
            |s, x| s.sphere_radius_m = Some(x),
        );
    }
    ui.checkbox(&mut v.whole_frames, "whole frames").on_hover_text(
        "every drawn frame simulates one whole frame on the window's thread, however long it takes",
    );
}

fn material(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    let names: Vec<String> = s.scene.materials.iter().map(|m| m.name.clone()).collect();
    v.edit.material = v.edit.material.min(names.len().saturating_sub(1));
    egui::ComboBox::from_label("material")
        .selected_text(names[v.edit.material].clone())
        .show_ui(ui, |ui| {
            for (i, n) in names.iter().enumerate() {
                ui.selectable_value(&mut v.edit.material, i, n);
            }
        });
    let i = v.edit.material;
    let m = s.sim.params.materials[i];
    let name = Some(names[i].clone());
    let n = name.clone();
    param_slider(
        ui,
        s,
        "stiffness (N/m)",
        m.stiffness_n_per_m,
        1.0..=20_000.0,
        true,
        |s, x| {
            s.material = n;
            s.stiffness_n_per_m = Some(x)
        },
    );
    let n = name.clone();
    param_slider(
        ui,
        s,
        "damping (N·s/m)",
        m.damping_n_s_per_m,
        0.0..=20.0,
        false,
        |s, x| {
            s.material = n;
            s.damping_n_s_per_m = Some(x)
        },
    );
    param_slider(
        ui,
        s,
        "strain threshold",
        m.strain_threshold,
        0.01..=5.0,
        true,
        |s, x| {
            s.material = name;
            s.strain_threshold = Some(x)
        },
    );
}

fn render(ui: &mut Ui, v: &mut Viewer, _s: &mut Session) {
    let rs = &mut v.settings;
    let mut changed = false;
    changed |= named(ui, egui::Slider::new(&mut rs.slices, 8..=512), "slices").changed();
    changed |= named(
        ui,
        egui::Slider::new(&mut rs.opacity, 0.05..=10.0).logarithmic(true),
        "opacity",
    )
    .changed();
    for (k, c) in rs.colors.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            let mut rgb = c.to_array();
            if ui.color_edit_button_rgb(&mut rgb).changed() {
                *c = rgb.into();
                changed = true;
            }
            ui.label(format!("colour {k}"));
        });
    }
    let (mut yaw, mut pitch) = (
        rs.light_dir.x.atan2(rs.light_dir.z).to_degrees(),
        rs.light_dir.y.clamp(-1.0, 1.0).asin().to_degrees(),
    );
    let a = named(
        ui,
        egui::Slider::new(&mut yaw, -180.0..=180.0),
        "light yaw (°)",
    );
    let b = named(
        ui,
        egui::Slider::new(&mut pitch, 5.0..=90.0),
        "light height (°)",
    );
    if a.changed() || b.changed() {
        let (y, p) = (yaw.to_radians(), pitch.to_radians());
        rs.light_dir = glam::Vec3::new(p.cos() * y.sin(), p.sin(), p.cos() * y.cos());
        changed = true;
    }
    changed |= named(
        ui,
        egui::Slider::new(&mut rs.specular, 0.0..=1.0),
        "specular",
    )
    .changed();
    changed |= named(
        ui,
        egui::Slider::new(&mut rs.contact_shadow, 0.0..=1.0),
        "contact shadow",
    )
    .on_hover_text("how dark the floor gets where the body touches it")
    .changed();
    let q = &mut v.quality;
    ui.checkbox(&mut q.on, "adaptive quality").on_hover_text(
        "holds the frame time by drawing the slices smaller (stretched over the window) and fewer",
    );
    if q.on {
        named(
            ui,
            egui::Slider::new(&mut q.target_ms, 10.0..=100.0),
            "frame time target (ms)",
        );
    }
    ui.label(format!(
        "drawn at {:.0} % of the window's width and height, {} of {} slices",
        100.0 * q.render_scale(),
        q.slices(v.settings.slices),
        v.settings.slices
    ));
    if changed {
        v.dirty = true;
    }
}

fn record(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    path_edit(ui, "take", &mut v.edit.record_path);
    if s.recording.is_some() {
        let n = s.recording.as_ref().map_or(0, Vec::len);
        ui.label(format!("REC: recording, frame {}, {n} events", s.frame));
        if ui.button("Stop and save").clicked() {
            v.requests.push(Request::SaveRecording(PathBuf::from(
                v.edit.record_path.trim(),
            )));
        }
    } else if ui
        .button("Record")
        .on_hover_text("starts the take from frame 0")
        .clicked()
    {
        v.requests.push(Request::StartRecording);
    }
    path_edit(ui, "replay", &mut v.edit.replay_path);
    if ui.button("Play replay").clicked() {
        v.requests
            .push(Request::Replay(PathBuf::from(v.edit.replay_path.trim())));
    }
}

/// How a stats line is shown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LineStyle {
    Plain,
    Strong,
}

/// Live, the stats are written again once a second, not at every frame: they stay readable,
/// and the panel is painted again only when something in it changed.
const STATS_REFRESH: std::time::Duration = std::time::Duration::from_millis(1000);

fn stats(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    let due = v.whole_frames
        || v.stats_text.0.is_none_or(|t| t.elapsed() >= STATS_REFRESH)
        || v.stats_text.1.is_empty();
    if due {
        v.panel_pace = v.pace;
        let lines = stats_lines(v, s);
        v.stats_text = (Some(std::time::Instant::now()), lines);
    }
    // What to do about it first, then the figures.
    resolution(ui, v, s);
    offers(ui, v, s);
    for (text, style) in &v.stats_text.1 {
        match style {
            LineStyle::Plain => ui.label(text),
            LineStyle::Strong => ui.label(RichText::new(text).strong()),
        };
    }
}

fn stats_lines(v: &Viewer, s: &mut Session) -> Vec<(String, LineStyle)> {
    use LineStyle::{Plain, Strong};
    let st = v.stats;
    let mut out = vec![
        (
            format!(
                "{:.1} fps drawn, {:.1} simulated frames/s",
                st.fps, st.sim_fps
            ),
            Plain,
        ),
        (
            format!(
                "frame {:.1} ms: tick {:.1}, volume {:.1}, gradient {:.1}, slices {:.1}, ui {:.1}, to the window {:.1}",
                st.ms_frame,
                st.ms_sim,
                st.ms_upload,
                st.ms_gradient,
                st.ms_slices,
                st.ms_ui,
                st.ms_present
            ),
            Plain,
        ),
    ];
    if let Some(p) = v.panel_pace {
        out.push((
            format!(
                "real time ×{:.2}: {:.2} simulated s per wall s, {:.0} steps/s",
                p.real_time_factor, p.real_time_factor, p.steps_per_s
            ),
            Plain,
        ));
        out.push((
            format!(
                "steps: {:.2} ms × {} per {:.1} ms frame = {:.0} ms{}",
                p.step_ms,
                p.steps_per_frame,
                p.frame_s * 1e3,
                p.frame_cost_ms(),
                p.step_limit()
                    .map_or(String::new(), |l| format!(" (at most ×{l:.2})"))
            ),
            Plain,
        ));
    }
    let gpu = s.gpu().is_some();
    let sim = &s.sim;
    if !gpu && sim.steps > 0 {
        let t = &sim.times;
        let n = sim.steps as f64;
        out.push((
            format!(
                "per step (ms): cut {:.3}, histogram {:.3}, springs {:.3}, integrate {:.3}, obstacles {:.3}",
                t.cut_ms / n,
                t.histogram_ms / n,
                t.springs_ms / n,
                t.integrate_ms / n,
                t.obstacles_ms / n
            ),
            Plain,
        ));
    } else if gpu {
        out.push((
            format!(
                "GPU: {:.1} ms for the last frame's {} steps",
                s.last_frame_sim_ms,
                s.steps_per_frame()
            ),
            Plain,
        ));
    }
    let sim = &s.sim;
    out.push((
        format!(
            "frame {} (t = {:.2} s), {} steps of {:.2e} s",
            s.frame, sim.time_s, sim.steps, sim.params.dt_s
        ),
        Plain,
    ));
    out.push((
        format!(
            "{} beads, {} springs alive, {} cut",
            sim.beads(),
            sim.table().alive(),
            sim.springs_cut
        ),
        Plain,
    ));
    out.push((
        format!(
            "kinetic {:.3} J, elastic {:.3} J",
            sim.kinetic_energy(),
            sim.spring_energy()
        ),
        Plain,
    ));
    if v.held {
        out.push(("held (space resumes, . steps)".into(), Strong));
    }
    if s.paused {
        out.push(("paused by the replay".into(), Plain));
    }
    out
}

/// Whether the live simulation runs below real time for want of speed (not held, not
/// paused by a replay).
fn behind(v: &Viewer, s: &Session) -> bool {
    v.panel_pace.is_some_and(|p| p.behind()) && !v.held && !s.paused && !v.whole_frames
}

/// Where the viewer runs fewer beads than the scene's to keep real time: the count, the
/// pace, what the scene's own count costs here, and one click back to it.
fn resolution(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    let Some(fit) = v.fit.filter(super::resolution::Fit::reduced) else {
        return;
    };
    if s.scene.beads != fit.chosen.beads {
        return;
    }
    let pace = v.panel_pace.map_or(String::new(), |p| {
        format!(", real time ×{:.2}", p.real_time_factor)
    });
    ui.label(
        RichText::new(format!(
            "{} beads of the scene's {} (the same material, coarser){pace}",
            fit.chosen.beads, fit.scene.beads
        ))
        .strong(),
    );
    ui.label(format!(
        "the scene's {} beads: ×{:.2} here ({:.2} ms per step of {:.2e} s)",
        fit.scene.beads,
        fit.scene.step_limit(),
        fit.scene.step_ms,
        fit.scene.dt_s
    ));
    if ui
        .add(
            egui::Button::new(format!(
                "Rebuild with the scene's {} beads",
                fit.scene.beads
            ))
            .wrap(),
        )
        .on_hover_text("the finer body, below real time here")
        .clicked()
    {
        let mut setup = s.setup.clone();
        setup.beads = None;
        v.requests.push(Request::Rebuild(Box::new(setup)));
    }
}

/// Below real time, the warning and what would bring the simulation to real time here, as
/// one-click rebuilds.
fn offers(ui: &mut Ui, v: &mut Viewer, s: &mut Session) {
    let Some(p) = v.panel_pace else {
        return;
    };
    if !behind(v, s) {
        return;
    }
    ui.colored_label(
        egui::Color32::from_rgb(255, 170, 60),
        "below real time: the body moves slower than it would",
    );
    let on_cpu = s.gpu().is_none();
    if on_cpu
        && let Some(ctx) = &v.window_gpu
        && ctx.adapter.device_type != "Cpu"
        && ui
            .add(egui::Button::new(format!("Simulate on the GPU ({})", ctx.adapter.name)).wrap())
            .on_hover_text("rebuilds the scene on the window's GPU")
            .clicked()
    {
        let mut setup = s.setup.clone();
        setup.backend = crate::session::Backend::Gpu;
        v.requests.push(Request::Rebuild(Box::new(setup)));
    }
    // The count the viewer measured for this scene, else the pace's estimate.
    let measured = v
        .fit
        .filter(|f| f.reduced() && f.scene.beads == s.scene.beads)
        .map(|f| f.chosen.beads);
    let same = s.scene.same_material_at_any_count();
    if let Some(n) = measured.or_else(|| p.beads_for_real_time())
        && n < s.scene.beads
        && ui
            .add(egui::Button::new(format!("Rebuild with {n} beads (real time here)")).wrap())
            .on_hover_text(if same {
                "the same material, coarser: the step cost scales with the beads"
            } else {
                "a per-bead scene: fewer beads are another material"
            })
            .clicked()
    {
        let mut setup = s.setup.clone();
        setup.beads = Some(n);
        v.requests.push(Request::Rebuild(Box::new(setup)));
    }
}
