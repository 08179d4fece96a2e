//! Per-pair spring constants derived from the parameters ([`Params`] itself is in
//! `crate::model`).

pub(crate) use crate::model::{MAX_MATERIALS, Params};

/// Spring constants of a pair of materials (the mean of both, so both ends agree).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairCoef {
    pub stiffness: f32,
    pub damping: f32,
    pub strain_threshold: f32,
}

/// Per-pair spring constants and per-material inverse masses, derived from [`Params`].
#[derive(Clone, Copy, Debug)]
pub struct Coefficients {
    pub pair: [[PairCoef; MAX_MATERIALS]; MAX_MATERIALS],
    pub mass: [f32; MAX_MATERIALS],
    pub inv_mass: [f32; MAX_MATERIALS],
    /// Each material's liquid viscosity as the solver applies it, N·s/m: `viscosity_weight`
    /// times the largest viscosity / `VISCOSITY_WEIGHT_ONE`, so the momentum splat's
    /// integer weights and the force agree and the viscous forces sum to zero.
    pub viscosity: [f32; MAX_MATERIALS],
    /// Each material's weight in the momentum splat, 0 to `VISCOSITY_WEIGHT_ONE`.
    pub viscosity_weight: [u32; MAX_MATERIALS],
}

/// The momentum splat's weight of the most viscous material.
pub const VISCOSITY_WEIGHT_ONE: u32 = 256;

impl Coefficients {
    pub fn new(p: &Params) -> Self {
        let mut pair = [[PairCoef::default(); MAX_MATERIALS]; MAX_MATERIALS];
        for (a, row) in pair.iter_mut().enumerate() {
            for (b, c) in row.iter_mut().enumerate() {
                let (ma, mb) = (&p.materials[a], &p.materials[b]);
                *c = PairCoef {
                    stiffness: 0.5 * (ma.stiffness_n_per_m + mb.stiffness_n_per_m),
                    damping: 0.5 * (ma.damping_n_s_per_m + mb.damping_n_s_per_m),
                    strain_threshold: 0.5 * (ma.strain_threshold + mb.strain_threshold),
                };
            }
        }
        let mass = p.materials.map(|m| m.mass_kg);
        let most = p
            .materials
            .iter()
            .map(|m| m.viscosity_n_s_per_m)
            .fold(0.0f32, f32::max);
        let viscosity_weight = p.materials.map(|m| {
            if most > 0.0 {
                (m.viscosity_n_s_per_m / most * VISCOSITY_WEIGHT_ONE as f32).round() as u32
            } else {
                0
            }
        });
        Self {
            pair,
            mass,
            inv_mass: mass.map(|m| 1.0 / m),
            viscosity: viscosity_weight.map(|w| w as f32 * (most / VISCOSITY_WEIGHT_ONE as f32)),
            viscosity_weight,
        }
    }
}
