//! The fast CPU path for the two Euler methods: two passes over the beads do what the plain
//! path does in four besides the histogram's own. The histogram is made on one thread (the
//! one that runs the join) while the other threads start the spring pass (strain cutting and
//! the spring gather, reading each bead's row of the neighbour table once), which that
//! thread joins when the histogram is done; then one pass adds pressure, gravity and drag
//! and takes the integrator's update and the obstacles, bead by bead.
//!
//! It calls the same per-spring and per-bead functions as the plain stages, in the same
//! order, or (the lane kernels, [`super::spring_lanes`] and [`super::bead_lanes`]) does
//! their operations lane by lane in that order, so its result is bit-identical to theirs
//! (tested in `tests/fast_path.rs`). The new positions go to a second buffer that is swapped
//! in at the end, since every bead must read its partners' positions from the start of the
//! step.

use glam::Vec3A;
use rayon::prelude::*;

use super::bead_lanes::{self, LaneBounds};
use super::lanes::{self, Packed16, Simd, Visit, Width};
use super::liquid_pairs::{PairConstants, PairForces};
use super::packed_rows::{self, PackedRows};
use super::spring_lanes::{self, Chunk, Inputs};
use super::{CHUNK, CellFlow, Histogram, obstacles, springs};
use crate::model::NeighborTable;
use crate::model::Params;
use crate::model::grid::{Cells, ScaledBounds};
use crate::sim::blowup_guard::{self, ChunkMeasure};
use crate::sim::integrators::{IntegratorKind, State, explicit_euler, symplectic_euler};
use crate::sim::params::Coefficients;
use crate::sim::terms::{self, Inputs as TermInputs, TermBuffers, TermId, Terms};

/// Buffers the fused step keeps between steps.
#[derive(Default)]
pub struct FusedScratch {
    pos: Vec<Vec3A>,
    /// The new velocities; from the spring pass to the bead pass, the spring force on each
    /// bead, which the bead pass reads where it writes the bead's velocity (a buffer of its
    /// own for the forces was measured slower: see `doc/decisions.md`).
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

impl Packing {
    fn of(table: &NeighborTable) -> Self {
        match PackedRows::pack(table, CHUNK) {
            Some(p) => Packing::Packed(p),
            None => Packing::Unpackable,
        }
    }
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

    /// The slots the packed spring pass reads and the slots the packing holds
    /// ([`PackedRows::reads`]), where the table is held packed.
    pub fn packed_reads(&self) -> Option<(usize, usize)> {
        match &self.packing {
            Packing::Packed(p) => Some(p.reads_and_slots()),
            _ => None,
        }
    }
}

/// The kernels of the fused step, fastest first where the CPU runs them: the spring pass's
/// lanes and the bead pass's. They give the same state bit for bit; the wide ones take a
/// body of one material only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FusedKernel {
    /// Sixteen beads in AVX-512 lanes, in the spring pass and the bead pass.
    Avx512x16,
    /// Eight beads in AVX2 lanes in the spring pass, sixteen (two halves of AVX2 lanes) in
    /// the bead pass: on an AVX2 CPU, faster than sixteen in both (see `doc/decisions.md`).
    Avx2x8,
    /// Sixteen beads in two halves of AVX2 lanes, in the spring pass and the bead pass.
    Avx2x16,
    /// Four beads in SSE lanes (four portable lanes elsewhere than x86-64).
    Sse4,
    /// The sixteen-lane kernels in portable lanes, one scalar operation a lane: slow, but
    /// every CPU runs them, so their logic is tested everywhere.
    Portable16,
    /// One bead at a time.
    Scalar,
}

