//! Stage `springs`: Hooke springs with a dashpot along each, gathered per bead over its row
//! of the neighbour table (the paper's lookup texture). CPU twin of `shaders/springs.wgsl`.
//!
//! Strain cutting lives here too: both ends of a spring compute its strain from the same two
//! positions and the same rest length, so a spring is always cut on both sides in the same
//! step, and never on one side only.

use glam::Vec3A;

use crate::body::NO_PARTNER;
use crate::sim::params::Coefficients;

/// Springs shorter than this (m) exert no force: their direction is undefined.
const MIN_LENGTH_M: f32 = 1e-9;

/// The spring force on bead `i` from its row (`partner`, `rest_m`), N.
#[inline]
pub fn spring_force(
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    partner: &[u32],
    rest_m: &[f32],
    coef: &Coefficients,
) -> Vec3A {
    let xi = pos[i];
    let vi = vel[i];
    let pair = &coef.pair[material[i] as usize];
    let mut f = Vec3A::ZERO;
    for (&j, &rest) in partner.iter().zip(rest_m) {
        if j == NO_PARTNER {
            continue;
        }
        let j = j as usize;
        let d = pos[j] - xi;
        let len = d.length();
        if len <= MIN_LENGTH_M {
            continue;
        }
        let n = d / len;
        let c = pair[material[j] as usize];
        let magnitude = c.stiffness * (len - rest) + c.damping * (vel[j] - vi).dot(n);
        f += n * magnitude;
    }
    f
}

/// Whether the melt control cuts the spring i-j at step `step`: a hash of the unordered
/// pair and the step, so both ends draw the same number.
#[inline]
pub fn melt_cut(i: u32, j: u32, step: u64, threshold: u32) -> bool {
    if threshold == 0 {
        return false;
    }
    let (a, b) = (i.min(j) as u64, i.max(j) as u64);
    let mut z = (a << 32 | b) ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    ((z >> 32) as u32) < threshold
}

/// The melt threshold for `melt_cut`: melt rate × dt as a fraction of 2³².
pub fn melt_cut_threshold(params: &crate::sim::Params) -> u32 {
    let p = params.melt_rate_per_s as f64 * params.dt_s as f64;
    (p.clamp(0.0, 1.0) * u32::MAX as f64) as u32
}

/// Cuts the springs of bead `i`'s row that are over-strained or melted; returns how many
/// slots it cut. Only row `i` is written, so rows can be cut in parallel.
#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "a stage kernel takes its buffers one by one, like its WGSL twin"
)]
pub fn cut_row(
    i: usize,
    pos: &[Vec3A],
    material: &[u8],
    partner: &mut [u32],
    rest_m: &[f32],
    coef: &Coefficients,
    cutting: bool,
    melt: (u64, u32),
) -> u32 {
    let xi = pos[i];
    let pair = &coef.pair[material[i] as usize];
    let mut cuts = 0;
    for (slot, &rest) in partner.iter_mut().zip(rest_m) {
        let j = *slot;
        if j == NO_PARTNER {
            continue;
        }
        let len = (pos[j as usize] - xi).length();
        let strain = len / rest - 1.0;
        let over = cutting && strain > pair[material[j as usize] as usize].strain_threshold;
        if over || melt_cut(i as u32, j, melt.0, melt.1) {
            *slot = NO_PARTNER;
            cuts += 1;
        }
    }
    cuts
}
