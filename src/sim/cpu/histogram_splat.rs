//! Stage `histogram_splat`: the paper's 3D histogram of bead positions, by cloud-in-cell.
//! CPU twin of `shaders/histogram_splat.wgsl`.
//!
//! Each axis fraction is rounded to 1/[`SPLAT_AXIS`] and the 8 weights are integer products
//! that add up to exactly [`SPLAT_ONE`], so the histogram is an integer grid that sums to
//! `beads * SPLAT_ONE` and does not depend on the order beads are added in.

use glam::Vec3A;

use crate::sim::grid::{GridSpec, SPLAT_AXIS};

/// The 8 cloud-in-cell weights (corner order of [`GridSpec::corner_offsets`]) of a bead
/// `q` 64ths of a cell past its lower corner ([`GridSpec::locate`]).
#[inline(always)]
pub fn corner_weights(q: glam::UVec3) -> [u32; 8] {
    let (x, y, z) = (
        [SPLAT_AXIS - q.x, q.x],
        [SPLAT_AXIS - q.y, q.y],
        [SPLAT_AXIS - q.z, q.z],
    );
    let (yz00, yz10, yz01, yz11) = (y[0] * z[0], y[1] * z[0], y[0] * z[1], y[1] * z[1]);
    [
        x[0] * yz00,
        x[1] * yz00,
        x[0] * yz10,
        x[1] * yz10,
        x[0] * yz01,
        x[1] * yz01,
        x[0] * yz11,
        x[1] * yz11,
    ]
}

/// Adds every bead to `counts` (which [`super::histogram_clear`] sized and zeroed).
pub fn histogram_splat(grid: &GridSpec, pos: &[Vec3A], counts: &mut [u32]) {
    splat_each(grid, pos, counts, |_, _| {});
}

/// Splats every bead of `pos` into `counts` and tells `located(k, where)` where bead k lies
/// (the lower corner's index and the offsets in cells, or None outside the grid).
#[inline(always)]
fn splat_each(
    grid: &GridSpec,
    pos: &[Vec3A],
    counts: &mut [u32],
    mut located: impl FnMut(usize, Option<(usize, Vec3A)>),
) {
    let offsets = grid.corner_offsets();
    // Neighbours in memory are neighbours in space (Morton order) and add to the same cells,
    // which chains each addition behind the previous one. Taking the beads from four
    // quarters in turn keeps four independent chains in flight; integer sums do not care.
    let quarter = pos.len() / 4;
    for k in 0..quarter {
        for k in [k, k + quarter, k + 2 * quarter, k + 3 * quarter] {
            located(k, splat_one(grid, &offsets, pos[k], counts));
        }
    }
    for (k, &p) in pos.iter().enumerate().skip(4 * quarter) {
        located(k, splat_one(grid, &offsets, p, counts));
    }
}

/// Adds one bead at `p`; returns where it lies. (A function, not a closure: the closure was
/// left as a call per bead, which costs more than the splat.)
#[inline(always)]
fn splat_one(
    grid: &GridSpec,
    offsets: &[usize; 8],
    p: Vec3A,
    counts: &mut [u32],
) -> Option<(usize, Vec3A)> {
    let (base, q, f) = grid.locate(p)?;
    let w = corner_weights(q);
    for c in 0..8 {
        let cell = &mut counts[base + offsets[c]];
        *cell = cell.wrapping_add(w[c]);
    }
    Some((base, f))
}

/// Where [`GridSpec::locate`] put each bead, kept by the fused step's splat so the pressure
/// sampling of the same positions later in the step need not locate them again:
/// `cell[i]` is the lower corner's index ([`Located::OUTSIDE`] for none), `frac[i]` the
/// offsets in cells.
#[derive(Clone, Debug, Default)]
pub struct Located {
    pub cell: Vec<u32>,
    pub frac: Vec<Vec3A>,
}

impl Located {
    pub const OUTSIDE: u32 = u32::MAX;
}

/// [`histogram_splat`] that also records where each bead is (`cell`, `frac` as in
/// [`Located`], one entry per bead of `pos`).
pub fn histogram_splat_located(
    grid: &GridSpec,
    pos: &[Vec3A],
    counts: &mut [u32],
    cell: &mut [u32],
    frac: &mut [Vec3A],
) {
    splat_each(grid, pos, counts, |k, at| match at {
        Some((base, f)) => {
            cell[k] = base as u32;
            frac[k] = f;
        }
        None => cell[k] = Located::OUTSIDE,
    });
}

/// Beads per private grid below which one thread splats alone (merging costs a grid pass).
const BEADS_PER_PRIVATE_GRID: usize = 8_192;

/// The same counts as `histogram_clear` + [`histogram_splat`] (and `located`, see
/// [`Located`]), made by several threads: each
/// splats a contiguous share of the beads into its own grid, then the grids are added cell
/// by cell. `private` keeps the grids between calls so a warm step does not allocate.
pub fn histogram_splat_parallel(
    grid: &GridSpec,
    pos: &[Vec3A],
    counts: &mut Vec<u32>,
    private: &mut Vec<Vec<u32>>,
    located: &mut Located,
) {
    use rayon::prelude::*;
    let cells = grid.cells();
    let shares = (pos.len() / BEADS_PER_PRIVATE_GRID).clamp(1, rayon::current_num_threads());
    counts.clear();
    counts.resize(cells, 0);
    located.cell.resize(pos.len(), Located::OUTSIDE);
    located.frac.resize(pos.len(), Vec3A::ZERO);
    if shares == 1 {
        histogram_splat_located(grid, pos, counts, &mut located.cell, &mut located.frac);
        return;
    }
    private.resize_with(shares, Vec::new);
    let share = pos.len().div_ceil(shares);
    private
        .par_iter_mut()
        .zip(pos.par_chunks(share))
        .zip(located.cell.par_chunks_mut(share))
        .zip(located.frac.par_chunks_mut(share))
        .for_each(|(((target, beads), cell), frac)| {
            target.clear();
            target.resize(cells, 0);
            histogram_splat_located(grid, beads, target, cell, frac);
        });
    let private = &private[..shares];
    counts
        .par_chunks_mut(4096)
        .enumerate()
        .for_each(|(c, out)| {
            for grid in private {
                let part = &grid[c * 4096..c * 4096 + out.len()];
                for (o, &x) in out.iter_mut().zip(part) {
                    *o = o.wrapping_add(x);
                }
            }
        });
}
