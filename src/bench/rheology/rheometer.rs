//! The virtual rheometer: a sample between two plates, the bottom plate's beads held still,
//! the top plate's beads moved as one rigid plate, and the force on the top plate read from
//! its beads' springs and pressure. Three tests: stress relaxation, creep and small-amplitude
//! oscillation.

use glam::Vec3A;

use crate::model::{NO_PARTNER, State};
use crate::sim::cpu::springs::{MIN_LENGTH_M, spring_term};
use crate::sim::{Coefficients, Simulation, cpu};

/// The strain past which the creep test stops: the sample no longer holds the plate.
pub const CREEP_STRAIN_LIMIT: f64 = 0.5;

/// A sample mounted between two plates.
pub struct Sample {
    pub sim: Simulation,
    /// Beads of the bottom plate (held at their rest positions).
    pub bottom: Vec<usize>,
    /// Beads of the top plate (moved together along `axis`).
    pub top: Vec<usize>,
    /// Unit direction the top plate moves in: across the gap for shear, along it for a
    /// tension test (the straight bundle).
    pub axis: Vec3A,
    /// Distance between the plates, m: strain = plate displacement / gap.
    pub gap_m: f64,
    /// The plates' area, m²: stress = force / area.
    pub area_m2: f64,
    /// Rest positions of every bead (the plates' beads are held at or moved from these).
    rest: Vec<Vec3A>,
    /// The state every test starts from.
    start: State,
    /// Whether a bead is one of the top plate's.
    in_top: Vec<bool>,
    /// The force on the top plate along `axis` at rest (a pre-stress, taken off every
    /// reading).
    rest_force_n: f64,
}

/// A time series of the test: times (s) and values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curve {
    pub t: Vec<f64>,
    pub v: Vec<f64>,
}

/// What the oscillation test measured at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Oscillation {
    /// Angular frequency actually run (a whole number of steps per period), rad/s.
    pub omega_rad_s: f64,
    /// Storage modulus G', Pa.
    pub storage_pa: f64,
    /// Loss modulus G'', Pa.
    pub loss_pa: f64,
}

impl Oscillation {
    pub fn tan_delta(&self) -> f64 {
        self.loss_pa / self.storage_pa
    }
}

impl Sample {
    /// Mounts a sample: the simulation (its time step already chosen) and its plates. The
    /// state it holds now is where every test starts; [`Sample::settle`] first lets the
    /// free beads relax with the plates held still.
    pub fn new(
        sim: Simulation,
        bottom: Vec<usize>,
        top: Vec<usize>,
        axis: Vec3A,
        gap_m: f64,
        area_m2: f64,
    ) -> Self {
        let mut in_top = vec![false; sim.beads()];
        for &i in &top {
            in_top[i] = true;
        }
        let mut s = Self {
            rest: sim.state.pos.clone(),
            start: sim.state.clone(),
            sim,
            bottom,
            top,
            axis: axis.normalize(),
            gap_m,
            area_m2,
            in_top,
            rest_force_n: 0.0,
        };
        s.rest_force_n = s.plate_force_n();
        s
    }

    /// Runs `seconds` with both plates held still and makes the result the start of every
    /// test (and its plate force the rest force taken off the readings).
    pub fn settle(&mut self, seconds: f64) {
        self.start = self.sim.state.clone();
        self.start_test();
        let steps = (seconds / self.dt()).ceil() as u64;
        for _ in 0..steps {
            self.step_to(0.0, 0.0);
        }
        self.rest = self.sim.state.pos.clone();
        for v in &mut self.sim.state.vel {
            *v = Vec3A::ZERO;
        }
        self.start = self.sim.state.clone();
        self.rest_force_n = self.plate_force_n();
    }

    /// Cuts every spring (a melted sample) and takes the rest force again.
    pub fn melt(&mut self) {
        self.sim.cut_all_springs();
        self.rest_force_n = self.plate_force_n();
    }

    /// The time step, s.
    pub fn dt(&self) -> f64 {
        self.sim.params.dt_s as f64
    }

    /// Back to the start state.
    fn start_test(&mut self) {
        self.sim.state.clone_from(&self.start);
        self.sim.time_s = 0.0;
    }

