//! `springbead bench rheology`: a virtual rheometer (`rheometer.rs`) runs stress
//! relaxation, creep and a frequency sweep on a box of beads for several connection counts
//! and a melted sample, fits each curve (`fit.rs`) and writes `rheology.csv` and
//! `rheology.png`. `inverse.rs` turns the measured curves round: a material from a target
//! relaxation time and modulus.

pub mod fit;
pub mod inverse;
pub mod rheometer;

use anyhow::Context as _;
use glam::Vec3A;

use crate::body;
use crate::model::MaterialParams;
use crate::scene::{ShapeDesc, registry};
use crate::sim::{Coefficients, IntegratorKind, Params, Simulation};
use fit::Fit;
use rheometer::{Curve, Oscillation, Sample};

/// The bench's reference spring, N/m: the egg's yolk as the paper's per-bead form gave it
/// (`assets/scenes/egg.toml` before its materials moved to physical units).
pub const YOLK_STIFFNESS_N_PER_M: f32 = 400.0;

/// The reference dashpot along a spring, N·s/m (the yolk's).
pub const YOLK_DAMPING_N_S_PER_M: f32 = 0.6;

/// The reference bead's mass, kg (the yolk's).
pub const YOLK_MASS_KG: f32 = 0.01;

/// The reference strain threshold (the yolk's; cutting is off in the rheometer).
pub const YOLK_STRAIN_THRESHOLD: f32 = 1.0;

/// The samples' histogram pressure k_p, N·m (the egg scene's).
pub const SAMPLE_PRESSURE_N_M: f32 = 0.002;

/// The samples' histogram cell, bead spacings (the egg scene's).
pub const SAMPLE_CELL_SPACINGS: f32 = 2.0;

/// Half the sample box's width along x and z, m (its height is half its width).
pub const SAMPLE_HALF_M: f32 = 0.1;

/// The sample box's volume, m³: 2 h × h × 2 h for h = [`SAMPLE_HALF_M`].
pub fn sample_volume_m3() -> f64 {
    let h = SAMPLE_HALF_M as f64;
    2.0 * h * h * 2.0 * h
}

/// The relaxation step ramps over this many shear-wave transits of the gap: a raised
/// cosine over eight transits (four periods of the sample's lowest shear mode, both plates
/// held, whose period is two transits) leaves that mode 1/63 of a step's amplitude
/// (|cos(pi T / P)| / |1 - (2 T / P)²| for a ramp T and a period P).
pub const RAMP_TRANSITS: f64 = 8.0;

/// The creep stress ramps over this many periods of the creep test's slowest mode (the
/// free plate on the sample, [`rheometer::Sample::creep_period_s`]; about four transits):
/// 1/63 of a step's ringing, as the relaxation's.
pub const CREEP_RAMP_PERIODS: f64 = 4.0;

/// A ramp is at most this many holds (a sample with no modulus to speak of, the melted
/// one, has an unbounded transit).
pub const MAX_RAMP_HOLDS: f64 = 2.0;

/// The connection counts the bench measures.
pub const CONNECTIONS: [u32; 6] = [4, 6, 8, 12, 16, 20];

/// Strain of the relaxation step and amplitude of the oscillation: small, so the springs
/// stay linear.
pub const STRAIN: f64 = 0.02;

/// The liquid viscosity of the melted sample's material, N·s/m: with the liquid state
/// equation (its rest density the sample's own before the cut) it holds the melted beads
/// together and gives them a viscous response.
pub const MELTED_VISCOSITY_N_S_PER_M: f32 = 0.1;

/// Seconds the melted sample settles as a liquid after the cut (at most the config's
/// settle).
pub const MELTED_SETTLE_S: f64 = 0.2;

/// The melted sample's sweep, rad/s: its own grid, log spaced over this range (a liquid
/// has no relaxation time of its springs to centre on; below the range a period lasts
/// seconds, and over the tests' many periods a few beads boil off the liquid's surface and
/// the histogram grows with them, see doc/decisions.md "Physics of #21").
pub const MELTED_OMEGAS_RAD_S: (f64, f64) = (4.0, 64.0);

/// The relaxation time the melted sample's sweep settles over (at least three of these
/// before each frequency's measured periods), s: its viscous time, bead mass over
/// viscosity, is 0.1 s for the yolk's bead.
pub const MELTED_SWEEP_TAU_S: f64 = 0.1;

/// What a sample is made of: the reference yolk ([`YOLK_STIFFNESS_N_PER_M`] and the
/// constants beside it) with its connections (and, melted, all its springs cut) changed.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialSpec {
    pub name: String,
    pub connections: u32,
    pub stiffness_n_per_m: f32,
    pub damping_n_s_per_m: f32,
    pub melted: bool,
}

impl MaterialSpec {
    /// The reference yolk ([`YOLK_STIFFNESS_N_PER_M`], [`YOLK_DAMPING_N_S_PER_M`]; bead mass
    /// [`YOLK_MASS_KG`]) with `connections` per bead. Never fails today (kept a `Result`
    /// for its callers).
    pub fn yolk_with(connections: u32) -> anyhow::Result<Self> {
        Ok(Self {
            name: format!("c{connections}"),
            connections,
            stiffness_n_per_m: YOLK_STIFFNESS_N_PER_M,
            damping_n_s_per_m: YOLK_DAMPING_N_S_PER_M,
            melted: false,
        })
    }
}

