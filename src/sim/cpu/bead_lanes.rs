//! The fused step's bead pass for sixteen beads of one material at once, written over the
//! sixteen-lane types of [`super::lanes`]: each lane does the operations of the scalar bead
//! loop in its order (`acceleration_with_pressure`, the integrator's `update`; the pressure
//! is sampled per bead, as there; a bead that touches an obstacle is resolved by
//! [`obstacles::resolve`] itself), so it gives the scalar result bit for bit.

use glam::Vec3A;

use super::lanes::{Kernel, Simd, V3, add3, all_lanes, dot, finite_bits, scale3, splat3, sub3};
use super::liquid_pairs::PairForces;
use super::obstacles;
use crate::model::grid::{GridSpec, ScaledBounds};
use crate::model::{FloorObstacle, SphereObstacle};
use crate::sim::blowup_guard::ChunkMeasure;

/// [`GridSpec::locate`] of `N` beads at `p`, lane by lane (keep the two in step): the lower
/// corner's index, the lanes it locates, and the offsets in cells (the index and offsets of
/// the other lanes mean nothing).
///
/// It takes the cells in floats: for |u| < 1e6 cells, `floor(u * 64) - 32` and its floor
/// over 64 are exact in `f32`, so they are the grid's integers; and the indices of the
/// lanes inside are below `grid::MAX_CELLS` (2^22), also exact.
#[inline(always)]
pub(super) fn locate<const N: usize, S: Simd<N>>(
    s: S,
    grid: &GridSpec,
    p: &V3<S, N>,
) -> (S::I, u32, V3<S, N>) {
    let origin = grid.origin_m.to_array();
    let inv = s.splat(grid.inv_cell_m);
    let (far, near) = (s.splat(1e6), s.splat(-1e6));
    let (sixty_four, thirty_two) = (s.splat(64.0), s.splat(32.0));
    let one = s.splat(1.0);
    let mut inside = all_lanes(N);
    let mut u = [s.splat(0.0); 3];
    let mut c = [s.splat(0.0); 3];
    let mut v = [s.splat(0.0); 3];
    for a in 0..3 {
        u[a] = s.mul(s.sub(p[a], s.splat(origin[a])), inv);
        // Within ±1e6 cells (NaN is not), then the cell floor((floor(u * 64) - 32) / 64).
        inside &= s.bits(s.lt(u[a], far)) & s.bits(s.gt(u[a], near));
        let vi = s.sub(s.floor(s.mul(u[a], sixty_four)), thirty_two);
        c[a] = s.floor(s.mul(vi, s.splat(1.0 / 64.0)));
        v[a] = vi;
        // In the grid's interior: 1 <= c < dims - 2.
        let end = s.splat((grid.dims[a] as i32 - 2) as f32);
        inside &= s.bits(s.le(one, c[a])) & s.bits(s.lt(c[a], end));
    }
    let [_, sy, sz] = grid.strides();
    let index = s.add(
        c[0],
        s.add(
            s.mul(c[1], s.splat(sy as f32)),
            s.mul(c[2], s.splat(sz as f32)),
        ),
    );
    // The splat's quantised offsets, (vi - 64 c) / 64, exact in f32 as the grid's.
    let sixty_fourth = s.splat(1.0 / 64.0);
    // Written out, not `[0, 1, 2].map(..)`: a closure here does not inherit the kernel's
    // target features, so its lane operations became calls.
    let mut frac = [s.splat(0.0); 3];
    for a in 0..3 {
        frac[a] = s.mul(s.sub(v[a], s.mul(c[a], sixty_four)), sixty_fourth);
    }
    (s.to_idx(index), inside, frac)
}

/// `a.lerp(b, t)` = a * (1 - t) + b * t, component by component, as glam's.
#[inline(always)]
fn lerp<const N: usize, S: Simd<N>>(s: S, a: &V3<S, N>, b: &V3<S, N>, t: S::F) -> V3<S, N> {
    let r = s.sub(s.splat(1.0), t);
    [
        s.add(s.mul(a[0], r), s.mul(b[0], t)),
        s.add(s.mul(a[1], r), s.mul(b[1], t)),
        s.add(s.mul(a[2], r), s.mul(b[2], t)),
    ]
}

