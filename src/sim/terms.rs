//! The force terms of the model, each a unit behind [`ForceTerm`], listed once in [`TERMS`].
//!
//! A term says whether a scene has it, what it makes before the bead pass (a grid, the
//! pairs' bins), its force on one bead, where the fused step does it, and its GPU stage and
//! passes. Every path reads this table:
//! - the plain CPU path ([`super::cpu::CpuForces`]) prepares the enabled terms in table
//!   order and sums their forces per bead in table order ([`force_sum`]);
//! - the fused step (`super::cpu::fused_step`) runs only where every enabled term has a
//!   place on it ([`Fused`]), and takes which chains to run from the table;
//! - the GPU solver dispatches the enabled terms' passes in table order
//!   ([`GpuPlan::before_forces`]), and refuses a scene with a term that has no GPU stage;
//! - measurements (the rheometer's plate, the force on the sphere) sum the same forces
//!   ([`measured`]), so a new term cannot be missed there.
//!
//! The table's order is the sum's order, which the fused step's lanes and the WGSL force
//! pass (`shaders/springs.wgsl`) keep, so the paths agree bit for bit. A term that
//! [`Join::Previous`] joins the term before it: the two are added together before their sum
//! joins the total (the viscosity joins the cell pressure's sample, as the lanes do).
//!
//! A new term: a file per backend (`cpu/NAME.rs`, `shaders/NAME.wgsl`), a unit struct here
//! implementing [`ForceTerm`], its row in [`TERMS`] and its [`TermId`].

use glam::Vec3A;

use super::cpu::liquid_pairs::{LiquidPairs, PairConstants};
use super::cpu::{CellFlow, Histogram, histogram_pressure, obstacles, springs};
use super::params::{Coefficients, Params};
use crate::model::{NeighborTable, State};

/// Each term's place in [`TERMS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TermId {
    Springs,
    PairPressure,
    CellPressure,
    Viscosity,
    Gravity,
    Drag,
    Obstacles,
}

impl TermId {
    /// The term's bit in a [`Terms`] set.
    pub const fn bit(self) -> u32 {
        1 << self as u32
    }
}

/// The model's terms, in the order their forces are summed.
pub static TERMS: [&dyn ForceTerm; 7] = [
    &SpringTerm,
    &PairPressureTerm,
    &CellPressureTerm,
    &ViscosityTerm,
    &GravityTerm,
    &DragTerm,
    &ObstacleTerm,
];

/// A set of terms (bit k: `TERMS[k]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Terms(pub u32);

impl Terms {
    /// The terms a scene with these parameters has.
    pub fn enabled(p: &Params) -> Self {
        Self(
            TERMS
                .iter()
                .filter(|t| t.enabled(p))
                .fold(0, |a, t| a | t.id().bit()),
        )
    }

    pub fn has(self, id: TermId) -> bool {
        self.0 & id.bit() != 0
    }

    /// The terms of this set, in table order.
    pub fn iter(self) -> impl Iterator<Item = &'static dyn ForceTerm> {
        TERMS.iter().copied().filter(move |t| self.has(t.id()))
    }

    /// Whether the fused step has a place for every term of the set.
    pub fn all_fused(self) -> bool {
        self.iter().all(|t| t.fused() != Fused::No)
    }
}

/// How a term's force joins the running sum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Join {
    /// Added to the total.
    Total,
    /// Added to the previous term's force first (the two are one sample).
    Previous,
}

/// Where the fused step does a term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fused {
    /// In the spring pass's lanes (which also cut).
    SpringPass,
    /// In the named chain beside the spring pass, its force read in the bead pass.
    Beside(&'static str),
    /// In the bead pass's lanes.
    BeadPass,
    /// Not on the fused step: a scene with it takes the plain path.
    No,
}

/// How many workgroups a GPU pass dispatches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Over {
    /// One thread per bead.
    Beads,
    /// One per histogram cell of the solver's capacity.
    Cells,
    /// One per bucket of the pairs' hash table.
    Buckets,
    /// One workgroup.
    One,
}

