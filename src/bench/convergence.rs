//! `springbead bench convergence`: convergence in space. The bunny scene (physical units, so
//! every bead count is the same material, only finer) at a ladder of bead counts, each run
//! measured four ways and compared with the finest run:
//!
//! 1. **the sag at rest**: the body settles on the floor under gravity with an added
//!    settling drag ([`ConvergenceConfig::settle_drag_n_s_per_m4`], a friction per volume,
//!    the same material at every size); the sag is the centroid's height above the body's
//!    lowest bead as built (the undeformed body resting on the floor) less its mean height
//!    over the floor in the last fifth of the settling time, m;
//! 2. **the lowest vibration frequency**: the body let go on the floor under gravity with
//!    the scene's own (light) damping rings about its rest; the frequency is that of the
//!    damped sinusoid c + e^(-λt)(a cos ωt + b sin ωt) fitted to its centroid height over
//!    the ringing run (its first two periods, 0.5 s) by least squares ([`fit_ring`]), Hz;
//! 3. **the poke's centroid travel** (`assets/demos/bunny_poke.toml` at that bead count,
//!    [`events::play_poke`]'s measure), m;
//! 4. **the peak force on the sphere** during the poke: at every frame, each bead within the
//!    sphere's radius plus half a bead spacing of its centre feels the body's own forces
//!    (all its springs, Hooke and dashpot; the histogram pressure; its weight). The sphere
//!    holds it with the normal force that cancels their part directed into the sphere,
//!    `N_i = max(0, -f_i · n_i)` (`n_i` the outward normal at the bead; the sphere is
//!    frictionless and its beads move with it, so their inertia is left out), and takes
//!    `-Σ N_i n_i` from the body; the peak is the largest magnitude over the frames (read at
//!    the end of every frame, 30 a second), N.
//!
//! Every size is built with several seeds (another random network of the same material
//! each); each quantity is the seeds' mean, with their spread. Each quantity's relative
//! difference from the finest size's mean, and the observed order of convergence p: the
//! least-squares slope of ln |difference| against ln(bead spacing) over the coarser sizes.
//! Cost per size: steps, wall-clock seconds and ms per step.

use std::time::Instant;

use glam::Vec3A;

use super::events::{self, PokeOutcome, centroid};
use crate::body::{self, Body};
use crate::scene::{Scene, registry};
use crate::session::{FrameSink, Replay, Session};
use crate::sim::Simulation;
use crate::sim::terms::TermId;

/// The poke demo, embedded so the bench runs from any folder.
pub const POKE_REPLAY_TOML: &str = include_str!("../../assets/demos/bunny_poke.toml");

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvergenceConfig {
    /// Bead counts, coarsest first; the last is the finest, the reference of the others.
    pub sizes: Vec<u32>,
    /// Builder seeds 1 to `seeds` at every size: each seed is another random network of
    /// the same material, and every quantity is their mean (and spread).
    pub seeds: u32,
    /// Simulated time of the settling run, s.
    pub settle_s: f64,
    /// The settling run's added drag per volume, N·s/m⁴ (the solver's `drag_n_s_per_m4`:
    /// each bead's drag is this times its volume, so the same at every size). Only the
    /// settling run has it; it changes the rest state not at all, only how fast it is
    /// reached.
    pub settle_drag_n_s_per_m4: f32,
    /// Simulated time of the free ringing run that gives the frequency, s: about two
    /// periods (later the centroid's ringing beats with other modes, and the one-mode fit
    /// reads a window-dependent mixture).
    pub ring_s: f64,
    /// Frames of the poke (`None`: the replay's own).
    pub poke_frames: Option<u64>,
}

impl ConvergenceConfig {
    /// The full ladder: 2500 to 40,000 beads, three seeds each.
    pub fn full() -> Self {
        Self {
            sizes: vec![2_500, 5_000, 10_000, 20_000, 40_000],
            seeds: 3,
            settle_s: 1.5,
            settle_drag_n_s_per_m4: DEFAULT_SETTLE_DRAG,
            ring_s: 0.5,
            poke_frames: None,
        }
    }

    /// The quick ladder: 1500 to 12,000 beads, the same runs.
    pub fn quick() -> Self {
        Self {
            sizes: vec![1_500, 3_000, 6_000, 12_000],
            ..Self::full()
        }
    }
}

/// The settling drag of the full and quick runs, N·s/m⁴: about critical damping,
/// 2 ρ ω, for the bunny's lowest mode (ρ = 1000 kg/m³, ω ≈ 2π × 4 Hz).
pub const DEFAULT_SETTLE_DRAG: f32 = 5.0e4;

