//! The solver's parameters: one plain `Copy + Default` struct, changed freely between steps.

use glam::Vec3A;

/// The most materials one scene may define (the solver keeps them in a fixed array).
pub const MAX_MATERIALS: usize = 4;

/// What one material's springs and beads are made of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaterialParams {
    /// Hooke constant of one spring, N/m. Default 400.
    pub stiffness_n_per_m: f32,
    /// Dashpot along one spring, N·s/m. Default 0.6.
    pub damping_n_s_per_m: f32,
    /// Strain |d|/L0 - 1 above which a spring is cut. Default 0.5.
    pub strain_threshold: f32,
    /// Mass of one bead, kg. Default 0.01.
    pub mass_kg: f32,
    /// Liquid viscosity: each bead is pulled toward the mean velocity of the beads around
    /// it (their histogram cells), with this coefficient, N·s/m. It damps the neighbours'
    /// relative motion only, so a falling liquid still falls. Default 0 (off).
    pub viscosity_n_s_per_m: f32,
    /// The liquid's pair pressure k, N: beads within the histogram's cell h of each other
    /// push apart with k (ρ - ρ₀)(1 - r/h), ρ a bead's kernel sum Σ (1 - r/h)² (see
    /// `sim::cpu::liquid_pairs`); cohesive below `liquid_rest_density`. Default 0 (off).
    pub liquid_pressure_n: f32,
    /// The liquid's near-pressure kⁿ, N: always repulsive, kⁿ ρⁿ (1 - r/h)², ρⁿ = Σ (1 - r/h)³,
    /// so beads do not clump below the cell. Default 0.
    pub liquid_near_pressure_n: f32,
    /// The pair pressure's rest density ρ₀, a kernel sum (a bead's Σ (1 - r/h)²). Default 0.
    pub liquid_rest_density: f32,
}

impl Default for MaterialParams {
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 400.0,
            damping_n_s_per_m: 0.6,
            strain_threshold: 0.5,
            mass_kg: 0.01,
            viscosity_n_s_per_m: 0.0,
            liquid_pressure_n: 0.0,
            liquid_near_pressure_n: 0.0,
            liquid_rest_density: 0.0,
        }
    }
}

/// A solid sphere that beads cannot enter. It moves with `velocity_m_per_s` each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereObstacle {
    /// Centre, m.
    pub center_m: Vec3A,
    /// Radius, m.
    pub radius_m: f32,
    /// Velocity, m/s.
    pub velocity_m_per_s: Vec3A,
}

/// The floor plane y = `height_m`, with Coulomb friction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorObstacle {
    /// Height of the plane, m.
    pub height_m: f32,
    /// Coulomb friction coefficient (dimensionless).
    pub friction: f32,
}

/// Every parameter of a step. Springs between two materials use the mean of both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Time step, s. Default 0.5 ms.
    pub dt_s: f32,
    /// Gravity, m/s². Default (0, -9.81, 0).
    pub gravity_m_s2: Vec3A,
    /// Pressure strength k_p, N·m: force = -k_p ∇ρ with ρ in beads per cell. Default 0.002.
    pub pressure_n_m: f32,
    /// Rest density of the pressure's equation of state, beads per histogram cell. 0 (the
    /// default) is the paper's pure repulsion, P = k_p ρ²/2; above 0 the state equation is
    /// P = k_p ρ² (ρ - ρ₀) / (2 (ρ + ρ₀)): negative (cohesive) below ρ₀, repulsive above,
    /// so a body whose springs are cut holds together as a liquid.
    pub rest_density: f32,
    /// Histogram cell edge, m. Default 0.05; scenes set it from the bead spacing.
    pub cell_m: f32,
    /// Friction of each bead with its surroundings (Rouse's ζ), N·s/m. Default 0.
    pub drag_n_s_per_m: f32,
    /// Probability per second that an alive spring is cut by melting. Default 0.
    pub melt_rate_per_s: f32,
    /// Strain cutting on or off. Default on.
    pub cutting: bool,
    /// The solid sphere, if any. Default none.
    pub sphere: Option<SphereObstacle>,
    /// The floor, if any. Default none.
    pub floor: Option<FloorObstacle>,
    /// Material parameters by material index. Default: all [`MaterialParams::default`].
    pub materials: [MaterialParams; MAX_MATERIALS],
    /// Conjugate-gradient iterations implicit Euler may spend per step. Default 8.
    pub cg_iterations: u32,
    /// Substeps of one constraint iteration per XPBD step. Default 4.
    pub xpbd_substeps: u32,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            dt_s: 5e-4,
            gravity_m_s2: Vec3A::new(0.0, -9.81, 0.0),
            pressure_n_m: 0.002,
            rest_density: 0.0,
            cell_m: 0.05,
            drag_n_s_per_m: 0.0,
            melt_rate_per_s: 0.0,
            cutting: true,
            sphere: None,
            floor: None,
            materials: [MaterialParams::default(); MAX_MATERIALS],
            cg_iterations: 8,
            xpbd_substeps: 4,
        }
    }
}

