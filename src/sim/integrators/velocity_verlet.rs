//! Velocity Verlet (kick-drift-kick): v' = v + h/2 a(t); x(t+h) = x + h v';
//! v(t+h) = v' + h/2 a(x(t+h), v*). Second order; one force evaluation per step, since the
//! acceleration at the end of a step is the one at the start of the next. Forces that
//! depend on velocity (dashpots, drag) are evaluated at v* = v' + h/2 a(t), an O(h²)
//! estimate of v(t+h), which keeps the method second order with damping.

use glam::Vec3A;
use rayon::prelude::*;

use super::{ForceField, Integrator, IntegratorKind, State};

pub struct VelocityVerlet {
    acc: Vec<Vec3A>,
    v_est: Vec<Vec3A>,
    acc_valid: bool,
}

impl VelocityVerlet {
    pub fn new(beads: usize) -> Self {
        Self {
            acc: vec![Vec3A::ZERO; beads],
            v_est: vec![Vec3A::ZERO; beads],
            acc_valid: false,
        }
    }
}

impl Integrator for VelocityVerlet {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::VelocityVerlet
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        let n = state.pos.len();
        if !self.acc_valid || self.acc.len() != n {
            self.acc.resize(n, Vec3A::ZERO);
            forces.accelerations(&state.pos, &state.vel, &mut self.acc);
        }
        self.v_est.resize(n, Vec3A::ZERO);
        let half = 0.5 * h;
        (&mut state.pos, &mut state.vel, &mut self.v_est, &self.acc)
            .into_par_iter()
            .with_min_len(1024)
            .for_each(|(x, v, ve, a)| {
                *v += *a * half;
                *x += *v * h;
                *ve = *v + *a * half;
            });
        forces.accelerations(&state.pos, &self.v_est, &mut self.acc);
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
