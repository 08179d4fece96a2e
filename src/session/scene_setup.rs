//! A scene's parameters and its simulation: where the scene (what to simulate) meets the
//! solver (how), so that neither `scene` nor `sim` needs to know the other.

use glam::Vec3A;

use crate::body::Body;
use crate::body::units::{Calibration, Resolution};
use crate::model::{FloorObstacle, MAX_MATERIALS, MaterialParams, Params, SphereObstacle};
use crate::scene::Scene;
use crate::sim::{IntegratorKind, SimError, Simulation};

impl Params {
    /// The parameters a scene asks for, with the histogram cell sized from the body and
    /// materials in physical units converted for its beads ([`crate::body::units`]).
    pub fn from_scene(scene: &Scene, body: &Body) -> Self {
        let s = &scene.solver;
        let cell_m = s.cell_spacings * body.spacing_m;
        let res = Resolution::of(body, cell_m);
        let cal = Calibration::shipped();
        let mut materials = [MaterialParams::default(); MAX_MATERIALS];
        for (i, (m, d)) in materials.iter_mut().zip(&scene.materials).enumerate() {
            *m = res.material_params(i, d, cal);
        }
        let default = Self::default();
        Self {
            dt_s: s.dt_s.unwrap_or(default.dt_s),
            gravity_m_s2: Vec3A::from(s.gravity_m_s2),
            pressure_n_m: match (s.pressure_n_m, s.bulk_modulus_pa) {
                (Some(k), _) => k,
                (None, Some(b)) => res.pressure_n_m(b as f64),
                (None, None) => default.pressure_n_m,
            },
            cell_m,
            drag_n_s_per_m: match s.drag_n_s_per_m4 {
                Some(d) => res.drag_n_s_per_m(d as f64),
                None => s.drag_n_s_per_m,
            },
            melt_rate_per_s: s.melt_rate_per_s,
            cutting: s.cutting,
            sphere: scene.sphere.map(|sp| SphereObstacle {
                center_m: Vec3A::from(sp.center_m),
                radius_m: sp.radius_m,
                velocity_m_per_s: Vec3A::from(sp.velocity_m_per_s),
            }),
            floor: scene.floor.map(|f| FloorObstacle {
                height_m: f.height_m,
                friction: f.friction,
            }),
            materials,
            ..default
        }
    }
}

/// The resolution of a built scene: what turns its physical units into the solver's.
pub fn resolution(scene: &Scene, body: &Body) -> Resolution {
    Resolution::of(body, scene.solver.cell_spacings * body.spacing_m)
}

impl Simulation {
    /// A simulation of a built scene with the scene's parameters; without a `dt_s` in the
    /// scene the time step comes from the scene's stability bound
    /// ([`crate::sim::stability::auto_dt`]).
    pub fn for_scene(
        scene: &Scene,
        body: &Body,
        integrator: IntegratorKind,
    ) -> Result<Self, SimError> {
        let mut sim = Self::new(body, Params::from_scene(scene, body), integrator)?;
        sim.params.rest_density = scene.solver.rest_density.resolve(|| sim.body_density());
        if sim.params.has_liquid_pairs() {
            let built = sim.liquid_body_density();
            for (i, (m, d)) in sim
                .params
                .materials
                .iter_mut()
                .zip(&scene.materials)
                .enumerate()
            {
                m.liquid_rest_density = d.liquid_rest_density.resolve(|| built[i]);
            }
        }
        sim.choose_dt(scene.solver.dt_s, scene.solver.dt_safety, &scene.origin)?;
        Ok(sim)
    }
}
