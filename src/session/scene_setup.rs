//! A scene's parameters and its simulation: where the scene (what to simulate) meets the
//! solver (how), so that neither `scene` nor `sim` needs to know the other.

use glam::Vec3A;

use crate::body::Body;
use crate::model::{FloorObstacle, MAX_MATERIALS, MaterialParams, Params, SphereObstacle};
use crate::scene::Scene;
use crate::sim::{IntegratorKind, SimError, Simulation};

impl Params {
    /// The parameters a scene asks for, with the histogram cell sized from the body.
    pub fn from_scene(scene: &Scene, body: &Body) -> Self {
        let s = &scene.solver;
        let mut materials = [MaterialParams::default(); MAX_MATERIALS];
        for (m, d) in materials.iter_mut().zip(&scene.materials) {
            *m = MaterialParams {
                stiffness_n_per_m: d.stiffness_n_per_m,
                damping_n_s_per_m: d.damping_n_s_per_m,
                strain_threshold: d.strain_threshold,
                mass_kg: d.mass_kg,
                viscosity_n_s_per_m: d.viscosity_n_s_per_m,
                liquid_pressure_n: d.liquid_pressure_n,
                liquid_near_pressure_n: d.liquid_near_pressure_n.unwrap_or(d.liquid_pressure_n),
                liquid_rest_density: match d.liquid_rest_density {
                    crate::scene::RestDensity::Value(v) => v,
                    crate::scene::RestDensity::Named(_) => 0.0,
                },
            };
        }
        Self {
            dt_s: s.dt_s.unwrap_or(Self::default().dt_s),
            gravity_m_s2: Vec3A::from(s.gravity_m_s2),
            pressure_n_m: s.pressure_n_m,
            cell_m: s.cell_spacings * body.spacing_m,
            drag_n_s_per_m: s.drag_n_s_per_m,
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
            ..Self::default()
        }
    }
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
