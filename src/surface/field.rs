//! A smooth scalar field from the beads: a kernel splat on a grid finer than the pressure
//! histogram, normalised so that a uniformly filled region reads 1.
//!
//! The kernel is w(r) = (1 − r²/R²)³ for r < R (the "poly6" kernel of SPH, Müller et al.
//! 2003): smooth, compact and cheap. Its integral over space is 64πR³/315, so with the
//! lattice's bead density 1/h³ (h: the body's bead spacing) the field
//! `h³ · Σ w / (64πR³/315)` is 1 inside the body and 0 far from it.
//!
//! The splat is a gather per z plane of the grid: beads are bucketed by the plane they sit
//! in, and each plane sums the beads of the buckets within R in a fixed order. Planes run in
//! parallel, and the result is the same bit for bit whatever the thread count.

use glam::{Vec3, Vec3A};
use rayon::prelude::*;

/// How the field is sampled and smoothed, in bead spacings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldSettings {
    /// Grid cell, in bead spacings. Default 0.75 (the histogram's cell is 2).
    pub cell_spacings: f32,
    /// Kernel radius R, in bead spacings. Default 3 (splashsurf's cubic spline, the
    /// surface path: a smoothing length of 1.5 spacings); our own poly6 field reads the
    /// jittered lattice as a smooth solid from 2 (about 30 beads under the kernel).
    pub radius_spacings: f32,
    /// Most grid points; the cell grows when a scattered body would need more.
    /// Default 16,000,000.
    pub max_points: usize,
    /// Rounds of volume-keeping Laplacian smoothing of the reconstructed mesh
    /// ([`super::splash`]). Default 30.
    pub smoothing_iterations: usize,
    /// The scene's floor height, m: the surface is clipped there (its vertices below it
    /// put onto it), since the kernel reaches a few spacings below the lowest beads, into
    /// the floor. Default `None` (no floor). Not in bead spacings: a world height.
    pub floor_m: Option<f32>,
}

impl Default for FieldSettings {
    fn default() -> Self {
        Self {
            cell_spacings: 0.75,
            radius_spacings: 3.0,
            max_points: 16_000_000,
            smoothing_iterations: 30,
            floor_m: None,
        }
    }
}

/// Values on a regular grid: point `[x, y, z]` at `origin + cell_m * [x, y, z]`, x fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub dims: [usize; 3],
    pub origin: Vec3,
    pub cell_m: f32,
    pub values: Vec<f32>,
}

