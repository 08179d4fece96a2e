//! The alpha springs: ONE random chain through all beads of a material (Rouse 1953).
//!
//! The walk steps from bead to a random unvisited bead nearby, so the angle between
//! consecutive springs is random. Among the nearby candidates it prefers those with the
//! fewest unvisited neighbours of their own (Warnsdorff's rule), which keeps the walk from
//! walling itself in; when it is walled in anyway it jumps to the nearest unvisited bead,
//! and the jump is counted and reported.

use glam::Vec3A;
use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::bead_grid::BeadGrid;

/// The order of one material's beads along its chain, and how many jumps the walk made.
pub struct Chain {
    pub order: Vec<u32>,
    pub jumps: usize,
}

/// Walks one chain through the beads `members` (indices into `points`); `progress` counts
/// the beads as they join the chain.
pub fn walk(
    points: &[Vec3A],
    grid: &BeadGrid,
    members: &[u32],
    radius: f32,
    rng: &mut ChaCha8Rng,
    progress: &mut super::Ticker,
) -> Chain {
    let mut open = vec![false; points.len()];
    let mut open_in_cell = vec![0u32; grid.cell_count()];
    for &i in members {
        open[i as usize] = true;
        open_in_cell[grid.cell_index(points[i as usize])] += 1;
    }
    let mut order = Vec::with_capacity(members.len());
    let mut jumps = 0;
    if members.is_empty() {
        return Chain { order, jumps };
    }
    let mut current = members[rng.random_range(0..members.len())];
    let mut candidates: Vec<(u32, u32)> = Vec::new();
    loop {
        open[current as usize] = false;
        open_in_cell[grid.cell_index(points[current as usize])] -= 1;
        order.push(current);
        progress.tick();
        if order.len() == members.len() {
            break;
        }
        candidates.clear();
        let p = points[current as usize];
        grid.for_each_within(points, p, radius, |j, _| {
            if open[j as usize] {
                candidates.push((j, 0));
            }
        });
        if candidates.is_empty() {
            current = nearest_open(points, grid, &open, &open_in_cell, p);
            jumps += 1;
            continue;
        }
        for c in candidates.iter_mut() {
            let mut free = 0;
            grid.for_each_within(points, points[c.0 as usize], radius, |j, _| {
                free += open[j as usize] as u32;
            });
            c.1 = free;
        }
        let fewest = candidates.iter().map(|c| c.1).min().unwrap_or(0);
        candidates.retain(|c| c.1 == fewest);
        current = candidates[rng.random_range(0..candidates.len())].0;
    }
    Chain { order, jumps }
}

/// The open bead nearest to `p`, searched ring by ring through the grid.
fn nearest_open(
    points: &[Vec3A],
    grid: &BeadGrid,
    open: &[bool],
    open_in_cell: &[u32],
    p: Vec3A,
) -> u32 {
    let center = grid.cell_coords(p);
    let mut best: Option<(f32, u32)> = None;
    let mut found_ring = None;
    for ring in 0..=grid.max_ring() {
        grid.ring_cells(center, ring, |cell| {
            if open_in_cell[cell] == 0 {
                return;
            }
            for &j in grid.items(cell) {
                if open[j as usize] {
                    let d2 = points[j as usize].distance_squared(p);
                    if best.is_none_or(|(b, bj)| d2 < b || (d2 == b && j < bj)) {
                        best = Some((d2, j));
                    }
                }
            }
        });
        // A bead in the next ring can still be nearer than one found in this ring.
        match found_ring {
            Some(r) if ring > r => break,
            None if best.is_some() => found_ring = Some(ring),
            _ => {}
        }
    }
    best.map(|(_, j)| j).unwrap_or(0)
}
