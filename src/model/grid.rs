//! The pressure histogram's grid: world-aligned cells whose bounds follow the bodies.

use glam::Vec3A;

/// Fixed-point resolution of a cloud-in-cell weight per axis: a bead adds exactly
/// `SPLAT_AXIS^3` counts, split over its 8 nearest cell centres. Keep in sync with
/// `shaders/histogram_splat.wgsl`.
pub const SPLAT_AXIS: u32 = 64;
/// Counts one bead adds to the histogram.
pub const SPLAT_ONE: u32 = SPLAT_AXIS * SPLAT_AXIS * SPLAT_AXIS;
/// Cells the grid may hold; beyond this the grid is centred on the bodies and beads outside
/// it feel no pressure (a body that has flown apart needs none).
pub const MAX_CELLS: usize = 1 << 22;
/// Cells of margin on each side: cloud-in-cell reaches one cell, central differences one more.
const PAD: i32 = 2;

/// Where the grid sits: cell (0,0,0) spans `origin_m .. origin_m + cell_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpec {
    pub origin_m: Vec3A,
    pub cell_m: f32,
    pub dims: [u32; 3],
    /// 1 / `cell_m`, so locating a bead multiplies instead of divides.
    pub inv_cell_m: f32,
}

impl GridSpec {
    /// The grid covering beads whose cells (`floor(p / cell)`, see [`cell_bounds`]) lie in
    /// `[lo, hi]`, aligned to multiples of the cell size so a bead's weights do not depend
    /// on where the other beads are, and shrunk around the middle to at most `max_cells`.
    /// Keep in sync with `grid_finish` in `shaders/grid.wgsl`.
    pub fn covering_cells(lo: [i32; 3], hi: [i32; 3], cell_m: f32, max_cells: usize) -> Self {
        let mut first = [0i32; 3];
        let mut dims = [0u32; 3];
        let empty = (0..3).any(|a| lo[a] > hi[a]);
        for a in 0..3 {
            let (l, h) = if empty { (0, 0) } else { (lo[a], hi[a]) };
            first[a] = l - PAD;
            dims[a] = (h - l + 1 + 2 * PAD).max(1) as u32;
        }
        // Shrink around the middle, the longest axis first (the last one on ties), until the
        // grid fits its budget.
        while dims.iter().map(|&d| d as usize).product::<usize>() > max_cells {
            let a = (0..3).max_by_key(|&a| dims[a]).unwrap_or(0);
            let cut = dims[a] / 4;
            first[a] += (cut / 2) as i32;
            dims[a] -= cut;
        }
        Self {
            origin_m: Vec3A::new(
                first[0] as f32 * cell_m,
                first[1] as f32 * cell_m,
                first[2] as f32 * cell_m,
            ),
            cell_m,
            dims,
            inv_cell_m: 1.0 / cell_m,
        }
    }

    /// The grid covering the box `[lo, hi]` (m).
    pub fn covering(lo: Vec3A, hi: Vec3A, cell_m: f32) -> Self {
        let inv = 1.0 / cell_m;
        let cell = |v: Vec3A| {
            (v * inv)
                .floor()
                .clamp(Vec3A::splat(-1e6), Vec3A::splat(1e6))
                .as_ivec3()
                .to_array()
        };
        Self::covering_cells(cell(lo), cell(hi), cell_m, MAX_CELLS)
    }

    /// Index steps between neighbouring cells along x, y, z.
    #[inline]
    pub fn strides(&self) -> [usize; 3] {
        let sy = self.dims[0] as usize;
        [1, sy, sy * self.dims[1] as usize]
    }

    /// Index offsets of the 8 cells of a cloud-in-cell stencil, corner k = (k&1, k>>1&1, k>>2&1).
    #[inline]
    pub fn corner_offsets(&self) -> [usize; 8] {
        let [_, sy, sz] = self.strides();
        [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1]
    }

