//! Where each integrator stops being stable on a scene, predicted from the linearised
//! spring system.
//!
//! The stiffest mode of the springs is found by power iteration on M^-½ K M^-½ (K the spring
//! stiffness at the current positions, the transverse part clamped at zero as in
//! `implicit_euler`); its κ = ω_max² and its damping γ (the dashpots' Rayleigh quotient on
//! the same mode, plus drag/m) define a test equation x'' = -κ x - γ x'. Each integrator's
//! one-step map on that equation is built from the same update rules its file implements, and
//! the critical step is where the map's spectral radius crosses 1 (found by bisection). In
//! closed form this gives, for explicit Euler, h < γ/κ (and h(2γ/κ - h) < 4/κ when heavily
//! damped); for symplectic Euler and velocity Verlet h < 2/ω undamped; for RK4 h < 2.83/ω;
//! implicit Euler and XPBD have no bound.

use glam::{DMat3, Vec3A};
use rand::{Rng as _, SeedableRng as _};

use super::integrators::implicit_euler::det_dot;
use super::integrators::spring_jacobian::{apply_dashpots, apply_stiffness};
use super::integrators::{IntegratorKind, Network};

/// The stiffest linear mode of a spring network.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StabilityBound {
    /// ω_max, rad/s.
    pub omega_max_rad_s: f64,
    /// Damping rate γ of that mode, 1/s.
    pub gamma_per_s: f64,
    /// Power iterations used.
    pub iterations: u32,
    /// ω of the pressure's stiffest density wave, rad/s, already within `omega_max_rad_s`
    /// (0 without pressure; see [`StabilityBound::with_pressure`]).
    pub pressure_omega_rad_s: f64,
}

