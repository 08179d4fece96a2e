//! Scenes: what bodies exist, what they are made of, what they hit, and how they are solved.
//!
//! A scene is a TOML file (format in doc/formats.md, commented example in
//! `assets/scenes/bunny.toml`) or one of the built-in scenes of [`registry`]. Loading checks
//! every field against its allowed range, so the builder and the solver only ever see sane
//! values; a bad file gives one [`SceneError`] naming the file, the field and the range.

pub use crate::input_file;
pub mod registry;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::model::MAX_MATERIALS;
/// The most connections (table width) a bead may have.
pub const MAX_CONNECTIONS: u32 = 64;
/// The most beads a scene may ask for.
pub const MAX_BEADS: u32 = 16_000_000;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}` = {value} is out of range (allowed: {allowed})")]
    Field {
        file: String,
        field: String,
        value: String,
        allowed: String,
    },
    /// The reason is in the one line and not a `source`, so a report of the error chain
    /// does not say it twice.
    #[error("{file}: cannot read: {reason}")]
    Io {
        file: String,
        reason: std::io::Error,
    },
    #[error("unknown scene `{0}` (run `springbead scenes` for the list)")]
    Unknown(String),
}

/// A whole scene as read from a file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name, used by `--scene`.
    pub name: String,
    /// One line for `springbead scenes`.
    #[serde(default)]
    pub description: String,
    /// Beads filling all volumetric bodies together (chains bring their own count).
    #[serde(default = "default_beads")]
    pub beads: u32,
    /// Seed of every random choice the builder makes.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Radius, in bead spacings, within which beta springs find their partners.
    #[serde(default = "default_link_radius")]
    pub link_radius_spacings: f32,
    pub materials: Vec<MaterialDesc>,
    pub bodies: Vec<BodyDesc>,
    #[serde(default)]
    pub sphere: Option<SphereDesc>,
    #[serde(default)]
    pub floor: Option<FloorDesc>,
    #[serde(default)]
    pub solver: SolverDesc,
    #[serde(default)]
    pub camera: CameraDesc,
    /// Folder that relative mesh paths are resolved against (not part of the file).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
    /// Where the scene came from, for error messages (not part of the file).
    #[serde(skip)]
    pub origin: String,
}

fn default_beads() -> u32 {
    20_000
}
fn default_seed() -> u64 {
    1
}
fn default_link_radius() -> f32 {
    2.5
}

/// What a material is made of. Springs between two materials use the mean of both.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    pub name: String,
    /// Springs per bead: 2 alpha (the chain) + the rest beta (cross-links).
    pub connections: u32,
    /// Hooke constant of one spring, N/m (the paper's per-bead form; or `shear_modulus_pa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_n_per_m: Option<f32>,
    /// Dashpot along one spring, N·s/m (per-bead form; or `retardation_time_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_n_s_per_m: Option<f32>,
    /// A spring whose strain |d|/L0 - 1 exceeds this is cut. Use a large value to never cut.
    #[serde(default = "default_strain")]
    pub strain_threshold: f32,
    /// Mass of one bead, kg (per-bead form; or `density_kg_m3`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f32>,
    /// Density, kg/m³: each bead weighs the density times the volume it stands for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f32>,
    /// Shear modulus, Pa: the springs' stiffness is set from the springs the body has
    /// (`body::units`), so a finer body is the same material.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_modulus_pa: Option<f32>,
    /// Retardation time of a spring and its dashpot, s: damping = this × stiffness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retardation_time_s: Option<f32>,
    /// Liquid viscosity, N·s/m (per-bead form; or `viscosity_pa_s`): pulls each bead toward
    /// its neighbours' mean velocity (0: none). Acts where the scene has pressure.
    #[serde(default)]
    pub viscosity_n_s_per_m: f32,
    /// Liquid viscosity, Pa·s (physical form of `viscosity_n_s_per_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscosity_pa_s: Option<f32>,
    /// The liquid's pair pressure, N (0: off): beads closer than the histogram's cell push
    /// apart above the rest density and pull together below it, so a melted body keeps its
    /// volume (`sim::cpu::liquid_pairs`). Acts with or without the scene's pressure.
    #[serde(default)]
    pub liquid_pressure_n: f32,
    /// The liquid's near-pressure, N: a repulsion at short range that keeps beads from
    /// clumping. Default: the pair pressure's value.
    #[serde(default)]
    pub liquid_near_pressure_n: Option<f32>,
    /// The pair pressure as a pressure, Pa (physical form of `liquid_pressure_n`: the force
    /// is this times a bead's cross-section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_pressure_pa: Option<f32>,
    /// The near-pressure as a pressure, Pa. Default: `liquid_pressure_pa`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub liquid_near_pressure_pa: Option<f32>,
    /// The pair pressure's rest density, a kernel sum: a number, or "body" (the default):
    /// this material's beads' mean as built.
    #[serde(default = "default_liquid_rest")]
    pub liquid_rest_density: RestDensity,
    /// Display colour, linear RGB in 0..1.
    #[serde(default = "default_color")]
    pub color: [f32; 3],
    /// How much of the light a layer of this material stops in the pictures, 0 (clear) to
    /// 1 (opaque, the default): the egg white's is low, so the yolk shows through it.
    #[serde(default = "default_opacity")]
    pub opacity: f32,
}