/// How big and how long.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RheologyConfig {
    /// Beads of a sample.
    pub beads: u32,
    /// Seconds the plates are held still before the tests.
    pub settle_s: f64,
    /// Seconds the relaxation step is held, and the creep stress applied.
    pub hold_s: f64,
    /// Frequencies of the sweep (log spaced over two decades around the relaxation time).
    pub frequencies: usize,
    /// Measured periods of the oscillation at the highest frequency (fewer, down to one,
    /// at the lower ones).
    pub periods: u32,
}

impl RheologyConfig {
    pub fn new(quick: bool) -> Self {
        if quick {
            Self {
                beads: 800,
                settle_s: 0.5,
                hold_s: 1.0,
                frequencies: 3,
                periods: 8,
            }
        } else {
            Self {
                beads: 2500,
                settle_s: 1.0,
                hold_s: 2.0,
                frequencies: 7,
                periods: 16,
            }
        }
    }
}

/// Builds the sample: a box twice as wide as high, filled by the usual builder with the
/// material in the per-bead form (the spec's springs, [`YOLK_MASS_KG`] beads; the egg
/// scene's yolk lends its other fields, its shapes and its solver's other settings), the
/// pressure [`SAMPLE_PRESSURE_N_M`] on cells of [`SAMPLE_CELL_SPACINGS`], no gravity, no
/// floor, cutting off (the rheometer measures the linear response); bottom and top plates
/// the beads within one bead spacing of the box's bottom and top; shear along x.
pub fn build_sample(spec: &MaterialSpec, beads: u32, seed: u64) -> anyhow::Result<Sample> {
    let mut scene = registry::scene("egg")?;
    let mut material = scene
        .materials
        .get(1)
        .context("the egg scene has a yolk")?
        .clone();
    material.name = spec.name.clone();
    material.connections = spec.connections;
    // The per-bead form, whatever form the egg's yolk is given in.
    material.stiffness_n_per_m = Some(spec.stiffness_n_per_m);
    material.damping_n_s_per_m = Some(spec.damping_n_s_per_m);
    material.mass_kg = Some(YOLK_MASS_KG);
    material.strain_threshold = YOLK_STRAIN_THRESHOLD;
    material.density_kg_m3 = None;
    material.shear_modulus_pa = None;
    material.retardation_time_s = None;
    material.viscosity_n_s_per_m = 0.0;
    material.viscosity_pa_s = None;
    material.liquid_pressure_n = 0.0;
    material.liquid_near_pressure_n = None;
    material.liquid_pressure_pa = None;
    material.liquid_near_pressure_pa = None;
    let half = SAMPLE_HALF_M;
    scene.materials = vec![material];
    let mut body_desc = scene.bodies[0].clone();
    body_desc.material = spec.name.clone();
    body_desc.center_m = [0.0, 0.0, 0.0];
    body_desc.shape = ShapeDesc::Box {
        half_extents_m: [half, 0.5 * half, half],
    };
    scene.bodies = vec![body_desc];
    scene.beads = beads;
    scene.seed = seed;
    scene.floor = None;
    scene.sphere = None;
    scene.solver.gravity_m_s2 = [0.0; 3];
    scene.solver.pressure_n_m = Some(SAMPLE_PRESSURE_N_M);
    scene.solver.bulk_modulus_pa = None;
    scene.solver.cell_spacings = SAMPLE_CELL_SPACINGS;
    scene.origin = format!("rheology sample {}", spec.name);
    scene.validate()?;
    let body = body::build(&scene)?;
    let mut params = Params::from_scene(&scene, &body);
    // The reference material and pressure as constants, whatever the scene's conversion.
    params.materials[0] = MaterialParams {
        stiffness_n_per_m: spec.stiffness_n_per_m,
        damping_n_s_per_m: spec.damping_n_s_per_m,
        strain_threshold: YOLK_STRAIN_THRESHOLD,
        mass_kg: YOLK_MASS_KG,
        ..MaterialParams::default()
    };
    params.pressure_n_m = SAMPLE_PRESSURE_N_M;
    params.cell_m = SAMPLE_CELL_SPACINGS * body.spacing_m;
    params.cutting = false;
    let mut sim = Simulation::new(&body, params, IntegratorKind::ExplicitEuler)?;
    sim.choose_dt(None, scene.solver.dt_safety, &scene.origin)?;
    sim.guard.enabled = false;
    let s = body.spacing_m;
    let ys: Vec<f32> = body.positions.iter().map(|p| p.y).collect();
    let lo = ys.iter().copied().fold(f32::MAX, f32::min);
    let hi = ys.iter().copied().fold(f32::MIN, f32::max);
    let bottom: Vec<usize> = (0..ys.len()).filter(|&i| ys[i] < lo + s).collect();
    let top: Vec<usize> = (0..ys.len()).filter(|&i| ys[i] > hi - s).collect();
    let mean = |v: &[usize]| v.iter().map(|&i| ys[i] as f64).sum::<f64>() / v.len().max(1) as f64;
    let gap = mean(&top) - mean(&bottom);
    let area = (2.0 * half as f64).powi(2);
    Ok(Sample::new(sim, bottom, top, Vec3A::X, gap, area))
}