impl StabilityBound {
    /// Estimates the bound of the network at positions `pos` with bead masses `mass`.
    pub fn estimate(
        net: Network<'_>,
        pos: &[Vec3A],
        mass: &[f32],
        drag: f32,
        iterations: u32,
    ) -> Self {
        let n = pos.len();
        let inv_sqrt_m: Vec<f32> = mass.iter().map(|m| 1.0 / m.sqrt()).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
        let mut y: Vec<Vec3A> = (0..n)
            .map(|_| {
                Vec3A::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        let mut q = vec![Vec3A::ZERO; n];
        let mut ky = vec![Vec3A::ZERO; n];
        let mut partial = Vec::new();
        let mut lambda = 0.0;
        // Operator L y = -M^-½ K M^-½ y (positive semi-definite).
        let apply = |y: &[Vec3A], q: &mut Vec<Vec3A>, out: &mut Vec<Vec3A>| {
            for ((qi, yi), s) in q.iter_mut().zip(y).zip(&inv_sqrt_m) {
                *qi = *yi * *s;
            }
            apply_stiffness(net, pos, q, out);
            for (o, s) in out.iter_mut().zip(&inv_sqrt_m) {
                *o *= -*s;
            }
        };
        for _ in 0..iterations {
            let norm = det_dot(&y, &y, &mut partial).sqrt() as f32;
            if norm == 0.0 {
                break;
            }
            y.iter_mut().for_each(|v| *v /= norm);
            apply(&y, &mut q, &mut ky);
            lambda = det_dot(&y, &ky, &mut partial);
            std::mem::swap(&mut y, &mut ky);
        }
        let norm = det_dot(&y, &y, &mut partial).sqrt() as f32;
        if norm > 0.0 {
            y.iter_mut().for_each(|v| *v /= norm);
        }
        // The dashpots' damping on the same mode.
        for ((qi, yi), s) in q.iter_mut().zip(&y).zip(&inv_sqrt_m) {
            *qi = *yi * *s;
        }
        apply_dashpots(net, pos, &q, &mut ky);
        for (o, s) in ky.iter_mut().zip(&inv_sqrt_m) {
            *o *= -*s;
        }
        let gamma_springs = det_dot(&y, &ky, &mut partial);
        let mean_inv_mass =
            inv_sqrt_m.iter().map(|s| (*s as f64).powi(2)).sum::<f64>() / n.max(1) as f64;
        Self {
            omega_max_rad_s: lambda.max(0.0).sqrt(),
            gamma_per_s: gamma_springs.max(0.0) + drag as f64 * mean_inv_mass,
            iterations,
            pressure_omega_rad_s: 0.0,
        }
    }

    /// The bound with the pressure's density waves and the liquid viscosity added: the
    /// waves' stiffest mode has κ_p = 2 k_p ρ_max / (m h²) (c² = (dP/dρ)/m, dP/dρ at most
    /// k_p ρ for the paper's state equation and the liquid's alike, and the grid's stiffest
    /// wave about 1.3/h², rounded up to 2), added to the springs' κ; the viscosity damps the
    /// neighbours' relative motion at up to μ/m, added to γ. `densest` is the densest cell
    /// (beads per cell), `cell_m` h, `mass_kg` the lightest bead, `viscosity` the largest μ.
    pub fn with_pressure(
        self,
        pressure_n_m: f32,
        densest: f32,
        cell_m: f32,
        mass_kg: f32,
        viscosity: f32,
    ) -> Self {
        let (k, m, h) = (pressure_n_m as f64, mass_kg as f64, cell_m as f64);
        let kappa_p = 2.0 * k * densest as f64 / (m * h * h);
        Self {
            omega_max_rad_s: (self.omega_max_rad_s.powi(2) + kappa_p).sqrt(),
            gamma_per_s: self.gamma_per_s + viscosity as f64 / m,
            pressure_omega_rad_s: kappa_p.sqrt(),
            ..self
        }
    }

    /// The bound with the liquid's pair pressure added (`sim::cpu::liquid_pairs`): a bead
    /// pushed by neighbours whose kernel weights Σ (1 - r/h) sum to at most `reach` has
    /// κ = (k + kⁿ/2) reach² / (5.5 h), with k and kⁿ the largest pair and near-pressure
    /// constants and `mass_kg` the lightest bead. The form is the pair force's stiffness
    /// (its slope 1/h, times the neighbours' pressures, which scale with reach²); the weights
    /// are measured, where a settled liquid block goes unstable with symplectic Euler at
    /// four (k, kⁿ) pairs (see doc/decisions.md, "The liquid's pair pressure").
    pub fn with_pairs(
        self,
        pressure_n: f32,
        near_n: f32,
        reach: f32,
        h_m: f32,
        mass_kg: f32,
    ) -> Self {
        let k = pressure_n as f64 + 0.5 * near_n as f64;
        let kappa = k * (reach as f64).powi(2) / (5.5 * h_m as f64) / mass_kg as f64;
        Self {
            omega_max_rad_s: (self.omega_max_rad_s.powi(2) + kappa).sqrt(),
            pressure_omega_rad_s: (self.pressure_omega_rad_s.powi(2) + kappa).sqrt(),
            ..self
        }
    }

    /// The predicted critical time step of `kind`, s; None where the method has no bound.
    pub fn critical_dt(&self, kind: IntegratorKind) -> Option<f64> {
        critical_dt(kind, self.omega_max_rad_s.powi(2), self.gamma_per_s)
    }
}

/// One step of `kind` on x'' = -κx - γx' as a 3×3 matrix on (x, v, a_cached).
pub fn step_matrix(kind: IntegratorKind, kappa: f64, gamma: f64, h: f64) -> Option<DMat3> {
    let acc = |x: f64, v: f64| -kappa * x - gamma * v;
    let map = |s: [f64; 3]| -> [f64; 3] {
        let [x, v, a] = s;
        match kind {
            IntegratorKind::ExplicitEuler => [x + h * v, v + h * acc(x, v), 0.0],
            IntegratorKind::SymplecticEuler => {
                let v1 = v + h * acc(x, v);
                [x + h * v1, v1, 0.0]
            }
            IntegratorKind::VelocityVerlet => {
                let vh = v + 0.5 * h * a;
                let x1 = x + h * vh;
                let a1 = acc(x1, vh + 0.5 * h * a);
                [x1, vh + 0.5 * h * a1, a1]
            }
            IntegratorKind::Rk4 => {
                let f = |x: f64, v: f64| (v, acc(x, v));
                let (k1x, k1v) = f(x, v);
                let (k2x, k2v) = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
                let (k3x, k3v) = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
                let (k4x, k4v) = f(x + h * k3x, v + h * k3v);
                [
                    x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
                    v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
                    0.0,
                ]
            }
            IntegratorKind::ImplicitEuler | IntegratorKind::Xpbd => [x, v, a],
        }
    };
    if matches!(kind, IntegratorKind::ImplicitEuler | IntegratorKind::Xpbd) {
        return None;
    }
    let cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(map);
    Some(DMat3::from_cols_array_2d(&cols))
}

/// Spectral radius of a 3×3 matrix: the largest |root| of its characteristic polynomial
/// λ³ - tr λ² + m2 λ - det (one real root by bisection, then the quadratic that remains).
pub fn spectral_radius(m: DMat3) -> f64 {
    let c = m.to_cols_array_2d();
    let e = |r: usize, k: usize| c[k][r];
    let tr = e(0, 0) + e(1, 1) + e(2, 2);
    let minors = e(0, 0) * e(1, 1) - e(0, 1) * e(1, 0) + e(0, 0) * e(2, 2) - e(0, 2) * e(2, 0)
        + e(1, 1) * e(2, 2)
        - e(1, 2) * e(2, 1);
    let det = m.determinant();
    let (a2, a1, a0) = (-tr, minors, -det);
    let p = |x: f64| ((x + a2) * x + a1) * x + a0;
    let bound = 1.0 + a2.abs().max(a1.abs()).max(a0.abs());
    let (mut lo, mut hi) = (-bound, bound);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if p(mid) <= 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let r = 0.5 * (lo + hi);
    let (b1, b0) = (a2 + r, a1 + r * (a2 + r));
    let disc = b1 * b1 - 4.0 * b0;
    let quad = if disc >= 0.0 {
        let s = disc.sqrt();
        ((-b1 + s) * 0.5).abs().max(((-b1 - s) * 0.5).abs())
    } else {
        b0.max(0.0).sqrt()
    };
    r.abs().max(quad)
}

/// The largest h for which `kind` is stable on x'' = -κx - γx', by bisection; None where the
/// method has no bound, Some(0) where no step is stable. A radius up to 1 + 1e-6 counts as
/// stable: the double root at 1 that every method has as h → 0 is only resolved to about the
/// square root of the rounding error.
pub fn critical_dt(kind: IntegratorKind, kappa: f64, gamma: f64) -> Option<f64> {
    let stable =
        |h: f64| step_matrix(kind, kappa, gamma, h).map(|m| spectral_radius(m) <= 1.0 + 1e-6);
    stable(1.0)?;
    let omega = kappa.max(1e-30).sqrt();
    let mut lo = 0.0f64;
    let mut hi = 10.0 / omega + 10.0 / gamma.max(1e-30);
    hi = hi.min(1e3);
    if stable(hi) == Some(true) {
        return Some(hi);
    }
    if stable(1e-12 / omega.max(1.0)) != Some(true) {
        return Some(0.0);
    }
    lo = lo.max(1e-12 / omega.max(1.0));
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if stable(mid) == Some(true) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undamped_bounds_match_the_textbook() {
        let w = 100.0f64;
        let k = w * w;
        let se = critical_dt(IntegratorKind::SymplecticEuler, k, 0.0).unwrap_or(0.0);
        let vv = critical_dt(IntegratorKind::VelocityVerlet, k, 0.0).unwrap_or(0.0);
        let rk = critical_dt(IntegratorKind::Rk4, k, 0.0).unwrap_or(0.0);
        assert!((se * w - 2.0).abs() < 1e-3, "{}", se * w);
        assert!((vv * w - 2.0).abs() < 1e-3, "{}", vv * w);
        assert!((rk * w - 2.0 * 2f64.sqrt()).abs() < 1e-2, "{}", rk * w);
        // Explicit Euler is unstable at any step on an undamped mode: its radius
        // sqrt(1 + (ωh)²) stays within the 1e-6 tolerance only for ωh < 1.4e-3.
        let ee0 = critical_dt(IntegratorKind::ExplicitEuler, k, 0.0).unwrap_or(1.0);
        assert!(ee0 * w < 2e-3, "{}", ee0 * w);
        // With damping γ (light), explicit Euler needs h < γ/κ.
        let gamma = 10.0;
        let ee = critical_dt(IntegratorKind::ExplicitEuler, k, gamma).unwrap_or(0.0);
        assert!((ee / (gamma / k) - 1.0).abs() < 1e-3, "{ee}");
        assert_eq!(critical_dt(IntegratorKind::ImplicitEuler, k, 0.0), None);
        assert_eq!(critical_dt(IntegratorKind::Xpbd, k, 0.0), None);
    }
}

/// How the time step of a run was chosen.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DtChoice {
    pub dt_s: f32,
    /// `scene`, `command line`, `auto` or `tolerance`.
    pub source: &'static str,
    /// The integrator's predicted critical step, s (None: no bound).
    pub critical_dt_s: Option<f64>,
    pub omega_max_rad_s: f64,
}

/// Power iterations for the automatic time step: the estimate of ω_max settles to 0.1 % by
/// about 100 iterations on the bunny (measured), and the safety factor covers the rest.
pub const AUTO_DT_ITERATIONS: u32 = 100;

/// The smallest time step the solver takes, s (`solver.dt_s`'s lower bound).
const MIN_DT_S: f64 = 1e-7;

/// Explicit Euler's critical step on x'' = -κx - γx' in closed form: h < γ/κ on a lightly
/// damped mode (|1 + hλ|² = 1 - hγ + h²κ for the complex roots λ), h < 2/|λ| for the larger
/// real root of a heavily damped one (γ² ≥ 4κ).
pub fn explicit_euler_critical_dt(kappa: f64, gamma: f64) -> f64 {
    if gamma * gamma < 4.0 * kappa {
        gamma / kappa
    } else {
        4.0 / (gamma + (gamma * gamma - 4.0 * kappa).max(0.0).sqrt())
    }
}

/// About three significant digits, in plain or scientific notation as suits the value.
fn sig(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&x.abs()) {
        let digits = (2 - x.abs().log10().floor() as i32).max(0) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.2e}")
    }
}

