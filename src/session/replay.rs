//! The replay file: what to simulate and a timeline of events, in TOML (doc/formats.md,
//! "Replay files").
//!
//! A replay names a scene, its overrides, the backend and a fixed simulated time per frame;
//! its `[[event]]` tables happen at a frame number (`frame`) or a simulated time (`time_s`).
//! The viewer records into the same format, so a recording replays the run it came from.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::body::units::Resolution;
use crate::scene::Scene;
use crate::sim::{IntegratorKind, Params};

/// Where the model runs (the command line's `--backend` and a replay's `backend`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    #[default]
    Cpu,
    /// The GPU, on any adapter: a software one (lavapipe) too.
    Gpu,
    /// The GPU when a hardware adapter with what the solver needs exists, else the CPU
    /// (with one line saying why): see [`Backend::simulates_on`].
    Auto,
}

/// Parameter changes, at the start (`[params]`) or in an event (`set = { ... }`). Absent
/// fields keep their value. The material fields apply to `material`, or to every material.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSet {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_n_per_m: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_n_s_per_m: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strain_threshold: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscosity_n_s_per_m: Option<f32>,
    /// Density, kg/m³ (the physical form of `mass_kg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f32>,
    /// Shear modulus, Pa (of `stiffness_n_per_m`); the dashpots keep their retardation
    /// time, so the damping follows the stiffness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_modulus_pa: Option<f32>,
    /// Retardation time of the springs, s (of `damping_n_s_per_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retardation_time_s: Option<f32>,
    /// Liquid viscosity, Pa·s (of `viscosity_n_s_per_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscosity_pa_s: Option<f32>,
    /// The pair pressure, Pa (of `liquid_pressure_n`), likewise setting the near-pressure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_pressure_pa: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_near_pressure_pa: Option<f32>,
    /// The histogram pressure as a bulk modulus, Pa (of `pressure_n_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_modulus_pa: Option<f32>,
    /// Drag per volume, N·s/m⁴ (of `drag_n_s_per_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_n_s_per_m4: Option<f32>,
    /// The liquid's pair pressure, N; where it is set alone, the near-pressure takes the
    /// same value and a material without a rest density takes its built beads' ("body").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_pressure_n: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_near_pressure_n: Option<f32>,
    /// The pair pressure's rest density (a kernel sum), or "body" (the material's built
    /// beads' mean).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_rest_density: Option<crate::scene::RestDensity>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_n_m: Option<f32>,
    /// The state equation's rest density, beads per cell, or "body" (the built body's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_density: Option<crate::scene::RestDensity>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_n_s_per_m: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub melt_rate_per_s: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity_m_s2: Option<[f32; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutting: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor_friction: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere_radius_m: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integrator: Option<IntegratorKind>,
}