/// The trilinear sample of `field` at the located lanes (`histogram_pressure::trilinear`,
/// lane by lane).
#[inline(always)]
fn trilinear<const N: usize, S: Simd<N>>(
    s: S,
    grid: &GridSpec,
    field: &[Vec3A],
    (base, inside, f): (S::I, u32, &V3<S, N>),
) -> V3<S, N> {
    let o = grid.corner_offsets();
    let mut g = [[s.splat(0.0); 3]; 8];
    for k in 0..8 {
        g[k] = s.gather3_masked(field, s.add_idx(base, o[k] as u32), inside);
    }
    let x00 = lerp(s, &g[0], &g[1], f[0]);
    let x10 = lerp(s, &g[2], &g[3], f[0]);
    let x01 = lerp(s, &g[4], &g[5], f[0]);
    let x11 = lerp(s, &g[6], &g[7], f[0]);
    let y0 = lerp(s, &x00, &x10, f[1]);
    let y1 = lerp(s, &x01, &x11, f[1]);
    lerp(s, &y0, &y1, f[2])
}

/// `pressure_force` of `N` beads at `p` (zero for a bead outside the grid), with the liquid
/// viscosity's `(flow - v) mu` added where `viscosity` gives the cells' flow and mu, as
/// the term table adds it (the viscosity joins the pressure's sample, `sim/terms.rs`). (No closures here: one that LLVM does not
/// inline leaves its operations calls.)
#[inline(always)]
fn pressure<const N: usize, S: Simd<N>>(
    s: S,
    grid: &GridSpec,
    gradient: &[Vec3A],
    pressure_n_m: f32,
    viscosity: Option<(&[Vec3A], f32)>,
    p: &V3<S, N>,
    v: &V3<S, N>,
) -> V3<S, N> {
    let (base, inside, f) = locate(s, grid, p);
    let r = trilinear(s, grid, gradient, (base, inside, &f));
    let k = s.splat(-pressure_n_m);
    let mut force = scale3(s, &r, k);
    if let Some((flow, mu)) = viscosity {
        let u = trilinear(s, grid, flow, (base, inside, &f));
        force = add3(s, &force, &scale3(s, &sub3(s, &u, v), s.splat(mu)));
    }
    // An outside bead's pressure is zero, as the scalar path's.
    let (inside, zero) = (s.mask(inside), s.splat(0.0));
    [
        s.select(inside, force[0], zero),
        s.select(inside, force[1], zero),
        s.select(inside, force[2], zero),
    ]
}

/// What every block of the pass shares.
pub(super) struct Block<'a> {
    pub pos: &'a [Vec3A],
    pub vel: &'a [Vec3A],
    pub h: f32,
    pub symplectic: bool,
    pub sphere: Option<&'a SphereObstacle>,
    pub floor: Option<&'a FloorObstacle>,
    pub measure: bool,
    pub mass: f32,
    pub inv_mass: f32,
    /// Gravity times the mass, as the scalar path computes it.
    pub gravity_force: Vec3A,
    pub drag: f32,
    /// The histogram's grid and gradient and the pressure coefficient, where the scene has
    /// pressure.
    pub pressure: Option<(&'a GridSpec, &'a [Vec3A], f32)>,
    /// The cells' flow and the material's viscosity, where the liquid viscosity is on (with
    /// the pressure).
    pub viscosity: Option<(&'a [Vec3A], f32)>,
    /// The liquid's pair forces, where a material has them.
    pub pairs: Option<PairForces<'a>>,
    /// 1 / cell, to take the new positions' [`ScaledBounds`] where there is a histogram.
    pub inv_cell: f32,
}

/// [`ScaledBounds`] lane by lane (x, y, z of lo, then of hi), over blocks of sixteen.
#[derive(Clone, Copy)]
pub(super) struct LaneBounds([[f32; 16]; 6]);

impl Default for LaneBounds {
    fn default() -> Self {
        let (lo, hi) = ([f32::INFINITY; 16], [f32::NEG_INFINITY; 16]);
        Self([lo, lo, lo, hi, hi, hi])
    }
}

impl LaneBounds {
    /// The bounds over every lane.
    pub(super) fn reduce(&self) -> ScaledBounds {
        let [lx, ly, lz, hx, hy, hz] = &self.0;
        (0..16).fold(ScaledBounds::default(), |b, l| {
            b.join(ScaledBounds {
                lo: Vec3A::new(lx[l], ly[l], lz[l]),
                hi: Vec3A::new(hx[l], hy[l], hz[l]),
            })
        })
    }
}

