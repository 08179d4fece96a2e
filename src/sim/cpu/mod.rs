//! The CPU stages, one file per stage, each the twin of a WGSL shader of the same name.
//!
//! [`CpuForces`] strings them together into the acceleration of every bead, which is all an
//! integrator asks of the model.

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
mod bead_lanes;
pub(crate) mod fused_step;
pub(crate) mod histogram_clear;
pub(crate) mod histogram_gradient;
pub(crate) mod histogram_pressure;
pub(crate) mod histogram_splat;
pub(crate) mod lanes;
pub(crate) mod liquid_pairs;
pub(crate) mod obstacles;
pub(crate) mod packed_rows;
mod pair_lanes;
mod spring_lanes;
pub(crate) mod springs;

/// What tests and benchmarks may pick of the fused step (`fused_step`): its kernel (see
/// [`crate::sim::Simulation::fused_kernel`]), and whether the default kernel reads the
/// packed table on this CPU; the pressure's sample at a point; and the liquid's pair stage
/// on its own (`liquid_pairs`), to check its forces and binnings. The kernels themselves
/// are the crate's own.
pub mod test_knobs {
    pub use super::fused_step::{FusedKernel, packed_kernel_runs};
    pub use super::histogram_pressure::pressure_force;
    pub use super::liquid_pairs::{LiquidPairs, PairConstants, PairKernel};
}

use glam::Vec3A;
use rayon::prelude::*;

pub(crate) use histogram_clear::histogram_clear;
pub(crate) use histogram_gradient::histogram_gradient;
pub(crate) use histogram_splat::histogram_splat;

use super::integrators::ForceField;
use super::params::{Coefficients, Params};
use super::terms::{self, Inputs, TermBuffers, TermId, Terms};
use crate::model::NeighborTable;
use crate::model::grid::{self, GridSpec};

/// Beads per parallel work item: large enough to amortise scheduling, small enough that two
/// cores share the work evenly.
pub const CHUNK: usize = 1024;

/// The histogram and its gradient, kept between steps so no step allocates once warm.
#[derive(Clone, Debug)]
pub struct Histogram {
    pub grid: GridSpec,
    pub counts: Vec<u32>,
    /// What the beads sample for their pressure: ∇ρ, or the liquid's α ∇ρ + ∇(α ρ) where
    /// `rest_density` > 0 (see `histogram_gradient::histogram_gradient_liquid`).
    pub gradient: Vec<Vec3A>,
    /// The state equation's rest density (beads per cell); 0: the paper's ∇ρ. Set by the
    /// caller before an update.
    pub rest_density: f32,
    /// The state equation's α and β per cell, the liquid gradient's scratch.
    pub state_terms: Vec<[f32; 2]>,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            grid: GridSpec::covering(Vec3A::ZERO, Vec3A::ZERO, 1.0),
            counts: Vec::new(),
            gradient: Vec::new(),
            rest_density: 0.0,
            state_terms: Vec::new(),
        }
    }
}

impl Histogram {
    /// Stages histogram_clear, histogram_splat and histogram_gradient on the beads at `pos`.
    pub fn update(&mut self, pos: &[Vec3A], cell_m: f32) {
        let (lo, hi) = grid::cell_bounds(pos, 1.0 / cell_m);
        self.grid = GridSpec::covering_cells(lo, hi, cell_m, grid::MAX_CELLS);
        histogram_clear(&self.grid, &mut self.counts);
        histogram_splat(&self.grid, pos, &mut self.counts);
        self.gradient_stage(self.grid.cells() >= 1 << 13);
    }

    /// Stage histogram_gradient, plain or the liquid's.
    fn gradient_stage(&mut self, parallel: bool) {
        if self.rest_density > 0.0 {
            histogram_gradient::histogram_gradient_liquid(
                &self.grid,
                &self.counts,
                self.rest_density,
                &mut self.gradient,
                &mut self.state_terms,
                parallel,
            );
        } else if parallel {
            histogram_gradient(&self.grid, &self.counts, &mut self.gradient);
        } else {
            histogram_gradient::histogram_gradient_serial(
                &self.grid,
                &self.counts,
                &mut self.gradient,
            );
        }
    }

