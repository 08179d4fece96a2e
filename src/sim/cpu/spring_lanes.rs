//! The fused step's spring kernel, written once over the lane types of [`super::lanes`]:
//! `N` beads at once, one a lane, each lane doing the operations of the scalar rows
//! ([`gather_row`]) in their order, so every lane type gives the scalar result bit for bit.
//!
//! A block's slots come from a [`Slots`] source: the neighbour table's rows ([`TableRows`],
//! `N / 4` groups) or, for sixteen lanes, the packed table ([`PackedSlots`]).

use glam::Vec3A;

use super::lanes::{Kernel, Packed16, Simd, all_lanes, dot, sub3};
use super::packed_rows::{EMPTY, PARTNER_BYTES, SLOT_BYTES};
use super::springs::{MIN_LENGTH_M, melt_cut, over_strained, spring_term};
use crate::model::{NO_PARTNER, NeighborTable};
use crate::sim::params::Coefficients;

const G: usize = NeighborTable::GROUP;

/// What the spring kernels read in one pass, beside their block's slots.
#[derive(Clone, Copy)]
pub(super) struct Inputs<'a> {
    pub pos: &'a [Vec3A],
    pub vel: &'a [Vec3A],
    pub material: &'a [u8],
    pub coef: &'a Coefficients,
    pub cutting: bool,
    /// The step and the melt threshold, for [`melt_cut`].
    pub melt: (u64, u32),
}

/// Cuts and gathers one bead's slots (`partner`/`rest_m` are its group's, as in
/// [`super::springs::spring_force`]); returns the spring force and the slots cut.
#[inline(always)]
pub(super) fn gather_row<const ONE_MATERIAL: bool>(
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
    let lane = i % G;
    let slots = partner.iter_mut().skip(lane).step_by(G);
    for (slot, &rest) in slots.zip(rest_m.iter().skip(lane).step_by(G)) {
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

/// Where a block of `N` beads reads its slots, one slot of every bead at a time.
pub(super) trait Slots<const N: usize, S: Simd<N>> {
    /// Slots a bead.
    fn width(&self) -> usize;
    /// The partners in slot `s` of the block's beads ([`NO_PARTNER`] for none).
    fn partners(&self, simd: S, s: usize) -> S::I;
    /// Their rest lengths.
    fn rests(&self, simd: S, s: usize) -> S::F;
    /// Empties slot `s` of the lanes whose bit is set in `cut`; returns how many.
    fn cut(&mut self, s: usize, cut: u32) -> u32;
}

/// A block's slots in the neighbour table: the rows of its `N / 4` groups, one after the
/// other (each `4 * width` slots, interleaved as [`NeighborTable`] keeps them).
pub(super) struct TableRows<'a> {
    pub rows: &'a mut [u32],
    pub rests: &'a [f32],
    pub width: usize,
}

impl<const N: usize, S: Simd<N>> Slots<N, S> for TableRows<'_> {
    #[inline(always)]
    fn width(&self) -> usize {
        self.width
    }
    #[inline(always)]
    fn partners(&self, simd: S, s: usize) -> S::I {
        simd.slot_idx(self.rows, G * self.width, s * G)
    }
    #[inline(always)]
    fn rests(&self, simd: S, s: usize) -> S::F {
        simd.slot_f32(self.rests, G * self.width, s * G)
    }
    #[inline(always)]
    fn cut(&mut self, s: usize, cut: u32) -> u32 {
        let mut cleared = 0;
        for l in (0..N).filter(|l| cut & (1 << l) != 0) {
            self.cut_lane(l, s);
            cleared += 1;
        }
        cleared
    }
}

impl TableRows<'_> {
    /// Empties slot `s` of the block's bead `l`.
    #[inline(always)]
    fn cut_lane(&mut self, l: usize, s: usize) {
        self.rows[(l / G) * G * self.width + s * G + l % G] = NO_PARTNER;
    }
}

/// How many slots ahead [`PackedSlots`] prefetches its slots: two blocks of twenty (the
/// hardware did not prefetch the packed stream on its own; see `doc/decisions.md`).
const PREFETCH_SLOTS: usize = 40;

