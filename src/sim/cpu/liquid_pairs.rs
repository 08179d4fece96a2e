//! Stage liquid_pairs: the liquid's pressure between pairs of beads (Clavet, Beaudoin and
//! Poulin 2005, "double density relaxation", in force form), the twin of
//! `shaders/liquid_pairs.wgsl`.
//!
//! Each bead's two densities are kernel sums over its neighbours j within h (the histogram's
//! cell): ρ_i = Σ (1 - r/h)², ρⁿ_i = Σ (1 - r/h)³. Its pressure P_i = k (ρ_i - ρ₀) and
//! near-pressure Pⁿ_i = kⁿ ρⁿ_i come from its own material. A pair pushes apart along
//! their line with F = ½ (P_i + P_j) q + ½ (Pⁿ_i + Pⁿ_j) q², q = 1 - r/h: cohesive where the
//! beads are below their rest density, repulsive above it and always repulsive at short
//! range, so a liquid keeps its volume and cannot collapse below the histogram's cell (which
//! the cell pressure cannot see). Each pair's force on j is exactly minus its force on i, so
//! the forces sum to zero (to the rounding of the sums) and a lone bead feels none.
//!
//! The beads are binned by a spatial hash of their cell, counting-sorted in bead order, so
//! every bead visits its neighbours in the same order on every run and on the GPU. Where the
//! beads' cells fit a small box, the density and force passes run in lanes (sixteen beads
//! at once with AVX-512, eight with AVX2: [`super::pair_lanes`]), which visit and sum every
//! bead's neighbours in that same order; every bead's densities and force are its own, so
//! the passes split into fixed chunks over any number of threads and give the same bytes.

use glam::{IVec3, Vec3A};
use rayon::prelude::*;

use super::lanes::{self, Packed16, Simd, Visit};
use super::{CHUNK, pair_lanes};
use crate::model::{MAX_MATERIALS, Params};

/// The hash of a cell (the same in the shader): a table index of `mask + 1` buckets.
#[inline]
pub fn cell_hash(c: IVec3, mask: u32) -> u32 {
    let x = (c.x as u32).wrapping_mul(0x8da6_b343);
    let y = (c.y as u32).wrapping_mul(0xd816_3841);
    let z = (c.z as u32).wrapping_mul(0xcb1a_b31f);
    (x ^ y ^ z) & mask
}

/// The cell of a point, for cells of edge `h` (`inv_h` = 1/h).
#[inline]
pub fn cell_of(p: Vec3A, inv_h: f32) -> IVec3 {
    crate::model::grid::floor_i32(p * inv_h)
}

/// Each material's pair constants, from [`Params`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairConstants {
    /// k, N.
    pub pressure: [f32; MAX_MATERIALS],
    /// kⁿ, N.
    pub near: [f32; MAX_MATERIALS],
    /// ρ₀ (a kernel sum).
    pub rest: [f32; MAX_MATERIALS],
    /// The kernel's reach h, m.
    pub h: f32,
}

impl PairConstants {
    pub fn new(p: &Params) -> Self {
        Self {
            pressure: p.materials.map(|m| m.liquid_pressure_n),
            near: p.materials.map(|m| m.liquid_near_pressure_n),
            rest: p.materials.map(|m| m.liquid_rest_density),
            h: p.cell_m,
        }
    }
}

