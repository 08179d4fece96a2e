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
    /// `dims - 2` per axis: a bead's lower corner must lie below it.
    upper: Vec3A,
}

impl GridSpec {
    /// The grid covering beads in `[lo, hi]`, aligned to multiples of the cell size so a
    /// bead's weights do not depend on where the other beads are.
    pub fn covering(lo: Vec3A, hi: Vec3A, cell_m: f32) -> Self {
        let clo = (lo / cell_m).floor();
        let chi = (hi / cell_m).floor();
        let mut first = [0i32; 3];
        let mut dims = [0u32; 3];
        for a in 0..3 {
            let (l, h) = (
                clo[a].clamp(-1e6, 1e6) as i32,
                chi[a].clamp(-1e6, 1e6) as i32,
            );
            first[a] = l - PAD;
            dims[a] = (h - l + 1 + 2 * PAD).max(1) as u32;
        }
        // Shrink around the middle, axis by axis, until the grid fits its budget.
        while dims.iter().map(|&d| d as usize).product::<usize>() > MAX_CELLS {
            let a = (0..3).max_by_key(|&a| dims[a]).unwrap_or(0);
            let cut = dims[a] / 4;
            first[a] += (cut / 2) as i32;
            dims[a] -= cut;
        }
        Self {
            origin_m: Vec3A::new(first[0] as f32, first[1] as f32, first[2] as f32) * cell_m,
            cell_m,
            dims,
            inv_cell_m: 1.0 / cell_m,
            upper: Vec3A::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) - Vec3A::splat(2.0),
        }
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

    /// The index of the lower of the 8 cells a bead at `p` touches and its fractional
    /// offset in cells, or None when the bead is not inside the grid's interior (the 8 cells
    /// and their central-difference neighbours must all exist). Cell centres are the sample
    /// points. Keep in sync with `locate` in `shaders/histogram_splat.wgsl`.
    #[inline]
    pub fn locate(&self, p: Vec3A) -> Option<(usize, Vec3A)> {
        let u = (p - self.origin_m) * self.inv_cell_m - Vec3A::splat(0.5);
        // Written so that NaN fails it.
        if !(u.cmpge(Vec3A::ONE).all() && u.cmplt(self.upper).all()) {
            return None;
        }
        // u >= 1, so truncation is the floor. (Signed conversions: the unsigned ones are not
        // single instructions on x86-64.)
        let c = u.as_ivec3();
        let [_, sy, sz] = self.strides();
        let index = c.x as usize + c.y as usize * sy + c.z as usize * sz;
        Some((index, u - c.as_vec3a()))
    }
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