/// Everything measured on one sample.
#[derive(Clone, Debug)]
pub struct SampleResult {
    pub spec: MaterialSpec,
    pub beads: usize,
    pub dt_s: f64,
    pub relaxation: Curve,
    /// Plateau and one exponential on the envelope: [G_e, G_1, tau_1].
    pub relaxation_fit: Option<Fit>,
    /// Plateau and two exponentials: [G_e, G_1, tau_1, G_2, tau_2].
    pub relaxation_fit2: Option<Fit>,
    pub creep_stress_pa: f64,
    pub creep: Curve,
    /// Burgers: [J_0, J_1, tau_r, 1 / eta].
    pub creep_fit: Option<Fit>,
    pub sweep: Vec<Oscillation>,
    /// The relaxation time the sweep is centred on, s (the solid samples' common one once
    /// swept, the melted sample's [`MELTED_SWEEP_TAU_S`];
    /// before, this sample's own, NaN where its fit gave none).
    pub sweep_tau_s: f64,
}

impl SampleResult {
    /// Equilibrium modulus G_e (the plateau), Pa.
    pub fn equilibrium_pa(&self) -> Option<f64> {
        self.relaxation_fit.as_ref().map(|f| f.params[0])
    }

    /// Instantaneous modulus G_e + G_1, Pa.
    pub fn instantaneous_pa(&self) -> Option<f64> {
        self.relaxation_fit
            .as_ref()
            .map(|f| f.params[0] + f.params[1])
    }

    /// Relaxation time of the one-exponential fit, s.
    pub fn relaxation_time_s(&self) -> Option<f64> {
        self.relaxation_fit.as_ref().map(|f| f.params[2])
    }
}

/// The relaxation time a sweep is centred on: the fit's, within what the test can see
/// (ten steps to the hold), else `None`.
fn usable_tau(fit: Option<&Fit>, dt: f64, hold_s: f64) -> Option<f64> {
    fit.map(|f| f.params[2])
        .filter(|t| t.is_finite() && *t > 10.0 * dt && *t < hold_s)
}

/// The affine shear modulus of the sample's own springs, Pa
/// ([`rheometer::affine_shear_modulus_pa`]: Σ k L0² / (15 V), each spring once, k the
/// pair's stiffness as the solver takes it, V = the box's volume, [`sample_volume_m3`]).
pub fn sample_affine_modulus_pa(sample: &Sample) -> f64 {
    let sim = &sample.sim;
    let coef = Coefficients::new(&sim.params);
    rheometer::affine_shear_modulus_pa(
        sim.table(),
        |i, j| coef.pair[sim.material[i] as usize][sim.material[j] as usize].stiffness as f64,
        sample_volume_m3(),
    )
}

/// The mean of the last quarter of a curve's values (NaN for an empty one): the plateau of
/// a relaxation curve, Pa.
pub fn tail_mean(v: &[f64]) -> f64 {
    let tail = &v[v.len() - v.len() / 4..];
    tail.iter().sum::<f64>() / tail.len() as f64
}

/// The relaxation test's curve with its step ramped over [`RAMP_TRANSITS`] shear-wave
/// transits (at least ten steps, at most [`MAX_RAMP_HOLDS`] holds), and that ramp, s. The
/// transit is first estimated from `estimate_pa` (the bench passes the affine modulus of
/// the sample's springs: an upper bound of a network's modulus, so a transit too short);
/// where the curve's plateau
/// (the mean of its last quarter) is below two thirds of the modulus the ramp was sized
/// from, the test is run again with the ramp sized from that plateau, at most twice. A
/// sample with no springs (the melted one: a liquid carries no shear wave to ring) takes
/// the step within ten steps.
pub fn ramped_relaxation(
    sample: &mut Sample,
    cfg: &RheologyConfig,
    estimate_pa: f64,
) -> (Curve, f64) {
    let dt = sample.dt();
    let every = ((cfg.hold_s / dt) / 1000.0).ceil().max(1.0) as u64;
    let ramp_for = |sample: &Sample, g: f64| {
        (RAMP_TRANSITS * sample.shear_wave_transit_s(g))
            .min(MAX_RAMP_HOLDS * cfg.hold_s)
            .max(10.0 * dt)
    };
    let mut g = estimate_pa;
    if g.is_nan() || g <= 0.0 {
        let ramp = 10.0 * dt;
        return (sample.relaxation(STRAIN, ramp, cfg.hold_s, every), ramp);
    }
    let mut ramp = ramp_for(sample, g);
    let mut curve = sample.relaxation(STRAIN, ramp, cfg.hold_s, every);
    for _ in 0..2 {
        let plateau = tail_mean(&curve.v);
        let longer = ramp_for(sample, plateau);
        if plateau.is_nan() || plateau <= 0.0 || plateau >= g * 2.0 / 3.0 || longer <= ramp * 1.01 {
            break;
        }
        g = plateau;
        ramp = longer;
        curve = sample.relaxation(STRAIN, ramp, cfg.hold_s, every);
    }
    (curve, ramp)
}

/// The step relaxation [`inverse`] measures, with its fits: the strain applied within ten
/// steps (faster than a shear wave crosses the sample, so it rings: the inverse's
/// relaxation time is the decay of that ringing's envelope, which scales as one over the
/// damping), the plateau with one exponential on its envelope, and the plateau with two
/// exponentials. The bench's own relaxation test ramps its step
/// ([`ramped_relaxation`]).
pub fn measure_relaxation(
    sample: &mut Sample,
    cfg: &RheologyConfig,
) -> (Curve, Option<Fit>, Option<Fit>) {
    let dt = sample.dt();
    let every = ((cfg.hold_s / dt) / 1000.0).ceil().max(1.0) as u64;
    let curve = sample.relaxation(STRAIN, 10.0 * dt, cfg.hold_s, every);
    let fit1 = fit::physical_relaxation_envelope(&curve.t, &curve.v);
    let fit2 = fit::physical(fit::fit_relaxation(&curve.t, &curve.v, true), &[2, 4]);
    (curve, fit1, fit2)
}

