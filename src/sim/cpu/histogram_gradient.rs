//! Stage `histogram_gradient`: central differences of the histogram, in beads per cell per m.
//! CPU twin of `shaders/histogram_gradient.wgsl`.

use glam::Vec3A;
use rayon::prelude::*;

use crate::model::grid::{GridSpec, SPLAT_ONE};

/// Writes ∇ρ at every interior cell centre (the border layer stays zero: no bead samples it,
/// see [`GridSpec::locate`]).
pub fn histogram_gradient(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>) {
    // Small grids are faster on one thread than split (the bunny's 20k beads make 16.6k
    // cells, which two threads already share with gain).
    gradient_into(grid, counts, gradient, grid.cells() >= 1 << 13);
}

/// [`histogram_gradient`] on the calling thread alone (for work that runs beside other
/// work).
pub fn histogram_gradient_serial(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>) {
    gradient_into(grid, counts, gradient, false);
}

fn gradient_into(grid: &GridSpec, counts: &[u32], gradient: &mut Vec<Vec3A>, parallel: bool) {
    // Every cell is written below (the border layer with zero), so the old values need no
    // clearing: at 1M beads, zeroing the 9 MB first cost as much as the differences.
    gradient.resize(grid.cells(), Vec3A::ZERO);
    let [nx, ny, nz] = grid.dims.map(|d| d as usize);
    let [_, sy, sz] = grid.strides();
    if nx < 3 || ny < 3 || nz < 3 {
        gradient.fill(Vec3A::ZERO);
        return;
    }
    // Integer differences first, so the result is exact before the one scaling.
    let scale = 1.0 / (SPLAT_ONE as f32 * 2.0 * grid.cell_m);
    let grid_counts = Counts {
        counts,
        sy,
        sz,
        scale,
    };
    let slab = |z: usize, out: &mut [Vec3A]| {
        if z == 0 || z == nz - 1 {
            out.fill(Vec3A::ZERO);
            return;
        }
        out[..sy].fill(Vec3A::ZERO);
        out[(ny - 1) * sy..].fill(Vec3A::ZERO);
        for y in 1..ny - 1 {
            let row = z * sz + y * sy;
            let out = &mut out[y * sy..(y + 1) * sy];
            out[0] = Vec3A::ZERO;
            out[nx - 1] = Vec3A::ZERO;
            #[cfg(target_arch = "x86_64")]
            let first = lanes16::row(&grid_counts, row, out);
            #[cfg(not(target_arch = "x86_64"))]
            let first = 1;
            for (x, o) in out.iter_mut().enumerate().take(nx - 1).skip(first) {
                *o = grid_counts.cell(row + x);
            }
        }
    };
    if !parallel {
        for (z, out) in gradient.chunks_mut(sz).enumerate() {
            slab(z, out);
        }
    } else {
        gradient
            .par_chunks_mut(sz)
            .enumerate()
            .for_each(|(z, out)| slab(z, out));
    }
}

/// The liquid state equation's terms at a cell of `count`: α = ½ (ρ - ρ₀) / (ρ + ρ₀) and
/// β = α ρ, with ρ in beads per cell and ρ₀ = `rest` > 0. Keep in sync with
/// `state_terms` in `shaders/histogram_gradient.wgsl`.
#[inline(always)]
pub fn state_terms(count: u32, rest: f32) -> (f32, f32) {
    let rho = count as f32 * (1.0 / SPLAT_ONE as f32);
    let alpha = 0.5 * (rho - rest) / (rho + rest);
    (alpha, alpha * rho)
}

