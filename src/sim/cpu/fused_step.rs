//! The fast CPU path for the two Euler methods: two passes over the beads do what the plain
//! path does in four besides the histogram's own. The histogram is made on one thread (the
//! one that runs the join) while the other threads start the spring pass (strain cutting and
//! the spring gather, reading each bead's row of the neighbour table once), which that
//! thread joins when the histogram is done; then one pass adds pressure, gravity and drag
//! and takes the integrator's update and the obstacles, bead by bead.
//!
//! It calls the same per-spring and per-bead functions as the plain stages, in the same
//! order, or (the lane kernels) does their operations lane by lane in that order, so its
//! result is bit-identical to theirs (tested in `tests/fast_path.rs`). The new
//! positions go to a second buffer that is swapped in at the end, since every bead must read
//! its partners' positions from the start of the step.

use glam::Vec3A;
use rayon::prelude::*;

use super::packed_rows::{self, PackedRows};
use super::springs::{self, MIN_LENGTH_M, melt_cut, over_strained, spring_term};
use super::{CHUNK, Histogram, obstacles};
use crate::body::{NO_PARTNER, NeighborTable};
use crate::sim::blowup_guard::{self, ChunkMeasure};
use crate::sim::grid::{Cells, ScaledBounds};
use crate::sim::integrators::{IntegratorKind, State, explicit_euler, symplectic_euler};
use crate::sim::params::{Coefficients, Params};

/// Buffers the fused step keeps between steps.
#[derive(Default)]
pub struct FusedScratch {
    pos: Vec<Vec3A>,
    /// The new velocities; from the spring pass to the bead pass, the spring force on each
    /// bead, which the bead pass reads where it writes the bead's velocity. A buffer of its
    /// own for the forces (16 bytes a bead more) took a million beads' step about 3 % longer:
    /// 28.4 against 27.6 ms, the mean of seven simulations' medians of 8-12 alternating
    /// runs in one process (the bead pass 4.0 against 3.8 ms, the mean of their minima).
    vel: Vec<Vec3A>,
    /// The blow-up guard's measurements of the new state, one per chunk of beads.
    measures: Vec<(f64, f32, bool)>,
    /// The new positions' bounds for the next step's histogram, one per chunk of beads.
    bounds: Vec<ScaledBounds>,
    /// The cells the beads reach, found by the last step's bead pass as it wrote them: the
    /// next histogram's guess ([`super::Histogram::update_serial`] checks it).
    guess: Option<Cells>,
    /// The neighbour table packed for the sixteen-lane spring kernel, kept in step with the
    /// table by the kernel; [`FusedScratch::table_changed`] drops it.
    packing: Packing,
}

/// Whether the table is packed.
#[derive(Default)]
enum Packing {
    /// Not yet, or the table has changed since.
    #[default]
    Stale,
    Packed(PackedRows),
    /// Its rest lengths do not pack (see [`PackedRows::pack`]).
    Unpackable,
}

impl FusedScratch {
    /// The neighbour table was changed other than by the fused step: pack it again.
    pub fn table_changed(&mut self) {
        self.packing = Packing::Stale;
    }

    /// Whether the table is held packed: after a step that read the packed copy, until the
    /// table is changed from outside the step.
    pub fn packed(&self) -> bool {
        matches!(self.packing, Packing::Packed(_))
    }
}

/// What the spring kernels read in one pass, beside their group's rows.
#[derive(Clone, Copy)]
struct Inputs<'a> {
    pos: &'a [Vec3A],
    vel: &'a [Vec3A],
    material: &'a [u8],
    coef: &'a Coefficients,
    cutting: bool,
    /// The step and the melt threshold, for [`melt_cut`].
    melt: (u64, u32),
}

/// The kernels of the fused step, widest first: the spring pass's lanes, and for the widest
/// the bead pass's too. They give the same state bit for bit; the wide ones take a body of
/// one material only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FusedKernel {
    /// Sixteen beads in AVX-512 lanes, in the spring pass and the bead pass.
    Avx512x16,
    /// Eight beads in AVX2 lanes.
    Avx2x8,
    /// Four beads in SSE lanes (four scalar rows elsewhere than x86-64).
    Sse4,
    /// One bead at a time.
    Scalar,
}

impl FusedKernel {
    pub const ALL: [FusedKernel; 4] = [
        FusedKernel::Avx512x16,
        FusedKernel::Avx2x8,
        FusedKernel::Sse4,
        FusedKernel::Scalar,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FusedKernel::Avx512x16 => "avx512 x16",
            FusedKernel::Avx2x8 => "avx2 x8",
            FusedKernel::Sse4 => "sse x4",
            FusedKernel::Scalar => "scalar",
        }
    }

    /// Whether this CPU runs the kernel on a body of one material (`one_material`) or of
    /// several.
    pub fn runs(self, one_material: bool) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            FusedKernel::Avx512x16 => one_material && lanes16::available(),
            #[cfg(target_arch = "x86_64")]
            FusedKernel::Avx2x8 => one_material && lanes8::available(),
            #[cfg(not(target_arch = "x86_64"))]
            FusedKernel::Avx512x16 | FusedKernel::Avx2x8 => {
                let _ = one_material;
                false
            }
            FusedKernel::Sse4 | FusedKernel::Scalar => true,
        }
    }

    /// The widest kernel this CPU runs on such a body.
    pub fn best(one_material: bool) -> Self {
        Self::ALL
            .into_iter()
            .find(|k| k.runs(one_material))
            .unwrap_or(FusedKernel::Scalar)
    }
}

/// Whether the fused step reads the packed table ([`PackedRows`]) on this CPU, for a body of
/// one material (`one_material`) or of several, where its table packs: the sixteen-lane
/// kernel with the byte permutes of AVX-512 VBMI.
pub fn packed_kernel_runs(one_material: bool) -> bool {
    #[cfg(target_arch = "x86_64")]
    return FusedKernel::best(one_material) == FusedKernel::Avx512x16
        && lanes16::packed_available();
    #[cfg(not(target_arch = "x86_64"))]
    return false;
}

/// The kernel the fused step takes: `kernel`, or where this body or CPU cannot take it, the
/// widest one it can.
fn kernel_used(kernel: FusedKernel, one_material: bool) -> FusedKernel {
    if kernel.runs(one_material) {
        kernel
    } else {
        FusedKernel::best(one_material)
    }
}

/// Which of the methods the fused step runs.
pub fn supports(kind: IntegratorKind) -> bool {
    matches!(
        kind,
        IntegratorKind::ExplicitEuler | IntegratorKind::SymplecticEuler
    )
}

/// Cuts and gathers one bead's slots (`partner`/`rest_m` are its group's, as in
/// [`springs::spring_force`]); returns the spring force and the slots cut.
#[inline(always)]
fn gather_row<const ONE_MATERIAL: bool>(
    i: usize,
    partner: &mut [u32],
    rest_m: &[f32],
    inputs: &Inputs,
) -> (Vec3A, u32) {
    let Inputs {
        pos,
        vel,
        material,
        coef,
        cutting,
        melt,
    } = *inputs;
    let xi = pos[i];
    let vi = vel[i];
    let pair = &coef.pair[material[i] as usize];
    let mut f = Vec3A::ZERO;
    let mut cuts = 0;
    let lane = i % NeighborTable::GROUP;
    let slots = partner.iter_mut().skip(lane).step_by(NeighborTable::GROUP);
    for (slot, &rest) in slots.zip(rest_m.iter().skip(lane).step_by(NeighborTable::GROUP)) {
        let j = *slot;
        if j == NO_PARTNER {
            continue;
        }
        let ju = j as usize;
        let d = pos[ju] - xi;
        let len = d.length_squared().sqrt();
        let c = if ONE_MATERIAL {
            pair[0]
        } else {
            pair[material[ju] as usize]
        };
        // The plain path cuts in its own pass before the force pass; cutting first here
        // and skipping the spring gives the same springs the same forces.
        if (cutting && over_strained(len, rest, c.strain_threshold))
            || melt_cut(i as u32, j, melt.0, melt.1)
        {
            *slot = NO_PARTNER;
            cuts += 1;
            continue;
        }
        if len <= MIN_LENGTH_M {
            continue;
        }
        f += spring_term(d, len, vel[ju] - vi, rest, c);
    }
    (f, cuts)
}