/// One bead count and seed's measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeRun {
    /// Beads asked for.
    pub beads: u32,
    /// The builder's seed.
    pub seed: u64,
    /// Beads the body has.
    pub beads_built: usize,
    /// The body's bead spacing, m.
    pub spacing_m: f64,
    /// The poke's (the scene's own automatic) time step, s.
    pub dt_s: f64,
    /// Steps of the three runs together.
    pub steps: u64,
    /// Wall-clock seconds of the three runs together (the building not included).
    pub wall_s: f64,
    /// Wall-clock seconds building the three bodies.
    pub build_s: f64,
    /// Centroid height as built, m.
    pub rest_height_m: f64,
    /// The sag at rest, m (see the module docs).
    pub sag_m: f64,
    /// The settling run's centroid speed over its last fifth (the least-squares slope of
    /// its height), m/s: how far from settled the sag was read (negative: still sinking).
    pub settle_drift_m_s: f64,
    /// The lowest vibration frequency, Hz (NaN where the fit failed).
    pub frequency_hz: f64,
    /// The ringing's fitted decay rate, 1/s.
    pub ring_decay_per_s: f64,
    /// The fit's RMS residual over the ringing's RMS (see [`RingFit::residual_share`]).
    pub ring_fit_residual: f64,
    /// The poke's centroid travel, m.
    pub poke_travel_m: f64,
    /// The peak force on the sphere during the poke, N.
    pub peak_force_n: f64,
    /// The frame of that peak.
    pub peak_force_frame: u64,
    /// Springs the poke cut.
    pub springs_cut: u64,
}

impl SizeRun {
    /// Wall-clock ms per step over the three runs.
    pub fn ms_per_step(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.wall_s * 1e3 / self.steps as f64
        }
    }

    /// The four measured quantities, in [`QUANTITIES`] order.
    pub fn quantities(&self) -> [f64; 4] {
        [
            self.sag_m,
            self.frequency_hz,
            self.poke_travel_m,
            self.peak_force_n,
        ]
    }

    /// The header of `convergence_seeds.csv`.
    pub const CSV_HEADER: &'static str = "beads,seed,beads_built,spacing_m,dt_s,steps,wall_s,build_s,ms_per_step,rest_height_m,sag_m,settle_drift_m_s,frequency_hz,ring_decay_per_s,ring_fit_residual,poke_travel_m,peak_force_n,peak_force_frame,springs_cut";

    /// Its line of `convergence_seeds.csv`.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{:.6e},{:.6e},{},{:.3},{:.3},{:.4},{:.6e},{:.6e},{:.3e},{:.6e},{:.4},{:.4},{:.6e},{:.6e},{},{}",
            self.beads,
            self.seed,
            self.beads_built,
            self.spacing_m,
            self.dt_s,
            self.steps,
            self.wall_s,
            self.build_s,
            self.ms_per_step(),
            self.rest_height_m,
            self.sag_m,
            self.settle_drift_m_s,
            self.frequency_hz,
            self.ring_decay_per_s,
            self.ring_fit_residual,
            self.poke_travel_m,
            self.peak_force_n,
            self.peak_force_frame,
            self.springs_cut
        )
    }
}

/// The measured quantities' names (CSV columns: `NAME_UNIT`, `NAME_sd`, `NAME_rel_diff`),
/// units and titles.
pub const QUANTITIES: [(&str, &str, &str); 4] = [
    ("sag", "m", "sag at rest"),
    ("frequency", "hz", "lowest frequency"),
    ("poke_travel", "m", "poke's centroid travel"),
    ("peak_force", "n", "peak force on the sphere"),
];

/// One bead count over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeResult {
    pub beads: u32,
    /// One run per seed.
    pub seeds: Vec<SizeRun>,
}

impl SizeResult {
    fn mean_of(&self, f: impl Fn(&SizeRun) -> f64) -> f64 {
        self.seeds.iter().map(&f).sum::<f64>() / self.seeds.len().max(1) as f64
    }

    /// The seeds' mean of quantity `q` (an index of [`QUANTITIES`]).
    pub fn mean(&self, q: usize) -> f64 {
        self.mean_of(|r| r.quantities()[q])
    }

    /// The seeds' sample standard deviation of quantity `q` (0 for one seed).
    pub fn spread(&self, q: usize) -> f64 {
        let n = self.seeds.len();
        if n < 2 {
            return 0.0;
        }
        let m = self.mean(q);
        let ss: f64 = self
            .seeds
            .iter()
            .map(|r| (r.quantities()[q] - m).powi(2))
            .sum();
        (ss / (n - 1) as f64).sqrt()
    }

    /// Mean bead spacing, m.
    pub fn spacing_m(&self) -> f64 {
        self.mean_of(|r| r.spacing_m)
    }

    /// Mean time step, s.
    pub fn dt_s(&self) -> f64 {
        self.mean_of(|r| r.dt_s)
    }

    /// Steps of every seed's runs.
    pub fn steps(&self) -> u64 {
        self.seeds.iter().map(|r| r.steps).sum()
    }

    /// Wall-clock seconds of every seed's runs (building not included).
    pub fn wall_s(&self) -> f64 {
        self.seeds.iter().map(|r| r.wall_s).sum()
    }

    /// Wall-clock ms per step.
    pub fn ms_per_step(&self) -> f64 {
        let steps = self.steps();
        if steps == 0 {
            0.0
        } else {
            self.wall_s() * 1e3 / steps as f64
        }
    }