/// [`histogram_gradient`] for the liquid's state equation (rest density `rest` > 0): at
/// every interior cell, α ∇ρ + ∇β by central differences ([`state_terms`]). A bead samples
/// it with its splat weights and takes -k_p times it, as it takes the plain gradient; the
/// force density is then -∇P with P = k_p α ρ² = k_p ρ² (ρ - ρ₀) / (2 (ρ + ρ₀)), negative
/// (cohesive) below ρ₀. With α at every cell and the same weights for splat and sample,
/// the forces sum to zero for any α (Σ ρα Dρ + Σ ρ D(αρ) = 0 for an antisymmetric D), and a
/// lone bead feels none of its own deposit. (α = ½ everywhere gives the plain ∇ρ back.)
pub fn histogram_gradient_liquid(
    grid: &GridSpec,
    counts: &[u32],
    rest: f32,
    gradient: &mut Vec<Vec3A>,
    terms: &mut Vec<[f32; 2]>,
    parallel: bool,
) {
    gradient.resize(grid.cells(), Vec3A::ZERO);
    let [nx, ny, nz] = grid.dims.map(|d| d as usize);
    let [_, sy, sz] = grid.strides();
    gradient.fill(Vec3A::ZERO);
    if nx < 3 || ny < 3 || nz < 3 {
        return;
    }
    // Every cell's α and β once (each cell's differences read six neighbours').
    terms.clear();
    terms.resize(counts.len(), [0.0; 2]);
    let state = |(t, &c): (&mut [f32; 2], &u32)| {
        let (alpha, beta) = state_terms(c, rest);
        *t = [alpha, beta];
    };
    if parallel {
        terms.par_iter_mut().zip(counts).for_each(state);
    } else {
        terms.iter_mut().zip(counts).for_each(state);
    }
    let terms = &terms[..];
    let scale = 1.0 / (SPLAT_ONE as f32 * 2.0 * grid.cell_m);
    let half_inv_cell = 1.0 / (2.0 * grid.cell_m);
    let cell = |i: usize| {
        let d = |a: usize, b: usize| counts[a] as i64 - counts[b] as i64;
        let beta = |a: usize| terms[a][1];
        let dn = Vec3A::new(
            d(i + 1, i - 1) as f32,
            d(i + sy, i - sy) as f32,
            d(i + sz, i - sz) as f32,
        ) * scale;
        let db = Vec3A::new(
            beta(i + 1) - beta(i - 1),
            beta(i + sy) - beta(i - sy),
            beta(i + sz) - beta(i - sz),
        ) * half_inv_cell;
        dn * terms[i][0] + db
    };
    let slab = |z: usize, out: &mut [Vec3A]| {
        if z == 0 || z == nz - 1 {
            return;
        }
        for y in 1..ny - 1 {
            for x in 1..nx - 1 {
                out[y * sy + x] = cell(z * sz + y * sy + x);
            }
        }
    };
    if parallel {
        gradient
            .par_chunks_mut(sz)
            .enumerate()
            .for_each(|(z, out)| slab(z, out));
    } else {
        for (z, out) in gradient.chunks_mut(sz).enumerate() {
            slab(z, out);
        }
    }
}

/// Stage `cell_flow` (the liquid viscosity's): each cell's mean velocity, the
/// viscosity-weighted momentum over the weight that [`super::histogram_splat::momentum_splat`]
/// added there (zero where nothing was added). Keep in sync with `cell_flow` in
/// `shaders/histogram_gradient.wgsl`.
pub fn cell_flow(momentum: &[[u32; 4]], flow: &mut Vec<Vec3A>) {
    use super::histogram_splat::MOMENTUM_SCALE;
    flow.clear();
    flow.extend(momentum.iter().map(|m| {
        if m[3] == 0 {
            return Vec3A::ZERO;
        }
        // The three divisions in one vector division (each lane's is the scalar's).
        let w = m[3] as f32;
        Vec3A::new(m[0] as i32 as f32, m[1] as i32 as f32, m[2] as i32 as f32) / Vec3A::splat(w)
            * (1.0 / MOMENTUM_SCALE)
    }));
}

/// The counts with their strides and the scale of their differences.
struct Counts<'a> {
    counts: &'a [u32],
    sy: usize,
    sz: usize,
    scale: f32,
}

impl Counts<'_> {
    /// The gradient at interior cell `i`.
    #[inline(always)]
    fn cell(&self, i: usize) -> Vec3A {
        let Counts { counts, sy, sz, .. } = *self;
        let d = |a: usize, b: usize| counts[a] as i64 - counts[b] as i64;
        Vec3A::new(
            d(i + 1, i - 1) as f32,
            d(i + sy, i - sy) as f32,
            d(i + sz, i - sz) as f32,
        ) * self.scale
    }
}

/// Sixteen cells of a row at a time in AVX-512 lanes, with i32 differences: exact, and equal
/// to [`Counts::cell`]'s i64 ones, while the counts are below 2^31 (a block with a larger count is
/// left to [`Counts::cell`]).
#[cfg(target_arch = "x86_64")]
mod lanes16 {
    use std::arch::x86_64::*;

    use glam::Vec3A;