impl ParamSet {
    /// Writes the set fields into `p`; `materials` are the scene's material names, `res`
    /// converts the physical fields for the body's beads, `body_density` gives the rest
    /// density "body" stands for and `liquid_density` each material's pair rest density
    /// "body" (each asked only where it is needed).
    pub fn apply(
        &self,
        p: &mut Params,
        materials: &[String],
        res: &Resolution,
        body_density: impl FnOnce() -> f32,
        liquid_density: impl FnOnce() -> [f32; crate::model::MAX_MATERIALS],
    ) -> Result<(), String> {
        for (bead, b, phys, q) in [
            ("mass_kg", self.mass_kg, "density_kg_m3", self.density_kg_m3),
            (
                "stiffness_n_per_m",
                self.stiffness_n_per_m,
                "shear_modulus_pa",
                self.shear_modulus_pa,
            ),
            (
                "damping_n_s_per_m",
                self.damping_n_s_per_m,
                "retardation_time_s",
                self.retardation_time_s,
            ),
            (
                "viscosity_n_s_per_m",
                self.viscosity_n_s_per_m,
                "viscosity_pa_s",
                self.viscosity_pa_s,
            ),
            (
                "liquid_pressure_n",
                self.liquid_pressure_n,
                "liquid_pressure_pa",
                self.liquid_pressure_pa,
            ),
            (
                "liquid_near_pressure_n",
                self.liquid_near_pressure_n,
                "liquid_near_pressure_pa",
                self.liquid_near_pressure_pa,
            ),
            (
                "pressure_n_m",
                self.pressure_n_m,
                "bulk_modulus_pa",
                self.bulk_modulus_pa,
            ),
            (
                "drag_n_s_per_m",
                self.drag_n_s_per_m,
                "drag_n_s_per_m4",
                self.drag_n_s_per_m4,
            ),
        ] {
            if b.is_some() && q.is_some() {
                return Err(format!(
                    "fields `{bead}` and `{phys}` both set: give one (the per-bead or the physical form)"
                ));
            }
        }
        let f64o = |x: Option<f32>| x.map(f64::from);
        let pair = f64o(self.liquid_pressure_pa)
            .map(|x| res.pair_pressure_n(x))
            .or(self.liquid_pressure_n);
        let near = f64o(self.liquid_near_pressure_pa)
            .map(|x| res.pair_pressure_n(x))
            .or(self.liquid_near_pressure_n);
        let targets: Vec<usize> = match &self.material {
            Some(name) => match materials.iter().position(|m| m == name) {
                Some(i) => vec![i],
                None => {
                    return Err(format!(
                        "field `material`: unknown material `{name}` (the scene has: {})",
                        materials.join(", ")
                    ));
                }
            },
            None => (0..materials.len()).collect(),
        };
        for &i in &targets {
            let m = &mut p.materials[i];
            set(&mut m.stiffness_n_per_m, self.stiffness_n_per_m);
            if let Some(g) = self.shear_modulus_pa {
                let k = res.stiffness_for(i, g as f64);
                // The dashpot keeps its retardation time c / k.
                if m.stiffness_n_per_m > 0.0 && self.damping_n_s_per_m.is_none() {
                    m.damping_n_s_per_m *= k / m.stiffness_n_per_m;
                }
                m.stiffness_n_per_m = k;
            }
            set(&mut m.damping_n_s_per_m, self.damping_n_s_per_m);
            if let Some(tau) = self.retardation_time_s {
                m.damping_n_s_per_m = tau * m.stiffness_n_per_m;
            }
            set(&mut m.strain_threshold, self.strain_threshold);
            set(&mut m.mass_kg, self.mass_kg);
            set(
                &mut m.mass_kg,
                f64o(self.density_kg_m3).map(|rho| res.mass_kg(rho)),
            );
            set(&mut m.viscosity_n_s_per_m, self.viscosity_n_s_per_m);
            set(
                &mut m.viscosity_n_s_per_m,
                f64o(self.viscosity_pa_s).map(|eta| res.viscosity_n_s_per_m(eta)),
            );
            set(&mut m.liquid_pressure_n, pair);
            set(&mut m.liquid_near_pressure_n, near.or(pair));
        }
        // The pair pressure's rest density: as given, or "body" where the pressure is set
        // on a material that has none.
        let mut built = None;
        let mut liquid_density = Some(liquid_density);
        let mut own = |i: usize| -> f32 {
            let b = built.get_or_insert_with(|| liquid_density.take().map_or([0.0; 4], |f| f()));
            b.get(i).copied().unwrap_or(0.0)
        };
        for &i in &targets {
            let m = p.materials[i];
            let rest = match self.liquid_rest_density {
                Some(r) => r.resolve(|| own(i)),
                None if pair.is_some()
                    && m.liquid_rest_density == 0.0
                    && m.liquid_pressure_n > 0.0 =>
                {
                    own(i)
                }
                None => m.liquid_rest_density,
            };
            p.materials[i].liquid_rest_density = rest;
        }
        if let Some(r) = self.rest_density {
            p.rest_density = r.resolve(body_density);
        }
        set(&mut p.pressure_n_m, self.pressure_n_m);
        set(
            &mut p.pressure_n_m,
            f64o(self.bulk_modulus_pa).map(|k| res.pressure_n_m(k)),
        );
        set(&mut p.drag_n_s_per_m, self.drag_n_s_per_m);
        set(
            &mut p.drag_n_s_per_m,
            f64o(self.drag_n_s_per_m4).map(|d| res.drag_n_s_per_m(d)),
        );
        set(&mut p.melt_rate_per_s, self.melt_rate_per_s);
        set(&mut p.dt_s, self.dt_s);
        set(&mut p.cutting, self.cutting);
        if let Some(g) = self.gravity_m_s2 {
            p.gravity_m_s2 = g.into();
        }
        if let (Some(f), Some(floor)) = (self.floor_friction, p.floor.as_mut()) {
            floor.friction = f;
        }
        if let (Some(r), Some(sphere)) = (self.sphere_radius_m, p.sphere.as_mut()) {
            sphere.radius_m = r;
        }
        p.validate().map_err(|e| e.to_string())
    }

    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

fn set<T>(field: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *field = v;
    }
}