    /// Wall-clock ms per simulated second at this size's time step.
    pub fn cost_ms_per_sim_s(&self) -> f64 {
        self.ms_per_step() / self.dt_s()
    }
}

/// The whole ladder against its finest run.
#[derive(Clone, Debug, PartialEq)]
pub struct Convergence {
    pub sizes: Vec<SizeResult>,
    pub config: ConvergenceConfig,
    /// The CPU it ran on (`speed::CpuInfo`'s model) and its vector extensions.
    pub cpu: String,
    pub simd: String,
    /// Rayon threads.
    pub threads: usize,
}

impl Convergence {
    /// The finest size (the last).
    pub fn finest(&self) -> Option<&SizeResult> {
        self.sizes.last()
    }

    /// Size `i`'s relative difference from the finest in quantity `q` (an index of
    /// [`QUANTITIES`]), of the seeds' means: (value - finest) / |finest|, signed; 0 for the
    /// finest itself.
    pub fn relative_difference(&self, i: usize, q: usize) -> f64 {
        let (Some(size), Some(finest)) = (self.sizes.get(i), self.finest()) else {
            return f64::NAN;
        };
        let (v, f) = (size.mean(q), finest.mean(q));
        (v - f) / f.abs()
    }

    /// Size `i`'s seed spread of quantity `q` relative to its mean: sd / |mean|.
    pub fn relative_spread(&self, i: usize, q: usize) -> f64 {
        self.sizes
            .get(i)
            .map_or(f64::NAN, |s| s.spread(q) / s.mean(q).abs())
    }

    /// The coarser sizes' (spacing, |relative difference|) of quantity `q`, where finite
    /// and nonzero.
    fn difference_points(&self, q: usize) -> Vec<(f64, f64)> {
        (0..self.sizes.len().saturating_sub(1))
            .map(|i| {
                (
                    self.sizes[i].spacing_m(),
                    self.relative_difference(i, q).abs(),
                )
            })
            .filter(|(h, d)| d.is_finite() && *d > 0.0 && *h > 0.0)
            .collect()
    }

    /// The observed order of convergence of quantity `q`: the least-squares slope of
    /// ln |difference| against ln(spacing) over the sizes coarser than the finest with a
    /// finite, nonzero difference (NaN with fewer than two).
    pub fn order(&self, q: usize) -> f64 {
        let pts: Vec<(f64, f64)> = self
            .difference_points(q)
            .iter()
            .map(|(h, d)| (h.ln(), d.ln()))
            .collect();
        slope(&pts)
    }

    /// The observed order from successive sizes instead, which needs no converged
    /// reference: the least-squares slope of ln |mean(i + 1) - mean(i)| against ln(spacing
    /// of i) (NaN with fewer than two finite, nonzero steps). Where this is near zero or
    /// negative while [`Convergence::order`] is positive, the differences from the finest
    /// shrink only because the finest is the reference: the quantity still drifts.
    pub fn successive_order(&self, q: usize) -> f64 {
        let pts: Vec<(f64, f64)> = self
            .sizes
            .windows(2)
            .filter_map(|w| {
                let (d, h) = ((w[1].mean(q) - w[0].mean(q)).abs(), w[0].spacing_m());
                (d.is_finite() && d > 0.0 && h > 0.0).then(|| (h.ln(), d.ln()))
            })
            .collect();
        slope(&pts)
    }

    /// `convergence.csv`: a header and one line per size (the seeds' means and spreads).
    pub fn csv_lines(&self) -> Vec<String> {
        let mut header = "beads,seeds,beads_built,spacing_m,dt_s,steps,wall_s,build_s,ms_per_step,cost_ms_per_sim_s".to_string();
        for (q, unit, _) in QUANTITIES {
            header.push_str(&format!(",{q}_{unit},{q}_sd,{q}_rel_diff,{q}_rel_sd"));
        }
        header.push_str(
            ",settle_drift_m_s,ring_decay_per_s,ring_fit_residual,springs_cut,cpu,simd,threads",
        );
        let mut lines = vec![header];
        for (i, s) in self.sizes.iter().enumerate() {
            let mut l = format!(
                "{},{},{:.0},{:.6e},{:.6e},{},{:.3},{:.3},{:.4},{:.1}",
                s.beads,
                s.seeds.len(),
                s.mean_of(|r| r.beads_built as f64),
                s.spacing_m(),
                s.dt_s(),
                s.steps(),
                s.wall_s(),
                s.mean_of(|r| r.build_s) * s.seeds.len() as f64,
                s.ms_per_step(),
                s.cost_ms_per_sim_s()
            );
            for q in 0..QUANTITIES.len() {
                l.push_str(&format!(
                    ",{:.6e},{:.3e},{:.4e},{:.4e}",
                    s.mean(q),
                    s.spread(q),
                    self.relative_difference(i, q),
                    self.relative_spread(i, q)
                ));
            }
            l.push_str(&format!(
                ",{:.3e},{:.4},{:.4},{:.1},{},{},{}",
                s.mean_of(|r| r.settle_drift_m_s),
                s.mean_of(|r| r.ring_decay_per_s),
                s.mean_of(|r| r.ring_fit_residual),
                s.mean_of(|r| r.springs_cut as f64),
                self.cpu,
                self.simd,
                self.threads
            ));
            lines.push(l);
        }
        lines
    }

