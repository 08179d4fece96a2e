//! Bead placement: a jittered cubic lattice inside the union of the bodies' shapes.
//!
//! The spacing is searched until the lattice holds at least the requested count (and at
//! most a few percent more); the surplus is dropped at random, so a body gets exactly the
//! beads it asked for. Each lattice node is jittered by up to 0.4 spacings on every axis,
//! which makes the directions between neighbours (and so the chain's angles) random.

use glam::{Vec3, Vec3A};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::mesh::{InsideTester, TriMesh};

/// A solid shape in world coordinates.
pub enum Solid {
    Mesh(Box<(TriMesh, InsideTester)>),
    Sphere { center: Vec3, radius: f32 },
    Ellipsoid { center: Vec3, radii: Vec3 },
    Box { center: Vec3, half: Vec3 },
}

impl Solid {
    pub fn contains(&self, p: Vec3) -> bool {
        match self {
            Solid::Mesh(m) => m.1.contains(p),
            Solid::Sphere { center, radius } => p.distance_squared(*center) <= radius * radius,
            Solid::Ellipsoid { center, radii } => ((p - *center) / *radii).length_squared() <= 1.0,
            Solid::Box { center, half } => ((p - *center).abs() - *half).max_element() <= 0.0,
        }
    }

    pub fn bounds(&self) -> (Vec3, Vec3) {
        match self {
            Solid::Mesh(m) => m.0.bounds(),
            Solid::Sphere { center, radius } => (*center - *radius, *center + *radius),
            Solid::Ellipsoid { center, radii } => (*center - *radii, *center + *radii),
            Solid::Box { center, half } => (*center - *half, *center + *half),
        }
    }
}

/// Where each bead sits and which solid (by index) owns it.
pub struct Placement {
    pub positions: Vec<Vec3A>,
    pub owner: Vec<u16>,
    pub spacing_m: f32,
}

const JITTER: f32 = 0.4;

/// Fills the union of `solids` with exactly `count` beads. The later solid owns a bead
/// where solids overlap.
pub fn fill(solids: &[Solid], count: usize, seed: u64) -> Option<Placement> {
    if solids.is_empty() || count == 0 {
        return None;
    }
    let (lo, hi) = solids.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), s| {
            let (a, b) = s.bounds();
            (lo.min(a), hi.max(b))
        },
    );
    let box_volume = (hi - lo).max(Vec3::splat(1e-9)).element_product();
    let mut h = (box_volume / count as f32).cbrt();
    for _ in 0..40 {
        let (positions, owner) = lattice(solids, lo, hi, h, seed);
        let n = positions.len();
        if n < count {
            let ratio = if n == 0 {
                0.125
            } else {
                n as f32 / count as f32
            };
            h *= ratio.cbrt() * 0.995;
        } else if n as f32 > count as f32 * 1.04 {
            h *= (n as f32 / (count as f32 * 1.015)).cbrt();
        } else {
            return Some(drop_surplus(positions, owner, count, h, seed));
        }
    }
    None
}

fn lattice(solids: &[Solid], lo: Vec3, hi: Vec3, h: f32, seed: u64) -> (Vec<Vec3A>, Vec<u16>) {
    let n = ((hi - lo) / h).ceil().as_uvec3() + 1;
    let layers: Vec<(Vec<Vec3A>, Vec<u16>)> = (0..n.z)
        .into_par_iter()
        .map(|z| {
            // One generator per layer keeps the result independent of the thread count.
            let mut rng = ChaCha8Rng::seed_from_u64(
                seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(z as u64 + 1)),
            );
            let mut pos = Vec::new();
            let mut own = Vec::new();
            for y in 0..n.y {
                for x in 0..n.x {
                    let jitter = Vec3::new(
                        rng.random_range(-JITTER..JITTER),
                        rng.random_range(-JITTER..JITTER),
                        rng.random_range(-JITTER..JITTER),
                    );
                    let p = lo + (Vec3::new(x as f32, y as f32, z as f32) + jitter) * h;
                    if let Some(o) = solids.iter().rposition(|s| s.contains(p)) {
                        pos.push(Vec3A::from(p));
                        own.push(o as u16);
                    }
                }
            }
            (pos, own)
        })
        .collect();
    let mut positions = Vec::new();
    let mut owner = Vec::new();
    for (p, o) in layers {
        positions.extend(p);
        owner.extend(o);
    }
    (positions, owner)
}

fn drop_surplus(
    positions: Vec<Vec3A>,
    owner: Vec<u16>,
    count: usize,
    h: f32,
    seed: u64,
) -> Placement {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0xD1B5_4A32_D192_ED03));
    let mut keep = rand::seq::index::sample(&mut rng, positions.len(), count).into_vec();
    keep.sort_unstable();
    Placement {
        positions: keep.iter().map(|&i| positions[i]).collect(),
        owner: keep.iter().map(|&i| owner[i]).collect(),
        spacing_m: h,
    }
}
