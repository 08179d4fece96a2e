//! Sixteen lanes in AVX-512 registers, with mask registers for the masks, gathers for the
//! partners (x and y as one 64-bit element, see [`crate::sim::cpu::avx512::gather3`]) and,
//! where the CPU has AVX-512 VBMI, one byte permute to spread a packed slot's partners.
//!
//! Every operation is a safe method that runs AVX-512F instructions: a token is made only by
//! [`Avx512::new`], after checking that the CPU has AVX-512F (and it records whether it has
//! BW and VBMI too, which only the packed partners' path uses).

#![expect(
    unsafe_code,
    reason = "AVX-512 intrinsics behind a token that proves the CPU has AVX-512F"
)]

use std::arch::x86_64::*;

use glam::Vec3A;

use super::{Kernel, Packed16, Simd};
use crate::model::NO_PARTNER;
use crate::sim::cpu::avx512::{gather3, transpose16, untranspose16};
use crate::sim::cpu::packed_rows::EMPTY;

/// Sixteen lanes in an AVX-512 register.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx512 {
    /// Whether the CPU has AVX-512BW and VBMI too.
    vbmi: bool,
}

impl Avx512 {
    pub(crate) fn new() -> Option<Self> {
        // The lanes also use AVX2 and F16C instructions, and the kernels count mask bits
        // with POPCNT (every AVX-512F CPU has them; the check makes the token prove it
        // rather than assume it).
        (is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("f16c")
            && is_x86_feature_detected!("popcnt"))
        .then(|| Self {
            vbmi: is_x86_feature_detected!("avx512bw") && is_x86_feature_detected!("avx512vbmi"),
        })
    }

    /// Whether [`Packed16::unpack_partners`] takes one byte permute (else sixteen scalar
    /// reads).
    pub(crate) fn has_vbmi(self) -> bool {
        self.vbmi
    }
}

/// Byte k of lane l of the packed partners: 3l + k for k < 3 (byte 3 is masked off).
const SPREAD: [u8; 64] = {
    let mut a = [0u8; 64];
    let mut i = 0;
    while i < 64 {
        a[i] = ((i / 4) * 3 + i % 4) as u8;
        i += 1;
    }
    a
};

impl Simd<16> for Avx512 {
    type F = __m512;
    type I = __m512i;
    type At = __m512i;
    type M = u16;