    /// `convergence_seeds.csv`: one line per size and seed.
    pub fn seed_lines(&self) -> Vec<String> {
        let mut lines = vec![SizeRun::CSV_HEADER.to_string()];
        lines.extend(
            self.sizes
                .iter()
                .flat_map(|s| s.seeds.iter().map(SizeRun::csv_row)),
        );
        lines
    }

    /// `convergence_orders.csv`: each quantity's observed order, the points it rests on, and
    /// the order from successive sizes.
    pub fn order_lines(&self) -> Vec<String> {
        let mut lines = vec!["quantity,order_p,points,order_p_successive".to_string()];
        for (q, (name, _, _)) in QUANTITIES.iter().enumerate() {
            lines.push(format!(
                "{name},{:.3},{},{:.3}",
                self.order(q),
                self.difference_points(q).len(),
                self.successive_order(q)
            ));
        }
        lines
    }
}

/// Least-squares slope of y against x (NaN for fewer than two distinct x).
pub fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return f64::NAN;
    }
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (x, y) in pts {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
    }
    if sxx > 0.0 { sxy / sxx } else { f64::NAN }
}

/// The bunny scene at `beads` built with `seed`, without its sphere (the rest runs have no
/// obstacle but the floor).
pub fn rest_scene(beads: u32, seed: u64) -> anyhow::Result<Scene> {
    let mut scene = registry::scene("bunny")?;
    scene.beads = beads;
    scene.seed = seed;
    scene.sphere = None;
    Ok(scene)
}

/// The centroid height of every `every`-th step of a run: (time s, height m).
pub type HeightSeries = Vec<(f64, f64)>;

/// What a rest run (settling or ringing) gave.
pub struct RestRun {
    pub series: HeightSeries,
    /// Centroid height as built above the body's lowest bead, plus the floor's height: the
    /// height the undeformed body's centroid would have resting on the floor, m. (The
    /// lattice puts the lowest beads up to a spacing above the mesh's bottom, so the
    /// centroid as built would add a fall of the order of the spacing to the sag.)
    pub start_height_m: f64,
    pub steps: u64,
    pub wall_s: f64,
    pub dt_s: f64,
    pub body: Body,
}

/// Builds `scene` and runs it for `seconds` (its own integrator and automatic step),
/// recording the centroid height after every step.
pub fn rest_run(scene: &Scene, seconds: f64) -> anyhow::Result<(RestRun, f64)> {
    let t_build = Instant::now();
    let body = body::build(scene)?;
    let mut sim = Simulation::for_scene(scene, &body, scene.solver.integrator)?;
    let build_s = t_build.elapsed().as_secs_f64();
    let dt = sim.params.dt_s as f64;
    let steps = (seconds / dt).ceil() as u64;
    let lowest = sim
        .state
        .pos
        .iter()
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min);
    let floor = scene.floor.map_or(0.0, |f| f.height_m);
    let start_height_m = (centroid(&sim.state.pos).y - lowest + floor) as f64;
    let mut series = Vec::with_capacity(steps as usize);
    let t = Instant::now();
    sim.run_with(steps, |s, sim| {
        series.push((s as f64 * dt, mean_height(&sim.state.pos)));
    });
    let wall_s = t.elapsed().as_secs_f64();
    anyhow::ensure!(
        sim.halted().is_none() && sim.finite(),
        "{} beads: the rest run did not stay finite ({:?})",
        scene.beads,
        sim.halted()
    );
    Ok((
        RestRun {
            series,
            start_height_m,
            steps: sim.steps,
            wall_s,
            dt_s: dt,
            body,
        },
        build_s,
    ))
}

/// The beads' mean height, m, summed in f64.
fn mean_height(pos: &[Vec3A]) -> f64 {
    if pos.is_empty() {
        return f64::NAN;
    }
    pos.iter().map(|p| p.y as f64).sum::<f64>() / pos.len() as f64
}

/// The mean of the series' values over its last `share` of time.
pub fn tail_mean(series: &HeightSeries, share: f64) -> f64 {
    let Some(&(end, _)) = series.last() else {
        return f64::NAN;
    };
    let from = end * (1.0 - share);
    let tail: Vec<f64> = series
        .iter()
        .filter(|(t, _)| *t >= from)
        .map(|(_, y)| *y)
        .collect();
    tail.iter().sum::<f64>() / tail.len().max(1) as f64
}

/// A damped sinusoid fitted to a series: y(t) ≈ c + e^(-λ t) (a cos ω t + b sin ω t).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RingFit {
    /// ω / 2π, Hz.
    pub frequency_hz: f64,
    /// λ, 1/s.
    pub decay_per_s: f64,
    /// c, the level it rings about.
    pub center: f64,
    /// sqrt(a² + b²), the amplitude at t = 0.
    pub amplitude: f64,
    /// RMS residual of the fit over the RMS of y - c: 0 for a pure damped sinusoid.
    pub residual_share: f64,
}

