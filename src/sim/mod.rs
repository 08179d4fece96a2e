//! The spring-bead model and its CPU solver. Knows nothing of windows or pixels.
//!
//! `Simulation::step` runs, in order: strain cutting and melting (`cpu::springs`), the
//! integrator (which asks `cpu::CpuForces` for accelerations: histogram clear, splat and
//! gradient, then springs + pressure + gravity + drag per bead), the obstacles, and the
//! sphere's motion.

pub(crate) mod blowup_guard;
pub mod cpu;
pub mod gpu;
pub(crate) mod integrators;
pub(crate) mod params;
pub mod stability;
pub mod terms;

use std::time::Instant;

use glam::Vec3A;
use rayon::prelude::*;
use serde::Serialize;

pub use crate::model::{
    FloorObstacle, IntegratorKind, MaterialParams, ParamError, Params, SphereObstacle, State,
};
pub use integrators::{ForceField, Integrator};
pub use params::Coefficients;

use crate::body::Body;
use crate::model::grid;
use crate::model::{NO_PARTNER, NeighborTable};

/// Σ f(i) for i in 0..n, summed in fixed chunks in parallel and the chunk sums added in
/// order, so the result does not depend on how the work was scheduled.
fn det_sum<T: Send + Sync + Copy + AddPair>(n: usize, zero: T, f: impl Fn(usize) -> T + Sync) -> T {
    let parts: Vec<T> = (0..n.div_ceil(cpu::CHUNK))
        .into_par_iter()
        .map(|c| {
            (c * cpu::CHUNK..((c + 1) * cpu::CHUNK).min(n)).fold(zero, |a, i| a.add_pair(f(i)))
        })
        .collect();
    parts.into_iter().fold(zero, AddPair::add_pair)
}

/// Addition for the sums of [`det_sum`] (numbers and tuples of them).
trait AddPair {
    fn add_pair(self, other: Self) -> Self;
}

impl AddPair for f64 {
    fn add_pair(self, other: Self) -> Self {
        self + other
    }
}

impl AddPair for (glam::DVec3, f64) {
    fn add_pair(self, other: Self) -> Self {
        (self.0 + other.0, self.1 + other.1)
    }
}

/// A sphere faster than this, m/s, is named as a likely cause when the blow-up guard gives
/// up (the viewer moves it at most 2 m/s).
const SPHERE_SPEED_OF_CONCERN: f32 = 10.0;

/// Why a simulation could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("{origin}: {message}")]
    Unstable { origin: String, message: String },
}

/// What the cached stability bound was estimated for.
#[derive(Clone, Copy, Debug, PartialEq)]
struct BoundKey {
    alive: usize,
    materials: [MaterialParams; crate::model::MAX_MATERIALS],
    drag_n_s_per_m: f32,
    /// The pressure's strength and rest density (its stiffness enters the bound).
    pressure: (f32, f32),
}

impl BoundKey {
    /// The same materials and drag, and the alive springs within 2 % of the estimate's.
    fn still_holds(&self, now: &BoundKey) -> bool {
        self.materials == now.materials
            && self.drag_n_s_per_m == now.drag_n_s_per_m
            && self.pressure == now.pressure
            && now.alive.abs_diff(self.alive) * 50 <= self.alive
    }
}

/// One running simulation on the CPU.
pub struct Simulation {
    pub params: Params,
    pub state: State,
    /// The springs; read through [`Simulation::table`] and changed through
    /// [`Simulation::table_mut`], so the fast path knows when its packed copy is stale.
    table: NeighborTable,
    /// Changes made to the table so far (cuts, edits, restores): the blow-up guard copies
    /// the table into its snapshot, or back, only where this count differs from the
    /// snapshot's. (A million beads' table is 160 MB; the bunny at rest cuts nothing.)
    table_changes: u64,
    pub material: Vec<u8>,
    /// Seconds simulated so far.
    pub time_s: f64,
    /// Steps taken so far.
    pub steps: u64,
    /// Springs cut so far (each spring counted once).
    pub springs_cut: u64,
    /// The force terms' buffers (the histogram, the cells' flow, the pairs), as the last
    /// force evaluation made them.
    pub terms: terms::TermBuffers,
    integrator: Box<dyn Integrator>,
    initial: (State, NeighborTable, Params),
    /// Wall-clock milliseconds of the steps so far, per stage.
    pub times: cpu::StageTimes,
    /// Take the fused fast path where the integrator has one (the Euler methods). It gives
    /// bit-identical results to the plain stages; off, every stage runs on its own.
    pub fused: bool,
    fused_scratch: cpu::fused_step::FusedScratch,
    /// The fused step's kernel (its spring pass's lanes and its bead pass's): the fastest
    /// this CPU runs on the body unless a test or benchmark picks another (one it cannot run
    /// gives way to the fastest it can).
    pub fused_kernel: cpu::fused_step::FusedKernel,
    /// Every bead is material 0, so the springs need not look up their partner's material.
    one_material: bool,
    /// Restores the last good state and halves dt when a step goes wrong.
    pub guard: blowup_guard::BlowupGuard,
    /// How the time step was chosen, when [`Simulation::choose_dt`] chose it.
    pub dt_choice: Option<stability::DtChoice>,
    /// The last stability bound and the alive springs it was estimated for.
    bound_cache: Option<(stability::StabilityBound, BoundKey)>,
}