/// The binned beads and each bead's densities and pair force, kept between steps.
#[derive(Clone, Debug, Default)]
pub struct LiquidPairs {
    /// The hash table's buckets: entries `start[b]..start[b + 1]` of `sorted`.
    pub start: Vec<u32>,
    /// The beads in bucket order: position, and the bead's index in the fourth lane.
    sorted: Vec<glam::Vec4>,
    /// The cell of each entry of `sorted`.
    sorted_cell: Vec<IVec3>,
    /// Each bead's cell.
    pub cell: Vec<IVec3>,
    /// ρ, ρⁿ per bead.
    pub density: Vec<[f32; 2]>,
    /// The pair force on each bead, N.
    pub force: Vec<Vec3A>,
    pub mask: u32,
    /// Where the beads' cells fit a box of at most [`DENSE_CELLS_PER_BEAD`] cells a bead:
    /// its first cell (less one) and its cells per axis (two more than the beads reach),
    /// and the buckets are its cells in x-fastest order; else the buckets are the hash's.
    dense: Option<(IVec3, [i32; 3])>,
    /// Each chunk's beads' neighbours, as the density pass found them (in its order), so
    /// the force pass does not search again.
    lists: Vec<NeighbourList>,
    /// The counting sort's scratch: each bead's bucket, each bucket's next free entry.
    keys: Vec<u32>,
    next: Vec<u32>,
    /// The lanes' copy of the binning ([`pair_lanes`]): x, y, z of the entries (padded,
    /// where the box is dense), and each entry's bead and each bead's entry.
    xyz: [Vec<f32>; 3],
    cell_x: Vec<f32>,
    bead: Vec<u32>,
    slot: Vec<u32>,
    /// The lanes' results per entry: densities, pressure and near-pressure (padded), force.
    sorted_density: Vec<[f32; 2]>,
    pn: [Vec<f32>; 2],
    sorted_force: Vec<Vec3A>,
    /// The lanes' buffers, one per chunk of entries.
    scratch: Vec<pair_lanes::Scratch>,
    /// The last passes left the forces in entry order only ([`LiquidPairs::binned_passes`]):
    /// `force` and `density` are stale.
    in_entries: bool,
}

/// The pair forces as the fused step's bead pass reads them: by bead, or by entry with each
/// bead's entry.
#[derive(Clone, Copy)]
pub(crate) enum PairForces<'a> {
    Beads(&'a [Vec3A]),
    Entries {
        force: &'a [Vec3A],
        entry: &'a [u32],
    },
}

impl PairForces<'_> {
    /// The pair force on bead `i`.
    #[inline(always)]
    pub(crate) fn at(self, i: usize) -> Vec3A {
        match self {
            PairForces::Beads(f) => f[i],
            PairForces::Entries { force, entry } => force[entry[i] as usize],
        }
    }
}

/// How the pair stage takes its density and force passes. Every kernel gives the same
/// densities and forces, bit for bit (tested in this file); the lanes take the binning's
/// dense box only, and beads below 2^24 - 16 (else the scalar passes run).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairKernel {
    /// Sixteen beads in AVX-512 lanes.
    Avx512x16,
    /// Sixteen beads in two halves of AVX2 lanes.
    Avx2x16,
    /// Eight beads in AVX2 lanes: on an AVX2 CPU, faster than sixteen in two halves
    /// (a group of eight beads has fewer candidates, and its kernel fits the sixteen
    /// registers), and than the scalar passes (see doc/decisions.md).
    Avx2x8,
    /// The sixteen-lane kernel in portable lanes (every CPU; slow, for tests).
    Portable16,
    /// One neighbour at a time, in bead order.
    Scalar,
}

impl PairKernel {
    pub const ALL: [PairKernel; 5] = [
        PairKernel::Avx512x16,
        PairKernel::Avx2x16,
        PairKernel::Avx2x8,
        PairKernel::Portable16,
        PairKernel::Scalar,
    ];

    fn width(self) -> Option<lanes::Width> {
        match self {
            PairKernel::Avx512x16 => Some(lanes::Width::Avx512),
            PairKernel::Avx2x16 => Some(lanes::Width::Avx2x2),
            PairKernel::Avx2x8 => Some(lanes::Width::Avx2),
            PairKernel::Portable16 => Some(lanes::Width::Portable16),
            PairKernel::Scalar => None,
        }
    }

    /// Whether this CPU runs the kernel.
    pub fn runs(self) -> bool {
        self.width().is_none_or(lanes::runs)
    }

    /// The kernel the stage takes on this CPU.
    pub fn best() -> Self {
        if PairKernel::Avx512x16.runs() {
            PairKernel::Avx512x16
        } else if PairKernel::Avx2x8.runs() {
            PairKernel::Avx2x8
        } else {
            PairKernel::Scalar
        }
    }
}

/// The most beads the lanes take (entries are exact in their f32 lanes).
const LANE_BEADS: usize = (1 << 24) - pair_lanes::PAD;
/// The farthest cell from the origin the lanes take, per axis.
const LANE_CELLS: i32 = 1 << 23;

