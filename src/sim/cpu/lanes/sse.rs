//! Four lanes in SSE registers (every x86-64 CPU has SSE2). The partners' vectors are four
//! loads and a transpose; the indices stay in general registers.

use glam::{Vec3A, Vec4};
use safe_arch::*;

use super::{Kernel, Simd};

/// Four lanes in an SSE register.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Sse;

#[inline(always)]
fn reg(v: Vec3A) -> m128 {
    m128(v.into())
}

#[inline(always)]
fn arr(v: m128) -> [f32; 4] {
    v.to_array()
}

#[inline(always)]
fn of(v: [f32; 4]) -> m128 {
    m128::from_array(v)
}

#[inline(always)]
fn transpose(a: Vec3A, b: Vec3A, c: Vec3A, d: Vec3A) -> [m128; 3] {
    let (a, b, c, d) = (reg(a), reg(b), reg(c), reg(d));
    let ab_lo = unpack_low_m128(a, b); // a0 b0 a1 b1
    let cd_lo = unpack_low_m128(c, d); // c0 d0 c1 d1
    let ab_hi = unpack_high_m128(a, b); // a2 b2 a3 b3
    let cd_hi = unpack_high_m128(c, d); // c2 d2 c3 d3
    [
        move_low_high_m128(ab_lo, cd_lo),
        move_high_low_m128(cd_lo, ab_lo),
        move_low_high_m128(ab_hi, cd_hi),
    ]
}

impl Simd<4> for Sse {
    type F = m128;
    type I = [u32; 4];
    type At = [u32; 4];
    type M = m128;

    #[inline(always)]
    fn vectorize<K: Kernel>(self, f: K) -> K::Out {
        f.run()
    }

    #[inline(always)]
    fn splat(self, x: f32) -> m128 {
        set_splat_m128(x)
    }
    #[inline(always)]
    fn add(self, a: m128, b: m128) -> m128 {
        add_m128(a, b)
    }
    #[inline(always)]
    fn sub(self, a: m128, b: m128) -> m128 {
        sub_m128(a, b)
    }
    #[inline(always)]
    fn mul(self, a: m128, b: m128) -> m128 {
        mul_m128(a, b)
    }
    #[inline(always)]
    fn div(self, a: m128, b: m128) -> m128 {
        div_m128(a, b)
    }
    #[inline(always)]
    fn sqrt(self, a: m128) -> m128 {
        sqrt_m128(a)
    }
    #[inline(always)]
    fn abs(self, a: m128) -> m128 {
        bitandnot_m128(set_splat_m128(-0.0), a)
    }
    #[inline(always)]
    fn floor(self, a: m128) -> m128 {
        // (SSE2 has no rounding instruction; the four-lane kernels never floor.)
        of(arr(a).map(f32::floor))
    }
    #[inline(always)]
    fn min(self, a: m128, b: m128) -> m128 {
        min_m128(a, b)
    }
    #[inline(always)]
    fn max(self, a: m128, b: m128) -> m128 {
        max_m128(a, b)
    }

    #[inline(always)]
    fn gt(self, a: m128, b: m128) -> m128 {
        cmp_gt_mask_m128(a, b)
    }
    #[inline(always)]
    fn lt(self, a: m128, b: m128) -> m128 {
        cmp_lt_mask_m128(a, b)
    }
    #[inline(always)]
    fn le(self, a: m128, b: m128) -> m128 {
        cmp_le_mask_m128(a, b)
    }
    #[inline(always)]
    fn not_le(self, a: m128, b: m128) -> m128 {
        cmp_nle_mask_m128(a, b)
    }
    #[inline(always)]
    fn bits(self, m: m128) -> u32 {
        move_mask_m128(m) as u32
    }
    #[inline(always)]
    fn mask(self, bits: u32) -> m128 {
        let bit = |l: u32| f32::from_bits(if bits & (1 << l) != 0 { u32::MAX } else { 0 });
        set_m128(bit(3), bit(2), bit(1), bit(0))
    }
    #[inline(always)]
    fn select(self, m: m128, a: m128, b: m128) -> m128 {
        bitor_m128(bitand_m128(m, a), bitandnot_m128(m, b))
    }