/// A settled sample of `spec`. A melted one is settled whole, then turned liquid (the
/// state equation's rest density the body's own density as built, and
/// [`MELTED_VISCOSITY_N_S_PER_M`] on its material), its springs cut, and settled again for
/// [`MELTED_SETTLE_S`].
pub fn settled_sample(
    spec: &MaterialSpec,
    cfg: &RheologyConfig,
    seed: u64,
) -> anyhow::Result<Sample> {
    let mut sample = build_sample(spec, cfg.beads, seed)?;
    sample.settle(cfg.settle_s);
    if spec.melted {
        let mut p = sample.sim.params;
        p.rest_density = sample.sim.body_density();
        for m in &mut p.materials {
            m.viscosity_n_s_per_m = MELTED_VISCOSITY_N_S_PER_M;
        }
        sample
            .sim
            .set_params(p)
            .context("the melted sample's liquid parameters")?;
        sample.melt();
        sample.settle(cfg.settle_s.min(MELTED_SETTLE_S));
    }
    Ok(sample)
}

/// Relaxation and creep of a settled sample (the creep stress: the instantaneous modulus
/// times the relaxation strain); the sweep is left empty.
pub fn measure_transients(
    spec: &MaterialSpec,
    sample: &mut Sample,
    cfg: &RheologyConfig,
) -> SampleResult {
    let dt = sample.dt();
    let affine = sample_affine_modulus_pa(sample);
    let (relaxation, ramp_s) = ramped_relaxation(sample, cfg, affine);
    let plateau = tail_mean(&relaxation.v);
    let relaxation_fit = fit::physical_relaxation_envelope(&relaxation.t, &relaxation.v);
    let relaxation_fit2 = fit::physical(
        fit::fit_relaxation(&relaxation.t, &relaxation.v, true),
        &[2, 4],
    );
    let every = ((cfg.hold_s / dt) / 1000.0).ceil().max(1.0) as u64;
    // For a liquid (its relaxation has no modulus, a fit there is of noise) or without a
    // fit, the size of the curve's first reading: the stress the step's ramp met (a
    // liquid's viscous stress, of either sign as the plate stops).
    let first = relaxation.v.first().map(|g| g.abs());
    let g0 = relaxation_fit
        .as_ref()
        .filter(|_| !spec.melted)
        .map(|f| f.params[0] + f.params[1])
        .or(first)
        .filter(|g| g.is_finite() && *g > 0.0)
        .unwrap_or(1.0);
    let creep_stress_pa = STRAIN * g0;
    // The stress ramps over a few periods of the plate's mode on the sample, its
    // stiffness from the relaxation's plateau (or the affine modulus without one); a
    // sample with no springs (a liquid) takes it at once.
    let g_creep = if plateau > 0.0 { plateau } else { affine };
    let creep_ramp_s = if affine > 0.0 {
        (CREEP_RAMP_PERIODS * sample.creep_period_s(g_creep))
            .min(MAX_RAMP_HOLDS * cfg.hold_s)
            .max(10.0 * dt)
    } else {
        0.0
    };
    let creep = sample.creep_ramped(creep_stress_pa, creep_ramp_s, cfg.hold_s, every);
    log::debug!(
        "{}: the relaxation step ramped over {ramp_s:.4} s, the creep stress over {creep_ramp_s:.4} s",
        spec.name
    );
    // A retardation time past ten holds only extrapolates (as for the relaxation).
    let creep_fit = fit::physical(fit::fit_creep(&creep.t, &creep.v), &[2])
        .filter(|f| f.params[2] <= fit::MAX_TAU_HOLDS * cfg.hold_s);
    SampleResult {
        spec: spec.clone(),
        beads: sample.sim.beads(),
        dt_s: dt,
        sweep_tau_s: usable_tau(relaxation_fit.as_ref(), dt, cfg.hold_s).unwrap_or(f64::NAN),
        relaxation,
        relaxation_fit,
        relaxation_fit2,
        creep_stress_pa,
        creep,
        creep_fit,
        sweep: Vec::new(),
    }
}

/// The sweep's angular frequencies: `n` log spaced over one decade either side of
/// 1 / `tau`.
pub fn frequencies(tau: f64, n: usize) -> Vec<f64> {
    (0..n.max(1))
        .map(|k| {
            let e = if n <= 1 {
                0.0
            } else {
                -1.0 + 2.0 * k as f64 / (n - 1) as f64
            };
            10f64.powf(e) / tau
        })
        .collect()
}

/// `n` values log spaced from `lo` to `hi` (`lo` alone for `n` = 1).
pub fn log_spaced(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(1);
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1).max(1) as f64))
        .collect()
}

/// The oscillation test at each frequency: settled over `cfg.settle_s` and at least three
/// relaxation times, then measured over `cfg.periods` periods at the top frequency, fewer
/// (at least two) below it, whole periods each.
pub fn sweep(
    sample: &mut Sample,
    omegas: &[f64],
    tau: f64,
    cfg: &RheologyConfig,
) -> Vec<Oscillation> {
    let top = omegas.iter().copied().fold(f64::MIN, f64::max);
    omegas
        .iter()
        .map(|&omega| {
            let period = std::f64::consts::TAU / omega;
            let measure = ((cfg.periods as f64 * omega / top).round() as u32).max(2);
            let settle = ((cfg.settle_s.max(3.0 * tau) / period).ceil() as u32).max(1);
            sample.oscillation(STRAIN, omega, settle, measure)
        })
        .collect()
}