/// The neighbours of a chunk of beads: bead k's are `index[start[k]..start[k + 1]]`.
#[derive(Clone, Debug, Default)]
struct NeighbourList {
    start: Vec<u32>,
    index: Vec<u32>,
}

/// The largest box of cells (per bead) that the CPU bins into directly: three x-neighbour
/// cells are then one run of the sorted beads. The visiting order, and so every sum, is the
/// hash table's (which the GPU uses), only found faster.
pub const DENSE_CELLS_PER_BEAD: i64 = 8;

/// The hash table's size for `n` beads: the power of two at or above 2n (at least 64).
pub fn table_mask(n: usize) -> u32 {
    ((2 * n).max(64).next_power_of_two() - 1) as u32
}

impl LiquidPairs {
    /// Bins the beads at `pos`, then makes their densities and pair forces.
    pub fn update(&mut self, pos: &[Vec3A], material: &[u8], c: &PairConstants) {
        self.update_with(pos, material, c, PairKernel::best());
    }

    /// [`LiquidPairs::update`] with the density and force passes of `kernel` (one this CPU
    /// does not run gives way to the scalar passes).
    pub fn update_with(
        &mut self,
        pos: &[Vec3A],
        material: &[u8],
        c: &PairConstants,
        kernel: PairKernel,
    ) {
        self.bin(pos, c.h);
        self.passes(pos, material, c, kernel);
    }

    /// [`LiquidPairs::update`] in two halves, for the fused step: the binning, on the calling
    /// thread alone (beside the spring pass), then the density and force passes.
    pub(crate) fn bin_serial(&mut self, pos: &[Vec3A], h: f32) {
        self.bin_on(pos, h, true);
    }

    /// The second half of [`LiquidPairs::update`], after [`LiquidPairs::bin_serial`] of the
    /// same beads.
    /// It leaves the forces in entry order where the lanes ran (see
    /// [`LiquidPairs::forces_now`]); `force` and `density` are then stale.
    pub(crate) fn binned_passes(&mut self, pos: &[Vec3A], material: &[u8], c: &PairConstants) {
        self.passes_on(pos, material, c, PairKernel::best(), false);
    }