    #[inline(always)]
    fn vectorize<K: Kernel>(self, f: K) -> K::Out {
        #[target_feature(enable = "avx512f,popcnt")]
        #[inline]
        fn run<K: Kernel>(f: K) -> K::Out {
            f.run()
        }
        #[target_feature(enable = "avx512f,avx512bw,avx512vbmi,popcnt")]
        #[inline]
        fn run_vbmi<K: Kernel>(f: K) -> K::Out {
            f.run()
        }
        // SAFETY: the token proves the CPU has AVX-512F and POPCNT, and BW and VBMI where
        // `vbmi`.
        unsafe { if self.vbmi { run_vbmi(f) } else { run(f) } }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> __m512 {
        // SAFETY (of this and every `unsafe` block of this impl): the token proves the CPU has
        // AVX-512F, AVX2 and F16C, all these intrinsics ask, and the loads and stores below read
        // and write checked arrays (they take any alignment).
        unsafe { _mm512_set1_ps(x) }
    }
    #[inline(always)]
    fn add(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_div_ps(a, b) }
    }
    #[inline(always)]
    fn sqrt(self, a: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_sqrt_ps(a) }
    }
    #[inline(always)]
    fn abs(self, a: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_abs_ps(a) }
    }
    #[inline(always)]
    fn floor(self, a: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a) }
    }
    #[inline(always)]
    fn min(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_min_ps(a, b) }
    }
    #[inline(always)]
    fn max(self, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_max_ps(a, b) }
    }

    #[inline(always)]
    fn gt(self, a: __m512, b: __m512) -> u16 {
        // SAFETY: see `splat`.
        unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b) }
    }
    #[inline(always)]
    fn lt(self, a: __m512, b: __m512) -> u16 {
        // SAFETY: see `splat`.
        unsafe { _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b) }
    }
    #[inline(always)]
    fn le(self, a: __m512, b: __m512) -> u16 {
        // SAFETY: see `splat`.
        unsafe { _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b) }
    }
    #[inline(always)]
    fn not_le(self, a: __m512, b: __m512) -> u16 {
        // SAFETY: see `splat`.
        unsafe { _mm512_cmp_ps_mask::<_CMP_NLE_UQ>(a, b) }
    }
    #[inline(always)]
    fn bits(self, m: u16) -> u32 {
        m as u32
    }
    #[inline(always)]
    fn mask(self, bits: u32) -> u16 {
        bits as u16
    }
    #[inline(always)]
    fn select(self, m: u16, a: __m512, b: __m512) -> __m512 {
        // SAFETY: see `splat`.
        unsafe { _mm512_mask_blend_ps(m, b, a) }
    }

    #[inline(always)]
    fn load(self, v: &[f32; 16]) -> __m512 {
        // SAFETY: see `splat`; `v` is 64 readable bytes.
        unsafe { _mm512_loadu_ps(v.as_ptr()) }
    }
    #[inline(always)]
    fn store(self, v: __m512) -> [f32; 16] {
        let mut out = [0.0; 16];
        // SAFETY: see `splat`; `out` is 64 writable bytes.
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn load3(self, v: &[Vec3A]) -> [__m512; 3] {
        let v: &[Vec3A; 16] = v[..16].try_into().expect("sixteen vectors");
        // SAFETY: see `splat`.
        unsafe { transpose16(v) }
    }
    #[inline(always)]
    fn store3(self, v: &[__m512; 3], out: &mut [Vec3A]) {
        // SAFETY: see `splat`.
        unsafe { untranspose16(v, out) }
    }

    #[inline(always)]
    fn load_idx(self, j: &[u32; 16]) -> __m512i {
        // SAFETY: see `splat`; `j` is 64 readable bytes.
        unsafe { _mm512_loadu_epi32(j.as_ptr().cast()) }
    }
    #[inline(always)]
    fn idx_array(self, j: __m512i) -> [u32; 16] {
        let mut out = [0u32; 16];
        // SAFETY: see `splat`; `out` is 64 writable bytes.
        unsafe { _mm512_storeu_epi32(out.as_mut_ptr().cast(), j) };
        out
    }
    #[inline(always)]
    fn own(self, i0: usize) -> __m512i {
        // SAFETY: see `splat`.
        unsafe {
            _mm512_add_epi32(
                _mm512_set1_epi32(i0 as i32),
                _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            )
        }
    }
    #[inline(always)]
    fn ne_bits(self, j: __m512i, x: u32) -> u32 {
        // SAFETY: see `splat`.
        unsafe { _mm512_cmpneq_epi32_mask(j, _mm512_set1_epi32(x as i32)) as u32 }
    }
    #[inline(always)]
    fn select_idx(self, bits: u32, a: __m512i, b: __m512i) -> __m512i {
        // SAFETY: see `splat`.
        unsafe { _mm512_mask_blend_epi32(bits as u16, b, a) }
    }
    #[inline(always)]
    fn to_idx(self, a: __m512) -> __m512i {
        // SAFETY: see `splat`.
        unsafe { _mm512_cvttps_epi32(a) }
    }
    #[inline(always)]
    fn add_idx(self, a: __m512i, k: u32) -> __m512i {
        // SAFETY: see `splat`.
        unsafe { _mm512_add_epi32(a, _mm512_set1_epi32(k as i32)) }
    }

    #[inline(always)]
    fn places(self, _len: usize, idx: __m512i) -> __m512i {
        idx
    }
    #[inline(always)]
    fn gather3_at(self, v: &[Vec3A], places: __m512i) -> [__m512; 3] {
        self.gather3(v, places)
    }
    #[inline(always)]
    fn gather3(self, v: &[Vec3A], idx: __m512i) -> [__m512; 3] {
        // SAFETY: see `splat` (`gather3` checks every index against `v`).
        unsafe { gather3(v, idx, 0xFFFF) }
    }
    #[inline(always)]
    fn gather3_masked(self, v: &[Vec3A], idx: __m512i, bits: u32) -> [__m512; 3] {
        // SAFETY: see `splat` (`gather3` checks every index under the mask against `v`).
        unsafe { gather3(v, idx, bits as u16) }
    }

    #[inline(always)]
    fn slot_idx(self, rows: &[u32], g: usize, at: usize) -> __m512i {
        let q = |k: usize| -> &[u32; 4] {
            rows[k * g + at..k * g + at + 4]
                .try_into()
                .expect("four slots")
        };
        let (a, b, c, d) = (q(0), q(1), q(2), q(3));
        // SAFETY: see `splat`; each of `a`..`d` is sixteen readable bytes.
        unsafe {
            let load4 = |r: &[u32; 4]| _mm_loadu_si128(r.as_ptr().cast());
            _mm512_inserti32x4::<3>(
                _mm512_inserti32x4::<2>(
                    _mm512_castsi256_si512(_mm256_set_m128i(load4(b), load4(a))),
                    load4(c),
                ),
                load4(d),
            )
        }
    }
    #[inline(always)]
    fn slot_f32(self, rests: &[f32], g: usize, at: usize) -> __m512 {
        let four = |k: usize| -> __m128 {
            glam::Vec4::from_slice(&rests[k * g + at..k * g + at + 4]).into()
        };
        // SAFETY: see `splat`.
        unsafe {
            _mm512_insertf32x4::<3>(
                _mm512_insertf32x4::<2>(
                    _mm512_castps256_ps512(_mm256_set_m128(four(1), four(0))),
                    four(2),
                ),
                four(3),
            )
        }
    }

    #[inline(always)]
    fn melted(self, j: __m512i, i0: usize, melt: (u64, u32)) -> u32 {
        let step = crate::sim::cpu::springs::melt_step_hash(melt.0);
        // SAFETY: see `splat`.
        unsafe {
            let i = self.own(i0);
            let (a, b) = (_mm512_min_epu32(i, j), _mm512_max_epu32(i, j));
            let h = hash32(_mm512_xor_si512(
                a,
                hash32(_mm512_xor_si512(b, _mm512_set1_epi32(step as i32))),
            ));
            let present = _mm512_cmpneq_epi32_mask(j, _mm512_set1_epi32(NO_PARTNER as i32));
            _mm512_mask_cmplt_epu32_mask(present, h, _mm512_set1_epi32(melt.1 as i32)) as u32
        }
    }

    #[inline(always)]
    fn compress_idx(self, bits: u32, j: __m512i, out: &mut [u32]) {
        let out: &mut [u32; 16] = (&mut out[..16]).try_into().expect("sixteen indices");
        // SAFETY: see `splat`; `out` is 64 writable bytes.
        unsafe {
            _mm512_storeu_epi32(
                out.as_mut_ptr().cast(),
                _mm512_maskz_compress_epi32(bits as u16, j),
            )
        }
    }

    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        // SAFETY: a prefetch reads nothing and never faults, whatever the address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p.cast()) }
    }
}