/// A term on the GPU: its WGSL file and the passes it dispatches before the force pass. The
/// solver builds a pipeline for every pass of every term from this (`sim/gpu/pipelines.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuPlan {
    /// `shaders/<stage>.wgsl`, its main stage (the term's per-bead force is in the force
    /// pass, `shaders/springs.wgsl`, in table order).
    pub stage: &'static str,
    /// The passes it dispatches before each force evaluation, in order.
    pub before_forces: &'static [GpuPass],
}

/// One compute pass of a term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuPass {
    /// The stage (WGSL file) and entry point.
    pub stage: &'static str,
    pub entry: &'static str,
    pub over: Over,
    /// Whether it has an `<entry>_estimated` twin that reads the estimated velocities, for
    /// the second force evaluation of velocity Verlet.
    pub estimated_twin: bool,
}

impl GpuPass {
    const fn new(stage: &'static str, entry: &'static str, over: Over) -> Self {
        Self {
            stage,
            entry,
            over,
            estimated_twin: false,
        }
    }
}

/// The plan of a term that is all in the force pass (`shaders/springs.wgsl`), with no pass
/// of its own.
const IN_FORCE_PASS: GpuPlan = GpuPlan {
    stage: "springs",
    before_forces: &[],
};

/// What a term reads to prepare and to compute a bead's force.
#[derive(Clone, Copy)]
pub struct Inputs<'a> {
    pub pos: &'a [Vec3A],
    pub vel: &'a [Vec3A],
    pub material: &'a [u8],
    pub table: &'a NeighborTable,
    pub params: &'a Params,
    pub coef: &'a Coefficients,
    /// Partners whose springs are left out (a rheometer plate's own beads: their forces
    /// cancel within the rigid plate). Only the springs honour it.
    pub leave_out: Option<&'a [bool]>,
}

/// The bead a term's force is asked for: its index, and where the cell terms' grid has it
/// (found once for all of them: [`crate::model::grid::GridSpec::locate`]'s cell and offsets; None outside it or
/// without a grid).
#[derive(Clone, Copy, Debug)]
pub struct Bead {
    pub i: usize,
    pub cell: Option<(usize, Vec3A)>,
}

/// The buffers the terms make before the bead pass, kept between steps so no step
/// allocates once warm.
#[derive(Clone, Debug, Default)]
pub struct TermBuffers {
    /// The cell pressure's histogram and gradient.
    pub histogram: Histogram,
    /// The viscosity's cell momentum and flow.
    pub flow: CellFlow,
    /// The pair pressure's bins, densities and forces.
    pub pairs: LiquidPairs,
    /// The terms whose buffers hold the last force evaluation's (none before the first).
    pub ready: Terms,
}

/// One force term of the model.
pub trait ForceTerm: Sync {
    /// Its row of the table: what it is and where each path does it (every field asked,
    /// so a new term cannot leave its fused place or its GPU stage out by default).
    fn row(&self) -> TermRow;
    /// Whether a scene with these parameters has it.
    fn enabled(&self, p: &Params) -> bool;
    /// Makes its buffers from the state (the plain path's; the fused step has its own
    /// chains, [`Fused`]).
    fn prepare(&self, _b: &mut TermBuffers, _x: &Inputs<'_>) {}
    /// Its force on bead `i`, N (None: none, which differs from zero only in the sign of
    /// a zero).
    fn force(&self, bead: Bead, x: &Inputs<'_>, b: &TermBuffers) -> Option<Vec3A>;
    /// Applied to the state after the integrator's update (the obstacles' projection).
    fn after_update(&self, _state: &mut State, _p: &Params) {}
    fn id(&self) -> TermId {
        self.row().id
    }
    fn name(&self) -> &'static str {
        self.row().name
    }
    fn internal(&self) -> bool {
        self.row().internal
    }
    fn joins(&self) -> Join {
        self.row().joins
    }
    fn fused(&self) -> Fused {
        self.row().fused
    }
    fn gpu(&self) -> Option<GpuPlan> {
        self.row().gpu
    }
}

/// A term's row of the table ([`ForceTerm::row`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TermRow {
    pub id: TermId,
    /// Its name in tables and errors.
    pub name: &'static str,
    /// Whether its forces are internal (they sum to zero over the body, as Newton's third
    /// law asks) rather than external (gravity, drag).
    pub internal: bool,
    /// Where its force joins the sum.
    pub joins: Join,
    /// Its place on the fused step.
    pub fused: Fused,
    /// Its GPU stage (None: none yet, so the GPU solver refuses a scene with it).
    pub gpu: Option<GpuPlan>,
}

