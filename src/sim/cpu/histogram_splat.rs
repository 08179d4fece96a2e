//! Stage `histogram_splat`: the paper's 3D histogram of bead positions, by cloud-in-cell.
//! CPU twin of `shaders/histogram_splat.wgsl`.
//!
//! Each axis fraction is rounded to 1/[`SPLAT_AXIS`] and the 8 weights are integer products
//! that add up to exactly [`SPLAT_ONE`], so the histogram is an integer grid that sums to
//! `beads * SPLAT_ONE` and does not depend on the order beads are added in.

use glam::Vec3A;

use crate::model::grid::{GridSpec, SPLAT_AXIS, ScaledBounds};

/// The 8 cloud-in-cell weights (corner order of [`GridSpec::corner_offsets`]) of a bead
/// `q` 64ths of a cell past its lower corner ([`GridSpec::locate`]).
#[inline(always)]
pub fn corner_weights(q: glam::UVec3) -> [u32; 8] {
    let (x, y, z) = (
        [SPLAT_AXIS - q.x, q.x],
        [SPLAT_AXIS - q.y, q.y],
        [SPLAT_AXIS - q.z, q.z],
    );
    let (yz00, yz10, yz01, yz11) = (y[0] * z[0], y[1] * z[0], y[0] * z[1], y[1] * z[1]);
    [
        x[0] * yz00,
        x[1] * yz00,
        x[0] * yz10,
        x[1] * yz10,
        x[0] * yz01,
        x[1] * yz01,
        x[0] * yz11,
        x[1] * yz11,
    ]
}

/// Adds every bead to `counts` (which [`super::histogram_clear`] sized and zeroed).
pub fn histogram_splat(grid: &GridSpec, pos: &[Vec3A], counts: &mut [u32]) {
    let offsets = grid.corner_offsets();
    // Neighbours in memory are neighbours in space (Morton order) and add to the same cells,
    // which chains each addition behind the previous one. Taking the beads from four
    // quarters in turn keeps four independent chains in flight; integer sums do not care.
    let quarter = pos.len() / 4;
    for k in 0..quarter {
        for k in [k, k + quarter, k + 2 * quarter, k + 3 * quarter] {
            splat_one(grid, &offsets, pos[k], counts);
        }
    }
    for &p in pos.iter().skip(4 * quarter) {
        splat_one(grid, &offsets, p, counts);
    }
}

/// Adds one bead at `p`. (A function, not a closure: the closure was left as a call per
/// bead, which costs more than the splat.)
#[inline(always)]
fn splat_one(grid: &GridSpec, offsets: &[usize; 8], p: Vec3A, counts: &mut [u32]) {
    let Some((base, q, _)) = grid.locate(p) else {
        return;
    };
    let w = corner_weights(q);
    for c in 0..8 {
        let cell = &mut counts[base + offsets[c]];
        *cell = cell.wrapping_add(w[c]);
    }
}

/// Fixed-point scale of the momentum splat: counts per (m/s × weight count), a power of two
/// so scaling is exact. Keep in sync with `shaders/histogram_splat.wgsl`.
pub const MOMENTUM_SCALE: f32 = 1.0 / 256.0;
/// Velocities are clamped to ±this per axis (m/s) before the momentum splat, so a cell's sum
/// cannot overflow its 32 bits (a faster bead has blown up; the blow-up guard stops it).
pub const MOMENTUM_MAX_M_S: f32 = 100.0;

/// A velocity component as the momentum splat counts it: NaN as zero, clamped to
/// ±[`MOMENTUM_MAX_M_S`].
#[inline(always)]
pub fn momentum_velocity(v: f32) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(-MOMENTUM_MAX_M_S, MOMENTUM_MAX_M_S)
    }
}

/// One bead's fixed-point momentum for a corner of weight `w` (its cloud-in-cell weight
/// times its material's viscosity weight): round(v w / 256), NaN as zero.
#[inline(always)]
pub fn momentum_count(v: f32, w: u32) -> u32 {
    floor_i32(momentum_velocity(v) * w as f32 * MOMENTUM_SCALE + 0.5) as u32
}

/// `x.floor() as i32` for a number (not NaN), without the library call `floor` is where the
/// CPU has no rounding instruction: the truncation, one less where it went above `x`.
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t.saturating_sub(((t as f32) > x) as i32)
}

