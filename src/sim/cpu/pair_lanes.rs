//! The liquid pair pressure's density and force passes ([`super::liquid_pairs`]) in lanes:
//! `N` beads at once (sixteen with AVX-512, eight with AVX2), written over the lane types of
//! [`super::lanes`].
//!
//! The beads are taken in the binning's bucket order, `N` at a time, one a lane: a group of beads
//! from one cell, or from two neighbouring cells along x. The group's candidates are the beads of
//! the cells around them, in nine runs along x (the scalar path's order), less those farther than h
//! from the box of the group's beads, which none of them can reach (the rounded distance to a bead
//! in the box is never below the rounded distance to the box: rounding is monotonic); they are
//! gathered once per group and step ([`Simd::compress_idx`]), by the density pass, each with the
//! lanes it may count for (those of the cells next to its own, less its own lane), and kept for the
//! force pass with their distances to the lanes' beads (the density pass's roots, the same bits the
//! force pass would take). Every lane then takes the candidates one after another and adds those
//! within h to its sums, in that order: the order the scalar path visits them in, so every bead's
//! sums, and so its densities and forces, are the scalar path's bit for bit, and each bead's result
//! is its own, whatever chunk or thread computed it.

use glam::{IVec3, Vec3A};

use super::lanes::{Kernel, Simd, all_lanes, dot, splat3, sub3};
use super::liquid_pairs::PairConstants;

/// Lanes of padding after the sorted arrays, so that a load of `N` <= 16 from any entry
/// stays in them.
pub(super) const PAD: usize = 16;

/// The binned beads as the lanes read them.
#[derive(Clone, Copy)]
pub(super) struct Sorted<'a> {
    /// x, y and z of the beads in bucket order, each with [`PAD`] more at the end, and the
    /// same as one vector an entry (the fourth lane is not read).
    pub xyz: [&'a [f32]; 3],
    pub xyzw: &'a [glam::Vec4],
    /// Each entry's cell, and its x as a float (exact), with [`PAD`] more at the end.
    pub cell: &'a [IVec3],
    pub cell_x: &'a [f32],
    /// The buckets' first entries (the dense box's cells, x fastest).
    pub start: &'a [u32],
    /// The box's first cell and its cells per axis.
    pub lo: IVec3,
    pub dims: [i32; 3],
    /// The kernel's reach.
    pub h: f32,
}

impl Sorted<'_> {
    #[inline(always)]
    fn bucket(&self, c: IVec3) -> usize {
        let u = c.wrapping_sub(self.lo);
        (u.x + self.dims[0] * (u.y + self.dims[1] * u.z)) as usize
    }

    /// The group of entries from `k`: up to `n` entries before `end`, of the cell of entry
    /// `k` and the next cell along x; returns its end and the box of its positions.
    #[inline(always)]
    fn group(&self, k: usize, end: usize, n: usize) -> (usize, [f32; 3], [f32; 3]) {
        // The next cell along x is the next bucket (the box has a cell to spare on each
        // side), so the two cells' entries end where the bucket after them starts.
        let b = self.bucket(self.cell[k]);
        let e = (self.start[b + 2] as usize).min(end).min(k + n);
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for k in k..e {
            for ax in 0..3 {
                let v = self.xyz[ax][k];
                lo[ax] = lo[ax].min(v);
                hi[ax] = hi[ax].max(v);
            }
        }
        (e, lo, hi)
    }

    /// The nine runs of entries around the cells `c.x..=x1` of a row (from the cell before
    /// `c` to the cell after `x1` along x each), in the scalar path's order: z, then y.
    #[inline(always)]
    fn runs(&self, c: IVec3, x1: i32) -> [(usize, usize); 9] {
        std::array::from_fn(|r| {
            let (dy, dz) = (r as i32 % 3 - 1, r as i32 / 3 - 1);
            let a = self.bucket(IVec3::new(c.x.wrapping_sub(1), c.y + dy, c.z + dz));
            let b = self.bucket(IVec3::new(x1.wrapping_add(1), c.y + dy, c.z + dz));
            (self.start[a] as usize, self.start[b + 1] as usize)
        })
    }
}

/// A chunk's groups and their candidates, kept between steps: the density pass gathers them
/// and the force pass reads them again.
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch {
    /// Each group's first and end entries, and where its candidates start and end.
    groups: Vec<[u32; 4]>,
    /// The lanes each candidate counts for, and its entry (the arrays may run past the last
    /// group's candidates).
    lanes: Vec<u32>,
    entry: Vec<u32>,
    /// The distance from each kept candidate to each lane's bead, `N` a candidate (the
    /// density pass's roots, which the force pass would take again).
    len: Vec<f32>,
}

/// `N` floats of `v` from `at`.
#[inline(always)]
fn at<const N: usize>(v: &[f32], at: usize) -> &[f32; N] {
    v[at..at + N].try_into().expect("N floats")
}

