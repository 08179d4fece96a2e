//! The spring-bead model and its CPU solver. Knows nothing of windows or pixels.
//!
//! `Simulation::step` runs, in order: strain cutting and melting (`cpu::springs`), the
//! integrator (which asks `cpu::CpuForces` for accelerations: histogram clear, splat and
//! gradient, then springs + pressure + gravity + drag per bead), the obstacles, and the
//! sphere's motion.

pub mod cpu;
pub mod grid;
pub mod integrators;
pub mod params;

use std::time::Instant;

use glam::Vec3A;
use rayon::prelude::*;
use serde::Serialize;

pub use integrators::{ForceField, Integrator, IntegratorKind, State};
pub use params::{Coefficients, FloorObstacle, MaterialParams, ParamError, Params, SphereObstacle};

use crate::body::{Body, NO_PARTNER, NeighborTable};

/// One running simulation on the CPU.
pub struct Simulation {
    pub params: Params,
    pub state: State,
    pub table: NeighborTable,
    pub material: Vec<u8>,
    /// Seconds simulated so far.
    pub time_s: f64,
    /// Steps taken so far.
    pub steps: u64,
    /// Springs cut so far (each spring counted once).
    pub springs_cut: u64,
    pub histogram: cpu::Histogram,
    integrator: Box<dyn Integrator>,
    initial: (State, NeighborTable, Params),
    /// Wall-clock milliseconds of the steps so far, per stage.
    pub times: cpu::StageTimes,
    /// Take the fused fast path where the integrator has one (the Euler methods). It gives
    /// bit-identical results to the plain stages; off, every stage runs on its own.
    pub fused: bool,
    fused_scratch: cpu::fused_step::FusedScratch,
    /// Every bead is material 0, so the springs need not look up their partner's material.
    one_material: bool,
}

impl Simulation {
    pub fn new(
        body: &Body,
        params: Params,
        integrator: IntegratorKind,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        let n = body.positions.len();
        let state = State {
            pos: body.positions.clone(),
            vel: vec![Vec3A::ZERO; n],
        };
        Ok(Self {
            params,
            initial: (state.clone(), body.table.clone(), params),
            state,
            table: body.table.clone(),
            material: body.material.clone(),
            time_s: 0.0,
            steps: 0,
            springs_cut: 0,
            histogram: cpu::Histogram::default(),
            integrator: integrator.create(n),
            times: cpu::StageTimes::default(),
            fused: true,
            fused_scratch: Default::default(),
            one_material: body.material.iter().all(|&m| m == 0),
        })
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
    pub fn set_params(&mut self, params: Params) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        self.integrator.invalidate();
        Ok(())
    }

    /// Back to the state, springs and parameters the simulation started with.
    pub fn reset(&mut self) {
        let (state, table, params) = self.initial.clone();
        self.state = state;
        self.table = table;
        self.params = params;
        self.time_s = 0.0;
        self.steps = 0;
        self.springs_cut = 0;
        self.times = cpu::StageTimes::default();
        self.integrator.invalidate();
    }

    /// Advances the simulation by one step of `params.dt_s`.
    pub fn step(&mut self) {
        let p = self.params;
        let coef = Coefficients::new(&p);
        if self.fused && cpu::fused_step::supports(self.integrator.kind()) {
            let cut_slots = cpu::fused_step::fused_euler_step(
                self.integrator.kind(),
                &mut self.state,
                &mut self.fused_scratch,
                &mut self.table,
                &self.material,
                self.one_material,
                &p,
                &coef,
                &mut self.histogram,
                self.steps,
                &mut self.times,
            );
            self.springs_cut += cut_slots / 2;
        } else {
            self.plain_step(&p, &coef);
        }
        if let Some(s) = &mut self.params.sphere {
            s.center_m += s.velocity_m_per_s * p.dt_s;
        }
        self.time_s += p.dt_s as f64;
        self.steps += 1;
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
        }
        let t1 = Instant::now();
        self.times.cut_ms += (t1 - t0).as_secs_f64() * 1e3;
        let before = self.times;
        let mut forces = cpu::CpuForces {
            histogram: &mut self.histogram,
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
        cpu::obstacles::obstacles(
            &mut self.state.pos,
            &mut self.state.vel,
            p.sphere.as_ref(),
            p.floor.as_ref(),
        );
        self.times.obstacles_ms += t2.elapsed().as_secs_f64() * 1e3;
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.step();
        }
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
        self.state
            .vel
            .par_iter()
            .zip(self.material.par_iter())
            .map(|(v, &m)| 0.5 * coef.mass[m as usize] as f64 * v.length_squared() as f64)
            .sum()
    }

    /// Elastic energy stored in the alive springs, J.
    pub fn spring_energy(&self) -> f64 {
        let coef = Coefficients::new(&self.params);
        let pos = &self.state.pos;
        (0..self.beads())
            .into_par_iter()
            .map(|i| {
                let mut e = 0.0f64;
                for slot in self.table.row(i) {
                    let j = self.table.partner[slot];
                    // Each spring is in two rows; count it from its lower end.
                    if j == NO_PARTNER || (j as usize) < i {
                        continue;
                    }
                    let c =
                        coef.pair[self.material[i] as usize][self.material[j as usize] as usize];
                    let stretch = (pos[j as usize] - pos[i]).length() - self.table.rest_m[slot];
                    e += 0.5 * c.stiffness as f64 * (stretch as f64).powi(2);
                }
                e
            })
            .sum()
    }

    /// Mass-weighted centre of the beads, m.
    pub fn centroid(&self) -> [f64; 3] {
        let coef = Coefficients::new(&self.params);
        let (sum, mass) = self
            .state
            .pos
            .par_iter()
            .zip(self.material.par_iter())
            .map(|(p, &m)| {
                let w = coef.mass[m as usize] as f64;
                (p.as_dvec3() * w, w)
            })
            .reduce(|| (glam::DVec3::ZERO, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        (sum / mass.max(f64::MIN_POSITIVE)).to_array()
    }

    /// Whether every position and velocity is a finite number.
    pub fn finite(&self) -> bool {
        self.state.pos.par_iter().all(|p| p.is_finite())
            && self.state.vel.par_iter().all(|v| v.is_finite())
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
}
