//! The integrators by name (their code is in `sim::integrators`).

use serde::{Deserialize, Serialize};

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
