//! Eight lanes in AVX2 registers ([`Avx2`]), and sixteen as two of them ([`Avx2x2`]), which
//! run the sixteen-lane kernels on CPUs without AVX-512. The partners' vectors are loads and
//! transposes (AVX2's gather instructions were no faster); the indices are vectors, checked
//! and scaled to byte offsets there and read out as four 64-bit pairs for the loads.
//!
//! Every operation is a safe method that runs AVX2 instructions: a token is made only by
//! `new`, after checking that the CPU has AVX2 (and F16C for the sixteen lanes).

#![expect(
    unsafe_code,
    reason = "AVX2 intrinsics behind a token that proves the CPU has AVX2"
)]

use std::arch::x86_64::*;

use glam::Vec3A;

use super::{Kernel, Packed16, Simd, all_lanes};
use crate::model::NO_PARTNER;
use crate::sim::cpu::avx2::{transpose, untranspose};

/// Eight lanes in an AVX register.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2(());

impl Avx2 {
    pub(crate) fn new() -> Option<Self> {
        is_x86_feature_detected!("avx2").then_some(Self(()))
    }
}

/// Sixteen lanes in two AVX registers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2x2(Avx2);

impl Avx2x2 {
    pub(crate) fn new() -> Option<Self> {
        Avx2::new()
            .filter(|_| is_x86_feature_detected!("f16c"))
            .map(Self)
    }
}

/// Eight vectors as x, y, z rows.
#[inline(always)]
fn rows8(v: &[Vec3A]) -> [__m256; 3] {
    let v = &v[..8];
    // SAFETY: an `Avx2` token, which the caller holds, is made only where the CPU has AVX2.
    unsafe { transpose([v[0], v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]]) }
}

/// The byte offsets of `v[j[l]]` for a `v` of `len` elements of 16 bytes: lane l's in the low
/// (l even) or high (l odd) half of word `l / 2`. Panics if a lane's index is not below
/// `len` (or not below 2^28, where its offset would not fit 32 bits: no body has so many
/// beads, `scene::MAX_BEADS`).
#[inline(always)]
fn byte_offsets(j: __m256i, len: usize) -> [u64; 4] {
    let limit = len.min(1 << 28) as u32;
    // SAFETY: the callers hold an `Avx2` token, made only where the CPU has AVX2.
    unsafe {
        let last = _mm256_set1_epi32(limit.wrapping_sub(1) as i32);
        let inside = _mm256_cmpeq_epi32(_mm256_min_epu32(j, last), j);
        if limit == 0 || _mm256_movemask_epi8(inside) != -1 {
            index_past(len);
        }
        let o = _mm256_slli_epi32::<4>(j);
        let (lo, hi) = (_mm256_castsi256_si128(o), _mm256_extracti128_si256::<1>(o));
        [
            _mm_cvtsi128_si64(lo) as u64,
            _mm_extract_epi64::<1>(lo) as u64,
            _mm_cvtsi128_si64(hi) as u64,
            _mm_extract_epi64::<1>(hi) as u64,
        ]
    }
}

#[cold]
#[inline(never)]
fn index_past(len: usize) -> ! {
    panic!("a lane's index is past the {len} elements it reads")
}

/// `v[j[0..8]]`, from the byte offsets of [`byte_offsets`] made for at most `v.len()`
/// elements.
#[inline(always)]
fn at_offsets(v: &[Vec3A], o: [u64; 4]) -> ([Vec3A; 4], [Vec3A; 4]) {
    let p = v.as_ptr().cast::<u8>();
    // SAFETY: `byte_offsets` checked that every lane's index is below a length of at most
    // `v.len()` (the callers check), so each offset is that of an element of `v` (aligned:
    // the elements are `Vec3A`s).
    let at = |w: u64| unsafe { p.add(w as usize).cast::<Vec3A>().read() };
    let pair = |w: u64| (at(w & 0xFFFF_FFFF), at(w >> 32));
    let ((a, b), (c, d), (e, f), (g, h)) = (pair(o[0]), pair(o[1]), pair(o[2]), pair(o[3]));
    ([a, b, c, d], [e, f, g, h])
}

