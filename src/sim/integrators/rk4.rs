//! Classic fourth-order Runge-Kutta on (x, v): four force evaluations per step, fourth order,
//! stable on an undamped mode while h < 2.83/ω.

use glam::Vec3A;
use rayon::prelude::*;

use super::{ForceField, Integrator, IntegratorKind, State};

pub struct Rk4 {
    x: Vec<Vec3A>,
    v: Vec<Vec3A>,
    a: Vec<Vec3A>,
    sum_x: Vec<Vec3A>,
    sum_v: Vec<Vec3A>,
}

impl Rk4 {
    pub fn new(beads: usize) -> Self {
        let z = vec![Vec3A::ZERO; beads];
        Self {
            x: z.clone(),
            v: z.clone(),
            a: z.clone(),
            sum_x: z.clone(),
            sum_v: z,
        }
    }
}

impl Integrator for Rk4 {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::Rk4
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        let n = state.pos.len();
        for b in [
            &mut self.x,
            &mut self.v,
            &mut self.a,
            &mut self.sum_x,
            &mut self.sum_v,
        ] {
            b.resize(n, Vec3A::ZERO);
        }
        // Stage 1 at the state itself.
        forces.accelerations(&state.pos, &state.vel, &mut self.a);
        (
            &mut self.sum_x,
            &mut self.sum_v,
            &mut self.v,
            &state.vel,
            &self.a,
        )
            .into_par_iter()
            .for_each(|(sx, sv, kx, v, a)| {
                *sx = *v;
                *sv = *a;
                *kx = *v;
            });
        // Stages 2 and 3 at half steps, stage 4 at the full step; weights 2, 2, 1.
        for (frac, weight) in [(0.5f32, 2.0f32), (0.5, 2.0), (1.0, 1.0)] {
            let (x0, v0) = (&state.pos, &state.vel);
            let hk = frac * h;
            // The previous stage's derivative (dx/dt, dv/dt) is (self.v, self.a).
            (&mut self.x, &mut self.v, x0, v0, &self.a)
                .into_par_iter()
                .for_each(|(x, v, &x0, &v0, &a)| {
                    *x = x0 + *v * hk;
                    *v = v0 + a * hk;
                });
            forces.accelerations(&self.x, &self.v, &mut self.a);
            (&mut self.sum_x, &mut self.sum_v, &self.v, &self.a)
                .into_par_iter()
                .for_each(|(sx, sv, v, a)| {
                    *sx += *v * weight;
                    *sv += *a * weight;
                });
        }
        let sixth = h / 6.0;
        (&mut state.pos, &mut state.vel, &self.sum_x, &self.sum_v)
            .into_par_iter()
            .for_each(|(x, v, sx, sv)| {
                *x += *sx * sixth;
                *v += *sv * sixth;
            });
    }
}
