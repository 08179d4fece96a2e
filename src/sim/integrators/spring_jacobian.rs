//! The springs linearised about the current positions, for the methods that need more than
//! forces: implicit Euler's system matrix and the stability bound's power iteration.
//!
//! A spring of bead i to bead j with unit direction n, length l and rest length L0 has the
//! stiffness block k S with S = nnᵀ + t (I - nnᵀ), t = max(0, 1 - L0/l) (the transverse part
//! clamped at zero under compression, so -K stays positive semi-definite), and the dashpot
//! block c nnᵀ.

use glam::Vec3A;
use rayon::prelude::*;

use super::Network;
use crate::sim::cpu::CHUNK;
use crate::sim::cpu::springs::springs_of;
use crate::sim::params::PairCoef;

/// out[i] = f(i) for every bead, in parallel chunks.
pub(crate) fn per_bead(out: &mut [Vec3A], f: impl Fn(usize) -> Vec3A + Sync) {
    out.par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| {
            for (k, o) in chunk.iter_mut().enumerate() {
                *o = f(c * CHUNK + k);
            }
        });
}

/// Calls `f(j, n, t, pair)` for every alive spring of bead i whose length is not degenerate.
#[inline]
pub(crate) fn for_each_spring(
    net: Network<'_>,
    pos: &[Vec3A],
    i: usize,
    mut f: impl FnMut(usize, Vec3A, f32, PairCoef),
) {
    let t = net.table;
    let pair = &net.coef.pair[net.material[i] as usize];
    for s in springs_of(t, i, pos) {
        f(
            s.j,
            s.d / s.len,
            (1.0 - t.rest_m[s.slot] / s.len).max(0.0),
            pair[net.material[s.j] as usize],
        );
    }
}

/// out_i = Σ k S (q_j - q_i): the spring stiffness ∂f/∂x applied to q.
pub(crate) fn apply_stiffness(net: Network<'_>, pos: &[Vec3A], q: &[Vec3A], out: &mut [Vec3A]) {
    per_bead(out, |i| {
        let mut acc = Vec3A::ZERO;
        for_each_spring(net, pos, i, |j, n, tt, pc| {
            let dq = q[j] - q[i];
            let along = n * n.dot(dq);
            acc += (along + (dq - along) * tt) * pc.stiffness;
        });
        acc
    });
}

/// out_i = Σ c nnᵀ (q_j - q_i): the dashpots' ∂f/∂v applied to q.
pub(crate) fn apply_dashpots(net: Network<'_>, pos: &[Vec3A], q: &[Vec3A], out: &mut [Vec3A]) {
    per_bead(out, |i| {
        let mut acc = Vec3A::ZERO;
        for_each_spring(net, pos, i, |j, n, _, pc| {
            acc += n * (n.dot(q[j] - q[i]) * pc.damping);
        });
        acc
    });
}