    /// Puts the plates where they are held: the bottom at rest, the top displaced by `u`
    /// metres along the axis and moving at `v` m/s.
    fn hold(&mut self, u: f64, v: f64) {
        let s = &mut self.sim.state;
        for &i in &self.bottom {
            s.pos[i] = self.rest[i];
            s.vel[i] = Vec3A::ZERO;
        }
        let (du, dv) = (self.axis * u as f32, self.axis * v as f32);
        for &i in &self.top {
            s.pos[i] = self.rest[i] + du;
            s.vel[i] = dv;
        }
    }

    /// One step of the simulation, then the plates put where they are held.
    fn step_to(&mut self, u: f64, v: f64) {
        self.sim.step();
        self.hold(u, v);
    }

    /// The force (N) on the top plate along the axis: the springs from its beads to beads
    /// outside it (its own springs cancel within the rigid plate), Hooke and dashpot, and
    /// the histogram pressure at its beads, read from the histogram of the last step.
    pub fn plate_force_n(&self) -> f64 {
        let sim = &self.sim;
        let (pos, vel) = (&sim.state.pos, &sim.state.vel);
        let p = sim.params;
        let coef = Coefficients::new(&p);
        let table = sim.table();
        let histogram = (p.pressure_n_m > 0.0 && sim.steps > 0).then_some(&sim.histogram);
        let mut f = glam::DVec3::ZERO;
        for &i in &self.top {
            let mi = sim.material[i] as usize;
            let mut fi = Vec3A::ZERO;
            for slot in table.row(i) {
                let j = table.partner[slot];
                if j == NO_PARTNER || self.in_top[j as usize] {
                    continue;
                }
                let j = j as usize;
                let d = pos[j] - pos[i];
                let len = d.length();
                if len <= MIN_LENGTH_M {
                    continue;
                }
                let c = coef.pair[mi][sim.material[j] as usize];
                fi += spring_term(d, len, vel[j] - vel[i], table.rest_m[slot], c);
            }
            if histogram.is_some() {
                // The pressure: the acceleration without springs, less gravity and drag.
                let a = cpu::acceleration_from_spring_force(
                    Vec3A::ZERO,
                    pos[i],
                    vel[i],
                    sim.material[i],
                    &p,
                    &coef,
                    histogram,
                );
                fi += (a - p.gravity_m_s2) * coef.mass[mi] + vel[i] * p.drag_n_s_per_m;
            }
            f += fi.as_dvec3();
        }
        f.dot(self.axis.as_dvec3())
    }

    /// The stress (Pa) the rheometer applies to hold the top plate: minus the sample's
    /// force on it, less the rest force, per area.
    pub fn stress_pa(&self) -> f64 {
        -(self.plate_force_n() - self.rest_force_n) / self.area_m2
    }

    /// Stress relaxation: the strain ramps linearly to `strain` over `ramp_s`, then is held
    /// for `hold_s`. Returns the relaxation modulus G(t) = stress / strain against the time
    /// since the ramp ended, every `every` steps.
    pub fn relaxation(&mut self, strain: f64, ramp_s: f64, hold_s: f64, every: u64) -> Curve {
        self.start_test();
        let dt = self.dt();
        let ramp_steps = (ramp_s / dt).ceil().max(1.0) as u64;
        let hold_steps = (hold_s / dt).ceil() as u64;
        let u_end = strain * self.gap_m;
        let speed = u_end / (ramp_steps as f64 * dt);
        let mut curve = Curve::default();
        for k in 1..=ramp_steps {
            self.step_to(u_end * k as f64 / ramp_steps as f64, speed);
        }
        self.hold(u_end, 0.0);
        curve.t.push(0.0);
        curve.v.push(self.stress_pa() / strain);
        for k in 1..=hold_steps {
            self.step_to(u_end, 0.0);
            if k % every.max(1) == 0 {
                curve.t.push(k as f64 * dt);
                curve.v.push(self.stress_pa() / strain);
            }
        }
        curve
    }