impl Simulation {
    pub fn new(
        body: &Body,
        params: Params,
        integrator: IntegratorKind,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        let n = body.positions.len();
        let one_material = body.material.iter().all(|&m| m == 0);
        let state = State {
            pos: body.positions.clone(),
            vel: vec![Vec3A::ZERO; n],
        };
        Ok(Self {
            params,
            initial: (state.clone(), body.table.clone(), params),
            state,
            table: body.table.clone(),
            table_changes: 0,
            material: body.material.clone(),
            time_s: 0.0,
            steps: 0,
            springs_cut: 0,
            terms: terms::TermBuffers::default(),
            integrator: integrator.create(n),
            times: cpu::StageTimes::default(),
            fused: true,
            fused_scratch: Default::default(),
            fused_kernel: cpu::fused_step::FusedKernel::best(one_material),
            one_material,
            guard: blowup_guard::BlowupGuard::new(blowup_guard::energy_scale(
                &body.positions,
                body.material
                    .iter()
                    .map(|&m| params.materials[m as usize].mass_kg as f64)
                    .sum(),
                params.gravity_m_s2,
            )),
            dt_choice: None,
            bound_cache: None,
        })
    }

    /// Sets the time step as a scene asks: `dt_s` where it gives one, otherwise from the
    /// current stability bound ([`stability::auto_dt`], `safety` of the integrator's predicted
    /// critical step). `origin` names the scene in the error.
    pub fn choose_dt(
        &mut self,
        dt_s: Option<f32>,
        safety: f32,
        origin: &str,
    ) -> Result<(), SimError> {
        let integrator = self.integrator();
        let bound = self.current_bound();
        let choice = match dt_s {
            Some(dt) => stability::DtChoice {
                dt_s: dt,
                source: "scene",
                critical_dt_s: bound.critical_dt(integrator),
                omega_max_rad_s: bound.omega_max_rad_s,
            },
            None => stability::auto_dt(&bound, integrator, safety).map_err(|message| {
                SimError::Unstable {
                    origin: origin.to_owned(),
                    message,
                }
            })?,
        };
        self.params.dt_s = choice.dt_s;
        self.initial.2.dt_s = choice.dt_s;
        self.dt_choice = Some(choice);
        Ok(())
    }

    /// Substeps of the current time step that fill `frame_s` seconds of simulated time.
    pub fn substeps_per_frame(&self, frame_s: f32) -> u32 {
        ((frame_s / self.params.dt_s).ceil() as u32).max(1)
    }

    pub fn beads(&self) -> usize {
        self.state.pos.len()
    }

    pub fn integrator(&self) -> IntegratorKind {
        self.integrator.kind()
    }

    pub fn set_integrator(&mut self, kind: IntegratorKind) {
        if kind != self.integrator.kind() {
            self.integrator = kind.create(self.beads());
        }
    }

    /// Replaces the parameters (checked first).
    /// A change of parameters lets a simulation the blow-up guard stopped go on, and a new
    /// time step starts the guard's count of halvings again.
    pub fn set_params(&mut self, params: Params) -> Result<(), ParamError> {
        params.validate()?;
        if params != self.params {
            self.guard.halted = None;
        }
        if params.dt_s != self.params.dt_s {
            self.guard.halvings = 0;
        }
        self.params = params;
        self.integrator.invalidate();
        Ok(())
    }

    /// Why the blow-up guard stopped the simulation, once it has (see
    /// `blowup_guard::MIN_DT_S`); the state is the last good one.
    pub fn halted(&self) -> Option<&str> {
        self.guard.halted.as_deref()
    }

