//! The neighbour table packed for the sixteen-lane spring kernel: 5 bytes a slot where the
//! table takes 8. A million beads' step reads the whole table once (160 MB at 20 slots a
//! bead), and that stream shares the cache and the memory bus with the partners' gathers.
//!
//! A slot keeps its partner in three bytes and its rest length as a half float over one
//! power of two, which holds the builder's rest lengths exactly
//! ([`NeighborTable::round_rest_lengths`]). A table that does not pack exactly (2^24 - 1
//! beads or more, or rest lengths made another way) is left unpacked, so the kernel that reads the
//! packing always does what the one reading the table does, bit for bit.
//!
//! Each bead's springs are packed to the front of its lane, in the table's order, and a block
//! reads only the slots where one of its sixteen beads still has a spring: a cut or melted
//! spring is skipped once the table is packed again ([`PackedRows::cut_and_worth_repacking`]). Its
//! force would have added nothing, and the springs that are left add theirs in the same
//! order, so the forces are the same bit for bit.

use half::f16;

use crate::model::{NO_PARTNER, NeighborTable};

/// Beads in a block: one per AVX-512 lane.
pub const LANES: usize = 16;
/// Bytes of a partner.
pub const PARTNER_BYTES: usize = 3;
/// Bytes of a slot's sixteen partners.
pub const SLOT_BYTES: usize = LANES * PARTNER_BYTES;
/// The partner of an empty (or cut) slot, and one more than the most beads that pack.
pub const EMPTY: u32 = (1 << (8 * PARTNER_BYTES)) - 1;
/// Bytes after the last slot: the kernel's 64-byte masked load of a slot's 48 bytes reads
/// nothing past them, but where those masked-off bytes are not mapped memory the CPU takes a
/// slow assist; this keeps them inside the allocation.
const TAIL_BYTES: usize = 64;

/// The neighbour table packed, chunk by chunk of beads and block by block of sixteen in a
/// chunk. A chunk's beads that fill no block are left to the table.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedRows {
    pub beads: usize,
    pub width: usize,
    /// Beads per chunk (a multiple of sixteen): every chunk takes the room of a full one.
    pub chunk: usize,
    /// A power of two: a rest length is its half float times this, exactly.
    pub scale: f32,
    /// Slot s of lane l of block b (counted from bead 0) at `((b * width + s) * 16 + l) * 3`:
    /// the partner in three bytes, low first, [`EMPTY`] for none; then [`TAIL_BYTES`].
    pub partner: Vec<u8>,
    /// The rest lengths over `scale` as half floats, at `(b * width + s) * 16 + l`.
    pub rest: Vec<u16>,
    /// The table slot each packed slot holds (at the same place as `rest`), for a cut to
    /// empty; [`NO_ORIGIN`] where it holds none.
    pub origin: Vec<u8>,
    /// The slots each block reads: after them, every lane's slots are empty.
    pub reads: Vec<u8>,
    /// Springs packed, and springs cut in the packing since.
    springs: usize,
    cut: usize,
}

/// The origin of a packed slot that holds no spring.
pub const NO_ORIGIN: u8 = u8::MAX;

/// `rest_m` as a half float times `scale`, if that is exact.
fn half_of(rest_m: f32, scale: f32) -> Option<u16> {
    let h = f16::from_f32(rest_m / scale);
    (h.to_f32() * scale == rest_m).then_some(h.to_bits())
}

impl PackedRows {
    /// Packs `table` for chunks of `chunk` beads (a multiple of sixteen and of the table's
    /// group). `None` where it has [`EMPTY`] beads or more, or where an alive slot's rest
    /// length is not exactly a half float times [`NeighborTable::rest_scale`].
    pub fn pack(table: &NeighborTable, chunk: usize) -> Option<Self> {
        assert!(
            chunk.is_multiple_of(LANES) && chunk.is_multiple_of(NeighborTable::GROUP),
            "chunks of whole blocks"
        );
        let (n, w) = (table.beads, table.width);
        if n >= EMPTY as usize || w >= NO_ORIGIN as usize {
            return None;
        }
        let scale = table.rest_scale();
        let blocks = n.div_ceil(chunk) * chunk / LANES;
        let slots = blocks * LANES * w;
        let mut partner = vec![0xFF; slots * PARTNER_BYTES + TAIL_BYTES];
        let mut rest = vec![0; slots];
        let mut origin = vec![NO_ORIGIN; slots];
        let mut reads = vec![0; blocks];
        let mut springs = 0;
        for i in 0..n / LANES * LANES {
            let (b, l) = (i / LANES, i % LANES);
            let mut packed = 0;
            for s in 0..w {
                let a = table.slot(i, s);
                let j = table.partner[a];
                if j != NO_PARTNER {
                    let at = (b * w + packed) * LANES + l;
                    let bytes = &mut partner[at * PARTNER_BYTES..(at + 1) * PARTNER_BYTES];
                    bytes.copy_from_slice(&j.to_le_bytes()[..PARTNER_BYTES]);
                    rest[at] = half_of(table.rest_m[a], scale)?;
                    origin[at] = s as u8;
                    packed += 1;
                }
            }
            reads[b] = reads[b].max(packed as u8);
            springs += packed;
        }
        Some(Self {
            beads: n,
            width: w,
            chunk,
            scale,
            partner,
            rest,
            origin,
            reads,
            springs,
            cut: 0,
        })
    }

    /// The slots the blocks read, and the slots they hold.
    pub fn reads_and_slots(&self) -> (usize, usize) {
        let read = self.reads.iter().map(|&r| r as usize).sum::<usize>();
        (read * LANES, self.reads.len() * self.width * LANES)
    }