impl MaterialDesc {
    /// This material in the paper's per-bead form: these constants, the physical fields
    /// (and the liquid's, which take one form with them) cleared.
    pub fn set_per_bead(&mut self, mass_kg: f32, stiffness_n_per_m: f32, damping_n_s_per_m: f32) {
        self.mass_kg = Some(mass_kg);
        self.stiffness_n_per_m = Some(stiffness_n_per_m);
        self.damping_n_s_per_m = Some(damping_n_s_per_m);
        self.density_kg_m3 = None;
        self.shear_modulus_pa = None;
        self.retardation_time_s = None;
        self.viscosity_pa_s = None;
        self.liquid_pressure_pa = None;
        self.liquid_near_pressure_pa = None;
    }

    /// Whether the material is given in physical units (density, shear modulus,
    /// retardation time) rather than the paper's per-bead form.
    pub fn is_physical(&self) -> bool {
        self.density_kg_m3.is_some()
            || self.shear_modulus_pa.is_some()
            || self.retardation_time_s.is_some()
    }
}

fn default_liquid_rest() -> RestDensity {
    RestDensity::Named(RestDensityName::Body)
}
fn default_opacity() -> f32 {
    1.0
}
fn default_strain() -> f32 {
    0.6
}
fn default_color() -> [f32; 3] {
    [0.8, 0.7, 0.6]
}

/// One body: a shape filled with beads of one material.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyDesc {
    /// Name of an entry of `materials`.
    pub material: String,
    pub shape: ShapeDesc,
    /// Centre of the shape's bounding box, m.
    #[serde(default)]
    pub center_m: [f32; 3],
}