/// A sphere keyframe: the sphere is here at the event's frame; between keyframes it moves
/// in a straight line at constant speed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereKey {
    pub center_m: [f32; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f32>,
}

/// A camera keyframe; absent fields keep the previous keyframe's (or the scene's) value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKey {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_deg: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_deg: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_m: Option<[f32; 3]>,
}

/// What `cut` cuts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CutWhat {
    /// Every spring with an end within [`crate::session::CUT_REACH`] radii of the sphere's centre.
    Sphere,
    /// Every spring.
    All,
}

/// One `[[event]]`: a time and one or more actions, done in the order of the fields here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<ParamSet>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub melt: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut: Option<CutWhat>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere: Option<SphereKey>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraKey>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pause: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snapshot: Option<String>,
}

impl Event {
    /// An event at `frame` with no actions yet.
    pub fn at(frame: u64) -> Self {
        Self {
            frame: Some(frame),
            ..Default::default()
        }
    }

    fn has_action(&self) -> bool {
        self.reset.is_some()
            || self.set.is_some()
            || self.melt.is_some()
            || self.cut.is_some()
            || self.sphere.is_some()
            || self.camera.is_some()
            || self.pause.is_some()
            || self.resume.is_some()
            || self.snapshot.is_some()
    }
}

/// What to simulate, before any event: the header of a replay file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// A built-in scene name or a scene file (relative to the replay file).
    pub scene: String,
    #[serde(default)]
    pub backend: Backend,
    /// The builder's seed (default: the scene's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beads: Option<u32>,
    /// Connections per bead, for every material.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connections: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integrator: Option<IntegratorKind>,
    /// Simulated seconds per frame.
    #[serde(default = "default_frame_time")]
    pub frame_time_s: f32,
    #[serde(default, skip_serializing_if = "ParamSet::is_empty")]
    pub params: ParamSet,
}

fn default_frame_time() -> f32 {
    1.0 / 30.0
}

impl Setup {
    pub fn for_scene(scene: &str) -> Self {
        Self {
            scene: scene.to_string(),
            backend: Backend::Cpu,
            seed: None,
            beads: None,
            connections: None,
            integrator: None,
            frame_time_s: default_frame_time(),
            params: ParamSet::default(),
        }
    }

    /// The scene with the overrides applied and checked; `base` is the folder scene files
    /// are relative to.
    pub fn load_scene(&self, base: Option<&Path>) -> Result<Scene, crate::scene::SceneError> {
        let by_name = crate::scene::registry::SCENES
            .iter()
            .any(|e| e.name == self.scene);
        let mut scene = if by_name {
            crate::scene::registry::scene(&self.scene)?
        } else {
            let path = match base {
                Some(b) if Path::new(&self.scene).is_relative() => b.join(&self.scene),
                _ => PathBuf::from(&self.scene),
            };
            crate::scene::registry::scene_by_name_or_file(&path.display().to_string()).map_err(
                |e| match e {
                    crate::scene::SceneError::Unknown(_) => {
                        crate::scene::SceneError::Unknown(self.scene.clone())
                    }
                    e => e,
                },
            )?
        };
        if let Some(s) = self.seed {
            scene.seed = s;
        }
        if let Some(b) = self.beads {
            scene.beads = b;
        }
        if let Some(k) = self.connections {
            for m in &mut scene.materials {
                m.connections = k;
            }
        }
        if let Some(i) = self.integrator {
            scene.solver.integrator = i;
        }
        scene.validate()?;
        Ok(scene)
    }
}

