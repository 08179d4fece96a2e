//! Stage `springs`: Hooke springs with a dashpot along each, gathered per bead over its row
//! of the neighbour table (the paper's lookup texture). CPU twin of `shaders/springs.wgsl`.
//!
//! Strain cutting lives here too: both ends of a spring compute its strain from the same two
//! positions and the same rest length, so a spring is always cut on both sides in the same
//! step, and never on one side only.

use glam::Vec3A;

use crate::model::{NO_PARTNER, NeighborTable};

const GROUP: usize = NeighborTable::GROUP;
use crate::sim::params::{Coefficients, PairCoef};

/// Springs shorter than this (m) exert no force: their direction is undefined.
pub const MIN_LENGTH_M: f32 = 1e-9;

/// The force of one spring on its bead i, N: `d` = x_j - x_i (of length `len`),
/// `dv` = v_j - v_i. Hooke along the spring plus a dashpot on the speed along it.
#[inline(always)]
pub fn spring_term(d: Vec3A, len: f32, dv: Vec3A, rest_m: f32, c: PairCoef) -> Vec3A {
    let inv = 1.0 / len;
    let magnitude = c.stiffness * (len - rest_m) + c.damping * (dv.dot(d) * inv);
    d * (magnitude * inv)
}

/// Whether a spring of length `len` and rest length `rest_m` has a strain |d|/L0 - 1 above
/// `threshold`, written without a division.
#[inline(always)]
pub fn over_strained(len: f32, rest_m: f32, threshold: f32) -> bool {
    len > rest_m * (1.0 + threshold)
}

/// One alive spring of a bead i, as [`alive_springs`] finds it.
#[derive(Clone, Copy, Debug)]
pub struct Spring {
    /// Its slot in the table.
    pub slot: usize,
    /// The partner.
    pub j: usize,
    /// x_j - x_i, m.
    pub d: Vec3A,
    /// |d|, m.
    pub len: f32,
}

/// The alive springs of bead `i` over its row of `table`, in slot order: the one loop over a
/// bead's partners for every method (the forces, the Jacobian, XPBD's constraints, the
/// energy). The fused step's lanes read the same slots in the same order.
#[inline(always)]
pub fn alive_springs<'a>(
    table: &'a NeighborTable,
    i: usize,
    pos: &'a [Vec3A],
) -> impl Iterator<Item = Spring> + 'a {
    let xi = pos[i];
    table.row(i).filter_map(move |slot| {
        let j = table.partner[slot];
        if j == NO_PARTNER {
            return None;
        }
        let j = j as usize;
        let d = pos[j] - xi;
        Some(Spring {
            slot,
            j,
            d,
            len: d.length_squared().sqrt(),
        })
    })
}

/// [`alive_springs`] of a length that gives them a direction (longer than [`MIN_LENGTH_M`]):
/// those that exert a force.
#[inline(always)]
pub fn springs_of<'a>(
    table: &'a NeighborTable,
    i: usize,
    pos: &'a [Vec3A],
) -> impl Iterator<Item = Spring> + 'a {
    alive_springs(table, i, pos).filter(|s| s.len > MIN_LENGTH_M)
}

/// The spring force on bead `i`, N: Hooke and dashpot over its row of the table.
#[inline]
pub fn spring_force(
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    table: &NeighborTable,
    coef: &Coefficients,
) -> Vec3A {
    spring_force_where(table, i, pos, vel, material, coef, |_| true)
}

/// The force on bead `i` of those of its springs whose partner `keep` accepts, N (the
/// rheometer's plate leaves its own beads out).
#[inline]
pub fn spring_force_where(
    table: &NeighborTable,
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    coef: &Coefficients,
    keep: impl Fn(usize) -> bool,
) -> Vec3A {
    let pair = &coef.pair[material[i] as usize];
    let vi = vel[i];
    let mut f = Vec3A::ZERO;
    for s in springs_of(table, i, pos) {
        if keep(s.j) {
            f += spring_term(
                s.d,
                s.len,
                vel[s.j] - vi,
                table.rest_m[s.slot],
                pair[material[s.j] as usize],
            );
        }
    }
    f
}

/// lowbias32 (Wellons), a 32-bit integer hash (WGSL has no 64-bit integers).
#[inline]
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Whether the melt control cuts the spring i-j at step `step`: a hash of the unordered
/// pair and the step, so both ends draw the same number. Keep in sync with `melt_cut` in
/// `shaders/common.wgsl`.
#[inline]
pub fn melt_cut(i: u32, j: u32, step: u64, threshold: u32) -> bool {
    if threshold == 0 {
        return false;
    }
    let (a, b) = (i.min(j), i.max(j));
    hash32(a ^ hash32(b ^ melt_step_hash(step))) < threshold
}

/// The part of [`melt_cut`]'s hash that depends on the step alone.
#[inline]
pub fn melt_step_hash(step: u64) -> u32 {
    let (lo, hi) = (step as u32, (step >> 32) as u32);
    hash32(lo ^ hash32(hi.wrapping_add(0x9e37_79b9)))
}

/// The melt threshold for `melt_cut`: melt rate × dt as a fraction of 2³².
pub fn melt_cut_threshold(params: &crate::sim::Params) -> u32 {
    let p = params.melt_rate_per_s as f64 * params.dt_s as f64;
    (p.clamp(0.0, 1.0) * u32::MAX as f64) as u32
}

/// Cuts the springs of bead `i` that are over-strained or melted; returns how many slots it
/// cut. `partner` and `rest_m` are the slots of bead `i`'s group (as in [`spring_force`]);
/// only bead `i`'s slots are written, so groups can be cut in parallel.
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
    let lane = i % GROUP;
    let slots = partner.iter_mut().skip(lane).step_by(GROUP);
    for (slot, &rest) in slots.zip(rest_m.iter().skip(lane).step_by(GROUP)) {
        let j = *slot;
        if j == NO_PARTNER {
            continue;
        }
        let len = (pos[j as usize] - xi).length_squared().sqrt();
        let over = cutting
            && over_strained(
                len,
                rest,
                pair[material[j as usize] as usize].strain_threshold,
            );
        if over || melt_cut(i as u32, j, melt.0, melt.1) {
            *slot = NO_PARTNER;
            cuts += 1;
        }
    }
    cuts
}
