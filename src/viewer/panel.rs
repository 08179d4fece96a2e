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

/// A slider that schedules a parameter change when moved.
fn param_slider(
    ui: &mut Ui,
    v: &mut Viewer,
    label: &str,
    value: f32,
    range: std::ops::RangeInclusive<f32>,
    log: bool,
    set: impl FnOnce(&mut ParamSet, f32),
) {
    let mut x = value;
    let r = ui.add(
        egui::Slider::new(&mut x, range)
            .text(label)
            .logarithmic(log),
    );
    if r.changed() && x != value {
        let mut p = ParamSet::default();
        set(&mut p, x);
        v.session.input(Event {
            set: Some(p),
            ..Default::default()
        });
    }
}

/// The whole panel, on the right of `ui`; returns its width in points. The stats stay in
/// view at its foot, and the controls above them scroll (at 1280x720 they are taller than
/// the window).
pub fn panel(ui: &mut Ui, v: &mut Viewer) -> f32 {
    egui::Panel::right("springbead-panel")
        .default_size(300.0)
        .show(ui, |ui| {
            // A bottom panel takes the height its contents had in the frame before: when
            // that changes (a line more or less), one more frame settles it.
            let stats_panel = egui::Panel::bottom("springbead-stats")
                .resizable(false)
                .frame(egui::Frame::NONE.inner_margin(egui::Margin::symmetric(0, 4)))
                .show(ui, |ui| {
                    egui::CollapsingHeader::new("Stats")
                        .default_open(true)
                        .show(ui, |ui| stats(ui, v));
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
                .show(ui, |ui| contents(ui, v));
        })
        .response
        .rect
        .width()
}

fn contents(ui: &mut Ui, v: &mut Viewer) {
    ui.heading("springbead");
    if let Some(m) = &v.message {
        ui.label(RichText::new(m).italics());
    }
    buttons(ui, v);
    ui.separator();
    egui::CollapsingHeader::new("Scene")
        .default_open(true)
        .show(ui, |ui| scene(ui, v));
    egui::CollapsingHeader::new("Solver")
        .default_open(true)
        .show(ui, |ui| solver(ui, v));
    egui::CollapsingHeader::new("Material")
        .default_open(true)
        .show(ui, |ui| material(ui, v));
    egui::CollapsingHeader::new("Render")
        .default_open(false)
        .show(ui, |ui| render(ui, v));
    egui::CollapsingHeader::new("Record and replay")
        .default_open(false)
        .show(ui, |ui| record(ui, v));
}

fn buttons(ui: &mut Ui, v: &mut Viewer) {
    ui.horizontal_wrapped(|ui| {
        let label = if v.held { "Resume" } else { "Pause" };
        if ui.button(label).clicked() {
            v.act(Action::TogglePause);
        }
        if ui.button("Step").clicked() {
            v.act(Action::Step);
        }
        if ui.button("Reset").clicked() {
            v.act(Action::Reset);
        }
        if ui.button("Cut under sphere").clicked() {
            v.act(Action::CutUnderSphere);
        }
        let melting = v.session.sim.params.melt_rate_per_s > 0.0;
        if ui
            .button(if melting { "Stop melting" } else { "Melt" })
            .clicked()
        {
            v.session.input(Event {
                melt: Some(if melting { 0.0 } else { 1.0 }),
                ..Default::default()
            });
        }
        if ui.button("Screenshot").clicked() {
            v.act(Action::Screenshot);
        }
    });
}

fn scene(ui: &mut Ui, v: &mut Viewer) {
    egui::ComboBox::from_label("scene")
        .selected_text(v.edit.scene.clone())
        .show_ui(ui, |ui| {
            for e in crate::scene::registry::SCENES {
                ui.selectable_value(&mut v.edit.scene, e.name.to_string(), e.name)
                    .on_hover_text(e.summary);
            }
        });
    ui.horizontal(|ui| {
        let label = ui.label("file");
        ui.text_edit_singleline(&mut v.edit.open_path)
            .labelled_by(label.id);
    });
    ui.add(
        egui::Slider::new(&mut v.edit.beads, 500..=200_000)
            .logarithmic(true)
            .text("beads"),
    );
    ui.add(egui::Slider::new(&mut v.edit.connections, 2..=40).text("connections per bead"));
    if ui.button("Rebuild").clicked() {
        let mut setup = v.session.setup.clone();
        setup.scene = if v.edit.open_path.trim().is_empty() {
            v.edit.scene.clone()
        } else {
            v.edit.open_path.trim().to_string()
        };
        setup.beads = Some(v.edit.beads);
        setup.connections = Some(v.edit.connections);
        if setup.scene != v.session.setup.scene {
            setup.beads = None;
            setup.connections = None;
        }
        v.requests.push(Request::Rebuild(setup));
    }
    let s = &v.session;
    let backend = match s.gpu() {
        Some(g) => format!("GPU: {} ({})", g.adapter().name, g.adapter().backend),
        None => "CPU".into(),
    };
    ui.label(format!("simulating on the {backend}"));
}

fn solver(ui: &mut Ui, v: &mut Viewer) {
    let current = v.session.sim.integrator();
    let mut choice = current;
    let on_gpu = v.session.gpu().is_some();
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
        v.session.input(Event {
            set: Some(ParamSet {
                integrator: Some(choice),
                ..Default::default()
            }),
            ..Default::default()
        });
    }
    let p = v.session.sim.params;
    let critical = v.bound.and_then(|b| b.critical_dt(current));
    param_slider(ui, v, "dt (s)", p.dt_s, 1e-6..=5e-3, true, |s, x| {
        s.dt_s = Some(x)
    });
    let frame_time = v.session.setup.frame_time_s;
    let mut substeps = v.session.steps_per_frame() as u32;
    if ui
        .add(
            egui::Slider::new(&mut substeps, 1..=2000)
                .logarithmic(true)
                .text("substeps per frame"),
        )
        .changed()
    {
        v.session.input(Event {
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
        v,
        "pressure (N·m)",
        p.pressure_n_m,
        0.0..=0.05,
        false,
        |s, x| s.pressure_n_m = Some(x),
    );
    param_slider(
        ui,
        v,
        "melt rate (1/s)",
        p.melt_rate_per_s,
        0.0..=5.0,
        false,
        |s, x| s.melt_rate_per_s = Some(x),
    );
    param_slider(
        ui,
        v,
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
            v,
            "sphere radius (m)",
            sp.radius_m,
            0.02..=0.6,
            false,
            |s, x| s.sphere_radius_m = Some(x),
        );
    }
    ui.checkbox(&mut v.whole_frames, "whole frames")
        .on_hover_text("every drawn frame simulates one whole frame, however long it takes");
    // Hidden in whole-frame mode: the slider would clamp a budget set outside its range.
    if !v.whole_frames {
        ui.add(egui::Slider::new(&mut v.budget_ms, 2.0..=100.0).text("sim budget per frame (ms)"));
    }
}

fn material(ui: &mut Ui, v: &mut Viewer) {
    let names: Vec<String> = v
        .session
        .scene
        .materials
        .iter()
        .map(|m| m.name.clone())
        .collect();
    v.edit.material = v.edit.material.min(names.len().saturating_sub(1));
    egui::ComboBox::from_label("material")
        .selected_text(names[v.edit.material].clone())
        .show_ui(ui, |ui| {
            for (i, n) in names.iter().enumerate() {
                ui.selectable_value(&mut v.edit.material, i, n);
            }
        });
    let i = v.edit.material;
    let m = v.session.sim.params.materials[i];
    let name = Some(names[i].clone());
    let n = name.clone();
    param_slider(
        ui,
        v,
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
        v,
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
        v,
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

fn render(ui: &mut Ui, v: &mut Viewer) {
    let s = &mut v.settings;
    let mut changed = false;
    changed |= ui
        .add(egui::Slider::new(&mut s.slices, 8..=512).text("slices"))
        .changed();
    changed |= ui
        .add(
            egui::Slider::new(&mut s.opacity, 0.05..=10.0)
                .logarithmic(true)
                .text("opacity"),
        )
        .changed();
    for (k, c) in s.colors.iter_mut().enumerate() {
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
        s.light_dir.x.atan2(s.light_dir.z).to_degrees(),
        s.light_dir.y.clamp(-1.0, 1.0).asin().to_degrees(),
    );
    let a = ui.add(egui::Slider::new(&mut yaw, -180.0..=180.0).text("light yaw (°)"));
    let b = ui.add(egui::Slider::new(&mut pitch, 5.0..=90.0).text("light height (°)"));
    if a.changed() || b.changed() {
        let (y, p) = (yaw.to_radians(), pitch.to_radians());
        s.light_dir = glam::Vec3::new(p.cos() * y.sin(), p.sin(), p.cos() * y.cos());
        changed = true;
    }
    changed |= ui
        .add(egui::Slider::new(&mut s.specular, 0.0..=1.0).text("specular"))
        .changed();
    if changed {
        v.dirty = true;
    }
}

fn record(ui: &mut Ui, v: &mut Viewer) {
    ui.horizontal(|ui| {
        let label = ui.label("take");
        ui.text_edit_singleline(&mut v.edit.record_path)
            .labelled_by(label.id);
    });
    if v.session.recording.is_some() {
        let n = v.session.recording.as_ref().map_or(0, Vec::len);
        ui.label(format!(
            "REC: recording, frame {}, {n} events",
            v.session.frame
        ));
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
    ui.horizontal(|ui| {
        let label = ui.label("replay");
        ui.text_edit_singleline(&mut v.edit.replay_path)
            .labelled_by(label.id);
    });
    if ui.button("Play replay").clicked() {
        v.requests
            .push(Request::Replay(PathBuf::from(v.edit.replay_path.trim())));
    }
}

fn stats(ui: &mut Ui, v: &mut Viewer) {
    let st = v.stats;
    let s = &v.session.sim;
    ui.label(format!(
        "{:.1} fps drawn, {:.1} simulated frames/s",
        st.fps, st.sim_fps
    ));
    ui.label(format!(
        "frame {:.1} ms: sim {:.1}, volume {:.1}, gradient {:.1}, slices {:.1}, ui {:.1}",
        st.ms_frame, st.ms_sim, st.ms_upload, st.ms_gradient, st.ms_slices, st.ms_ui
    ));
    if v.session.gpu().is_none() && s.steps > 0 {
        let t = &s.times;
        let n = s.steps as f64;
        ui.label(format!(
            "per step (ms): cut {:.3}, histogram {:.3}, springs {:.3}, integrate {:.3}, obstacles {:.3}",
            t.cut_ms / n,
            t.histogram_ms / n,
            t.springs_ms / n,
            t.integrate_ms / n,
            t.obstacles_ms / n
        ));
    } else if v.session.gpu().is_some() {
        ui.label(format!(
            "GPU: {:.1} ms for the last frame's {} steps",
            v.session.last_frame_sim_ms,
            v.session.steps_per_frame()
        ));
    }
    ui.label(format!(
        "frame {} (t = {:.2} s), {} steps of {:.2e} s",
        v.session.frame, s.time_s, s.steps, s.params.dt_s
    ));
    ui.label(format!(
        "{} beads, {} springs alive, {} cut",
        s.beads(),
        s.table().alive(),
        s.springs_cut
    ));
    ui.label(format!(
        "kinetic {:.3} J, elastic {:.3} J",
        s.kinetic_energy(),
        s.spring_energy()
    ));
    if v.held {
        ui.label(RichText::new("held (space resumes, . steps)").strong());
    }
    if v.session.paused {
        ui.label("paused by the replay");
    }
}