/// A whole replay: the setup, its length and its events (each with its frame resolved).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Replay {
    #[serde(flatten)]
    pub setup: Setup,
    /// Frames to play.
    pub frames: u64,
    #[serde(default, rename = "event", skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<Event>,
    /// The folder scene files are relative to (the replay file's).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// The file as parsed, events with their place in the text.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReplay {
    scene: Spanned<String>,
    #[serde(default)]
    backend: Backend,
    seed: Option<u64>,
    beads: Option<u32>,
    connections: Option<u32>,
    integrator: Option<IntegratorKind>,
    frame_time_s: Option<Spanned<f32>>,
    #[serde(default)]
    params: Option<Spanned<ParamSet>>,
    frames: Spanned<u64>,
    #[serde(default, rename = "event")]
    events: Vec<Spanned<Event>>,
}

/// A replay file that cannot be played: the file, the line and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ReplayError {
    pub file: String,
    pub message: String,
}

/// The 1-based line of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

pub const MAX_FRAMES: u64 = 10_000_000;

/// The simulated seconds a frame may cover: a replay's `frame_time_s` and the commands'
/// `--frame-time`.
pub const FRAME_TIME_S: std::ops::RangeInclusive<f32> = 1e-5..=10.0;

impl Replay {
    /// Reads and checks a replay file.
    pub fn from_file(path: &Path) -> Result<Self, ReplayError> {
        let file = path.display().to_string();
        let text = crate::scene::input_file::read_capped_text(
            path,
            crate::scene::input_file::MAX_TOML_BYTES,
            "replay",
        )
        .map_err(|e| ReplayError {
            file: file.clone(),
            message: format!("cannot read: {e}"),
        })?;
        let mut r = Self::from_toml(&text, &file, path.parent())?;
        r.base_dir = path.parent().map(Path::to_path_buf);
        Ok(r)
    }

