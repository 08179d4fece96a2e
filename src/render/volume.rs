//! The volume the slices show: the bead density per cell (cloud-in-cell) and the share of
//! the second material, on the histogram's world-aligned cells, in an RGBA8 3D texture.

use glam::{Vec3, Vec3A};

use crate::model::Params;

/// The beads a picture is made of, borrowed: their positions, material ids and the
/// parameters (the histogram's cell size, the sphere, the floor). A session or a test makes
/// one from a simulation (`From<&Simulation>`, in `session`: the renderer does not name the
/// solver).
#[derive(Clone, Copy, Debug)]
pub struct BeadView<'a> {
    pub pos: &'a [Vec3A],
    pub material: &'a [u8],
    pub params: &'a Params,
}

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
        let (lo, hi) = crate::model::grid::cell_bounds(pos, 1.0 / cell_m);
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
    pub fn of_beads(beads: &BeadView<'_>, spacing_m: f32) -> Self {
        let cell = beads.params.cell_m;
        let per_cell = (cell / spacing_m.max(1e-9)).powi(3);
        Self::from_beads(beads.pos, beads.material, cell, per_cell)
    }
}

/// Weight of offset `o` (-2..2) along an axis, as `tap` in volume_gradient.wgsl: the
/// binomial blur [1 2 1] / 4, or its central difference [-1 -2 0 2 1] / 4.
const BLUR: [f32; 5] = [0.0, 0.25, 0.5, 0.25, 0.0];
const DERIV: [f32; 5] = [-0.25, -0.5, 0.0, 0.5, 0.25];

/// The CPU twin of the `volume_gradient` stage: the normals of `volume`'s density (RGBA8
/// snorm texels, x fastest): the gradient of the density blurred by [1 2 1] / 4 along each
/// axis, pointing out of the body, and how steep it is (w), with the texture's clamped
/// edges. Computed separably (blur, blur, difference), so sums come in another order than
/// the shader's 5 × 5 × 5 loop: a texel may differ from the GPU's by one step of 1/127.
/// The live viewer makes them on the simulation's thread, off the drawing one.
pub fn volume_gradient(volume: &Volume) -> Vec<u8> {
    let [nx, ny, nz] = volume.dims.map(|d| d as usize);
    let n = nx * ny * nz;
    let d: Vec<f32> = (0..n)
        .map(|i| volume.texels[4 * i] as f32 / 255.0)
        .collect();
    let at = |x: usize, y: usize, z: usize| (z * ny + y) * nx + x;
    // One pass of `w` along `axis` with clamped edges.
    let pass = |src: &[f32], axis: usize, w: &[f32; 5]| -> Vec<f32> {
        let len = [nx, ny, nz][axis] as isize;
        let mut out = vec![0.0f32; n];
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let c = [x, y, z];
                    let mut sum = 0.0f32;
                    for (k, &wk) in w.iter().enumerate() {
                        if wk == 0.0 {
                            continue;
                        }
                        let mut p = c;
                        p[axis] = (c[axis] as isize + k as isize - 2).clamp(0, len - 1) as usize;
                        sum += wk * src[at(p[0], p[1], p[2])];
                    }
                    out[at(x, y, z)] = sum;
                }
            }
        }
        out
    };
    let bx = pass(&d, 0, &BLUR);
    let by = pass(&d, 1, &BLUR);
    let gx = pass(&pass(&by, 2, &BLUR), 0, &DERIV);
    let gy = pass(&pass(&bx, 2, &BLUR), 1, &DERIV);
    let gz = pass(&pass(&bx, 1, &BLUR), 2, &DERIV);
    let snorm = |v: f32| ((v.clamp(-1.0, 1.0) * 127.0).round() as i8) as u8;
    let mut out = vec![0u8; 4 * n];
    for i in 0..n {
        let g = Vec3::new(gx[i], gy[i], gz[i]);
        let len = g.length();
        let normal = if len > 1e-6 { -g / len } else { Vec3::Y };
        let texel = [normal.x, normal.y, normal.z, (len * 4.0).min(1.0)];
        for (c, v) in texel.into_iter().enumerate() {
            out[4 * i + c] = snorm(v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normals_of_a_ball_point_out_of_it() {
        // Beads on a lattice filling a ball of radius 0.3 m, cells of 0.05 m.
        let mut pos = Vec::new();
        for i in -12..=12 {
            for j in -12..=12 {
                for k in -12..=12 {
                    let p = Vec3A::new(i as f32, j as f32, k as f32) * 0.025;
                    if p.length() < 0.3 {
                        pos.push(p);
                    }
                }
            }
        }
        let material = vec![0u8; pos.len()];
        let v = Volume::from_beads(&pos, &material, 0.05, 8.0);
        let normals = volume_gradient(&v);
        let [nx, ny, _] = v.dims.map(|d| d as usize);
        let cell = (v.box_max - v.box_min)
            / Vec3::new(v.dims[0] as f32, v.dims[1] as f32, v.dims[2] as f32);
        let mut checked = 0;
        for (i, t) in normals.chunks(4).enumerate() {
            let steep = t[3] as i8 as f32 / 127.0;
            if steep < 0.5 {
                continue;
            }
            let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
            let center = v.box_min + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * cell;
            let n = Vec3::new(t[0] as i8 as f32, t[1] as i8 as f32, t[2] as i8 as f32) / 127.0;
            let out = center.normalize();
            assert!(
                n.dot(out) > 0.9,
                "cell {x},{y},{z}: normal {n} against {out}"
            );
            checked += 1;
        }
        assert!(checked > 100, "only {checked} steep cells");
    }
}