/// The bench's samples: the yolk at every connection count of [`CONNECTIONS`], and the
/// 20-connection yolk melted (settled, then every spring cut).
pub fn samples() -> anyhow::Result<Vec<MaterialSpec>> {
    let mut v = CONNECTIONS
        .iter()
        .map(|&c| MaterialSpec::yolk_with(c))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut melted = MaterialSpec::yolk_with(20)?;
    melted.name = "melted".into();
    melted.melted = true;
    v.push(melted);
    Ok(v)
}

/// Runs every sample: relaxation and creep first, then every solid sample's sweep over one
/// frequency grid (so tan delta compares at the same frequency), centred on the geometric
/// mean of their relaxation times, and the melted sample's over [`MELTED_OMEGAS_RAD_S`].
pub fn run(quick: bool, progress: impl FnMut(&str)) -> anyhow::Result<Vec<SampleResult>> {
    Ok(run_with_affine(&RheologyConfig::new(quick), progress)?
        .into_iter()
        .map(|(r, _)| r)
        .collect())
}

/// [`run`] at `cfg`, each result with the affine shear modulus of its sample's springs, Pa
/// ([`sample_affine_modulus_pa`]; the melted sample's taken before its springs were cut).
pub fn run_with_affine(
    cfg: &RheologyConfig,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<Vec<(SampleResult, f64)>> {
    let cfg = *cfg;
    let mut mounted = Vec::new();
    let mut affine = Vec::new();
    for spec in samples()? {
        let t = std::time::Instant::now();
        let mut sample = settled_sample(&spec, &cfg, 1)?;
        affine.push(if spec.melted {
            f64::NAN
        } else {
            sample_affine_modulus_pa(&sample)
        });
        let r = measure_transients(&spec, &mut sample, &cfg);
        progress(&format!(
            "{}: relaxation and creep ({:.1} s)",
            spec.name,
            t.elapsed().as_secs_f64()
        ));
        mounted.push((sample, r));
    }
    let taus: Vec<f64> = mounted
        .iter()
        .filter(|(_, r)| !r.spec.melted && r.sweep_tau_s.is_finite())
        .map(|(_, r)| r.sweep_tau_s.ln())
        .collect();
    let tau = if taus.is_empty() {
        0.1 * cfg.hold_s
    } else {
        (taus.iter().sum::<f64>() / taus.len() as f64).exp()
    };
    let omegas = frequencies(tau, cfg.frequencies);
    let mut out = Vec::new();
    for (mut sample, mut r) in mounted {
        let t = std::time::Instant::now();
        if r.spec.melted {
            let (lo, hi) = MELTED_OMEGAS_RAD_S;
            let melted = log_spaced(lo, hi, cfg.frequencies);
            r.sweep = sweep(&mut sample, &melted, MELTED_SWEEP_TAU_S, &cfg);
            r.sweep_tau_s = MELTED_SWEEP_TAU_S;
        } else {
            r.sweep = sweep(&mut sample, &omegas, tau, &cfg);
            r.sweep_tau_s = tau;
        }
        progress(&summary_line(&r, t.elapsed().as_secs_f64()));
        for w in fit_warnings(&r) {
            log::warn!("{w}");
        }
        out.push(r);
    }
    Ok(out.into_iter().zip(affine).collect())
}

/// The sweep's point at `k` where it is measurable ([`Oscillation::measurable`]).
fn measurable_at(r: &SampleResult, k: usize) -> Option<&Oscillation> {
    r.sweep.get(k).filter(|o| o.measurable)
}

/// The sweep's measurable points, lowest frequency first.
pub fn measurable_points(r: &SampleResult) -> Vec<&Oscillation> {
    let mut v: Vec<&Oscillation> = r.sweep.iter().filter(|o| o.measurable).collect();
    v.sort_by(|a, b| a.omega_rad_s.total_cmp(&b.omega_rad_s));
    v
}

/// The relaxation curve's plateau, Pa: the mean of its last quarter (the long-time modulus
/// after the ramped step); `None` for a curve of fewer than 8 points or a mean that is
/// not finite.
pub fn relaxation_plateau_pa(r: &SampleResult) -> Option<f64> {
    (r.relaxation.v.len() >= 8)
        .then(|| tail_mean(&r.relaxation.v))
        .filter(|g| g.is_finite())
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.4e}"))
}

/// One line per sample for the log (tan delta at the grid centre where that point is
/// measurable, else `-`).
pub fn summary_line(r: &SampleResult, seconds: f64) -> String {
    let mid = measurable_at(r, r.sweep.len() / 2);
    format!(
        "{} ({} connections, {} beads, dt {:.2e} s): G_e {} Pa, G_0 {} Pa, tau {} s, 1/eta {} 1/(Pa s), tan delta at the grid centre {}, {} of {} sweep points measurable (sweep {seconds:.1} s)",
        r.spec.name,
        r.spec.connections,
        r.beads,
        r.dt_s,
        fmt_opt(r.equilibrium_pa()),
        fmt_opt(r.instantaneous_pa()),
        fmt_opt(r.relaxation_time_s()),
        fmt_opt(r.creep_fit.as_ref().map(|f| f.params[3])),
        fmt_opt(mid.map(|o| o.tan_delta())),
        measurable_points(r).len(),
        r.sweep.len(),
    )
}

