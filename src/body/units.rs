//! Materials in physical units: from what a person measures (density, shear modulus, a
//! retardation time, a viscosity, a bulk modulus) to the per-bead and per-spring constants
//! the solver takes, for the beads and springs a body actually has.
//!
//! A bead stands for the volume `v` the builder gave it (the lattice cell, less the nodes
//! it dropped), so the constants scale with the bead's size and a finer body of the same
//! material is the same material (doc/formats.md, "Materials in physical units"):
//!
//! | quantity | per-bead constant | from |
//! |---|---|---|
//! | density ρ, kg/m³ | bead mass m = ρ v | |
//! | shear modulus G, Pa | spring stiffness k = 15 G V / (r(z) Σ L²) | the affine modulus of a spring network, G = Σ k L² / (15 V), with V and Σ L² the material's own volume and rest lengths, and r(z) the ratio the rheometer measured at z connections (`assets/calibration.toml`) |
//! | retardation time τ, s | dashpot c = τ k | a spring and its dashpot relax in τ at any size |
//! | viscosity η, Pa·s | c_v = 6 η v / ℓ² | the viscosity pulls a bead toward its cells' mean velocity, a tent splat and a tent gather of edge ℓ (the cell): v̄ - v = (ℓ²/6) ∇²v |
//! | bulk modulus K, Pa | k_p = K v² / ℓ³ | the histogram pressure -k_p ∇n of n = ℓ³/v beads per cell is P = k_p n² / (2 ℓ³), so K = n dP/dn = k_p ℓ³ / v² |
//! | pair pressure P, Pa | k = P v^(2/3) | a pair force is a pressure on a bead's cross-section |
//! | drag D, N·s/m⁴ | ζ = D v | a friction per volume |
//!
//! Gravity, the strain threshold, the melt rate and the obstacles (which project beads out)
//! need no scaling.

use serde::{Deserialize, Serialize};

use super::Body;
use crate::model::MaterialParams;
use crate::scene::MaterialDesc;

/// The rheometer's measured ratio of a network's shear modulus to its affine modulus, by
/// connection count (`springbead bench rheology --calibrate` writes the file).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct Calibration {
    pub connections: Vec<CalibrationPoint>,
}

/// One connection count's measurement.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
pub struct CalibrationPoint {
    /// Connections per bead.
    pub count: u32,
    /// Measured shear modulus over the affine modulus of the sample's own springs.
    pub ratio: f64,
    /// The measured equilibrium shear modulus, Pa.
    pub g_measured_pa: f64,
    /// The affine modulus Σ k L² / (15 V) of the sample's springs, Pa.
    pub g_affine_pa: f64,
    /// Beads of the measured sample.
    pub beads: u32,
}

/// The calibration the repository ships (re-made by `springbead bench rheology --calibrate`).
pub const CALIBRATION_TOML: &str = include_str!("../../assets/calibration.toml");

impl Calibration {
    /// The shipped calibration.
    pub fn shipped() -> &'static Calibration {
        static CAL: std::sync::OnceLock<Calibration> = std::sync::OnceLock::new();
        CAL.get_or_init(|| {
            let mut c: Calibration = toml::from_str(CALIBRATION_TOML)
                .expect("assets/calibration.toml is checked by a test");
            c.connections.sort_by_key(|p| p.count);
            c
        })
    }

    /// The ratio at `connections`, linear between the measured counts and the nearest
    /// measured one outside them; 1 (the affine modulus) without any measurement.
    pub fn ratio(&self, connections: u32) -> f64 {
        let pts = &self.connections;
        let Some(first) = pts.first() else {
            return 1.0;
        };
        if connections <= first.count {
            return first.ratio;
        }
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if connections <= b.count {
                let t = (connections - a.count) as f64 / (b.count - a.count).max(1) as f64;
                return a.ratio + t * (b.ratio - a.ratio);
            }
        }
        pts.last().map_or(1.0, |p| p.ratio)
    }
}

/// What the conversion needs to know of a built body.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolution {
    /// Volume each bead stands for, m³.
    pub bead_volume_m3: f64,
    /// The histogram's cell edge ℓ, m.
    pub cell_m: f64,
    /// Beads of each material.
    pub beads: Vec<usize>,
    /// Σ L² of each material's springs, m²: a spring counts half for each end's material.
    pub spring_l2_m2: Vec<f64>,
    /// Each material's connection count (the calibration's key).
    pub connections: Vec<u32>,
}

impl Resolution {
    /// The resolution of `body` with histogram cells of edge `cell_m`.
    pub fn of(body: &Body, cell_m: f32) -> Self {
        let n_mat = body.materials.len().max(1);
        let mut beads = vec![0usize; n_mat];
        let mut l2 = vec![0.0f64; n_mat];
        let t = &body.table;
        for i in 0..t.beads() {
            let m = body.material[i] as usize;
            if m >= n_mat {
                continue;
            }
            beads[m] += 1;
            for s in t.row(i) {
                if t.partner[s] == crate::model::NO_PARTNER {
                    continue;
                }
                // Each spring is in both of its ends' rows: half of it in each.
                let l = t.rest_m[s] as f64;
                l2[m] += 0.5 * l * l;
            }
        }
        Self {
            bead_volume_m3: body.bead_volume_m3,
            cell_m: cell_m as f64,
            beads,
            spring_l2_m2: l2,
            connections: body.materials.iter().map(|m| m.connections).collect(),
        }
    }