    /// Makes the current parameters the ones [`Simulation::reset`] goes back to.
    pub fn keep_params_on_reset(&mut self) {
        self.initial.2 = self.params;
    }

    /// Back to the state, springs and parameters the simulation started with.
    pub fn reset(&mut self) {
        let (state, table, params) = self.initial.clone();
        self.state = state;
        self.table = table;
        self.table_changed();
        self.params = params;
        self.time_s = 0.0;
        self.steps = 0;
        self.springs_cut = 0;
        self.times = cpu::StageTimes::default();
        self.guard.snapshot = None;
        self.guard.halvings = 0;
        self.guard.halted = None;
        self.integrator.invalidate();
    }

    /// The springs.
    pub fn table(&self) -> &NeighborTable {
        &self.table
    }

    /// The springs, to change (the fast path packs them again at its next step).
    pub fn table_mut(&mut self) -> &mut NeighborTable {
        self.table_changed();
        &mut self.table
    }

    /// The table was changed other than by the fast path's own cuts: count the change, and
    /// the fast path packs the table again.
    fn table_changed(&mut self) {
        self.table_changes += 1;
        self.fused_scratch.table_changed();
    }

    /// Whether every bead is of material 0.
    pub fn one_material(&self) -> bool {
        self.one_material
    }

    /// Whether the fused step holds the springs packed, as after a step that read them from
    /// the packed table (a change through [`Simulation::table_mut`] and the like clears it
    /// until the next step; see `cpu::packed_rows`): a sixteen-lane kernel that reads it
    /// ([`cpu::test_knobs::FusedKernel::reads_packed`]), and a table that packs exactly.
    pub fn fused_table_packed(&self) -> bool {
        self.fused_scratch.packed()
    }

    /// The slots the fused step's spring pass reads from the packed table, and the slots
    /// the packing holds, where it holds the springs packed: cut springs leave the slots it
    /// reads once it is packed again.
    pub fn fused_packed_reads(&self) -> Option<(usize, usize)> {
        self.fused_scratch.packed_reads()
    }

    /// Advances the simulation by one step of `params.dt_s` (none once the blow-up guard
    /// has stopped it: see [`Simulation::halted`]).
    pub fn step(&mut self) {
        if self.guard.halted.is_some() {
            return;
        }
        let p = self.params;
        let coef = Coefficients::new(&p);
        let mut measured = None;
        if self.fused && cpu::fused_step::supports(self.integrator.kind(), &p) {
            let (cut_slots, m) = cpu::fused_step::fused_euler_step(
                self.integrator.kind(),
                &mut self.state,
                &mut self.fused_scratch,
                &mut self.table,
                &self.material,
                self.one_material,
                self.fused_kernel,
                &p,
                &coef,
                &mut self.terms,
                self.steps,
                self.guard.enabled,
                &mut self.times,
            );
            self.springs_cut += cut_slots / 2;
            if cut_slots > 0 {
                // The fast path cut its packed copy too: it stays packed.
                self.table_changes += 1;
            }
            measured = m;
        } else {
            self.plain_step(&p, &coef);
        }
        if let Some(s) = &mut self.params.sphere {
            s.center_m += s.velocity_m_per_s * p.dt_s;
        }
        self.time_s += p.dt_s as f64;
        self.steps += 1;
        if self.guard.enabled {
            self.check_step(false, measured);
        }
    }

    /// The blow-up guard's check of a state that another backend made (the GPU's, copied
    /// back after a frame): restores the last good state and halves dt when it went wrong
    /// (returns true), else keeps it as the last good one.
    pub fn guard_check(&mut self) -> bool {
        let restores = self.guard.restores;
        self.check_step(true, None);
        self.guard.restores > restores
    }