/// A parameter outside its allowed range.
#[derive(Debug, thiserror::Error)]
#[error("parameter `{field}` = {value} is out of range (allowed: {allowed})")]
pub struct ParamError {
    pub field: String,
    pub value: String,
    pub allowed: String,
}

fn check(field: &str, v: f32, lo: f32, hi: f32) -> Result<(), ParamError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamError {
            field: field.into(),
            value: v.to_string(),
            allowed: format!("{lo} to {hi}"),
        })
    }
}

impl Params {
    /// Whether any material has the liquid viscosity (which needs the beads' velocities on
    /// the histogram grid).
    pub fn has_viscosity(&self) -> bool {
        self.pressure_n_m > 0.0 && self.materials.iter().any(|m| m.viscosity_n_s_per_m > 0.0)
    }

    /// Whether any material has the liquid's pair pressure (`sim::cpu::liquid_pairs`).
    pub fn has_liquid_pairs(&self) -> bool {
        self.materials
            .iter()
            .any(|m| m.liquid_pressure_n > 0.0 || m.liquid_near_pressure_n > 0.0)
    }

    /// Checks every field against the range the solver is made for.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("dt_s", self.dt_s, 1e-7, 0.1)?;
        for (c, g) in self.gravity_m_s2.to_array().iter().enumerate() {
            check(&format!("gravity_m_s2[{c}]"), *g, -1e3, 1e3)?;
        }
        check("pressure_n_m", self.pressure_n_m, 0.0, 1e6)?;
        check("rest_density", self.rest_density, 0.0, 1e4)?;
        check("cell_m", self.cell_m, 1e-6, 1e3)?;
        check("drag_n_s_per_m", self.drag_n_s_per_m, 0.0, 1e6)?;
        check("melt_rate_per_s", self.melt_rate_per_s, 0.0, 1e3)?;
        for (i, m) in self.materials.iter().enumerate() {
            check(
                &format!("materials[{i}].stiffness_n_per_m"),
                m.stiffness_n_per_m,
                0.0,
                1e9,
            )?;
            check(
                &format!("materials[{i}].damping_n_s_per_m"),
                m.damping_n_s_per_m,
                0.0,
                1e9,
            )?;
            check(
                &format!("materials[{i}].strain_threshold"),
                m.strain_threshold,
                1e-4,
                1e9,
            )?;
            check(&format!("materials[{i}].mass_kg"), m.mass_kg, 1e-9, 1e6)?;
            check(
                &format!("materials[{i}].viscosity_n_s_per_m"),
                m.viscosity_n_s_per_m,
                0.0,
                1e6,
            )?;
            for (name, v, hi) in [
                ("liquid_pressure_n", m.liquid_pressure_n, 1e6),
                ("liquid_near_pressure_n", m.liquid_near_pressure_n, 1e6),
                ("liquid_rest_density", m.liquid_rest_density, 1e4),
            ] {
                check(&format!("materials[{i}].{name}"), v, 0.0, hi)?;
            }
        }
        if let Some(s) = &self.sphere {
            check("sphere.radius_m", s.radius_m, 1e-4, 1e4)?;
            for c in 0..3 {
                check(&format!("sphere.center_m[{c}]"), s.center_m[c], -1e4, 1e4)?;
                check(
                    &format!("sphere.velocity_m_per_s[{c}]"),
                    s.velocity_m_per_s[c],
                    -1e3,
                    1e3,
                )?;
            }
        }
        if let Some(f) = &self.floor {
            check("floor.height_m", f.height_m, -1e4, 1e4)?;
            check("floor.friction", f.friction, 0.0, 10.0)?;
        }
        check("cg_iterations", self.cg_iterations as f32, 1.0, 1000.0)?;
        check("xpbd_substeps", self.xpbd_substeps as f32, 1.0, 1000.0)?;
        Ok(())
    }
}