    /// A stand-in of unit bead volume and cell, for checking a parameter set's ranges
    /// before any body is built.
    pub fn probe(materials: usize) -> Self {
        Self {
            bead_volume_m3: 1.0,
            cell_m: 1.0,
            beads: vec![1; materials],
            spring_l2_m2: vec![1.0; materials],
            connections: vec![20; materials],
        }
    }

    /// Material `m`'s spring stiffness for a shear modulus `g`, with its own connection
    /// count and the shipped calibration.
    pub fn stiffness_for(&self, m: usize, g: f64) -> f32 {
        let z = self.connections.get(m).copied().unwrap_or(20);
        self.stiffness_n_per_m(m, z, g, Calibration::shipped())
    }

    /// Volume of material `m`'s beads, m³.
    pub fn volume_m3(&self, m: usize) -> f64 {
        self.beads.get(m).copied().unwrap_or(0) as f64 * self.bead_volume_m3
    }

    /// Bead mass of a material of density `rho`, kg.
    pub fn mass_kg(&self, rho: f64) -> f32 {
        (rho * self.bead_volume_m3) as f32
    }

    /// The affine shear modulus Σ k L² / (15 V) of material `m`'s springs at stiffness `k`.
    pub fn affine_modulus_pa(&self, m: usize, k: f64) -> f64 {
        let v = self.volume_m3(m);
        if v > 0.0 {
            k * self.spring_l2_m2.get(m).copied().unwrap_or(0.0) / (15.0 * v)
        } else {
            0.0
        }
    }

    /// The spring stiffness that gives material `m` (of `connections` per bead) the shear
    /// modulus `g`, N/m.
    pub fn stiffness_n_per_m(&self, m: usize, connections: u32, g: f64, cal: &Calibration) -> f32 {
        let unit = self.affine_modulus_pa(m, 1.0) * cal.ratio(connections);
        if unit > 0.0 { (g / unit) as f32 } else { 0.0 }
    }

    /// The shear modulus springs of stiffness `k` give material `m`, Pa (the inverse of
    /// [`Self::stiffness_n_per_m`]).
    pub fn shear_modulus_pa(&self, m: usize, connections: u32, k: f64, cal: &Calibration) -> f64 {
        self.affine_modulus_pa(m, k) * cal.ratio(connections)
    }

    /// The viscosity's per-bead coefficient for a viscosity `eta`, N·s/m.
    pub fn viscosity_n_s_per_m(&self, eta: f64) -> f32 {
        (6.0 * eta * self.bead_volume_m3 / (self.cell_m * self.cell_m)) as f32
    }

    /// The histogram pressure's k_p for a bulk modulus `k`, N·m.
    pub fn pressure_n_m(&self, k: f64) -> f32 {
        (k * self.bead_volume_m3 * self.bead_volume_m3 / self.cell_m.powi(3)) as f32
    }

    /// The bulk modulus a histogram pressure `k_p` stands for, Pa.
    pub fn bulk_modulus_pa(&self, k_p: f64) -> f64 {
        k_p * self.cell_m.powi(3) / (self.bead_volume_m3 * self.bead_volume_m3)
    }

    /// The bead's cross-section v^(2/3), m².
    pub fn bead_area_m2(&self) -> f64 {
        self.bead_volume_m3.powf(2.0 / 3.0)
    }

    /// The pair pressure's k for a pressure `p`, N.
    pub fn pair_pressure_n(&self, p: f64) -> f32 {
        (p * self.bead_area_m2()) as f32
    }

    /// The drag ζ for a drag per volume `d`, N·s/m.
    pub fn drag_n_s_per_m(&self, d: f64) -> f32 {
        (d * self.bead_volume_m3) as f32
    }