/// The lanes (bit l for slot `j[l]` of bead `i0 + l`) whose spring melts this step, as
/// [`melt_cut`] decides for the scalar path; empty slots never melt.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn melted(j: &[u32], i0: usize, melt: (u64, u32)) -> i32 {
    let mut bits = 0;
    for (l, &jl) in j.iter().enumerate() {
        if jl != NO_PARTNER && melt_cut((i0 + l) as u32, jl, melt.0, melt.1) {
            bits |= 1 << l;
        }
    }
    bits
}

/// Empties the slots `slots[l]` whose bit l is set in `cut`; returns how many.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn clear_cut(slots: &mut [u32], cut: i32) -> u32 {
    let mut cleared = 0;
    for (l, slot) in slots.iter_mut().enumerate() {
        if cut & (1 << l) != 0 {
            *slot = NO_PARTNER;
            cleared += 1;
        }
    }
    cleared
}

/// One fused step of explicit or symplectic Euler; returns the slots cut (twice the
/// springs) and, with `measure`, the blow-up guard's measurements of the new state (the
/// same numbers as [`crate::sim::blowup_guard::BlowupGuard::measure`], taken as the beads
/// are written). `one_material` says every bead is material 0 (skips the partner's
/// material).
#[expect(
    clippy::too_many_arguments,
    reason = "the step takes the simulation's parts one by one so it can borrow them apart"
)]
pub fn fused_euler_step(
    kind: IntegratorKind,
    state: &mut State,
    scratch: &mut FusedScratch,
    table: &mut NeighborTable,
    material: &[u8],
    one_material: bool,
    kernel: FusedKernel,
    params: &Params,
    coef: &Coefficients,
    histogram: &mut Histogram,
    step: u64,
    measure: bool,
    times: &mut super::StageTimes,
) -> (u64, Option<(f64, f32, bool)>) {
    let t0 = std::time::Instant::now();
    let pressure = params.pressure_n_m > 0.0;
    let n = state.pos.len();
    let FusedScratch {
        pos: new_pos,
        vel: new_vel,
        measures,
        bounds,
        guess,
        packing,
    } = scratch;
    #[cfg(target_arch = "x86_64")]
    let packs =
        kernel_used(kernel, one_material) == FusedKernel::Avx512x16 && lanes16::packed_available();
    #[cfg(not(target_arch = "x86_64"))]
    let packs = false;
    if !packs {
        // Another kernel cuts the table alone.
        *packing = Packing::Stale;
    } else if matches!(packing, Packing::Stale) {
        *packing = match PackedRows::pack(table, CHUNK) {
            Some(p) => Packing::Packed(p),
            None => Packing::Unpackable,
        };
    }
    let packed = match packing {
        Packing::Packed(p) => Some(p),
        _ => None,
    };
    new_pos.resize(n, Vec3A::ZERO);
    new_vel.resize(n, Vec3A::ZERO);
    measures.resize(n.div_ceil(CHUNK), (0.0, 0.0, true));
    bounds.resize(n.div_ceil(CHUNK), ScaledBounds::default());
    let inv_cell = 1.0 / params.cell_m;
    let (pos, vel) = (&state.pos[..], &state.vel[..]);
    let springs = || {
        spring_pass(
            table,
            pos,
            vel,
            material,
            one_material,
            kernel,
            coef,
            params,
            step,
            new_vel,
            packed,
        )
    };
    // The histogram does not need the springs, nor the springs the histogram: it is made
    // on the thread that runs the join while the other threads start on the springs, and
    // that thread joins them when it is done. (Splitting the histogram's own short passes
    // over two threads cost more in waking the other thread, often 60-100 us on a VM, than
    // it saved.)
    let mut histogram_ms = 0.0;
    let cuts = if pressure {
        let ((), cuts) = rayon::join(
            || {
                let t = std::time::Instant::now();
                histogram.update_serial(pos, params.cell_m, guess.take());
                histogram_ms = t.elapsed().as_secs_f64() * 1e3;
            },
            springs,
        );
        cuts
    } else {
        springs()
    };
    times.histogram_ms += histogram_ms;
    let hist = pressure.then_some(&*histogram);
    let h = params.dt_s;
    let symplectic = kind == IntegratorKind::SymplecticEuler;
    let sphere = params.sphere.as_ref();
    let floor = params.floor.as_ref();
    let t_beads = std::time::Instant::now();
    let pressure_on = |i: usize| {
        hist.map(|h| {
            super::histogram_pressure::pressure_force(
                &h.grid,
                &h.gradient,
                params.pressure_n_m,
                pos[i],
            )
        })
    };
    #[cfg(target_arch = "x86_64")]
    let wide_beads = kernel_used(kernel, one_material) == FusedKernel::Avx512x16;
    // Pressure, gravity and drag, the integrator's update and the obstacles, bead by bead
    // (sixteen at a time in AVX-512 lanes, with the same operations per lane).
    new_pos
        .par_chunks_mut(CHUNK)
        .zip(new_vel.par_chunks_mut(CHUNK))
        .zip(measures.par_iter_mut())
        .zip(bounds.par_iter_mut())
        .enumerate()
        .for_each(|(c, (((xs, vs), measured), found))| {
            let mut m = ChunkMeasure::default();
            let mut b = ScaledBounds::default();
            let mut k = 0;
            #[cfg(target_arch = "x86_64")]
            if wide_beads {
                let block = beads16::Block {
                    pos,
                    vel,
                    h,
                    symplectic,
                    sphere,
                    floor,
                    measure,
                    mass: coef.mass[0],
                    inv_mass: coef.inv_mass[0],
                    gravity_force: params.gravity_m_s2 * coef.mass[0],
                    drag: params.drag_n_s_per_m,
                    pressure: hist.map(|h| (&h.grid, &h.gradient[..], params.pressure_n_m)),
                    inv_cell,
                };
                let mut lanes = beads16::LaneBounds::default();
                while xs.len() - k >= 16 {
                    let i0 = c * CHUNK + k;
                    block.advance(
                        i0,
                        &mut xs[k..k + 16],
                        &mut vs[k..k + 16],
                        &mut m,
                        &mut lanes,
                    );
                    k += 16;
                }
                b = lanes.reduce();
            }
            for (k, (xo, vo)) in xs.iter_mut().zip(vs.iter_mut()).enumerate().skip(k) {
                let i = c * CHUNK + k;
                // The spring force, which the new velocity replaces.
                let a = super::acceleration_with_pressure(
                    *vo,
                    pressure_on(i),
                    vel[i],
                    material[i],
                    params,
                    coef,
                );
                let (mut x, mut v) = (pos[i], vel[i]);
                if symplectic {
                    symplectic_euler::update(&mut x, &mut v, a, h);
                } else {
                    explicit_euler::update(&mut x, &mut v, a, h);
                }
                obstacles::resolve(&mut x, &mut v, sphere, floor);
                if pressure {
                    b.add(x, inv_cell);
                }
                (*xo, *vo) = (x, v);
                if measure {
                    m.add(k, x, v, coef.mass[material[i] as usize]);
                }
            }
            *found = b;
            if measure {
                *measured = m.into();
            }
        });
    if pressure {
        let reached = bounds
            .iter()
            .fold(ScaledBounds::default(), |a, b| a.join(*b));
        *guess = Some(reached.cells());
    }
    std::mem::swap(&mut state.pos, new_pos);
    std::mem::swap(&mut state.vel, new_vel);
    let beads_ms = t_beads.elapsed().as_secs_f64() * 1e3;
    times.integrate_ms += beads_ms;
    // The histogram and the spring pass overlap: `springs` is the step's wall clock less the
    // histogram's time and the bead pass's, so the stages still add up to the step.
    times.springs_ms += t0.elapsed().as_secs_f64() * 1e3 - histogram_ms - beads_ms;
    (cuts, measure.then(|| blowup_guard::total(measures)))
}