    /// The same histogram as [`Histogram::update`], made on the calling thread alone (so it
    /// can run beside the spring pass, see `fused_step`). `guess` is the cells the beads
    /// were found to reach (by an earlier step, as they were written); the splat then takes
    /// the bounds on its way and the histogram is made again from them only where the guess
    /// was wrong, which saves the pass over the beads that finds them.
    pub fn update_serial(&mut self, pos: &[Vec3A], cell_m: f32, guess: Option<grid::Cells>) {
        let inv_cell = 1.0 / cell_m;
        let cells = match guess {
            Some(guess) => {
                self.cover(cell_m, guess);
                let found = histogram_splat::histogram_splat_fast_bounded(
                    &self.grid,
                    pos,
                    &mut self.counts,
                    inv_cell,
                )
                .cells();
                (found != guess).then_some(found)
            }
            None => Some(grid::cell_bounds_serial(pos, inv_cell)),
        };
        // The cells the beads reach, where the splat above did not already use them.
        if let Some(cells) = cells {
            self.cover(cell_m, cells);
            histogram_splat::histogram_splat_fast(&self.grid, pos, &mut self.counts);
        }
        self.gradient_stage(false);
    }

    /// Sets the grid that covers the cells `(lo, hi)` and clears its counts, for a splat.
    fn cover(&mut self, cell_m: f32, (lo, hi): grid::Cells) {
        self.grid = GridSpec::covering_cells(lo, hi, cell_m, grid::MAX_CELLS);
        histogram_clear(&self.grid, &mut self.counts);
    }
}

/// The liquid viscosity's buffers: the cells' viscosity-weighted momentum and weight
/// (`histogram_splat::momentum_splat`) and their mean velocity, m/s.
#[derive(Clone, Debug, Default)]
pub struct CellFlow {
    pub momentum: Vec<[u32; 4]>,
    pub flow: Vec<Vec3A>,
}

impl CellFlow {
    /// Stages momentum_splat and cell_flow on `grid` (the histogram's), with each
    /// material's `weight`.
    pub fn update(
        &mut self,
        grid: &GridSpec,
        pos: &[Vec3A],
        vel: &[Vec3A],
        material: &[u8],
        weight: &[u32; super::params::MAX_MATERIALS],
    ) {
        histogram_splat::momentum_splat(grid, pos, vel, material, weight, &mut self.momentum);
        histogram_gradient::cell_flow(&self.momentum, &mut self.flow);
    }
}

/// Wall-clock milliseconds spent in each stage, summed over steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Strain cutting and melting.
    pub cut_ms: f64,
    /// Histogram bounds, clear, splat and gradient.
    pub histogram_ms: f64,
    /// Springs, pressure sampling, gravity and drag per bead. On the fused path, whose
    /// histogram runs beside its spring pass, the step's wall clock less the histogram's
    /// time and the bead pass's (so: cutting and the spring forces).
    pub springs_ms: f64,
    /// The integrator's own updates (its total less the force evaluations). On the fused
    /// path, its bead pass: pressure sampling, gravity and drag, the update, the obstacles.
    pub integrate_ms: f64,
    /// Sphere and floor.
    pub obstacles_ms: f64,
}

impl StageTimes {
    pub fn total_ms(&self) -> f64 {
        self.cut_ms + self.histogram_ms + self.springs_ms + self.integrate_ms + self.obstacles_ms
    }
}

/// The spring-bead model on the CPU, as an integrator sees it: the terms of
/// [`crate::sim::terms::TERMS`] the scene has, prepared and summed in table order.
pub struct CpuForces<'a> {
    pub buffers: &'a mut TermBuffers,
    pub times: &'a mut StageTimes,
    pub table: &'a NeighborTable,
    pub material: &'a [u8],
    pub params: &'a Params,
    pub coef: &'a Coefficients,
}

impl<'a> CpuForces<'a> {
    /// What the terms read at `pos`, `vel` (borrowing the model's parts, not `self`).
    fn inputs<'b>(&self, pos: &'b [Vec3A], vel: &'b [Vec3A]) -> Inputs<'b>
    where
        'a: 'b,
    {
        Inputs {
            pos,
            vel,
            material: self.material,
            table: self.table,
            params: self.params,
            coef: self.coef,
            leave_out: None,
        }
    }

    /// Prepares the enabled terms at `pos`, `vel` (their grids and bins); returns them.
    fn prepare(&mut self, pos: &[Vec3A], vel: &[Vec3A]) -> Terms {
        let t = std::time::Instant::now();
        let on = Terms::enabled(self.params);
        let x = self.inputs(pos, vel);
        terms::prepare(on, self.buffers, &x);
        self.times.histogram_ms += t.elapsed().as_secs_f64() * 1e3;
        on
    }

