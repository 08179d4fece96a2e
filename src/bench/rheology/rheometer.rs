//! The virtual rheometer: a sample between two plates, the bottom plate's beads held still,
//! the top plate's beads moved as one rigid plate, and the force on the top plate read from
//! its beads' springs and pressure. Three tests: stress relaxation, creep and small-amplitude
//! oscillation.

use glam::Vec3A;

use crate::model::{NO_PARTNER, State};
use crate::sim::{Coefficients, Simulation};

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
    /// The sample's effective density between the plates, kg/m³ ([`Sample::density_kg_m3`]).
    density_kg_m3: f64,
}

/// A time series of the test: times (s) and values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curve {
    pub t: Vec<f64>,
    pub v: Vec<f64>,
}

/// The bound on the gap's shear-wave number x = omega gap / c_s (c_s = sqrt(|G*| / rho))
/// past which an oscillation point is not measurable: the shear wavelength 2 pi / x gaps
/// is then under about six gaps, the sample's inertia a third or more of the plate's force
/// (x cot x = 0.64 at x = 1), and the corrected modulus rests on the continuum layer model
/// more than on the measurement.
pub const MAX_GAP_WAVE_NUMBER: f64 = 1.0;

/// What the oscillation test measured at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Oscillation {
    /// Angular frequency actually run (a whole number of steps per period), rad/s.
    pub omega_rad_s: f64,
    /// Storage modulus G', Pa: the plate's in-phase stress per strain corrected for the
    /// sample's inertia ([`gap_loading_correction`]); NaN where the correction failed.
    pub storage_pa: f64,
    /// Loss modulus G'', Pa, corrected as [`Oscillation::storage_pa`].
    pub loss_pa: f64,
    /// The in-phase stress per strain as the plate read it (the sample's inertia in it), Pa.
    pub raw_storage_pa: f64,
    /// The out-of-phase stress per strain as the plate read it, Pa.
    pub raw_loss_pa: f64,
    /// omega gap / c_s with c_s from the corrected modulus (NaN where it failed).
    pub gap_wave_number: f64,
    /// Whether the point measures the material: the correction converged, x is at most
    /// [`MAX_GAP_WAVE_NUMBER`] and the corrected G' and G'' are both positive. A point that
    /// is not is not a measured value.
    pub measurable: bool,
}

impl Oscillation {
    /// The point at `omega_rad_s` from the plate's raw moduli (Pa), corrected for a sample
    /// of density `density_kg_m3` in a gap of `gap_m`.
    pub fn from_raw(
        omega_rad_s: f64,
        raw_storage_pa: f64,
        raw_loss_pa: f64,
        density_kg_m3: f64,
        gap_m: f64,
    ) -> Self {
        let corrected = gap_loading_correction(
            omega_rad_s,
            raw_storage_pa,
            raw_loss_pa,
            density_kg_m3,
            gap_m,
        );
        let (storage_pa, loss_pa, x) = corrected.unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        Self {
            omega_rad_s,
            storage_pa,
            loss_pa,
            raw_storage_pa,
            raw_loss_pa,
            gap_wave_number: x,
            measurable: corrected.is_some()
                && x <= MAX_GAP_WAVE_NUMBER
                && storage_pa > 0.0
                && loss_pa > 0.0,
        }
    }

    /// tan delta = G'' / G' of the corrected moduli.
    pub fn tan_delta(&self) -> f64 {
        self.loss_pa / self.storage_pa
    }
}

/// A complex number, for the gap-loading correction only.
#[derive(Clone, Copy, Debug)]
struct C(f64, f64);

