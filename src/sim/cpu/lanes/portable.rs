//! Lanes as arrays of `N` floats, one scalar operation a lane: every CPU runs them, and they
//! run the sixteen-lane kernels' logic where the CPU has no sixteen-lane registers (their
//! tests compare it with the scalar path bit for bit). Elsewhere than x86-64 the fused step
//! takes its four-lane kernel here.

use glam::Vec3A;

use super::{Kernel, Packed16, Simd};

/// `N` lanes, one scalar operation each.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Portable<const N: usize>;

impl<const N: usize> Simd<N> for Portable<N> {
    type F = [f32; N];
    type I = [u32; N];
    type At = [u32; N];
    type M = u32;

    #[inline(always)]
    fn vectorize<K: Kernel>(self, f: K) -> K::Out {
        f.run()
    }

    #[inline(always)]
    fn splat(self, x: f32) -> [f32; N] {
        [x; N]
    }
    #[inline(always)]
    fn add(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| a[l] + b[l])
    }
    #[inline(always)]
    fn sub(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| a[l] - b[l])
    }
    #[inline(always)]
    fn mul(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| a[l] * b[l])
    }
    #[inline(always)]
    fn div(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| a[l] / b[l])
    }
    #[inline(always)]
    fn sqrt(self, a: [f32; N]) -> [f32; N] {
        a.map(f32::sqrt)
    }
    #[inline(always)]
    fn abs(self, a: [f32; N]) -> [f32; N] {
        a.map(f32::abs)
    }
    #[inline(always)]
    fn floor(self, a: [f32; N]) -> [f32; N] {
        a.map(f32::floor)
    }
    #[inline(always)]
    fn min(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        // As x86's `minps` (and so glam's `Vec3A::min` there): `b` unless `a < b`.
        std::array::from_fn(|l| if a[l] < b[l] { a[l] } else { b[l] })
    }
    #[inline(always)]
    fn max(self, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| if a[l] > b[l] { a[l] } else { b[l] })
    }

    #[inline(always)]
    fn gt(self, a: [f32; N], b: [f32; N]) -> u32 {
        bits_of::<N>(|l| a[l] > b[l])
    }
    #[inline(always)]
    fn lt(self, a: [f32; N], b: [f32; N]) -> u32 {
        bits_of::<N>(|l| a[l] < b[l])
    }
    #[inline(always)]
    fn le(self, a: [f32; N], b: [f32; N]) -> u32 {
        bits_of::<N>(|l| a[l] <= b[l])
    }
    #[inline(always)]
    fn not_le(self, a: [f32; N], b: [f32; N]) -> u32 {
        bits_of::<N>(|l| a[l].partial_cmp(&b[l]).is_none_or(|o| o.is_gt()))
    }
    #[inline(always)]
    fn bits(self, m: u32) -> u32 {
        m
    }
    #[inline(always)]
    fn mask(self, bits: u32) -> u32 {
        bits & super::all_lanes(N)
    }
    #[inline(always)]
    fn select(self, m: u32, a: [f32; N], b: [f32; N]) -> [f32; N] {
        std::array::from_fn(|l| if m & (1 << l) != 0 { a[l] } else { b[l] })
    }

    #[inline(always)]
    fn load(self, v: &[f32; N]) -> [f32; N] {
        *v
    }
    #[inline(always)]
    fn store(self, v: [f32; N]) -> [f32; N] {
        v
    }
    #[inline(always)]
    fn load3(self, v: &[Vec3A]) -> [[f32; N]; 3] {
        let v = &v[..N];
        [
            std::array::from_fn(|l| v[l].x),
            std::array::from_fn(|l| v[l].y),
            std::array::from_fn(|l| v[l].z),
        ]
    }
    #[inline(always)]
    fn store3(self, v: &[[f32; N]; 3], out: &mut [Vec3A]) {
        for (l, o) in out[..N].iter_mut().enumerate() {
            *o = Vec3A::new(v[0][l], v[1][l], v[2][l]);
        }
    }

    #[inline(always)]
    fn load_idx(self, j: &[u32; N]) -> [u32; N] {
        *j
    }
    #[inline(always)]
    fn idx_array(self, j: [u32; N]) -> [u32; N] {
        j
    }
    #[inline(always)]
    fn own(self, i0: usize) -> [u32; N] {
        std::array::from_fn(|l| (i0 + l) as u32)
    }
    #[inline(always)]
    fn ne_bits(self, j: [u32; N], x: u32) -> u32 {
        bits_of::<N>(|l| j[l] != x)
    }
    #[inline(always)]
    fn select_idx(self, bits: u32, a: [u32; N], b: [u32; N]) -> [u32; N] {
        std::array::from_fn(|l| if bits & (1 << l) != 0 { a[l] } else { b[l] })
    }
    #[inline(always)]
    fn to_idx(self, a: [f32; N]) -> [u32; N] {
        a.map(|x| x as u32)
    }
    #[inline(always)]
    fn add_idx(self, a: [u32; N], k: u32) -> [u32; N] {
        a.map(|x| x.wrapping_add(k))
    }

    #[inline(always)]
    fn places(self, _len: usize, idx: [u32; N]) -> [u32; N] {
        idx
    }
    #[inline(always)]
    fn gather3_at(self, v: &[Vec3A], places: [u32; N]) -> [[f32; N]; 3] {
        self.gather3(v, places)
    }
    #[inline(always)]
    fn gather3(self, v: &[Vec3A], idx: [u32; N]) -> [[f32; N]; 3] {
        let p: [Vec3A; N] = idx.map(|j| v[j as usize]);
        self.load3(&p)
    }
    #[inline(always)]
    fn gather3_masked(self, v: &[Vec3A], idx: [u32; N], bits: u32) -> [[f32; N]; 3] {
        let p: [Vec3A; N] = std::array::from_fn(|l| {
            if bits & (1 << l) != 0 {
                v[idx[l] as usize]
            } else {
                Vec3A::ZERO
            }
        });
        self.load3(&p)
    }
}

impl Packed16 for Portable<16> {}

/// The bits of the lanes where `f` holds.
#[inline(always)]
fn bits_of<const N: usize>(f: impl Fn(usize) -> bool) -> u32 {
    (0..N).fold(0, |m, l| m | (f(l) as u32) << l)
}