/// The automatic time step of `kind`: `safety` × its predicted critical step; methods without
/// a bound take symplectic Euler's critical step (their limit is accuracy, not stability).
///
/// Refused, with the cause, where the bound gives no step: a body without a spring mode
/// (ω = 0: no springs, as with one bead, or springs of zero stiffness), where nothing bounds
/// the step and it has to be given; or explicit Euler on an undamped mode, or one so weakly
/// damped that the step it needs is below the solver's smallest.
pub fn auto_dt(
    bound: &StabilityBound,
    kind: IntegratorKind,
    safety: f32,
) -> Result<DtChoice, String> {
    let omega = bound.omega_max_rad_s;
    let gamma = bound.gamma_per_s;
    if !(omega > 0.0 && omega.is_finite()) {
        return Err(format!(
            "the time step cannot be chosen automatically: the springs have no stiff mode to take it from (omega = {}: the body has no springs, as with one bead or a chain of cut springs, or every spring has stiffness_n_per_m = 0); set solver.dt_s in the scene (allowed: {MIN_DT_S:e} to 0.1 s)",
            sig(omega)
        ));
    }
    let mut critical = bound.critical_dt(kind);
    // The bisection counts a spectral radius up to 1 + 1e-6 as stable, which on explicit
    // Euler's lightly damped modes accepts steps up to ωh ≈ 1.4e-3 whatever the damping; its
    // bound there is only the closed form's (a heavy bead's slow mode: ω = 0.15 rad/s gave
    // 9.8 ms by bisection against the true c/k = 0.8 ms).
    if kind == IntegratorKind::ExplicitEuler
        && let Some(c) = critical
        && omega * c < 1e-2
    {
        critical = Some(explicit_euler_critical_dt(omega * omega, gamma));
    }
    let dt = match critical {
        Some(_) if gamma <= 0.0 && kind == IntegratorKind::ExplicitEuler => {
            return Err(format!(
                "{kind} is unstable at any time step on this scene: its stiffest spring mode (omega = {} rad/s) has no damping (materials[].damping_n_s_per_m = 0 and solver.drag_n_s_per_m = 0); add spring damping or choose another integrator (solver.integrator)",
                sig(omega)
            ));
        }
        Some(c) if c.is_nan() || c * (safety as f64) < MIN_DT_S => {
            let advice = if kind != IntegratorKind::ExplicitEuler {
                "the springs are too stiff for the beads' mass: make them softer (materials[].stiffness_n_per_m) or the beads heavier, or choose implicit-euler or xpbd (solver.integrator)"
            } else if gamma * gamma < 4.0 * omega * omega {
                "its step must stay under damping / stiffness: add spring damping (materials[].damping_n_s_per_m), make the springs softer, or choose another integrator (solver.integrator)"
            } else {
                "the damping itself limits the step: lower materials[].damping_n_s_per_m or solver.drag_n_s_per_m, or choose another integrator (solver.integrator)"
            };
            return Err(format!(
                "{kind} needs a time step under {} s on this scene (its stiffest spring mode, omega = {} rad/s, has damping rate {} 1/s), below the smallest the solver takes ({MIN_DT_S:e} s): {advice}",
                sig(c),
                sig(omega),
                sig(gamma)
            ));
        }
        Some(c) => c * safety as f64,
        None => bound
            .critical_dt(IntegratorKind::SymplecticEuler)
            .unwrap_or(1e-3)
            .max(MIN_DT_S),
    };
    Ok(DtChoice {
        dt_s: (dt as f32).clamp(MIN_DT_S as f32, 0.1),
        source: "auto",
        critical_dt_s: critical,
        omega_max_rad_s: omega,
    })
}