impl FusedKernel {
    pub const ALL: [FusedKernel; 6] = [
        FusedKernel::Avx512x16,
        FusedKernel::Avx2x8,
        FusedKernel::Avx2x16,
        FusedKernel::Sse4,
        FusedKernel::Portable16,
        FusedKernel::Scalar,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FusedKernel::Avx512x16 => "avx512 x16",
            FusedKernel::Avx2x8 => "avx2 x8",
            FusedKernel::Avx2x16 => "avx2 x16",
            FusedKernel::Sse4 => "sse x4",
            FusedKernel::Portable16 => "portable x16",
            FusedKernel::Scalar => "scalar",
        }
    }

    /// The spring pass's lanes (none: the scalar rows).
    fn spring_lanes(self) -> Option<Width> {
        match self {
            FusedKernel::Avx512x16 => Some(Width::Avx512),
            FusedKernel::Avx2x16 => Some(Width::Avx2x2),
            FusedKernel::Avx2x8 => Some(Width::Avx2),
            FusedKernel::Sse4 => Some(Width::Four),
            FusedKernel::Portable16 => Some(Width::Portable16),
            FusedKernel::Scalar => None,
        }
    }

    /// The bead pass's sixteen lanes (none: one bead at a time).
    fn bead_lanes(self) -> Option<Width> {
        match self {
            FusedKernel::Avx512x16 => Some(Width::Avx512),
            FusedKernel::Avx2x8 | FusedKernel::Avx2x16 => Some(Width::Avx2x2),
            FusedKernel::Portable16 => Some(Width::Portable16),
            FusedKernel::Sse4 | FusedKernel::Scalar => None,
        }
    }

    /// Whether this CPU runs the kernel on a body of one material (`one_material`) or of
    /// several.
    pub fn runs(self, one_material: bool) -> bool {
        match self {
            FusedKernel::Sse4 | FusedKernel::Scalar => true,
            _ => {
                one_material
                    && self.spring_lanes().is_none_or(lanes::runs)
                    && self.bead_lanes().is_none_or(lanes::runs)
            }
        }
    }

    /// The fastest kernel this CPU runs on such a body (the first in [`FusedKernel::ALL`]
    /// that it runs).
    pub fn best(one_material: bool) -> Self {
        Self::ALL
            .into_iter()
            .find(|k| k.runs(one_material))
            .unwrap_or(FusedKernel::Scalar)
    }

    /// Whether the kernel reads the packed table (`PackedRows`) where the table packs, on
    /// this CPU and a body of one material (`one_material`) or of several.
    pub fn reads_packed(self, one_material: bool) -> bool {
        let k = kernel_used(self, one_material);
        k.bead_lanes().is_some() && k.spring_lanes().is_some_and(lanes::reads_packed)
    }
}