/// How many blocks ahead the pass prefetches its beads and forces (the hardware's own
/// prefetch fell behind; see `doc/decisions.md`).
const PREFETCH_BLOCKS: usize = 8;

impl Block<'_> {
    /// Advances beads i0..i0+16 into `xs[..16]`, `vs[..16]` and adds them to `m`; `vs` holds
    /// their spring forces until then.
    #[inline(always)]
    pub(super) fn advance<S: Simd<16>>(
        &self,
        s: S,
        i0: usize,
        xs: &mut [Vec3A],
        vs: &mut [Vec3A],
        m: &mut ChunkMeasure,
        bounds: &mut LaneBounds,
    ) {
        let ahead = 16 * PREFETCH_BLOCKS;
        for p in [
            self.pos.as_ptr().wrapping_add(i0 + ahead),
            self.vel.as_ptr().wrapping_add(i0 + ahead),
            vs.as_ptr().wrapping_add(ahead),
        ] {
            // Sixteen beads are four lines of each array.
            for line in 0..4 {
                s.prefetch(p.cast::<u8>().wrapping_add(64 * line));
            }
        }
        let (mut x, mut v) = (s.load3(&self.pos[i0..]), s.load3(&self.vel[i0..]));
        // The term table's sum (`terms::force_sum`): ((((f + pair) + (p + viscosity)) + g m)
        // - v drag) / m, term by term.
        let mut f = s.load3(vs);
        if let Some(pairs) = self.pairs {
            let p = match pairs {
                PairForces::Beads(force) => s.load3(&force[i0..]),
                PairForces::Entries { force, entry } => {
                    let at: &[u32; 16] = entry[i0..i0 + 16].try_into().expect("sixteen beads");
                    s.gather3(force, s.load_idx(at))
                }
            };
            f = add3(s, &f, &p);
        }
        if let Some((grid, gradient, k)) = self.pressure {
            f = add3(
                s,
                &f,
                &pressure(s, grid, gradient, k, self.viscosity, &x, &v),
            );
        }
        f = add3(s, &f, &splat3(s, self.gravity_force));
        f = sub3(s, &f, &scale3(s, &v, s.splat(self.drag)));
        let a = scale3(s, &f, s.splat(self.inv_mass));
        let h = s.splat(self.h);
        if self.symplectic {
            v = add3(s, &v, &scale3(s, &a, h));
            x = add3(s, &x, &scale3(s, &v, h));
        } else {
            x = add3(s, &x, &scale3(s, &v, h));
            v = add3(s, &v, &scale3(s, &a, h));
        }
        // The lanes that touch an obstacle, as `obstacles::resolve` tests them.
        let mut touching = 0;
        if let Some(sp) = self.sphere {
            let d = sub3(s, &x, &splat3(s, sp.center_m));
            let r2 = dot(s, &d, &d);
            touching |= s.bits(s.le(r2, s.splat(sp.radius_m * sp.radius_m)));
        }
        if let Some(fl) = self.floor {
            touching |= s.bits(s.le(x[1], s.splat(fl.height_m)));
        }
        let v2 = dot(s, &v, &v);
        let finite = finite_bits(s, &x) & finite_bits(s, &v);
        s.store3(&x, xs);
        s.store3(&v, vs);
        if touching != 0 {
            for l in (0..16).filter(|l| touching & (1 << l) != 0) {
                obstacles::resolve(&mut xs[l], &mut vs[l], self.sphere, self.floor);
            }
        }
        if self.pressure.is_some() {
            // ScaledBounds::add of the new positions, lane by lane.
            let at = if touching != 0 { s.load3(xs) } else { x };
            let c = scale3(s, &at, s.splat(self.inv_cell));
            let (far, near) = (s.splat(1e6), s.splat(-1e6));
            let mut ok = all_lanes(16);
            for c in c {
                ok &= s.bits(s.lt(c, far)) & s.bits(s.gt(c, near));
            }
            let ok = s.mask(ok);
            for (a, c) in c.into_iter().enumerate() {
                let (lo, hi) = (s.load(&bounds.0[a]), s.load(&bounds.0[3 + a]));
                bounds.0[a] = s.store(s.select(ok, s.min(lo, c), lo));
                bounds.0[3 + a] = s.store(s.select(ok, s.max(hi, c), hi));
            }
        }
        if !self.measure {
            return;
        }
        if touching != 0 {
            // Lane l is the chunk's bead k with k % 16 == l (blocks start at multiples of 16
            // in the chunk).
            for (l, (x, v)) in xs[..16].iter().zip(&vs[..16]).enumerate() {
                m.add(l, *x, *v, self.mass);
            }
        } else {
            m.add_sixteen(&s.store(v2), finite == all_lanes(16), self.mass);
        }
    }
}