/// One line per fit of `r` that has a negative modulus, compliance or time (a
/// plateau below zero within its scatter, a two-exponential fit whose terms cancel, a
/// creep fit of a curve that does not settle): the sample, its connection count and
/// each negative value. Such a fit is kept (see `fit::physical`), and its values go into
/// the log line and the CSV, so they are not read as measured moduli unwarned.
pub fn fit_warnings(r: &SampleResult) -> Vec<String> {
    // A parameter a fit lacks reads NaN, never negative.
    let at = |f: &Fit, k: usize| f.params.get(k).copied().unwrap_or(f64::NAN);
    let relax1 = r.relaxation_fit.as_ref().map(|f| {
        let p = |k| at(f, k);
        // G_0 = G_e + G_1 may be negative in a good fit (the amplitude's sign is the
        // ringing's phase: `fit::physical_relaxation_envelope`), and the times are
        // positive in every fit kept (`fit::physical`).
        vec![("G_e", p(0), "Pa")]
    });
    let relax2 = r.relaxation_fit2.as_ref().map(|f| {
        let p = |k| at(f, k);
        vec![
            ("G_e", p(0), "Pa"),
            ("G_1", p(1), "Pa"),
            ("G_2", p(3), "Pa"),
        ]
    });
    let creep = r.creep_fit.as_ref().map(|f| {
        let p = |k| at(f, k);
        vec![
            ("J_0", p(0), "1/Pa"),
            ("J_1", p(1), "1/Pa"),
            ("1/eta", p(3), "1/(Pa s)"),
        ]
    });
    [
        (
            "relaxation (plateau and one exponential on the envelope)",
            relax1,
        ),
        ("relaxation (plateau and two exponentials)", relax2),
        ("creep (Burgers)", creep),
    ]
    .into_iter()
    .filter_map(|(fit, values)| {
        let negative: Vec<String> = values?
            .into_iter()
            .filter(|(_, v, _)| *v < 0.0)
            .map(|(name, v, unit)| format!("{name} = {v:.4e} {unit}"))
            .collect();
        (!negative.is_empty()).then(|| {
            format!(
                "{} ({} connections): the {fit} fit has negative {}: not a physical value",
                r.spec.name,
                r.spec.connections,
                negative.join(", ")
            )
        })
    })
    .collect()
}

/// `name=value±error` for each fitted parameter, `;` separated.
fn fit_field(names: &[&str], fit: Option<&Fit>) -> String {
    match fit {
        // Empty parameters and the marker: the fit failed, or gave a negative, infinite or
        // unmeasurably long time or modulus (see `fit::physical`).
        None => NO_FIT.into(),
        Some(f) => names
            .iter()
            .zip(f.params.iter().zip(&f.errors))
            .map(|(n, (v, e))| format!("{n}={v:.5e}±{e:.2e}"))
            .chain(std::iter::once(format!("rms={:.3e}", f.rms)))
            .collect::<Vec<_>>()
            .join(";"),
    }
}

/// The fit column of a curve that has no fit.
pub const NO_FIT: &str = "no fit";

const RELAX1: [&str; 3] = ["G_e_pa", "G_1_pa", "tau_1_s"];
const RELAX2: [&str; 5] = ["G_e_pa", "G_1_pa", "tau_1_s", "G_2_pa", "tau_2_s"];
const BURGERS: [&str; 4] = ["J_0_per_pa", "J_1_per_pa", "tau_r_s", "inv_eta_per_pa_s"];

/// The CSV lines: a header, then per sample its relaxation and creep points (x = time,
/// s; the time since the ramp ended), its sweep (x = angular frequency, rad/s: G', G''
/// corrected for the sample's inertia, tan delta, the plate's raw G' and G'' and the gap's
/// shear-wave number omega gap / c_s), and one `fit` line per fit (x empty), every line
/// with the sample's fitted parameters in the last column. The `measurable` column is
/// `true` or `false` on the sweep's lines (a raw reading is never the material's: `false`)
/// and empty on the others: a `false` value is not a measured modulus.
pub fn csv_lines(results: &[SampleResult]) -> Vec<String> {
    let mut lines = vec!["material,connections,test,quantity,x,value,measurable,fit".to_string()];
    for r in results {
        let (m, c) = (&r.spec.name, r.spec.connections);
        let f1 = fit_field(&RELAX1, r.relaxation_fit.as_ref());
        let f2 = fit_field(&RELAX2, r.relaxation_fit2.as_ref());
        let fc = fit_field(&BURGERS, r.creep_fit.as_ref());
        for (t, g) in r.relaxation.t.iter().zip(&r.relaxation.v) {
            lines.push(format!("{m},{c},relaxation,G_pa,{t:e},{g:e},,{f1}"));
        }
        lines.push(format!(
            "{m},{c},relaxation,fit_envelope_one_exponential,,,,{f1}"
        ));
        lines.push(format!("{m},{c},relaxation,fit_two_exponentials,,,,{f2}"));
        for (t, j) in r.creep.t.iter().zip(&r.creep.v) {
            lines.push(format!("{m},{c},creep,J_per_pa,{t:e},{j:e},,{fc}"));
        }
        lines.push(format!(
            "{m},{c},creep,fit_burgers,,{:e},,{fc}",
            r.creep_stress_pa
        ));
        for o in &r.sweep {
            let w = o.omega_rad_s;
            let ok = o.measurable;
            for (q, v, measurable) in [
                ("G_storage_pa", o.storage_pa, ok),
                ("G_loss_pa", o.loss_pa, ok),
                ("tan_delta", o.tan_delta(), ok),
                ("G_storage_raw_pa", o.raw_storage_pa, false),
                ("G_loss_raw_pa", o.raw_loss_pa, false),
                ("gap_wave_number", o.gap_wave_number, ok),
            ] {
                lines.push(format!(
                    "{m},{c},oscillation,{q},{w:e},{v:e},{measurable},{f1}"
                ));
            }
        }
    }
    lines
}