/// Gathers the candidates of the group of entries `g0..g1` (in the lanes from 0), whose
/// positions lie in the box `lo..hi`, into `scratch` from its `used`-th candidate, each with
/// the lanes it may count for and its entry; returns how many.
#[inline(always)]
fn candidates<const N: usize, S: Simd<N>>(
    s: S,
    t: &Sorted,
    (g0, g1): (usize, usize),
    (lo, hi): ([f32; 3], [f32; 3]),
    scratch: &mut Scratch,
    used: usize,
) -> usize {
    let (c, x1) = (t.cell[g0], t.cell[g1 - 1].x);
    let runs = t.runs(c, x1);
    let most = used + runs.iter().map(|(a, b)| b - a).sum::<usize>() + N;
    for v in [&mut scratch.lanes, &mut scratch.entry] {
        if v.len() < most {
            v.resize(most, 0);
        }
    }
    let (cl, ce) = (&mut scratch.lanes[..], &mut scratch.entry[..]);
    let h2 = s.splat(t.h * t.h);
    let zero = s.splat(0.0);
    let (blo, bhi) = (
        splat3(s, Vec3A::from_array(lo)),
        splat3(s, Vec3A::from_array(hi)),
    );
    // The lanes a candidate counts for: those of the cells next to its own along x (the
    // group's first cell's lanes, its second's, or all).
    let all = all_lanes(g1 - g0);
    let first = (g0..g1)
        .filter(|&k| t.cell[k].x == c.x)
        .fold(0, |m, k| m | 1 << (k - g0));
    let (before, after) = (s.splat(c.x as f32), s.splat((c.x + 1) as f32));
    let lanes = |m: u32| s.load_idx(&[m; N]);
    let (all_i, first_i, second_i) = (lanes(all), lanes(first), lanes(all & !first));
    let mut n = used;
    let mut own = 0;
    for (run, (a, b)) in runs.into_iter().enumerate() {
        if run == 4 {
            own = n;
        }
        // At least two chunks of `N` a run (a run is three cells' beads, rarely more than
        // two chunks): the count the loop takes is then the same run after run, so its
        // branch is not mispredicted; a chunk past the run's end keeps nothing.
        for c in 0..(b - a).div_ceil(N).max(2) {
            let base = (a + c * N).min(b);
            let x = [
                s.load(at(t.xyz[0], base)),
                s.load(at(t.xyz[1], base)),
                s.load(at(t.xyz[2], base)),
            ];
            let mut d = [zero; 3];
            for ax in 0..3 {
                d[ax] = s.max(s.max(s.sub(blo[ax], x[ax]), s.sub(x[ax], bhi[ax])), zero);
            }
            let keep = all_lanes((b - base).min(N)) & s.bits(s.lt(dot(s, &d, &d), h2));
            // Without a branch on `keep` (none kept writes past the kept ones only).
            let cell_x = s.load(at(t.cell_x, base));
            let m = s.select_idx(
                s.bits(s.lt(cell_x, before)),
                first_i,
                s.select_idx(s.bits(s.gt(cell_x, after)), second_i, all_i),
            );
            s.compress_idx(keep, m, &mut cl[n..]);
            s.compress_idx(keep, s.own(base), &mut ce[n..]);
            if run == 4 {
                // The run's kept entries before the group's own.
                own += (keep & all_lanes(g0.saturating_sub(base).min(N))).count_ones() as usize;
            }
            n += keep.count_ones() as usize;
        }
    }
    // The group's own entries are all kept (they lie in its box), in their order from `own`:
    // none counts for its own lane.
    for l in 0..g1 - g0 {
        cl[own + l] &= !(1 << l);
    }
    n - used
}

/// The density pass over the entries `k0..k0 + out.len()`: each entry's ρ and ρⁿ, and its
/// pressure and near-pressure with its material's constants; the groups and candidates go
/// to `scratch`, for [`Forces`].
pub(super) struct Densities<'a, S, const N: usize> {
    pub s: S,
    pub sorted: Sorted<'a>,
    pub k0: usize,
    pub out: &'a mut [[f32; 2]],
    pub pressure: &'a mut [f32],
    pub near: &'a mut [f32],
    /// Each entry's bead.
    pub bead: &'a [u32],
    pub material: &'a [u8],
    pub c: &'a PairConstants,
    pub scratch: &'a mut Scratch,
}

