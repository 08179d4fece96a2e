//! Helpers of the eight-lane (AVX2) kernels: eight beads' vectors as x, y, z rows and back.
//! Every function here but [`available`] needs AVX2; the kernels check it before calling in.

use std::arch::x86_64::*;

use glam::Vec3A;

/// Eight lanes of x, y and z.
pub type V3 = [__m256; 3];

/// Whether this CPU runs the eight-lane kernels.
pub fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

#[inline(always)]
fn reg(v: Vec3A) -> __m128 {
    v.into()
}

/// Lanes 0-3 from `lo`, 4-7 from `hi`, as x, y, z rows.
#[inline]
#[target_feature(enable = "avx2")]
pub fn transpose(lo: [Vec3A; 4], hi: [Vec3A; 4]) -> V3 {
    let r = |k: usize| _mm256_set_m128(reg(hi[k]), reg(lo[k]));
    let (a, b, c, d) = (r(0), r(1), r(2), r(3));
    let ab_lo = _mm256_unpacklo_ps(a, b); // a0 b0 a1 b1
    let cd_lo = _mm256_unpacklo_ps(c, d); // c0 d0 c1 d1
    let ab_hi = _mm256_unpackhi_ps(a, b); // a2 b2 a3 b3
    let cd_hi = _mm256_unpackhi_ps(c, d); // c2 d2 c3 d3
    [
        _mm256_shuffle_ps::<0b01_00_01_00>(ab_lo, cd_lo),
        _mm256_shuffle_ps::<0b11_10_11_10>(ab_lo, cd_lo),
        _mm256_shuffle_ps::<0b01_00_01_00>(ab_hi, cd_hi),
    ]
}

#[inline]
#[target_feature(enable = "avx2")]
pub fn untranspose([x, y, z]: V3) -> [Vec3A; 8] {
    let zero = _mm256_setzero_ps();
    let xy_lo = _mm256_unpacklo_ps(x, y); // x0 y0 x1 y1
    let z0_lo = _mm256_unpacklo_ps(z, zero); // z0 0 z1 0
    let xy_hi = _mm256_unpackhi_ps(x, y);
    let z0_hi = _mm256_unpackhi_ps(z, zero);
    let rows = [
        _mm256_shuffle_ps::<0b01_00_01_00>(xy_lo, z0_lo),
        _mm256_shuffle_ps::<0b11_10_11_10>(xy_lo, z0_lo),
        _mm256_shuffle_ps::<0b01_00_01_00>(xy_hi, z0_hi),
        _mm256_shuffle_ps::<0b11_10_11_10>(xy_hi, z0_hi),
    ];
    let lo = |r: __m256| Vec3A::from(_mm256_castps256_ps128(r));
    let hi = |r: __m256| Vec3A::from(_mm256_extractf128_ps::<1>(r));
    [
        lo(rows[0]),
        lo(rows[1]),
        lo(rows[2]),
        lo(rows[3]),
        hi(rows[0]),
        hi(rows[1]),
        hi(rows[2]),
        hi(rows[3]),
    ]
}

/// Two cells of four u32 in one register.
#[inline]
#[target_feature(enable = "avx2")]
pub fn load_cells(cells: &[[u32; 4]; 2]) -> __m256i {
    #[expect(unsafe_code, reason = "an unaligned load of 32 bytes from an array")]
    // SAFETY: `cells` is 32 readable bytes; `loadu` takes any alignment.
    unsafe {
        _mm256_loadu_si256(cells.as_ptr().cast())
    }
}

/// Writes the register back to the two cells.
#[inline]
#[target_feature(enable = "avx2")]
pub fn store_cells(cells: &mut [[u32; 4]; 2], v: __m256i) {
    #[expect(unsafe_code, reason = "an unaligned store of 32 bytes to an array")]
    // SAFETY: `cells` is 32 writable bytes; `storeu` takes any alignment.
    unsafe {
        _mm256_storeu_si256(cells.as_mut_ptr().cast(), v)
    }
}