/// Prepares the `terms`' buffers, in table order; marks them ready.
pub fn prepare(terms: Terms, b: &mut TermBuffers, x: &Inputs<'_>) {
    for t in terms.iter() {
        t.prepare(b, x);
    }
    b.ready = terms;
}

/// The sum of the forces of `terms` on bead `i`, in table order (see [`Join`]), added to
/// `start` where given.
#[inline(always)]
pub fn force_sum(
    terms: Terms,
    i: usize,
    x: &Inputs<'_>,
    b: &TermBuffers,
    start: Option<Vec3A>,
) -> Option<Vec3A> {
    let mut total = start;
    let mut open: Option<Vec3A> = None;
    let on_grid = terms.0 & (TermId::CellPressure.bit() | TermId::Viscosity.bit()) != 0;
    let bead = Bead {
        i,
        cell: if on_grid {
            b.histogram
                .grid
                .locate(x.pos[i])
                .map(|(base, _, f)| (base, f))
        } else {
            None
        },
    };
    for k in 0..TERMS.len() {
        if terms.0 & (1 << k) == 0 {
            continue;
        }
        let (Some(f), joins) = force_of(k, bead, x, b) else {
            continue;
        };
        match joins {
            Join::Previous => open = Some(open.map_or(f, |o| o + f)),
            Join::Total => {
                if let Some(o) = open.take() {
                    total = Some(total.map_or(o, |s| s + o));
                }
                open = Some(f);
            }
        }
    }
    match open {
        Some(o) => Some(total.map_or(o, |s| s + o)),
        None => total,
    }
}

/// `TERMS[k]`'s force on bead i and its join, called on the term's own type so the per-bead sum inlines (a
/// term missing here is a compile error: the match is over every [`TermId`]).
#[inline(always)]
fn force_of(k: usize, i: Bead, x: &Inputs<'_>, b: &TermBuffers) -> (Option<Vec3A>, Join) {
    const IDS: [TermId; 7] = [
        TermId::Springs,
        TermId::PairPressure,
        TermId::CellPressure,
        TermId::Viscosity,
        TermId::Gravity,
        TermId::Drag,
        TermId::Obstacles,
    ];
    match IDS[k] {
        TermId::Springs => (SpringTerm.force(i, x, b), SpringTerm.joins()),
        TermId::PairPressure => (PairPressureTerm.force(i, x, b), PairPressureTerm.joins()),
        TermId::CellPressure => (CellPressureTerm.force(i, x, b), CellPressureTerm.joins()),
        TermId::Viscosity => (ViscosityTerm.force(i, x, b), ViscosityTerm.joins()),
        TermId::Gravity => (GravityTerm.force(i, x, b), GravityTerm.joins()),
        TermId::Drag => (DragTerm.force(i, x, b), DragTerm.joins()),
        TermId::Obstacles => (ObstacleTerm.force(i, x, b), ObstacleTerm.joins()),
    }
}

/// The acceleration of bead `i` from `terms`, m/s²: their force sum (added to `start`
/// where given) over its mass.
#[inline(always)]
pub fn acceleration(
    terms: Terms,
    i: usize,
    x: &Inputs<'_>,
    b: &TermBuffers,
    start: Option<Vec3A>,
) -> Vec3A {
    let f = force_sum(terms, i, x, b, start).unwrap_or(Vec3A::ZERO);
    f * x.coef.inv_mass[x.material[i] as usize]
}

/// The acceleration of bead `i` from the terms of `terms` after the springs and the pairs,
/// given their force `springs_and_pairs` (the fused step's scalar tail: its spring pass and
/// pair chain made those).
#[inline(always)]
pub fn acceleration_after_pairs(
    terms: Terms,
    i: usize,
    x: &Inputs<'_>,
    b: &TermBuffers,
    springs_and_pairs: Vec3A,
) -> Vec3A {
    let rest = Terms(terms.0 & !(TermId::Springs.bit() | TermId::PairPressure.bit()));
    acceleration(rest, i, x, b, Some(springs_and_pairs))
}