/// Cuts the over-strained and melted springs and writes each bead's spring force to
/// `force`; returns the slots cut.
#[expect(
    clippy::too_many_arguments,
    reason = "the pass takes the simulation's parts one by one so it can borrow them apart"
)]
fn spring_pass(
    table: &mut NeighborTable,
    pos: &[Vec3A],
    vel: &[Vec3A],
    material: &[u8],
    one_material: bool,
    kernel: FusedKernel,
    coef: &Coefficients,
    params: &Params,
    step: u64,
    force: &mut [Vec3A],
    packed: Option<&mut PackedRows>,
) -> u64 {
    let w = table.width;
    let inputs = Inputs {
        pos,
        vel,
        material,
        coef,
        cutting: params.cutting,
        melt: (step, springs::melt_cut_threshold(params)),
    };
    const G: usize = NeighborTable::GROUP;
    let g = w * G;
    let NeighborTable {
        partner, rest_m, ..
    } = table;
    let kernel = kernel_used(kernel, one_material);
    // The widest lanes take the chunk's beads while enough are left, then the narrower.
    #[cfg(target_arch = "x86_64")]
    let wide16 = kernel == FusedKernel::Avx512x16;
    #[cfg(target_arch = "x86_64")]
    let wide = matches!(kernel, FusedKernel::Avx512x16 | FusedKernel::Avx2x8)
        && FusedKernel::Avx2x8.runs(one_material);
    let rows_only = kernel == FusedKernel::Scalar;
    // The packed table's chunks (each takes a full chunk's room), or none.
    let chunks = force.len().div_ceil(CHUNK);
    let scale = packed.as_ref().map_or(1.0, |p| p.scale);
    let packed_chunks = match packed {
        Some(p) => rayon::iter::Either::Left({
            assert_eq!(p.chunk, CHUNK, "the table packed for the pass's chunks");
            p.partner
                .par_chunks_mut(p.chunk * w * packed_rows::PARTNER_BYTES)
                .zip(p.rest.par_chunks(p.chunk * w))
                .map(Some)
        }),
        None => rayon::iter::Either::Right((0..chunks).into_par_iter().map(|_| None)),
    };
    partner
        .par_chunks_mut(g * (CHUNK / G))
        .zip(rest_m.par_chunks(g * (CHUNK / G)))
        .zip(force.par_chunks_mut(CHUNK))
        .zip(packed_chunks)
        .enumerate()
        .map(|(c, (((slots, rests), fs), mut packed))| {
            let mut cuts = 0u64;
            let mut k = 0;
            while k < fs.len() {
                let i0 = c * CHUNK + k;
                let q = k / G;
                #[cfg(target_arch = "x86_64")]
                if let Some((partner, rest)) = packed.as_mut().filter(|_| fs.len() - k >= 16) {
                    // Sixteen lanes reading the packed slots.
                    let at = k * w;
                    let cut = lanes16::gather_packed(
                        i0,
                        w,
                        (&mut partner[at * 3..], &rest[at..], scale),
                        &mut slots[q * g..(q + 4) * g],
                        &inputs,
                        &mut fs[k..k + 16],
                    );
                    cuts += cut as u64;
                    k += 16;
                    continue;
                }
                #[cfg(target_arch = "x86_64")]
                if wide16 && fs.len() - k >= 4 * G {
                    // Four groups in the sixteen AVX-512 lanes.
                    let cut = lanes16::gather(
                        i0,
                        w,
                        &mut slots[q * g..(q + 4) * g],
                        &rests[q * g..(q + 4) * g],
                        &inputs,
                        &mut fs[k..k + 4 * G],
                    );
                    cuts += cut as u64;
                    k += 4 * G;
                    continue;
                }
                #[cfg(target_arch = "x86_64")]
                if wide && fs.len() - k >= 2 * G {
                    // Two groups in the eight AVX lanes.
                    let (f8, cut) = lanes8::gather(
                        i0,
                        w,
                        &mut slots[q * g..(q + 2) * g],
                        &rests[q * g..(q + 2) * g],
                        &inputs,
                    );
                    cuts += cut as u64;
                    fs[k..k + 2 * G].copy_from_slice(&f8);
                    k += 2 * G;
                    continue;
                }
                let group = &mut slots[q * g..(q + 1) * g];
                let group_rest = &rests[q * g..(q + 1) * g];
                let beads = (fs.len() - k).min(G);
                if beads == G && !rows_only {
                    let (f4, cut) = if one_material {
                        lanes4::gather::<true>(i0, w, group, group_rest, &inputs)
                    } else {
                        lanes4::gather::<false>(i0, w, group, group_rest, &inputs)
                    };
                    fs[k..k + G].copy_from_slice(&f4);
                    cuts += cut as u64;
                } else {
                    for (l, f) in fs[k..k + beads].iter_mut().enumerate() {
                        let (fl, cut) = if one_material {
                            gather_row::<true>(i0 + l, group, group_rest, &inputs)
                        } else {
                            gather_row::<false>(i0 + l, group, group_rest, &inputs)
                        };
                        *f = fl;
                        cuts += cut as u64;
                    }
                }
                k += G;
            }
            cuts
        })
        .sum()
}

/// Four beads' rows gathered at once, one bead per SSE lane. Each lane does exactly the
/// scalar operations of [`gather_row`] in the same order (IEEE add, mul, div and sqrt are
/// exact per lane), so the forces are bit-identical to the scalar path's.
#[cfg(target_arch = "x86_64")]
mod lanes4 {
    use glam::Vec3A;
    use safe_arch::*;

    use super::Inputs;

    use crate::body::NO_PARTNER;
    use crate::sim::cpu::springs::MIN_LENGTH_M;

    type V3 = [m128; 3];

    #[inline(always)]
    fn reg(v: Vec3A) -> m128 {
        m128(v.into())
    }

