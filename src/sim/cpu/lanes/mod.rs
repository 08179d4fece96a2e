//! The lane types the fused step's kernels are written over: `N` beads, one a lane, and the
//! handful of operations the spring and bead kernels use. Each operation is the IEEE
//! operation of one lane (no fused multiply-add), so a kernel written once over [`Simd`]
//! gives every lane type the scalar path's result bit for bit.
//!
//! The implementations, one file each, are where the crate's SIMD `unsafe` and
//! `cfg(target_arch)` live: [`portable`] (arrays of `f32`, every CPU, and the only one that
//! runs the sixteen-lane logic's tests on a CPU without AVX-512), and on x86-64 [`sse`] (4),
//! [`avx2`] (8, and 16 as two halves) and [`avx512`] (16). A token of an x86 lane type is
//! made only where the CPU has its features, so its safe operations never run elsewhere.
//!
//! A kernel enters its lanes through [`Simd::vectorize`], which runs it ([`Kernel::run`])
//! inside a function compiled for the lane type's features; `run`, every kernel function it
//! calls and every operation are `#[inline(always)]`, so the whole kernel is compiled there.
//! (A closure in their place is inlined only where LLVM finds it cheap enough: where it is
//! not, every operation is left a call and the kernel runs ten times slower.)

use glam::Vec3A;

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
pub(crate) mod portable;
#[cfg(target_arch = "x86_64")]
pub(crate) mod sse;

/// Four lanes: SSE on x86-64, the portable lanes elsewhere.
#[cfg(target_arch = "x86_64")]
pub(crate) type Four = sse::Sse;
#[cfg(not(target_arch = "x86_64"))]
pub(crate) type Four = portable::Portable<4>;

/// The four lanes, which every CPU runs.
#[inline(always)]
pub(crate) fn four() -> Four {
    Four::default()
}

/// The lane types the fused step's kernels are built on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Width {
    /// Sixteen lanes in AVX-512 registers.
    Avx512,
    /// Sixteen lanes in two AVX2 registers each.
    Avx2x2,
    /// Eight lanes in AVX2 registers.
    Avx2,
    /// [`Four`].
    Four,
    /// Sixteen portable lanes (every CPU; for tests).
    Portable16,
}

/// A kernel over whichever lane type [`visit`] hands it.
pub(crate) trait Visit {
    type Out;
    fn sixteen<S: Packed16>(self, s: S) -> Self::Out;
    fn eight<S: Simd<8>>(self, s: S) -> Self::Out;
    fn four<S: Simd<4>>(self, s: S) -> Self::Out;
}

/// Whether this CPU runs the lane type.
pub(crate) fn runs(width: Width) -> bool {
    match width {
        #[cfg(target_arch = "x86_64")]
        Width::Avx512 => avx512::Avx512::new().is_some(),
        #[cfg(target_arch = "x86_64")]
        Width::Avx2x2 => avx2::Avx2x2::new().is_some(),
        #[cfg(target_arch = "x86_64")]
        Width::Avx2 => avx2::Avx2::new().is_some(),
        #[cfg(not(target_arch = "x86_64"))]
        Width::Avx512 | Width::Avx2x2 | Width::Avx2 => false,
        Width::Four | Width::Portable16 => true,
    }
}

/// Whether the lane type reads the packed table where the table packs, on this CPU: AVX-512
/// with the byte permute of VBMI, two AVX2 halves (faster than their own table reads at a
/// million beads, though the eight-lane AVX2 kernel on the table is faster still: see
/// doc/decisions.md), and the portable lanes (so that tests read the packing on every CPU).
pub(crate) fn reads_packed(width: Width) -> bool {
    match width {
        #[cfg(target_arch = "x86_64")]
        Width::Avx512 => avx512::Avx512::new().is_some_and(avx512::Avx512::has_vbmi),
        #[cfg(target_arch = "x86_64")]
        Width::Avx2x2 => avx2::Avx2x2::new().is_some(),
        Width::Portable16 => true,
        _ => false,
    }
}

