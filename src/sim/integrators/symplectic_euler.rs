//! Symplectic (semi-implicit) Euler: v(t+h) = v(t) + h a(x(t), v(t)), x(t+h) = x(t) +
//! h v(t+h). First order, but it keeps the energy of an undamped oscillator bounded; stable
//! while h < 2/ω_max.

use glam::Vec3A;
use rayon::prelude::*;

use super::{ForceField, Integrator, IntegratorKind, State};

pub struct SymplecticEuler {
    acc: Vec<Vec3A>,
}

impl SymplecticEuler {
    pub fn new(beads: usize) -> Self {
        Self {
            acc: vec![Vec3A::ZERO; beads],
        }
    }
}

/// The update of one bead; the fused fast path calls the same function (its sixteen-lane
/// bead pass, `cpu::bead_lanes`, does these operations lane by lane: keep them in step).
#[inline]
pub fn update(x: &mut Vec3A, v: &mut Vec3A, a: Vec3A, h: f32) {
    *v += a * h;
    *x += *v * h;
}

impl Integrator for SymplecticEuler {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::SymplecticEuler
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        self.acc.resize(state.pos.len(), Vec3A::ZERO);
        forces.accelerations(&state.pos, &state.vel, &mut self.acc);
        state
            .pos
            .par_iter_mut()
            .zip(state.vel.par_iter_mut())
            .zip(self.acc.par_iter())
            .with_min_len(1024)
            .for_each(|((x, v), a)| update(x, v, *a, h));
    }
}
