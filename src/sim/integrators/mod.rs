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
use serde::{Deserialize, Serialize};

use crate::body::NeighborTable;
use crate::sim::params::Coefficients;

/// Positions and velocities of every bead, struct of arrays (16-byte padded vectors, like
/// the WGSL `vec4<f32>` storage buffers).
#[derive(Debug, Default, PartialEq)]
pub struct State {
    pub pos: Vec<Vec3A>,
    pub vel: Vec<Vec3A>,
}

impl Clone for State {
    fn clone(&self) -> Self {
        Self {
            pos: self.pos.clone(),
            vel: self.vel.clone(),
        }
    }

    /// Into the buffers `self` already has, as [`crate::body::NeighborTable`]'s.
    fn clone_from(&mut self, source: &Self) {
        self.pos.clone_from(&source.pos);
        self.vel.clone_from(&source.vel);
    }
}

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

/// The integrators by name, as the CLI and scene files spell them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorKind {
    /// Forward Euler, the paper's method: x += h v(t); v += h a(t).
    #[default]
    ExplicitEuler,
    /// Semi-implicit Euler: v += h a(t); x += h v(t+h).
    SymplecticEuler,
    /// Velocity Verlet (kick-drift-kick), second order.
    VelocityVerlet,
    /// Classic fourth-order Runge-Kutta.
    Rk4,
    /// Backward Euler, linearised once per step and solved by conjugate gradients on the
    /// spring Jacobian (Baraff and Witkin 1998).
    ImplicitEuler,
    /// Extended position-based dynamics (Macklin et al. 2016): springs as compliant
    /// distance constraints, several substeps of one iteration each (Macklin et al. 2019).
    Xpbd,
}

impl IntegratorKind {
    pub const ALL: &[IntegratorKind] = &[
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
        IntegratorKind::Rk4,
        IntegratorKind::ImplicitEuler,
        IntegratorKind::Xpbd,
    ];

    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::ExplicitEuler => "explicit-euler",
            IntegratorKind::SymplecticEuler => "symplectic-euler",
            IntegratorKind::VelocityVerlet => "velocity-verlet",
            IntegratorKind::Rk4 => "rk4",
            IntegratorKind::ImplicitEuler => "implicit-euler",
            IntegratorKind::Xpbd => "xpbd",
        }
    }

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

impl std::fmt::Display for IntegratorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for IntegratorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|k| k.name()).collect();
                format!("unknown integrator `{s}` (allowed: {})", names.join(", "))
            })
    }
}