    /// Parses and checks replay text; `file` names it in errors, `base` is the folder scene
    /// files are relative to. A scene file given as a replay is named as one.
    pub fn from_toml(text: &str, file: &str, base: Option<&Path>) -> Result<Self, ReplayError> {
        let err = |line: usize, message: String| ReplayError {
            file: file.to_string(),
            message: format!("line {line}: {message}"),
        };
        let raw: RawReplay = toml::from_str(text).map_err(|e| ReplayError {
            file: file.to_string(),
            message: if is_scene_file(text) {
                "this is a scene file (it has [[bodies]] or [[materials]]), not a replay: give it as `--scene FILE` (render, sim, export, view), or play it from a replay whose `scene = \"FILE\"` names it".to_string()
            } else {
                crate::scene::one_line_toml_error(text, &e)
            },
        })?;
        let frame_time_s = raw
            .frame_time_s
            .as_ref()
            .map_or(default_frame_time(), |f| *f.get_ref());
        if let Some(f) = &raw.frame_time_s
            && !(f.get_ref().is_finite() && FRAME_TIME_S.contains(f.get_ref()))
        {
            return Err(err(
                line_of(text, f.span().start),
                format!(
                    "field `frame_time_s` = {}: out of range (allowed: {} to {} s)",
                    f.get_ref(),
                    FRAME_TIME_S.start(),
                    FRAME_TIME_S.end()
                ),
            ));
        }
        let frames = *raw.frames.get_ref();
        if !(1..=MAX_FRAMES).contains(&frames) {
            return Err(err(
                line_of(text, raw.frames.span().start),
                format!("field `frames` = {frames}: out of range (allowed: 1 to {MAX_FRAMES})"),
            ));
        }
        let setup = Setup {
            scene: raw.scene.get_ref().clone(),
            backend: raw.backend,
            seed: raw.seed,
            beads: raw.beads,
            connections: raw.connections,
            integrator: raw.integrator,
            frame_time_s,
            params: raw
                .params
                .as_ref()
                .map_or_else(ParamSet::default, |p| p.get_ref().clone()),
        };
        let scene = setup.load_scene(base).map_err(|e| {
            err(
                line_of(text, raw.scene.span().start),
                format!("field `scene`: {e}"),
            )
        })?;
        let materials: Vec<String> = scene.materials.iter().map(|m| m.name.clone()).collect();
        // Check parameter values on the scene's own parameters, with a sphere so that the
        // sphere's fields are checked too.
        let mut probe = Params {
            sphere: Some(crate::sim::SphereObstacle {
                center_m: glam::Vec3A::ZERO,
                radius_m: 0.1,
                velocity_m_per_s: glam::Vec3A::ZERO,
            }),
            ..Params::default()
        };
        if let Some(p) = &raw.params {
            p.get_ref()
                .apply(
                    &mut probe,
                    &materials,
                    &Resolution::probe(materials.len()),
                    || 1.0,
                    || [1.0; 4],
                )
                .map_err(|m| err(line_of(text, p.span().start), format!("[params]: {m}")))?;
        }
        let mut events = Vec::with_capacity(raw.events.len());
        let mut last = (0u64, 0usize);
        // Each snapshot's name and the line it is on: a name names the snapshot's files.
        let mut snapshots: std::collections::HashMap<String, usize> =
            std::collections::HashMap::new();
        // The replay's length in simulated seconds, the range of `time_s`.
        let end_s = frames as f64 * frame_time_s as f64;
        for e in raw.events {
            let line = line_of(text, e.span().start);
            let mut ev = e.into_inner();
            let frame = match (ev.frame, ev.time_s) {
                (Some(f), None) => f,
                (None, Some(t)) => {
                    // A time plays at its nearest frame, so it may round down onto the last.
                    let frame = (t / frame_time_s as f64).round();
                    if !(t.is_finite() && t >= 0.0 && frame <= frames as f64) {
                        let what = if t.is_finite() && t >= 0.0 {
                            // Huge times as 3e301, not three hundred digits.
                            let frame = if frame < 1e15 {
                                format!("{frame}")
                            } else {
                                format!("{frame:e}")
                            };
                            format!("after the replay's end, at frame {frame}")
                        } else {
                            "out of range".into()
                        };
                        return Err(err(
                            line,
                            format!(
                                "field `time_s` = {t}: {what} (allowed: 0 to {} s, the replay's {frames} frames of {frame_time_s} s)",
                                end_s as f32
                            ),
                        ));
                    }
                    frame as u64
                }
                (Some(_), Some(_)) => {
                    return Err(err(line, "give `frame` or `time_s`, not both".into()));
                }
                (None, None) => {
                    return Err(err(line, "event needs a `frame` or a `time_s`".into()));
                }
            };
            if frame > frames {
                return Err(err(
                    line,
                    format!(
                        "field `frame` = {frame}: after the replay's end (allowed: 0 to {frames}, the replay's `frames`)"
                    ),
                ));
            }
            if frame < last.0 {
                return Err(err(
                    line,
                    format!(
                        "field `{}`: time goes backwards (frame {frame} after frame {} at line {})",
                        if ev.time_s.is_some() {
                            "time_s"
                        } else {
                            "frame"
                        },
                        last.0,
                        last.1
                    ),
                ));
            }
            last = (frame, line);
            if !ev.has_action() {
                return Err(err(
                    line,
                    "event has no action (one of: reset, set, melt, cut, sphere, camera, pause, resume, snapshot)".into(),
                ));
            }
            if let Some(s) = &ev.set {
                s.apply(
                    &mut probe,
                    &materials,
                    &Resolution::probe(materials.len()),
                    || 1.0,
                    || [1.0; 4],
                )
                .map_err(|m| err(line, format!("field `set`: {m}")))?;
            }
            if let Some(m) = ev.melt {
                let mut p = probe;
                p.melt_rate_per_s = m;
                p.validate()
                    .map_err(|e| err(line, format!("field `melt`: {e}")))?;
            }
            if let Some(s) = &ev.sphere {
                let mut p = probe;
                if let Some(sp) = p.sphere.as_mut() {
                    sp.center_m = s.center_m.into();
                    sp.radius_m = s.radius_m.unwrap_or(sp.radius_m);
                }
                p.validate()
                    .map_err(|e| err(line, format!("field `sphere`: {e}")))?;
            }
            if let Some(c) = &ev.camera {
                check_camera(c).map_err(|m| err(line, format!("field `camera`: {m}")))?;
            }
            if let Some(name) = &ev.snapshot {
                check_snapshot_name(name).map_err(|m| err(line, m))?;
                if let Some(first) = snapshots.insert(name.clone(), line) {
                    return Err(err(
                        line,
                        format!(
                            "field `snapshot` = {name:?}: the snapshot at line {first} has this name already, and both would write snapshot_{name}.*: each snapshot needs its own name"
                        ),
                    ));
                }
            }
            ev.frame = Some(frame);
            ev.time_s = None;
            events.push(ev);
        }
        Ok(Self {
            setup,
            frames,
            events,
            base_dir: base.map(Path::to_path_buf),
        })
    }