    /// Material `m`'s solver constants from its description: the per-bead values as given,
    /// the physical ones converted for this resolution. The pair rest density is left 0
    /// (the caller resolves "body").
    pub fn material_params(&self, m: usize, d: &MaterialDesc, cal: &Calibration) -> MaterialParams {
        let mass = match (d.mass_kg, d.density_kg_m3) {
            (Some(kg), _) => kg,
            (None, Some(rho)) => self.mass_kg(rho as f64),
            (None, None) => MaterialParams::default().mass_kg,
        };
        let stiffness = match (d.stiffness_n_per_m, d.shear_modulus_pa) {
            (Some(k), _) => k,
            (None, Some(g)) => self.stiffness_n_per_m(m, d.connections, g as f64, cal),
            (None, None) => MaterialParams::default().stiffness_n_per_m,
        };
        let damping = match (d.damping_n_s_per_m, d.retardation_time_s) {
            (Some(c), _) => c,
            (None, Some(tau)) => tau * stiffness,
            (None, None) => MaterialParams::default().damping_n_s_per_m,
        };
        let viscosity = match d.viscosity_pa_s {
            Some(eta) => self.viscosity_n_s_per_m(eta as f64),
            None => d.viscosity_n_s_per_m,
        };
        let (pair, near) = match d.liquid_pressure_pa {
            Some(p) => {
                let near = d.liquid_near_pressure_pa.unwrap_or(p);
                (
                    self.pair_pressure_n(p as f64),
                    self.pair_pressure_n(near as f64),
                )
            }
            None => (
                d.liquid_pressure_n,
                d.liquid_near_pressure_n.unwrap_or(d.liquid_pressure_n),
            ),
        };
        MaterialParams {
            stiffness_n_per_m: stiffness,
            damping_n_s_per_m: damping,
            strain_threshold: d.strain_threshold,
            mass_kg: mass,
            viscosity_n_s_per_m: viscosity,
            liquid_pressure_n: pair,
            liquid_near_pressure_n: near,
            liquid_rest_density: match d.liquid_rest_density {
                crate::scene::RestDensity::Value(v) => v,
                crate::scene::RestDensity::Named(_) => 0.0,
            },
        }
    }
}

/// One material in both forms, as `springbead build --json` reports it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MaterialUnits {
    pub name: String,
    /// How the scene gave it: "physical" or "per-bead".
    pub given: &'static str,
    pub mass_kg: f32,
    pub stiffness_n_per_m: f32,
    pub damping_n_s_per_m: f32,
    pub viscosity_n_s_per_m: f32,
    pub liquid_pressure_n: f32,
    pub density_kg_m3: f64,
    /// The calibrated modulus of the springs the body has, Pa.
    pub shear_modulus_pa: f64,
    /// The affine modulus Σ k L² / (15 V), Pa.
    pub affine_modulus_pa: f64,
    pub calibration_ratio: f64,
    pub retardation_time_s: f64,
    pub viscosity_pa_s: f64,
    pub liquid_pressure_pa: f64,
    /// The shear wave's speed √(G/ρ), m/s.
    pub shear_wave_m_per_s: f64,
}

impl Resolution {
    /// Material `m` as the solver has it (`p`), in both forms.
    pub fn report(
        &self,
        m: usize,
        d: &MaterialDesc,
        p: &MaterialParams,
        cal: &Calibration,
    ) -> MaterialUnits {
        let rho = p.mass_kg as f64 / self.bead_volume_m3;
        let g = self.shear_modulus_pa(m, d.connections, p.stiffness_n_per_m as f64, cal);
        MaterialUnits {
            name: d.name.clone(),
            given: if d.is_physical() {
                "physical"
            } else {
                "per-bead"
            },
            mass_kg: p.mass_kg,
            stiffness_n_per_m: p.stiffness_n_per_m,
            damping_n_s_per_m: p.damping_n_s_per_m,
            viscosity_n_s_per_m: p.viscosity_n_s_per_m,
            liquid_pressure_n: p.liquid_pressure_n,
            density_kg_m3: rho,
            shear_modulus_pa: g,
            affine_modulus_pa: self.affine_modulus_pa(m, p.stiffness_n_per_m as f64),
            calibration_ratio: cal.ratio(d.connections),
            retardation_time_s: if p.stiffness_n_per_m > 0.0 {
                (p.damping_n_s_per_m / p.stiffness_n_per_m) as f64
            } else {
                0.0
            },
            viscosity_pa_s: p.viscosity_n_s_per_m as f64 * self.cell_m * self.cell_m
                / (6.0 * self.bead_volume_m3),
            liquid_pressure_pa: p.liquid_pressure_n as f64 / self.bead_area_m2(),
            shear_wave_m_per_s: if rho > 0.0 { (g / rho).sqrt() } else { 0.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped file parses (so `Calibration::shipped` cannot panic), each measured ratio
    /// is a positive finite number from its own two moduli, and the interpolation meets the
    /// measured points and stays between its neighbours.
    #[test]
    fn the_shipped_calibration_reads_and_interpolates() {
        let c: Calibration = toml::from_str(CALIBRATION_TOML).expect("assets/calibration.toml");
        assert!(!c.connections.is_empty());
        for p in &c.connections {
            assert!(p.ratio.is_finite() && p.ratio > 0.0, "{p:?}");
            assert!(
                (p.ratio - p.g_measured_pa / p.g_affine_pa).abs() < 1e-5 * p.ratio,
                "{p:?}"
            );
        }
        let cal = Calibration::shipped();
        for w in cal.connections.windows(2) {
            assert!(w[0].count < w[1].count);
            assert_eq!(cal.ratio(w[0].count), w[0].ratio);
            let mid = cal.ratio((w[0].count + w[1].count) / 2);
            let (lo, hi) = (w[0].ratio.min(w[1].ratio), w[0].ratio.max(w[1].ratio));
            assert!((lo..=hi).contains(&mid), "{mid} outside {lo}..{hi}");
        }
        assert_eq!(
            Calibration {
                connections: vec![]
            }
            .ratio(7),
            1.0
        );
    }
}
