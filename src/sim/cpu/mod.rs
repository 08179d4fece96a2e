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

/// What tests and benchmarks may pick of the fused step ([`fused_step`]): its kernel (see
/// [`crate::sim::Simulation::fused_kernel`]), and whether the default kernel reads the
/// packed table on this CPU; the pressure's sample at a point; and the liquid's pair stage
/// on its own ([`liquid_pairs`]), to check its forces and binnings. The kernels themselves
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

use super::grid::{self, GridSpec};
use super::integrators::ForceField;
use super::params::{Coefficients, Params};
use crate::model::NeighborTable;

/// Beads per parallel work item: large enough to amortise scheduling, small enough that two
/// cores share the work evenly.
pub const CHUNK: usize = 1024;

/// The histogram and its gradient, kept between steps so no step allocates once warm.
#[derive(Clone, Debug)]
pub struct Histogram {
    pub grid: GridSpec,
    pub counts: Vec<u32>,
    /// What the beads sample for their pressure: ∇ρ, or the liquid's α ∇ρ + ∇(α ρ) where
    /// `rest_density` > 0 (see [`histogram_gradient::histogram_gradient_liquid`]).
    pub gradient: Vec<Vec3A>,
    /// The state equation's rest density (beads per cell); 0: the paper's ∇ρ. Set by the
    /// caller before an update.
    pub rest_density: f32,
    /// The cells' viscosity-weighted momentum and weight (see
    /// [`histogram_splat::momentum_splat`]), where the liquid viscosity is on.
    pub momentum: Vec<[u32; 4]>,
    /// The cells' mean velocity, m/s, where the liquid viscosity is on (else empty).
    pub flow: Vec<Vec3A>,
    /// The liquid's pair pressure, where a material has it (see [`liquid_pairs`]).
    pub pairs: liquid_pairs::LiquidPairs,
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
            momentum: Vec::new(),
            flow: Vec::new(),
            pairs: liquid_pairs::LiquidPairs::default(),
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
        self.flow.clear();
    }

    /// [`Histogram::update`], then stages momentum_splat and cell_flow: the cells' mean
    /// velocity for the liquid viscosity, with each material's `weight`.
    pub fn update_with_flow(
        &mut self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        material: &[u8],
        weight: &[u32; super::params::MAX_MATERIALS],
        cell_m: f32,
    ) {
        self.update(pos, cell_m);
        self.flow_stage(pos, vel, material, weight);
    }

    /// Stages momentum_splat and cell_flow on the grid the histogram was made on.
    pub fn flow_stage(
        &mut self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        material: &[u8],
        weight: &[u32; super::params::MAX_MATERIALS],
    ) {
        histogram_splat::momentum_splat(&self.grid, pos, vel, material, weight, &mut self.momentum);
        histogram_gradient::cell_flow(&self.momentum, &mut self.flow);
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
    /// can run beside the spring pass, see [`fused_step`]). `guess` is the cells the beads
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
        self.flow.clear();
    }

    /// Sets the grid that covers the cells `(lo, hi)` and clears its counts, for a splat.
    fn cover(&mut self, cell_m: f32, (lo, hi): grid::Cells) {
        self.grid = GridSpec::covering_cells(lo, hi, cell_m, grid::MAX_CELLS);
        histogram_clear(&self.grid, &mut self.counts);
    }
}

/// The whole force on bead `i` divided by its mass. Both the plain and the fused paths call
/// this, so they add the same terms in the same order (the fused path's sixteen-lane bead
/// pass, `bead_lanes`, does these operations lane by lane: keep the two in step).
#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "a stage kernel takes its buffers one by one, like its WGSL twin"
)]
pub fn bead_acceleration(
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    table: &NeighborTable,
    params: &Params,
    coef: &Coefficients,
    histogram: Option<&Histogram>,
) -> Vec3A {
    let f = row_spring_force(i, pos, vel, material, table, coef);
    acceleration_from_spring_force(f, pos[i], vel[i], material[i], params, coef, histogram)
}

/// The spring force on bead `i` over its row of the table.
#[inline(always)]
fn row_spring_force(
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    table: &NeighborTable,
    coef: &Coefficients,
) -> Vec3A {
    let g = table.width * NeighborTable::GROUP;
    let row = (i / NeighborTable::GROUP) * g..(i / NeighborTable::GROUP + 1) * g;
    springs::spring_force(
        i,
        pos,
        vel,
        material,
        &table.partner[row.clone()],
        &table.rest_m[row],
        coef,
    )
}

/// [`bead_acceleration`] with the liquid's pair force `pair` added to the springs' (the
/// fused step's bead pass adds it to the spring pass's force in the same order).
#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "a stage kernel takes its buffers one by one, like its WGSL twin"
)]
pub fn pair_bead_acceleration(
    i: usize,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    table: &NeighborTable,
    params: &Params,
    coef: &Coefficients,
    histogram: Option<&Histogram>,
    pair: Vec3A,
) -> Vec3A {
    let f = row_spring_force(i, pos, vel, material, table, coef) + pair;
    acceleration_from_spring_force(f, pos[i], vel[i], material[i], params, coef, histogram)
}