/// The terms of `enabled` that `keep` accepts and whose buffers hold the last force
/// evaluation's (the springs need none): what a measurement of the step's forces at this
/// state sums ([`crate::sim::Simulation::forces_on`]).
pub fn measured(enabled: Terms, b: &TermBuffers, keep: impl Fn(&dyn ForceTerm) -> bool) -> Terms {
    let kept = TERMS
        .iter()
        .filter(|t| keep(**t))
        .fold(0, |a, t| a | t.id().bit());
    Terms(kept & enabled.0 & (b.ready.0 | TermId::Springs.bit()))
}

/// Hooke springs with a dashpot along each (stage `springs`).
pub struct SpringTerm;

impl ForceTerm for SpringTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::Springs,
            name: "springs",
            internal: true,
            joins: Join::Total,
            fused: Fused::SpringPass,
            gpu: Some(IN_FORCE_PASS),
        }
    }
    fn enabled(&self, _p: &Params) -> bool {
        true
    }
    #[inline(always)]
    fn force(&self, bead: Bead, x: &Inputs<'_>, _b: &TermBuffers) -> Option<Vec3A> {
        let i = bead.i;
        Some(match x.leave_out {
            None => springs::spring_force(i, x.pos, x.vel, x.material, x.table, x.coef),
            Some(out) => {
                springs::spring_force_where(x.table, i, x.pos, x.vel, x.material, x.coef, |j| {
                    !out[j]
                })
            }
        })
    }
}

/// The pair pressure's passes: the counting sort into the hash buckets, densities, forces.
const PAIR_PASSES: &[GpuPass] = &[
    GpuPass::new("liquid_pairs", "pair_clear", Over::Buckets),
    GpuPass::new("liquid_pairs", "pair_count", Over::Beads),
    GpuPass::new("liquid_pairs", "pair_scan", Over::One),
    GpuPass::new("liquid_pairs", "pair_scatter", Over::Beads),
    GpuPass::new("liquid_pairs", "pair_sort", Over::Buckets),
    GpuPass::new("liquid_pairs", "pair_density", Over::Beads),
    GpuPass::new("liquid_pairs", "pair_force", Over::Beads),
];

/// The liquid's pair pressure between beads closer than a cell (stage `liquid_pairs`).
pub struct PairPressureTerm;

impl ForceTerm for PairPressureTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::PairPressure,
            name: "pair pressure",
            internal: true,
            joins: Join::Total,
            fused: Fused::Beside("pairs"),
            gpu: Some(GpuPlan {
                stage: "liquid_pairs",
                before_forces: PAIR_PASSES,
            }),
        }
    }
    fn enabled(&self, p: &Params) -> bool {
        p.has_liquid_pairs()
    }
    fn prepare(&self, b: &mut TermBuffers, x: &Inputs<'_>) {
        let c = PairConstants::new(x.params);
        b.pairs.update(x.pos, x.material, &c);
    }
    #[inline(always)]
    fn force(&self, bead: Bead, _x: &Inputs<'_>, b: &TermBuffers) -> Option<Vec3A> {
        Some(b.pairs.forces_now().at(bead.i))
    }
}

/// The cell pressure's passes: the grid, the counts and their gradient.
const CELL_PASSES: &[GpuPass] = &[
    GpuPass::new("grid", "bounds_reset", Over::One),
    GpuPass::new("grid", "bounds_beads", Over::Beads),
    GpuPass::new("grid", "grid_finish", Over::One),
    GpuPass::new("histogram_clear", "histogram_clear", Over::Cells),
    GpuPass::new("histogram_splat", "histogram_splat", Over::Beads),
    GpuPass::new("histogram_gradient", "histogram_gradient", Over::Cells),
];

/// The paper's pressure, -k_p ∇ρ of the histogram, or the liquid's state equation
/// (stages `histogram_clear`, `histogram_splat`, `histogram_gradient`).
pub struct CellPressureTerm;

