//! The paper's lookup table of spring partners, shared by the builder, every solver and the
//! GPU upload.

/// Marks an empty or cut slot of the neighbour table.
pub const NO_PARTNER: u32 = u32::MAX;

/// The paper's lookup table: a fixed number of spring slots per bead.
///
/// Beads come in groups of [`NeighborTable::GROUP`]; a group's slots are stored slot by
/// slot, the group's beads side by side, so the same slot of neighbouring beads is
/// contiguous (one SIMD load on the CPU, coalesced reads on the GPU). [`NeighborTable::slot`]
/// gives the index of slot `s` of bead `i` in `partner` and `rest_m`. Every spring appears
/// in both of its beads' rows; a cut or empty slot is [`NO_PARTNER`] in both.
#[derive(Debug, PartialEq)]
pub struct NeighborTable {
    pub width: usize,
    pub beads: usize,
    pub partner: Vec<u32>,
    pub rest_m: Vec<f32>,
}

impl Clone for NeighborTable {
    fn clone(&self) -> Self {
        Self {
            width: self.width,
            beads: self.beads,
            partner: self.partner.clone(),
            rest_m: self.rest_m.clone(),
        }
    }

    /// Into the buffers `self` already has (the derived one allocates new ones, and the
    /// blow-up guard's snapshot of a large body then faults its memory in page by page).
    fn clone_from(&mut self, source: &Self) {
        self.width = source.width;
        self.beads = source.beads;
        self.partner.clone_from(&source.partner);
        self.rest_m.clone_from(&source.rest_m);
    }
}

impl NeighborTable {
    /// Beads per interleaved group. Keep in sync with `shaders/springs.wgsl`.
    pub const GROUP: usize = 4;

    /// An empty table for `beads` beads of `width` slots (padded to whole groups).
    pub fn new(beads: usize, width: usize) -> Self {
        let slots = beads.div_ceil(Self::GROUP) * Self::GROUP * width;
        Self {
            width,
            beads,
            partner: vec![NO_PARTNER; slots],
            rest_m: vec![0.0; slots],
        }
    }

    /// Index of slot `s` of bead `i`.
    #[inline(always)]
    pub fn slot(&self, i: usize, s: usize) -> usize {
        slot_index(self.width, i, s)
    }

    pub fn beads(&self) -> usize {
        self.beads
    }

    /// The slot indices of bead `i`'s row.
    pub fn row(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.width).map(move |s| self.slot(i, s))
    }

    /// Springs alive (each counted once).
    pub fn alive(&self) -> usize {
        self.partner.iter().filter(|&&p| p != NO_PARTNER).count() / 2
    }

    /// The power of two that the rest lengths are held in half floats of: the one that puts
    /// the longest alive spring's rest length in [1, 2) (1 where no spring is alive, or the
    /// longest is not a normal float).
    pub fn rest_scale(&self) -> f32 {
        let max = (0..self.beads)
            .flat_map(|i| self.row(i))
            .filter(|&a| self.partner[a] != NO_PARTNER)
            .map(|a| self.rest_m[a])
            .fold(0.0f32, f32::max);
        if max >= f32::MIN_POSITIVE && max.is_finite() {
            f32::from_bits(max.to_bits() & 0x7f80_0000)
        } else {
            1.0
        }
    }

    /// Rounds every rest length to a half float times [`NeighborTable::rest_scale`]: eleven
    /// significant bits, a relative change of at most 2^-11 for lengths down to 2^-14 of the
    /// longest (shorter ones keep fewer bits), far below the randomness of the beads' own
    /// spacing. The packed table of the fast CPU path holds such rest lengths
    /// exactly (see `sim::cpu::packed_rows`); every backend reads the same rounded values.
    pub fn round_rest_lengths(&mut self) {
        loop {
            let scale = self.rest_scale();
            for r in &mut self.rest_m {
                *r = half::f16::from_f32(*r / scale).to_f32() * scale;
            }
            // The longest may have rounded up to the next power of two: round again in
            // that one (at most once more, as the rounding at one scale is idempotent).
            if self.rest_scale() == scale {
                break;
            }
        }
    }

    /// Whether every alive slot i→j has a matching alive slot j→i with the same rest length.
    pub fn is_symmetric(&self) -> bool {
        (0..self.beads).all(|i| {
            self.row(i).all(|a| {
                let j = self.partner[a];
                j == NO_PARTNER
                    || self
                        .row(j as usize)
                        .any(|b| self.partner[b] == i as u32 && self.rest_m[b] == self.rest_m[a])
            })
        })
    }
}

/// Index of slot `s` of bead `i` in a table of `width` slots per bead.
#[inline(always)]
pub fn slot_index(width: usize, i: usize, s: usize) -> usize {
    const G: usize = NeighborTable::GROUP;
    (i / G) * G * width + s * G + i % G
}