/// A block of sixteen beads' slots in the packed table
/// ([`super::packed_rows::PackedRows`]: its part of `partner`, `rest` and `origin`, from its
/// slot 0, the slots it reads and the packing's scale), and the table's rows of the block,
/// which a cut empties too.
pub(super) struct PackedSlots<'a> {
    pub partner: &'a mut [u8],
    pub rest: &'a [u16],
    pub origin: &'a [u8],
    pub reads: usize,
    pub scale: f32,
    pub rows: TableRows<'a>,
}

impl<S: Packed16> Slots<16, S> for PackedSlots<'_> {
    #[inline(always)]
    fn width(&self) -> usize {
        self.reads
    }
    #[inline(always)]
    fn partners(&self, simd: S, s: usize) -> S::I {
        let bytes: &[u8; SLOT_BYTES] = self.partner[SLOT_BYTES * s..SLOT_BYTES * (s + 1)]
            .try_into()
            .expect("a slot's partners");
        simd.prefetch(bytes.as_ptr().wrapping_add(SLOT_BYTES * PREFETCH_SLOTS));
        simd.prefetch(self.rest.as_ptr().wrapping_add(16 * (s + PREFETCH_SLOTS)));
        simd.unpack_partners(bytes)
    }
    #[inline(always)]
    fn rests(&self, simd: S, s: usize) -> S::F {
        let halves: &[u16; 16] = self.rest[16 * s..16 * s + 16]
            .try_into()
            .expect("a slot's rest lengths");
        simd.mul(simd.halves(halves), simd.splat(self.scale))
    }
    #[inline(always)]
    fn cut(&mut self, s: usize, cut: u32) -> u32 {
        let mut cleared = 0;
        for l in (0..16).filter(|l| cut & (1 << l) != 0) {
            let at = SLOT_BYTES * s + PARTNER_BYTES * l;
            self.partner[at..at + PARTNER_BYTES]
                .copy_from_slice(&EMPTY.to_le_bytes()[..PARTNER_BYTES]);
            // The table's slot that this packed slot holds.
            self.rows.cut_lane(l, self.origin[16 * s + l] as usize);
            cleared += 1;
        }
        cleared
    }
}

/// Where a slot's partners `j` are read in arrays of `n` beads, an empty slot's lane
/// reading the bead itself (`own`). (A function, not a closure: a closure does not take
/// the kernel's target features, and its lane operations would be left calls.)
#[inline(always)]
fn places<const N: usize, S: Simd<N>>(s: S, n: usize, j: S::I, own: S::I) -> S::At {
    s.places(n, s.replace_idx(j, NO_PARTNER, own))
}