    #[inline(always)]
    fn transpose(a: Vec3A, b: Vec3A, c: Vec3A, d: Vec3A) -> V3 {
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

    #[inline(always)]
    fn untranspose([x, y, z]: V3) -> [Vec3A; 4] {
        let zero = zeroed_m128();
        let xy_lo = unpack_low_m128(x, y); // x0 y0 x1 y1
        let z0_lo = unpack_low_m128(z, zero); // z0 0 z1 0
        let xy_hi = unpack_high_m128(x, y);
        let z0_hi = unpack_high_m128(z, zero);
        [
            Vec3A::from(move_low_high_m128(xy_lo, z0_lo).0),
            Vec3A::from(move_high_low_m128(z0_lo, xy_lo).0),
            Vec3A::from(move_low_high_m128(xy_hi, z0_hi).0),
            Vec3A::from(move_high_low_m128(z0_hi, xy_hi).0),
        ]
    }

    #[inline(always)]
    fn dot(a: &V3, b: &V3) -> m128 {
        // (x*x + y*y) + z*z: the order of glam's Vec3A::dot.
        add_m128(
            add_m128(mul_m128(a[0], b[0]), mul_m128(a[1], b[1])),
            mul_m128(a[2], b[2]),
        )
    }

    #[inline(always)]
    fn sub(a: &V3, b: &V3) -> V3 {
        [
            sub_m128(a[0], b[0]),
            sub_m128(a[1], b[1]),
            sub_m128(a[2], b[2]),
        ]
    }

    /// Spring forces on the group of beads i0..i0+4 (its `w` slots each, interleaved, in
    /// `rows`/`rests`) and the slots cut.
    #[inline(always)]
    pub fn gather<const ONE_MATERIAL: bool>(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
    ) -> ([Vec3A; 4], u32) {
        let Inputs {
            pos,
            vel,
            material,
            coef,
            cutting,
            melt,
        } = *inputs;
        let xi = transpose(pos[i0], pos[i0 + 1], pos[i0 + 2], pos[i0 + 3]);
        let vi = transpose(vel[i0], vel[i0 + 1], vel[i0 + 2], vel[i0 + 3]);
        let mi = [
            material[i0] as usize,
            material[i0 + 1] as usize,
            material[i0 + 2] as usize,
            material[i0 + 3] as usize,
        ];
        let mut f = [zeroed_m128(); 3];
        let one = set_splat_m128(1.0);
        let min_len = set_splat_m128(MIN_LENGTH_M);
        let uniform = coef.pair[0][0];
        let (mut k, mut c, mut thr) = (
            set_splat_m128(uniform.stiffness),
            set_splat_m128(uniform.damping),
            set_splat_m128(uniform.strain_threshold),
        );
        let mut cuts = 0;
        for s in 0..w {
            let at = s * 4;
            let j = [rows[at], rows[at + 1], rows[at + 2], rows[at + 3]];
            let present = (j[0] != NO_PARTNER) as i32
                | ((j[1] != NO_PARTNER) as i32) << 1
                | ((j[2] != NO_PARTNER) as i32) << 2
                | ((j[3] != NO_PARTNER) as i32) << 3;
            if present == 0 {
                continue;
            }
            // An empty slot reads the bead itself (d = 0) and is masked out below. (Written
            // out, not `[0, 1, 2, 3].map(..)`: that was left as a call, which spills every
            // register of the loop.)
            let pick = |l: usize| {
                if j[l] == NO_PARTNER {
                    i0 + l
                } else {
                    j[l] as usize
                }
            };
            let jj = [pick(0), pick(1), pick(2), pick(3)];
            let xj = transpose(pos[jj[0]], pos[jj[1]], pos[jj[2]], pos[jj[3]]);
            let vj = transpose(vel[jj[0]], vel[jj[1]], vel[jj[2]], vel[jj[3]]);
            let rest =
                load_unaligned_m128(&[rests[at], rests[at + 1], rests[at + 2], rests[at + 3]]);
            if !ONE_MATERIAL {
                let pair = |l: usize| coef.pair[mi[l]][material[jj[l]] as usize];
                let pc = [pair(0), pair(1), pair(2), pair(3)];
                k = set_m128(
                    pc[3].stiffness,
                    pc[2].stiffness,
                    pc[1].stiffness,
                    pc[0].stiffness,
                );
                c = set_m128(pc[3].damping, pc[2].damping, pc[1].damping, pc[0].damping);
                thr = set_m128(
                    pc[3].strain_threshold,
                    pc[2].strain_threshold,
                    pc[1].strain_threshold,
                    pc[0].strain_threshold,
                );
            }
            let d = sub(&xj, &xi);
            let len = sqrt_m128(dot(&d, &d));
            let mut cut = if cutting {
                move_mask_m128(cmp_gt_mask_m128(len, mul_m128(rest, add_m128(one, thr))))
            } else {
                0
            };
            if melt.1 != 0 {
                cut |= super::melted(&j, i0, melt);
            }
            cut &= present;
            if cut != 0 {
                cuts += super::clear_cut(&mut rows[at..at + 4], cut);
            }
            // Lanes that add a force: present, not cut, and `!(len <= min)`, which is what
            // the scalar path's `if len <= MIN_LENGTH_M { continue }` keeps.
            let long_enough = cmp_nle_mask_m128(len, min_len);
            let live_bits = present & !cut & move_mask_m128(long_enough);
            if live_bits == 0 {
                continue;
            }
            let live = if live_bits == 0xF {
                long_enough
            } else {
                let bit = |l: i32| {
                    if live_bits & (1 << l) != 0 {
                        f32::from_bits(u32::MAX)
                    } else {
                        0.0
                    }
                };
                set_m128(bit(3), bit(2), bit(1), bit(0))
            };
            let inv = div_m128(one, len);
            let dv = sub(&vj, &vi);
            let magnitude = add_m128(
                mul_m128(k, sub_m128(len, rest)),
                mul_m128(c, mul_m128(dot(&dv, &d), inv)),
            );
            let scale = mul_m128(magnitude, inv);
            for a in 0..3 {
                let added = add_m128(f[a], mul_m128(d[a], scale));
                // Blend, not add-zero: keeps a lane's -0.0 exactly as the scalar path would.
                f[a] = bitor_m128(bitand_m128(live, added), bitandnot_m128(live, f[a]));
            }
        }
        (untranspose(f), cuts)
    }
}

/// Eight beads' rows at once (two groups of four), one bead per AVX lane, for bodies of one
/// material: the same operations per lane as [`lanes4`] and [`gather_row`], in the same order
/// (no fused multiply-add), so the forces are bit-identical. Chosen at run time where the
/// CPU has AVX2.
#[cfg(target_arch = "x86_64")]
mod lanes8 {
    use std::arch::x86_64::*;

    use super::Inputs;

    use glam::Vec3A;

    use crate::body::NO_PARTNER;
    use crate::sim::cpu::springs::MIN_LENGTH_M;

    #[inline(always)]
    fn quad(r: &[u32], at: usize) -> [u32; 4] {
        [r[at], r[at + 1], r[at + 2], r[at + 3]]
    }

    pub use crate::sim::cpu::avx2::available;
    use crate::sim::cpu::avx2::{dot, transpose, untranspose};

    /// Spring forces on beads i0..i0+8 (group rows `rows[..4w]` then `rows[4w..]`, rest
    /// lengths alike) and the slots cut. The caller checked [`available`].
    pub fn gather(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
    ) -> ([Vec3A; 8], u32) {
        assert!(available(), "the eight-lane kernel needs AVX2");
        #[expect(
            unsafe_code,
            reason = "a target-feature function; AVX2 was checked just above"
        )]
        // SAFETY: the CPU has AVX2 (asserted above); the kernel itself is safe code.
        unsafe {
            gather_avx2(i0, w, rows, rests, inputs)
        }
    }

    #[target_feature(enable = "avx2")]
    fn gather_avx2(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
    ) -> ([Vec3A; 8], u32) {
        let Inputs {
            pos,
            vel,
            coef,
            cutting,
            melt,
            ..
        } = *inputs;
        // One length for both, so one bounds check covers a partner's position and velocity.
        let n = pos.len().min(vel.len());
        let (pos, vel) = (&pos[..n], &vel[..n]);
        let g = 4 * w;
        let (rows_a, rows_b) = rows.split_at_mut(g);
        let (rests_a, rests_b) = rests.split_at(g);
        let eight = |v: &[Vec3A]| {
            transpose(
                [v[i0], v[i0 + 1], v[i0 + 2], v[i0 + 3]],
                [v[i0 + 4], v[i0 + 5], v[i0 + 6], v[i0 + 7]],
            )
        };
        let xi = eight(pos);
        let vi = eight(vel);
        let mut f = [_mm256_setzero_ps(); 3];
        let one = _mm256_set1_ps(1.0);
        let min_len = _mm256_set1_ps(MIN_LENGTH_M);
        let uniform = coef.pair[0][0];
        let k = _mm256_set1_ps(uniform.stiffness);
        let c = _mm256_set1_ps(uniform.damping);
        let thr = _mm256_set1_ps(uniform.strain_threshold);
        let lane_bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let mut cuts = 0;
        for s in 0..w {
            let at = s * 4;
            let ja = quad(rows_a, at);
            let jb = quad(rows_b, at);
            let j = [ja[0], ja[1], ja[2], ja[3], jb[0], jb[1], jb[2], jb[3]];
            let present = (0..8).fold(0i32, |m, l| m | ((j[l] != NO_PARTNER) as i32) << l);
            if present == 0 {
                continue;
            }
            // An empty slot reads the bead itself (d = 0) and is masked out below.
            let pick = |l: usize| {
                if j[l] == NO_PARTNER {
                    i0 + l
                } else {
                    j[l] as usize
                }
            };
            let jj = [
                pick(0),
                pick(1),
                pick(2),
                pick(3),
                pick(4),
                pick(5),
                pick(6),
                pick(7),
            ];
            let xj = transpose(
                [pos[jj[0]], pos[jj[1]], pos[jj[2]], pos[jj[3]]],
                [pos[jj[4]], pos[jj[5]], pos[jj[6]], pos[jj[7]]],
            );
            let vj = transpose(
                [vel[jj[0]], vel[jj[1]], vel[jj[2]], vel[jj[3]]],
                [vel[jj[4]], vel[jj[5]], vel[jj[6]], vel[jj[7]]],
            );
            let four = |r: &[f32]| -> __m128 { glam::Vec4::from_slice(&r[at..at + 4]).into() };
            let rest = _mm256_set_m128(four(rests_b), four(rests_a));
            let d = [
                _mm256_sub_ps(xj[0], xi[0]),
                _mm256_sub_ps(xj[1], xi[1]),
                _mm256_sub_ps(xj[2], xi[2]),
            ];
            let len = _mm256_sqrt_ps(dot(&d, &d));
            let mut cut = if cutting {
                _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(
                    len,
                    _mm256_mul_ps(rest, _mm256_add_ps(one, thr)),
                ))
            } else {
                0
            };
            if melt.1 != 0 {
                cut |= super::melted(&j, i0, melt);
            }
            cut &= present;
            if cut != 0 {
                cuts += super::clear_cut(&mut rows_a[at..at + 4], cut & 0xF);
                cuts += super::clear_cut(&mut rows_b[at..at + 4], cut >> 4);
            }
            // Lanes that add a force: present, not cut, and `!(len <= min)`.
            let long_enough = _mm256_cmp_ps::<_CMP_NLE_UQ>(len, min_len);
            let live_bits = present & !cut & _mm256_movemask_ps(long_enough);
            if live_bits == 0 {
                continue;
            }
            let live = if live_bits == 0xFF {
                long_enough
            } else {
                let bits = _mm256_and_si256(_mm256_set1_epi32(live_bits), lane_bit);
                _mm256_castsi256_ps(_mm256_cmpeq_epi32(bits, lane_bit))
            };
            let inv = _mm256_div_ps(one, len);
            let dv = [
                _mm256_sub_ps(vj[0], vi[0]),
                _mm256_sub_ps(vj[1], vi[1]),
                _mm256_sub_ps(vj[2], vi[2]),
            ];
            let magnitude = _mm256_add_ps(
                _mm256_mul_ps(k, _mm256_sub_ps(len, rest)),
                _mm256_mul_ps(c, _mm256_mul_ps(dot(&dv, &d), inv)),
            );
            let scale = _mm256_mul_ps(magnitude, inv);
            for a in 0..3 {
                let added = _mm256_add_ps(f[a], _mm256_mul_ps(d[a], scale));
                // Blend, not add-zero: keeps a lane's -0.0 exactly as the scalar path would.
                f[a] = _mm256_blendv_ps(f[a], added, live);
            }
        }
        (untranspose(f), cuts)
    }
}