/// [`crate::sim::cpu::springs::hash32`] lane by lane. (A function, not a closure: a closure
/// does not inherit the kernel's target features, and its intrinsics were left calls.)
#[inline(always)]
fn hash32(mut x: __m512i) -> __m512i {
    // SAFETY: called only by `Avx512::melted`, whose token proves the CPU has AVX-512F.
    unsafe {
        x = _mm512_xor_si512(x, _mm512_srli_epi32::<16>(x));
        x = _mm512_mullo_epi32(x, _mm512_set1_epi32(0x7feb_352d));
        x = _mm512_xor_si512(x, _mm512_srli_epi32::<15>(x));
        x = _mm512_mullo_epi32(x, _mm512_set1_epi32(0x846c_a68b_u32 as i32));
        _mm512_xor_si512(x, _mm512_srli_epi32::<16>(x))
    }
}

impl Packed16 for Avx512 {
    #[inline(always)]
    fn unpack_partners(self, bytes: &[u8; 48]) -> __m512i {
        if !self.vbmi {
            let j = std::array::from_fn(|l| {
                let b = &bytes[3 * l..3 * l + 3];
                match u32::from_le_bytes([b[0], b[1], b[2], 0]) {
                    EMPTY => crate::model::NO_PARTNER,
                    j => j,
                }
            });
            return self.load_idx(&j);
        }
        // SAFETY: the token proves the CPU has AVX-512F, BW and VBMI (`vbmi`). The masked
        // load reads the first 48 bytes (the others are masked off: not read); the packed
        // table keeps 64 bytes after its last slot so that they lie in its allocation.
        unsafe {
            let spread = _mm512_loadu_si512(SPREAD.as_ptr().cast());
            let raw = _mm512_maskz_loadu_epi8(0x0000_FFFF_FFFF_FFFF, bytes.as_ptr().cast());
            let j24 = _mm512_maskz_permutexvar_epi8(0x7777_7777_7777_7777, spread, raw);
            let empty24 = _mm512_set1_epi32(EMPTY as i32);
            let empty = _mm512_set1_epi32(crate::model::NO_PARTNER as i32);
            _mm512_mask_mov_epi32(j24, _mm512_cmpeq_epi32_mask(j24, empty24), empty)
        }
    }

    #[inline(always)]
    fn halves(self, h: &[u16; 16]) -> __m512 {
        // SAFETY: see `splat`; `h` is 32 readable bytes.
        unsafe { _mm512_cvtph_ps(_mm256_loadu_si256(h.as_ptr().cast())) }
    }
}