/// What the momentum splat adds for one bead: its first cell, its eight corners' weights
/// (times its material's), and its velocity as [`momentum_velocity`] takes it; `None` for a
/// bead of no weight or outside the grid.
#[inline(always)]
fn momentum_bead(
    grid: &GridSpec,
    p: Vec3A,
    v: Vec3A,
    wm: u32,
) -> Option<(usize, [u32; 8], [f32; 3])> {
    if wm == 0 {
        return None;
    }
    let (base, q, _) = grid.locate(p)?;
    let v = [v.x, v.y, v.z].map(momentum_velocity);
    Some((base, corner_weights(q).map(|w| w * wm), v))
}

/// Stage `momentum_splat` (the liquid viscosity's): adds every bead's viscosity-weighted
/// momentum and weight to `momentum` ([x, y, z] as wrapping i32 sums, then the weight), by the
/// splat's own cloud-in-cell weights, as integers so the sums do not depend on the order.
/// `weight` is each material's viscosity weight ([`super::super::params::Coefficients`]).
pub fn momentum_splat(
    grid: &GridSpec,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    weight: &[u32; crate::model::MAX_MATERIALS],
    momentum: &mut Vec<[u32; 4]>,
) {
    momentum.clear();
    momentum.resize(grid.cells(), [0; 4]);
    #[cfg(target_arch = "x86_64")]
    #[expect(
        unsafe_code,
        reason = "target-feature functions, each called where its feature was checked"
    )]
    if crate::sim::cpu::avx512::available() {
        // SAFETY: the CPU has AVX-512F (checked just above); the kernel is safe code.
        unsafe { lanes16::momentum_avx512(grid, pos, vel, material, weight, momentum) };
    } else if crate::sim::cpu::avx2::available() {
        // SAFETY: the CPU has AVX2 (checked just above); the kernel is safe code.
        unsafe { lanes8::momentum_avx2(grid, pos, vel, material, weight, momentum) };
    } else {
        momentum_splat_sse(grid, pos, vel, material, weight, momentum);
    }
    #[cfg(not(target_arch = "x86_64"))]
    momentum_splat_scalar(grid, pos, vel, material, weight, momentum);
}

/// [`momentum_splat`] one count at a time, into a cleared `momentum`.
#[cfg_attr(
    target_arch = "x86_64",
    allow(dead_code, reason = "the tests' reference")
)]
fn momentum_splat_scalar(
    grid: &GridSpec,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    weight: &[u32; crate::model::MAX_MATERIALS],
    momentum: &mut [[u32; 4]],
) {
    let offsets = grid.corner_offsets();
    for ((p, v), &m) in pos.iter().zip(vel).zip(material) {
        let wm = weight[m as usize];
        if wm == 0 {
            continue;
        }
        let Some((base, q, _)) = grid.locate(*p) else {
            continue;
        };
        let w = corner_weights(q);
        for c in 0..8 {
            let w = w[c] * wm;
            let cell = &mut momentum[base + offsets[c]];
            cell[0] = cell[0].wrapping_add(momentum_count(v.x, w));
            cell[1] = cell[1].wrapping_add(momentum_count(v.y, w));
            cell[2] = cell[2].wrapping_add(momentum_count(v.z, w));
            cell[3] = cell[3].wrapping_add(w);
        }
    }
}

/// [`momentum_splat_scalar`] with a corner's three counts in SSE lanes: the same operations
/// per lane ([`momentum_count`]: the velocity clamped once per bead rather than once per
/// corner), so the same counts.
#[cfg(target_arch = "x86_64")]
#[cfg_attr(test, allow(dead_code, reason = "tested where the CPU has no AVX2"))]
fn momentum_splat_sse(
    grid: &GridSpec,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    weight: &[u32; crate::model::MAX_MATERIALS],
    momentum: &mut [[u32; 4]],
) {
    use safe_arch::*;
    let offsets = grid.corner_offsets();
    let (scale, half) = (set_splat_m128(MOMENTUM_SCALE), set_splat_m128(0.5));
    for ((p, v), &m) in pos.iter().zip(vel).zip(material) {
        let Some((base, w, [x, y, z])) = momentum_bead(grid, *p, *v, weight[m as usize]) else {
            continue;
        };
        let v = m128::from([x, y, z, 0.0]);
        for c in 0..8 {
            let w = w[c];
            // round(v w / 256): floor(x) as the truncation, less one where it went above.
            let x = add_m128(mul_m128(mul_m128(v, set_splat_m128(w as f32)), scale), half);
            let t = truncate_m128_to_m128i(x);
            let above = cmp_gt_mask_m128(convert_to_m128_from_i32_m128i(t), x);
            let mut counts: [u32; 4] = add_i32_m128i(t, cast_to_m128i_from_m128(above)).into();
            counts[3] = w;
            let cell = &mut momentum[base + offsets[c]];
            *cell = add_i32_m128i(m128i::from(*cell), m128i::from(counts)).into();
        }
    }
}