    /// The forces of the last passes, as they lie.
    pub(crate) fn forces_now(&self) -> PairForces<'_> {
        if self.in_entries {
            PairForces::Entries {
                force: &self.sorted_force,
                entry: &self.slot,
            }
        } else {
            PairForces::Beads(&self.force)
        }
    }

    /// The density and force passes over binned beads.
    fn passes(&mut self, pos: &[Vec3A], material: &[u8], c: &PairConstants, kernel: PairKernel) {
        self.passes_on(pos, material, c, kernel, true);
    }

    /// [`LiquidPairs::passes`], with the lanes' results put in bead order where `by_bead`.
    fn passes_on(
        &mut self,
        pos: &[Vec3A],
        material: &[u8],
        c: &PairConstants,
        kernel: PairKernel,
        by_bead: bool,
    ) {
        self.in_entries = false;
        // The lanes hold entries and cells in floats: exact below 2^24.
        let exact = |(lo, dims): (IVec3, [i32; 3])| {
            let far = lo.abs().max(lo + IVec3::from_array(dims)).max_element();
            far < LANE_CELLS
        };
        let width = kernel
            .width()
            .filter(|_| kernel.runs() && self.dense.is_some_and(exact) && pos.len() <= LANE_BEADS);
        let done = width.and_then(|w| {
            lanes::visit(
                w,
                LanePasses {
                    pairs: self,
                    material,
                    c,
                    by_bead,
                },
            )
        });
        if done.is_none_or(|done| !done) {
            self.densities(pos, c.h);
            self.forces(pos, material, c);
        }
    }

    /// The counting sort of the beads by their cells (their box's, or their hash's), in
    /// bead order.
    fn bin(&mut self, pos: &[Vec3A], h: f32) {
        self.bin_on(pos, h, false);
    }

    /// [`LiquidPairs::bin`], on the calling thread alone where `serial` (for work that runs
    /// beside other work).
    fn bin_on(&mut self, pos: &[Vec3A], h: f32, serial: bool) {
        let n = pos.len();
        let inv_h = 1.0 / h;
        self.mask = table_mask(n);
        self.cell.clear();
        let (mut lo, mut hi) = (IVec3::MAX, IVec3::MIN);
        if serial {
            // The cells and their box in one pass.
            self.cell.extend(pos.iter().map(|&p| {
                let c = cell_of(p, inv_h);
                (lo, hi) = (lo.min(c), hi.max(c));
                c
            }));
        } else {
            self.cell
                .par_extend(pos.par_iter().map(|&p| cell_of(p, inv_h)));
            (lo, hi) = self
                .cell
                .iter()
                .fold((lo, hi), |(lo, hi), c| (lo.min(*c), hi.max(*c)));
        }
        // Cells per axis with a cell to spare on each side (non-finite positions make a box
        // too large to count, and so the hash).
        let span =
            (hi.as_i64vec3() - lo.as_i64vec3() + glam::I64Vec3::splat(3)).max(glam::I64Vec3::ONE);
        let cells = span
            .x
            .checked_mul(span.y)
            .and_then(|c| c.checked_mul(span.z));
        self.dense = cells
            .is_some_and(|c| n > 0 && c <= DENSE_CELLS_PER_BEAD * n as i64 + 64)
            .then(|| (lo.wrapping_sub(IVec3::ONE), span.as_ivec3().to_array()));
        self.counting_sort(pos);
    }

    /// Sorts the beads into their buckets, in bead order.
    fn counting_sort(&mut self, pos: &[Vec3A]) {
        let buckets = match self.dense {
            Some((_, d)) => (d[0] * d[1] * d[2]) as usize,
            None => self.mask as usize + 1,
        };
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        for c in &self.cell {
            let b = self.bucket(*c);
            keys.push(b as u32);
            self.start[b + 1] += 1;
        }
        for b in 0..buckets {
            self.start[b + 1] += self.start[b];
        }
        let n = pos.len();
        let mut next = std::mem::take(&mut self.next);
        next.clear();
        next.extend_from_slice(&self.start[..buckets]);
        // Each bead's entry first, then every sorted array in entry order: written one after
        // another, each bead read once, rather than seven arrays written at scattered places.
        self.bead.resize(n, 0);
        self.slot.resize(n, 0);
        for (i, &b) in keys.iter().enumerate() {
            let k = next[b as usize] as usize;
            self.bead[k] = i as u32;
            self.slot[i] = k as u32;
            next[b as usize] += 1;
        }
        let (bead, cell) = (&self.bead[..n], &self.cell);
        self.sorted.clear();
        self.sorted.extend(
            bead.iter()
                .map(|&i| pos[i as usize].extend(f32::from_bits(i))),
        );
        self.sorted_cell.clear();
        self.sorted_cell
            .extend(bead.iter().map(|&i| cell[i as usize]));
        if self.dense.is_some() {
            for (ax, v) in self.xyz.iter_mut().enumerate() {
                v.clear();
                v.extend(self.sorted.iter().map(|p| p[ax]));
                v.resize(n + pair_lanes::PAD, 0.0);
            }
            self.cell_x.clear();
            self.cell_x
                .extend(self.sorted_cell.iter().map(|c| c.x as f32));
            self.cell_x.resize(n + pair_lanes::PAD, 0.0);
        }
        self.keys = keys;
        self.next = next;
    }

    /// The bucket of cell `c`.
    #[inline(always)]
    fn bucket(&self, c: IVec3) -> usize {
        match self.dense {
            Some((lo, d)) => {
                let u = c.wrapping_sub(lo);
                (u.x + d[0] * (u.y + d[1] * u.z)) as usize
            }
            None => cell_hash(c, self.mask) as usize,
        }
    }

    /// Calls `each(j, r)` for every other bead j within h of bead i (r = x_i - x_j, |r| < h),
    /// cells in z, y, x order and beads in index order.
    #[inline(always)]
    fn neighbours(&self, i: usize, pos: &[Vec3A], h: f32, mut each: impl FnMut(usize, Vec3A)) {
        let (ci, xi) = (self.cell[i], pos[i]);
        let mut visit = |e: &glam::Vec4| {
            let j = e.w.to_bits() as usize;
            let r = xi - Vec3A::from(e.truncate());
            if j != i && r.dot(r) < h * h {
                each(j, r);
            }
        };
        for dz in -1..=1 {
            for dy in -1..=1 {
                if self.dense.is_some() {
                    // The three cells along x are one run of the sorted beads.
                    let b = self.bucket(ci.wrapping_add(IVec3::new(-1, dy, dz)));
                    let (lo, hi) = (self.start[b] as usize, self.start[b + 3] as usize);
                    self.sorted[lo..hi].iter().for_each(&mut visit);
                    continue;
                }
                for dx in -1..=1 {
                    let c = ci.wrapping_add(IVec3::new(dx, dy, dz));
                    let b = cell_hash(c, self.mask) as usize;
                    let (lo, hi) = (self.start[b] as usize, self.start[b + 1] as usize);
                    for (e, ce) in self.sorted[lo..hi].iter().zip(&self.sorted_cell[lo..hi]) {
                        if *ce == c {
                            visit(e);
                        }
                    }
                }
            }
        }
    }

    fn densities(&mut self, pos: &[Vec3A], h: f32) {
        let inv_h = 1.0 / h;
        let mut density = std::mem::take(&mut self.density);
        density.resize(pos.len(), [0.0; 2]);
        let mut lists = std::mem::take(&mut self.lists);
        lists.resize_with(pos.len().div_ceil(CHUNK), NeighbourList::default);
        density
            .par_chunks_mut(CHUNK)
            .zip(lists.par_iter_mut())
            .enumerate()
            .for_each(|(k, (chunk, list))| {
                list.start.clear();
                list.index.clear();
                for (o, d) in chunk.iter_mut().enumerate() {
                    let (mut rho, mut near) = (0.0f32, 0.0f32);
                    list.start.push(list.index.len() as u32);
                    self.neighbours(k * CHUNK + o, pos, h, |j, r| {
                        let q = 1.0 - r.dot(r).sqrt() * inv_h;
                        let q2 = q * q;
                        rho += q2;
                        near += q2 * q;
                        list.index.push(j as u32);
                    });
                    *d = [rho, near];
                }
                list.start.push(list.index.len() as u32);
            });
        self.density = density;
        self.lists = lists;
    }

    /// The pair forces, over the neighbours the density pass found (in its order).
    fn forces(&mut self, pos: &[Vec3A], material: &[u8], c: &PairConstants) {
        let pressure = |i: usize| {
            let m = material[i] as usize;
            let [rho, near] = self.density[i];
            (c.pressure[m] * (rho - c.rest[m]), c.near[m] * near)
        };
        let inv_h = 1.0 / c.h;
        let mut force = std::mem::take(&mut self.force);
        force.resize(pos.len(), Vec3A::ZERO);
        force
            .par_chunks_mut(CHUNK)
            .zip(self.lists.par_iter())
            .enumerate()
            .for_each(|(k, (chunk, list))| {
                for (o, f) in chunk.iter_mut().enumerate() {
                    let i = k * CHUNK + o;
                    let (pi, ni) = pressure(i);
                    let mut sum = Vec3A::ZERO;
                    let nbrs = &list.index[list.start[o] as usize..list.start[o + 1] as usize];
                    for &j in nbrs {
                        let j = j as usize;
                        let r = pos[i] - pos[j];
                        let len = r.dot(r).sqrt();
                        if len > 0.0 {
                            let (pj, nj) = pressure(j);
                            // One division a pair: q takes r·(1/h) and the push 1/r, in
                            // these steps in the lanes and the shader too.
                            let inv_len = 1.0 / len;
                            let q = 1.0 - len * inv_h;
                            let push = 0.5 * (pi + pj) * q + 0.5 * (ni + nj) * (q * q);
                            sum += r * (push * inv_len);
                        }
                    }
                    *f = sum;
                }
            });
        self.force = force;
    }

    /// The largest kernel sum Σ_j (1 - r/h) of any bead at `pos` (0 for none): the
    /// stability bound's measure of how many neighbours push at once.
    pub fn most_neighbours(pos: &[Vec3A], h: f32) -> f32 {
        let mut s = Self::default();
        s.bin(pos, h);
        (0..pos.len())
            .into_par_iter()
            .map(|i| {
                let mut sum = 0.0f32;
                s.neighbours(i, pos, h, |_, r| sum += 1.0 - r.dot(r).sqrt() / h);
                sum
            })
            .reduce(|| 0.0, f32::max)
    }

    /// The density and force passes in `N` lanes ([`pair_lanes`]), over the dense box's
    /// entries in chunks, then the results in bead order.
    fn lane_passes<const N: usize, S: Simd<N>>(
        &mut self,
        s: S,
        material: &[u8],
        c: &PairConstants,
        by_bead: bool,
    ) {
        let n = self.sorted.len();
        let (lo, dims) = self.dense.expect("the lanes take the dense box");
        self.sorted_density.resize(n, [0.0; 2]);
        for v in &mut self.pn {
            v.resize(n + pair_lanes::PAD, 0.0);
        }
        self.sorted_force.resize(n, Vec3A::ZERO);
        self.scratch
            .resize_with(n.div_ceil(CHUNK), pair_lanes::Scratch::default);
        let LiquidPairs {
            start,
            sorted,
            sorted_cell,
            xyz,
            cell_x,
            bead,
            slot,
            sorted_density,
            pn,
            sorted_force,
            scratch,
            density,
            force,
            in_entries,
            ..
        } = self;
        let sorted = pair_lanes::Sorted {
            xyz: [&xyz[0], &xyz[1], &xyz[2]],
            xyzw: sorted,
            cell: sorted_cell,
            cell_x,
            start,
            lo,
            dims,
            h: c.h,
        };
        let [p, q] = pn;
        sorted_density
            .par_chunks_mut(CHUNK)
            .zip(p[..n].par_chunks_mut(CHUNK))
            .zip(q[..n].par_chunks_mut(CHUNK))
            .zip(scratch.par_iter_mut())
            .enumerate()
            .with_max_len(1)
            .for_each(|(k, (((out, pressure), near), scratch))| {
                s.vectorize(pair_lanes::Densities::<S, N> {
                    s,
                    sorted,
                    k0: k * CHUNK,
                    out,
                    pressure,
                    near,
                    bead,
                    material,
                    c,
                    scratch,
                })
            });
        let pn = [&p[..], &q[..]];
        sorted_force
            .par_chunks_mut(CHUNK)
            .zip(scratch.par_iter())
            .enumerate()
            .with_max_len(1)
            .for_each(|(k, (out, scratch))| {
                s.vectorize(pair_lanes::Forces::<S, N> {
                    s,
                    sorted,
                    k0: k * CHUNK,
                    out,
                    pn,
                    scratch,
                })
            });
        if !by_bead {
            *in_entries = true;
            return;
        }
        density.resize(n, [0.0; 2]);
        force.resize(n, Vec3A::ZERO);
        let (sd, sf) = (&*sorted_density, &*sorted_force);
        density
            .par_chunks_mut(CHUNK)
            .zip(force.par_chunks_mut(CHUNK))
            .zip(slot.par_chunks(CHUNK))
            .for_each(|((d, f), slot)| {
                for ((d, f), &k) in d.iter_mut().zip(f).zip(slot) {
                    (*d, *f) = (sd[k as usize], sf[k as usize]);
                }
            });
    }

    /// [`LiquidPairs::update`] with the hash table's buckets whatever the beads' box (the
    /// GPU's binning): the same neighbours in the same order, so the same forces.
    pub fn update_hashed(&mut self, pos: &[Vec3A], material: &[u8], c: &PairConstants) {
        self.in_entries = false;
        self.bin(pos, c.h);
        if self.dense.is_some() {
            self.dense = None;
            self.counting_sort(pos);
        }
        self.densities(pos, c.h);
        self.forces(pos, material, c);
    }

    /// Each bead's densities (ρ, ρⁿ) at `pos`: the rest density "body" of a material is its
    /// beads' mean ρ as built.
    pub fn densities_at(pos: &[Vec3A], h: f32) -> Vec<[f32; 2]> {
        let mut s = Self::default();
        s.bin(pos, h);
        s.densities(pos, h);
        s.density
    }
}

