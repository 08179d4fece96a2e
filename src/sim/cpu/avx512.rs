//! Helpers of the sixteen-lane (AVX-512) kernels: sixteen beads' vectors as x, y, z rows and
//! back. Every function here but [`available`] needs AVX-512F; the kernels check it before
//! calling in.

use std::arch::x86_64::*;

use glam::Vec3A;

/// Sixteen lanes of x, y and z.
pub type V3 = [__m512; 3];

/// Whether this CPU runs the sixteen-lane kernels.
pub fn available() -> bool {
    is_x86_feature_detected!("avx512f")
}

/// Four vectors (x, y, z, w each) in one register.
#[inline]
#[target_feature(enable = "avx512f")]
fn four(v: &[Vec3A]) -> __m512 {
    let r = |k: usize| -> __m128 { v[k].into() };
    let lo = _mm256_set_m128(r(1), r(0));
    let hi = _mm256_set_m128(r(3), r(2));
    // (insertf64x4 rather than insertf32x8, which needs AVX-512DQ.)
    _mm512_castpd_ps(_mm512_insertf64x4::<1>(
        _mm512_castps_pd(_mm512_castps256_ps512(lo)),
        _mm256_castps_pd(hi),
    ))
}

/// `v` as x, y, z rows (lane l is `v[l]`).
#[inline]
#[target_feature(enable = "avx512f")]
pub fn transpose16(v: &[Vec3A; 16]) -> V3 {
    let (a, b, c, d) = (
        four(&v[0..4]),
        four(&v[4..8]),
        four(&v[8..12]),
        four(&v[12..16]),
    );
    // In a pair (p, q) of registers of four vectors, p's float k is index k and q's is 16 + k.
    let xy = _mm512_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28, 1, 5, 9, 13, 17, 21, 25, 29);
    let z = _mm512_setr_epi32(2, 6, 10, 14, 18, 22, 26, 30, 2, 6, 10, 14, 18, 22, 26, 30);
    let ab_xy = _mm512_permutex2var_ps(a, xy, b); // x0..x7 y0..y7
    let cd_xy = _mm512_permutex2var_ps(c, xy, d); // x8..x15 y8..y15
    let ab_z = _mm512_permutex2var_ps(a, z, b); // z0..z7 (twice)
    let cd_z = _mm512_permutex2var_ps(c, z, d); // z8..z15 (twice)
    let lo = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23);
    let hi = _mm512_setr_epi32(8, 9, 10, 11, 12, 13, 14, 15, 24, 25, 26, 27, 28, 29, 30, 31);
    [
        _mm512_permutex2var_ps(ab_xy, lo, cd_xy),
        _mm512_permutex2var_ps(ab_xy, hi, cd_xy),
        _mm512_permutex2var_ps(ab_z, lo, cd_z),
    ]
}

/// Writes the rows back as sixteen vectors (lane l to `out[l]`).
#[inline]
#[target_feature(enable = "avx512f")]
pub fn untranspose16([x, y, z]: &V3, out: &mut [Vec3A]) {
    let out: &mut [Vec3A; 16] = (&mut out[..16]).try_into().expect("sixteen vectors");
    // x0 y0 x1 y1 .. x7 y7, and the same for lanes 8-15.
    let xy_lo = _mm512_unpacklo_ps(*x, *y); // per 128 bits: x0 y0 x1 y1 | x4 y4 x5 y5 | ..
    let xy_hi = _mm512_unpackhi_ps(*x, *y); // x2 y2 x3 y3 | x6 y6 x7 y7 | ..
    let z_lo = _mm512_unpacklo_ps(*z, *z); // z0 z0 z1 z1 | z4 z4 z5 z5 | ..
    let z_hi = _mm512_unpackhi_ps(*z, *z); // z2 z2 z3 z3 | ..
    // Per 128 bits: lanes 4q, 4q+1 from the lo pair, 4q+2, 4q+3 from the hi pair.
    let r0 = _mm512_shuffle_ps::<0b01_00_01_00>(xy_lo, z_lo); // x y z z of lanes 4q
    let r1 = _mm512_shuffle_ps::<0b11_10_11_10>(xy_lo, z_lo); // lanes 4q+1
    let r2 = _mm512_shuffle_ps::<0b01_00_01_00>(xy_hi, z_hi); // lanes 4q+2
    let r3 = _mm512_shuffle_ps::<0b11_10_11_10>(xy_hi, z_hi); // lanes 4q+3
    let part = |r: __m512, q: usize| -> Vec3A {
        Vec3A::from(match q {
            0 => _mm512_castps512_ps128(r),
            1 => _mm512_extractf32x4_ps::<1>(r),
            2 => _mm512_extractf32x4_ps::<2>(r),
            _ => _mm512_extractf32x4_ps::<3>(r),
        })
    };
    for q in 0..4 {
        out[4 * q] = part(r0, q);
        out[4 * q + 1] = part(r1, q);
        out[4 * q + 2] = part(r2, q);
        out[4 * q + 3] = part(r3, q);
    }
}