/// Runs `kernel` over the lane type, or returns `None` where this CPU does not run it.
#[inline(always)]
pub(crate) fn visit<V: Visit>(width: Width, kernel: V) -> Option<V::Out> {
    match width {
        #[cfg(target_arch = "x86_64")]
        Width::Avx512 => avx512::Avx512::new().map(|s| kernel.sixteen(s)),
        #[cfg(target_arch = "x86_64")]
        Width::Avx2x2 => avx2::Avx2x2::new().map(|s| kernel.sixteen(s)),
        #[cfg(target_arch = "x86_64")]
        Width::Avx2 => avx2::Avx2::new().map(|s| kernel.eight(s)),
        #[cfg(not(target_arch = "x86_64"))]
        Width::Avx512 | Width::Avx2x2 | Width::Avx2 => None,
        Width::Four => Some(kernel.four(four())),
        Width::Portable16 => Some(kernel.sixteen(portable::Portable::<16>)),
    }
}

/// A kernel for [`Simd::vectorize`]. Its `run` must be `#[inline(always)]`.
pub(crate) trait Kernel {
    type Out;
    fn run(self) -> Self::Out;
}

/// A closure as a [`Kernel`], for tests: LLVM may leave its operations calls.
#[cfg(test)]
pub(crate) struct Closure<F>(pub F);

#[cfg(test)]
impl<R, F: FnOnce() -> R> Kernel for Closure<F> {
    type Out = R;
    #[inline(always)]
    fn run(self) -> R {
        (self.0)()
    }
}

/// `N` lanes of `f32` (`F`), of `u32` indices (`I`) and of booleans (`M`), and what the
/// kernels do with them. A token of the type (`self`) proves the CPU runs it.
///
/// Lane masks come in two forms: `M`, for [`Simd::select`], and a `u32` whose bit l is lane
/// l, for the kernels' control flow.
pub(crate) trait Simd<const N: usize>: Copy + Send + Sync {
    type F: Copy;
    type I: Copy;
    type M: Copy;
    /// Checked places to gather from ([`Simd::places`]).
    type At: Copy;

    /// Runs `kernel` compiled for this lane type's CPU features.
    fn vectorize<K: Kernel>(self, kernel: K) -> K::Out;

    fn splat(self, x: f32) -> Self::F;
    fn add(self, a: Self::F, b: Self::F) -> Self::F;
    fn sub(self, a: Self::F, b: Self::F) -> Self::F;
    fn mul(self, a: Self::F, b: Self::F) -> Self::F;
    fn div(self, a: Self::F, b: Self::F) -> Self::F;
    fn sqrt(self, a: Self::F) -> Self::F;
    fn abs(self, a: Self::F) -> Self::F;
    /// The largest integer not above `a`, as a float.
    fn floor(self, a: Self::F) -> Self::F;
    /// Lane-wise minimum and maximum of lanes that are not NaN.
    fn min(self, a: Self::F, b: Self::F) -> Self::F;
    fn max(self, a: Self::F, b: Self::F) -> Self::F;

    /// `a > b`, `a < b`, `a <= b` (false where either is NaN).
    fn gt(self, a: Self::F, b: Self::F) -> Self::M;
    fn lt(self, a: Self::F, b: Self::F) -> Self::M;
    fn le(self, a: Self::F, b: Self::F) -> Self::M;
    /// `!(a <= b)` (true where either is NaN).
    fn not_le(self, a: Self::F, b: Self::F) -> Self::M;
    fn bits(self, m: Self::M) -> u32;
    fn mask(self, bits: u32) -> Self::M;
    /// `a` in the lanes of `m`, `b` in the others.
    fn select(self, m: Self::M, a: Self::F, b: Self::F) -> Self::F;