    /// Counts `cuts` more springs cut in the packing; returns whether enough of the packed
    /// springs have been cut (an eighth) that packing the table again, which leaves their
    /// slots out, pays.
    pub fn cut_and_worth_repacking(&mut self, cuts: usize) -> bool {
        self.cut += cuts;
        self.cut * 8 > self.springs
    }

    /// Partner and rest length of table slot `s` (below the width) of bead `i` as packed
    /// (`None` for a bead left to the table); an empty slot is `(NO_PARTNER, 0.0)`.
    #[cfg(test)]
    pub fn get(&self, i: usize, s: usize) -> Option<(u32, f32)> {
        if i >= self.beads / LANES * LANES {
            return None;
        }
        let Some(at) = self.lane(i).find(|&at| self.origin[at] == s as u8) else {
            return Some((NO_PARTNER, 0.0));
        };
        let b = &self.partner[at * PARTNER_BYTES..(at + 1) * PARTNER_BYTES];
        let partner = match u32::from_le_bytes([b[0], b[1], b[2], 0]) {
            EMPTY => NO_PARTNER,
            j => j,
        };
        Some((partner, f16::from_bits(self.rest[at]).to_f32() * self.scale))
    }

    /// Where bead `i`'s packed slots are, in their order, as far as its block reads.
    #[cfg(test)]
    fn lane(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let (b, l) = (i / LANES, i % LANES);
        (0..self.reads[b] as usize).map(move |p| (b * self.width + p) * LANES + l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric table of `n` beads whose slots reach near and far, some left empty, its
    /// rest lengths rounded as the builder rounds them.
    fn table(n: usize, w: usize) -> NeighborTable {
        let mut t = NeighborTable::new(n, w);
        for i in 0..n {
            for j in [(i + 1) % n, (i * 7919 + 40_000) % n] {
                let free = |t: &NeighborTable, b: usize| {
                    (0..w)
                        .map(|s| t.slot(b, s))
                        .find(|&a| t.partner[a] == NO_PARTNER)
                };
                if let (Some(a), Some(b)) = (free(&t, i), free(&t, j))
                    && i != j
                    && !t.row(i).any(|a| t.partner[a] == j as u32)
                {
                    let r = 0.01 + 0.001 * ((i + j) % 13) as f32 / 3.0;
                    (t.partner[a], t.partner[b]) = (j as u32, i as u32);
                    (t.rest_m[a], t.rest_m[b]) = (r, r);
                }
            }
        }
        t.round_rest_lengths();
        t
    }

    #[test]
    fn a_packed_table_gives_the_tables_slots() {
        let (n, w) = (70_000 + 37, 5);
        let mut t = table(n, w);
        assert!(t.is_symmetric());
        // Cut some springs, so that springs follow empty slots in their rows.
        for i in (0..n).step_by(3) {
            let a = t.slot(i, i % 2);
            t.partner[a] = NO_PARTNER;
        }
        let p = PackedRows::pack(&t, 1024).expect("rounded rest lengths pack");
        let mut left = 0;
        for i in 0..n {
            for s in 0..w {
                let a = t.slot(i, s);
                match p.get(i, s) {
                    Some((j, r)) => {
                        assert_eq!(j, t.partner[a], "bead {i} slot {s}");
                        if j != NO_PARTNER {
                            assert_eq!(r, t.rest_m[a], "bead {i} slot {s}");
                        }
                    }
                    None => left += 1,
                }
            }
        }
        assert_eq!(
            left,
            (n % LANES) * w,
            "only the last, partial block is left out"
        );
        assert!(
            (0..n).any(|i| t.row(i).any(|a| t.partner[a] as usize > i + 65_536)),
            "some partners are more than 16 bits away"
        );
        // Each lane holds its row's springs at its front, in the row's order, and its
        // block reads them all and no slot after the fullest lane's.
        let mut springs = 0;
        for i in 0..n / LANES * LANES {
            let row: Vec<u8> = (0..w)
                .filter(|&s| t.partner[t.slot(i, s)] != NO_PARTNER)
                .map(|s| s as u8)
                .collect();
            let origins: Vec<u8> = p.lane(i).map(|at| p.origin[at]).collect();
            assert_eq!(origins[..row.len()], row[..], "bead {i}");
            assert!(origins[row.len()..].iter().all(|&o| o == NO_ORIGIN));
            springs += row.len();
        }
        assert_eq!(p.springs, springs);
        for (b, &reads) in p.reads[..n / LANES].iter().enumerate() {
            let most = (b * LANES..(b + 1) * LANES)
                .map(|i| t.row(i).filter(|&a| t.partner[a] != NO_PARTNER).count())
                .max();
            assert_eq!(Some(reads as usize), most, "block {b}");
        }
        assert!(
            p.reads[..n / LANES].iter().any(|&r| (r as usize) < w),
            "some blocks read fewer slots than the table's width"
        );
    }

    #[test]
    fn a_table_that_does_not_pack_exactly_is_left_unpacked() {
        let mut t = table(4096, 3);
        let a = t.slot(100, 0);
        t.rest_m[a] = 0.01 + 1e-6; // not a half float times the scale
        assert_eq!(PackedRows::pack(&t, 1024), None);
        t.rest_m[a] = 0.01; // 0.01 / 2^-7 = 1.28 is no half float either
        assert_eq!(PackedRows::pack(&t, 1024), None);
        t.round_rest_lengths();
        assert!(PackedRows::pack(&t, 1024).is_some());
        let mut cut = NeighborTable::new(100, 3);
        cut.rest_m[5] = 0.1; // a cut slot's rest length is not read
        let p = PackedRows::pack(&cut, 1024).expect("no springs pack");
        assert_eq!(p.get(17, 2), Some((NO_PARTNER, 0.0)));
        assert_eq!(p.get(96, 0), None);
    }
}