/// Adds pressure, gravity and drag to the spring force of a bead and divides by its mass.
#[inline(always)]
pub fn acceleration_from_spring_force(
    spring_force: Vec3A,
    x: Vec3A,
    v: Vec3A,
    material: u8,
    params: &Params,
    coef: &Coefficients,
    histogram: Option<&Histogram>,
) -> Vec3A {
    let pressure = histogram.map(|h| {
        let Some((base, _, f)) = h.grid.locate(x) else {
            return Vec3A::ZERO;
        };
        let p = histogram_pressure::pressure_at(&h.grid, &h.gradient, params.pressure_n_m, base, f);
        let mu = coef.viscosity[material as usize];
        if h.flow.is_empty() || mu == 0.0 {
            return p;
        }
        p + histogram_pressure::viscous_at(&h.grid, &h.flow, mu, base, f, v)
    });
    acceleration_with_pressure(spring_force, pressure, v, material, params, coef)
}

/// [`acceleration_from_spring_force`] with the pressure force already sampled (None: no
/// pressure term, which differs from adding zero only in the sign of a zero). The fused
/// step's sixteen-lane bead pass (`bead_lanes`) does these operations lane by lane:
/// keep the two in step.
#[inline(always)]
pub fn acceleration_with_pressure(
    spring_force: Vec3A,
    pressure: Option<Vec3A>,
    v: Vec3A,
    material: u8,
    params: &Params,
    coef: &Coefficients,
) -> Vec3A {
    let m = material as usize;
    let mut f = spring_force;
    if let Some(p) = pressure {
        f += p;
    }
    f += params.gravity_m_s2 * coef.mass[m];
    f -= v * params.drag_n_s_per_m;
    f * coef.inv_mass[m]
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

/// The spring-bead model on the CPU, as an integrator sees it.
pub struct CpuForces<'a> {
    pub histogram: &'a mut Histogram,
    pub times: &'a mut StageTimes,
    pub table: &'a NeighborTable,
    pub material: &'a [u8],
    pub params: &'a Params,
    pub coef: &'a Coefficients,
}

impl CpuForces<'_> {
    /// The histogram of the beads at `pos` (with their velocities `vel` where the liquid
    /// viscosity is on), as the parameters ask for it.
    fn update_histogram(&mut self, pos: &[Vec3A], vel: &[Vec3A]) {
        let t = std::time::Instant::now();
        self.histogram.rest_density = self.params.rest_density;
        if self.params.has_viscosity() {
            self.histogram.update_with_flow(
                pos,
                vel,
                self.material,
                &self.coef.viscosity_weight,
                self.params.cell_m,
            );
        } else {
            self.histogram.update(pos, self.params.cell_m);
        }
        self.times.histogram_ms += t.elapsed().as_secs_f64() * 1e3;
    }
}

impl CpuForces<'_> {
    /// The liquid's pair forces at `pos` where a material has them (stage liquid_pairs).
    fn update_pairs(&mut self, pos: &[Vec3A]) -> bool {
        if !self.params.has_liquid_pairs() {
            return false;
        }
        let t = std::time::Instant::now();
        let c = liquid_pairs::PairConstants::new(self.params);
        self.histogram.pairs.update(pos, self.material, &c);
        self.times.histogram_ms += t.elapsed().as_secs_f64() * 1e3;
        true
    }
}

impl ForceField for CpuForces<'_> {
    fn accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]) {
        // A scene without pressure pays nothing for the histogram.
        let pressure = self.params.pressure_n_m > 0.0;
        if pressure {
            self.update_histogram(pos, vel);
        }
        let pairs = self.update_pairs(pos);
        let t = std::time::Instant::now();
        let histogram = pressure.then_some(&*self.histogram);
        let pairs = pairs.then_some(&self.histogram.pairs.force[..]);
        let (material, table, params, coef) = (self.material, self.table, self.params, self.coef);
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, a) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *a = match pairs {
                        Some(pair) => pair_bead_acceleration(
                            i, pos, vel, material, table, params, coef, histogram, pair[i],
                        ),
                        None => {
                            bead_acceleration(i, pos, vel, material, table, params, coef, histogram)
                        }
                    };
                }
            });
        self.times.springs_ms += t.elapsed().as_secs_f64() * 1e3;
    }

    fn external_accelerations(&mut self, pos: &[Vec3A], vel: &[Vec3A], out: &mut [Vec3A]) {
        let pressure = self.params.pressure_n_m > 0.0;
        if pressure {
            self.update_histogram(pos, vel);
        }
        let pairs = self.update_pairs(pos);
        let histogram = pressure.then_some(&*self.histogram);
        let pairs = pairs.then_some(&self.histogram.pairs.force[..]);
        let (material, params, coef) = (self.material, self.params, self.coef);
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, a) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *a = acceleration_from_spring_force(
                        pairs.map_or(Vec3A::ZERO, |p| p[i]),
                        pos[i],
                        vel[i],
                        material[i],
                        params,
                        coef,
                        histogram,
                    );
                }
            });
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