    fn load(self, v: &[f32; N]) -> Self::F;
    fn store(self, v: Self::F) -> [f32; N];
    /// `v[..N]` as x, y, z rows (lane l is `v[l]`).
    fn load3(self, v: &[Vec3A]) -> [Self::F; 3];
    /// Writes the rows to `out[..N]`.
    fn store3(self, v: &[Self::F; 3], out: &mut [Vec3A]);

    fn load_idx(self, j: &[u32; N]) -> Self::I;
    fn idx_array(self, j: Self::I) -> [u32; N];
    /// `i0 + l` in lane l.
    fn own(self, i0: usize) -> Self::I;
    /// The lanes of `j` that are not `x`.
    fn ne_bits(self, j: Self::I, x: u32) -> u32;
    /// `a` in the lanes of `bits`, `b` in the others.
    fn select_idx(self, bits: u32, a: Self::I, b: Self::I) -> Self::I;
    /// `j` with the lanes that hold `x` replaced by `by`'s.
    #[inline(always)]
    fn replace_idx(self, j: Self::I, x: u32, by: Self::I) -> Self::I {
        self.select_idx(self.ne_bits(j, x), j, by)
    }
    /// The indices of floats that hold whole numbers in `0..2^24`.
    fn to_idx(self, a: Self::F) -> Self::I;
    /// `a + k` in every lane (no overflow).
    fn add_idx(self, a: Self::I, k: u32) -> Self::I;

    /// x, y and z of `v[idx[l]]`; panics if an index is past `v`.
    fn gather3(self, v: &[Vec3A], idx: Self::I) -> [Self::F; 3];
    /// Where [`Simd::gather3_at`] reads the elements `idx` of an array of `len` elements;
    /// panics if an index is not below `len`. Made a slot ahead, it takes the index
    /// arithmetic off the way to the loads.
    fn places(self, len: usize, idx: Self::I) -> Self::At;
    /// [`Simd::gather3`] at `places` made for an array as long as `v` or shorter.
    fn gather3_at(self, v: &[Vec3A], places: Self::At) -> [Self::F; 3];
    /// [`Simd::gather3`] in the lanes of `bits`, zero in the others (which read nothing).
    fn gather3_masked(self, v: &[Vec3A], idx: Self::I, bits: u32) -> [Self::F; 3];

    /// Slot `at.. at + 4` of each of the `N / 4` group rows that start `g` apart in `rows`
    /// (lane l reads `rows[(l / 4) * g + at + l % 4]`).
    fn slot_idx(self, rows: &[u32], g: usize, at: usize) -> Self::I {
        self.load_idx(&std::array::from_fn(|l| rows[(l / 4) * g + at + l % 4]))
    }
    /// [`Simd::slot_idx`] of the rest lengths.
    fn slot_f32(self, rests: &[f32], g: usize, at: usize) -> Self::F {
        self.load(&std::array::from_fn(|l| rests[(l / 4) * g + at + l % 4]))
    }

    /// The lanes (bit l for slot `j[l]` of bead `i0 + l`) whose spring melts this step, as
    /// [`crate::sim::cpu::springs::melt_cut`] decides for the scalar rows; empty slots never
    /// melt.
    #[inline(always)]
    fn melted(self, j: Self::I, i0: usize, melt: (u64, u32)) -> u32 {
        use crate::sim::cpu::springs::melt_cut;
        let j = self.idx_array(j);
        let mut bits = 0;
        for (l, &jl) in j.iter().enumerate() {
            if jl != crate::model::NO_PARTNER && melt_cut((i0 + l) as u32, jl, melt.0, melt.1) {
                bits |= 1 << l;
            }
        }
        bits
    }