/// Eight lanes' places in an array of at least `len` elements ([`byte_offsets`]).
#[derive(Clone, Copy)]
pub(crate) struct Places {
    offsets: [u64; 4],
    len: usize,
}

impl Simd<8> for Avx2 {
    type F = __m256;
    type I = __m256i;
    type At = Places;
    type M = __m256;

    #[inline(always)]
    fn vectorize<K: Kernel>(self, f: K) -> K::Out {
        #[target_feature(enable = "avx2")]
        #[inline]
        fn run<K: Kernel>(f: K) -> K::Out {
            f.run()
        }
        // SAFETY: the token proves the CPU has AVX2.
        unsafe { run(f) }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> __m256 {
        // SAFETY (of this and every `unsafe` block of these impls): the token proves the CPU
        // has AVX2; these intrinsics ask nothing else, and the loads and stores below read
        // and write checked arrays (they take any alignment).
        unsafe { _mm256_set1_ps(x) }
    }
    #[inline(always)]
    fn add(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_div_ps(a, b) }
    }
    #[inline(always)]
    fn sqrt(self, a: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_sqrt_ps(a) }
    }
    #[inline(always)]
    fn abs(self, a: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), a) }
    }
    #[inline(always)]
    fn floor(self, a: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_floor_ps(a) }
    }
    #[inline(always)]
    fn min(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_min_ps(a, b) }
    }
    #[inline(always)]
    fn max(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_max_ps(a, b) }
    }

    #[inline(always)]
    fn gt(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(a, b) }
    }
    #[inline(always)]
    fn lt(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(a, b) }
    }
    #[inline(always)]
    fn le(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(a, b) }
    }
    #[inline(always)]
    fn not_le(self, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_cmp_ps::<_CMP_NLE_UQ>(a, b) }
    }
    #[inline(always)]
    fn bits(self, m: __m256) -> u32 {
        // SAFETY: see `splat`.
        unsafe { _mm256_movemask_ps(m) as u32 }
    }
    #[inline(always)]
    fn mask(self, bits: u32) -> __m256 {
        // SAFETY: see `splat`.
        unsafe {
            let lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            let b = _mm256_and_si256(_mm256_set1_epi32((bits & all_lanes(8)) as i32), lane);
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(b, lane))
        }
    }
    #[inline(always)]
    fn select(self, m: __m256, a: __m256, b: __m256) -> __m256 {
        // SAFETY: see `splat`.
        unsafe { _mm256_blendv_ps(b, a, m) }
    }

    #[inline(always)]
    fn load(self, v: &[f32; 8]) -> __m256 {
        // SAFETY: see `splat`; `v` is 32 readable bytes.
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    }
    #[inline(always)]
    fn store(self, v: __m256) -> [f32; 8] {
        let mut out = [0.0; 8];
        // SAFETY: see `splat`; `out` is 32 writable bytes.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn load3(self, v: &[Vec3A]) -> [__m256; 3] {
        rows8(v)
    }
    #[inline(always)]
    fn store3(self, v: &[__m256; 3], out: &mut [Vec3A]) {
        // SAFETY: see `splat`.
        let v = unsafe { untranspose(*v) };
        out[..8].copy_from_slice(&v);
    }

    #[inline(always)]
    fn load_idx(self, j: &[u32; 8]) -> __m256i {
        // SAFETY: see `splat`; `j` is 32 readable bytes.
        unsafe { _mm256_loadu_si256(j.as_ptr().cast()) }
    }
    #[inline(always)]
    fn idx_array(self, j: __m256i) -> [u32; 8] {
        let mut out = [0u32; 8];
        // SAFETY: see `splat`; `out` is 32 writable bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), j) };
        out
    }
    #[inline(always)]
    fn own(self, i0: usize) -> __m256i {
        // SAFETY: see `splat`.
        unsafe {
            _mm256_add_epi32(
                _mm256_set1_epi32(i0 as i32),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            )
        }
    }
    #[inline(always)]
    fn ne_bits(self, j: __m256i, x: u32) -> u32 {
        // SAFETY: see `splat`.
        let eq = unsafe {
            _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(
                j,
                _mm256_set1_epi32(x as i32),
            )))
        };
        !(eq as u32) & all_lanes(8)
    }
    #[inline(always)]
    fn select_idx(self, bits: u32, a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: see `splat`.
        unsafe {
            _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(b),
                _mm256_castsi256_ps(a),
                self.mask(bits),
            ))
        }
    }
    #[inline(always)]
    fn replace_idx(self, j: __m256i, x: u32, by: __m256i) -> __m256i {
        // One blend on the comparison's mask, not through `ne_bits`: this is on the way from
        // a partner's index to its loads.
        // SAFETY: see `splat`.
        unsafe {
            let is_x = _mm256_cmpeq_epi32(j, _mm256_set1_epi32(x as i32));
            _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(j),
                _mm256_castsi256_ps(by),
                _mm256_castsi256_ps(is_x),
            ))
        }
    }
    #[inline(always)]
    fn to_idx(self, a: __m256) -> __m256i {
        // SAFETY: see `splat`.
        unsafe { _mm256_cvttps_epi32(a) }
    }
    #[inline(always)]
    fn add_idx(self, a: __m256i, k: u32) -> __m256i {
        // SAFETY: see `splat`.
        unsafe { _mm256_add_epi32(a, _mm256_set1_epi32(k as i32)) }
    }

    #[inline(always)]
    fn places(self, len: usize, j: __m256i) -> Places {
        // The indices are checked and scaled in the vector, then read as four pairs of byte
        // offsets: fewer instructions than eight scalar indices, bounds checks and shifts.
        Places {
            offsets: byte_offsets(j, len),
            len,
        }
    }
    #[inline(always)]
    fn gather3_at(self, v: &[Vec3A], places: Places) -> [__m256; 3] {
        if v.len() < places.len {
            index_past(v.len());
        }
        let (lo, hi) = at_offsets(v, places.offsets);
        // SAFETY: see `splat`.
        unsafe { transpose(lo, hi) }
    }
    #[inline(always)]
    fn gather3(self, v: &[Vec3A], j: __m256i) -> [__m256; 3] {
        self.gather3_at(v, self.places(v.len(), j))
    }
    #[inline(always)]
    fn gather3_masked(self, v: &[Vec3A], j: __m256i, bits: u32) -> [__m256; 3] {
        let bits = bits & all_lanes(8);
        if bits == 0 {
            return [self.splat(0.0); 3];
        }
        let m = self.mask(bits);
        // SAFETY: see `splat`. The lanes outside `bits` read element 0 (there is one: a lane
        // inside reads an element, checked) and are zeroed after.
        unsafe {
            let j = _mm256_and_si256(j, _mm256_castps_si256(m));
            let [x, y, z] = self.gather3(v, j);
            [
                _mm256_and_ps(x, m),
                _mm256_and_ps(y, m),
                _mm256_and_ps(z, m),
            ]
        }
    }

    #[inline(always)]
    fn slot_idx(self, rows: &[u32], g: usize, at: usize) -> __m256i {
        let (a, b) = (&rows[at..at + 4], &rows[g + at..g + at + 4]);
        // SAFETY: see `splat`; `a` and `b` are 16 readable bytes each.
        unsafe {
            _mm256_set_m128i(
                _mm_loadu_si128(b.as_ptr().cast()),
                _mm_loadu_si128(a.as_ptr().cast()),
            )
        }
    }
    #[inline(always)]
    fn slot_f32(self, rests: &[f32], g: usize, at: usize) -> __m256 {
        let four = |at: usize| -> __m128 { glam::Vec4::from_slice(&rests[at..at + 4]).into() };
        // SAFETY: see `splat`.
        unsafe { _mm256_set_m128(four(g + at), four(at)) }
    }

    #[inline(always)]
    fn melted(self, j: __m256i, i0: usize, melt: (u64, u32)) -> u32 {
        let step = crate::sim::cpu::springs::melt_step_hash(melt.0);
        // SAFETY: see `splat`.
        unsafe {
            let i = self.own(i0);
            let (a, b) = (_mm256_min_epu32(i, j), _mm256_max_epu32(i, j));
            let h = hash32(_mm256_xor_si256(
                a,
                hash32(_mm256_xor_si256(b, _mm256_set1_epi32(step as i32))),
            ));
            // h < threshold unsigned, as signed after flipping the top bits.
            let top = _mm256_set1_epi32(i32::MIN);
            let below = _mm256_cmpgt_epi32(
                _mm256_xor_si256(_mm256_set1_epi32(melt.1 as i32), top),
                _mm256_xor_si256(h, top),
            );
            let empty = _mm256_cmpeq_epi32(j, _mm256_set1_epi32(NO_PARTNER as i32));
            _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_andnot_si256(empty, below))) as u32
        }
    }

    #[inline(always)]
    fn compress_idx(self, bits: u32, j: __m256i, out: &mut [u32]) {
        let out: &mut [u32; 8] = (&mut out[..8]).try_into().expect("eight indices");
        // SAFETY: see `splat`; `out` is 32 writable bytes.
        unsafe {
            // The kept lanes' numbers, three bits each, moved to the front by one permute.
            let packed = _mm256_set1_epi32(COMPRESS8[(bits & 0xFF) as usize] as i32);
            let shift = _mm256_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21);
            let from = _mm256_and_si256(_mm256_srlv_epi32(packed, shift), _mm256_set1_epi32(7));
            _mm256_storeu_si256(
                out.as_mut_ptr().cast(),
                _mm256_permutevar8x32_epi32(j, from),
            );
        }
    }

    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        // SAFETY: a prefetch reads nothing and never faults, whatever the address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p.cast()) }
    }
}

