//! What a demo's event did, measured on its beads, so that one scene at two bead counts can
//! be compared: the poke's travel and the beads it threw, the egg's fried-egg shape.
//! The tests (tests/resolution.rs) and `bench convergence` read these.

use glam::{Vec2, Vec3A};

use crate::session::{FrameSink, Session};

/// The mass-weighted centre of the beads, m (every bead weighs the same within a material;
/// the centroid of positions is what a picture shows).
pub fn centroid(pos: &[Vec3A]) -> Vec3A {
    if pos.is_empty() {
        return Vec3A::ZERO;
    }
    pos.iter().copied().sum::<Vec3A>() / pos.len() as f32
}

/// The `q` quantile (0 to 1) of `v`, NaN for none.
pub fn quantile(mut v: Vec<f32>, q: f64) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// How a poke ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PokeOutcome {
    /// Distance between the body's centroid at the first and the last frame, m.
    pub centroid_travel_m: f32,
    /// The 99th percentile of the beads' speeds at the last frame, m/s.
    pub p99_speed_m_s: f32,
    /// The largest force the sphere took from the body at any frame of the run, N (the
    /// normal forces that hold the beads touching it against the body's own forces:
    /// `bench::convergence::sphere_force_n`; 0 without a sphere).
    pub peak_sphere_force_n: f32,
    /// The share of the body's springs cut by the end: how much the sphere tore.
    pub springs_cut_share: f32,
}

/// Plays a session to its end and says how the poke went.
pub fn play_poke(session: &mut Session, frames: u64) -> anyhow::Result<PokeOutcome> {
    Ok(super::convergence::play_poke_with_force(session, frames)?.0)
}

/// A sink that keeps nothing.
pub struct Nothing;

impl FrameSink for Nothing {
    fn frame(&mut self, _session: &mut Session) -> anyhow::Result<()> {
        Ok(())
    }
}

/// How a dropped egg lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EggShape {
    /// Share of the white's beads more than 1 m from the yolk's centroid or higher than
    /// 0.3 m (thrown off, not spread).
    pub thrown_share: f64,
    /// Share of the cells (of two bead spacings) of the disc that holds 80 % of the white,
    /// seen from above, that hold no bead: the sheet's holes.
    pub hole_share: f64,
    /// Radius of that disc, m.
    pub disc_radius_m: f32,
    /// The yolk's centroid height above the white's, m (positive: on top).
    pub yolk_above_m: f32,
    /// Share of the yolk's beads within 0.3 m of the yolk's centroid (a round yolk, not
    /// smeared).
    pub yolk_together_share: f64,
}

/// The shape of an egg: `white` and `yolk` are the materials' indices.
pub fn egg_shape(session: &Session, white: u8, yolk: u8) -> EggShape {
    let pos = &session.sim.state.pos;
    let mat = &session.body.material;
    let of = |m: u8| -> Vec<Vec3A> {
        pos.iter()
            .zip(mat)
            .filter(|&(_, &k)| k == m)
            .map(|(p, _)| *p)
            .collect()
    };
    let (w, y) = (of(white), of(yolk));
    let yc = centroid(&y);
    let wc = centroid(&w);
    let thrown = w
        .iter()
        .filter(|p| p.distance(yc) > 1.0 || p.y > 0.3)
        .count();
    let flat = |p: &Vec3A| Vec2::new(p.x, p.z);
    let centre = flat(&wc);
    let radii: Vec<f32> = w.iter().map(|p| flat(p).distance(centre)).collect();
    let r80 = quantile(radii, 0.8);
    let cell = 2.0 * session.body.spacing_m;
    let n = ((r80 / cell).ceil() as i64).clamp(1, 4096);
    let mut covered = std::collections::HashSet::new();
    for p in pos {
        let q = (flat(p) - centre) / cell;
        covered.insert((q.x.floor() as i64, q.y.floor() as i64));
    }
    let (mut inside, mut holes) = (0usize, 0usize);
    for i in -n..n {
        for j in -n..n {
            let c = Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * cell;
            if c.length() <= r80 {
                inside += 1;
                if !covered.contains(&(i, j)) {
                    holes += 1;
                }
            }
        }
    }
    let together = y.iter().filter(|p| p.distance(yc) <= 0.3).count();
    EggShape {
        thrown_share: thrown as f64 / w.len().max(1) as f64,
        hole_share: holes as f64 / inside.max(1) as f64,
        disc_radius_m: r80,
        yolk_above_m: yc.y - wc.y,
        yolk_together_share: together as f64 / y.len().max(1) as f64,
    }
}