    /// Writes the lanes of `bits` of `j` to `out[0..]`, in lane order (`bits.count_ones()`
    /// indices); `out` must hold `N`, as the lanes past those may be written too. The pair
    /// kernels' candidates ([`super::pair_lanes`]).
    #[inline(always)]
    fn compress_idx(self, bits: u32, j: Self::I, out: &mut [u32]) {
        let a = self.idx_array(j);
        let out = &mut out[..N];
        let mut n = 0;
        for (l, x) in a.into_iter().enumerate() {
            if bits & (1 << l) != 0 {
                out[n] = x;
                n += 1;
            }
        }
    }

    /// A hint that the line at `p` is read soon; nothing where the CPU has no such hint.
    fn prefetch<T>(self, p: *const T) {
        let _ = p;
    }
}

/// Sixteen lanes that read the packed table ([`super::packed_rows::PackedRows`]).
pub(crate) trait Packed16: Simd<16> {
    /// The sixteen three-byte partners of a slot (low byte first); `EMPTY` is
    /// [`crate::model::NO_PARTNER`].
    #[inline(always)]
    fn unpack_partners(self, bytes: &[u8; 48]) -> Self::I {
        use super::packed_rows::EMPTY;
        let j = std::array::from_fn(|l| {
            let b = &bytes[3 * l..3 * l + 3];
            match u32::from_le_bytes([b[0], b[1], b[2], 0]) {
                EMPTY => crate::model::NO_PARTNER,
                j => j,
            }
        });
        self.load_idx(&j)
    }
    /// Sixteen half floats as floats (exact).
    #[inline(always)]
    fn halves(self, h: &[u16; 16]) -> Self::F {
        self.load(&std::array::from_fn(|l| {
            half::f16::from_bits(h[l]).to_f32()
        }))
    }
}

/// x, y, z rows of `N` lanes.
pub(crate) type V3<S, const N: usize> = [<S as Simd<N>>::F; 3];

/// `a - b`, row by row.
#[inline(always)]
pub(crate) fn sub3<const N: usize, S: Simd<N>>(s: S, a: &V3<S, N>, b: &V3<S, N>) -> V3<S, N> {
    [s.sub(a[0], b[0]), s.sub(a[1], b[1]), s.sub(a[2], b[2])]
}

/// `a + b`, row by row.
#[inline(always)]
pub(crate) fn add3<const N: usize, S: Simd<N>>(s: S, a: &V3<S, N>, b: &V3<S, N>) -> V3<S, N> {
    [s.add(a[0], b[0]), s.add(a[1], b[1]), s.add(a[2], b[2])]
}

/// `a * k`, row by row.
#[inline(always)]
pub(crate) fn scale3<const N: usize, S: Simd<N>>(s: S, a: &V3<S, N>, k: S::F) -> V3<S, N> {
    [s.mul(a[0], k), s.mul(a[1], k), s.mul(a[2], k)]
}

/// `v` in every lane.
#[inline(always)]
pub(crate) fn splat3<const N: usize, S: Simd<N>>(s: S, v: Vec3A) -> V3<S, N> {
    [s.splat(v.x), s.splat(v.y), s.splat(v.z)]
}

/// (x*x + y*y) + z*z per lane: the order of glam's `Vec3A::dot`.
#[inline(always)]
pub(crate) fn dot<const N: usize, S: Simd<N>>(s: S, a: &V3<S, N>, b: &V3<S, N>) -> S::F {
    s.add(
        s.add(s.mul(a[0], b[0]), s.mul(a[1], b[1])),
        s.mul(a[2], b[2]),
    )
}

/// The lanes whose three components are finite (`Vec3A::is_finite`).
#[inline(always)]
pub(crate) fn finite_bits<const N: usize, S: Simd<N>>(s: S, v: &V3<S, N>) -> u32 {
    let inf = s.splat(f32::INFINITY);
    s.bits(s.lt(s.abs(v[0]), inf)) & s.bits(s.lt(s.abs(v[1]), inf)) & s.bits(s.lt(s.abs(v[2]), inf))
}

