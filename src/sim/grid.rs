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
        }
    }

    pub fn cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        (z as usize * self.dims[1] as usize + y as usize) * self.dims[0] as usize + x as usize
    }

    /// The lower of the 8 cells a bead at `p` touches and its fractional offset, or None
    /// when the bead is outside the grid. Cell centres are the sample points.
    #[inline]
    pub fn locate(&self, p: Vec3A) -> Option<([u32; 3], Vec3A)> {
        let u = (p - self.origin_m) / self.cell_m - Vec3A::splat(0.5);
        let f = u.floor();
        let hi = Vec3A::new(
            self.dims[0] as f32 - 2.0,
            self.dims[1] as f32 - 2.0,
            self.dims[2] as f32 - 2.0,
        );
        if !(f.cmpge(Vec3A::ZERO).all() && f.cmplt(hi).all()) {
            return None;
        }
        Some(([f.x as u32, f.y as u32, f.z as u32], u - f))
    }
}

/// Bounds of the beads (lo, hi). Non-finite positions are skipped.
pub fn bounds(pos: &[Vec3A]) -> (Vec3A, Vec3A) {
    use rayon::prelude::*;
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
