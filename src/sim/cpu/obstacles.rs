//! Stage `obstacles`: the solid sphere and the floor push beads out and take away the
//! velocity that points into them; the floor adds Coulomb friction.
//! CPU twin of `shaders/obstacles.wgsl`.

use glam::Vec3A;

use crate::model::{FloorObstacle, SphereObstacle};

/// Projects one bead out of the obstacles. (The fused step's sixteen-lane bead pass tests
/// "touching" as this does, `r2 <= radius²` and `y <= height`, and hands those beads here:
/// keep the tests in step.)
#[inline]
pub fn resolve(
    x: &mut Vec3A,
    v: &mut Vec3A,
    sphere: Option<&SphereObstacle>,
    floor: Option<&FloorObstacle>,
) {
    if let Some(s) = sphere {
        let d = *x - s.center_m;
        let r2 = d.length_squared();
        // On the surface counts as touching: a bead resting there must lose its inward speed.
        if r2 <= s.radius_m * s.radius_m {
            let r = r2.sqrt();
            // A bead at the exact centre is pushed straight up.
            let n = if r > 0.0 { d / r } else { Vec3A::Y };
            *x = s.center_m + n * s.radius_m;
            let rel = *v - s.velocity_m_per_s;
            let vn = rel.dot(n);
            if vn < 0.0 {
                *v -= n * vn;
            }
        }
    }
    if let Some(f) = floor
        && x.y <= f.height_m
    {
        x.y = f.height_m;
        if v.y < 0.0 {
            // Coulomb: the tangential speed drops by at most mu times the normal speed removed.
            let dn = -v.y;
            v.y = 0.0;
            let vt = Vec3A::new(v.x, 0.0, v.z);
            let speed = vt.length();
            if speed > 0.0 {
                let keep = (speed - f.friction * dn).max(0.0) / speed;
                v.x *= keep;
                v.z *= keep;
            }
        }
    }
}

/// Resolves every bead.
pub fn obstacles(
    pos: &mut [Vec3A],
    vel: &mut [Vec3A],
    sphere: Option<&SphereObstacle>,
    floor: Option<&FloorObstacle>,
) {
    use rayon::prelude::*;
    if sphere.is_none() && floor.is_none() {
        return;
    }
    pos.par_iter_mut()
        .zip(vel.par_iter_mut())
        .with_min_len(1024)
        .for_each(|(x, v)| resolve(x, v, sphere, floor));
}