/// Sixteen beads' rows gathered at once, one bead per AVX-512 lane, with the operations of
/// [`gather_row`] in its order (so bit-identical to it, like the four and eight lanes).
#[cfg(target_arch = "x86_64")]
mod lanes16 {
    use std::arch::x86_64::*;

    use super::Inputs;

    use glam::Vec3A;

    use crate::body::NO_PARTNER;
    use crate::sim::cpu::avx512::{V3, dot, gather3, transpose16, untranspose16};
    use crate::sim::cpu::packed_rows::{EMPTY, PARTNER_BYTES, SLOT_BYTES};
    use crate::sim::cpu::springs::MIN_LENGTH_M;

    pub use crate::sim::cpu::avx512::available;

    /// Loads four slots of a group row as one vector.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn load4(r: &[u32]) -> __m128i {
        let r: &[u32; 4] = r[..4].try_into().expect("four slots");
        #[expect(
            unsafe_code,
            reason = "an unaligned load of four u32 from a checked array"
        )]
        // SAFETY: `r` is sixteen readable bytes; `loadu` takes any alignment.
        unsafe {
            _mm_loadu_si128(r.as_ptr().cast())
        }
    }

    /// [`super::melted`] of the partners `j` of beads `i0..i0 + 16`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn melted16(j: __m512i, i0: usize, melt: (u64, u32)) -> u16 {
        let mut js = [0u32; 16];
        #[expect(unsafe_code, reason = "an unaligned store of sixteen u32")]
        // SAFETY: `js` is 64 writable bytes; `storeu` takes any alignment.
        unsafe {
            _mm512_storeu_epi32(js.as_mut_ptr().cast(), j);
        }
        super::melted(&js, i0, melt) as u16
    }

    /// What the sixteen-lane spring kernels share: the block's beads and the material's
    /// coefficients, and the per-spring operations of [`super::gather_row`], lane by lane.
    struct Block16 {
        i0: usize,
        xi: V3,
        vi: V3,
        k: __m512,
        c: __m512,
        thr: __m512,
    }

    impl Block16 {
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn new(i0: usize, inputs: &Inputs) -> Self {
            let sixteen = |v: &[Vec3A]| -> V3 {
                transpose16(v[i0..i0 + 16].try_into().expect("sixteen beads"))
            };
            let uniform = inputs.coef.pair[0][0];
            Self {
                i0,
                xi: sixteen(inputs.pos),
                vi: sixteen(inputs.vel),
                k: _mm512_set1_ps(uniform.stiffness),
                c: _mm512_set1_ps(uniform.damping),
                thr: _mm512_set1_ps(uniform.strain_threshold),
            }
        }

        /// x_j - x_i, its length and v_j of the partners `j` in the lanes of `present` (an
        /// empty slot reads the bead itself, d = 0, and is masked out by the caller: gathering
        /// every lane was faster than leaving the empty ones out of the gather).
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn reach(
            &self,
            pos: &[Vec3A],
            vel: &[Vec3A],
            j: __m512i,
            present: u16,
        ) -> (V3, __m512, V3) {
            let own = _mm512_add_epi32(
                _mm512_set1_epi32(self.i0 as i32),
                _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            );
            let idx = _mm512_mask_blend_epi32(present, own, j);
            let xj = gather3(pos, idx, 0xFFFF);
            let vj = gather3(vel, idx, 0xFFFF);
            let d = [
                _mm512_sub_ps(xj[0], self.xi[0]),
                _mm512_sub_ps(xj[1], self.xi[1]),
                _mm512_sub_ps(xj[2], self.xi[2]),
            ];
            (d, _mm512_sqrt_ps(dot(&d, &d)), vj)
        }

        /// The lanes whose spring is over-strained ([`super::over_strained`]).
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn over_strained(&self, len: __m512, rest: __m512) -> u16 {
            let one = _mm512_set1_ps(1.0);
            _mm512_cmp_ps_mask::<_CMP_GT_OQ>(len, _mm512_mul_ps(rest, _mm512_add_ps(one, self.thr)))
        }

        /// Adds [`super::spring_term`] to `f` in the lanes of `alive` whose spring is longer
        /// than [`MIN_LENGTH_M`].
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn add(&self, f: &mut V3, alive: u16, (d, len, vj): (&V3, __m512, &V3), rest: __m512) {
            // Lanes that add a force: alive and `!(len <= min)`.
            let min_len = _mm512_set1_ps(MIN_LENGTH_M);
            let live = alive & _mm512_cmp_ps_mask::<_CMP_NLE_UQ>(len, min_len);
            if live == 0 {
                return;
            }
            let inv = _mm512_div_ps(_mm512_set1_ps(1.0), len);
            let dv = [
                _mm512_sub_ps(vj[0], self.vi[0]),
                _mm512_sub_ps(vj[1], self.vi[1]),
                _mm512_sub_ps(vj[2], self.vi[2]),
            ];
            let magnitude = _mm512_add_ps(
                _mm512_mul_ps(self.k, _mm512_sub_ps(len, rest)),
                _mm512_mul_ps(self.c, _mm512_mul_ps(dot(&dv, d), inv)),
            );
            let scale = _mm512_mul_ps(magnitude, inv);
            for a in 0..3 {
                // A masked add keeps a dead lane's sum (-0.0 too) as the scalar path would.
                f[a] = _mm512_mask_add_ps(f[a], live, f[a], _mm512_mul_ps(d[a], scale));
            }
        }
    }

    /// Spring forces on beads i0..i0+16 (the rows of four groups, rest lengths alike), into
    /// the first sixteen of `out`; returns the slots cut. The caller checked [`available`].
    pub fn gather(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
        out: &mut [Vec3A],
    ) -> u32 {
        assert!(available(), "the sixteen-lane kernel needs AVX-512");
        #[expect(
            unsafe_code,
            reason = "a target-feature function; AVX-512 was checked just above"
        )]
        // SAFETY: the CPU has AVX-512F (asserted above).
        unsafe {
            gather_avx512(i0, w, rows, rests, inputs, out)
        }
    }

    #[target_feature(enable = "avx512f")]
    fn gather_avx512(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
        out: &mut [Vec3A],
    ) -> u32 {
        let Inputs {
            pos,
            vel,
            cutting,
            melt,
            ..
        } = *inputs;
        let g = 4 * w;
        let (rows_a, rest_rows) = rows.split_at_mut(g);
        let (rows_b, rest_rows) = rest_rows.split_at_mut(g);
        let (rows_c, rows_d) = rest_rows.split_at_mut(g);
        let block = Block16::new(i0, inputs);
        let mut f = [_mm512_setzero_ps(); 3];
        let empty = _mm512_set1_epi32(NO_PARTNER as i32);
        let mut cuts = 0;
        for s in 0..w {
            let at = s * 4;
            let j = _mm512_inserti32x4::<3>(
                _mm512_inserti32x4::<2>(
                    _mm512_castsi256_si512(_mm256_set_m128i(
                        load4(&rows_b[at..]),
                        load4(&rows_a[at..]),
                    )),
                    load4(&rows_c[at..]),
                ),
                load4(&rows_d[at..]),
            );
            let present: u16 = _mm512_cmpneq_epi32_mask(j, empty);
            if present == 0 {
                continue;
            }
            let (d, len, vj) = block.reach(pos, vel, j, present);
            let four = |r: &[f32]| -> __m128 { glam::Vec4::from_slice(&r[at..at + 4]).into() };
            let rest = _mm512_insertf32x4::<3>(
                _mm512_insertf32x4::<2>(
                    _mm512_castps256_ps512(_mm256_set_m128(four(&rests[g..]), four(rests))),
                    four(&rests[2 * g..]),
                ),
                four(&rests[3 * g..]),
            );
            let mut cut: u16 = if cutting {
                block.over_strained(len, rest)
            } else {
                0
            };
            if melt.1 != 0 {
                cut |= melted16(j, i0, melt);
            }
            cut &= present;
            if cut != 0 {
                let c = cut as i32;
                cuts += super::clear_cut(&mut rows_a[at..at + 4], c & 0xF);
                cuts += super::clear_cut(&mut rows_b[at..at + 4], (c >> 4) & 0xF);
                cuts += super::clear_cut(&mut rows_c[at..at + 4], (c >> 8) & 0xF);
                cuts += super::clear_cut(&mut rows_d[at..at + 4], (c >> 12) & 0xF);
            }
            block.add(&mut f, present & !cut, (&d, len, &vj), rest);
        }
        // Straight into the force buffer: returning the array cost a copy through memmove
        // (1.5 % of a million beads' step).
        untranspose16(&f, out);
        cuts
    }

    /// Whether this CPU runs [`gather_packed`]: the byte permute of AVX-512 VBMI spreads
    /// the packed partners into lanes.
    pub fn packed_available() -> bool {
        available()
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512vbmi")
    }

    /// [`gather`] reading a block's packed slots (its part of
    /// [`crate::sim::cpu::packed_rows::PackedRows`]' `partner` and `rest`, from its slot 0,
    /// and the packing's scale) in place of the table's rows; it empties a slot it cuts in
    /// both.
    pub fn gather_packed(
        i0: usize,
        w: usize,
        (partner, rest, scale): (&mut [u8], &[u16], f32),
        rows: &mut [u32],
        inputs: &Inputs,
        out: &mut [Vec3A],
    ) -> u32 {
        assert!(packed_available(), "the packed kernel needs AVX-512 VBMI");
        assert!(
            partner.len() >= SLOT_BYTES * w && rest.len() >= 16 * w && rows.len() >= 16 * w,
            "a block's slots"
        );
        #[expect(
            unsafe_code,
            reason = "a target-feature function; its features were checked just above"
        )]
        // SAFETY: the CPU has AVX-512F, BW and VBMI (asserted above).
        unsafe {
            gather_packed_avx512(i0, w, (partner, rest, scale), rows, inputs, out)
        }
    }

    /// How many slots ahead the packed kernel prefetches its slots: two blocks of twenty.
    /// Without it, a million beads' spring pass took 2-3 ms longer than the table's (in
    /// alternate runs of one process), while it took 1-2 ms less with it.
    const PREFETCH_SLOTS: usize = 40;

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

    #[target_feature(enable = "avx512f,avx512bw,avx512vbmi")]
    fn gather_packed_avx512(
        i0: usize,
        w: usize,
        (partner, rest_h, scale): (&mut [u8], &[u16], f32),
        rows: &mut [u32],
        inputs: &Inputs,
        out: &mut [Vec3A],
    ) -> u32 {
        let Inputs {
            pos,
            vel,
            cutting,
            melt,
            ..
        } = *inputs;
        let g = 4 * w;
        let block = Block16::new(i0, inputs);
        let mut f = [_mm512_setzero_ps(); 3];
        let scale = _mm512_set1_ps(scale);
        let empty = _mm512_set1_epi32(NO_PARTNER as i32);
        let empty24 = _mm512_set1_epi32(EMPTY as i32);
        #[expect(unsafe_code, reason = "an unaligned load of a 64-byte array")]
        // SAFETY: `SPREAD` is 64 readable bytes; `loadu` takes any alignment.
        let spread = unsafe { _mm512_loadu_si512(SPREAD.as_ptr().cast()) };
        let mut cuts = 0;
        for s in 0..w {
            let bytes: &[u8; SLOT_BYTES] = partner[SLOT_BYTES * s..SLOT_BYTES * (s + 1)]
                .try_into()
                .expect("a slot's partners");
            let halves: &[u16; 16] = rest_h[16 * s..16 * s + 16].try_into().expect("16 slots");
            let ahead = PREFETCH_SLOTS;
            _mm_prefetch::<_MM_HINT_T0>(bytes.as_ptr().wrapping_add(SLOT_BYTES * ahead).cast());
            _mm_prefetch::<_MM_HINT_T0>(halves.as_ptr().wrapping_add(16 * ahead).cast());
            #[expect(unsafe_code, reason = "unaligned loads of the slot's packed arrays")]
            // SAFETY: the first 48 of 64 bytes (the others are masked off: not read) and 32
            // bytes, all readable; these loads take any alignment.
            let (raw, h) = unsafe {
                (
                    _mm512_maskz_loadu_epi8(0x0000_FFFF_FFFF_FFFF, bytes.as_ptr().cast()),
                    _mm256_loadu_si256(halves.as_ptr().cast()),
                )
            };
            let j24 = _mm512_maskz_permutexvar_epi8(0x7777_7777_7777_7777, spread, raw);
            let j = _mm512_mask_mov_epi32(j24, _mm512_cmpeq_epi32_mask(j24, empty24), empty);
            let present: u16 = _mm512_cmpneq_epi32_mask(j, empty);
            if present == 0 {
                continue;
            }
            let (d, len, vj) = block.reach(pos, vel, j, present);
            let rest = _mm512_mul_ps(_mm512_cvtph_ps(h), scale);
            let mut cut: u16 = if cutting {
                block.over_strained(len, rest)
            } else {
                0
            };
            if melt.1 != 0 {
                cut |= melted16(j, i0, melt);
            }
            cut &= present;
            if cut != 0 {
                for l in (0..16).filter(|l| cut & (1 << l) != 0) {
                    let at = SLOT_BYTES * s + PARTNER_BYTES * l;
                    partner[at..at + PARTNER_BYTES]
                        .copy_from_slice(&EMPTY.to_le_bytes()[..PARTNER_BYTES]);
                    rows[(l / 4) * g + s * 4 + l % 4] = NO_PARTNER;
                    cuts += 1;
                }
            }
            block.add(&mut f, present & !cut, (&d, len, &vj), rest);
        }
        // Straight into the force buffer: returning the array cost a copy through memmove
        // (1.5 % of a million beads' step).
        untranspose16(&f, out);
        cuts
    }
}

