//! Extended position-based dynamics (Macklin, Müller and Chentanez 2016) with small steps
//! (Macklin et al. 2019): each step is `Params::xpbd_substeps` substeps (default 4) of one
//! constraint iteration each. Springs are distance constraints C = l - L0 with compliance
//! α = 1/k and XPBD damping β = c; gravity, pressure and drag are applied as forces.
//!
//! The iteration is Jacobi, gathered per bead so it runs in parallel and deterministically.
//! Both ends compute the same Δλ. Corrections are relaxed only as far as constraints act
//! rigidly: each constraint has a share s = (1+γ)(w_i+w_j) / ((1+γ)(w_i+w_j) + α̃), each
//! bead the sum S of its constraints' shares, and a constraint's correction is divided by
//! max(1, S_i, S_j), the same on both ends, so momentum is kept. Soft constraints then act as
//! springs would, stiff ones cannot overshoot, and the method is stable at any step.
//!
//! The velocity is state, not derived as (x' - x)/h: each substep adds the external
//! acceleration times h and the constraint correction divided by h, which is the same in
//! exact arithmetic. The positions are the step's start plus a displacement kept on its
//! own, which the substeps add to. A substep's change of position (g h² under gravity
//! alone) is then never lost to the rounding of |x| in f32, which at small steps is larger
//! than the change itself, so the method falls under gravity and drag as the others do at
//! every step size. The constraints read the positions as rounded; that rounding enters the
//! velocities through the corrections, equal and opposite as the springs' forces are.

use glam::Vec3A;
use rayon::prelude::*;

use super::{ForceField, Integrator, IntegratorKind, State};
use crate::model::NO_PARTNER;
use crate::model::Params;
use crate::sim::cpu::CHUNK;
use crate::sim::cpu::springs::springs_of;

pub struct Xpbd {
    substeps: u32,
    mass: Vec<f32>,
    acc: Vec<Vec3A>,
    /// Positions at the start of the step, m.
    start: Vec<Vec3A>,
    /// Displacement since the start of the step, m.
    disp: Vec<Vec3A>,
    /// This substep's constraint correction of every bead, m.
    corr: Vec<Vec3A>,
    rigid: Vec<f32>,
}

impl Xpbd {
    pub fn new(beads: usize) -> Self {
        let z = vec![Vec3A::ZERO; beads];
        Self {
            substeps: Params::default().xpbd_substeps,
            mass: vec![0.0; beads],
            acc: z.clone(),
            start: z.clone(),
            disp: z.clone(),
            corr: z,
            rigid: vec![0.0; beads],
        }
    }
}

impl Integrator for Xpbd {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::Xpbd
    }

    fn configure(&mut self, params: &Params) {
        self.substeps = params.xpbd_substeps.max(1);
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        let n = state.pos.len();
        for b in [&mut self.acc, &mut self.disp, &mut self.corr] {
            b.resize(n, Vec3A::ZERO);
        }
        self.start.clear();
        self.start.extend_from_slice(&state.pos);
        self.disp.fill(Vec3A::ZERO);
        self.mass.resize(n, 0.0);
        forces.masses(&mut self.mass);
        let hs = h / self.substeps as f32;
        self.rigid.resize(n, 0.0);
        if let Some(net) = forces.network() {
            let (mass, t) = (&self.mass, net.table);
            self.rigid.par_iter_mut().enumerate().for_each(|(i, r)| {
                let pair = &net.coef.pair[net.material[i] as usize];
                *r = t
                    .row(i)
                    .filter(|&slot| t.partner[slot] != NO_PARTNER)
                    .map(|slot| {
                        let j = t.partner[slot] as usize;
                        let pc = pair[net.material[j] as usize];
                        constraint_share(pc.stiffness, pc.damping, 1.0 / mass[i], 1.0 / mass[j], hs)
                            .0
                    })
                    .sum::<f32>()
                    .max(1.0);
            });
        }
        for _ in 0..self.substeps {
            forces.external_accelerations(&state.pos, &state.vel, &mut self.acc);
            (
                &mut state.pos,
                &mut state.vel,
                &mut self.disp,
                &self.start,
                &self.acc,
            )
                .into_par_iter()
                .for_each(|(x, v, d, x0, a)| {
                    *v += *a * hs;
                    *d += *v * hs;
                    *x = *x0 + *d;
                });
            let Some(net) = forces.network() else {
                continue;
            };
            let (pred, vel) = (&state.pos, &state.vel);
            let (mass, rigid, t) = (&self.mass, &self.rigid, net.table);
            self.corr
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(c, chunk)| {
                    for (k, out) in chunk.iter_mut().enumerate() {
                        let i = c * CHUNK + k;
                        let wi = 1.0 / mass[i];
                        let pair = &net.coef.pair[net.material[i] as usize];
                        let mut sum = Vec3A::ZERO;
                        for s in springs_of(t, i, pred) {
                            let (ju, l) = (s.j, s.len);
                            let nrm = s.d / l;
                            let pc = pair[net.material[ju] as usize];
                            let wj = 1.0 / mass[ju];
                            let (_, gamma, denominator) =
                                constraint_share(pc.stiffness, pc.damping, wi, wj, hs);
                            let c_val = l - t.rest_m[s.slot];
                            // The predicted relative displacement of this substep, v h.
                            let grad_dx = nrm.dot(vel[ju] - vel[i]) * hs;
                            let dlambda = -(c_val + gamma * grad_dx) / denominator;
                            let relax = 1.0 / rigid[i].max(rigid[ju]);
                            sum -= nrm * (wi * dlambda * relax);
                        }
                        *out = sum;
                    }
                });
            (
                &mut state.pos,
                &mut state.vel,
                &mut self.disp,
                &self.start,
                &self.corr,
            )
                .into_par_iter()
                .for_each(|(x, v, d, x0, dx)| {
                    *d += *dx;
                    *v += *dx / hs;
                    *x = *x0 + *d;
                });
        }
    }
}

/// A constraint's rigid share s, its damping γ = αβ/h and the denominator (1+γ)(w_i+w_j) + α̃.
#[inline]
fn constraint_share(stiffness: f32, damping: f32, wi: f32, wj: f32, hs: f32) -> (f32, f32, f32) {
    let k = stiffness.max(1e-12);
    let alpha = 1.0 / (k * hs * hs);
    let gamma = damping / (k * hs);
    let w = (1.0 + gamma) * (wi + wj);
    (w / (w + alpha), gamma, w + alpha)
}