/// [`histogram_splat`] for the fast path: eight beads at a time where the CPU has AVX2 (the
/// same counts, tested in this file).
pub fn histogram_splat_fast(grid: &GridSpec, pos: &[Vec3A], counts: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if crate::sim::cpu::avx2::available() {
        lanes8::splat::<false>(grid, pos, counts, 0.0);
        return;
    }
    histogram_splat(grid, pos, counts);
}

/// [`histogram_splat_fast`] that also takes the beads' [`ScaledBounds`] with `inv_cell` as it
/// goes, so a grid guessed from an earlier step's bounds can be checked without a pass of
/// its own.
pub fn histogram_splat_fast_bounded(
    grid: &GridSpec,
    pos: &[Vec3A],
    counts: &mut [u32],
    inv_cell: f32,
) -> ScaledBounds {
    #[cfg(target_arch = "x86_64")]
    if crate::sim::cpu::avx2::available() {
        return lanes8::splat::<true>(grid, pos, counts, inv_cell);
    }
    histogram_splat(grid, pos, counts);
    let mut b = ScaledBounds::default();
    for p in pos {
        b.add(*p, inv_cell);
    }
    b
}

/// The momentum splat four corners at a time, in the quarters of AVX-512 lanes.
#[cfg(target_arch = "x86_64")]
mod lanes16 {
    use std::arch::x86_64::*;

    use glam::Vec3A;

    use crate::model::grid::GridSpec;
    use crate::sim::cpu::avx2;

    /// The eight-lane momentum splat with four corners at a time (two neighbours along x
    /// in two rows): the same operations per lane, so the same counts.
    #[target_feature(enable = "avx512f")]
    pub(super) fn momentum_avx512(
        grid: &GridSpec,
        pos: &[Vec3A],
        vel: &[Vec3A],
        material: &[u8],
        weight: &[u32; crate::model::MAX_MATERIALS],
        momentum: &mut [[u32; 4]],
    ) {
        use super::{MOMENTUM_SCALE, momentum_bead};
        let offsets = grid.corner_offsets();
        // Corners 2k, 2k + 1 are neighbours along x, and a row is more than two cells.
        debug_assert!((0..4).all(|p| offsets[2 * p + 1] == offsets[2 * p] + 1));
        debug_assert!(offsets[2] >= 2 && offsets[6] - offsets[4] >= 2);
        let (scale, half, one) = (
            _mm512_set1_ps(MOMENTUM_SCALE),
            _mm512_set1_ps(0.5),
            _mm512_set1_epi32(1),
        );
        // The fourth lane of each corner holds its weight.
        const WEIGHT_LANES: u16 = 0x8888;
        for ((p, v), &m) in pos.iter().zip(vel).zip(material) {
            let Some((base, w, [x, y, z])) = momentum_bead(grid, *p, *v, weight[m as usize]) else {
                continue;
            };
            let v = _mm512_broadcast_f32x4(_mm_setr_ps(x, y, z, 0.0));
            for c in [0, 4] {
                let ws = [w[c], w[c + 1], w[c + 2], w[c + 3]].map(|x| x as i32);
                let wi = _mm512_setr_epi32(
                    ws[0], ws[0], ws[0], ws[0], ws[1], ws[1], ws[1], ws[1], ws[2], ws[2], ws[2],
                    ws[2], ws[3], ws[3], ws[3], ws[3],
                );
                // round(v w / 256) as the eight-lane splat takes it: `w as f32`, then floor
                // as the truncation, less one where it went above.
                let wf = _mm512_cvtepu32_ps(wi);
                let x = _mm512_add_ps(_mm512_mul_ps(_mm512_mul_ps(v, wf), scale), half);
                let t = _mm512_cvttps_epi32(x);
                let above = _mm512_cmp_ps_mask::<_CMP_GT_OS>(_mm512_cvtepi32_ps(t), x);
                let counts = _mm512_mask_sub_epi32(t, above, t, one);
                let counts = _mm512_mask_mov_epi32(counts, WEIGHT_LANES, wi);
                // (No closures for the two rows: a closure does not take the target
                // features, and its loads would be left calls.)
                let (a0, a1) = (base + offsets[c], base + offsets[c + 2]);
                let lo = avx2::load_cells((&momentum[a0..a0 + 2]).try_into().expect("x pair"));
                let hi = avx2::load_cells((&momentum[a1..a1 + 2]).try_into().expect("x pair"));
                let sum = _mm512_add_epi32(
                    _mm512_inserti64x4::<1>(_mm512_castsi256_si512(lo), hi),
                    counts,
                );
                let lo: &mut [[u32; 4]; 2] =
                    (&mut momentum[a0..a0 + 2]).try_into().expect("x pair");
                avx2::store_cells(lo, _mm512_castsi512_si256(sum));
                let hi: &mut [[u32; 4]; 2] =
                    (&mut momentum[a1..a1 + 2]).try_into().expect("x pair");
                avx2::store_cells(hi, _mm512_extracti64x4_epi64::<1>(sum));
            }
        }
    }
}