    /// The blow-up guard's check after a step: restore and halve dt, or snapshot (every
    /// `guard.every` steps, or always with `snapshot_now`). `measured` is the state's
    /// measurement where the step already took it.
    fn check_step(&mut self, snapshot_now: bool, measured: Option<(f64, f32, bool)>) {
        let coef = Coefficients::new(&self.params);
        let material = &self.material;
        let (ke, vmax, finite) = match measured {
            Some(m) => m,
            None => self
                .guard
                .measure(&self.state, |i| coef.mass[material[i] as usize]),
        };
        let p = self.params;
        if self.guard.is_bad(ke, vmax, finite, p.dt_s, p.cell_m) {
            let next_dt = p.dt_s * 0.5;
            let give_up = self.guard.halvings >= blowup_guard::MAX_HALVINGS
                || next_dt < blowup_guard::MIN_DT_S
                || next_dt < self.guard_floor_dt_s();
            let why = give_up.then(|| self.halt_message(ke, vmax, finite));
            let restores = self.guard.restores + 1;
            let Some(mut snap) = self.guard.snapshot.take() else {
                // Nothing good to go back to: start over from the initial state.
                let halvings = self.guard.halvings;
                self.reset();
                self.guard.restores = restores;
                if let Some(why) = why {
                    self.guard.halted = Some(why);
                    return;
                }
                self.params.dt_s = next_dt;
                self.guard.halvings = halvings + 1;
                if restores <= blowup_guard::LOGGED_RESTORES {
                    log::warn!(
                        "blow-up guard: step went wrong before any snapshot; restarted with dt = {next_dt:e} s"
                    );
                }
                return;
            };
            self.state.clone_from(&snap.state);
            if self.table_changes != snap.table_changes {
                self.table.clone_from(&snap.table);
                // A change like any other (the count never goes back), and the snapshot
                // holds this table.
                self.table_changed();
                snap.table_changes = self.table_changes;
            }
            self.time_s = snap.time_s;
            self.steps = snap.steps;
            self.springs_cut = snap.springs_cut;
            self.params.sphere = snap.sphere;
            self.guard.restores = restores;
            self.integrator.invalidate();
            if let Some(why) = why {
                self.guard.halted = Some(why);
            } else {
                self.params.dt_s = next_dt;
                self.guard.halvings += 1;
                if restores <= blowup_guard::LOGGED_RESTORES {
                    log::warn!(
                        "blow-up guard: restored the state of step {} and halved dt to {:e} s{}",
                        snap.steps,
                        next_dt,
                        if restores == blowup_guard::LOGGED_RESTORES {
                            " (further restores are counted in guard_restores, not logged)"
                        } else {
                            ""
                        }
                    );
                }
            }
            self.guard.snapshot = Some(snap);
        } else if snapshot_now
            || self.steps % self.guard.every == 1
            || self.guard.snapshot.is_none()
        {
            // Snapshots reuse their buffers, so a warm simulation does not allocate here.
            let snap = self
                .guard
                .snapshot
                .get_or_insert_with(|| blowup_guard::Snapshot {
                    state: State::default(),
                    table: self.table.clone(),
                    table_changes: self.table_changes,
                    time_s: 0.0,
                    steps: 0,
                    springs_cut: 0,
                    sphere: None,
                    kinetic_energy: 0.0,
                });
            snap.state.clone_from(&self.state);
            if snap.table_changes != self.table_changes {
                snap.table.clone_from(&self.table);
                snap.table_changes = self.table_changes;
            }
            snap.time_s = self.time_s;
            snap.steps = self.steps;
            snap.springs_cut = self.springs_cut;
            snap.sphere = self.params.sphere;
            snap.kinetic_energy = ke;
        }
    }

    /// The smallest step the guard halves to on this scene, s: a
    /// [`blowup_guard::BELOW_CRITICAL`]-th of the springs' predicted critical step (a step that
    /// far under the bound cannot be what saves the run: a sphere too fast or a load too
    /// strong is, and each halving doubles a frame's cost); 0 where the integrator has no
    /// critical step.
    fn guard_floor_dt_s(&self) -> f32 {
        self.dt_choice
            .and_then(|c| c.critical_dt_s)
            .map_or(0.0, |c| (c / blowup_guard::BELOW_CRITICAL) as f32)
    }