impl Field {
    pub fn point(&self, p: [usize; 3]) -> Vec3 {
        self.origin + Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) * self.cell_m
    }

    pub fn value(&self, p: [usize; 3]) -> f32 {
        self.values[(p[2] * self.dims[1] + p[1]) * self.dims[0] + p[0]]
    }

    /// The gradient at a grid point (per m): central differences, one-sided on the border.
    pub fn gradient(&self, p: [usize; 3]) -> Vec3 {
        let mut g = Vec3::ZERO;
        for axis in 0..3 {
            let (mut lo, mut hi) = (p, p);
            lo[axis] = p[axis].saturating_sub(1);
            hi[axis] = (p[axis] + 1).min(self.dims[axis] - 1);
            let span = (hi[axis] - lo[axis]) as f32 * self.cell_m;
            if span > 0.0 {
                g[axis] = (self.value(hi) - self.value(lo)) / span;
            }
        }
        g
    }

    /// The field of the beads of material `which` (beads of other materials and beads at
    /// non-finite positions are left out), for a body of bead spacing `spacing_m`. `None`
    /// when no bead of that material is left.
    pub fn from_beads(
        pos: &[Vec3A],
        material: &[u8],
        which: u8,
        spacing_m: f32,
        settings: &FieldSettings,
    ) -> Option<Field> {
        let beads: Vec<Vec3> = pos
            .iter()
            .zip(material)
            .filter(|(p, m)| **m == which && p.is_finite())
            .map(|(p, _)| Vec3::from(*p))
            .collect();
        if beads.is_empty() || !(spacing_m.is_finite() && spacing_m > 0.0) {
            return None;
        }
        let radius = settings.radius_spacings.max(0.5) * spacing_m;
        let scale = spacing_m.powi(3) / (64.0 * std::f32::consts::PI * radius.powi(3) / 315.0);
        let (lo, hi) = body_bounds(&beads, radius, scale)?;
        // Two cells of zero field beyond the kernel's reach on every side, so the surface
        // closes inside the grid.
        let mut cell = settings.cell_spacings.max(0.05) * spacing_m;
        let extent = hi - lo + Vec3::splat(2.0 * radius);
        let points = |cell: f32| ((extent / cell).ceil() + 5.0).element_product() as f64;
        let max_points = settings.max_points.max(1000) as f64;
        // The grid's memory is capped: a coarser cell until the points fit. One growth by the
        // cube root is not enough for a flat or thin body, whose points along its thin axis
        // are mostly the margin (a loop, which ends: the margin alone is 125 points).
        let fine = cell;
        while points(cell) > max_points {
            cell *= ((points(cell) / max_points).cbrt() as f32).max(1.01);
        }
        if cell > fine {
            log::warn!(
                "the surface's beads spread over {:.3e} m: its grid cell grew from {fine:.3e} to {cell:.3e} m to stay within {} points (about {} MB)",
                extent.max_element(),
                settings.max_points,
                (settings.max_points * 16) >> 20
            );
        }
        let dims = ((extent / cell).ceil() + 5.0).as_uvec3();
        let dims = [dims.x as usize, dims.y as usize, dims.z as usize];
        let origin = lo - Vec3::splat(radius + 2.0 * cell);

        // Beads bucketed by the z plane they are nearest to, in bead order.
        let mut buckets = vec![Vec::new(); dims[2]];
        for p in &beads {
            let k = ((p.z - origin.z) / cell)
                .round()
                .clamp(0.0, (dims[2] - 1) as f32) as usize;
            buckets[k].push(*p);
        }
        let reach = (radius / cell).ceil() as usize + 1;
        let r2 = radius * radius;
        let plane = dims[0] * dims[1];
        let mut values = vec![0.0f32; plane * dims[2]];
        values
            .par_chunks_mut(plane)
            .enumerate()
            .for_each(|(z, out)| {
                let zw = origin.z + z as f32 * cell;
                let first = z.saturating_sub(reach);
                let last = (z + reach).min(dims[2] - 1);
                for p in buckets[first..=last].iter().flatten() {
                    let dz2 = (p.z - zw) * (p.z - zw);
                    if dz2 >= r2 {
                        continue;
                    }
                    // The disc of this plane that the kernel covers.
                    let disc = (r2 - dz2).sqrt();
                    let span = |c: f32, o: f32, n: usize| {
                        let a = ((c - disc - o) / cell).ceil().max(0.0) as usize;
                        let b = (((c + disc - o) / cell).floor().max(0.0) as usize).min(n - 1);
                        a..=b
                    };
                    for y in span(p.y, origin.y, dims[1]) {
                        let dy = p.y - (origin.y + y as f32 * cell);
                        let row = &mut out[y * dims[0]..(y + 1) * dims[0]];
                        for x in span(p.x, origin.x, dims[0]) {
                            let dx = p.x - (origin.x + x as f32 * cell);
                            let q = 1.0 - (dx * dx + dy * dy + dz2) / r2;
                            if q > 0.0 {
                                row[x] += q * q * q * scale;
                            }
                        }
                    }
                }
            });
        Some(Field {
            dims,
            origin,
            cell_m: cell,
            values,
        })
    }
}

