//! The volume the slices show: the bead density per cell (cloud-in-cell) and the share of
//! the second material, on the histogram's world-aligned cells, in an RGBA8 3D texture.

use glam::{Vec3, Vec3A};

/// Density volume ready for upload: `texels` is RGBA8, x fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    pub dims: [u32; 3],
    pub box_min: Vec3,
    pub box_max: Vec3,
    pub texels: Vec<u8>,
    /// Density (0..1 of the texture's range) that reads as the body's surface.
    pub solid_level: f32,
}

/// Beads per cell that the texture's full range stands for, in units of the rest density.
pub const RANGE: f32 = 2.5;
/// The texture value that reads as the body's surface: half the rest density.
pub const SOLID_LEVEL: f32 = 0.5 / RANGE;

impl Volume {
    /// The volume of beads at `pos` (material ids in `material`) on cells of `cell_m`, for a
    /// body whose rest density is `beads_per_cell` beads per cell.
    pub fn from_beads(pos: &[Vec3A], material: &[u8], cell_m: f32, beads_per_cell: f32) -> Self {
        let (lo, hi) = crate::sim::grid::cell_bounds(pos, 1.0 / cell_m);
        let (lo, hi) = if lo[0] > hi[0] {
            ([0; 3], [0; 3])
        } else {
            (lo, hi)
        };
        let pad = 2;
        let first = [lo[0] - pad, lo[1] - pad, lo[2] - pad];
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a] + 1 + 2 * pad).clamp(1, 256)) as u32);
        let n = (dims[0] * dims[1] * dims[2]) as usize;
        let mut rho = vec![0.0f32; n];
        let mut second = vec![0.0f32; n];
        let origin = Vec3A::new(first[0] as f32, first[1] as f32, first[2] as f32) * cell_m;
        for (p, &m) in pos.iter().zip(material) {
            let u = (*p - origin) / cell_m - Vec3A::splat(0.5);
            if !u.is_finite() {
                continue;
            }
            let c = u.floor();
            let f = u - c;
            let (cx, cy, cz) = (c.x as i64, c.y as i64, c.z as i64);
            for k in 0..8 {
                let (dx, dy, dz) = ((k & 1) as i64, ((k >> 1) & 1) as i64, ((k >> 2) & 1) as i64);
                let (x, y, z) = (cx + dx, cy + dy, cz + dz);
                if x < 0
                    || y < 0
                    || z < 0
                    || x >= dims[0] as i64
                    || y >= dims[1] as i64
                    || z >= dims[2] as i64
                {
                    continue;
                }
                let w = (if dx == 1 { f.x } else { 1.0 - f.x })
                    * (if dy == 1 { f.y } else { 1.0 - f.y })
                    * (if dz == 1 { f.z } else { 1.0 - f.z });
                let i =
                    (z as usize * dims[1] as usize + y as usize) * dims[0] as usize + x as usize;
                rho[i] += w;
                if m >= 1 {
                    second[i] += w;
                }
            }
        }
        let full = RANGE * beads_per_cell.max(1e-3);
        let mut texels = vec![0u8; 4 * n];
        for i in 0..n {
            let share = if rho[i] > 0.0 {
                second[i] / rho[i]
            } else {
                0.0
            };
            texels[4 * i] = ((rho[i] / full).clamp(0.0, 1.0) * 255.0).round() as u8;
            texels[4 * i + 1] = (share.clamp(0.0, 1.0) * 255.0).round() as u8;
        }
        Self {
            dims,
            box_min: Vec3::from(origin),
            box_max: Vec3::from(origin)
                + Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * cell_m,
            texels,
            solid_level: SOLID_LEVEL,
        }
    }

    /// The volume the slices show of a simulation's beads: on the simulation's histogram
    /// cells (`Params::cell_m`), as the GPU makes it ([`super::gpu_volume`]), for a body of
    /// bead spacing `spacing_m` (one bead per spacing³ at rest).
    pub fn of_beads(sim: &crate::sim::Simulation, spacing_m: f32) -> Self {
        let cell = sim.params.cell_m;
        let per_cell = (cell / spacing_m.max(1e-9)).powi(3);
        Self::from_beads(&sim.state.pos, &sim.material, cell, per_cell)
    }
}