    /// The blow-up guard's line when it gives up: what went wrong in the bad step (its
    /// kinetic energy, fastest bead and finiteness), at what time step, and the causes in
    /// sight: a fast sphere, springs or pressure too stiff for the smallest time step.
    fn halt_message(&self, ke: f64, vmax: f32, finite: bool) -> String {
        let p = &self.params;
        let what = if !finite {
            "positions or velocities stopped being finite numbers".to_string()
        } else if vmax * p.dt_s > p.cell_m {
            format!(
                "a bead moved {:.3e} m in one step at {vmax:.3e} m/s, more than a histogram cell ({:.3e} m)",
                vmax * p.dt_s,
                p.cell_m
            )
        } else {
            let reference = self
                .guard
                .snapshot
                .as_ref()
                .map_or(0.0, |s| s.kinetic_energy);
            format!(
                "the kinetic energy jumped to {ke:.3e} J (the last good state had {reference:.3e} J, the scene's energy scale is {:.3e} J)",
                self.guard.energy_scale_j
            )
        };
        let mut causes = Vec::new();
        if let Some(s) = p.sphere {
            let v = s.velocity_m_per_s.length();
            if v > SPHERE_SPEED_OF_CONCERN {
                causes.push(format!(
                    "the sphere moves at {v:.3e} m/s and the beads it pushes as fast (slow it under {SPHERE_SPEED_OF_CONCERN} m/s)"
                ));
            }
        }
        let coef = Coefficients::new(p);
        let used: Vec<usize> = (0..p.materials.len())
            .filter(|&m| self.material.iter().any(|&b| b as usize == m))
            .collect();
        let lightest = used
            .iter()
            .map(|&m| coef.mass[m])
            .fold(f32::INFINITY, f32::min);
        if finite {
            let bound = self.stability_bound(20);
            if let Some(critical) = bound.critical_dt(self.integrator())
                && critical < p.dt_s as f64
            {
                let (k, m) = used
                    .iter()
                    .map(|&m| (p.materials[m].stiffness_n_per_m, p.materials[m].mass_kg))
                    .fold((0.0f32, f32::INFINITY), |a, b| (a.0.max(b.0), a.1.min(b.1)));
                causes.push(format!(
                    "the springs are too stiff for their mass (stiffness up to {k:e} N/m, mass down to {m:e} kg: the stiffest mode, {:.3e} rad/s, needs dt under {critical:.3e} s)",
                    bound.omega_max_rad_s
                ));
            }
        }
        // The pressure acts like a spring of stiffness k_p / cell² between neighbouring
        // cells, and holds about k_p ρ of energy a bead (ρ its beads per cell): too stiff
        // for the time step, or enough energy to blow the body apart.
        let omega_p = (p.pressure_n_m / (lightest * p.cell_m * p.cell_m)).sqrt();
        let (lo, hi) = grid::bounds(&self.state.pos);
        let cells = ((hi - lo) / p.cell_m + 1.0)
            .max(Vec3A::ONE)
            .element_product() as f64;
        let beads = self.beads() as f64;
        let pressure_energy = beads * p.pressure_n_m as f64 * (beads / cells).max(1.0);
        if (omega_p.is_finite() && 2.0 / omega_p < p.dt_s)
            || pressure_energy > self.guard.energy_scale_j
        {
            causes.push(format!(
                "the pressure is too strong (pressure_n_m = {:e}: it holds about {pressure_energy:.3e} J against the scene's energy scale {:.3e} J, and its stiffness over the bead mass, {omega_p:.3e} rad/s, needs dt under {:.3e} s)",
                p.pressure_n_m,
                self.guard.energy_scale_j,
                2.0 / omega_p
            ));
        }
        let cause = if causes.is_empty() {
            "no parameter stands out; lower the loads or the time step".to_string()
        } else {
            causes.join("; ")
        };
        format!(
            "the blow-up guard gave up at step {} (t = {:.6} s): at dt = {:e} s, after {} halvings (the floor is {} halvings or {:e} s), {what}. Likely cause: {cause}. The state is the last good one",
            self.steps,
            self.time_s,
            p.dt_s,
            self.guard.halvings,
            blowup_guard::MAX_HALVINGS,
            blowup_guard::MIN_DT_S.max(self.guard_floor_dt_s()),
        )
    }

    /// One step as separate stages, each the twin of a GPU shader.
    fn plain_step(&mut self, p: &Params, coef: &Coefficients) {
        let t0 = Instant::now();
        let p = *p;
        let coef = *coef;
        let cut_slots = cpu::cut_springs(
            &self.state.pos,
            &self.material,
            &mut self.table,
            &coef,
            &p,
            self.steps,
        );
        if cut_slots > 0 {
            self.springs_cut += cut_slots / 2;
            self.integrator.invalidate();
            self.table_changed();
        }
        let t1 = Instant::now();
        self.times.cut_ms += (t1 - t0).as_secs_f64() * 1e3;
        let before = self.times;
        self.integrator.configure(&p);
        let mut forces = cpu::CpuForces {
            buffers: &mut self.terms,
            times: &mut self.times,
            table: &self.table,
            material: &self.material,
            params: &p,
            coef: &coef,
        };
        self.integrator.step(&mut self.state, &mut forces, p.dt_s);
        let t2 = Instant::now();
        let in_forces = (self.times.histogram_ms - before.histogram_ms)
            + (self.times.springs_ms - before.springs_ms);
        self.times.integrate_ms += (t2 - t1).as_secs_f64() * 1e3 - in_forces;
        for t in terms::Terms::enabled(&p).iter() {
            t.after_update(&mut self.state, &p);
        }
        self.times.obstacles_ms += t2.elapsed().as_secs_f64() * 1e3;
    }

