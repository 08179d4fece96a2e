//! Time integrators, one file each, behind one trait.
//!
//! An integrator sees the model only through [`ForceField`] (accelerations from positions
//! and velocities), so every integrator runs on every model. Methods that need more of the
//! model (a Jacobian for implicit Euler, constraints for XPBD) extend `ForceField` with
//! default methods, which keeps existing integrators untouched.

pub mod explicit_euler;
pub mod implicit_euler;
pub mod rk4;
pub mod spring_jacobian;
pub mod symplectic_euler;
pub mod velocity_verlet;
pub mod xpbd;

use glam::Vec3A;

use crate::model::NeighborTable;
pub use crate::model::{IntegratorKind, State};
use crate::sim::params::Coefficients;

/// The springs of the model, for methods that treat them as more than forces (the implicit
/// Jacobian, XPBD's constraints).
#[derive(Clone, Copy)]
pub struct Network<'a> {
    pub table: &'a NeighborTable,
    pub material: &'a [u8],
    pub coef: &'a Coefficients,
}

/// The model, as an integrator sees it.
pub trait ForceField {
    /// Acceleration of every bead (m/s²) at the given positions and velocities.
    fn accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]);
    /// Acceleration from everything but the springs (gravity, pressure, drag), m/s².
    fn external_accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]);
    /// Mass of every bead, kg.
    fn masses(&self, out: &mut [f32]);
    /// The drag coefficient of every bead (Rouse's ζ), N·s/m.
    fn drag_n_s_per_m(&self) -> f32;
    /// The spring network, where the model has one.
    fn network(&self) -> Option<Network<'_>> {
        None
    }
}

/// One time-stepping method.
pub trait Integrator: Send + Sync {
    fn kind(&self) -> IntegratorKind;
    /// Advances `state` by `dt_s`.
    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, dt_s: f32);
    /// Forgets anything cached from earlier steps (the state or the model changed under it).
    fn invalidate(&mut self) {}
    /// Takes the method's own settings (CG budget, substeps) from the parameters.
    fn configure(&mut self, _params: &crate::sim::Params) {}
}

impl IntegratorKind {
    /// A fresh integrator of this kind for `beads` beads.
    pub fn create(self, beads: usize) -> Box<dyn Integrator> {
        match self {
            IntegratorKind::ExplicitEuler => Box::new(explicit_euler::ExplicitEuler::new(beads)),
            IntegratorKind::SymplecticEuler => {
                Box::new(symplectic_euler::SymplecticEuler::new(beads))
            }
            IntegratorKind::VelocityVerlet => Box::new(velocity_verlet::VelocityVerlet::new(beads)),
            IntegratorKind::Rk4 => Box::new(rk4::Rk4::new(beads)),
            IntegratorKind::ImplicitEuler => Box::new(implicit_euler::ImplicitEuler::new(beads)),
            IntegratorKind::Xpbd => Box::new(xpbd::Xpbd::new(beads)),
        }
    }
}