/// The least-squares fit of one damped sinusoid to `series` (times in s): for each (ω, λ)
/// the best (c, a, b) by linear least squares; ω searched over 0.5 to 50 Hz and λ over 0 to
/// 30 1/s on a grid, then refined by halving the grid steps around the best. `None` for
/// fewer than ten points or no fit.
pub fn fit_ring(series: &HeightSeries) -> Option<RingFit> {
    if series.len() < 10 {
        return None;
    }
    let sse = |w: f64, l: f64| -> Option<(f64, [f64; 3])> {
        // Normal equations of the three basis functions.
        let mut m = [[0.0f64; 3]; 3];
        let mut r = [0.0f64; 3];
        for &(t, y) in series {
            let e = (-l * t).exp();
            let f = [1.0, e * (w * t).cos(), e * (w * t).sin()];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += f[i] * f[j];
                }
                r[i] += f[i] * y;
            }
        }
        let x: [f64; 3] = crate::bench::rheology::fit::solve(m.concat(), r.to_vec())?
            .try_into()
            .ok()?;
        let mut s = 0.0;
        for &(t, y) in series {
            let e = (-l * t).exp();
            let model = x[0] + e * (x[1] * (w * t).cos() + x[2] * (w * t).sin());
            s += (y - model) * (y - model);
        }
        s.is_finite().then_some((s, x))
    };
    let tau = std::f64::consts::TAU;
    let mut best: Option<(f64, f64, f64, [f64; 3])> = None;
    let consider = |w: f64, l: f64, best: &mut Option<(f64, f64, f64, [f64; 3])>| {
        if let Some((s, x)) = sse(w, l)
            && best.is_none_or(|b| s < b.0)
        {
            *best = Some((s, w, l, x));
        }
    };
    // A log grid in frequency (1 % apart), a linear one in decay.
    let mut f = 0.5;
    while f <= 50.0 {
        for k in 0..=15 {
            consider(tau * f, 2.0 * k as f64, &mut best);
        }
        f *= 1.01;
    }
    let (mut dw, mut dl) = (0.01, 1.0);
    for _ in 0..30 {
        let (_, w0, l0, _) = best?;
        for (i, j) in [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)] {
            let (w, l) = (w0 * (1.0 + i * dw), (l0 + j * dl).max(0.0));
            consider(w, l, &mut best);
        }
        dw *= 0.6;
        dl *= 0.6;
    }
    let (s, w, l, x) = best?;
    let n = series.len() as f64;
    let spread = (series.iter().map(|(_, y)| (y - x[0]).powi(2)).sum::<f64>() / n).sqrt();
    Some(RingFit {
        frequency_hz: w / tau,
        decay_per_s: l,
        center: x[0],
        amplitude: x[1].hypot(x[2]),
        residual_share: (s / n).sqrt() / spread,
    })
}

/// The force (N) the body puts on the sphere now (see the module docs, item 4): zero
/// without a sphere. `reach_m` is how far outside its surface a bead counts as touching.
pub fn sphere_force_n(sim: &Simulation, reach_m: f32) -> Vec3A {
    let p = sim.params;
    let Some(sphere) = p.sphere else {
        return Vec3A::ZERO;
    };
    let pos = &sim.state.pos;
    // Every term but the drag (a friction with the surroundings, not the body's):
    // springs, pressure, the liquid's terms and weight.
    let force = sim.forces_on(None, |t| t.id() != TermId::Drag);
    let limit = sphere.radius_m + reach_m;
    let mut on_sphere = glam::DVec3::ZERO;
    for (i, &x) in pos.iter().enumerate() {
        let d = x - sphere.center_m;
        let r = d.length();
        if r > limit || r <= 0.0 {
            continue;
        }
        let n = d / r;
        let f = force(i);
        let normal = (-f.dot(n)).max(0.0);
        on_sphere -= (n * normal).as_dvec3();
    }
    on_sphere.as_vec3a()
}

/// A frame sink that reads the force on the sphere at every frame and keeps the largest.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SphereForce {
    /// How far outside the sphere a bead counts as touching, m.
    pub reach_m: f32,
    /// The largest magnitude so far, N, and its frame.
    pub peak_n: f32,
    pub peak_frame: u64,
    /// Each frame's magnitude, N, and the body's centroid travel from the first frame, m.
    pub series: Vec<(u64, f32, f32)>,
    /// The centroid at the first frame, m.
    start: Option<Vec3A>,
}

impl SphereForce {
    /// A sink for a body of bead spacing `spacing_m` (beads within half a spacing count).
    pub fn for_spacing(spacing_m: f32) -> Self {
        Self {
            reach_m: 0.5 * spacing_m,
            ..Self::default()
        }
    }
}