    /// out[i] = the acceleration of bead i from the terms `on` (their sum added to `start`
    /// where given).
    fn per_bead(
        &self,
        on: Terms,
        start: Option<Vec3A>,
        pos: &[Vec3A],
        vel: &[Vec3A],
        out: &mut [Vec3A],
    ) {
        let x = self.inputs(pos, vel);
        let b = &*self.buffers;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, a) in chunk.iter_mut().enumerate() {
                    *a = terms::acceleration(on, c * CHUNK + k, &x, b, start);
                }
            });
    }
}

impl ForceField for CpuForces<'_> {
    fn accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]) {
        let on = self.prepare(pos, vel);
        let t = std::time::Instant::now();
        self.per_bead(on, None, pos, vel, out);
        self.times.springs_ms += t.elapsed().as_secs_f64() * 1e3;
    }

    fn external_accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]) {
        let on = self.prepare(pos, vel);
        let rest = Terms(on.0 & !TermId::Springs.bit());
        self.per_bead(rest, Some(Vec3A::ZERO), pos, vel, out);
    }

    fn masses(&self, out: &mut [f32]) {
        for (m, &mat) in out.iter_mut().zip(self.material) {
            *m = self.coef.mass[mat as usize];
        }
    }

    fn drag_n_s_per_m(&self) -> f32 {
        self.params.drag_n_s_per_m
    }

    fn network(&self) -> Option<super::integrators::Network<'_>> {
        Some(super::integrators::Network {
            table: self.table,
            material: self.material,
            coef: self.coef,
        })
    }
}

/// Cuts over-strained and melted springs on both ends; returns the slots cut (twice the
/// springs).
pub fn cut_springs(
    pos: &[Vec3A],
    material: &[u8],
    table: &mut NeighborTable,
    coef: &Coefficients,
    params: &Params,
    step: u64,
) -> u64 {
    let melt = (step, springs::melt_cut_threshold(params));
    if !params.cutting && melt.1 == 0 {
        return 0;
    }
    let g = table.width * NeighborTable::GROUP;
    let n = pos.len();
    let rest = &table.rest_m;
    table
        .partner
        .par_chunks_mut(g)
        .enumerate()
        .with_min_len(CHUNK / NeighborTable::GROUP)
        .map(|(group, slots)| {
            let mut cuts = 0u64;
            let first = group * NeighborTable::GROUP;
            for i in first..(first + NeighborTable::GROUP).min(n) {
                cuts += springs::cut_row(
                    i,
                    pos,
                    material,
                    slots,
                    &rest[group * g..(group + 1) * g],
                    coef,
                    params.cutting,
                    melt,
                ) as u64;
            }
            cuts
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;

    /// A wrong guess of the cells the beads reach costs a second splat, never a different
    /// histogram: with no guess, the right one, and wrong ones (too small, too large, none
    /// at all), the serial update makes the histogram the plain update makes.
    #[test]
    fn a_guessed_grid_gives_the_histogram_of_the_beads() {
        let size = Vec3A::new(0.2, 0.15, 0.1);
        let pos = grid::scattered_points(Vec3A::ZERO, size, 0.0, 3001, 5);
        let cell_m = 0.01;
        let mut plain = Histogram::default();
        plain.update(&pos, cell_m);
        let right = grid::cell_bounds(&pos, 1.0 / cell_m);
        let guesses = [
            None,
            Some(right),
            Some(([0, 0, 0], [5, 5, 5])),
            Some(([-50, -50, -50], [80, 80, 80])),
            Some(([right.0[0], right.0[1], right.0[2] + 1], right.1)),
            Some((glam::IVec3::MAX.to_array(), glam::IVec3::MIN.to_array())),
        ];
        for guess in guesses {
            let mut h = Histogram::default();
            // Twice, so the second update starts from the first one's buffers.
            for _ in 0..2 {
                h.update_serial(&pos, cell_m, guess);
                assert_eq!(h.grid, plain.grid, "{guess:?}");
                assert_eq!(h.counts, plain.counts, "{guess:?}");
                let bits = |g: &[Vec3A]| -> Vec<[u32; 3]> {
                    g.iter().map(|v| v.to_array().map(f32::to_bits)).collect()
                };
                assert_eq!(bits(&h.gradient), bits(&plain.gradient), "{guess:?}");
            }
        }
        assert!(plain.counts.iter().any(|&c| c > 0));
    }
}