/// Every lane's bit.
#[inline(always)]
pub(crate) const fn all_lanes(n: usize) -> u32 {
    if n >= 32 { u32::MAX } else { (1 << n) - 1 }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;

    /// A binary operation of a lane type.
    type Op<const N: usize, T> = fn(T, <T as Simd<N>>::F, <T as Simd<N>>::F) -> <T as Simd<N>>::F;

    /// Every operation of a lane type against the portable lanes of its width, bit for bit,
    /// on values that include zeros of both signs, NaN, infinities and subnormals.
    fn same_as_portable<const N: usize, S: Simd<N>>(s: S) {
        let p = portable::Portable::<N>;
        let values = [
            0.0,
            -0.0,
            1.0,
            -1.5,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e-40,
            -3.25e7,
            2.5,
            7.0,
            -7.5,
            1e-9,
            0.3,
            -0.7,
            123.456,
        ];
        let a: [f32; N] = std::array::from_fn(|l| values[l % 16]);
        let b: [f32; N] = std::array::from_fn(|l| values[(l * 7 + 3) % 16]);
        let bits = |v: [f32; N]| v.map(f32::to_bits);
        s.vectorize(Closure(|| {
            let (x, y) = (s.load(&a), s.load(&b));
            let (px, py) = (p.load(&a), p.load(&b));
            let f2: [(Op<N, S>, Op<N, portable::Portable<N>>); 6] = [
                (S::add, portable::Portable::<N>::add),
                (S::sub, portable::Portable::<N>::sub),
                (S::mul, portable::Portable::<N>::mul),
                (S::div, portable::Portable::<N>::div),
                (S::min, portable::Portable::<N>::min),
                (S::max, portable::Portable::<N>::max),
            ];
            for (k, (f, g)) in f2.iter().enumerate() {
                if k >= 4 {
                    // min and max are only asked of numbers.
                    let ok = |v: f32| !v.is_nan();
                    let (a2, b2): ([f32; N], [f32; N]) = (
                        std::array::from_fn(|l| if ok(a[l]) { a[l] } else { 1.0 }),
                        std::array::from_fn(|l| if ok(b[l]) { b[l] } else { 2.0 }),
                    );
                    let r = s.store(f(s, s.load(&a2), s.load(&b2)));
                    assert_eq!(
                        bits(r),
                        bits(p.store(g(p, p.load(&a2), p.load(&b2)))),
                        "{k}"
                    );
                } else {
                    assert_eq!(
                        bits(s.store(f(s, x, y))),
                        bits(p.store(g(p, px, py))),
                        "{k}"
                    );
                }
            }
            assert_eq!(bits(s.store(s.sqrt(x))), bits(p.store(p.sqrt(px))));
            assert_eq!(bits(s.store(s.abs(x))), bits(p.store(p.abs(px))));
            assert_eq!(bits(s.store(s.floor(x))), bits(p.store(p.floor(px))));
            assert_eq!(s.bits(s.gt(x, y)), p.bits(p.gt(px, py)));
            assert_eq!(s.bits(s.lt(x, y)), p.bits(p.lt(px, py)));
            assert_eq!(s.bits(s.le(x, y)), p.bits(p.le(px, py)));
            assert_eq!(s.bits(s.not_le(x, y)), p.bits(p.not_le(px, py)));
            for m in [0, 1, 0x5, all_lanes(N), all_lanes(N) >> 1] {
                assert_eq!(s.bits(s.mask(m)), m);
                let r = s.store(s.select(s.mask(m), x, y));
                assert_eq!(bits(r), bits(p.store(p.select(p.mask(m), px, py))));
            }
            for m in [
                0,
                1,
                0x5,
                0xA6,
                all_lanes(N),
                all_lanes(N) >> 1,
                1 << (N - 1),
            ] {
                let m = m & all_lanes(N);
                let n = m.count_ones() as usize;
                let j: [u32; N] = std::array::from_fn(|l| (l * 7 + 3) as u32 | 0x8000_0000);
                let (mut out, mut want) = ([0u32; N], [0u32; N]);
                s.compress_idx(m, s.load_idx(&j), &mut out);
                p.compress_idx(m, p.load_idx(&j), &mut want);
                assert_eq!(out[..n], want[..n], "compress_idx {m:#x}");
                let lanes: Vec<u32> = (0..N).filter(|l| m & (1 << l) != 0).map(|l| j[l]).collect();
                assert_eq!(want[..n], lanes[..], "compress_idx {m:#x}");
            }
            // Melting: partners above and below the bead, empty slots, thresholds of none,
            // some and all, steps past 2^32.
            for (k, step) in [0u64, 1, 77, 1 << 33, u64::MAX].into_iter().enumerate() {
                let i0 = 1000 * k + 3;
                let j: [u32; N] = std::array::from_fn(|l| match l % 5 {
                    0 => crate::model::NO_PARTNER,
                    1 => (i0 + l) as u32 + 17,
                    2 => (i0 + l) as u32 - 2,
                    3 => (l * 7919) as u32,
                    _ => u32::MAX - 1,
                });
                for threshold in [1u32, 1 << 20, 1 << 31, u32::MAX] {
                    let melt = (step, threshold);
                    assert_eq!(
                        s.melted(s.load_idx(&j), i0, melt),
                        p.melted(p.load_idx(&j), i0, melt),
                        "melted at step {step}, threshold {threshold}"
                    );
                }
            }
            let v: Vec<Vec3A> = (0..40)
                .map(|k| Vec3A::new(k as f32, -(k as f32) * 0.5, 1e-3 * k as f32))
                .collect();
            let rows = s.load3(&v[3..]);
            let mut out = [Vec3A::NAN; N];
            s.store3(&rows, &mut out);
            assert_eq!(&out[..], &v[3..3 + N]);
            let j: [u32; N] = std::array::from_fn(|l| ((l * 5 + 2) % 40) as u32);
            let ji = s.load_idx(&j);
            assert_eq!(s.idx_array(ji), j);
            let g = s.gather3(&v, ji);
            s.store3(&g, &mut out);
            assert!((0..N).all(|l| out[l] == v[j[l] as usize]));
            let g = s.gather3_masked(&v, ji, 0b1011);
            s.store3(&g, &mut out);
            assert!((0..N).all(|l| out[l]
                == if 0b1011 & (1 << l) != 0 {
                    v[j[l] as usize]
                } else {
                    Vec3A::ZERO
                }));
            assert_eq!(s.idx_array(s.own(7)), std::array::from_fn(|l| 7 + l as u32));
            assert_eq!(s.ne_bits(ji, 2), p.ne_bits(p.load_idx(&j), 2));
            let own = s.own(100);
            assert_eq!(
                s.idx_array(s.select_idx(0b110, ji, own)),
                std::array::from_fn(|l| if 0b110 & (1 << l) != 0 {
                    j[l]
                } else {
                    100 + l as u32
                })
            );
            let holes: [u32; N] = std::array::from_fn(|l| if l % 3 == 1 { 2 } else { j[l] });
            assert_eq!(
                s.idx_array(s.replace_idx(s.load_idx(&holes), 2, own)),
                p.idx_array(p.replace_idx(p.load_idx(&holes), 2, p.own(100)))
            );
            // Places made for a shorter array read the same elements of a longer one.
            let g = s.gather3_at(&v, s.places(38, ji));
            s.store3(&g, &mut out);
            assert!((0..N).all(|l| out[l] == v[j[l] as usize]));
            let whole: [f32; N] = std::array::from_fn(|l| (l * 1000 + 3) as f32);
            assert_eq!(
                s.idx_array(s.add_idx(s.to_idx(s.load(&whole)), 5)),
                std::array::from_fn(|l| (l * 1000 + 8) as u32)
            );
            let rows: Vec<u32> = (0..200).collect();
            let r: Vec<f32> = (0..200).map(|k| k as f32 * 0.5).collect();
            assert_eq!(
                s.idx_array(s.slot_idx(&rows, 40, 8)),
                p.idx_array(p.slot_idx(&rows, 40, 8))
            );
            assert_eq!(
                bits(s.store(s.slot_f32(&r, 40, 8))),
                bits(p.store(p.slot_f32(&r, 40, 8)))
            );
        }));
    }

    /// A gather with an index past its array panics (and reads nothing), whichever lane it is
    /// in, and so do places made for a longer array than the one read.
    fn gathers_check_their_indices<const N: usize, S: Simd<N>>(s: S) {
        use std::panic::{AssertUnwindSafe, catch_unwind};
        let v = vec![Vec3A::ONE; 40];
        for lane in 0..N {
            let j: [u32; N] = std::array::from_fn(|l| if l == lane { 40 } else { l as u32 });
            let past = catch_unwind(AssertUnwindSafe(|| {
                s.vectorize(Closure(|| s.gather3(&v, s.load_idx(&j))))
            }));
            assert!(past.is_err(), "index 40 of 40 read in lane {lane}");
            let masked = catch_unwind(AssertUnwindSafe(|| {
                s.vectorize(Closure(|| s.gather3_masked(&v, s.load_idx(&j), 1 << lane)))
            }));
            assert!(masked.is_err(), "index 40 of 40 read in lane {lane}");
        }
        let j: [u32; N] = std::array::from_fn(|l| 20 + l as u32);
        let longer = catch_unwind(AssertUnwindSafe(|| {
            s.vectorize(Closure(|| {
                s.gather3_at(&v[..20], s.places(40, s.load_idx(&j)))
            }))
        }));
        assert!(longer.is_err(), "places for 40 read from 20");
    }

    /// [`same_as_portable`] and [`gathers_check_their_indices`].
    fn lane_type_checks<const N: usize, S: Simd<N>>(s: S) {
        same_as_portable(s);
        gathers_check_their_indices(s);
    }

    #[test]
    fn every_lane_type_this_cpu_runs_does_what_the_portable_lanes_do() {
        lane_type_checks(portable::Portable::<16>);
        #[cfg(target_arch = "x86_64")]
        {
            lane_type_checks(sse::Sse);
            if let Some(s) = avx2::Avx2::new() {
                lane_type_checks(s);
            }
            if let Some(s) = avx2::Avx2x2::new() {
                lane_type_checks(s);
            }
            if let Some(s) = avx512::Avx512::new() {
                lane_type_checks(s);
            }
        }
    }

    /// The packed partners and half floats, as the packed table's own reader gives them.
    fn unpacks_as_portable<S: Packed16>(s: S) {
        let p = portable::Portable::<16>;
        let bytes: [u8; 48] =
            std::array::from_fn(|k| if k / 3 == 5 { 0xFF } else { (k * 37) as u8 });
        let h: [u16; 16] = std::array::from_fn(|l| half::f16::from_f32(0.1 * l as f32).to_bits());
        s.vectorize(Closure(|| {
            assert_eq!(
                s.idx_array(s.unpack_partners(&bytes)),
                p.idx_array(p.unpack_partners(&bytes))
            );
            assert_eq!(
                p.idx_array(p.unpack_partners(&bytes))[5],
                crate::model::NO_PARTNER
            );
            let bits = |v: [f32; 16]| v.map(f32::to_bits);
            assert_eq!(bits(s.store(s.halves(&h))), bits(p.store(p.halves(&h))));
        }));
    }

    #[test]
    fn every_sixteen_lane_type_this_cpu_runs_unpacks_as_the_portable_lanes() {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(s) = avx2::Avx2x2::new() {
                unpacks_as_portable(s);
            }
            if let Some(s) = avx512::Avx512::new() {
                unpacks_as_portable(s);
            }
        }
        unpacks_as_portable(portable::Portable::<16>);
    }
}