impl ForceTerm for CellPressureTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::CellPressure,
            name: "cell pressure",
            internal: true,
            joins: Join::Total,
            fused: Fused::Beside("histogram"),
            gpu: Some(GpuPlan {
                stage: "histogram_splat",
                before_forces: CELL_PASSES,
            }),
        }
    }
    fn enabled(&self, p: &Params) -> bool {
        p.pressure_n_m > 0.0
    }
    fn prepare(&self, b: &mut TermBuffers, x: &Inputs<'_>) {
        b.histogram.rest_density = x.params.rest_density;
        b.histogram.update(x.pos, x.params.cell_m);
    }
    #[inline(always)]
    fn force(&self, bead: Bead, x: &Inputs<'_>, b: &TermBuffers) -> Option<Vec3A> {
        // Zero outside the grid, as `histogram_pressure::pressure_force`.
        let h = &b.histogram;
        Some(bead.cell.map_or(Vec3A::ZERO, |(base, f)| {
            histogram_pressure::pressure_at(&h.grid, &h.gradient, x.params.pressure_n_m, base, f)
        }))
    }
}

/// The viscosity's passes: the momentum splat (of the estimated velocities in Verlet's
/// second evaluation) and the cells' flow.
const FLOW_PASSES: &[GpuPass] = &[
    GpuPass {
        estimated_twin: true,
        ..GpuPass::new("histogram_splat", "momentum_splat", Over::Beads)
    },
    GpuPass::new("histogram_gradient", "cell_flow", Over::Cells),
];

/// The liquid viscosity: a pull toward the cells' mean velocity, on the cell pressure's
/// grid (stages `momentum_splat`, `cell_flow`).
pub struct ViscosityTerm;

impl ForceTerm for ViscosityTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::Viscosity,
            name: "viscosity",
            internal: true,
            joins: Join::Previous,
            fused: Fused::Beside("histogram"),
            gpu: Some(GpuPlan {
                stage: "histogram_splat",
                before_forces: FLOW_PASSES,
            }),
        }
    }
    fn enabled(&self, p: &Params) -> bool {
        p.has_viscosity()
    }
    fn prepare(&self, b: &mut TermBuffers, x: &Inputs<'_>) {
        b.flow.update(
            &b.histogram.grid,
            x.pos,
            x.vel,
            x.material,
            &x.coef.viscosity_weight,
        );
    }
    #[inline(always)]
    fn force(&self, bead: Bead, x: &Inputs<'_>, b: &TermBuffers) -> Option<Vec3A> {
        let mu = x.coef.viscosity[x.material[bead.i] as usize];
        if mu == 0.0 {
            return None;
        }
        let (base, f) = bead.cell?;
        Some(histogram_pressure::viscous_at(
            &b.histogram.grid,
            &b.flow.flow,
            mu,
            base,
            f,
            x.vel[bead.i],
        ))
    }
}

/// Gravity, m g.
pub struct GravityTerm;

impl ForceTerm for GravityTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::Gravity,
            name: "gravity",
            internal: false,
            joins: Join::Total,
            fused: Fused::BeadPass,
            gpu: Some(IN_FORCE_PASS),
        }
    }
    fn enabled(&self, _p: &Params) -> bool {
        true
    }
    #[inline(always)]
    fn force(&self, bead: Bead, x: &Inputs<'_>, _b: &TermBuffers) -> Option<Vec3A> {
        Some(x.params.gravity_m_s2 * x.coef.mass[x.material[bead.i] as usize])
    }
}

/// Rouse's drag against the surroundings, -ζ v.
pub struct DragTerm;

impl ForceTerm for DragTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::Drag,
            name: "drag",
            internal: false,
            joins: Join::Total,
            fused: Fused::BeadPass,
            gpu: Some(IN_FORCE_PASS),
        }
    }
    fn enabled(&self, _p: &Params) -> bool {
        true
    }
    #[inline(always)]
    fn force(&self, bead: Bead, x: &Inputs<'_>, _b: &TermBuffers) -> Option<Vec3A> {
        // Added as a negation: f + (-d) is f - d to the bit.
        Some(-(x.vel[bead.i] * x.params.drag_n_s_per_m))
    }
}

