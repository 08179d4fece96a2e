//! The neighbour table packed for the sixteen-lane spring kernel: 5 bytes a slot where the
//! table takes 8. A million beads' step reads the whole table once (160 MB at 20 slots a
//! bead), and that stream shares the cache and the memory bus with the partners' gathers.
//!
//! A slot keeps its partner in three bytes and its rest length as a half float over one
//! power of two, which holds the builder's rest lengths exactly
//! ([`NeighborTable::round_rest_lengths`]). A table that does not pack exactly (2^24 - 1
//! beads or more, or rest lengths made another way) is left unpacked, so the kernel that reads the
//! packing always does what the one reading the table does, bit for bit.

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
}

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
        if n >= EMPTY as usize {
            return None;
        }
        let scale = table.rest_scale();
        let slots = n.div_ceil(chunk) * chunk * w;
        let mut partner = vec![0xFF; slots * PARTNER_BYTES + TAIL_BYTES];
        let mut rest = vec![0; slots];
        for i in 0..n / LANES * LANES {
            for s in 0..w {
                let a = table.slot(i, s);
                let at = ((i / LANES) * w + s) * LANES + i % LANES;
                let j = table.partner[a];
                if j != NO_PARTNER {
                    let bytes = &mut partner[at * PARTNER_BYTES..(at + 1) * PARTNER_BYTES];
                    bytes.copy_from_slice(&j.to_le_bytes()[..PARTNER_BYTES]);
                    rest[at] = half_of(table.rest_m[a], scale)?;
                }
            }
        }
        Some(Self {
            beads: n,
            width: w,
            chunk,
            scale,
            partner,
            rest,
        })
    }

    /// Partner and rest length of slot `s` (below the width) of bead `i` (`None` for a bead
    /// left to the table); the rest length of a slot that never had a spring is 0.
    #[cfg(test)]
    pub fn get(&self, i: usize, s: usize) -> Option<(u32, f32)> {
        if i >= self.beads / LANES * LANES {
            return None;
        }
        let at = ((i / LANES) * self.width + s) * LANES + i % LANES;
        let b = &self.partner[at * PARTNER_BYTES..(at + 1) * PARTNER_BYTES];
        let partner = match u32::from_le_bytes([b[0], b[1], b[2], 0]) {
            EMPTY => NO_PARTNER,
            j => j,
        };
        Some((partner, f16::from_bits(self.rest[at]).to_f32() * self.scale))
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
        let t = table(n, w);
        assert!(t.is_symmetric());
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