    /// The replay as TOML text (the form [`Replay::from_toml`] reads).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Writes the replay atomically: a temporary file beside `path`, then a rename.
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let text = self.to_toml()?;
        crate::output::write_file(path, text.as_bytes())?;
        Ok(())
    }
}

/// The longest snapshot name, in characters: the name is part of the snapshot's file names
/// (`snapshot_NAME.png`), which the file system limits (255 bytes on most).
pub const MAX_SNAPSHOT_NAME: usize = 64;

/// A snapshot name is 1 to [`MAX_SNAPSHOT_NAME`] letters, digits, `_` and `-`, so its files
/// can be written in any output folder.
fn check_snapshot_name(name: &str) -> Result<(), String> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(format!(
            "field `snapshot` = {name:?}: a snapshot name is letters, digits, `_` and `-`"
        ));
    }
    if name.len() > MAX_SNAPSHOT_NAME {
        return Err(format!(
            "field `snapshot`: the name is {} characters long (allowed: 1 to {MAX_SNAPSHOT_NAME} letters, digits, `_` and `-`)",
            name.len()
        ));
    }
    Ok(())
}

fn check_camera(c: &CameraKey) -> Result<(), String> {
    let range = |name: &str, v: Option<f32>, lo: f32, hi: f32| match v {
        Some(v) if !(v.is_finite() && (lo..=hi).contains(&v)) => Err(format!(
            "`{name}` = {v}: out of range (allowed: {lo} to {hi})"
        )),
        _ => Ok(()),
    };
    range("yaw_deg", c.yaw_deg, -1e5, 1e5)?;
    range("pitch_deg", c.pitch_deg, -89.0, 89.0)?;
    range("distance_m", c.distance_m, 1e-3, 1e4)?;
    for v in c.target_m.unwrap_or_default() {
        range("target_m", Some(v), -1e4, 1e4)?;
    }
    Ok(())
}

/// Whether `text` is a scene file's TOML: a table with the scene's own `bodies` or
/// `materials` arrays, which a replay never has.
fn is_scene_file(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .is_ok_and(|t| t.contains_key("bodies") || t.contains_key("materials"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pair pressure set alone: the near-pressure takes its value and a material
    /// without a rest density takes its built beads' ("body"), the other materials keep
    /// theirs; a rest density given as a number is kept as it is.
    #[test]
    fn a_pair_pressure_set_alone_fills_in_its_near_pressure_and_rest_density() {
        let names = vec!["white".to_string(), "yolk".to_string()];
        let mut p = Params::default();
        p.materials[1].liquid_rest_density = 0.7;
        let set = ParamSet {
            material: Some("white".into()),
            liquid_pressure_n: Some(2.0),
            ..Default::default()
        };
        set.apply(
            &mut p,
            &names,
            &Resolution::probe(names.len()),
            || 1.0,
            || [3.5, 4.5, 0.0, 0.0],
        )
        .expect("valid");
        let (w, y) = (p.materials[0], p.materials[1]);
        assert_eq!(
            (
                w.liquid_pressure_n,
                w.liquid_near_pressure_n,
                w.liquid_rest_density
            ),
            (2.0, 2.0, 3.5)
        );
        assert_eq!(
            (
                y.liquid_pressure_n,
                y.liquid_near_pressure_n,
                y.liquid_rest_density
            ),
            (0.0, 0.0, 0.7)
        );
        let set = ParamSet {
            liquid_pressure_n: Some(1.0),
            liquid_near_pressure_n: Some(5.0),
            liquid_rest_density: Some(crate::scene::RestDensity::Value(2.0)),
            ..Default::default()
        };
        set.apply(
            &mut p,
            &names,
            &Resolution::probe(names.len()),
            || 1.0,
            || panic!("not asked"),
        )
        .expect("valid");
        for m in &p.materials[..2] {
            assert_eq!(
                (
                    m.liquid_pressure_n,
                    m.liquid_near_pressure_n,
                    m.liquid_rest_density
                ),
                (1.0, 5.0, 2.0)
            );
        }
    }
}