/// [`crate::sim::cpu::springs::hash32`] lane by lane.
#[inline(always)]
fn hash32(mut x: __m256i) -> __m256i {
    // SAFETY: called only by `Avx2::melted`, whose token proves the CPU has AVX2.
    unsafe {
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<16>(x));
        x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x7feb_352d));
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<15>(x));
        x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x846c_a68b_u32 as i32));
        _mm256_xor_si256(x, _mm256_srli_epi32::<16>(x))
    }
}

/// For each mask of eight lanes, its set lanes' numbers in order, three bits each from the
/// lowest (the rest 0): [`Avx2::compress_idx`]'s permute.
const COMPRESS8: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut m = 0;
    while m < 256 {
        let (mut packed, mut n, mut l) = (0u32, 0, 0);
        while l < 8 {
            if m & (1 << l) != 0 {
                packed |= l << (3 * n);
                n += 1;
            }
            l += 1;
        }
        table[m] = packed;
        m += 1;
    }
    table
};

/// The halves of sixteen lanes' arrays.
#[inline(always)]
fn halves<T: Copy>(v: &[T; 16]) -> [[T; 8]; 2] {
    [
        [v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]],
        [v[8], v[9], v[10], v[11], v[12], v[13], v[14], v[15]],
    ]
}

#[inline(always)]
fn join<T: Copy>([a, b]: [[T; 8]; 2]) -> [T; 16] {
    [
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], b[0], b[1], b[2], b[3], b[4], b[5], b[6],
        b[7],
    ]
}