/// The shape a body fills. Where shapes overlap, the later body owns the beads.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeDesc {
    /// A closed triangle mesh (OBJ), scaled so its largest extent is `size_m`.
    /// `path` is relative to the scene file; `builtin:bunny.obj` names the embedded bunny.
    Mesh {
        path: String,
        size_m: f32,
    },
    Sphere {
        radius_m: f32,
    },
    Ellipsoid {
        radii_m: [f32; 3],
    },
    Box {
        half_extents_m: [f32; 3],
    },
    /// A straight chain of beads along x, alpha springs only (not filled from `beads`).
    Chain {
        beads: u32,
        spacing_m: f32,
    },
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SphereDesc {
    pub center_m: [f32; 3],
    pub radius_m: f32,
    #[serde(default)]
    pub velocity_m_per_s: [f32; 3],
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FloorDesc {
    #[serde(default)]
    pub height_m: f32,
    /// Coulomb friction coefficient against the floor.
    #[serde(default = "default_friction")]
    pub friction: f32,
}

fn default_friction() -> f32 {
    0.5
}

/// Solver settings of a scene; each maps onto a field of [`crate::sim::Params`].
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SolverDesc {
    /// Time step, s. Absent: chosen from the scene's stability bound (`dt_safety` of the
    /// integrator's predicted critical step).
    pub dt_s: Option<f32>,
    /// Fraction of the predicted critical step the automatic time step takes.
    pub dt_safety: f32,
    /// With a tolerance (relative error of positions, see doc/formats.md), the solver picks the
    /// cheapest integrator and time step that meet it on this scene.
    pub tolerance: Option<f32>,
    pub integrator: crate::model::IntegratorKind,
    pub gravity_m_s2: [f32; 3],
    /// Pressure strength k_p in N·m: force = -k_p * gradient of beads per cell (the
    /// per-bead form; absent: `bulk_modulus_pa`, or 0.002).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_n_m: Option<f32>,
    /// The pressure as a bulk modulus, Pa (physical form of `pressure_n_m`, scaled with
    /// the bead's volume so that a finer body has the same pressure).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bulk_modulus_pa: Option<f32>,
    /// Rest density of the pressure's state equation, beads per histogram cell, or "body":
    /// the built body's own density. 0 (the default): the paper's pure repulsion. Above 0,
    /// beads below it pull together, so a body whose springs are cut stays a liquid.
    pub rest_density: RestDensity,
    /// Histogram cell size in bead spacings.
    pub cell_spacings: f32,
    /// Friction of each bead with its surroundings (Rouse's zeta), N·s/m.
    pub drag_n_s_per_m: f32,
    /// The friction per volume, N·s/m⁴ (physical form of `drag_n_s_per_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drag_n_s_per_m4: Option<f32>,
    /// Probability per second that an alive spring is cut by melting (the share of the
    /// alive springs cut per second, while that is small).
    pub melt_rate_per_s: f32,
    /// Strain cutting on or off.
    pub cutting: bool,
}

impl Default for SolverDesc {
    fn default() -> Self {
        let p = crate::model::Params::default();
        Self {
            dt_s: None,
            dt_safety: 0.5,
            tolerance: None,
            integrator: crate::model::IntegratorKind::ExplicitEuler,
            gravity_m_s2: p.gravity_m_s2.to_array(),
            pressure_n_m: None,
            bulk_modulus_pa: None,
            rest_density: RestDensity::Value(p.rest_density),
            cell_spacings: 2.0,
            drag_n_s_per_m: p.drag_n_s_per_m,
            drag_n_s_per_m4: None,
            melt_rate_per_s: p.melt_rate_per_s,
            cutting: p.cutting,
        }
    }
}

/// A rest density: beads per histogram cell, or "body", the density of the body as built
/// (or as it is when a replay's event sets it).
///
/// Read by hand rather than as an untagged enum, whose error ("did not match any variant")
/// says neither what was wrong nor what is allowed.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
#[serde(untagged)]
pub enum RestDensity {
    Value(f32),
    Named(RestDensityName),
}

/// The largest rest density given as a number, beads per cell (or a kernel sum).
pub const MAX_REST_DENSITY: f32 = 1e4;

impl<'de> Deserialize<'de> for RestDensity {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = RestDensity;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(
                    f,
                    "a rest density: a number from 0 to {MAX_REST_DENSITY}, or \"body\" (the built body's own)"
                )
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<RestDensity, E> {
                Ok(RestDensity::Value(v as f32))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RestDensity, E> {
                Ok(RestDensity::Value(v as f32))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RestDensity, E> {
                Ok(RestDensity::Value(v as f32))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RestDensity, E> {
                match v {
                    "body" => Ok(RestDensity::Named(RestDensityName::Body)),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The one named rest density.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RestDensityName {
    Body,
}

impl RestDensity {
    /// The density in beads per cell, with `body` the body's own.
    pub fn resolve(self, body: impl FnOnce() -> f32) -> f32 {
        match self {
            Self::Value(v) => v,
            Self::Named(RestDensityName::Body) => body(),
        }
    }
}

/// Orbit camera of the viewer and renderer.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CameraDesc {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub distance_m: f32,
    pub target_m: [f32; 3],
    pub fov_deg: f32,
}

impl Default for CameraDesc {
    fn default() -> Self {
        Self {
            yaw_deg: 30.0,
            pitch_deg: 20.0,
            distance_m: 2.5,
            target_m: [0.0, 0.4, 0.0],
            fov_deg: 45.0,
        }
    }
}

impl Scene {
    /// The display colour of material `i` (linear RGB), the first material's where the
    /// scene has fewer (white for a scene of none): the one rule every picture colours by.
    pub fn material_color(&self, i: usize) -> [f32; 3] {
        self.materials
            .get(i)
            .or(self.materials.first())
            .map_or([1.0; 3], |m| m.color)
    }

    /// The opacity of material `i` (0 clear .. 1 opaque), by the same rule as
    /// [`Scene::material_color`].
    pub fn material_opacity(&self, i: usize) -> f32 {
        self.materials
            .get(i)
            .or(self.materials.first())
            .map_or(1.0, |m| m.opacity)
    }

    /// Whether the scene is the same material at any bead count: every body fills a volume
    /// with a material in physical units, and the pressure and the drag are physical (or
    /// none). A per-bead scene is another material at another count.
    pub fn same_material_at_any_count(&self) -> bool {
        let s = &self.solver;
        !self.bodies.is_empty()
            && self.bodies.iter().all(|b| {
                !matches!(b.shape, ShapeDesc::Chain { .. })
                    && self
                        .materials
                        .iter()
                        .any(|m| m.name == b.material && m.is_physical())
            })
            && s.pressure_n_m.is_none()
            && s.bulk_modulus_pa.is_some()
            && (s.drag_n_s_per_m4.is_some() || s.drag_n_s_per_m == 0.0)
    }

    /// Reads and checks a scene file.
    pub fn from_file(path: &Path) -> Result<Self, SceneError> {
        let file = path.display().to_string();
        let text = input_file::read_capped_text(path, input_file::MAX_TOML_BYTES, "scene")
            .map_err(|reason| SceneError::Io {
                file: file.clone(),
                reason,
            })?;
        let mut scene = Self::from_toml(&text, &file)?;
        scene.base_dir = path.parent().map(Path::to_path_buf);
        Ok(scene)
    }

    /// Parses and checks scene text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            file: origin.to_string(),
            message: one_line_toml_error(text, &e),
        })?;
        scene.origin = origin.to_string();
        scene.validate()?;
        Ok(scene)
    }

    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), SceneError> {
        let v = Validator { file: &self.origin };
        let has_volume = self
            .bodies
            .iter()
            .any(|b| !matches!(b.shape, ShapeDesc::Chain { .. }));
        if has_volume {
            v.range_u("beads", self.beads as f64, 1.0, MAX_BEADS as f64)?;
        }
        v.range("link_radius_spacings", self.link_radius_spacings, 1.0, 10.0)?;
        if self.materials.is_empty() || self.materials.len() > MAX_MATERIALS {
            return Err(v.err(
                "materials",
                format!("{} entries", self.materials.len()),
                format!("1..={MAX_MATERIALS} entries"),
            ));
        }
        for (i, m) in self.materials.iter().enumerate() {
            let f = |name: &str| format!("materials[{i}].{name}");
            v.range_u(
                &f("connections"),
                m.connections as f64,
                1.0,
                MAX_CONNECTIONS as f64,
            )?;
            v.material_form(i, m)?;
            let opt = |name: &str, x: Option<f32>, lo: f32, hi: f32| match x {
                Some(x) => v.range(&f(name), x, lo, hi),
                None => Ok(()),
            };
            opt("stiffness_n_per_m", m.stiffness_n_per_m, 0.0, 1e9)?;
            opt("damping_n_s_per_m", m.damping_n_s_per_m, 0.0, 1e9)?;
            v.range(&f("strain_threshold"), m.strain_threshold, 1e-4, 1e9)?;
            opt("mass_kg", m.mass_kg, 1e-9, 1e6)?;
            opt("density_kg_m3", m.density_kg_m3, 1e-3, 1e5)?;
            opt("shear_modulus_pa", m.shear_modulus_pa, 0.0, 1e12)?;
            opt("retardation_time_s", m.retardation_time_s, 0.0, 1e3)?;
            v.range(&f("viscosity_n_s_per_m"), m.viscosity_n_s_per_m, 0.0, 1e6)?;
            opt("viscosity_pa_s", m.viscosity_pa_s, 0.0, 1e9)?;
            v.range(&f("liquid_pressure_n"), m.liquid_pressure_n, 0.0, 1e6)?;
            opt("liquid_pressure_pa", m.liquid_pressure_pa, 0.0, 1e12)?;
            opt(
                "liquid_near_pressure_pa",
                m.liquid_near_pressure_pa,
                0.0,
                1e12,
            )?;
            if let Some(near) = m.liquid_near_pressure_n {
                v.range(&f("liquid_near_pressure_n"), near, 0.0, 1e6)?;
            }
            if let RestDensity::Value(r) = m.liquid_rest_density {
                v.range(&f("liquid_rest_density"), r, 0.0, MAX_REST_DENSITY)?;
            }
            for (c, value) in m.color.iter().enumerate() {
                v.range(&f(&format!("color[{c}]")), *value, 0.0, 1.0)?;
            }
            v.range(&f("opacity"), m.opacity, 0.0, 1.0)?;
            if self.materials[..i].iter().any(|o| o.name == m.name) {
                return Err(v.err(&f("name"), format!("{:?}", m.name), "a unique name".into()));
            }
        }
        if self.bodies.is_empty() {
            return Err(v.err("bodies", "0 entries".into(), "at least 1 entry".into()));
        }
        for (i, b) in self.bodies.iter().enumerate() {
            let f = |name: &str| format!("bodies[{i}].{name}");
            if !self.materials.iter().any(|m| m.name == b.material) {
                let names: Vec<_> = self.materials.iter().map(|m| m.name.as_str()).collect();
                return Err(v.err(
                    &f("material"),
                    format!("{:?}", b.material),
                    format!("one of {names:?}"),
                ));
            }
            for (c, x) in b.center_m.iter().enumerate() {
                v.range(&f(&format!("center_m[{c}]")), *x, -1e4, 1e4)?;
            }
            match &b.shape {
                ShapeDesc::Mesh { size_m, path } => {
                    v.range(&f("shape.size_m"), *size_m, 1e-4, 1e4)?;
                    if path.is_empty() {
                        return Err(v.err(&f("shape.path"), "\"\"".into(), "a file".into()));
                    }
                }
                ShapeDesc::Sphere { radius_m } => {
                    v.range(&f("shape.radius_m"), *radius_m, 1e-4, 1e4)?
                }
                ShapeDesc::Ellipsoid { radii_m } => {
                    for (c, r) in radii_m.iter().enumerate() {
                        v.range(&f(&format!("shape.radii_m[{c}]")), *r, 1e-4, 1e4)?;
                    }
                }
                ShapeDesc::Box { half_extents_m } => {
                    for (c, r) in half_extents_m.iter().enumerate() {
                        v.range(&f(&format!("shape.half_extents_m[{c}]")), *r, 1e-4, 1e4)?;
                    }
                }
                ShapeDesc::Chain { beads, spacing_m } => {
                    if self
                        .materials
                        .iter()
                        .any(|m| m.name == b.material && m.is_physical())
                    {
                        return Err(v.err(
                            &f("material"),
                            format!("{:?}", b.material),
                            "a material in the per-bead form: a chain fills no volume, so a density or a modulus means nothing to it".into(),
                        ));
                    }
                    v.range_u(&f("shape.beads"), *beads as f64, 2.0, MAX_BEADS as f64)?;
                    v.range(&f("shape.spacing_m"), *spacing_m, 1e-5, 1e3)?;
                }
            }
        }
        if let Some(s) = &self.sphere {
            v.range("sphere.radius_m", s.radius_m, 1e-4, 1e4)?;
            for c in 0..3 {
                v.range(&format!("sphere.center_m[{c}]"), s.center_m[c], -1e4, 1e4)?;
                v.range(
                    &format!("sphere.velocity_m_per_s[{c}]"),
                    s.velocity_m_per_s[c],
                    -1e3,
                    1e3,
                )?;
            }
        }
        if let Some(fl) = &self.floor {
            v.range("floor.height_m", fl.height_m, -1e4, 1e4)?;
            v.range("floor.friction", fl.friction, 0.0, 10.0)?;
        }
        let s = &self.solver;
        if let Some(dt) = s.dt_s {
            v.range("solver.dt_s", dt, 1e-7, 0.1)?;
        }
        v.range("solver.dt_safety", s.dt_safety, 0.01, 1.0)?;
        if let Some(t) = s.tolerance {
            v.range("solver.tolerance", t, 1e-6, 1.0)?;
        }
        for c in 0..3 {
            v.range(
                &format!("solver.gravity_m_s2[{c}]"),
                s.gravity_m_s2[c],
                -1e3,
                1e3,
            )?;
        }
        if let Some(k) = s.pressure_n_m {
            v.range("solver.pressure_n_m", k, 0.0, 1e6)?;
        }
        if let Some(k) = s.bulk_modulus_pa {
            v.range("solver.bulk_modulus_pa", k, 0.0, 1e12)?;
            if s.pressure_n_m.is_some() {
                return Err(v.err(
                    "solver.bulk_modulus_pa",
                    k.to_string(),
                    "absent where `pressure_n_m` is given (one form of the pressure)".into(),
                ));
            }
        }
        if let Some(d) = s.drag_n_s_per_m4 {
            v.range("solver.drag_n_s_per_m4", d, 0.0, 1e9)?;
            if s.drag_n_s_per_m != 0.0 {
                return Err(v.err(
                    "solver.drag_n_s_per_m4",
                    d.to_string(),
                    "absent where `drag_n_s_per_m` is given (one form of the drag)".into(),
                ));
            }
        }
        if let RestDensity::Value(r) = s.rest_density {
            v.range("solver.rest_density", r, 0.0, MAX_REST_DENSITY)?;
        }
        v.range("solver.cell_spacings", s.cell_spacings, 0.5, 16.0)?;
        v.range("solver.drag_n_s_per_m", s.drag_n_s_per_m, 0.0, 1e6)?;
        v.range("solver.melt_rate_per_s", s.melt_rate_per_s, 0.0, 1e3)?;
        let c = &self.camera;
        v.range("camera.distance_m", c.distance_m, 1e-3, 1e5)?;
        v.range("camera.fov_deg", c.fov_deg, 1.0, 170.0)?;
        v.range("camera.pitch_deg", c.pitch_deg, -89.0, 89.0)?;
        Ok(())
    }

    /// The material index of each body.
    pub fn material_index(&self, name: &str) -> Option<usize> {
        self.materials.iter().position(|m| m.name == name)
    }

    /// Resolves a mesh path of this scene to its OBJ text.
    pub fn mesh_source(&self, path: &str) -> Result<(String, Vec<u8>), SceneError> {
        if let Some(name) = path.strip_prefix("builtin:") {
            return registry::builtin_asset(name)
                .map(|bytes| (path.to_string(), bytes.to_vec()))
                .ok_or_else(|| SceneError::Field {
                    file: self.origin.clone(),
                    field: "bodies[].shape.path".into(),
                    value: format!("{path:?}"),
                    allowed: format!("a file, or one of {:?}", registry::builtin_asset_names()),
                });
        }
        let full = match &self.base_dir {
            Some(dir) => dir.join(path),
            None => PathBuf::from(path),
        };
        let file = full.display().to_string();
        input_file::read_capped(&full, input_file::MAX_MESH_BYTES, "mesh")
            .map(|bytes| (file.clone(), bytes))
            .map_err(|reason| SceneError::Io { file, reason })
    }
}

struct Validator<'a> {
    file: &'a str,
}

impl Validator<'_> {
    fn err(&self, field: &str, value: String, allowed: String) -> SceneError {
        SceneError::Field {
            file: self.file.to_string(),
            field: field.to_string(),
            value,
            allowed,
        }
    }

    fn range(&self, field: &str, value: f32, lo: f32, hi: f32) -> Result<(), SceneError> {
        if value.is_finite() && value >= lo && value <= hi {
            Ok(())
        } else {
            Err(self.err(field, format!("{value}"), format!("{lo} to {hi}")))
        }
    }

    /// A material is given in one form: per bead (`mass_kg`, `stiffness_n_per_m`,
    /// `damping_n_s_per_m`, and the liquid's `_n` fields) or physical (`density_kg_m3`,
    /// `shear_modulus_pa`, `retardation_time_s`, and the liquid's `_pa` fields), each
    /// quantity exactly once.
    fn material_form(&self, i: usize, m: &MaterialDesc) -> Result<(), SceneError> {
        let f = |name: &str| format!("materials[{i}].{name}");
        let pairs = [
            ("mass_kg", m.mass_kg, "density_kg_m3", m.density_kg_m3),
            (
                "stiffness_n_per_m",
                m.stiffness_n_per_m,
                "shear_modulus_pa",
                m.shear_modulus_pa,
            ),
            (
                "damping_n_s_per_m",
                m.damping_n_s_per_m,
                "retardation_time_s",
                m.retardation_time_s,
            ),
        ];
        let physical = m.is_physical();
        for (bead, b, phys, p) in pairs {
            match (b, p, physical) {
                (Some(_), None, false) | (None, Some(_), true) => {}
                (None, None, _) => {
                    return Err(self.err(
                        &f(if physical { phys } else { bead }),
                        "absent".into(),
                        format!("a value: give `{bead}` (per bead) or `{phys}` (physical)"),
                    ));
                }
                (Some(x), _, true) => {
                    return Err(self.err(
                        &f(bead),
                        x.to_string(),
                        format!(
                            "absent in a material in physical units: give `{phys}` instead (one form per material)"
                        ),
                    ));
                }
                (_, Some(x), false) => {
                    return Err(self.err(
                        &f(phys),
                        x.to_string(),
                        format!(
                            "absent in a per-bead material: give `{bead}` (one form per material)"
                        ),
                    ));
                }
            }
        }
        let liquid = [
            (
                "viscosity_n_s_per_m",
                m.viscosity_n_s_per_m != 0.0,
                "viscosity_pa_s",
                m.viscosity_pa_s.is_some(),
            ),
            (
                "liquid_pressure_n",
                m.liquid_pressure_n != 0.0,
                "liquid_pressure_pa",
                m.liquid_pressure_pa.is_some(),
            ),
            (
                "liquid_near_pressure_n",
                m.liquid_near_pressure_n.is_some(),
                "liquid_near_pressure_pa",
                m.liquid_near_pressure_pa.is_some(),
            ),
        ];
        for (bead, has_bead, phys, has_phys) in liquid {
            if physical && has_bead {
                return Err(self.err(
                    &f(bead),
                    "set".into(),
                    format!("absent in a material in physical units: give `{phys}`"),
                ));
            }
            if !physical && has_phys {
                return Err(self.err(
                    &f(phys),
                    "set".into(),
                    format!("absent in a per-bead material: give `{bead}`"),
                ));
            }
        }
        Ok(())
    }

    fn range_u(&self, field: &str, value: f64, lo: f64, hi: f64) -> Result<(), SceneError> {
        if value >= lo && value <= hi {
            Ok(())
        } else {
            Err(self.err(field, format!("{value}"), format!("{lo} to {hi}")))
        }
    }
}