/// The splat eight beads at a time: [`GridSpec::locate`] and [`corner_weights`] in the eight
/// AVX lanes, each lane doing the scalar operations in the same order (so the same cells,
/// weights), then the additions one by one.
#[cfg(target_arch = "x86_64")]
mod lanes8 {
    use std::arch::x86_64::*;

    use glam::Vec3A;

    use super::splat_one;
    use crate::model::grid::{GridSpec, SPLAT_AXIS, ScaledBounds};
    use crate::sim::cpu::avx2::{self, transpose};

    /// See [`super::histogram_splat_fast`]; with `BOUNDS`, also the beads' bounds with
    /// `inv_cell` ([`super::histogram_splat_fast_bounded`]; else the default bounds).
    pub fn splat<const BOUNDS: bool>(
        grid: &GridSpec,
        pos: &[Vec3A],
        counts: &mut [u32],
        inv_cell: f32,
    ) -> ScaledBounds {
        assert!(avx2::available(), "the eight-lane splat needs AVX2");
        #[expect(
            unsafe_code,
            reason = "a target-feature function; AVX2 was checked just above"
        )]
        // SAFETY: the CPU has AVX2 (asserted above); the kernel itself is safe code.
        unsafe {
            splat_avx2::<BOUNDS>(grid, pos, counts, inv_cell)
        }
    }

    /// [`super::momentum_splat_sse`] with two corners at a time, neighbours along x, in the
    /// halves of AVX2 lanes (the same operations per lane, so the same counts), and their two
    /// cells updated as one.
    #[target_feature(enable = "avx2")]
    pub(super) fn momentum_avx2(
        grid: &GridSpec,
        pos: &[Vec3A],
        vel: &[Vec3A],
        material: &[u8],
        weight: &[u32; crate::model::MAX_MATERIALS],
        momentum: &mut [[u32; 4]],
    ) {
        use super::{MOMENTUM_SCALE, momentum_bead};
        let offsets = grid.corner_offsets();
        debug_assert!((0..4).all(|p| offsets[2 * p + 1] == offsets[2 * p] + 1));
        let (scale, half) = (_mm256_set1_ps(MOMENTUM_SCALE), _mm256_set1_ps(0.5));
        for ((p, v), &m) in pos.iter().zip(vel).zip(material) {
            let Some((base, w, [x, y, z])) = momentum_bead(grid, *p, *v, weight[m as usize]) else {
                continue;
            };
            let v = _mm256_setr_ps(x, y, z, 0.0, x, y, z, 0.0);
            for pair in 0..4 {
                let (w0, w1) = (w[2 * pair], w[2 * pair + 1]);
                let wf = _mm256_setr_ps(
                    w0 as f32, w0 as f32, w0 as f32, w0 as f32, w1 as f32, w1 as f32, w1 as f32,
                    w1 as f32,
                );
                // round(v w / 256): floor(x) as the truncation, less one where it went above.
                let x = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(v, wf), scale), half);
                let t = _mm256_cvttps_epi32(x);
                let above = _mm256_cmp_ps::<_CMP_GT_OS>(_mm256_cvtepi32_ps(t), x);
                let counts = _mm256_add_epi32(t, _mm256_castps_si256(above));
                // The weights in lanes 3 and 7.
                let counts = _mm256_blend_epi32::<0b1000_1000>(
                    counts,
                    _mm256_setr_epi32(0, 0, 0, w0 as i32, 0, 0, 0, w1 as i32),
                );
                let at = base + offsets[2 * pair];
                let cells: &mut [[u32; 4]; 2] =
                    (&mut momentum[at..at + 2]).try_into().expect("x pair");
                let sum = _mm256_add_epi32(avx2::load_cells(cells), counts);
                avx2::store_cells(cells, sum);
            }
        }
    }

    /// `floor(v)` per lane as integers, as [`crate::model::grid::floor_i32`] does it.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn floor_i32(v: __m256) -> __m256i {
        let t = _mm256_cvttps_epi32(v);
        let above = _mm256_cmp_ps::<_CMP_GT_OS>(_mm256_cvtepi32_ps(t), v);
        _mm256_add_epi32(t, _mm256_castps_si256(above))
    }

    #[target_feature(enable = "avx2")]
    fn splat_avx2<const BOUNDS: bool>(
        grid: &GridSpec,
        pos: &[Vec3A],
        counts: &mut [u32],
        inv_cell: f32,
    ) -> ScaledBounds {
        // The lanes' cell indices are i32: grids are at most `grid::MAX_CELLS` (2^22) cells.
        debug_assert!(grid.cells() <= i32::MAX as usize);
        let offsets = grid.corner_offsets();
        debug_assert!((0..4).all(|p| offsets[2 * p + 1] == offsets[2 * p] + 1));
        let [_, sy, sz] = grid.strides();
        let o = grid.origin_m;
        let origin = [
            _mm256_set1_ps(o.x),
            _mm256_set1_ps(o.y),
            _mm256_set1_ps(o.z),
        ];
        let inv = _mm256_set1_ps(grid.inv_cell_m);
        let (far, near) = (_mm256_set1_ps(1e6), _mm256_set1_ps(-1e6));
        let sixty_four = _mm256_set1_ps(64.0);
        let axis = _mm256_set1_epi32(SPLAT_AXIS as i32);
        let last = grid.dims.map(|d| _mm256_set1_epi32(d as i32 - 2));
        let (stride_y, stride_z) = (_mm256_set1_epi32(sy as i32), _mm256_set1_epi32(sz as i32));
        // ScaledBounds::add, lane by lane: the lanes' min and max of p / cell.
        let bounds_inv = _mm256_set1_ps(inv_cell);
        let mut lo = [_mm256_set1_ps(f32::INFINITY); 3];
        let mut hi = [_mm256_set1_ps(f32::NEG_INFINITY); 3];
        // Lane l takes its beads from the l-th eighth of the array: neighbours in memory
        // add to the same cells, and eight far-apart beads do not wait on each other.
        let eighth = pos.len() / 8;
        for k in 0..eighth {
            let at = |l: usize| k + l * eighth;
            let p = transpose(
                [pos[at(0)], pos[at(1)], pos[at(2)], pos[at(3)]],
                [pos[at(4)], pos[at(5)], pos[at(6)], pos[at(7)]],
            );
            if BOUNDS {
                let cs = p.map(|v| _mm256_mul_ps(v, bounds_inv));
                let mut ok = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
                for c in &cs {
                    ok = _mm256_and_ps(
                        ok,
                        _mm256_and_ps(
                            _mm256_cmp_ps::<_CMP_LT_OQ>(*c, far),
                            _mm256_cmp_ps::<_CMP_GT_OQ>(*c, near),
                        ),
                    );
                }
                for a in 0..3 {
                    lo[a] = _mm256_blendv_ps(lo[a], _mm256_min_ps(lo[a], cs[a]), ok);
                    hi[a] = _mm256_blendv_ps(hi[a], _mm256_max_ps(hi[a], cs[a]), ok);
                }
            }
            let u = [0, 1, 2].map(|a| _mm256_mul_ps(_mm256_sub_ps(p[a], origin[a]), inv));
            // Within ±1e6 cells on every axis (NaN is not).
            let mut valid = _mm256_set1_epi32(-1);
            let mut c = [_mm256_setzero_si256(); 3];
            let mut q = [_mm256_setzero_si256(); 3];
            for a in 0..3 {
                let ok = _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_LT_OQ>(u[a], far),
                    _mm256_cmp_ps::<_CMP_GT_OQ>(u[a], near),
                );
                let vi = _mm256_sub_epi32(
                    floor_i32(_mm256_mul_ps(u[a], sixty_four)),
                    _mm256_set1_epi32(32),
                );
                c[a] = _mm256_srai_epi32::<6>(vi);
                q[a] = _mm256_and_si256(vi, _mm256_set1_epi32(63));
                // In the grid's interior: 1 <= c < dims - 2.
                let inside = _mm256_and_si256(
                    _mm256_cmpgt_epi32(c[a], _mm256_setzero_si256()),
                    _mm256_cmpgt_epi32(last[a], c[a]),
                );
                valid = _mm256_and_si256(valid, _mm256_and_si256(_mm256_castps_si256(ok), inside));
            }
            let bits = _mm256_movemask_ps(_mm256_castsi256_ps(valid));
            let index = _mm256_add_epi32(
                c[0],
                _mm256_add_epi32(
                    _mm256_mullo_epi32(c[1], stride_y),
                    _mm256_mullo_epi32(c[2], stride_z),
                ),
            );
            // corner_weights, lane by lane.
            let pair = |q: __m256i| [_mm256_sub_epi32(axis, q), q];
            let (x, y, z) = (pair(q[0]), pair(q[1]), pair(q[2]));
            let m = _mm256_mullo_epi32;
            let (yz00, yz10, yz01, yz11) =
                (m(y[0], z[0]), m(y[1], z[0]), m(y[0], z[1]), m(y[1], z[1]));
            let weights: [[u32; 8]; 8] = bytemuck::cast([
                m(x[0], yz00),
                m(x[1], yz00),
                m(x[0], yz10),
                m(x[1], yz10),
                m(x[0], yz01),
                m(x[1], yz01),
                m(x[0], yz11),
                m(x[1], yz11),
            ]);
            let index: [u32; 8] = bytemuck::cast(index);
            for l in (0..8).filter(|l| bits & (1 << l) != 0) {
                let base = index[l] as usize;
                // The corners come in pairs of neighbours along x: one two-cell update each
                // (measured faster than eight single updates: see `doc/decisions.md`).
                for pair in 0..4 {
                    let at = base + offsets[2 * pair];
                    let n: &mut [u32; 2] = (&mut counts[at..at + 2]).try_into().expect("x pair");
                    n[0] = n[0].wrapping_add(weights[2 * pair][l]);
                    n[1] = n[1].wrapping_add(weights[2 * pair + 1][l]);
                }
            }
        }
        let mut bounds = ScaledBounds::default();
        for &p in pos.iter().skip(8 * eighth) {
            splat_one(grid, &offsets, p, counts);
            if BOUNDS {
                bounds.add(p, inv_cell);
            }
        }
        if BOUNDS {
            let lanes = |v: __m256| -> [f32; 8] { bytemuck::cast(v) };
            let (lx, ly, lz) = (lanes(lo[0]), lanes(lo[1]), lanes(lo[2]));
            let (hx, hy, hz) = (lanes(hi[0]), lanes(hi[1]), lanes(hi[2]));
            for l in 0..8 {
                bounds = bounds.join(ScaledBounds {
                    lo: Vec3A::new(lx[l], ly[l], lz[l]),
                    hi: Vec3A::new(hx[l], hy[l], hz[l]),
                });
            }
        }
        bounds
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;
    use crate::model::grid::SPLAT_ONE;

    /// The momentum splat gives the counts of the scalar one, with beads outside the grid,
    /// velocities past the clamp, not finite, and a material of no weight.
    #[test]
    fn the_momentum_splat_is_the_scalar_one() {
        use rand::{Rng, SeedableRng};
        let grid = GridSpec::covering(Vec3A::ZERO, Vec3A::splat(0.2), 0.01);
        let pos =
            crate::model::grid::scattered_points(Vec3A::ZERO, Vec3A::splat(0.2), 0.03, 5003, 9);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut vel: Vec<Vec3A> = (0..pos.len())
            .map(|_| {
                Vec3A::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                )
            })
            .collect();
        vel[10] = Vec3A::new(f32::NAN, 250.0, -1e30);
        vel[11] = Vec3A::new(f32::INFINITY, -100.0, 99.99);
        vel[12] = Vec3A::new(-0.0, 1.5 / 256.0, -2.5 / 256.0);
        let material: Vec<u8> = (0..pos.len()).map(|i| (i % 3) as u8).collect();
        let weight = [256, 97, 0, 0];
        let mut fast = Vec::new();
        momentum_splat(&grid, &pos, &vel, &material, &weight, &mut fast);
        let mut scalar = vec![[0u32; 4]; grid.cells()];
        super::momentum_splat_scalar(&grid, &pos, &vel, &material, &weight, &mut scalar);
        assert!(fast == scalar, "the momentum counts differ");
        #[cfg(target_arch = "x86_64")]
        {
            let mut sse = vec![[0u32; 4]; grid.cells()];
            super::momentum_splat_sse(&grid, &pos, &vel, &material, &weight, &mut sse);
            assert!(sse == scalar, "the SSE momentum counts differ");
            // The eight-lane splat, which the sixteen-lane one replaces where the CPU has
            // AVX-512 (so `fast` above is that one there).
            if crate::sim::cpu::avx2::available() {
                let mut eight = vec![[0u32; 4]; grid.cells()];
                #[expect(unsafe_code, reason = "a target-feature function")]
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe {
                    super::lanes8::momentum_avx2(&grid, &pos, &vel, &material, &weight, &mut eight)
                };
                assert!(eight == scalar, "the eight-lane momentum counts differ");
            }
        }
        assert!(scalar.iter().filter(|c| c[3] > 0).count() > 1000);
    }

    /// The momentum's rounding is `floor` on every number, at and around whole numbers and
    /// halves, large and small, of both signs.
    #[test]
    fn the_momentum_rounding_is_floor() {
        let mut xs = vec![0.0f32, -0.0, 0.5, -0.5, 1e-30, -1e-30, 2.6e7, -2.6e7];
        for k in -2000..2000 {
            let x = k as f32 * 0.25;
            xs.extend([x, x.next_up(), x.next_down()]);
        }
        for e in [8.0f32, 16.0, 23.0, 24.0, 25.0, 30.0, 31.0, 32.0, 40.0] {
            let x = e.exp2();
            xs.extend([
                x,
                -x,
                x.next_up(),
                -x.next_up(),
                x.next_down(),
                -x.next_down(),
            ]);
        }
        xs.extend([f32::MAX, f32::MIN, f32::INFINITY, f32::NEG_INFINITY]);
        for x in xs {
            assert_eq!(super::floor_i32(x), x.floor() as i32, "{x:e}");
        }
    }

    /// The splat taken by the fast path (eight lanes where the CPU has AVX2) gives the same
    /// counts as the plain splat, with beads near the grid's edge, outside it, and not
    /// finite, and a count that leaves a ragged tail. (On a CPU without AVX2 both sides are
    /// the plain splat.)
    #[test]
    fn fast_splat_equals_the_plain_splat() {
        let cell_m = 0.01;
        let grid = GridSpec::covering(Vec3A::ZERO, Vec3A::splat(0.2), cell_m);
        // Some beads land past the interior (and outside the grid entirely).
        let pos =
            crate::model::grid::scattered_points(Vec3A::ZERO, Vec3A::splat(0.2), 0.03, 5003, 7);
        let cells = grid.cells();
        let mut plain = vec![0u32; cells];
        histogram_splat(&grid, &pos, &mut plain);
        let mut fast = vec![0u32; cells];
        histogram_splat_fast(&grid, &pos, &mut fast);
        assert_eq!(fast, plain);
        let outside = pos.iter().filter(|&&p| grid.locate(p).is_none()).count();
        assert!(
            outside > 100 && outside < pos.len() / 2,
            "{outside} beads outside"
        );
        assert_eq!(
            plain.iter().map(|&c| c as u64).sum::<u64>(),
            (pos.len() - outside) as u64 * SPLAT_ONE as u64
        );
    }
}