impl FrameSink for SphereForce {
    fn frame(&mut self, session: &mut Session) -> anyhow::Result<()> {
        let f = sphere_force_n(&session.sim, self.reach_m).length();
        let c = centroid(&session.sim.state.pos);
        let travel = c.distance(*self.start.get_or_insert(c));
        self.series.push((session.frame, f, travel));
        if f > self.peak_n {
            self.peak_n = f;
            self.peak_frame = session.frame;
        }
        Ok(())
    }
}

/// Plays a poke session to its end ([`events::play_poke`] is this), reading the force on
/// the sphere at every frame: the outcome with its peak force filled, and the sink.
pub fn play_poke_with_force(
    session: &mut Session,
    frames: u64,
) -> anyhow::Result<(PokeOutcome, SphereForce)> {
    let start = centroid(&session.sim.state.pos);
    let mut sink = SphereForce::for_spacing(session.body.spacing_m);
    session.run(frames, &mut sink, "poke")?;
    let s = &session.sim.state;
    let speeds: Vec<f32> = s.vel.iter().map(|v| v.length()).collect();
    Ok((
        PokeOutcome {
            centroid_travel_m: centroid(&s.pos).distance(start),
            p99_speed_m_s: events::quantile(speeds, 0.99),
            peak_sphere_force_n: sink.peak_n,
            springs_cut_share: {
                let t = session.sim.table();
                let all = t.alive() as f64 + session.sim.springs_cut as f64;
                (session.sim.springs_cut as f64 / all.max(1.0)) as f32
            },
        },
        sink,
    ))
}

/// The poke demo at `beads`, built with `seed`.
pub fn poke_session(beads: u32, seed: u64) -> anyhow::Result<(Session, u64)> {
    let mut replay = Replay::from_toml(POKE_REPLAY_TOML, "assets/demos/bunny_poke.toml", None)?;
    replay.setup.beads = Some(beads);
    replay.setup.seed = Some(seed);
    let frames = replay.frames;
    Ok((Session::for_replay(&replay, None)?, frames))
}

/// Every series a size's runs recorded, for `convergence_series.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// (beads, seed, run name, time s, value): the settling and ringing runs' centroid
    /// height (m) at every tenth step, the poke's sphere force (N) and centroid travel (m)
    /// at every frame.
    pub rows: Vec<(u32, u64, &'static str, f64, f64)>,
}

/// Measures one bead count built with one seed.
pub fn measure(
    beads: u32,
    seed: u64,
    cfg: &ConvergenceConfig,
    series: &mut Series,
) -> anyhow::Result<SizeRun> {
    // 1. The sag: settled with the drag.
    let mut scene = rest_scene(beads, seed)?;
    scene.solver.drag_n_s_per_m4 = Some(cfg.settle_drag_n_s_per_m4);
    scene.solver.drag_n_s_per_m = 0.0;
    let (settle, build_settle) = rest_run(&scene, cfg.settle_s)?;
    let rest = tail_mean(&settle.series, 0.2);
    let sag = settle.start_height_m - rest;
    let tail_from = cfg.settle_s * 0.8;
    let tail: Vec<(f64, f64)> = settle
        .series
        .iter()
        .copied()
        .filter(|(t, _)| *t >= tail_from)
        .collect();
    let settle_drift_m_s = slope(&tail);
    // 2. The ringing, with the scene's own damping.
    let scene = rest_scene(beads, seed)?;
    let (ring, build_ring) = rest_run(&scene, cfg.ring_s)?;
    // Every fourth step is plenty for a mode of a few Hz.
    let sampled: HeightSeries = ring.series.iter().step_by(4).copied().collect();
    let fit = fit_ring(&sampled);
    for (name, run) in [("settle", &settle), ("ring", &ring)] {
        series.rows.extend(
            run.series
                .iter()
                .step_by(10)
                .map(|&(t, y)| (beads, seed, name, t, y)),
        );
    }
    // 3 and 4. The poke.
    let t_build = Instant::now();
    let (mut session, frames) = poke_session(beads, seed)?;
    let build_poke = t_build.elapsed().as_secs_f64();
    let frames = cfg.poke_frames.unwrap_or(frames);
    let steps_before = session.sim.steps;
    let t = Instant::now();
    let (poke, force) = play_poke_with_force(&mut session, frames)?;
    let poke_wall = t.elapsed().as_secs_f64();
    anyhow::ensure!(
        session.sim.halted().is_none() && session.sim.finite(),
        "{beads} beads: the poke did not stay finite ({:?})",
        session.sim.halted()
    );
    let frame_s = session.setup.frame_time_s as f64;
    for &(k, f, travel) in &force.series {
        let t = k as f64 * frame_s;
        series.rows.push((beads, seed, "poke_force", t, f as f64));
        series
            .rows
            .push((beads, seed, "poke_travel", t, travel as f64));
    }
    Ok(SizeRun {
        beads,
        seed,
        beads_built: session.body.positions.len(),
        spacing_m: session.body.spacing_m as f64,
        dt_s: session.sim.params.dt_s as f64,
        steps: settle.steps + ring.steps + (session.sim.steps - steps_before),
        wall_s: settle.wall_s + ring.wall_s + poke_wall,
        build_s: build_settle + build_ring + build_poke,
        rest_height_m: settle.start_height_m,
        sag_m: sag,
        settle_drift_m_s,
        frequency_hz: fit.map_or(f64::NAN, |f| f.frequency_hz),
        ring_decay_per_s: fit.map_or(f64::NAN, |f| f.decay_per_s),
        ring_fit_residual: fit.map_or(f64::NAN, |f| f.residual_share),
        poke_travel_m: poke.centroid_travel_m as f64,
        peak_force_n: poke.peak_sphere_force_n as f64,
        peak_force_frame: force.peak_frame,
        springs_cut: session.sim.springs_cut,
    })
}