/// The blocks of sixteen of a chunk of the bead pass, as a [`Kernel`]: beads from `i0`,
/// new states into `xs`, `vs` (which hold the spring forces until then); returns how many
/// beads it advanced (the rest are left to the scalar loop).
pub(super) struct Blocks<'a, 'b, S> {
    pub s: S,
    pub block: &'a Block<'b>,
    pub i0: usize,
    pub xs: &'a mut [Vec3A],
    pub vs: &'a mut [Vec3A],
    pub m: &'a mut ChunkMeasure,
    pub bounds: &'a mut LaneBounds,
}

impl<S: Simd<16>> Kernel for Blocks<'_, '_, S> {
    type Out = usize;
    #[inline(always)]
    fn run(self) -> usize {
        let Blocks {
            s,
            block,
            i0,
            xs,
            vs,
            m,
            bounds,
        } = self;
        let mut k = 0;
        while xs.len() - k >= 16 {
            let (x16, v16) = (&mut xs[k..k + 16], &mut vs[k..k + 16]);
            block.advance(s, i0 + k, x16, v16, m, bounds);
            k += 16;
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;
    use crate::sim::cpu::lanes::{self, Closure, Packed16, Visit};

    /// The lanes locate beads as `GridSpec::locate` does: the same lanes inside, the same
    /// corner indices and the same offsets, bit for bit, with beads near the grid's edges,
    /// outside it and not finite.
    fn locate_as_the_grid_does<const N: usize, S: Simd<N>>(s: S) {
        let size = Vec3A::new(0.2, 0.15, 0.1);
        let grid = GridSpec::covering(Vec3A::ZERO, size, 0.01);
        let mut pos = crate::model::grid::scattered_points(Vec3A::ZERO, size, 0.03, 4096, 11);
        pos[5] = Vec3A::NAN;
        pos[17] = Vec3A::new(f32::INFINITY, 0.0, 0.0);
        pos[40] = Vec3A::new(0.0, -1e30, 0.0);
        pos[41] = Vec3A::splat(3e4);
        let (mut inside, mut outside) = (0, 0);
        s.vectorize(Closure(|| {
            for block in pos.chunks_exact(N) {
                let (index, lanes, frac) = locate(s, &grid, &s.load3(block));
                let index = s.idx_array(index);
                let mut f = [Vec3A::ZERO; N];
                s.store3(&frac, &mut f);
                for (l, p) in block.iter().enumerate() {
                    match grid.locate(*p) {
                        Some((cell, _, fl)) => {
                            inside += 1;
                            assert!(lanes & (1 << l) != 0, "{p} not located");
                            assert_eq!(index[l] as usize, cell, "{p}");
                            assert_eq!(
                                f[l].to_array().map(f32::to_bits),
                                fl.to_array().map(f32::to_bits),
                                "{p}"
                            );
                        }
                        None => {
                            outside += 1;
                            assert!(lanes & (1 << l) == 0, "{p} located outside the grid");
                        }
                    }
                }
            }
        }));
        assert!(
            inside > 1000 && outside > 500,
            "{inside} inside, {outside} outside"
        );
    }

    struct Locate;

    impl Visit for Locate {
        type Out = ();
        fn sixteen<S: Packed16>(self, s: S) {
            locate_as_the_grid_does(s);
        }
        fn eight<S: Simd<8>>(self, s: S) {
            locate_as_the_grid_does(s);
        }
        fn four<S: Simd<4>>(self, s: S) {
            locate_as_the_grid_does(s);
        }
    }

    #[test]
    fn every_lane_type_this_cpu_runs_locates_as_the_grid_does() {
        use lanes::Width::*;
        for width in [Avx512, Avx2x2, Avx2, Four, Portable16] {
            lanes::visit(width, Locate);
        }
    }
}