/// One connection count's calibration: the sample's measured equilibrium shear modulus
/// against the affine modulus of its own springs.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationPoint {
    /// Connections per bead.
    pub count: u32,
    /// `g_measured_pa / g_affine_pa`, above zero and finite.
    pub ratio: f64,
    /// The equilibrium modulus taken, Pa: the relaxation plateau, or (`floored`) G' at
    /// the lowest measurable frequency where the plateau is not positive.
    pub g_measured_pa: f64,
    /// The affine modulus of the sample's springs, Pa ([`sample_affine_modulus_pa`]).
    pub g_affine_pa: f64,
    /// Beads of the sample.
    pub beads: usize,
    /// The relaxation plateau, Pa (the mean of the last quarter of the ramped step's hold).
    pub plateau_pa: Option<f64>,
    /// The lowest measurable oscillation point: (omega, rad/s; G', Pa).
    pub lowest_storage: Option<(f64, f64)>,
    /// Whether `g_measured_pa` is the floor (G' at the lowest measurable frequency).
    pub floored: bool,
}

/// The calibration of each solid sample of `runs` ([`run_with_affine`]), from measurable
/// data only: the relaxation plateau (the long-time modulus), or where it is not
/// positive G' at the lowest measurable frequency. An error names a connection count
/// that has neither, or no positive affine modulus.
pub fn calibration_points(runs: &[(SampleResult, f64)]) -> anyhow::Result<Vec<CalibrationPoint>> {
    runs.iter()
        .filter(|(r, _)| !r.spec.melted)
        .map(|(r, affine)| {
            let plateau = relaxation_plateau_pa(r);
            let lowest = measurable_points(r)
                .first()
                .map(|o| (o.omega_rad_s, o.storage_pa));
            let (g, floored) = match (plateau, lowest) {
                (Some(g), _) if g > 0.0 => (g, false),
                (_, Some((_, g))) => (g, true),
                _ => anyhow::bail!(
                    "{} connections: no positive equilibrium modulus (relaxation plateau {plateau:?} Pa) and no measurable oscillation point",
                    r.spec.connections
                ),
            };
            let ratio = g / affine;
            anyhow::ensure!(
                ratio.is_finite() && ratio > 0.0,
                "{} connections: the ratio {g} / {affine} Pa is not above zero and finite",
                r.spec.connections
            );
            Ok(CalibrationPoint {
                count: r.spec.connections,
                ratio,
                g_measured_pa: g,
                g_affine_pa: *affine,
                beads: r.beads,
                plateau_pa: plateau,
                lowest_storage: lowest,
                floored,
            })
        })
        .collect()
}

/// The calibration file's text (`assets/calibration.toml`, read by `body::units`): a
/// comment naming `command` and how the values were measured, then one `[[connections]]`
/// table per point with `count`, `ratio`, `g_measured_pa`, `g_affine_pa` and `beads`,
/// each point's plateau and lowest measurable G' in a comment beside it.
pub fn calibration_toml(
    points: &[CalibrationPoint],
    command: &str,
    cfg: &RheologyConfig,
) -> String {
    let mut t = format!(
        "# made by: {command}\n\
         # ratio = g_measured_pa / g_affine_pa: the rheometer's equilibrium shear modulus of a\n\
         # sample of the reference yolk (k = {YOLK_STIFFNESS_N_PER_M} N/m, c = {YOLK_DAMPING_N_S_PER_M} N s/m, m = {YOLK_MASS_KG} kg, pressure\n\
         # {SAMPLE_PRESSURE_N_M} N m on cells of {SAMPLE_CELL_SPACINGS} spacings; {} beads in a {:.1} x {:.1} x {:.1} m box) over the affine modulus\n\
         # sum k L0^2 / (15 V) of its own springs (V the box's volume). g_measured_pa: the\n\
         # plateau of the relaxation after a {STRAIN} strain step ramped over {RAMP_TRANSITS} shear-wave\n\
         # transits (the mean of the last quarter of a {} s hold), or where that is not\n\
         # positive G' (inertia corrected, measurable) at the lowest frequency of the sweep.\n",
        cfg.beads,
        2.0 * SAMPLE_HALF_M,
        SAMPLE_HALF_M,
        2.0 * SAMPLE_HALF_M,
        cfg.hold_s,
    );
    for p in points {
        t.push_str(&format!(
            "\n# {} connections: relaxation plateau {} Pa; G' at the lowest measurable frequency {}{}\n",
            p.count,
            p.plateau_pa.map_or("-".into(), |g| format!("{g:.1}")),
            p.lowest_storage
                .map_or("-".into(), |(w, g)| format!("{g:.1} Pa ({w:.3} rad/s)")),
            if p.floored {
                "; the plateau is not positive: g_measured_pa is that G' (a floor)"
            } else {
                ""
            },
        ));
        t.push_str(&format!(
            "[[connections]]\ncount = {}\nratio = {:.6e}\ng_measured_pa = {:.6e}\ng_affine_pa = {:.6e}\nbeads = {}\n",
            p.count, p.ratio, p.g_measured_pa, p.g_affine_pa, p.beads
        ));
    }
    t
}