    pub fn cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        (z as usize * self.dims[1] as usize + y as usize) * self.dims[0] as usize + x as usize
    }

    /// The index of the lower of the 8 cells a bead at `p` touches, its offsets in 1/64 of
    /// a cell (for the splat) and the same offsets in cells (for sampling), or None when the bead is not in the
    /// grid's interior (the 8 cells and their central-difference neighbours must all exist).
    /// Cell centres are the sample points. The cell and the 1/64 offsets come from integers
    /// (u × 64 is exact), so no rounding, fused or not, can move a bead across a boundary
    /// differently on the GPU. Keep in sync with `locate` in `shaders/common.wgsl`.
    #[inline(always)]
    pub fn locate(&self, p: Vec3A) -> Option<(usize, glam::UVec3, Vec3A)> {
        let u = (p - self.origin_m) * self.inv_cell_m;
        // Written so that NaN fails it.
        if !(u.cmplt(Vec3A::splat(1e6)).all() && u.cmpgt(Vec3A::splat(-1e6)).all()) {
            return None;
        }
        let vi = floor_i32(u * 64.0) - glam::IVec3::splat(32);
        let c = vi >> 6i32;
        let dims = glam::IVec3::new(
            self.dims[0] as i32,
            self.dims[1] as i32,
            self.dims[2] as i32,
        );
        if !(c.cmpge(glam::IVec3::ONE).all() && c.cmplt(dims - 2).all()) {
            return None;
        }
        let [_, sy, sz] = self.strides();
        let index = c.x as usize + c.y as usize * sy + c.z as usize * sz;
        let q = (vi & 63).as_uvec3();
        // The sampling offsets are the splat's own (q / 64, exact in f32), not the exact
        // position: a bead then gathers with the weights it deposits with, so its own
        // deposit exerts no force on it and the pressure's forces sum to zero.
        Some((index, q, q.as_vec3a() * (1.0 / SPLAT_AXIS as f32)))
    }
}

/// `floor(v)` per lane as integers, for lanes known to be finite and within ±2³¹ (callers
/// check the range first). The same integers as `v.floor().as_ivec3()`, without the
/// saturating casts, which cost more than the rest of a bead's splat.
#[inline(always)]
pub fn floor_i32(v: Vec3A) -> glam::IVec3 {
    #[cfg(target_arch = "x86_64")]
    {
        use safe_arch::*;
        let v = m128(v.into());
        let t = truncate_m128_to_m128i(v);
        // Truncation rounds negative non-integers up: take one off where it went above.
        let above = cmp_gt_mask_m128(convert_to_m128_from_i32_m128i(t), v);
        let r: [i32; 4] = add_i32_m128i(t, cast_to_m128i_from_m128(above)).into();
        glam::IVec3::new(r[0], r[1], r[2])
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        v.floor().as_ivec3()
    }
}