type F2 = [__m256; 2];

impl Simd<16> for Avx2x2 {
    type F = F2;
    type I = [__m256i; 2];
    type At = [Places; 2];
    type M = F2;

    #[inline(always)]
    fn vectorize<K: Kernel>(self, f: K) -> K::Out {
        #[target_feature(enable = "avx2,f16c")]
        #[inline]
        fn run<K: Kernel>(f: K) -> K::Out {
            f.run()
        }
        // SAFETY: the token proves the CPU has AVX2 and F16C.
        unsafe { run(f) }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> F2 {
        let h = self.0.splat(x);
        [h, h]
    }
    #[inline(always)]
    fn add(self, a: F2, b: F2) -> F2 {
        [self.0.add(a[0], b[0]), self.0.add(a[1], b[1])]
    }
    #[inline(always)]
    fn sub(self, a: F2, b: F2) -> F2 {
        [self.0.sub(a[0], b[0]), self.0.sub(a[1], b[1])]
    }
    #[inline(always)]
    fn mul(self, a: F2, b: F2) -> F2 {
        [self.0.mul(a[0], b[0]), self.0.mul(a[1], b[1])]
    }
    #[inline(always)]
    fn div(self, a: F2, b: F2) -> F2 {
        [self.0.div(a[0], b[0]), self.0.div(a[1], b[1])]
    }
    #[inline(always)]
    fn sqrt(self, a: F2) -> F2 {
        [self.0.sqrt(a[0]), self.0.sqrt(a[1])]
    }
    #[inline(always)]
    fn abs(self, a: F2) -> F2 {
        [self.0.abs(a[0]), self.0.abs(a[1])]
    }
    #[inline(always)]
    fn floor(self, a: F2) -> F2 {
        [self.0.floor(a[0]), self.0.floor(a[1])]
    }
    #[inline(always)]
    fn min(self, a: F2, b: F2) -> F2 {
        [self.0.min(a[0], b[0]), self.0.min(a[1], b[1])]
    }
    #[inline(always)]
    fn max(self, a: F2, b: F2) -> F2 {
        [self.0.max(a[0], b[0]), self.0.max(a[1], b[1])]
    }

    #[inline(always)]
    fn gt(self, a: F2, b: F2) -> F2 {
        [self.0.gt(a[0], b[0]), self.0.gt(a[1], b[1])]
    }
    #[inline(always)]
    fn lt(self, a: F2, b: F2) -> F2 {
        [self.0.lt(a[0], b[0]), self.0.lt(a[1], b[1])]
    }
    #[inline(always)]
    fn le(self, a: F2, b: F2) -> F2 {
        [self.0.le(a[0], b[0]), self.0.le(a[1], b[1])]
    }
    #[inline(always)]
    fn not_le(self, a: F2, b: F2) -> F2 {
        [self.0.not_le(a[0], b[0]), self.0.not_le(a[1], b[1])]
    }
    #[inline(always)]
    fn bits(self, m: F2) -> u32 {
        self.0.bits(m[0]) | self.0.bits(m[1]) << 8
    }
    #[inline(always)]
    fn mask(self, bits: u32) -> F2 {
        [self.0.mask(bits & 0xFF), self.0.mask((bits >> 8) & 0xFF)]
    }
    #[inline(always)]
    fn select(self, m: F2, a: F2, b: F2) -> F2 {
        [
            self.0.select(m[0], a[0], b[0]),
            self.0.select(m[1], a[1], b[1]),
        ]
    }

    #[inline(always)]
    fn load(self, v: &[f32; 16]) -> F2 {
        let [lo, hi] = halves(v);
        [self.0.load(&lo), self.0.load(&hi)]
    }
    #[inline(always)]
    fn store(self, v: F2) -> [f32; 16] {
        join([self.0.store(v[0]), self.0.store(v[1])])
    }
    #[inline(always)]
    fn load3(self, v: &[Vec3A]) -> [F2; 3] {
        let v = &v[..16];
        let (lo, hi) = (rows8(&v[..8]), rows8(&v[8..]));
        [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]]
    }
    #[inline(always)]
    fn store3(self, v: &[F2; 3], out: &mut [Vec3A]) {
        let out = &mut out[..16];
        self.0.store3(&[v[0][0], v[1][0], v[2][0]], &mut out[..8]);
        self.0.store3(&[v[0][1], v[1][1], v[2][1]], &mut out[8..]);
    }