    /// The density of the body as built, in beads per histogram cell, as a bead sees it:
    /// the histogram's cells weighted by their own beads (Σρ² / Σρ), so the body's surface
    /// counts as little as its share of beads. The rest density "body" of a liquid.
    pub fn body_density(&self) -> f32 {
        let mut h = cpu::Histogram::default();
        h.update(&self.initial.0.pos, self.params.cell_m);
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for &c in &h.counts {
            let rho = c as f64 / grid::SPLAT_ONE as f64;
            s1 += rho;
            s2 += rho * rho;
        }
        if s1 > 0.0 { (s2 / s1) as f32 } else { 0.0 }
    }

    /// Each material's mean kernel density ρ = Σ (1 - r/h)² as built, h the histogram's
    /// cell: the liquid pair pressure's rest density "body" (0 for a material of no beads).
    pub fn liquid_body_density(&self) -> [f32; params::MAX_MATERIALS] {
        let d =
            cpu::liquid_pairs::LiquidPairs::densities_at(&self.initial.0.pos, self.params.cell_m);
        let mut sum = [0.0f64; params::MAX_MATERIALS];
        let mut n = [0u32; params::MAX_MATERIALS];
        for (rho, &m) in d.iter().zip(&self.material) {
            sum[m as usize] += rho[0] as f64;
            n[m as usize] += 1;
        }
        std::array::from_fn(|m| {
            if n[m] > 0 {
                (sum[m] / n[m] as f64) as f32
            } else {
                0.0
            }
        })
    }

    /// The histogram grid the solver would use for beads at `pos`.
    pub fn histogram_grid_for(&self, pos: &[Vec3A]) -> grid::GridSpec {
        let (lo, hi) = grid::cell_bounds(pos, 1.0 / self.params.cell_m);
        grid::GridSpec::covering_cells(lo, hi, self.params.cell_m, grid::MAX_CELLS)
    }

    /// The stability bound of the springs as they are, estimated again once the alive springs
    /// have changed by more than 2 % since the last estimate or the materials or the drag
    /// changed (cutting softens the body and raises the bound; the automatic dt is not
    /// raised by it, the viewer shows it). The one cache of the bound: the viewer asks here.
    pub fn current_bound(&mut self) -> stability::StabilityBound {
        let key = BoundKey {
            alive: self.table.alive(),
            materials: self.params.materials,
            drag_n_s_per_m: self.params.drag_n_s_per_m,
            pressure: (self.params.pressure_n_m, self.params.rest_density),
        };
        match &self.bound_cache {
            Some((b, at)) if at.still_holds(&key) => *b,
            _ => {
                let b = self.stability_bound(stability::AUTO_DT_ITERATIONS);
                self.bound_cache = Some((b, key));
                b
            }
        }
    }

    /// The stiffest mode of the springs as they are now (power iteration, `iterations` steps).
    pub fn stability_bound(&self, iterations: u32) -> stability::StabilityBound {
        let coef = Coefficients::new(&self.params);
        let mass: Vec<f32> = self
            .material
            .iter()
            .map(|&m| coef.mass[m as usize])
            .collect();
        let net = integrators::Network {
            table: &self.table,
            material: &self.material,
            coef: &coef,
        };
        let springs = stability::StabilityBound::estimate(
            net,
            &self.state.pos,
            &mass,
            self.params.drag_n_s_per_m,
            iterations,
        );
        let lightest = mass.iter().copied().fold(f32::INFINITY, f32::min);
        let springs = if self.params.has_liquid_pairs() {
            let h = self.params.cell_m;
            let c = cpu::liquid_pairs::PairConstants::new(&self.params);
            let most = |v: [f32; params::MAX_MATERIALS]| v.iter().copied().fold(0.0, f32::max);
            springs.with_pairs(
                most(c.pressure),
                most(c.near),
                cpu::liquid_pairs::LiquidPairs::most_neighbours(&self.state.pos, h),
                h,
                lightest,
            )
        } else {
            springs
        };
        // A body without a spring mode keeps asking for its time step (see
        // `stability::auto_dt`): the pressure's waves are added to the springs' mode.
        if self.params.pressure_n_m <= 0.0 || springs.omega_max_rad_s == 0.0 {
            return springs;
        }
        let mut h = cpu::Histogram::default();
        h.update(&self.state.pos, self.params.cell_m);
        let densest = h.counts.iter().copied().max().unwrap_or(0) as f32 / grid::SPLAT_ONE as f32;
        let most_viscous = coef.viscosity.iter().copied().fold(0.0, f32::max);
        springs.with_pressure(
            self.params.pressure_n_m,
            densest,
            self.params.cell_m,
            lightest,
            most_viscous,
        )
    }