/// The bead pass for sixteen beads of one material in AVX-512 lanes: each lane does the
/// operations of the scalar bead loop in its order (the pressure is sampled per bead, as
/// there; a bead that touches an obstacle is resolved by [`obstacles::resolve`] itself).
#[cfg(target_arch = "x86_64")]
mod beads16 {
    use std::arch::x86_64::*;

    use glam::Vec3A;

    use crate::model::{FloorObstacle, SphereObstacle};
    use crate::sim::blowup_guard::ChunkMeasure;
    use crate::sim::cpu::avx512::{self, V3};
    use crate::sim::cpu::obstacles;
    use crate::sim::grid::{GridSpec, ScaledBounds};

    /// [`GridSpec::locate`] of sixteen beads at `p`, lane by lane in its order (keep the two
    /// in step): the lower corner's index, the lanes it locates, and the offsets in cells
    /// (the index and offsets of the other lanes mean nothing).
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn locate16(grid: &GridSpec, p: &V3) -> (__m512i, u16, V3) {
        // The lanes' cell indices are i32: grids are at most `grid::MAX_CELLS` (2^22) cells.
        debug_assert!(grid.cells() <= i32::MAX as usize);
        let origin = grid.origin_m.to_array();
        let inv = _mm512_set1_ps(grid.inv_cell_m);
        let (far, near) = (_mm512_set1_ps(1e6), _mm512_set1_ps(-1e6));
        let (sixty_four, half) = (_mm512_set1_ps(64.0), _mm512_set1_ps(0.5));
        let mut inside: u16 = 0xFFFF;
        let mut u = [_mm512_setzero_ps(); 3];
        let mut c = [_mm512_setzero_si512(); 3];
        for a in 0..3 {
            u[a] = _mm512_mul_ps(_mm512_sub_ps(p[a], _mm512_set1_ps(origin[a])), inv);
            // Within ±1e6 cells (NaN is not), then floor(u * 64) - 32 (the exact floor, as
            // `grid::floor_i32`, for the lanes in range).
            inside &= _mm512_cmp_ps_mask::<_CMP_LT_OQ>(u[a], far)
                & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(u[a], near);
            let vi = _mm512_sub_epi32(
                _mm512_cvt_roundps_epi32::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(
                    _mm512_mul_ps(u[a], sixty_four),
                ),
                _mm512_set1_epi32(32),
            );
            c[a] = _mm512_srai_epi32::<6>(vi);
            // In the grid's interior: 1 <= c < dims - 2.
            inside &= _mm512_cmpge_epi32_mask(c[a], _mm512_set1_epi32(1))
                & _mm512_cmplt_epi32_mask(c[a], _mm512_set1_epi32(grid.dims[a] as i32 - 2));
        }
        let [_, sy, sz] = grid.strides();
        let index = _mm512_add_epi32(
            c[0],
            _mm512_add_epi32(
                _mm512_mullo_epi32(c[1], _mm512_set1_epi32(sy as i32)),
                _mm512_mullo_epi32(c[2], _mm512_set1_epi32(sz as i32)),
            ),
        );
        let frac = std::array::from_fn(|a| {
            _mm512_sub_ps(_mm512_sub_ps(u[a], half), _mm512_cvtepi32_ps(c[a]))
        });
        (index, inside, frac)
    }

