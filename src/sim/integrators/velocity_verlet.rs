//! Velocity Verlet (kick-drift-kick): v' = v + h/2 a(t); x(t+h) = x + h v';
//! v(t+h) = v' + h/2 a(x(t+h), v'). Second order; one force evaluation per step, since the
//! acceleration at the end of a step is the one at the start of the next. With forces that
//! depend on velocity (dashpots, drag) the end-of-step force is taken at the half-step
//! velocity, the usual explicit choice, which keeps second order for the undamped part.

use glam::Vec3A;
use rayon::prelude::*;

use super::{ForceField, Integrator, IntegratorKind, State};

pub struct VelocityVerlet {
    acc: Vec<Vec3A>,
    acc_valid: bool,
}

impl VelocityVerlet {
    pub fn new(beads: usize) -> Self {
        Self {
            acc: vec![Vec3A::ZERO; beads],
            acc_valid: false,
        }
    }
}

impl Integrator for VelocityVerlet {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::VelocityVerlet
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        if !self.acc_valid || self.acc.len() != state.pos.len() {
            self.acc.resize(state.pos.len(), Vec3A::ZERO);
            forces.accelerations(&state.pos, &state.vel, &mut self.acc);
        }
        let half = 0.5 * h;
        state
            .pos
            .par_iter_mut()
            .zip(state.vel.par_iter_mut())
            .zip(self.acc.par_iter())
            .with_min_len(1024)
            .for_each(|((x, v), a)| {
                *v += *a * half;
                *x += *v * h;
            });
        forces.accelerations(&state.pos, &state.vel, &mut self.acc);
        state
            .vel
            .par_iter_mut()
            .zip(self.acc.par_iter())
            .with_min_len(1024)
            .for_each(|(v, a)| *v += *a * half);
        self.acc_valid = true;
    }

    fn invalidate(&mut self) {
        self.acc_valid = false;
    }
}
