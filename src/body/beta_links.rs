//! The beta springs: random cross-links that make the chain a solid (the paper's "twine").
//!
//! Beads are visited in a random order; each takes random partners among the beads within
//! the link radius that still have a free slot, until it reaches its connection count. Beads
//! left short (their neighbours filled up first) get a second pass at a wider radius.

use glam::Vec3A;
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;

use super::bead_grid::BeadGrid;

/// Per-bead rows of partners under construction.
pub struct Links {
    pub width: usize,
    pub partner: Vec<u32>,
    pub degree: Vec<u8>,
}

impl Links {
    pub fn new(beads: usize, width: usize) -> Self {
        Self {
            width,
            partner: vec![u32::MAX; beads * width],
            degree: vec![0; beads],
        }
    }

    pub fn row(&self, i: usize) -> &[u32] {
        &self.partner[i * self.width..i * self.width + self.degree[i] as usize]
    }

    pub fn linked(&self, i: u32, j: u32) -> bool {
        self.row(i as usize).contains(&j)
    }

    /// Adds the spring i-j to both rows.
    pub fn link(&mut self, i: u32, j: u32) {
        for (a, b) in [(i, j), (j, i)] {
            let a = a as usize;
            self.partner[a * self.width + self.degree[a] as usize] = b;
            self.degree[a] += 1;
        }
    }
}

/// Adds beta springs until each bead has `target[i]` connections where it can; `progress`
/// counts the beads of the first pass. Returns the number of beta springs added.
pub fn add(
    points: &[Vec3A],
    grid: &BeadGrid,
    links: &mut Links,
    target: &[u8],
    radius: f32,
    rng: &mut ChaCha8Rng,
    progress: &mut super::Ticker,
) -> usize {
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.shuffle(rng);
    let mut added = 0;
    let mut candidates: Vec<u32> = Vec::new();
    for (pass, pass_radius) in [radius, radius * 1.6].into_iter().enumerate() {
        for &i in &order {
            // The second pass visits the few beads left short: the first is the long one.
            if pass == 0 {
                progress.tick();
            }
            let iu = i as usize;
            if links.degree[iu] >= target[iu] {
                continue;
            }
            candidates.clear();
            grid.for_each_within(points, points[iu], pass_radius, |j, _| {
                let ju = j as usize;
                if j != i && links.degree[ju] < target[ju] {
                    candidates.push(j);
                }
            });
            candidates.shuffle(rng);
            for &j in &candidates {
                if links.degree[iu] >= target[iu] {
                    break;
                }
                if links.degree[j as usize] < target[j as usize] && !links.linked(i, j) {
                    links.link(i, j);
                    added += 1;
                }
            }
        }
    }
    added
}