    /// `pressure_force` of sixteen beads at `p` (zero for a bead outside the grid).
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn pressure16(grid: &GridSpec, gradient: &[Vec3A], pressure_n_m: f32, p: &V3) -> V3 {
        let (base, inside, f) = locate16(grid, p);
        let o = grid.corner_offsets();
        let corner = |k: usize| -> V3 {
            let at = _mm512_add_epi32(base, _mm512_set1_epi32(o[k] as i32));
            avx512::gather3(gradient, at, inside)
        };
        let one = _mm512_set1_ps(1.0);
        // a.lerp(b, s) = a * (1 - s) + b * s, component by component, as glam's.
        let lerp = |a: &V3, b: &V3, s: __m512| -> V3 {
            let r = _mm512_sub_ps(one, s);
            std::array::from_fn(|c| _mm512_add_ps(_mm512_mul_ps(a[c], r), _mm512_mul_ps(b[c], s)))
        };
        let x00 = lerp(&corner(0), &corner(1), f[0]);
        let x10 = lerp(&corner(2), &corner(3), f[0]);
        let x01 = lerp(&corner(4), &corner(5), f[0]);
        let x11 = lerp(&corner(6), &corner(7), f[0]);
        let y0 = lerp(&x00, &x10, f[1]);
        let y1 = lerp(&x01, &x11, f[1]);
        let k = _mm512_set1_ps(-pressure_n_m);
        // An outside bead's pressure is zero, as the scalar path's.
        lerp(&y0, &y1, f[2]).map(|c| _mm512_maskz_mov_ps(inside, _mm512_mul_ps(c, k)))
    }

