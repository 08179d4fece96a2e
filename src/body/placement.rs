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
    /// The volume each bead stands for, m³: the lattice cell, times the lattice's beads
    /// inside the shapes over the beads kept.
    pub bead_volume_m3: f64,
}

const JITTER: f32 = 0.4;

/// The most lattice nodes one try of [`fill`] may test, per bead asked for (the bunny's
/// lattice has about 3.7 nodes a bead, a sphere's 1.9), with a floor for small counts.
pub const LATTICE_NODES_PER_BEAD: f64 = 64.0;
pub const MIN_LATTICE_NODES: f64 = (1u64 << 22) as f64;
/// Tries of the spacing search.
const TRIES: usize = 40;

/// Why [`fill`] placed no beads.
#[derive(Debug, Clone, PartialEq)]
pub enum PlacementError {
    /// The lattice that would hold the beads has too many nodes to test: the shapes fill
    /// too little of their common bounding box (thin or far apart) for this many beads.
    LatticeTooLarge { nodes: f64, limit: f64 },
    /// The spacing search ended without a lattice of about the right count.
    NoSpacing { tries: usize, last_count: usize },
    /// No solids, or no beads asked for.
    Nothing,
}

impl std::fmt::Display for PlacementError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LatticeTooLarge { nodes, limit } => write!(
                f,
                "the shapes fill too little of their bounding box (are they too thin, or far apart?): the lattice would need {nodes:.2e} nodes (allowed: up to {limit:.2e}, {LATTICE_NODES_PER_BEAD} per bead)"
            ),
            Self::NoSpacing { tries, last_count } => write!(
                f,
                "no lattice spacing found in {tries} tries (the last held {last_count} beads inside)"
            ),
            Self::Nothing => write!(f, "no volumetric shape or no beads"),
        }
    }
}

/// Fills the union of `solids` with exactly `count` beads. The later solid owns a bead
/// where solids overlap. The effort is bounded: at most `TRIES` lattices (and the
/// closest one above the count made again where none was within a few percent of it), each
/// of at most `max(LATTICE_NODES_PER_BEAD * count, MIN_LATTICE_NODES)` nodes.
pub fn fill(solids: &[Solid], count: usize, seed: u64) -> Result<Placement, PlacementError> {
    if solids.is_empty() || count == 0 {
        return Err(PlacementError::Nothing);
    }
    let (lo, hi) = solids.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), s| {
            let (a, b) = s.bounds();
            (lo.min(a), hi.max(b))
        },
    );
    let limit = (LATTICE_NODES_PER_BEAD * count as f64).max(MIN_LATTICE_NODES);
    let box_volume = (hi - lo).max(Vec3::splat(1e-9)).element_product();
    let mut h = (box_volume / count as f32).cbrt();
    let mut last_count = 0;
    // The lattice with the fewest beads above the count so far: the count of a lattice of
    // a few beads jumps by several at a small change of spacing (the jitter moves nodes in
    // and out of the shape), so the search may never land within the few percent of it.
    let mut fewest_above: Option<(usize, f32)> = None;
    // Each try of a large build takes seconds: it is reported as the build's phases are.
    let level = super::report_level(count);
    let started = std::time::Instant::now();
    for attempt in 1..=TRIES {
        let nodes = lattice_dims(lo, hi, h).iter().product::<f64>();
        // NaN (an absurd spacing) counts as too many.
        if nodes.is_nan() || nodes > limit {
            // A lattice above the count was found already: thin that one instead.
            if fewest_above.is_some() {
                break;
            }
            return Err(PlacementError::LatticeTooLarge { nodes, limit });
        }
        let (positions, owner) = lattice(solids, lo, hi, h, seed);
        let n = positions.len();
        last_count = n;
        log::log!(
            level,
            "placement, try {attempt}: {n} beads inside at spacing {h:.4e} m (asked {count}), {:.1} s so far",
            started.elapsed().as_secs_f64()
        );
        if n < count {
            let ratio = if n == 0 {
                0.125
            } else {
                n as f32 / count as f32
            };
            h *= ratio.cbrt() * 0.995;
        } else if n as f32 > count as f32 * 1.04 {
            if fewest_above.is_none_or(|(fewest, _)| n < fewest) {
                fewest_above = Some((n, h));
            }
            h *= (n as f32 / (count as f32 * 1.015)).cbrt();
        } else {
            return Ok(drop_surplus(positions, owner, count, h, h, seed));
        }
    }
    // That lattice again (the same spacing and seed make the same lattice), its surplus
    // dropped at random as always; the spacing is the one its remaining beads have on
    // average.
    if let Some((n, h)) = fewest_above {
        let (positions, owner) = lattice(solids, lo, hi, h, seed);
        let thinned = (n as f32 / count as f32).cbrt();
        return Ok(drop_surplus(positions, owner, count, h, h * thinned, seed));
    }
    Err(PlacementError::NoSpacing {
        tries: TRIES,
        last_count,
    })
}

/// Lattice nodes per axis at spacing `h` (as f64, so an absurd spacing cannot overflow).
fn lattice_dims(lo: Vec3, hi: Vec3, h: f32) -> [f64; 3] {
    ((hi - lo) / h).as_dvec3().to_array().map(|e| {
        if e.is_finite() {
            e.ceil() + 1.0
        } else {
            f64::INFINITY
        }
    })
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
    lattice_h: f32,
    h: f32,
    seed: u64,
) -> Placement {
    let bead_volume_m3 = (lattice_h as f64).powi(3) * positions.len() as f64 / count as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0xD1B5_4A32_D192_ED03));
    let mut keep = rand::seq::index::sample(&mut rng, positions.len(), count).into_vec();
    keep.sort_unstable();
    Placement {
        positions: keep.iter().map(|&i| positions[i]).collect(),
        owner: keep.iter().map(|&i| owner[i]).collect(),
        spacing_m: h,
        bead_volume_m3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A few beads: a lattice's count jumps by several there, so the search seldom lands
    /// within a few percent of it; the closest lattice above it gives the count exactly.
    #[test]
    fn small_counts_are_placed_exactly_inside_the_shape() {
        let center = Vec3::new(0.0, 0.5, 0.0);
        let solids = [Solid::Sphere {
            center,
            radius: 0.13,
        }];
        for seed in 1..=12 {
            for count in 1..=40 {
                let p = fill(&solids, count, seed)
                    .unwrap_or_else(|e| panic!("{count} beads, seed {seed}: {e}"));
                assert_eq!(p.positions.len(), count, "seed {seed}");
                assert!(p.spacing_m.is_finite() && p.spacing_m > 0.0);
                for q in &p.positions {
                    assert!(solids[0].contains(Vec3::from(*q)), "{q} outside");
                }
            }
        }
    }
}