    /// The force on a bead now, N (the returned function of its index), of the scene's
    /// terms that `keep` accepts, as the step adds them (the springs at these positions,
    /// less those to partners `leave_out` marks; the grids as the last step made them, none
    /// before the first). Measurements read the model's forces here, so they see every term
    /// of [`terms::TERMS`].
    pub fn forces_on<'s>(
        &'s self,
        leave_out: Option<&'s [bool]>,
        keep: impl Fn(&dyn terms::ForceTerm) -> bool,
    ) -> impl Fn(usize) -> Vec3A + 's {
        let coef = Coefficients::new(&self.params);
        let on = terms::measured(terms::Terms::enabled(&self.params), &self.terms, keep);
        move |i| {
            let x = terms::Inputs {
                pos: &self.state.pos,
                vel: &self.state.vel,
                material: &self.material,
                table: &self.table,
                params: &self.params,
                coef: &coef,
                leave_out,
            };
            terms::force_sum(on, i, &x, &self.terms, None).unwrap_or(Vec3A::ZERO)
        }
    }

    /// Cuts every spring with an end within `reach` of `center` (both slots of each);
    /// returns the springs cut. The viewer's C key and the replays' `cut = "sphere"`.
    pub fn cut_springs_near(&mut self, center: Vec3A, reach: f32) -> u64 {
        let n = self.beads();
        let r2 = reach * reach;
        let near: Vec<bool> = self
            .state
            .pos
            .par_iter()
            .map(|p| p.distance_squared(center) <= r2)
            .collect();
        let mut cut = 0;
        for i in 0..n {
            for s in 0..self.table.width {
                let slot = self.table.slot(i, s);
                let j = self.table.partner[slot];
                if j != NO_PARTNER && (near[i] || near[j as usize]) {
                    self.table.partner[slot] = NO_PARTNER;
                    // Each spring is in two rows (the test is the same in both); count it
                    // from its lower end.
                    cut += u64::from((j as usize) > i);
                }
            }
        }
        self.springs_cut += cut;
        self.integrator.invalidate();
        self.table_changed();
        cut
    }

    /// Cuts every spring; returns the springs cut.
    pub fn cut_all_springs(&mut self) -> u64 {
        let alive = self.table.alive() as u64;
        self.table.partner.fill(NO_PARTNER);
        self.table_changed();
        self.springs_cut += alive;
        self.integrator.invalidate();
        alive
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: u64) {
        self.run_with(n, |_, _| {});
    }

    /// Runs `n` steps, calling `each(step, self)` after each. The loop runs on a thread of the
    /// parallel pool, so a small body's stages run there inline instead of waking the pool
    /// for every stage of every step.
    /// It stops early once the blow-up guard has stopped the simulation.
    pub fn run_with(&mut self, n: u64, mut each: impl FnMut(u64, &Simulation) + Send) {
        rayon::scope(|_| {
            for s in 1..=n {
                self.step();
                if self.guard.halted.is_some() {
                    break;
                }
                each(s, self);
            }
        });
    }

    /// Wall-clock milliseconds per step so far.
    pub fn ms_per_step(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.times.total_ms() / self.steps as f64
        }
    }

    /// Total kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        let coef = Coefficients::new(&self.params);
        let (vel, material) = (&self.state.vel, &self.material);
        det_sum(self.beads(), 0.0, |i| {
            0.5 * coef.mass[material[i] as usize] as f64 * vel[i].length_squared() as f64
        })
    }

    /// Elastic energy stored in the alive springs, J.
    pub fn spring_energy(&self) -> f64 {
        let coef = Coefficients::new(&self.params);
        let (pos, table, material) = (&self.state.pos, &self.table, &self.material);
        det_sum(self.beads(), 0.0, |i| {
            let mut e = 0.0f64;
            // Each spring is in two rows; count it from its lower end.
            for s in cpu::springs::alive_springs(table, i, pos).filter(|s| s.j > i) {
                let c = coef.pair[material[i] as usize][material[s.j] as usize];
                let stretch = s.len - table.rest_m[s.slot];
                e += 0.5 * c.stiffness as f64 * (stretch as f64).powi(2);
            }
            e
        })
    }

    /// Mass-weighted centre of the beads, m.
    pub fn centroid(&self) -> [f64; 3] {
        let coef = Coefficients::new(&self.params);
        let (pos, material) = (&self.state.pos, &self.material);
        let (sum, mass) = det_sum(self.beads(), (glam::DVec3::ZERO, 0.0), |i| {
            let w = coef.mass[material[i] as usize] as f64;
            (pos[i].as_dvec3() * w, w)
        });
        (sum / mass.max(f64::MIN_POSITIVE)).to_array()
    }

    /// Whether every position and velocity is a finite number.
    pub fn finite(&self) -> bool {
        self.state.pos.par_iter().all(|p| p.is_finite())
            && self.state.vel.par_iter().all(|v| v.is_finite())
    }

    /// The summary with the stability bound of the end state (see [`Simulation::current_bound`]).
    pub fn summary_with_bound(&mut self) -> Summary {
        let b = self.current_bound();
        let mut s = self.summary();
        s.omega_max_end = Some(b.omega_max_rad_s);
        s.dt_critical_end = b.critical_dt(self.integrator());
        s
    }

    /// The JSON summary `springbead sim` prints.
    pub fn summary(&self) -> Summary {
        Summary {
            steps: self.steps,
            sim_time_s: self.time_s,
            beads: self.beads(),
            springs_alive: self.table.alive(),
            springs_cut: self.springs_cut,
            kinetic_energy: self.kinetic_energy(),
            spring_energy: self.spring_energy(),
            centroid: self.centroid(),
            max_speed: self
                .state
                .vel
                .par_iter()
                .map(|v| v.length() as f64)
                .reduce(|| 0.0, f64::max),
            finite: self.finite(),
            ms_per_step: self.ms_per_step(),
            backend: "cpu".into(),
            integrator: self.integrator().name().into(),
            dt: self.params.dt_s as f64,
            dt_source: self.dt_choice.map_or("given", |c| c.source).into(),
            dt_critical: self.dt_choice.and_then(|c| c.critical_dt_s),
            omega_max: self.dt_choice.map(|c| c.omega_max_rad_s),
            guard_restores: self.guard.restores,
            halted: self.guard.halted.clone(),
            omega_max_end: None,
            dt_critical_end: None,
            adapter: None,
            partner_slots: self.table.width,
            materials: Vec::new(),
        }
    }
}