impl<const N: usize, S: Simd<N>> Kernel for Densities<'_, S, N> {
    type Out = ();
    #[inline(always)]
    fn run(self) {
        let Densities {
            s,
            sorted: t,
            k0,
            out,
            pressure,
            near,
            bead,
            material,
            c,
            scratch,
        } = self;
        let h = t.h;
        let (h2, inv_h, one, zero) = (s.splat(h * h), s.splat(1.0 / h), s.splat(1.0), s.splat(0.0));
        let end = k0 + out.len();
        scratch.groups.clear();
        let mut used = 0;
        let mut k = k0;
        while k < end {
            let (g1, lo, hi) = t.group(k, end, N);
            let n = candidates(s, &t, (k, g1), (lo, hi), scratch, used);
            let r = used..used + n;
            let (lanes, entry) = (&mut scratch.lanes[r.clone()], &mut scratch.entry[r]);
            let xi = [
                s.load(at(t.xyz[0], k)),
                s.load(at(t.xyz[1], k)),
                s.load(at(t.xyz[2], k)),
            ];
            let (mut rho, mut rho_near) = (zero, zero);
            let most = (used + n) * N;
            if scratch.len.len() < most {
                scratch.len.resize(most, 0.0);
            }
            let lens = &mut scratch.len[used * N..most];
            // The candidates that have a force on some lane, with those lanes and their
            // distances, are kept for the force pass (in their order, over the ones read).
            let mut kept = 0;
            for t_ in 0..n {
                let (m, e) = (lanes[t_], entry[t_]);
                let x = t.xyzw[e as usize];
                let xj = [s.splat(x.x), s.splat(x.y), s.splat(x.z)];
                let r = sub3(s, &xi, &xj);
                let d2 = dot(s, &r, &r);
                let near_bits = m & s.bits(s.lt(d2, h2));
                let pushed = near_bits & s.bits(s.gt(d2, zero));
                let len = s.sqrt(d2);
                // Written for every candidate, kept or not (the next one overwrites those
                // not kept).
                let at: &mut [f32; N] = (&mut lens[kept * N..kept * N + N])
                    .try_into()
                    .expect("N lengths");
                *at = s.store(len);
                (lanes[kept], entry[kept]) = (pushed, e);
                kept += (pushed != 0) as usize;
                let hit = s.mask(near_bits);
                let q = s.sub(one, s.mul(len, inv_h));
                let q2 = s.mul(q, q);
                rho = s.select(hit, s.add(rho, q2), rho);
                rho_near = s.select(hit, s.add(rho_near, s.mul(q2, q)), rho_near);
            }
            scratch
                .groups
                .push([k, g1, used, used + kept].map(|v| v as u32));
            used += kept;
            let (rho, rho_near) = (s.store(rho), s.store(rho_near));
            for (l, kk) in (k..g1).enumerate() {
                let o = kk - k0;
                out[o] = [rho[l], rho_near[l]];
                let mat = material[bead[kk] as usize] as usize;
                pressure[o] = c.pressure[mat] * (rho[l] - c.rest[mat]);
                near[o] = c.near[mat] * rho_near[l];
            }
            k = g1;
        }
    }
}

/// The force pass over the entries `k0..k0 + out.len()`, from every entry's pressures, over
/// the groups and candidates [`Densities`] left in `scratch` for the same entries.
pub(super) struct Forces<'a, S, const N: usize> {
    pub s: S,
    pub sorted: Sorted<'a>,
    pub k0: usize,
    pub out: &'a mut [Vec3A],
    /// Every entry's pressure and near-pressure, each with [`PAD`] more at the end.
    pub pn: [&'a [f32]; 2],
    pub scratch: &'a Scratch,
}

impl<const N: usize, S: Simd<N>> Kernel for Forces<'_, S, N> {
    type Out = ();
    #[inline(always)]
    fn run(self) {
        let Forces {
            s,
            sorted: t,
            k0,
            out,
            pn,
            scratch,
        } = self;
        let h = t.h;
        let (inv_h, one, zero, half) = (s.splat(1.0 / h), s.splat(1.0), s.splat(0.0), s.splat(0.5));
        let [pressure, near] = pn;
        for &[g0, g1, c0, c1] in &scratch.groups {
            let (k, g1) = (g0 as usize, g1 as usize);
            let r = c0 as usize..c1 as usize;
            let lens = &scratch.len[r.start * N..r.end * N];
            let (lanes, entry) = (&scratch.lanes[r.clone()], &scratch.entry[r]);
            let xi = [
                s.load(at(t.xyz[0], k)),
                s.load(at(t.xyz[1], k)),
                s.load(at(t.xyz[2], k)),
            ];
            let (pi, ni) = (s.load(at(pressure, k)), s.load(at(near, k)));
            let mut sum = [zero; 3];
            for ((&m, &e), len) in lanes.iter().zip(entry).zip(lens.chunks_exact(N)) {
                let e = e as usize;
                let x = t.xyzw[e];
                let xj = [s.splat(x.x), s.splat(x.y), s.splat(x.z)];
                let r = sub3(s, &xi, &xj);
                // The density pass's neighbours, less those at the bead's own place (no
                // direction: the scalar path skips them), as it found them, and their
                // distances.
                let hit = s.mask(m);
                let len = s.load(len.try_into().expect("N lengths"));
                let inv_len = s.div(one, len);
                let q = s.sub(one, s.mul(len, inv_h));
                let push = s.add(
                    s.mul(s.mul(half, s.add(pi, s.splat(pressure[e]))), q),
                    s.mul(s.mul(half, s.add(ni, s.splat(near[e]))), s.mul(q, q)),
                );
                let scale = s.mul(push, inv_len);
                for ax in 0..3 {
                    sum[ax] = s.select(hit, s.add(sum[ax], s.mul(r[ax], scale)), sum[ax]);
                }
            }
            let mut f = [Vec3A::ZERO; N];
            s.store3(&sum, &mut f);
            out[k - k0..g1 - k0].copy_from_slice(&f[..g1 - k]);
        }
    }
}