/// Whether the fused step's default kernel reads the packed table (`PackedRows`) on this
/// CPU, for a body of one material (`one_material`) or of several, where its table packs:
/// the sixteen-lane kernel with the byte permutes of AVX-512 VBMI.
pub fn packed_kernel_runs(one_material: bool) -> bool {
    FusedKernel::best(one_material).reads_packed(one_material)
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
pub fn supports(kind: IntegratorKind, params: &Params) -> bool {
    integrator_supported(kind) && Terms::enabled(params).all_fused()
}

/// Whether the fused step is written for `kind` (explicit or symplectic Euler); a scene also
/// needs every term on it ([`supports`]).
pub fn integrator_supported(kind: IntegratorKind) -> bool {
    matches!(
        kind,
        IntegratorKind::ExplicitEuler | IntegratorKind::SymplecticEuler
    )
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
    buffers: &mut TermBuffers,
    step: u64,
    measure: bool,
    times: &mut super::StageTimes,
) -> (u64, Option<(f64, f32, bool)>) {
    let t0 = std::time::Instant::now();
    // The chains beside the spring pass, as the term table places the scene's terms.
    let on = Terms::enabled(params);
    debug_assert!(
        on.all_fused(),
        "a term off the fused step: take the plain path"
    );
    let pressure = on.has(TermId::CellPressure);
    let viscous = on.has(TermId::Viscosity);
    let pairs = on
        .has(TermId::PairPressure)
        .then(|| PairConstants::new(params));
    let n = state.pos.len();
    let kernel = kernel_used(kernel, one_material);
    let FusedScratch {
        pos: new_pos,
        vel: new_vel,
        measures,
        bounds,
        guess,
        packing,
    } = scratch;
    if !kernel.reads_packed(one_material) {
        // Another kernel cuts the table alone.
        *packing = Packing::Stale;
    } else if matches!(packing, Packing::Stale) {
        *packing = Packing::of(table);
    }
    let packed = match packing {
        Packing::Packed(p) => Some(p),
        _ => None,
    };
    new_pos.resize(n, Vec3A::ZERO);
    new_vel.resize(n, Vec3A::ZERO);
    measures.resize(n.div_ceil(CHUNK), (0.0, 0.0, true));
    bounds.resize(n.div_ceil(CHUNK), ScaledBounds::default());
    let (pos, vel) = (&state.pos[..], &state.vel[..]);
    let springs = || {
        let pass = SpringPass {
            table,
            force: new_vel,
            inputs: Inputs {
                pos,
                vel,
                material,
                coef,
                cutting: params.cutting,
                melt: (step, springs::melt_cut_threshold(params)),
            },
            one_material,
            packed,
        };
        match kernel.spring_lanes() {
            Some(width) => lanes::visit(width, pass).expect("the kernel runs on this CPU"),
            None => pass.scalar(),
        }
    };
    // The histogram does not need the springs, nor the springs the histogram: it is made
    // on the thread that runs the join while the other threads start on the springs, and
    // that thread joins them when it is done. (Splitting the histogram's own short passes
    // over two threads cost more in waking the other thread than it saved.) The liquid's
    // momentum splat goes with the histogram; its pair pressure, whose binning is one
    // thread's and whose densities and forces take every thread, runs beside both, so that
    // threads waiting on the one take the other's work.
    let last_cells = guess.take();
    let hist_chain = |histogram: &mut Histogram, flow: &mut CellFlow| {
        let t = std::time::Instant::now();
        histogram.rest_density = params.rest_density;
        histogram.update_serial(pos, params.cell_m, last_cells);
        if viscous {
            flow.update(&histogram.grid, pos, vel, material, &coef.viscosity_weight);
        }
        t.elapsed().as_secs_f64() * 1e3
    };
    let pair_chain = |lp: &mut super::liquid_pairs::LiquidPairs, c: &PairConstants| {
        let t = std::time::Instant::now();
        lp.bin_serial(pos, c.h);
        lp.binned_passes(pos, material, c);
        t.elapsed().as_secs_f64() * 1e3
    };
    let t_join = std::time::Instant::now();
    let (chains_ms, cuts) = match (pressure, &pairs) {
        (false, None) => (0.0, springs()),
        (true, None) => rayon::join(
            || hist_chain(&mut buffers.histogram, &mut buffers.flow),
            springs,
        ),
        (_, Some(c)) => {
            let (pairs_ms, (hist_ms, cuts)) = rayon::join(
                || pair_chain(&mut buffers.pairs, c),
                || {
                    if pressure {
                        rayon::join(
                            || hist_chain(&mut buffers.histogram, &mut buffers.flow),
                            springs,
                        )
                    } else {
                        (0.0, springs())
                    }
                },
            );
            (pairs_ms + hist_ms, cuts)
        }
    };
    if let Packing::Packed(p) = packing {
        // Cut springs stay in the packing as empty slots until it is made again.
        if p.cut_and_worth_repacking(cuts as usize) {
            *packing = Packing::of(table);
        }
    }
    buffers.ready = on;
    // The chains overlap the spring pass and each other: the histogram's time is theirs, to
    // at most the join's.
    let histogram_ms = chains_ms.min(t_join.elapsed().as_secs_f64() * 1e3);
    times.histogram_ms += histogram_ms;
    let t_beads = std::time::Instant::now();
    let pass = BeadPass {
        kind,
        pos,
        vel,
        material,
        params,
        coef,
        table,
        on,
        buffers,
        hist: pressure.then_some(&buffers.histogram),
        viscous,
        pairs: pairs.is_some().then(|| buffers.pairs.forces_now()),
        measure,
        new_pos,
        new_vel,
        measures,
        bounds,
    };
    match kernel.bead_lanes() {
        Some(width) => lanes::visit(width, pass).expect("the kernel runs on this CPU"),
        None => pass.run::<lanes::portable::Portable<16>>(None),
    }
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

/// The spring pass: cuts the over-strained and melted springs and writes each bead's spring
/// force to `force`; returns the slots cut. The lanes take a chunk's beads while enough are
/// left, then four lanes a full group, then the scalar rows.
struct SpringPass<'a> {
    table: &'a mut NeighborTable,
    force: &'a mut [Vec3A],
    inputs: Inputs<'a>,
    one_material: bool,
    /// The packed table, for sixteen lanes that read it.
    packed: Option<&'a mut PackedRows>,
}

const G: usize = NeighborTable::GROUP;

impl SpringPass<'_> {
    /// The pass in `N` lanes.
    fn lanes<const N: usize, S: Simd<N>>(self, s: S) -> u64 {
        let w = self.table.width;
        let g = w * G;
        let NeighborTable {
            partner, rest_m, ..
        } = self.table;
        let (inputs, one_material) = (&self.inputs, self.one_material);
        partner
            .par_chunks_mut(g * (CHUNK / G))
            .zip(rest_m.par_chunks(g * (CHUNK / G)))
            .zip(self.force.par_chunks_mut(CHUNK))
            .enumerate()
            .with_max_len(1)
            .map(|(c, ((slots, rests), fs))| {
                let chunk = Chunk {
                    s,
                    i0: c * CHUNK,
                    width: w,
                    slots,
                    rests,
                    inputs,
                    fs,
                    packed: (),
                };
                (if one_material {
                    s.vectorize((chunk, spring_lanes::Lanes::<N, true>))
                } else {
                    s.vectorize((chunk, spring_lanes::Lanes::<N, false>))
                }) as u64
            })
            .sum()
    }

    /// The pass in sixteen lanes reading the packed table.
    fn packed<S: Packed16>(self, s: S, p: &mut PackedRows) -> u64 {
        assert_eq!(p.chunk, CHUNK, "the table packed for the pass's chunks");
        assert!(self.one_material, "the packed kernel takes one material");
        let w = self.table.width;
        let g = w * G;
        let NeighborTable {
            partner, rest_m, ..
        } = self.table;
        let (inputs, scale) = (&self.inputs, p.scale);
        partner
            .par_chunks_mut(g * (CHUNK / G))
            .zip(rest_m.par_chunks(g * (CHUNK / G)))
            .zip(self.force.par_chunks_mut(CHUNK))
            .zip(
                p.partner
                    .par_chunks_mut(p.chunk * w * packed_rows::PARTNER_BYTES)
                    .zip(p.rest.par_chunks(p.chunk * w))
                    .zip(p.origin.par_chunks(p.chunk * w))
                    .zip(p.reads.par_chunks(p.chunk / packed_rows::LANES)),
            )
            .enumerate()
            .with_max_len(1)
            .map(
                |(c, (((slots, rests), fs), (((partner, rest), origin), reads)))| {
                    s.vectorize(Chunk {
                        s,
                        i0: c * CHUNK,
                        width: w,
                        slots,
                        rests,
                        inputs,
                        fs,
                        packed: spring_lanes::PackedChunk {
                            partner,
                            rest,
                            origin,
                            reads,
                            scale,
                        },
                    }) as u64
                },
            )
            .sum()
    }

    /// The pass in the scalar rows.
    fn scalar(self) -> u64 {
        let w = self.table.width;
        let g = w * G;
        let NeighborTable {
            partner, rest_m, ..
        } = self.table;
        let (inputs, one_material) = (&self.inputs, self.one_material);
        partner
            .par_chunks_mut(g)
            .zip(rest_m.par_chunks(g))
            .zip(self.force.par_chunks_mut(G))
            .enumerate()
            .with_min_len(CHUNK / G)
            .map(|(q, ((group, rests), fs))| {
                let i0 = q * G;
                (if one_material {
                    spring_lanes::rows::<true>(i0, group, rests, inputs, fs)
                } else {
                    spring_lanes::rows::<false>(i0, group, rests, inputs, fs)
                }) as u64
            })
            .sum()
    }
}

