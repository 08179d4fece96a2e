//! Time integrators, one file each, behind one trait.
//!
//! An integrator sees the model only through [`ForceField`] (accelerations from positions
//! and velocities), so every integrator runs on every model. Methods that need more of the
//! model (a Jacobian for implicit Euler, constraints for XPBD) extend `ForceField` with
//! default methods, which keeps existing integrators untouched.

pub mod explicit_euler;
pub mod symplectic_euler;
pub mod velocity_verlet;

use glam::Vec3A;
use serde::{Deserialize, Serialize};

/// Positions and velocities of every bead, struct of arrays (16-byte padded vectors, like
/// the WGSL `vec4<f32>` storage buffers).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    pub pos: Vec<Vec3A>,
    pub vel: Vec<Vec3A>,
}

/// The model, as an integrator sees it.
pub trait ForceField {
    /// Acceleration of every bead (m/s²) at the given positions and velocities.
    fn accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]);
}

/// One time-stepping method.
pub trait Integrator: Send + Sync {
    fn kind(&self) -> IntegratorKind;
    /// Advances `state` by `dt_s`.
    fn step(&mut self, state: &mut State, forces: &mut dyn ForceField, dt_s: f32);
    /// Forgets anything cached from earlier steps (the state or the model changed under it).
    fn invalidate(&mut self) {}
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
}

impl IntegratorKind {
    pub const ALL: &[IntegratorKind] = &[
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
    ];

    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::ExplicitEuler => "explicit-euler",
            IntegratorKind::SymplecticEuler => "symplectic-euler",
            IntegratorKind::VelocityVerlet => "velocity-verlet",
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
