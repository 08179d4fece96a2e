//! The blow-up guard: a cheap check after every step that restores the last good state and
//! halves the time step when a step went wrong, so NaN never leaves the solver.
//!
//! A step is bad when a position or velocity is not finite, when a bead moved more than one
//! histogram cell in one step (no stable run of this model does), or when the kinetic energy
//! exceeds four times the energy of the last good snapshot plus the scene's energy scale
//! (its mass times the potential drop across the body and a 1 m/s poke). Good states are
//! snapshotted every [`BlowupGuard::every`] steps.
//!
//! The halving has a floor: after [`MAX_HALVINGS`] halvings, or where the next dt would be
//! under [`MIN_DT_S`] or under a [`BELOW_CRITICAL`]-th of the predicted critical step, the
//! guard gives up instead. It goes back to the last good state and
//! stops the simulation ([`BlowupGuard::halted`] says why), so a run that no time step can
//! save ends with one clear line, not with billions of ever smaller steps.

use glam::Vec3A;
use rayon::prelude::*;

use super::integrators::State;
use crate::model::NeighborTable;
use crate::model::SphereObstacle;
use crate::sim::cpu::CHUNK;

/// A state the guard can go back to.
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub state: State,
    pub table: NeighborTable,
    /// [`crate::sim::Simulation`]'s count of table changes when `table` was taken: the
    /// table is copied again only when that count has moved on.
    pub table_changes: u64,
    pub time_s: f64,
    pub steps: u64,
    pub springs_cut: u64,
    pub sphere: Option<SphereObstacle>,
    pub kinetic_energy: f64,
}

/// Most times the guard halves dt before it gives up.
pub const MAX_HALVINGS: u32 = 12;

/// The smallest time step the guard halves to, s (the lowest dt a scene may ask for).
pub const MIN_DT_S: f32 = 1e-7;

/// The guard halves the step no further than this fraction of the predicted critical step
/// (see `Simulation::guard_floor_dt_s`).
pub const BELOW_CRITICAL: f64 = 64.0;

/// Restores logged one by one; later ones are counted in [`BlowupGuard::restores`] only.
pub const LOGGED_RESTORES: u32 = 3;

#[derive(Clone, Debug)]
pub struct BlowupGuard {
    /// Check every step and restore on a bad one. Default on.
    pub enabled: bool,
    /// Steps between snapshots of a good state. Default 64.
    pub every: u64,
    /// Times the guard restored a snapshot and halved dt.
    pub restores: u32,
    /// Halvings of the time step since it was last set (by a scene, a reset or a change of
    /// parameters).
    pub halvings: u32,
    /// Why the guard gave up, once it has: the simulation stays at the last good state and
    /// steps no more until its parameters change or it is reset.
    pub halted: Option<String>,
    /// Energy scale of the scene, J (see the module docs).
    pub energy_scale_j: f64,
    pub snapshot: Option<Snapshot>,
    partial: Vec<(f64, f32, bool)>,
}

impl BlowupGuard {
    pub fn new(energy_scale_j: f64) -> Self {
        Self {
            enabled: true,
            every: 64,
            restores: 0,
            halvings: 0,
            halted: None,
            energy_scale_j,
            snapshot: None,
            partial: Vec::new(),
        }
    }

    /// Kinetic energy (J), largest speed (m/s) and whether every value is finite, summed
    /// in fixed chunks so the result does not depend on scheduling.
    pub fn measure(
        &mut self,
        state: &State,
        mass_of: impl Fn(usize) -> f32 + Sync,
    ) -> (f64, f32, bool) {
        self.partial
            .resize(state.vel.len().div_ceil(CHUNK), (0.0, 0.0, true));
        self.partial
            .par_iter_mut()
            .zip(state.vel.par_chunks(CHUNK).zip(state.pos.par_chunks(CHUNK)))
            .enumerate()
            .for_each(|(c, (out, (vs, xs)))| {
                let mut m = ChunkMeasure::default();
                for (k, (v, x)) in vs.iter().zip(xs).enumerate() {
                    m.add(k, *x, *v, mass_of(c * CHUNK + k));
                }
                *out = m.into();
            });
        total(&self.partial)
    }
}