    use super::Counts;
    use crate::sim::cpu::avx512;

    /// Writes `out[x]` for the interior row starting at cell `row` (its `sy` cells in
    /// `out`), from x = 1 while sixteen cells fit; returns the first x not written.
    pub fn row(counts: &Counts, row: usize, out: &mut [Vec3A]) -> usize {
        if !avx512::available() {
            return 1;
        }
        #[expect(
            unsafe_code,
            reason = "a target-feature function; AVX-512 was checked just above"
        )]
        // SAFETY: the CPU has AVX-512F (checked above).
        unsafe {
            row_avx512(counts, row, out)
        }
    }

    #[target_feature(enable = "avx512f")]
    fn row_avx512(counts: &Counts, row: usize, out: &mut [Vec3A]) -> usize {
        let Counts {
            counts,
            sy,
            sz,
            scale,
        } = *counts;
        // `out` is the row's `sy` cells.
        let nx = sy;
        let load = |at: usize| avx512::load_u32(counts[at..at + 16].try_into().expect("sixteen"));
        let scale = _mm512_set1_ps(scale);
        let mut x = 1;
        while x + 16 < nx {
            let i = row + x;
            let (xp, xm, yp, ym, zp, zm) = (
                load(i + 1),
                load(i - 1),
                load(i + sy),
                load(i - sy),
                load(i + sz),
                load(i - sz),
            );
            let any = _mm512_or_si512(
                _mm512_or_si512(_mm512_or_si512(xp, xm), _mm512_or_si512(yp, ym)),
                _mm512_or_si512(zp, zm),
            );
            if _mm512_cmplt_epi32_mask(any, _mm512_setzero_si512()) != 0 {
                // A count of 2^31 or more: its i32 difference could overflow.
                return x;
            }
            let d = |a: __m512i, b: __m512i| {
                _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(a, b)), scale)
            };
            avx512::untranspose16(&[d(xp, xm), d(yp, ym), d(zp, zm)], &mut out[x..x + 16]);
            x += 16;
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;
    use rand::{Rng, SeedableRng};

    use super::gradient_into;
    use crate::model::grid::GridSpec;

    #[test]
    fn every_cell_is_the_differences_or_zero_on_the_border_whatever_was_there() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Rows long and short against the sixteen lanes.
        for dims in [
            [37u32, 5, 4],
            [3, 3, 3],
            [18, 4, 6],
            [40, 3, 3],
            [37, 5, 4],
            [2, 9, 9],
        ] {
            let grid = GridSpec::covering_cells([0; 3], [0; 3], 0.01, 1 << 20);
            let grid = GridSpec { dims, ..grid };
            let mut counts: Vec<u32> = (0..grid.cells())
                .map(|_| rng.random_range(0..1u32 << 20))
                .collect();
            // A count past i32 in one block: that block takes the i64 path.
            if counts.len() > 100 {
                counts[60] = u32::MAX - 5;
            }
            for parallel in [false, true] {
                // NaN in every cell: the whole buffer serially, a shorter one (which grows)
                // in parallel.
                let left = if parallel {
                    grid.cells() / 2
                } else {
                    grid.cells()
                };
                let mut gradient = vec![Vec3A::splat(f32::NAN); left];
                gradient_into(&grid, &counts, &mut gradient, parallel);
                let [nx, ny, nz] = dims.map(|d| d as usize);
                let [_, sy, sz] = grid.strides();
                let scale = 1.0 / (crate::model::grid::SPLAT_ONE as f32 * 2.0 * grid.cell_m);
                assert_eq!(gradient.len(), grid.cells());
                for z in 0..nz {
                    for y in 0..ny {
                        for x in 0..nx {
                            let i = z * sz + y * sy + x;
                            let border = [x, y, z]
                                .iter()
                                .zip([nx, ny, nz])
                                .any(|(&c, n)| c == 0 || c + 1 == n);
                            let want = if border || nx < 3 || ny < 3 || nz < 3 {
                                Vec3A::ZERO
                            } else {
                                super::Counts {
                                    counts: &counts,
                                    sy,
                                    sz,
                                    scale,
                                }
                                .cell(i)
                            };
                            assert_eq!(
                                gradient[i].to_array().map(f32::to_bits),
                                want.to_array().map(f32::to_bits),
                                "{dims:?} cell {x},{y},{z}"
                            );
                        }
                    }
                }
            }
        }
    }
}