/// [`LiquidPairs::lane_passes`] in whichever sixteen or eight lanes it is handed; false for
/// others (the scalar passes run instead).
struct LanePasses<'a> {
    pairs: &'a mut LiquidPairs,
    material: &'a [u8],
    c: &'a PairConstants,
    by_bead: bool,
}

impl Visit for LanePasses<'_> {
    type Out = bool;
    fn sixteen<S: Packed16>(self, s: S) -> bool {
        self.pairs
            .lane_passes::<16, S>(s, self.material, self.c, self.by_bead);
        true
    }
    fn eight<S: Simd<8>>(self, s: S) -> bool {
        self.pairs
            .lane_passes::<8, S>(s, self.material, self.c, self.by_bead);
        true
    }
    fn four<S: Simd<4>>(self, _: S) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;
    use rand::{Rng, SeedableRng};

    use super::*;

    /// A liquid's cloud of `n` beads at about 7 a cell of `h`, of two materials, with beads
    /// on cell faces, beads at one place (no direction between them) and a lone bead.
    fn cloud(n: usize, h: f32, seed: u64) -> (Vec<Vec3A>, Vec<u8>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let side = (n as f32 / 7.0).cbrt() * h;
        let mut pos: Vec<Vec3A> = (0..n)
            .map(|_| {
                Vec3A::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(0.0..1.0),
                    rng.random_range(-0.5..0.5),
                ) * side
            })
            .collect();
        for k in 0..n / 50 {
            // On a cell face, exactly.
            pos[7 * k].x = (pos[7 * k].x / h).round() * h;
        }
        for k in 0..n / 100 {
            // Twins.
            pos[13 * k + 1] = pos[13 * k + 5];
        }
        pos[n - 1] = Vec3A::splat(side * 1.4);
        let material = (0..n).map(|i| (i % 3 == 0) as u8).collect();
        (pos, material)
    }

    /// The stage takes lanes wherever the CPU has AVX2 (an AVX2 CPU once ran the scalar
    /// passes, about five times slower: doc/decisions.md).
    #[test]
    fn the_pair_stage_takes_lanes_on_every_avx_cpu() {
        let best = PairKernel::best();
        assert!(best.runs());
        if PairKernel::Avx2x8.runs() {
            assert_ne!(best, PairKernel::Scalar);
        }
    }

    /// Every pair kernel this CPU runs gives the scalar passes' densities and forces bit for
    /// bit, on clouds of one chunk and of several with a ragged last one.
    #[test]
    fn every_pair_kernel_gives_the_scalar_densities_and_forces() {
        let h = 0.04;
        let c = PairConstants {
            pressure: [3.0, 5.0, 0.0, 0.0],
            near: [2.0, 4.0, 0.0, 0.0],
            rest: [2.5, 2.0, 0.0, 0.0],
            h,
        };
        for (n, seed) in [(700, 1), (5003, 2)] {
            let (pos, material) = cloud(n, h, seed);
            let mut scalar = LiquidPairs::default();
            scalar.update_with(&pos, &material, &c, PairKernel::Scalar);
            assert!(scalar.dense.is_some(), "the cloud bins densely");
            let bits = |v: &[Vec3A]| -> Vec<[u32; 3]> {
                v.iter().map(|f| f.to_array().map(f32::to_bits)).collect()
            };
            let dbits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
                v.iter().map(|d| d.map(f32::to_bits)).collect()
            };
            assert!(scalar.force.iter().filter(|f| **f != Vec3A::ZERO).count() > n / 2);
            for kernel in PairKernel::ALL.into_iter().filter(|k| k.runs()) {
                let mut p = LiquidPairs::default();
                // Twice, so the second update starts from the first one's buffers.
                for _ in 0..2 {
                    p.update_with(&pos, &material, &c, kernel);
                    assert!(
                        dbits(&p.density) == dbits(&scalar.density),
                        "{kernel:?}: densities differ"
                    );
                    assert!(
                        bits(&p.force) == bits(&scalar.force),
                        "{kernel:?}: forces differ"
                    );
                }
            }
        }
    }
}