    #[inline(always)]
    fn load_idx(self, j: &[u32; 16]) -> [__m256i; 2] {
        let [lo, hi] = halves(j);
        [self.0.load_idx(&lo), self.0.load_idx(&hi)]
    }
    #[inline(always)]
    fn idx_array(self, j: [__m256i; 2]) -> [u32; 16] {
        join([self.0.idx_array(j[0]), self.0.idx_array(j[1])])
    }
    #[inline(always)]
    fn own(self, i0: usize) -> [__m256i; 2] {
        [self.0.own(i0), self.0.own(i0 + 8)]
    }
    #[inline(always)]
    fn ne_bits(self, j: [__m256i; 2], x: u32) -> u32 {
        self.0.ne_bits(j[0], x) | self.0.ne_bits(j[1], x) << 8
    }
    #[inline(always)]
    fn select_idx(self, bits: u32, a: [__m256i; 2], b: [__m256i; 2]) -> [__m256i; 2] {
        [
            self.0.select_idx(bits & 0xFF, a[0], b[0]),
            self.0.select_idx(bits >> 8, a[1], b[1]),
        ]
    }
    #[inline(always)]
    fn replace_idx(self, j: [__m256i; 2], x: u32, by: [__m256i; 2]) -> [__m256i; 2] {
        [
            self.0.replace_idx(j[0], x, by[0]),
            self.0.replace_idx(j[1], x, by[1]),
        ]
    }
    #[inline(always)]
    fn to_idx(self, a: F2) -> [__m256i; 2] {
        [self.0.to_idx(a[0]), self.0.to_idx(a[1])]
    }
    #[inline(always)]
    fn add_idx(self, a: [__m256i; 2], k: u32) -> [__m256i; 2] {
        [self.0.add_idx(a[0], k), self.0.add_idx(a[1], k)]
    }