/// What happened in a run, as `springbead sim --json` prints it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    pub steps: u64,
    pub sim_time_s: f64,
    pub beads: usize,
    pub springs_alive: usize,
    pub springs_cut: u64,
    pub kinetic_energy: f64,
    pub spring_energy: f64,
    pub centroid: [f64; 3],
    pub max_speed: f64,
    pub finite: bool,
    pub ms_per_step: f64,
    pub backend: String,
    pub integrator: String,
    pub dt: f64,
    /// How dt was chosen: `scene`, `auto`, `command line`, `tolerance` or `given`.
    pub dt_source: String,
    /// The integrator's predicted critical time step, s (null: no bound or not estimated).
    pub dt_critical: Option<f64>,
    /// The stiffest spring mode, rad/s (null: not estimated).
    pub omega_max: Option<f64>,
    /// Times the blow-up guard restored a good state and halved dt.
    pub guard_restores: u32,
    /// Why the blow-up guard stopped the run at its last good state (absent: it did not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub halted: Option<String>,
    /// The stiffest mode and the integrator's critical step at the end of the run, estimated
    /// again when cutting changed the springs (null: not estimated).
    pub omega_max_end: Option<f64>,
    pub dt_critical_end: Option<f64>,
    /// The GPU adapter that simulated (absent on the CPU).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapter: Option<gpu::AdapterDesc>,
    /// K, the spring table's slots per bead: the width of `state.bin`'s partners (the
    /// largest connection count over the materials).
    pub partner_slots: usize,
    /// Each material, in the order of its index in `material.u8` (filled by the session,
    /// which knows the names; absent where empty).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<MaterialSummary>,
}

/// One material of a [`Summary`]: what a reader of the state needs for its energies.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MaterialSummary {
    pub name: String,
    /// Mass of one of its beads now (a replay's `set` may have changed it), kg.
    pub mass_kg: f64,
}