/// The solid sphere and the floor: not a force, a projection after the update (stage
/// `obstacles`).
pub struct ObstacleTerm;

impl ForceTerm for ObstacleTerm {
    fn row(&self) -> TermRow {
        TermRow {
            id: TermId::Obstacles,
            name: "obstacles",
            internal: false,
            joins: Join::Total,
            fused: Fused::BeadPass,
            gpu: Some(GpuPlan {
                stage: "obstacles",
                before_forces: &[],
            }),
        }
    }
    fn enabled(&self, p: &Params) -> bool {
        p.sphere.is_some() || p.floor.is_some()
    }
    fn force(&self, _bead: Bead, _x: &Inputs<'_>, _b: &TermBuffers) -> Option<Vec3A> {
        None
    }
    fn after_update(&self, state: &mut State, p: &Params) {
        obstacles::obstacles(
            &mut state.pos,
            &mut state.vel,
            p.sphere.as_ref(),
            p.floor.as_ref(),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_term_sits_at_its_ids_place() {
        for (k, t) in TERMS.iter().enumerate() {
            assert_eq!(t.id() as usize, k, "{}", t.name());
        }
    }

    /// The viscosity joins the pressure's sample before the sum joins the total, as the
    /// fused lanes and the WGSL force pass add them: the table's sum equals the stage
    /// functions added in that order, bit for bit, and differs from a plain running sum
    /// somewhere on the body (else the grouping would not need saying).
    #[test]
    fn the_table_sums_in_its_order_with_the_viscosity_joined_to_the_pressure() {
        let mut scene = crate::scene::registry::scene("bunny").expect("bunny scene");
        scene.beads = 1500;
        let body = crate::body::build(&scene).expect("bunny body");
        let mut params = Params::from_scene(&scene, &body);
        params.materials[0].viscosity_n_s_per_m = 0.3;
        assert!(params.pressure_n_m > 0.0 && params.has_viscosity());
        let coef = Coefficients::new(&params);
        let n = body.positions.len();
        let vel: Vec<Vec3A> = (0..n)
            .map(|i| Vec3A::new((i % 7) as f32 - 3.0, (i % 5) as f32 - 2.0, 0.5) * 0.01)
            .collect();
        let x = Inputs {
            pos: &body.positions,
            vel: &vel,
            material: &body.material,
            table: &body.table,
            params: &params,
            coef: &coef,
            leave_out: None,
        };
        let on = Terms::enabled(&params);
        for id in [TermId::Springs, TermId::CellPressure, TermId::Viscosity] {
            assert!(on.has(id), "{id:?}");
        }
        assert!(!on.has(TermId::PairPressure));
        let mut b = TermBuffers::default();
        prepare(on, &mut b, &x);
        let mut regrouped = 0;
        for (i, &vi) in vel.iter().enumerate() {
            let table = force_sum(on, i, &x, &b, None).expect("a force");
            let spring = springs::spring_force(i, x.pos, x.vel, x.material, x.table, &coef);
            let h = &b.histogram;
            let (base, _, f) = h.grid.locate(x.pos[i]).expect("inside the grid");
            let p =
                histogram_pressure::pressure_at(&h.grid, &h.gradient, params.pressure_n_m, base, f);
            let mu = coef.viscosity[0];
            let v = histogram_pressure::viscous_at(&h.grid, &b.flow.flow, mu, base, f, vi);
            let g = params.gravity_m_s2 * coef.mass[0];
            let drag = vi * params.drag_n_s_per_m;
            let expected = spring + (p + v) + g - drag;
            let bits = |a: Vec3A| a.to_array().map(f32::to_bits);
            assert_eq!(bits(table), bits(expected), "bead {i}");
            regrouped += usize::from(bits(spring + p + v + g - drag) != bits(expected));
        }
        assert!(regrouped > 0, "no bead tells the groupings apart");
    }

    /// Every term the model has now runs on the fused step and on the GPU.
    #[test]
    fn every_term_has_a_place_on_the_fused_step_and_a_gpu_stage() {
        assert!(Terms(u32::MAX >> (32 - TERMS.len())).all_fused());
        for t in TERMS {
            assert!(t.gpu().is_some(), "{}", t.name());
        }
    }
}