/// The corners of the beads that can reach the surface level: a point at or above it has at
/// least `n = ⌈level / scale⌉` beads within `radius` (each adds at most `scale`), and those
/// beads lie within `2 radius` of each other, so each has at least `n` beads in the 3×3×3
/// block of cells of edge `2 radius` around its own. A bead with fewer there is alone (a
/// drop flung away, beads thrown onto a huge obstacle): every point it reaches stays below
/// the level, so the grid need not cover it (it still adds to the points inside). `None`
/// when no bead can reach the level.
fn body_bounds(beads: &[Vec3], radius: f32, scale: f32) -> Option<(Vec3, Vec3)> {
    let needed = (super::ISO_LEVEL / scale).ceil().max(1.0) as u32;
    let coarse = 2.0 * radius;
    let key = |p: &Vec3| (*p / coarse).floor().as_ivec3();
    let mut counts: std::collections::HashMap<glam::IVec3, u32> =
        std::collections::HashMap::with_capacity(beads.len() / 8 + 1);
    for p in beads {
        *counts.entry(key(p)).or_default() += 1;
    }
    let block = |c: glam::IVec3| -> u32 {
        let mut n = 0;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    n += counts
                        .get(&(c + glam::IVec3::new(dx, dy, dz)))
                        .copied()
                        .unwrap_or(0);
                }
            }
        }
        n
    };
    let dense: std::collections::HashMap<glam::IVec3, bool> =
        counts.keys().map(|&c| (c, block(c) >= needed)).collect();
    beads
        .iter()
        .filter(|p| dense.get(&key(p)).copied().unwrap_or(false))
        .fold(None, |b: Option<(Vec3, Vec3)>, p| match b {
            None => Some((*p, *p)),
            Some((lo, hi)) => Some((lo.min(*p), hi.max(*p))),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_filled_lattice_reads_one_inside_and_zero_outside() {
        let h = 0.1;
        let mut pos = Vec::new();
        for z in 0..20 {
            for y in 0..20 {
                for x in 0..20 {
                    pos.push(Vec3A::new(x as f32, y as f32, z as f32) * h);
                }
            }
        }
        let material = vec![0u8; pos.len()];
        let f = Field::from_beads(&pos, &material, 0, h, &FieldSettings::default()).expect("beads");
        let centre = ((Vec3::splat(0.95) - f.origin) / f.cell_m)
            .round()
            .as_uvec3();
        let v = f.value([centre.x as usize, centre.y as usize, centre.z as usize]);
        assert!((v - 1.0).abs() < 0.02, "interior {v}");
        assert_eq!(f.value([0, 0, 0]), 0.0);
        assert!(Field::from_beads(&pos, &material, 1, h, &FieldSettings::default()).is_none());
    }

    #[test]
    fn the_grid_covers_the_body_not_a_lone_bead_and_fits_its_cap() {
        let h = 0.1;
        let mut pos = Vec::new();
        for z in 0..10 {
            for y in 0..10 {
                for x in 0..10 {
                    pos.push(Vec3A::new(x as f32, y as f32, z as f32) * h);
                }
            }
        }
        let material = vec![0u8; pos.len() + 1];
        let body = Field::from_beads(&pos, &material[1..], 0, h, &FieldSettings::default())
            .expect("beads");
        // A bead flung 1 km away changes neither the grid nor the field.
        pos.push(Vec3A::new(1000.0, 0.0, 0.0));
        let flung =
            Field::from_beads(&pos, &material, 0, h, &FieldSettings::default()).expect("beads");
        assert_eq!(flung, body);
        // A flat body wide along x and y: the grid still fits its cap of points.
        let slab: Vec<Vec3A> = (0..4000)
            .map(|i| Vec3A::new((i % 200) as f32, (i / 200) as f32 * 10.0, 0.0) * h)
            .collect();
        let settings = FieldSettings {
            max_points: 100_000,
            ..FieldSettings::default()
        };
        let f = Field::from_beads(&slab, &vec![0; slab.len()], 0, h, &settings).expect("slab");
        let points: usize = f.dims.iter().product();
        assert!(points <= 100_000, "{points} points for a cap of 100,000");
    }
}