    #[inline(always)]
    fn load(self, v: &[f32; 4]) -> m128 {
        of(*v)
    }
    #[inline(always)]
    fn store(self, v: m128) -> [f32; 4] {
        arr(v)
    }
    #[inline(always)]
    fn load3(self, v: &[Vec3A]) -> [m128; 3] {
        let v = &v[..4];
        transpose(v[0], v[1], v[2], v[3])
    }
    #[inline(always)]
    fn store3(self, [x, y, z]: &[m128; 3], out: &mut [Vec3A]) {
        let out = &mut out[..4];
        let zero = zeroed_m128();
        let xy_lo = unpack_low_m128(*x, *y); // x0 y0 x1 y1
        let z0_lo = unpack_low_m128(*z, zero); // z0 0 z1 0
        let xy_hi = unpack_high_m128(*x, *y);
        let z0_hi = unpack_high_m128(*z, zero);
        out[0] = Vec3A::from(move_low_high_m128(xy_lo, z0_lo).0);
        out[1] = Vec3A::from(move_high_low_m128(z0_lo, xy_lo).0);
        out[2] = Vec3A::from(move_low_high_m128(xy_hi, z0_hi).0);
        out[3] = Vec3A::from(move_high_low_m128(z0_hi, xy_hi).0);
    }

    #[inline(always)]
    fn load_idx(self, j: &[u32; 4]) -> [u32; 4] {
        *j
    }
    #[inline(always)]
    fn idx_array(self, j: [u32; 4]) -> [u32; 4] {
        j
    }
    #[inline(always)]
    fn own(self, i0: usize) -> [u32; 4] {
        let i = i0 as u32;
        [i, i + 1, i + 2, i + 3]
    }
    #[inline(always)]
    fn ne_bits(self, j: [u32; 4], x: u32) -> u32 {
        (j[0] != x) as u32
            | ((j[1] != x) as u32) << 1
            | ((j[2] != x) as u32) << 2
            | ((j[3] != x) as u32) << 3
    }
    #[inline(always)]
    fn select_idx(self, bits: u32, a: [u32; 4], b: [u32; 4]) -> [u32; 4] {
        // Written out, not `from_fn`: a call left in the loop spills every register.
        let pick = |l: usize| if bits & (1 << l) != 0 { a[l] } else { b[l] };
        [pick(0), pick(1), pick(2), pick(3)]
    }
    #[inline(always)]
    fn to_idx(self, a: m128) -> [u32; 4] {
        arr(a).map(|x| x as u32)
    }
    #[inline(always)]
    fn add_idx(self, a: [u32; 4], k: u32) -> [u32; 4] {
        a.map(|x| x.wrapping_add(k))
    }

    #[inline(always)]
    fn places(self, _len: usize, idx: [u32; 4]) -> [u32; 4] {
        idx
    }
    #[inline(always)]
    fn gather3_at(self, v: &[Vec3A], places: [u32; 4]) -> [m128; 3] {
        self.gather3(v, places)
    }
    #[inline(always)]
    fn gather3(self, v: &[Vec3A], j: [u32; 4]) -> [m128; 3] {
        let at = |l: usize| v[j[l] as usize];
        transpose(at(0), at(1), at(2), at(3))
    }
    #[inline(always)]
    fn gather3_masked(self, v: &[Vec3A], j: [u32; 4], bits: u32) -> [m128; 3] {
        let at = |l: usize| {
            if bits & (1 << l) != 0 {
                v[j[l] as usize]
            } else {
                Vec3A::ZERO
            }
        };
        transpose(at(0), at(1), at(2), at(3))
    }

    #[inline(always)]
    fn slot_idx(self, rows: &[u32], _g: usize, at: usize) -> [u32; 4] {
        [rows[at], rows[at + 1], rows[at + 2], rows[at + 3]]
    }
    #[inline(always)]
    fn slot_f32(self, rests: &[f32], _g: usize, at: usize) -> m128 {
        of(Vec4::from_slice(&rests[at..at + 4]).to_array())
    }
}
