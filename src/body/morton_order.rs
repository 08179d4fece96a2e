//! Renumbering beads along a Morton (Z-order) curve, so spring partners sit near each other
//! in memory and the solver's neighbour gather mostly hits cache.

use glam::Vec3A;

/// Spreads the low 10 bits of `v` to every third bit.
fn spread(mut v: u32) -> u32 {
    v &= 0x3ff;
    v = (v | (v << 16)) & 0x0300_00ff;
    v = (v | (v << 8)) & 0x0300_f00f;
    v = (v | (v << 4)) & 0x030c_30c3;
    v = (v | (v << 2)) & 0x0924_9249;
    v
}

/// The permutation `order[new] = old` that sorts the points along a Morton curve.
pub fn order(points: &[Vec3A]) -> Vec<u32> {
    let (lo, hi) = points.iter().fold(
        (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let scale = 1023.0 / (hi - lo).max_element().max(f32::MIN_POSITIVE);
    let mut keyed: Vec<(u32, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = ((*p - lo) * scale).as_uvec3();
            (
                spread(q.x) | (spread(q.y) << 1) | (spread(q.z) << 2),
                i as u32,
            )
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn spread_interleaves() {
        assert_eq!(super::spread(0b111), 0b1001001);
        let o = super::order(&[glam::Vec3A::ONE, glam::Vec3A::ZERO, glam::Vec3A::X]);
        assert_eq!(o, vec![1, 2, 0]);
    }
}