impl Visit for SpringPass<'_> {
    type Out = u64;
    fn sixteen<S: Packed16>(mut self, s: S) -> u64 {
        match self.packed.take() {
            Some(p) => self.packed(s, p),
            None => self.lanes::<16, S>(s),
        }
    }
    fn eight<S: Simd<8>>(self, s: S) -> u64 {
        self.lanes::<8, S>(s)
    }
    fn four<S: Simd<4>>(self, s: S) -> u64 {
        self.lanes::<4, S>(s)
    }
}

/// The bead pass: pressure, gravity and drag, the integrator's update and the obstacles,
/// bead by bead (sixteen at a time in the lanes of the sixteen-lane kernels, with the same
/// operations per lane), and the guard's measurements and the new positions' bounds.
struct BeadPass<'a> {
    kind: IntegratorKind,
    pos: &'a [Vec3A],
    vel: &'a [Vec3A],
    material: &'a [u8],
    params: &'a Params,
    coef: &'a Coefficients,
    /// The springs, for the terms' inputs (the spring pass is done).
    table: &'a NeighborTable,
    /// The scene's terms.
    on: Terms,
    buffers: &'a TermBuffers,
    hist: Option<&'a Histogram>,
    /// The liquid viscosity is on (`buffers.flow` holds the cells' flow).
    viscous: bool,
    /// The liquid's pair forces, where a material has them.
    pairs: Option<PairForces<'a>>,
    measure: bool,
    new_pos: &'a mut [Vec3A],
    /// The spring forces, which the new velocities replace.
    new_vel: &'a mut [Vec3A],
    measures: &'a mut [(f64, f32, bool)],
    bounds: &'a mut [ScaledBounds],
}

