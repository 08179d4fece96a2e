//! Backward (implicit) Euler, linearised once per step (Baraff and Witkin 1998):
//! (M - h ∂f/∂v - h² ∂f/∂x) Δv = h (f(x, v) + h ∂f/∂x v), then v += Δv, x += h v.
//!
//! The spring Jacobian is applied matrix-free over the neighbour table; the transverse part
//! of a spring's stiffness, (1 - L0/l)(I - nnᵀ), is clamped at zero under compression so the
//! system stays symmetric positive definite. Pressure and gravity are taken explicitly. The
//! system is solved by conjugate gradients with a Jacobi preconditioner, with a budget of
//! `Params::cg_iterations` iterations per step (default 8) that stops early once the
//! residual is 1e-5 of the right-hand side. First order; stable at any step on a damped
//! linear spring network when the solve converges.

use glam::Vec3A;
use rayon::prelude::*;

use super::spring_jacobian::{apply_stiffness, for_each_spring, per_bead};
use super::{ForceField, Integrator, IntegratorKind, Network, State};
use crate::model::Params;
use crate::sim::cpu::CHUNK;

/// Relative residual at which the solve stops before its budget.
const TOLERANCE: f64 = 1e-5;

pub struct ImplicitEuler {
    cg_iterations: u32,
    mass: Vec<f32>,
    acc: Vec<Vec3A>,
    b: Vec<Vec3A>,
    dv: Vec<Vec3A>,
    r: Vec<Vec3A>,
    z: Vec<Vec3A>,
    p: Vec<Vec3A>,
    ap: Vec<Vec3A>,
    diag: Vec<Vec3A>,
    partial: Vec<f64>,
}

impl ImplicitEuler {
    pub fn new(beads: usize) -> Self {
        let z = vec![Vec3A::ZERO; beads];
        Self {
            cg_iterations: Params::default().cg_iterations,
            mass: vec![0.0; beads],
            acc: z.clone(),
            b: z.clone(),
            dv: z.clone(),
            r: z.clone(),
            z: z.clone(),
            p: z.clone(),
            ap: z.clone(),
            diag: z,
            partial: Vec::new(),
        }
    }
}

/// out_i = (M + hζ) q_i - h Σ c nnᵀ (q_j - q_i) - h² Σ k S (q_j - q_i): the system matrix
/// applied to q.
fn apply_system(
    net: Network<'_>,
    pos: &[Vec3A],
    mass: &[f32],
    drag: f32,
    h: f32,
    q: &[Vec3A],
    out: &mut [Vec3A],
) {
    per_bead(out, |i| {
        let mut acc = q[i] * (mass[i] + h * drag);
        for_each_spring(net, pos, i, |j, n, tt, pc| {
            let dq = q[j] - q[i];
            let along = n * n.dot(dq);
            let stiff = along + (dq - along) * tt;
            acc -= along * (h * pc.damping) + stiff * (h * h * pc.stiffness);
        });
        acc
    });
}

/// The diagonal of the system matrix, per bead and axis (the preconditioner).
fn system_diagonal(
    net: Network<'_>,
    pos: &[Vec3A],
    mass: &[f32],
    drag: f32,
    h: f32,
    out: &mut [Vec3A],
) {
    per_bead(out, |i| {
        let mut d = Vec3A::splat(mass[i] + h * drag);
        for_each_spring(net, pos, i, |_, n, tt, pc| {
            let nn = n * n;
            d += nn * (h * pc.damping) + (nn + (Vec3A::ONE - nn) * tt) * (h * h * pc.stiffness);
        });
        d
    });
}

/// Σ a_i · b_i in f64, summed in fixed chunks so the result does not depend on scheduling.
pub fn det_dot(a: &[Vec3A], b: &[Vec3A], partial: &mut Vec<f64>) -> f64 {
    partial.resize(a.len().div_ceil(CHUNK), 0.0);
    partial
        .par_iter_mut()
        .zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK)))
        .for_each(|(s, (x, y))| {
            *s = x.iter().zip(y).map(|(p, q)| p.dot(*q) as f64).sum();
        });
    partial.iter().sum()
}

impl Integrator for ImplicitEuler {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::ImplicitEuler
    }

    fn configure(&mut self, params: &Params) {
        self.cg_iterations = params.cg_iterations;
    }

    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, h: f32) {
        let n = state.pos.len();
        for b in [
            &mut self.acc,
            &mut self.b,
            &mut self.dv,
            &mut self.r,
            &mut self.z,
            &mut self.p,
            &mut self.ap,
            &mut self.diag,
        ] {
            b.resize(n, Vec3A::ZERO);
        }
        self.mass.resize(n, 0.0);
        forces.masses(&mut self.mass);
        forces.accelerations(&state.pos, &state.vel, &mut self.acc);
        let drag = forces.drag_n_s_per_m();
        let Some(net) = forces.network() else {
            // No springs: nothing stiff to solve for; the explicit update is the same method.
            (&mut state.pos, &mut state.vel, &self.acc)
                .into_par_iter()
                .for_each(|(x, v, a)| {
                    *v += *a * h;
                    *x += *v * h;
                });
            return;
        };
        let pos = &state.pos;
        // b = h (f0 + h K v0).
        apply_stiffness(net, pos, &state.vel, &mut self.ap);
        (&mut self.b, &self.acc, &self.mass, &self.ap)
            .into_par_iter()
            .for_each(|(b, a, m, kv)| *b = (*a * *m + *kv * h) * h);
        system_diagonal(net, pos, &self.mass, drag, h, &mut self.diag);
        // Preconditioned conjugate gradients from Δv = 0.
        self.dv.iter_mut().for_each(|d| *d = Vec3A::ZERO);
        self.r.copy_from_slice(&self.b);
        (&mut self.z, &self.r, &self.diag)
            .into_par_iter()
            .for_each(|(z, r, d)| *z = *r / *d);
        self.p.copy_from_slice(&self.z);
        let mut rz = det_dot(&self.r, &self.z, &mut self.partial);
        let b_norm = det_dot(&self.b, &self.b, &mut self.partial).sqrt();
        for _ in 0..self.cg_iterations {
            if b_norm == 0.0 {
                break;
            }
            apply_system(net, pos, &self.mass, drag, h, &self.p, &mut self.ap);
            let pap = det_dot(&self.p, &self.ap, &mut self.partial);
            if pap.is_nan() || pap <= 0.0 {
                break;
            }
            let alpha = (rz / pap) as f32;
            (&mut self.dv, &mut self.r, &self.p, &self.ap)
                .into_par_iter()
                .for_each(|(dv, r, p, ap)| {
                    *dv += *p * alpha;
                    *r -= *ap * alpha;
                });
            if det_dot(&self.r, &self.r, &mut self.partial).sqrt() < TOLERANCE * b_norm {
                break;
            }
            (&mut self.z, &self.r, &self.diag)
                .into_par_iter()
                .for_each(|(z, r, d)| *z = *r / *d);
            let rz_new = det_dot(&self.r, &self.z, &mut self.partial);
            let beta = (rz_new / rz) as f32;
            rz = rz_new;
            (&mut self.p, &self.z)
                .into_par_iter()
                .for_each(|(p, z)| *p = *z + *p * beta);
        }
        (&mut state.pos, &mut state.vel, &self.dv)
            .into_par_iter()
            .for_each(|(x, v, dv)| {
                *v += *dv;
                *x += *v * h;
            });
    }
}