/// x, y and z of `v[idx[l]]` in the lanes l whose bit is set in `mask`, zero in the others
/// (which read nothing). Panics if an index under the mask is past `v`, or if `v` is longer
/// than `i32::MAX / 16` (the byte offsets are i32).
#[inline]
#[target_feature(enable = "avx512f")]
pub fn gather3(v: &[Vec3A], idx: __m512i, mask: u16) -> V3 {
    assert!(
        v.len() <= (i32::MAX / 16) as usize,
        "gather offsets must fit an i32"
    );
    if mask == 0 {
        return [_mm512_setzero_ps(); 3];
    }
    let last = _mm512_set1_epi32(v.len() as i32 - 1);
    assert!(
        !v.is_empty() && _mm512_mask_cmpgt_epu32_mask(mask, idx, last) == 0,
        "a gathered index past the vectors"
    );
    let base = v.as_ptr().cast::<f32>();
    // x and y as one 64-bit element per lane (eight lanes a gather), z on its own: 32 loads
    // for sixteen vectors instead of 48, and the loads are what the kernels wait on.
    let bytes = |half: __m256i| _mm256_slli_epi32::<4>(half);
    let (lo, hi) = (
        _mm512_castsi512_si256(idx),
        _mm512_extracti64x4_epi64::<1>(idx),
    );
    let (zero_pd, zero) = (_mm512_setzero_pd(), _mm512_setzero_ps());
    #[expect(unsafe_code, reason = "AVX-512 gathers of checked indices")]
    // SAFETY: a lane under the mask reads the bytes 16 * idx[l] .. 16 * idx[l] + 12 of `v`,
    // in bounds as asserted above (and 16 * v.len() fits the i32 offsets); the other lanes
    // read nothing.
    let (xy_lo, xy_hi, z) = unsafe {
        (
            _mm512_mask_i32gather_pd::<1>(zero_pd, mask as u8, bytes(lo), base.cast::<f64>()),
            _mm512_mask_i32gather_pd::<1>(
                zero_pd,
                (mask >> 8) as u8,
                bytes(hi),
                base.cast::<f64>(),
            ),
            _mm512_mask_i32gather_ps::<4>(zero, mask, _mm512_slli_epi32::<2>(idx), base.add(2)),
        )
    };
    // xy_lo: x0 y0 x1 y1 .. x7 y7, xy_hi: x8 y8 .. x15 y15.
    let (a, b) = (_mm512_castpd_ps(xy_lo), _mm512_castpd_ps(xy_hi));
    let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    [
        _mm512_permutex2var_ps(a, even, b),
        _mm512_permutex2var_ps(a, odd, b),
        z,
    ]
}

/// Sixteen u32 in one register.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn load_u32(v: &[u32; 16]) -> __m512i {
    #[expect(unsafe_code, reason = "an unaligned load of sixteen u32 from an array")]
    // SAFETY: `v` is 64 readable bytes; `loadu` takes any alignment.
    unsafe {
        _mm512_loadu_epi32(v.as_ptr().cast())
    }
}