/// Folds toml's multi-line error report into one line with its line and column, and the
/// field where the error is in a value (toml's message names the type, not the field).
pub(crate) fn one_line_toml_error(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().replace('\n', " ");
    match e.span() {
        Some(span) if text.is_char_boundary(span.start.min(text.len())) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
            match field_at(text, before.len()) {
                Some(field) => format!("line {line}, column {col}: field `{field}`: {message}"),
                None => format!("line {line}, column {col}: {message}"),
            }
        }
        _ => message,
    }
}

/// The name of the field whose value starts at byte `offset` of `text`, as the scene checks
/// name fields (`solver.rest_density`, `materials[1].liquid_rest_density`,
/// `event[0].set.rest_density`): the table header above, the inline table around it and the
/// bare key before `=`. `None` where `offset` is not at a value after a bare key.
fn field_at(text: &str, offset: usize) -> Option<String> {
    let line_start = text[..offset].rfind('\n').map_or(0, |p| p + 1);
    let before = &text[line_start..offset];
    let mut path = Vec::new();
    if let Some(table) = header_above(&text[..line_start]) {
        path.push(table);
    }
    // The keys of the inline tables the value is in (`set = { rest_density = ...`): the
    // `{` left open before it, outside strings.
    let mut open = Vec::new();
    let mut chars = before.char_indices();
    let mut quote = None;
    while let Some((i, c)) = chars.next() {
        match (quote, c) {
            (Some('"'), '\\') => {
                chars.next();
            }
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '{') => open.push(i),
            (None, '}') => {
                open.pop();
            }
            (None, '#') => return None,
            (None, _) => {}
        }
    }
    if quote.is_some() {
        return None;
    }
    for &i in &open {
        path.push(key_before(&before[..i])?.to_string());
    }
    path.push(key_before(before)?.to_string());
    Some(path.join("."))
}