#[cfg(test)]
mod auto_dt_tests {
    use super::*;

    fn bound(omega: f64, gamma: f64) -> StabilityBound {
        StabilityBound {
            omega_max_rad_s: omega,
            gamma_per_s: gamma,
            iterations: 100,
            pressure_omega_rad_s: 0.0,
        }
    }

    #[test]
    fn the_closed_form_matches_the_bisection_where_it_resolves() {
        for (kappa, gamma) in [(1e4, 10.0), (1.0, 1000.0), (1e6, 2e3), (4.0, 3.9)] {
            let closed = explicit_euler_critical_dt(kappa, gamma);
            let bisected =
                critical_dt(IntegratorKind::ExplicitEuler, kappa, gamma).unwrap_or(f64::NAN);
            assert!(
                (closed / bisected - 1.0).abs() < 1e-3,
                "kappa {kappa} gamma {gamma}: {closed} against {bisected}"
            );
        }
    }

    #[test]
    fn no_spring_mode_asks_for_the_time_step() {
        for &kind in IntegratorKind::ALL {
            let err = auto_dt(&bound(0.0, 0.0), kind, 0.5).expect_err("no mode");
            assert!(
                err.contains("no springs") && err.contains("solver.dt_s"),
                "{err}"
            );
            assert!(!err.contains("unstable"), "{err}");
        }
    }