/// Spring forces on beads `i0..i0 + N` into `out[..N]`, cutting the over-strained and melted
/// springs in `slots`; returns the slots cut. `ONE_MATERIAL`: every bead is material 0.
#[inline(always)]
pub(super) fn springs<const N: usize, S: Simd<N>, T: Slots<N, S>, const ONE_MATERIAL: bool>(
    s: S,
    i0: usize,
    slots: &mut T,
    inputs: &Inputs,
    out: &mut [Vec3A],
) -> u32 {
    let Inputs {
        pos,
        vel,
        material,
        coef,
        cutting,
        melt,
    } = *inputs;
    // One length for both, so one bounds check covers a partner's position and velocity.
    let n = pos.len().min(vel.len());
    let (pos, vel) = (&pos[..n], &vel[..n]);
    let xi = s.load3(&pos[i0..]);
    let vi = s.load3(&vel[i0..]);
    let own = s.own(i0);
    let one = s.splat(1.0);
    let min_len = s.splat(MIN_LENGTH_M);
    let uniform = coef.pair[0][0];
    let (mut k, mut c, mut thr) = (
        s.splat(uniform.stiffness),
        s.splat(uniform.damping),
        s.splat(uniform.strain_threshold),
    );
    let mut f = [s.splat(0.0); 3];
    let mut cuts = 0;
    let width = slots.width();
    if width == 0 {
        s.store3(&f, out);
        return 0;
    }
    // A slot's partners and the places to read them are made a slot ahead: the way from a
    // partner's index to its loads is the first link of a slot's chain of dependent
    // operations, which is what the kernel waits on. An empty slot reads the bead itself
    // (d = 0) and is masked out below: gathering every lane was faster than leaving the
    // empty ones out.
    let mut j_next = slots.partners(s, 0);
    let mut at_next = places(s, n, j_next, own);
    for slot in 0..width {
        let (j, at) = (j_next, at_next);
        if slot + 1 < width {
            j_next = slots.partners(s, slot + 1);
            at_next = places(s, n, j_next, own);
        }
        let present = s.ne_bits(j, NO_PARTNER);
        if present == 0 {
            continue;
        }
        let xj = s.gather3_at(pos, at);
        let vj = s.gather3_at(vel, at);
        let rest = slots.rests(s, slot);
        if !ONE_MATERIAL {
            let jl = s.idx_array(s.replace_idx(j, NO_PARTNER, own));
            let pair =
                |l: usize| coef.pair[material[i0 + l] as usize][material[jl[l] as usize] as usize];
            let pc: [_; N] = std::array::from_fn(pair);
            k = s.load(&pc.map(|p| p.stiffness));
            c = s.load(&pc.map(|p| p.damping));
            thr = s.load(&pc.map(|p| p.strain_threshold));
        }
        let d = sub3(s, &xj, &xi);
        let len = s.sqrt(dot(s, &d, &d));
        // over_strained: len > rest * (1 + threshold).
        let mut cut = if cutting {
            s.bits(s.gt(len, s.mul(rest, s.add(one, thr))))
        } else {
            0
        };
        if melt.1 != 0 {
            cut |= s.melted(j, i0, melt);
        }
        cut &= present;
        if cut != 0 {
            cuts += slots.cut(slot, cut);
        }
        // Lanes that add a force: present, not cut, and `!(len <= min)`, which is what the
        // scalar rows' `if len <= MIN_LENGTH_M { continue }` keeps.
        let long_enough = s.not_le(len, min_len);
        let live_bits = present & !cut & s.bits(long_enough);
        if live_bits == 0 {
            continue;
        }
        let live = if live_bits == all_lanes(N) {
            long_enough
        } else {
            s.mask(live_bits)
        };
        // spring_term, lane by lane.
        let inv = s.div(one, len);
        let dv = sub3(s, &vj, &vi);
        let magnitude = s.add(
            s.mul(k, s.sub(len, rest)),
            s.mul(c, s.mul(dot(s, &dv, &d), inv)),
        );
        let scale = s.mul(magnitude, inv);
        for a in 0..3 {
            let added = s.add(f[a], s.mul(d[a], scale));
            // Select, not add-zero: keeps a lane's -0.0 exactly as the scalar rows would.
            f[a] = s.select(live, added, f[a]);
        }
    }
    // Straight into the force buffer: returning the array cost a copy through memmove.
    s.store3(&f, out);
    cuts
}

/// A chunk's spring forces (`fs`, beads from `i0`; `slots`/`rests` its groups' rows, `width`
/// slots a bead), as a [`Kernel`]: `N` lanes while `N` beads are left (reading the packed
/// table where `packed` gives the chunk's part of it), then the [`tail`]. Returns the slots
/// cut.
pub(super) struct Chunk<'a, S, P> {
    pub s: S,
    pub i0: usize,
    pub width: usize,
    pub slots: &'a mut [u32],
    pub rests: &'a [f32],
    pub inputs: &'a Inputs<'a>,
    pub fs: &'a mut [Vec3A],
    /// The chunk's part of [`super::packed_rows::PackedRows`]' `partner` and `rest`, and
    /// the packing's scale; `()` for none.
    pub packed: P,
}

/// A chunk's part of the packed table (see [`Chunk::packed`]).
pub(super) struct PackedChunk<'a> {
    pub partner: &'a mut [u8],
    pub rest: &'a [u16],
    pub origin: &'a [u8],
    /// The slots each of the chunk's blocks reads.
    pub reads: &'a [u8],
    pub scale: f32,
}