fn is_key_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')
}

/// The bare (or dotted) key of `text` ending in `key =`.
fn key_before(text: &str) -> Option<&str> {
    let text = text.trim_end().strip_suffix('=')?.trim_end();
    let start = text.rfind(|c| !is_key_char(c)).map_or(0, |p| p + 1);
    let key = &text[start..];
    (!key.is_empty() && !key.starts_with('.') && !key.ends_with('.')).then_some(key)
}

/// The last table header of `text`: `solver` for `[solver]`, `materials[1]` for the second
/// `[[materials]]`.
fn header_above(text: &str) -> Option<String> {
    let header = |line: &str| -> Option<(bool, String)> {
        let line = line.trim();
        let (array, rest) = match line.strip_prefix("[[") {
            Some(rest) => (true, rest.split_once("]]")?.0),
            None => (false, line.strip_prefix('[')?.split_once(']')?.0),
        };
        let name: String = rest.split('.').map(str::trim).collect::<Vec<_>>().join(".");
        // A line of a multi-line array (`[1, 2],`) is no header.
        (!name.is_empty() && name.chars().all(is_key_char)).then_some((array, name))
    };
    let (array, name) = text.lines().rev().find_map(header)?;
    if !array {
        return Some(name);
    }
    let index = text
        .lines()
        .filter_map(header)
        .filter(|(a, n)| *a && *n == name)
        .count()
        - 1;
    Some(format!("{name}[{index}]"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_toml_error_in_a_value_names_its_field() {
        let text = "top = 1\n[solver]\nrest_density = 2\n[[m]]\na = 1\n[[m]]\n\
                    s = { kind = \"x{\", r = 3 }\n";
        let at = |needle: &str| field_at(text, text.find(needle).expect("in text"));
        assert_eq!(at("1\n[solver]").as_deref(), Some("top"));
        assert_eq!(at("2").as_deref(), Some("solver.rest_density"));
        assert_eq!(at("1\n[[m]]\ns").as_deref(), Some("m[0].a"));
        assert_eq!(at("3").as_deref(), Some("m[1].s.r"));
        // A key itself, or inside a string, is no value after a key.
        assert_eq!(at("rest_density"), None);
        assert_eq!(at("x{"), None);
    }
}