/// Runs the ladder; `progress` hears a line per size and seed.
pub fn run(
    cfg: &ConvergenceConfig,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<(Convergence, Series)> {
    anyhow::ensure!(
        cfg.sizes.len() >= 2 && cfg.sizes.iter().all(|&n| n > 0) && cfg.seeds >= 1,
        "convergence needs two or more bead counts above zero and a seed, got {:?} and {} seeds",
        cfg.sizes,
        cfg.seeds
    );
    let cpu = super::speed::CpuInfo::detect();
    let mut series = Series::default();
    let mut sizes = Vec::new();
    for &n in &cfg.sizes {
        let mut seeds = Vec::new();
        for seed in 1..=cfg.seeds as u64 {
            let r = measure(n, seed, cfg, &mut series)?;
            progress(&format!(
                "{n} beads, seed {seed}: spacing {:.4} m, dt {:.3e} s, {} steps in {:.1} s ({:.3} ms/step); sag {:.4e} m (drift {:.1e} m/s), frequency {:.3} Hz (decay {:.2}/s, residual {:.2}), poke travel {:.4} m, peak sphere force {:.1} N (frame {}), {} springs cut",
                r.spacing_m,
                r.dt_s,
                r.steps,
                r.wall_s,
                r.ms_per_step(),
                r.sag_m,
                r.settle_drift_m_s,
                r.frequency_hz,
                r.ring_decay_per_s,
                r.ring_fit_residual,
                r.poke_travel_m,
                r.peak_force_n,
                r.peak_force_frame,
                r.springs_cut
            ));
            seeds.push(r);
        }
        let size = SizeResult { beads: n, seeds };
        progress(&format!(
            "{n} beads, mean of {} seeds: sag {:.4e} ± {:.1e} m, frequency {:.3} ± {:.3} Hz, poke travel {:.4} ± {:.4} m, peak sphere force {:.1} ± {:.1} N; {:.3} ms/step",
            size.seeds.len(),
            size.mean(0),
            size.spread(0),
            size.mean(1),
            size.spread(1),
            size.mean(2),
            size.spread(2),
            size.mean(3),
            size.spread(3),
            size.ms_per_step()
        ));
        sizes.push(size);
    }
    Ok((
        Convergence {
            sizes,
            config: cfg.clone(),
            simd: cpu.simd(),
            cpu: cpu.model,
            threads: rayon::current_num_threads(),
        },
        series,
    ))
}

/// The accuracy bench's bunny rows (`accuracy.csv`): (integrator, cost ms per simulated s,
/// error, stable).
pub fn read_accuracy_bunny(
    path: &std::path::Path,
) -> anyhow::Result<Vec<(String, f64, f64, bool)>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| anyhow::anyhow!("{}: no column `{name}`", path.display()))
    };
    let (case, integ, error, cost, stable) = (
        col("case")?,
        col("integrator")?,
        col("error")?,
        col("cost_ms_per_sim_s")?,
        col("stable")?,
    );
    let mut rows = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        if f.get(case) != Some(&"bunny") {
            continue;
        }
        let num = |i: usize| {
            f.get(i)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        rows.push((
            f.get(integ).unwrap_or(&"").to_string(),
            num(cost),
            num(error),
            f.get(stable) == Some(&"true"),
        ));
    }
    Ok(rows)
}