    /// What every block of the pass shares.
    pub struct Block<'a> {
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
        /// The histogram's grid and gradient and the pressure coefficient, where the scene
        /// has pressure.
        pub pressure: Option<(&'a GridSpec, &'a [Vec3A], f32)>,
        /// 1 / cell, to take the new positions' [`ScaledBounds`] where there is a histogram.
        pub inv_cell: f32,
    }

    /// [`ScaledBounds`] lane by lane (x, y, z of lo, then of hi), over blocks of sixteen.
    #[derive(Clone, Copy)]
    pub struct LaneBounds([[f32; 16]; 6]);

    impl Default for LaneBounds {
        fn default() -> Self {
            let (lo, hi) = ([f32::INFINITY; 16], [f32::NEG_INFINITY; 16]);
            Self([lo, lo, lo, hi, hi, hi])
        }
    }

    impl LaneBounds {
        /// The bounds over every lane.
        pub fn reduce(&self) -> ScaledBounds {
            let [lx, ly, lz, hx, hy, hz] = &self.0;
            (0..16).fold(ScaledBounds::default(), |b, l| {
                b.join(ScaledBounds {
                    lo: Vec3A::new(lx[l], ly[l], lz[l]),
                    hi: Vec3A::new(hx[l], hy[l], hz[l]),
                })
            })
        }
    }

    impl Block<'_> {
        /// Advances beads i0..i0+16 into `xs`, `vs` and adds them to `m`; `vs` holds their
        /// spring forces until then.
        pub fn advance(
            &self,
            i0: usize,
            xs: &mut [Vec3A],
            vs: &mut [Vec3A],
            m: &mut ChunkMeasure,
            bounds: &mut LaneBounds,
        ) {
            assert!(
                avx512::available(),
                "the sixteen-lane bead pass needs AVX-512"
            );
            #[expect(
                unsafe_code,
                reason = "a target-feature function; AVX-512 was checked just above"
            )]
            // SAFETY: the CPU has AVX-512F (asserted above).
            unsafe {
                self.advance_avx512(i0, xs, vs, m, bounds)
            }
        }

        #[target_feature(enable = "avx512f")]
        fn advance_avx512(
            &self,
            i0: usize,
            xs: &mut [Vec3A],
            vs: &mut [Vec3A],
            m: &mut ChunkMeasure,
            bounds: &mut LaneBounds,
        ) {
            let sixteen = |v: &[Vec3A]| -> V3 {
                let v: &[Vec3A; 16] = v[i0..i0 + 16].try_into().expect("sixteen beads");
                avx512::transpose16(v)
            };
            let splat = _mm512_set1_ps;
            let mul = |a: &V3, s: __m512| a.map(|c| _mm512_mul_ps(c, s));
            let add = |a: &V3, b: &V3| std::array::from_fn(|k| _mm512_add_ps(a[k], b[k]));
            // The block eight blocks on, line by line (sixteen beads are four lines of each
            // array): at a million beads this took the pass 0.3-0.5 ms less (alternate runs
            // in one process); the hardware's own prefetch fell behind.
            let forces_ahead = vs.as_ptr().wrapping_add(8 * 16);
            for ahead in [
                self.pos.as_ptr().wrapping_add(i0 + 8 * 16),
                self.vel.as_ptr().wrapping_add(i0 + 8 * 16),
                forces_ahead,
            ] {
                let ahead = ahead.cast::<i8>();
                for line in 0..4 {
                    _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(64 * line));
                }
            }
            let (mut x, mut v) = (sixteen(self.pos), sixteen(self.vel));
            // acceleration_with_pressure: ((f + p) + g m - v drag) / m, term by term.
            let mut f = avx512::transpose16((&vs[..16]).try_into().expect("sixteen forces"));
            if let Some((grid, gradient, k)) = self.pressure {
                f = add(&f, &pressure16(grid, gradient, k, &x));
            }
            let g = self.gravity_force;
            f = add(&f, &[splat(g.x), splat(g.y), splat(g.z)]);
            let drag = mul(&v, splat(self.drag));
            f = std::array::from_fn(|k| _mm512_sub_ps(f[k], drag[k]));
            let a = mul(&f, splat(self.inv_mass));
            let h = splat(self.h);
            if self.symplectic {
                v = add(&v, &mul(&a, h));
                x = add(&x, &mul(&v, h));
            } else {
                x = add(&x, &mul(&v, h));
                v = add(&v, &mul(&a, h));
            }
            // The lanes that touch an obstacle, as `obstacles::resolve` tests them.
            let mut touching: u16 = 0;
            if let Some(s) = self.sphere {
                let d = [
                    _mm512_sub_ps(x[0], splat(s.center_m.x)),
                    _mm512_sub_ps(x[1], splat(s.center_m.y)),
                    _mm512_sub_ps(x[2], splat(s.center_m.z)),
                ];
                let r2 = avx512::dot(&d, &d);
                touching |= _mm512_cmp_ps_mask::<_CMP_LE_OQ>(r2, splat(s.radius_m * s.radius_m));
            }
            if let Some(fl) = self.floor {
                touching |= _mm512_cmp_ps_mask::<_CMP_LE_OQ>(x[1], splat(fl.height_m));
            }
            let v2 = avx512::dot(&v, &v);
            let finite = avx512::finite_mask(&x) & avx512::finite_mask(&v);
            avx512::untranspose16(&x, xs);
            avx512::untranspose16(&v, vs);
            if touching != 0 {
                for l in (0..16).filter(|l| touching & (1 << l) != 0) {
                    obstacles::resolve(&mut xs[l], &mut vs[l], self.sphere, self.floor);
                }
            }
            if self.pressure.is_some() {
                // ScaledBounds::add of the new positions, lane by lane.
                let at = if touching != 0 {
                    avx512::transpose16(xs[..16].try_into().expect("sixteen beads"))
                } else {
                    x
                };
                let c = at.map(|v| _mm512_mul_ps(v, splat(self.inv_cell)));
                let (far, near) = (splat(1e6), splat(-1e6));
                let ok = c.iter().fold(0xFFFF_u16, |ok, &c| {
                    ok & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(c, far)
                        & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(c, near)
                });
                for (a, &c) in c.iter().enumerate() {
                    let (lo, hi) = (
                        avx512::load_f32(&bounds.0[a]),
                        avx512::load_f32(&bounds.0[3 + a]),
                    );
                    bounds.0[a] = avx512::lanes(_mm512_mask_min_ps(lo, ok, lo, c));
                    bounds.0[3 + a] = avx512::lanes(_mm512_mask_max_ps(hi, ok, hi, c));
                }
            }
            if !self.measure {
                return;
            }
            if touching != 0 {
                // Lane l is the chunk's bead k with k % 16 == l (blocks start at multiples
                // of 16 in the chunk).
                for (l, (x, v)) in xs.iter().zip(vs.iter()).enumerate() {
                    m.add(l, *x, *v, self.mass);
                }
            } else {
                m.add_sixteen(&avx512::lanes(v2), finite == 0xFFFF, self.mass);
            }
        }
    }

    #[cfg(test)]
    mod tests {
        use glam::Vec3A;

        use super::*;

        /// The sixteen lanes locate beads as `GridSpec::locate` does: the same lanes inside,
        /// the same corner indices and the same offsets, bit for bit, with beads near the
        /// grid's edges, outside it and not finite.
        #[test]
        fn sixteen_lanes_locate_as_the_grid_does() {
            if !avx512::available() {
                // Nothing to compare: the sixteen-lane pass never runs on this CPU.
                return;
            }
            let size = Vec3A::new(0.2, 0.15, 0.1);
            let grid = GridSpec::covering(Vec3A::ZERO, size, 0.01);
            let pos = crate::sim::grid::scattered_points(Vec3A::ZERO, size, 0.03, 4096, 11);
            let (mut inside, mut outside) = (0, 0);
            for block in pos.chunks_exact(16) {
                let block: &[Vec3A; 16] = block.try_into().expect("sixteen beads");
                #[expect(unsafe_code, reason = "a target-feature function, checked above")]
                // SAFETY: the CPU has AVX-512F (checked at the top).
                let (index, lanes, frac) = unsafe {
                    let (index, lanes, frac) = locate16(&grid, &avx512::transpose16(block));
                    let mut f = [Vec3A::ZERO; 16];
                    avx512::untranspose16(&frac, &mut f);
                    let index: [u32; 16] = std::mem::transmute(index);
                    (index, lanes, f)
                };
                for (l, p) in block.iter().enumerate() {
                    match grid.locate(*p) {
                        Some((cell, _, f)) => {
                            inside += 1;
                            assert!(lanes & (1 << l) != 0, "{p} not located");
                            assert_eq!(index[l] as usize, cell, "{p}");
                            assert_eq!(
                                frac[l].to_array().map(f32::to_bits),
                                f.to_array().map(f32::to_bits),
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
            assert!(
                inside > 1000 && outside > 500,
                "{inside} inside, {outside} outside"
            );
        }
    }
}

/// Elsewhere the four lanes are four scalar gathers (the same result).
#[cfg(not(target_arch = "x86_64"))]
mod lanes4 {
    use glam::Vec3A;

    use super::Inputs;

    #[inline(always)]
    pub fn gather<const ONE_MATERIAL: bool>(
        i0: usize,
        w: usize,
        rows: &mut [u32],
        rests: &[f32],
        inputs: &Inputs,
    ) -> ([Vec3A; 4], u32) {
        let Inputs {
            pos,
            vel,
            material,
            coef,
            cutting,
            melt,
        } = *inputs;
        let mut out = [Vec3A::ZERO; 4];
        let mut cuts = 0;
        let _ = w;
        for (l, f) in out.iter_mut().enumerate() {
            let (fl, c) = super::gather_row::<ONE_MATERIAL>(i0 + l, rows, rests, inputs);
            *f = fl;
            cuts += c;
        }
        (out, cuts)
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;
    use crate::model::{FloorObstacle, SphereObstacle};
    use crate::sim::blowup_guard::BlowupGuard;

    /// The measurements the fused step takes while it writes the new state are the blow-up
    /// guard's own measurements of that state, bit for bit, and the cells it finds the new
    /// positions reach (the next histogram's guess) are the ones `cell_bounds` finds, for
    /// every kernel this CPU runs: on a body with a ragged last chunk, a sphere inside it and
    /// a floor through it, so that many lanes touch an obstacle.
    #[test]
    fn the_steps_measurements_are_the_guards() {
        let mut scene = crate::scene::registry::scene("bunny").expect("bunny scene");
        scene.beads = 3003;
        let body = crate::body::build(&scene).expect("bunny body");
        let mut params = Params::from_scene(&scene, &body);
        let n = body.positions.len() as f32;
        let centroid = body.positions.iter().fold(Vec3A::ZERO, |a, p| a + *p) / n;
        params.sphere = Some(SphereObstacle {
            center_m: centroid,
            radius_m: 4.0 * body.spacing_m,
            velocity_m_per_s: Vec3A::ZERO,
        });
        let mut ys: Vec<f32> = body.positions.iter().map(|p| p.y).collect();
        ys.sort_by(f32::total_cmp);
        params.floor = Some(FloorObstacle {
            height_m: ys[ys.len() / 10],
            friction: 0.5,
        });
        let coef = Coefficients::new(&params);
        let mut guard = BlowupGuard::new(1.0);
        for kernel in FusedKernel::ALL.into_iter().filter(|k| k.runs(true)) {
            let mut state = State {
                pos: body.positions.clone(),
                vel: vec![Vec3A::ZERO; body.positions.len()],
            };
            let mut table = body.table.clone();
            let (mut scratch, mut histogram) = (FusedScratch::default(), Histogram::default());
            let mut times = super::super::StageTimes::default();
            for step in 0..40 {
                let (_, measured) = fused_euler_step(
                    IntegratorKind::ExplicitEuler,
                    &mut state,
                    &mut scratch,
                    &mut table,
                    &body.material,
                    true,
                    kernel,
                    &params,
                    &coef,
                    &mut histogram,
                    step,
                    true,
                    &mut times,
                );
                let (ke, vmax, finite) = measured.expect("measured");
                let (gke, gvmax, gfinite) = guard.measure(&state, |_| coef.mass[0]);
                assert!(ke > 0.0, "{kernel:?} step {step}: nothing moves");
                assert_eq!(ke.to_bits(), gke.to_bits(), "{kernel:?} step {step}");
                assert_eq!(vmax.to_bits(), gvmax.to_bits(), "{kernel:?} step {step}");
                assert_eq!(finite, gfinite, "{kernel:?} step {step}");
                let cells = crate::sim::grid::cell_bounds(&state.pos, 1.0 / params.cell_m);
                assert_eq!(scratch.guess, Some(cells), "{kernel:?} step {step}");
            }
        }
    }
}