/// Partial sums of a chunk's kinetic energy: bead k of the chunk adds to sum `k % LANES`, so
/// that sixteen beads can add theirs at once, and the sums are added in order at the end.
pub const LANES: usize = 16;

/// The guard's measurements of one chunk of [`CHUNK`] beads, each bead's energy added to its
/// partial sum in bead order. The fused step takes them while it writes the new state, so
/// the guard needs no pass of its own.
#[derive(Clone, Copy, Debug)]
pub struct ChunkMeasure {
    energy_j: [f64; LANES],
    vmax2: f32,
    finite: bool,
}

impl Default for ChunkMeasure {
    fn default() -> Self {
        Self {
            energy_j: [0.0; LANES],
            vmax2: 0.0,
            finite: true,
        }
    }
}

impl ChunkMeasure {
    /// Adds bead `k` of the chunk.
    #[inline(always)]
    pub fn add(&mut self, k: usize, x: Vec3A, v: Vec3A, mass_kg: f32) {
        self.add_parts(
            k,
            v.length_squared(),
            v.is_finite() && x.is_finite(),
            mass_kg,
        );
    }

    /// [`ChunkMeasure::add`] of a bead whose squared speed and finiteness are known.
    #[inline(always)]
    fn add_parts(&mut self, k: usize, v2: f32, finite: bool, mass_kg: f32) {
        self.finite &= finite;
        self.vmax2 = self.vmax2.max(v2);
        self.energy_j[k % LANES] += 0.5 * mass_kg as f64 * v2 as f64;
    }

    /// [`ChunkMeasure::add`] of sixteen beads of one mass, the chunk's beads
    /// `16 q .. 16 q + 16` for some q (the lanes' operations are independent, so they
    /// vectorise).
    #[inline(always)]
    pub fn add_sixteen(&mut self, v2: &[f32; LANES], finite: bool, mass_kg: f32) {
        self.finite &= finite;
        let half_mass = 0.5 * mass_kg as f64;
        for (e, &v2) in self.energy_j.iter_mut().zip(v2) {
            *e += half_mass * v2 as f64;
        }
        // Max ignores NaN and is exact, so the lanes' order does not matter: a tree of
        // lane-wise maxima, which vectorises (a chain of sixteen does not).
        let m8: [f32; 8] = std::array::from_fn(|l| v2[l].max(v2[l + 8]));
        let m4: [f32; 4] = std::array::from_fn(|l| m8[l].max(m8[l + 4]));
        self.vmax2 = self.vmax2.max(m4[0].max(m4[2]).max(m4[1].max(m4[3])));
    }
}

impl From<ChunkMeasure> for (f64, f32, bool) {
    fn from(m: ChunkMeasure) -> Self {
        (m.energy_j.iter().sum(), m.vmax2, m.finite)
    }
}

/// Kinetic energy, largest speed and finiteness from the chunks' measurements, in chunk order.
pub fn total(partial: &[(f64, f32, bool)]) -> (f64, f32, bool) {
    partial.iter().fold((0.0, 0.0f32, true), |a, p| {
        (a.0 + p.0, a.1.max(p.1.sqrt()), a.2 && p.2)
    })
}

impl BlowupGuard {
    /// Whether a step with these measurements went wrong.
    pub fn is_bad(
        &self,
        kinetic_energy: f64,
        max_speed: f32,
        finite: bool,
        dt_s: f32,
        cell_m: f32,
    ) -> bool {
        let reference = self.snapshot.as_ref().map_or(0.0, |s| s.kinetic_energy);
        !finite
            || max_speed * dt_s > cell_m
            || kinetic_energy > 4.0 * (reference + self.energy_scale_j)
    }
}

/// The energy scale of a body: mass × (g × extent + (1 m/s)²).
pub fn energy_scale(pos: &[Vec3A], total_mass_kg: f64, gravity: Vec3A) -> f64 {
    let (lo, hi) = crate::model::grid::bounds(pos);
    let extent = if lo.x <= hi.x {
        (hi - lo).max_element() as f64
    } else {
        0.0
    };
    total_mass_kg * (gravity.length() as f64 * extent + 1.0)
}