impl<const N: usize, S: Simd<N>, const ONE_MATERIAL: bool> Kernel
    for (Chunk<'_, S, ()>, Lanes<N, ONE_MATERIAL>)
{
    type Out = u32;
    #[inline(always)]
    fn run(self) -> u32 {
        let Chunk {
            s,
            i0,
            width,
            slots,
            rests,
            inputs,
            fs,
            packed: (),
        } = self.0;
        let g = G * width;
        let mut cuts = 0;
        let mut k = 0;
        while fs.len() - k >= N {
            let q = k / G;
            let mut rows = TableRows {
                rows: &mut slots[q * g..(q + N / G) * g],
                rests: &rests[q * g..(q + N / G) * g],
                width,
            };
            let out = &mut fs[k..k + N];
            cuts += springs::<N, S, _, ONE_MATERIAL>(s, i0 + k, &mut rows, inputs, out);
            k += N;
        }
        cuts + tail::<ONE_MATERIAL>(i0, k, width, slots, rests, inputs, fs)
    }
}

/// The lane count and the material case of a [`Chunk`] that reads the table.
pub(super) struct Lanes<const N: usize, const ONE_MATERIAL: bool>;

impl<S: Packed16> Kernel for Chunk<'_, S, PackedChunk<'_>> {
    type Out = u32;
    #[inline(always)]
    fn run(self) -> u32 {
        let Chunk {
            s,
            i0,
            width,
            slots,
            rests,
            inputs,
            fs,
            packed:
                PackedChunk {
                    partner,
                    rest,
                    origin,
                    reads,
                    scale,
                },
        } = self;
        let g = G * width;
        let mut cuts = 0;
        let mut k = 0;
        while fs.len() - k >= 16 {
            let (q, at) = (k / G, k * width);
            let mut block = PackedSlots {
                partner: &mut partner[at * PARTNER_BYTES..],
                rest: &rest[at..],
                origin: &origin[at..],
                reads: reads[k / 16] as usize,
                scale,
                rows: TableRows {
                    rows: &mut slots[q * g..(q + 16 / G) * g],
                    rests: &rests[q * g..(q + 16 / G) * g],
                    width,
                },
            };
            cuts += springs::<16, S, _, true>(s, i0 + k, &mut block, inputs, &mut fs[k..k + 16]);
            k += 16;
        }
        cuts + tail::<true>(i0, k, width, slots, rests, inputs, fs)
    }
}

/// The last beads of a chunk that fill no block: four lanes a full group, then the scalar
/// rows. Returns the slots cut.
#[inline(always)]
pub(super) fn tail<const ONE_MATERIAL: bool>(
    i0: usize,
    mut k: usize,
    width: usize,
    slots: &mut [u32],
    rests: &[f32],
    inputs: &Inputs,
    fs: &mut [Vec3A],
) -> u32 {
    let g = G * width;
    let four = super::lanes::four();
    let mut cuts = 0;
    while k < fs.len() {
        let q = k / G;
        let group = &mut slots[q * g..(q + 1) * g];
        let group_rest = &rests[q * g..(q + 1) * g];
        let beads = (fs.len() - k).min(G);
        if beads == G {
            let mut rows = TableRows {
                rows: group,
                rests: group_rest,
                width,
            };
            cuts += springs::<4, _, _, ONE_MATERIAL>(
                four,
                i0 + k,
                &mut rows,
                inputs,
                &mut fs[k..k + G],
            );
        } else {
            cuts += rows::<ONE_MATERIAL>(i0 + k, group, group_rest, inputs, &mut fs[k..k + beads]);
        }
        k += G;
    }
    cuts
}

/// The scalar rows of the beads `i0..i0 + fs.len()` of one group. Returns the slots cut.
#[inline(always)]
pub(super) fn rows<const ONE_MATERIAL: bool>(
    i0: usize,
    group: &mut [u32],
    group_rest: &[f32],
    inputs: &Inputs,
    fs: &mut [Vec3A],
) -> u32 {
    let mut cuts = 0;
    for (l, f) in fs.iter_mut().enumerate() {
        let (fl, cut) = gather_row::<ONE_MATERIAL>(i0 + l, group, group_rest, inputs);
        *f = fl;
        cuts += cut;
    }
    cuts
}