    #[inline(always)]
    fn melted(self, j: [__m256i; 2], i0: usize, melt: (u64, u32)) -> u32 {
        self.0.melted(j[0], i0, melt) | self.0.melted(j[1], i0 + 8, melt) << 8
    }
    #[inline(always)]
    fn compress_idx(self, bits: u32, j: [__m256i; 2], out: &mut [u32]) {
        let out = &mut out[..16];
        let low = (bits & 0xFF).count_ones() as usize;
        self.0.compress_idx(bits, j[0], &mut out[..8]);
        self.0.compress_idx(bits >> 8, j[1], &mut out[low..low + 8]);
    }

    #[inline(always)]
    fn places(self, len: usize, j: [__m256i; 2]) -> [Places; 2] {
        [self.0.places(len, j[0]), self.0.places(len, j[1])]
    }
    #[inline(always)]
    fn gather3_at(self, v: &[Vec3A], at: [Places; 2]) -> [F2; 3] {
        let (lo, hi) = (self.0.gather3_at(v, at[0]), self.0.gather3_at(v, at[1]));
        [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]]
    }
    #[inline(always)]
    fn gather3(self, v: &[Vec3A], j: [__m256i; 2]) -> [F2; 3] {
        let (lo, hi) = (self.0.gather3(v, j[0]), self.0.gather3(v, j[1]));
        [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]]
    }
    #[inline(always)]
    fn gather3_masked(self, v: &[Vec3A], j: [__m256i; 2], bits: u32) -> [F2; 3] {
        let (lo, hi) = (
            self.0.gather3_masked(v, j[0], bits & 0xFF),
            self.0.gather3_masked(v, j[1], bits >> 8),
        );
        [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]]
    }

    #[inline(always)]
    fn slot_idx(self, rows: &[u32], g: usize, at: usize) -> [__m256i; 2] {
        [
            self.0.slot_idx(rows, g, at),
            self.0.slot_idx(&rows[2 * g..], g, at),
        ]
    }
    #[inline(always)]
    fn slot_f32(self, rests: &[f32], g: usize, at: usize) -> F2 {
        [
            self.0.slot_f32(rests, g, at),
            self.0.slot_f32(&rests[2 * g..], g, at),
        ]
    }

    #[inline(always)]
    fn prefetch<T>(self, p: *const T) {
        self.0.prefetch(p);
    }
}

impl Packed16 for Avx2x2 {
    #[inline(always)]
    fn halves(self, h: &[u16; 16]) -> F2 {
        // SAFETY: the token proves the CPU has F16C (and AVX2); `h` is 32 readable bytes.
        unsafe {
            let h = _mm256_loadu_si256(h.as_ptr().cast());
            [
                _mm256_cvtph_ps(_mm256_castsi256_si128(h)),
                _mm256_cvtph_ps(_mm256_extracti128_si256::<1>(h)),
            ]
        }
    }
}