/// The cells (`floor(p / cell)`) that the beads reach, lo and hi per axis; non-finite and
/// absurd positions are left out. Keep in sync with `bounds_beads` in `shaders/grid.wgsl`.
pub fn cell_bounds(pos: &[Vec3A], inv_cell: f32) -> ([i32; 3], [i32; 3]) {
    use rayon::prelude::*;
    // The bunny's 20k beads already gain from two threads here.
    if pos.len() < 16_384 {
        return cell_bounds_serial(pos, inv_cell);
    }
    let (lo, hi) = pos
        .par_chunks(4096)
        .map(|c| scaled_bounds(c, inv_cell))
        .reduce(
            || (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    floored_bounds(lo, hi)
}

/// [`cell_bounds`] on the calling thread alone (for work that runs beside other work).
pub fn cell_bounds_serial(pos: &[Vec3A], inv_cell: f32) -> ([i32; 3], [i32; 3]) {
    let (lo, hi) = scaled_bounds(pos, inv_cell);
    floored_bounds(lo, hi)
}

/// Min and max of p / cell over the beads within ±1e6 cells. (Min and max first, floored
/// once at the end: floor is monotonic, so this gives the cells the per-bead floors would.)
fn scaled_bounds(pos: &[Vec3A], inv_cell: f32) -> (Vec3A, Vec3A) {
    let mut b = ScaledBounds::default();
    for p in pos {
        b.add(*p, inv_cell);
    }
    (b.lo, b.hi)
}

/// The lowest and highest cell the beads reach on each axis, as [`cell_bounds`] gives them.
pub type Cells = ([i32; 3], [i32; 3]);

/// A running min and max of p / cell over the positions within ±1e6 cells: [`cell_bounds`]
/// taken one position (or lane) at a time beside other work. Min and max are exact and
/// leave out NaN, so the order positions come in does not change [`ScaledBounds::cells`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaledBounds {
    pub lo: Vec3A,
    pub hi: Vec3A,
}

impl Default for ScaledBounds {
    fn default() -> Self {
        Self {
            lo: Vec3A::splat(f32::INFINITY),
            hi: Vec3A::splat(f32::NEG_INFINITY),
        }
    }
}

impl ScaledBounds {
    #[inline(always)]
    pub fn add(&mut self, p: Vec3A, inv_cell: f32) {
        let c = p * inv_cell;
        if c.cmplt(Vec3A::splat(1e6)).all() && c.cmpgt(Vec3A::splat(-1e6)).all() {
            self.include(c);
        }
    }

    /// Widens the bounds to `c` (already p / cell and in range).
    #[inline(always)]
    fn include(&mut self, c: Vec3A) {
        self.lo = self.lo.min(c);
        self.hi = self.hi.max(c);
    }

    pub fn join(self, other: Self) -> Self {
        Self {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
        }
    }

    /// The cells reached, as [`cell_bounds`] gives them.
    pub fn cells(self) -> Cells {
        floored_bounds(self.lo, self.hi)
    }
}

fn floored_bounds(lo: Vec3A, hi: Vec3A) -> ([i32; 3], [i32; 3]) {
    if lo.cmpgt(hi).any() {
        return (glam::IVec3::MAX.to_array(), glam::IVec3::MIN.to_array());
    }
    (floor_i32(lo).to_array(), floor_i32(hi).to_array())
}

/// Bounds of the beads (lo, hi). Non-finite positions are skipped.
pub fn bounds(pos: &[Vec3A]) -> (Vec3A, Vec3A) {
    use rayon::prelude::*;
    // Below this many beads one thread is faster than waking the others.
    if pos.len() < 65_536 {
        return pos.iter().filter(|p| p.is_finite()).fold(
            (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
    }
    pos.par_chunks(4096)
        .map(|c| {
            c.iter().filter(|p| p.is_finite()).fold(
                (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(*p), hi.max(*p)),
            )
        })
        .reduce(
            || (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        )
}

/// `n` random points in the box `lo..hi` grown by `margin` on every side (so some lie past a
/// grid covering the box), then three that no grid holds: a NaN, an infinity and one far
/// away, at every third of the array. For the tests of the stages that locate points.
#[cfg(test)]
pub fn scattered_points(lo: Vec3A, hi: Vec3A, margin: f32, n: usize, seed: u64) -> Vec<Vec3A> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (lo, hi) = (lo - margin, hi + margin);
    let mut pos: Vec<Vec3A> = (0..n)
        .map(|_| {
            Vec3A::new(
                rng.random_range(lo.x..hi.x),
                rng.random_range(lo.y..hi.y),
                rng.random_range(lo.z..hi.z),
            )
        })
        .collect();
    let mid = (lo + hi) * 0.5;
    pos[3] = Vec3A::new(f32::NAN, mid.y, mid.z);
    pos[n / 3] = Vec3A::new(mid.x, f32::NEG_INFINITY, mid.z);
    pos[2 * n / 3] = Vec3A::splat(-1e9);
    pos
}