/// Writes `convergence.csv`, `convergence_seeds.csv`, `convergence_orders.csv`,
/// `convergence_series.csv` and `convergence.png` into `dir`. The chart has three panels:
/// each quantity's |relative difference| from the finest run against the bead spacing (with
/// slopes 1 and 2 for reference); the seeds' spread (sd over the mean) against the spacing,
/// the noise those differences stand on; and the differences against the cost, CPU ms per
/// simulated second, where `accuracy` (the accuracy bench's bunny rows,
/// [`read_accuracy_bunny`]) adds the time-step ladder's errors on the same axes: error
/// against cost over space and time.
pub fn write_outputs(
    c: &Convergence,
    series: &Series,
    accuracy: Option<&[(String, f64, f64, bool)]>,
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    use super::charts::{Axes, Panel, Series as Line, draw_with_axes, palette, power_law};
    crate::output::write_lines(dir, "convergence.csv", &c.csv_lines())?;
    crate::output::write_lines(dir, "convergence_seeds.csv", &c.seed_lines())?;
    crate::output::write_lines(dir, "convergence_orders.csv", &c.order_lines())?;
    let mut s = vec!["beads,seed,run,t_s,value".to_string()];
    s.extend(
        series
            .rows
            .iter()
            .map(|(n, seed, run, t, v)| format!("{n},{seed},{run},{t:.5},{v:.7e}")),
    );
    crate::output::write_lines(dir, "convergence_series.csv", &s)?;

    let coarse = 0..c.sizes.len().saturating_sub(1);
    let quantity_lines = |x: &dyn Fn(&SizeResult) -> f64| -> Vec<Line> {
        QUANTITIES
            .iter()
            .enumerate()
            .map(|(q, (_, _, title))| Line {
                name: format!(
                    "{title} (p = {:.2}; successive {:.2})",
                    c.order(q),
                    c.successive_order(q)
                ),
                points: coarse
                    .clone()
                    .map(|i| (x(&c.sizes[i]), c.relative_difference(i, q).abs()))
                    .collect(),
                color: palette(q),
                joined: true,
                emphasis: false,
            })
            .collect()
    };
    let mut space = quantity_lines(&|r| r.spacing_m());
    // Reference slopes through the middle of the points.
    let all: Vec<(f64, f64)> = space.iter().flat_map(|l| l.points.clone()).collect();
    let xs: Vec<f64> = coarse.clone().map(|i| c.sizes[i].spacing_m()).collect();
    if let Some(anchor) = geometric_centre(&all) {
        for (k, p) in [(8, 1.0), (7, 2.0)] {
            space.push(Line {
                name: format!("slope {p}"),
                points: power_law(&xs, anchor, p),
                color: palette(k),
                joined: true,
                emphasis: false,
            });
        }
    }
    let spread: Vec<Line> = QUANTITIES
        .iter()
        .enumerate()
        .map(|(q, (_, _, title))| Line {
            name: title.to_string(),
            points: (0..c.sizes.len())
                .map(|i| (c.sizes[i].spacing_m(), c.relative_spread(i, q)))
                .collect(),
            color: palette(q),
            joined: true,
            emphasis: false,
        })
        .collect();
    // The orders are in the first panel's legend; the cost panel's stays short.
    let mut cost = quantity_lines(&|r| r.cost_ms_per_sim_s());
    for (l, (_, _, title)) in cost.iter_mut().zip(QUANTITIES) {
        l.name = format!("beads: {title}");
    }
    if let Some(rows) = accuracy {
        let mut kinds: Vec<&String> = rows.iter().map(|r| &r.0).collect();
        kinds.dedup();
        for (i, kind) in kinds.iter().enumerate() {
            cost.push(Line {
                name: format!("dt: {kind}"),
                points: rows
                    .iter()
                    .filter(|r| &&r.0 == kind && r.3)
                    .map(|r| (r.1, r.2))
                    .collect(),
                color: palette(4 + i),
                joined: true,
                emphasis: false,
            });
        }
    }
    let panels = vec![
        Panel {
            title: "space: |difference from the finest run|".into(),
            x_label: "bead spacing, m".into(),
            y_label: "relative difference".into(),
            series: space,
        },
        Panel {
            title: format!("spread over {} seeds (sd / mean)", c.config.seeds),
            x_label: "bead spacing, m".into(),
            y_label: "relative spread".into(),
            series: spread,
        },
        Panel {
            title: if accuracy.is_some() {
                "error against cost: beads, and time step (bunny)".into()
            } else {
                "error against cost: bead count".into()
            },
            x_label: "cost, CPU ms per simulated s".into(),
            y_label: "relative difference / error".into(),
            series: cost,
        },
    ];
    // Axes with room above the points for the legends (upper right).
    let span = |pts: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = pts
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
        (lo <= hi).then(|| {
            (
                10f64.powf(lo.log10().floor()),
                10f64.powf(hi.log10().ceil()),
            )
        })
    };
    // The spacing panels: the whole decades the spacings lie in (so the axis is labelled);
    // the cost panel a decade more to the right. Above the points, room for the legends.
    let axes: Vec<Option<Axes>> = panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (x0, x1) = span(&mut p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)))?;
            let (y0, y1) = span(&mut p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)))?;
            Some(Axes {
                x: x0..(if i < 2 { x1 } else { x1 * 10.0 }),
                y: y0..(y1 * if i < 2 { 100.0 } else { 1e3 }),
            })
        })
        .collect();
    draw_with_axes(&dir.join("convergence.png"), (1800, 600), 3, &panels, &axes)
}

/// The point at the mean of the logarithms of `pts`' positive coordinates.
fn geometric_centre(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let ok: Vec<&(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .collect();
    if ok.is_empty() {
        return None;
    }
    let n = ok.len() as f64;
    let lx = ok.iter().map(|p| p.0.ln()).sum::<f64>() / n;
    let ly = ok.iter().map(|p| p.1.ln()).sum::<f64>() / n;
    Some((lx.exp(), ly.exp()))
}