impl C {
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    /// The principal square root.
    fn sqrt(self) -> C {
        let r = self.abs();
        let re = (0.5 * (r + self.0)).max(0.0).sqrt();
        let im = (0.5 * (r - self.0)).max(0.0).sqrt();
        C(re, if self.1 < 0.0 { -im } else { im })
    }
    /// x cot x, by its series for small |x| (where the quotient loses digits).
    fn x_cot_x(self) -> C {
        if self.abs() < 1e-3 {
            let x2 = self.mul(self);
            return C(1.0 - x2.0 / 3.0, -x2.1 / 3.0);
        }
        // cot(a + ib) = (sin 2a - i sinh 2b) / (cosh 2b - cos 2a).
        let (a, b) = (2.0 * self.0, 2.0 * self.1);
        let d = b.cosh() - a.cos();
        self.mul(C(a.sin() / d, -b.sinh() / d))
    }
}

/// The gap-loading correction of an oscillation point: a layer of density rho between a
/// still bottom plate and a top plate driven at u0 e^(i omega t) carries a shear wave,
/// u(y) = u0 sin(k y) / sin(k h), k = omega sqrt(rho / G*), so the top plate reads the
/// apparent modulus G_app = G* x cot x, x = k h (the standard correction of rheometry,
/// to first order G' = G'_app + rho omega² h² / 3: the inertia of the sample's moving
/// mass). Solves that for G* (fixed point from the first-order value, at most 200
/// iterations). Returns the corrected (G', G'', |x|), or `None` where it does not converge
/// or the inputs are not finite and positive where they must be.
pub fn gap_loading_correction(
    omega_rad_s: f64,
    raw_storage_pa: f64,
    raw_loss_pa: f64,
    density_kg_m3: f64,
    gap_m: f64,
) -> Option<(f64, f64, f64)> {
    let finite = [
        omega_rad_s,
        raw_storage_pa,
        raw_loss_pa,
        density_kg_m3,
        gap_m,
    ]
    .iter()
    .all(|v| v.is_finite());
    if !finite || omega_rad_s <= 0.0 || density_kg_m3 < 0.0 || gap_m <= 0.0 {
        return None;
    }
    if density_kg_m3 == 0.0 {
        // No mass between the plates: nothing to correct.
        return Some((raw_storage_pa, raw_loss_pa, 0.0));
    }
    let app = C(raw_storage_pa, raw_loss_pa);
    let inertia = density_kg_m3 * (omega_rad_s * gap_m).powi(2);
    let x_of = |g: C| C(inertia, 0.0).div(g).sqrt();
    let mut g = C(raw_storage_pa + inertia / 3.0, raw_loss_pa);
    for _ in 0..200 {
        if g.abs().is_nan() || g.abs() <= 0.0 {
            return None;
        }
        let phi = x_of(g).x_cot_x();
        let next = app.div(phi);
        if !(next.0.is_finite() && next.1.is_finite()) {
            return None;
        }
        // Half steps: the plain iteration's factor is about inertia / (3 G), a half step
        // keeps it converging a little past x = sqrt 3.
        let step = C(0.5 * (next.0 + g.0), 0.5 * (next.1 + g.1));
        let change = C(step.0 - g.0, step.1 - g.1).abs();
        g = step;
        if change <= 1e-12 * g.abs() {
            let residual = C(
                app.0 - g.mul(x_of(g).x_cot_x()).0,
                app.1 - g.mul(x_of(g).x_cot_x()).1,
            );
            return (residual.abs() <= 1e-8 * app.abs().max(g.abs()))
                .then(|| (g.0, g.1, x_of(g).abs()));
        }
    }
    None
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
            density_kg_m3: 0.0,
        };
        s.rest_force_n = s.plate_force_n();
        s.density_kg_m3 = s.gap_density_kg_m3();
        s
    }

    /// The free beads' effective mass on the top plate, kg: Σ m (y / gap)² over the beads
    /// of neither plate, y a bead's height above the bottom plate (the mean of its beads)
    /// towards the top one, within 0 to the gap. The inertia the top plate feels of a
    /// sample sheared uniformly (affine) at omega is this mass times omega² times the
    /// displacement (a continuum of density rho gives rho × area × gap / 3).
    pub fn effective_mass_kg(&self) -> f64 {
        let coef = Coefficients::new(&self.sim.params);
        let mean = |v: &[usize]| {
            v.iter()
                .map(|&i| self.rest[i].as_dvec3())
                .sum::<glam::DVec3>()
                / v.len().max(1) as f64
        };
        let (b, t) = (mean(&self.bottom), mean(&self.top));
        let across = t - b;
        let h2 = across.length_squared();
        if h2.is_nan() || h2 <= 0.0 {
            return 0.0;
        }
        let mut in_bottom = vec![false; self.sim.beads()];
        for &i in &self.bottom {
            in_bottom[i] = true;
        }
        (0..self.sim.beads())
            .filter(|&i| !self.in_top[i] && !in_bottom[i])
            .map(|i| {
                let y = ((self.rest[i].as_dvec3() - b).dot(across) / h2).clamp(0.0, 1.0);
                coef.mass[self.sim.material[i] as usize] as f64 * y * y
            })
            .sum()
    }

    /// The density a continuum of the same effective mass would have, kg/m³: 3 ×
    /// [`Sample::effective_mass_kg`] / (area × gap), so that the gap-loading correction's
    /// first order is the sample's own inertia (0 for a gap or area that is not positive;
    /// 0 for a sample with no free beads, such as a bundle of springs from plate to plate).
    fn gap_density_kg_m3(&self) -> f64 {
        let volume = self.area_m2 * self.gap_m;
        if volume > 0.0 {
            3.0 * self.effective_mass_kg() / volume
        } else {
            0.0
        }
    }

    /// The sample's effective density between the plates, kg/m³ (3 ×
    /// [`Sample::effective_mass_kg`] / (area × gap)): what the gap-loading correction of
    /// the oscillation and the shear-wave transit take.
    pub fn density_kg_m3(&self) -> f64 {
        self.density_kg_m3
    }

    /// The top plate's mass, kg (its beads').
    pub fn plate_mass_kg(&self) -> f64 {
        let coef = Coefficients::new(&self.sim.params);
        self.top
            .iter()
            .map(|&i| coef.mass[self.sim.material[i] as usize] as f64)
            .sum()
    }

    /// The period of the creep test's slowest mode, s: the free top plate (its mass and
    /// the sample's effective mass) on the sample's shear stiffness G × area / gap, for a
    /// shear modulus `modulus_pa` (infinite for one that is not positive).
    pub fn creep_period_s(&self, modulus_pa: f64) -> f64 {
        let k = modulus_pa * self.area_m2 / self.gap_m;
        if k > 0.0 {
            std::f64::consts::TAU * ((self.plate_mass_kg() + self.effective_mass_kg()) / k).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// The time a shear wave of a material of shear modulus `modulus_pa` takes across the
    /// gap, s: gap / sqrt(G / rho) (infinite for a modulus that is not positive).
    pub fn shear_wave_transit_s(&self, modulus_pa: f64) -> f64 {
        if modulus_pa > 0.0 && self.density_kg_m3 > 0.0 {
            self.gap_m / (modulus_pa / self.density_kg_m3).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// Runs `seconds` with both plates held still and makes the result the start of every
    /// test, and the plate force's mean over the second half of those steps the rest force
    /// taken off the readings (one reading of it would carry the force's jitter, the
    /// histogram pressure's as beads cross its cells, into every reading of a test as an
    /// offset: at 4 connections as large as the modulus).
    pub fn settle(&mut self, seconds: f64) {
        self.start = self.sim.state.clone();
        self.start_test();
        let steps = (seconds / self.dt()).ceil() as u64;
        let (mut sum, mut count) = (0.0f64, 0u64);
        for k in 1..=steps {
            self.step_to(0.0, 0.0);
            if 2 * k > steps {
                sum += self.plate_force_n();
                count += 1;
            }
        }
        self.rest = self.sim.state.pos.clone();
        for v in &mut self.sim.state.vel {
            *v = Vec3A::ZERO;
        }
        self.start = self.sim.state.clone();
        self.rest_force_n = if count > 0 {
            sum / count as f64
        } else {
            self.plate_force_n()
        };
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

    /// The force (N) on the top plate along the axis: the model's internal forces on its
    /// beads (every internal term of the term table: the springs to beads outside it, as
    /// its own springs cancel within the rigid plate, the pressure and the liquid's terms,
    /// from the grids of the last step).
    pub fn plate_force_n(&self) -> f64 {
        let force = self.sim.forces_on(Some(&self.in_top), |t| t.internal());
        let f: glam::DVec3 = self.top.iter().map(|&i| force(i).as_dvec3()).sum();
        f.dot(self.axis.as_dvec3())
    }

    /// The stress (Pa) the rheometer applies to hold the top plate: minus the sample's
    /// force on it, less the rest force, per area.
    pub fn stress_pa(&self) -> f64 {
        -(self.plate_force_n() - self.rest_force_n) / self.area_m2
    }

    /// Stress relaxation: the strain ramps to `strain` over `ramp_s` (a raised cosine,
    /// [`smooth_ramp`]: its rate starts and ends at zero, so a ramp over a few shear-wave
    /// transits leaves the sample's modes nearly unrung), then is held for `hold_s`.
    /// Returns the relaxation modulus G(t) = stress / strain against the time since the
    /// ramp ended, every `every` steps.
    pub fn relaxation(&mut self, strain: f64, ramp_s: f64, hold_s: f64, every: u64) -> Curve {
        self.start_test();
        let dt = self.dt();
        let ramp_steps = (ramp_s / dt).ceil().max(1.0) as u64;
        let hold_steps = (hold_s / dt).ceil() as u64;
        let u_end = strain * self.gap_m;
        let mut curve = Curve::default();
        for k in 1..=ramp_steps {
            let (f, rate) = smooth_ramp(k, ramp_steps, dt);
            self.step_to(u_end * f, u_end * rate);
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

    /// Creep with the stress applied at once: [`Sample::creep_ramped`] with no ramp.
    pub fn creep(&mut self, stress_pa: f64, seconds: f64, every: u64) -> Curve {
        self.creep_ramped(stress_pa, 0.0, seconds, every)
    }

    /// Creep: a stress on the top plate that ramps to `stress_pa` over `ramp_s` (a raised
    /// cosine, [`smooth_ramp`]; none for 0) and is then held for `seconds`, the plate a
    /// rigid body of its beads' mass moving along the axis under it and the sample's force
    /// (semi-implicit Euler at the simulation's step). Returns the compliance
    /// J(t) = strain / stress against the time since the ramp ended, every `every` steps.
    /// It stops early once the strain passes [`CREEP_STRAIN_LIMIT`] (a sample that does not
    /// hold the plate, such as a melted one).
    pub fn creep_ramped(&mut self, stress_pa: f64, ramp_s: f64, seconds: f64, every: u64) -> Curve {
        self.start_test();
        let dt = self.dt();
        let mass = self.plate_mass_kg();
        let applied = stress_pa * self.area_m2;
        let (mut u, mut v) = (0.0f64, 0.0f64);
        let ramp_steps = if ramp_s > 0.0 {
            (ramp_s / dt).ceil() as u64
        } else {
            0
        };
        let steps = ramp_steps + (seconds / dt).ceil() as u64;
        let mut curve = Curve::default();
        for k in 1..=steps {
            let share = if k <= ramp_steps {
                smooth_ramp(k, ramp_steps, dt).0
            } else {
                1.0
            };
            let force = share * applied + self.plate_force_n() - self.rest_force_n;
            v += force / mass * dt;
            u += v * dt;
            self.step_to(u, v);
            if k > ramp_steps && (k - ramp_steps) % every.max(1) == 0 {
                curve.t.push((k - ramp_steps) as f64 * dt);
                curve.v.push(u / self.gap_m / stress_pa);
            }
            if (u / self.gap_m).abs() > CREEP_STRAIN_LIMIT {
                break;
            }
        }
        curve
    }

    /// Small-amplitude oscillation: strain `strain` sin(omega t) for `settle` whole periods
    /// (its amplitude raised from zero over the first half of them, at least one period, by
    /// [`smooth_ramp`], so the start rings the sample little), then `measure` whole periods
    /// over which the stress is projected on sin and cos: G'_app = 2 / (strain N)
    /// Σ stress sin(omega t), G''_app the same with cos, over the N steps of the measured
    /// periods, then corrected for the sample's inertia ([`Oscillation::from_raw`]). The
    /// period is rounded to a whole number of steps (and `omega` to it), so the discrete
    /// sin and cos are exactly orthogonal over it.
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
        let ramp = (u64::from(settle) / 2).max(1).min(u64::from(settle)) * per_period;
        let total = first + u64::from(measure.max(1)) * per_period;
        for k in 1..=total {
            let phase = w * k as f64 * dt;
            let (e, de) = if k < ramp {
                smooth_ramp(k, ramp, dt)
            } else {
                (1.0, 0.0)
            };
            self.step_to(
                amplitude * e * phase.sin(),
                amplitude * (e * w * phase.cos() + de * phase.sin()),
            );
            if k > first {
                let s = self.stress_pa();
                s_sin += s * phase.sin();
                s_cos += s * phase.cos();
            }
        }
        let n = (total - first) as f64;
        Oscillation::from_raw(
            w,
            2.0 * s_sin / (strain * n),
            2.0 * s_cos / (strain * n),
            self.density_kg_m3,
            self.gap_m,
        )
    }
}

/// A raised-cosine ramp from 0 to 1 over `n` steps of `dt`: its value (1 - cos(pi k / n))
/// / 2 at step `k` and its rate, 1/s (zero at both ends). 1 and 0 from `k` = `n` on.
pub fn smooth_ramp(k: u64, n: u64, dt: f64) -> (f64, f64) {
    if k >= n || n == 0 {
        return (1.0, 0.0);
    }
    let a = std::f64::consts::PI * k as f64 / n as f64;
    (
        0.5 * (1.0 - a.cos()),
        0.5 * std::f64::consts::PI / (n as f64 * dt) * a.sin(),
    )
}

/// The affine shear modulus of a network of springs, Pa: Σ k L0² / (15 V) over every
/// spring of `table` counted once (each is in both of its ends' rows), k the pair's
/// stiffness (`stiffness(i, j)`, N/m) and L0 its rest length, V = `volume_m3` the sample's
/// volume. The modulus of the network deformed affinely (every spring stretched as the
/// continuum is), isotropically averaged: for a spring along the unit vector n, simple
/// shear gamma stretches it by n_x n_y gamma L0, and the mean of n_x² n_y² over directions
/// is 1/15. 0 for a volume that is not positive.
pub fn affine_shear_modulus_pa(
    table: &crate::model::NeighborTable,
    stiffness: impl Fn(usize, usize) -> f64,
    volume_m3: f64,
) -> f64 {
    if volume_m3.is_nan() || volume_m3 <= 0.0 {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for i in 0..table.beads() {
        for slot in table.row(i) {
            let j = table.partner[slot];
            if j == NO_PARTNER || (j as usize) <= i {
                continue;
            }
            let l = table.rest_m[slot] as f64;
            sum += stiffness(i, j as usize) * l * l;
        }
    }
    sum / (15.0 * volume_m3)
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
        bead_volume_m3: if spacing.is_finite() {
            (spacing as f64).powi(3)
        } else {
            1.0
        },
        positions,
        material,
        table,
    }
}