    #[test]
    fn a_heavy_beads_slow_mode_gets_the_closed_form_step() {
        // Stiffness 1500 N/m, damping 1.2 N·s/m: explicit Euler needs h < c/k = 0.8 ms
        // whatever the mass; 1e6 kg beads make ω = 0.15 rad/s.
        let omega: f64 = 0.15;
        let kappa = omega * omega;
        let choice = auto_dt(
            &bound(omega, 8e-4 * kappa),
            IntegratorKind::ExplicitEuler,
            0.5,
        )
        .expect("a step");
        assert!((choice.dt_s - 4e-4).abs() < 1e-7, "{choice:?}");
        assert!((choice.critical_dt_s.unwrap_or(0.0) - 8e-4).abs() < 1e-9);
    }

    #[test]
    fn undamped_and_barely_damped_modes_name_the_damping() {
        let err =
            auto_dt(&bound(100.0, 0.0), IntegratorKind::ExplicitEuler, 0.5).expect_err("undamped");
        assert!(err.contains("no damping") && err.contains("100"), "{err}");
        // c/k = 1e-8 s.
        let err = auto_dt(&bound(100.0, 1e-4), IntegratorKind::ExplicitEuler, 0.5)
            .expect_err("barely damped");
        assert!(err.contains("1.00e-8 s") && err.contains("1e-7"), "{err}");
        // Symplectic Euler does not need the damping.
        assert!(auto_dt(&bound(100.0, 0.0), IntegratorKind::SymplecticEuler, 0.5).is_ok());
        // Too much damping limits explicit Euler's step, too stiff springs the others'.
        let err =
            auto_dt(&bound(1.0, 1e8), IntegratorKind::ExplicitEuler, 0.5).expect_err("overdamped");
        assert!(err.contains("the damping itself"), "{err}");
        let err =
            auto_dt(&bound(1e8, 0.0), IntegratorKind::SymplecticEuler, 0.5).expect_err("stiff");
        assert!(
            err.contains("too stiff") && err.contains("2.00e-8 s"),
            "{err}"
        );
    }
}