    /// Creep: a constant stress `stress_pa` on the top plate from t = 0, the plate a rigid
    /// body of its beads' mass moving along the axis under it and the sample's force
    /// (semi-implicit Euler at the simulation's step). Returns the compliance
    /// J(t) = strain / stress every `every` steps. It stops early once the strain passes
    /// [`CREEP_STRAIN_LIMIT`] (a sample that does not hold the plate, such as a melted one).
    pub fn creep(&mut self, stress_pa: f64, seconds: f64, every: u64) -> Curve {
        self.start_test();
        let dt = self.dt();
        let coef = Coefficients::new(&self.sim.params);
        let mass: f64 = self
            .top
            .iter()
            .map(|&i| coef.mass[self.sim.material[i] as usize] as f64)
            .sum();
        let applied = stress_pa * self.area_m2;
        let (mut u, mut v) = (0.0f64, 0.0f64);
        let steps = (seconds / dt).ceil() as u64;
        let mut curve = Curve::default();
        for k in 1..=steps {
            let force = applied + self.plate_force_n() - self.rest_force_n;
            v += force / mass * dt;
            u += v * dt;
            self.step_to(u, v);
            if k % every.max(1) == 0 {
                curve.t.push(k as f64 * dt);
                curve.v.push(u / self.gap_m / stress_pa);
            }
            if (u / self.gap_m).abs() > CREEP_STRAIN_LIMIT {
                break;
            }
        }
        curve
    }

    /// Small-amplitude oscillation: strain `strain` sin(omega t) for `settle` whole periods,
    /// then `measure` whole periods over which the stress is projected on sin and cos:
    /// G' = 2 / (strain N) Σ stress sin(omega t), G'' the same with cos, over the N steps
    /// of the measured periods. The period is rounded to a whole number of steps (and
    /// `omega` to it), so the discrete sin and cos are exactly orthogonal over it.
    pub fn oscillation(
        &mut self,
        strain: f64,
        omega: f64,
        settle: u32,
        measure: u32,
    ) -> Oscillation {
        self.start_test();
        let dt = self.dt();
        let per_period = ((std::f64::consts::TAU / (omega * dt)).round() as u64).max(8);
        let w = std::f64::consts::TAU / (per_period as f64 * dt);
        let amplitude = strain * self.gap_m;
        let (mut s_sin, mut s_cos) = (0.0f64, 0.0f64);
        let first = u64::from(settle) * per_period;
        let total = first + u64::from(measure.max(1)) * per_period;
        for k in 1..=total {
            let phase = w * k as f64 * dt;
            self.step_to(amplitude * phase.sin(), amplitude * w * phase.cos());
            if k > first {
                let s = self.stress_pa();
                s_sin += s * phase.sin();
                s_cos += s * phase.cos();
            }
        }
        let n = (total - first) as f64;
        Oscillation {
            omega_rad_s: w,
            storage_pa: 2.0 * s_sin / (strain * n),
            loss_pa: 2.0 * s_cos / (strain * n),
        }
    }
}

/// A body of given beads and springs (rest lengths: the springs' lengths there), for
/// samples made by hand: the analytic checks' straight bundle and Maxwell pair.
pub fn body_from_springs(
    positions: Vec<Vec3A>,
    material: Vec<u8>,
    springs: &[(usize, usize)],
) -> crate::body::Body {
    let n = positions.len();
    let mut degree = vec![0usize; n];
    for &(a, b) in springs {
        degree[a] += 1;
        degree[b] += 1;
    }
    let width = degree.iter().copied().max().unwrap_or(1).max(1);
    let mut table = crate::model::NeighborTable::new(n, width);
    let mut used = vec![0usize; n];
    for &(a, b) in springs {
        let rest = positions[a].distance(positions[b]);
        for (i, j) in [(a, b), (b, a)] {
            let slot = table.slot(i, used[i]);
            table.partner[slot] = j as u32;
            table.rest_m[slot] = rest;
            used[i] += 1;
        }
    }
    let spacing = springs
        .iter()
        .map(|&(a, b)| positions[a].distance(positions[b]))
        .fold(f32::INFINITY, f32::min);
    crate::body::Body {
        report: crate::body::BuildReport {
            beads: n,
            alpha_springs: 0,
            beta_springs: springs.len(),
            chains: 0,
            chain_jumps: 0,
            connections_mean: 2.0 * springs.len() as f64 / n.max(1) as f64,
            connections_min: degree.iter().copied().min().unwrap_or(0) as u32,
            connections_max: width as u32,
            bead_spacing_m: spacing,
            materials: Vec::new(),
            build_ms: 0.0,
            warnings: Vec::new(),
        },
        alpha_count: vec![0; n],
        original_id: (0..n as u32).collect(),
        materials: Vec::new(),
        spacing_m: if spacing.is_finite() { spacing } else { 1.0 },
        positions,
        material,
        table,
    }
}