/// Writes [`calibration_toml`] to `path` atomically (a temporary file beside it, then
/// renamed).
pub fn write_calibration(
    path: &std::path::Path,
    points: &[CalibrationPoint],
    command: &str,
    cfg: &RheologyConfig,
) -> anyhow::Result<()> {
    crate::output::write_file(path, calibration_toml(points, command, cfg).as_bytes())
        .with_context(|| format!("cannot write the calibration {}", path.display()))
}

/// Writes `rheology.csv` and `rheology.png` into `dir`.
pub fn write_outputs(results: &[SampleResult], dir: &std::path::Path) -> anyhow::Result<()> {
    crate::output::write_lines(dir, "rheology.csv", &csv_lines(results))?;
    chart(results, &dir.join("rheology.png"))
}

/// The chart: G' and G'' against frequency per sample, the relaxation curves, and the
/// moduli, relaxation time and tan delta against connections (log-log panels, as every
/// bench chart; values at or below zero are left out).
fn chart(results: &[SampleResult], path: &std::path::Path) -> anyhow::Result<()> {
    use super::charts::{Panel, Series, draw, palette};
    use plotters::style::RGBColor;
    let per_sample = |f: &dyn Fn(&SampleResult) -> Vec<(f64, f64)>| -> Vec<Series> {
        results
            .iter()
            .enumerate()
            .map(|(i, r)| Series {
                name: if r.spec.melted {
                    "melted".into()
                } else {
                    format!("{} connections", r.spec.connections)
                },
                points: f(r),
                color: palette(i),
                joined: true,
                emphasis: false,
            })
            .collect()
    };
    let solid: Vec<&SampleResult> = results.iter().filter(|r| !r.spec.melted).collect();
    let against_c = |name: &str, i: usize, f: &dyn Fn(&SampleResult) -> Option<f64>| Series {
        name: name.into(),
        points: solid
            .iter()
            .filter_map(|r| f(r).map(|v| (r.spec.connections as f64, v)))
            .collect(),
        color: palette(i),
        joined: true,
        emphasis: false,
    };
    // The sweep panels: each sample's measurable points joined; every point past the
    // inertia limit (its corrected value where that is positive) grey and unjoined.
    let sweep_panel = |title: &str, y: &str, value: fn(&Oscillation) -> f64| {
        let mut series = per_sample(&|r| {
            r.sweep
                .iter()
                .filter(|o| o.measurable)
                .map(|o| (o.omega_rad_s, value(o)))
                .collect()
        });
        series.push(Series {
            name: "not measurable (sample inertia)".into(),
            points: results
                .iter()
                .flat_map(|r| r.sweep.iter().filter(|o| !o.measurable))
                .map(|o| (o.omega_rad_s, value(o)))
                .collect(),
            color: RGBColor(175, 175, 175),
            joined: false,
            emphasis: false,
        });
        Panel {
            title: title.into(),
            x_label: "angular frequency, rad/s".into(),
            y_label: y.into(),
            series,
        }
    };
    let panels = vec![
        sweep_panel(
            "storage modulus G' (inertia corrected; grey: not measurable)",
            "G', Pa",
            |o| o.storage_pa,
        ),
        sweep_panel(
            "loss modulus G'' (inertia corrected; grey: not measurable)",
            "G'', Pa",
            |o| o.loss_pa,
        ),
        Panel {
            title: "stress relaxation G(t) after a 2 % ramped step".into(),
            x_label: "time since the ramp, s".into(),
            y_label: "G(t), Pa".into(),
            series: per_sample(&|r| {
                r.relaxation
                    .t
                    .iter()
                    .zip(&r.relaxation.v)
                    .skip(1)
                    .map(|(&t, &g)| (t, g))
                    .collect()
            }),
        },
        Panel {
            title: "moduli against connections".into(),
            x_label: "connections per bead".into(),
            y_label: "modulus, Pa".into(),
            series: vec![
                against_c("equilibrium G_e", 0, &|r| r.equilibrium_pa()),
                against_c("instantaneous G_0", 1, &|r| r.instantaneous_pa()),
                against_c("G' at the lowest measurable frequency", 2, &|r| {
                    measurable_points(r).first().map(|o| o.storage_pa)
                }),
            ],
        },
        Panel {
            title: "relaxation time against connections".into(),
            x_label: "connections per bead".into(),
            y_label: "time, s".into(),
            series: vec![
                against_c("tau (envelope)", 0, &|r| r.relaxation_time_s()),
                against_c("retardation tau_r (creep)", 1, &|r| {
                    r.creep_fit.as_ref().map(|f| f.params[2])
                }),
            ],
        },
        Panel {
            title: "tan delta against connections".into(),
            x_label: "connections per bead".into(),
            y_label: "tan delta".into(),
            series: vec![
                against_c("at the grid centre (where measurable)", 0, &|r| {
                    measurable_at(r, r.sweep.len() / 2).map(|o| o.tan_delta())
                }),
                against_c("lowest measurable frequency", 1, &|r| {
                    measurable_points(r).first().map(|o| o.tan_delta())
                }),
                against_c("highest measurable frequency", 2, &|r| {
                    measurable_points(r).last().map(|o| o.tan_delta())
                }),
            ],
        },
    ];
    draw(path, (1400, 1500), 2, &panels)
}