impl BeadPass<'_> {
    /// The pass, sixteen beads at a time in `wide`'s lanes where given.
    fn run<S: Simd<16>>(self, wide: Option<S>) {
        let BeadPass {
            kind,
            pos,
            vel,
            material,
            params,
            coef,
            table,
            on,
            buffers,
            hist,
            viscous,
            pairs,
            measure,
            ..
        } = self;
        let inputs = TermInputs {
            pos,
            vel,
            material,
            table,
            params,
            coef,
            leave_out: None,
        };
        let h = params.dt_s;
        let symplectic = kind == IntegratorKind::SymplecticEuler;
        let (sphere, floor) = (params.sphere.as_ref(), params.floor.as_ref());
        let inv_cell = 1.0 / params.cell_m;
        let block = bead_lanes::Block {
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
            viscosity: hist
                .filter(|_| viscous && coef.viscosity[0] != 0.0)
                .map(|_| (&buffers.flow.flow[..], coef.viscosity[0])),
            pairs,
            inv_cell,
        };
        self.new_pos
            .par_chunks_mut(CHUNK)
            .zip(self.new_vel.par_chunks_mut(CHUNK))
            .zip(self.measures.par_iter_mut())
            .zip(self.bounds.par_iter_mut())
            .enumerate()
            .with_max_len(1)
            .for_each(|(c, (((xs, vs), measured), found))| {
                let mut m = ChunkMeasure::default();
                let mut b = ScaledBounds::default();
                let mut k = 0;
                if let Some(s) = wide {
                    let mut lanes = LaneBounds::default();
                    k = s.vectorize(bead_lanes::Blocks {
                        s,
                        block: &block,
                        i0: c * CHUNK,
                        xs,
                        vs,
                        m: &mut m,
                        bounds: &mut lanes,
                    });
                    b = lanes.reduce();
                }
                for (k, (xo, vo)) in xs.iter_mut().zip(vs.iter_mut()).enumerate().skip(k) {
                    let i = c * CHUNK + k;
                    // The spring force, which the new velocity replaces (and the pairs', as
                    // the term table adds them, springs first).
                    let f = match pairs {
                        Some(p) => *vo + p.at(i),
                        None => *vo,
                    };
                    let a = terms::acceleration_after_pairs(on, i, &inputs, buffers, f);
                    let (mut x, mut v) = (pos[i], vel[i]);
                    if symplectic {
                        symplectic_euler::update(&mut x, &mut v, a, h);
                    } else {
                        explicit_euler::update(&mut x, &mut v, a, h);
                    }
                    obstacles::resolve(&mut x, &mut v, sphere, floor);
                    if hist.is_some() {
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
    }
}

impl Visit for BeadPass<'_> {
    type Out = ();
    fn sixteen<S: Packed16>(self, s: S) {
        self.run(Some(s));
    }
    fn eight<S: Simd<8>>(self, _: S) {
        self.run::<lanes::portable::Portable<16>>(None);
    }
    fn four<S: Simd<4>>(self, _: S) {
        self.run::<lanes::portable::Portable<16>>(None);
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
            let (mut scratch, mut buffers) = (FusedScratch::default(), TermBuffers::default());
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
                    &mut buffers,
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
                let cells = crate::model::grid::cell_bounds(&state.pos, 1.0 / params.cell_m);
                assert_eq!(scratch.guess, Some(cells), "{kernel:?} step {step}");
            }
        }
    }
}
