//! A uniform grid over bead positions for the builder's neighbour searches (CSR layout).

use glam::Vec3A;

pub struct BeadGrid {
    lo: Vec3A,
    cell: f32,
    pub dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl BeadGrid {
    pub fn new(points: &[Vec3A], cell: f32) -> Self {
        let (lo, hi) = points.iter().fold(
            (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let lo = if points.is_empty() { Vec3A::ZERO } else { lo };
        let hi = if points.is_empty() { Vec3A::ZERO } else { hi };
        let ext = ((hi - lo) / cell).floor();
        let dims = [ext.x as usize + 1, ext.y as usize + 1, ext.z as usize + 1];
        let mut grid = Self {
            lo,
            cell,
            dims,
            start: vec![0; dims[0] * dims[1] * dims[2] + 1],
            items: vec![0; points.len()],
        };
        let cells: Vec<usize> = points.iter().map(|p| grid.cell_index(*p)).collect();
        for &c in &cells {
            grid.start[c + 1] += 1;
        }
        for c in 0..grid.start.len() - 1 {
            grid.start[c + 1] += grid.start[c];
        }
        let mut fill = grid.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    pub fn cell_count(&self) -> usize {
        self.start.len() - 1
    }

    pub fn cell_coords(&self, p: Vec3A) -> [usize; 3] {
        let c = ((p - self.lo) / self.cell).floor().max(Vec3A::ZERO);
        [
            (c.x as usize).min(self.dims[0] - 1),
            (c.y as usize).min(self.dims[1] - 1),
            (c.z as usize).min(self.dims[2] - 1),
        ]
    }

    pub fn cell_index(&self, p: Vec3A) -> usize {
        let [x, y, z] = self.cell_coords(p);
        self.flat([x, y, z])
    }

    pub fn flat(&self, [x, y, z]: [usize; 3]) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    pub fn items(&self, cell: usize) -> &[u32] {
        &self.items[self.start[cell] as usize..self.start[cell + 1] as usize]
    }

    /// Calls `f(j, distance²)` for every point j within `radius` of `p`, in a fixed order.
    pub fn for_each_within(
        &self,
        points: &[Vec3A],
        p: Vec3A,
        radius: f32,
        mut f: impl FnMut(u32, f32),
    ) {
        let r2 = radius * radius;
        let lo = self.cell_coords(p - Vec3A::splat(radius));
        let hi = self.cell_coords(p + Vec3A::splat(radius));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    for &j in self.items(self.flat([x, y, z])) {
                        let d2 = points[j as usize].distance_squared(p);
                        if d2 <= r2 {
                            f(j, d2);
                        }
                    }
                }
            }
        }
    }

    /// The cells at Chebyshev distance exactly `ring` from `center` (ring 0 is the cell).
    pub fn ring_cells(&self, center: [usize; 3], ring: usize, mut f: impl FnMut(usize)) {
        let r = ring as isize;
        let c = center.map(|v| v as isize);
        let d = self.dims.map(|v| v as isize);
        for z in (c[2] - r).max(0)..=(c[2] + r).min(d[2] - 1) {
            for y in (c[1] - r).max(0)..=(c[1] + r).min(d[1] - 1) {
                let on_yz_face = (z - c[2]).abs() == r || (y - c[1]).abs() == r;
                if on_yz_face {
                    for x in (c[0] - r).max(0)..=(c[0] + r).min(d[0] - 1) {
                        f(self.flat([x as usize, y as usize, z as usize]));
                    }
                } else {
                    for x in [c[0] - r, c[0] + r] {
                        if x >= 0 && x < d[0] {
                            f(self.flat([x as usize, y as usize, z as usize]));
                        }
                        if r == 0 {
                            break;
                        }
                    }
                }
            }
        }
    }

    /// The largest ring that can still hold a cell.
    pub fn max_ring(&self) -> usize {
        self.dims.iter().copied().max().unwrap_or(1)
    }
}
