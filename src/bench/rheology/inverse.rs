//! A material from targets: the measured relaxation curves turned round.
//!
//! The rheometer measures, for the yolk's stiffness k0 and damping c0, the equilibrium
//! modulus G_e(z) and the relaxation time tau(z) of each connection count z. Two scalings
//! carry them to other springs: G_e is proportional to the springs' stiffness (every force
//! in the network is), and tau, the decay time of the stress's envelope (the sample rings:
//! its shear modes are underdamped), to one over their damping (a mode's decay rate is its
//! dashpots' share of the mode's stiffness times its frequency squared, the stiffness
//! cancelling). The suggestion is the z, k and c closest to the measured material that
//! meet the targets, then a sample built with them is measured, and where that misses by
//! more than [`REFINE_ABOVE`] the damping is corrected by a secant (at most twice) and
//! measured again.

use super::{MaterialSpec, RheologyConfig, measure_relaxation, settled_sample};

/// The damping and stiffness may go this factor either side of the measured material's:
/// the range the scalings are trusted over (the modes stay underdamped).
pub const RANGE: f64 = 5.0;

/// A measurement that misses its target by more than this share gets one correction.
pub const REFINE_ABOVE: f64 = 0.05;

/// The longest hold the inverse measures with, s.
pub const MAX_HOLD_S: f64 = 20.0;

/// Corrections at most.
pub const REFINEMENTS: usize = 2;

/// One measured point of the curves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub connections: u32,
    pub equilibrium_pa: f64,
    pub relaxation_time_s: f64,
}

/// The measured curves and the springs they were measured with.
#[derive(Clone, Debug, PartialEq)]
pub struct Curves {
    pub stiffness_n_per_m: f32,
    pub damping_n_s_per_m: f32,
    pub points: Vec<Point>,
}

/// A suggested material and what the curves predict for it.
#[derive(Clone, Debug, PartialEq)]
pub struct Suggestion {
    pub spec: MaterialSpec,
    pub predicted_time_s: f64,
    pub predicted_modulus_pa: f64,
}

/// What a sample measured: its relaxation time and equilibrium modulus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measured {
    pub relaxation_time_s: f64,
    pub equilibrium_pa: f64,
}

/// Relaxation time and equilibrium modulus of a sample of `spec`.
pub fn measure(spec: &MaterialSpec, cfg: &RheologyConfig) -> anyhow::Result<Measured> {
    measure_if_fitted(spec, cfg)?.ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the relaxation curve has no decay to fit within its hold",
            spec.name
        )
    })
}

/// [`measure`], `None` where the relaxation curve has no fit (see `fit::physical`).
fn measure_if_fitted(
    spec: &MaterialSpec,
    cfg: &RheologyConfig,
) -> anyhow::Result<Option<Measured>> {
    let mut sample = settled_sample(spec, cfg, 1)?;
    let (_, fit, _) = measure_relaxation(&mut sample, cfg);
    Ok(fit.map(|fit| Measured {
        relaxation_time_s: fit.params[2],
        equilibrium_pa: fit.params[0],
    }))
}

/// Measures the curves: the yolk at each of `connections` (those whose relaxation has no
/// fit left out).
pub fn measure_curves(connections: &[u32], cfg: &RheologyConfig) -> anyhow::Result<Curves> {
    let mut points = Vec::new();
    let mut base = None;
    for &z in connections {
        let spec = MaterialSpec::yolk_with(z)?;
        base.get_or_insert((spec.stiffness_n_per_m, spec.damping_n_s_per_m));
        let Some(m) = measure_if_fitted(&spec, cfg)? else {
            continue;
        };
        points.push(Point {
            connections: z,
            equilibrium_pa: m.equilibrium_pa,
            relaxation_time_s: m.relaxation_time_s,
        });
    }
    let (k, c) = base.ok_or_else(|| anyhow::anyhow!("no connection counts to measure"))?;
    Ok(Curves {
        stiffness_n_per_m: k,
        damping_n_s_per_m: c,
        points,
    })
}

impl Curves {
    /// The points that make a solid: an equilibrium modulus above 5 % of the largest (a
    /// network below it is floppy, its plateau lost in its noise).
    fn solid(&self) -> impl Iterator<Item = &Point> {
        let top = self
            .points
            .iter()
            .map(|p| p.equilibrium_pa)
            .fold(0.0f64, f64::max);
        self.points
            .iter()
            .filter(move |p| p.equilibrium_pa > 0.05 * top && p.relaxation_time_s > 0.0)
    }

    /// The relaxation times the curves reach, s (damping within [`RANGE`]).
    pub fn time_range_s(&self) -> (f64, f64) {
        let (lo, hi) = self
            .solid()
            .map(|p| p.relaxation_time_s)
            .fold((f64::MAX, 0.0f64), |(a, b), t| (a.min(t), b.max(t)));
        (lo / RANGE, hi * RANGE)
    }

    /// The moduli the curves reach, Pa (stiffness within [`RANGE`]).
    pub fn modulus_range_pa(&self) -> (f64, f64) {
        let (lo, hi) = self
            .solid()
            .map(|p| p.equilibrium_pa)
            .fold((f64::MAX, 0.0f64), |(a, b), g| (a.min(g), b.max(g)));
        (lo / RANGE, hi * RANGE)
    }

    /// The material closest to the measured one (the least change of stiffness and
    /// damping, in log) that the curves say relaxes in `time_s` (and, given, has the
    /// equilibrium modulus `modulus_pa`); an error naming the reachable range otherwise.
    pub fn suggest(&self, time_s: f64, modulus_pa: Option<f64>) -> anyhow::Result<Suggestion> {
        let (k0, c0) = (self.stiffness_n_per_m as f64, self.damping_n_s_per_m as f64);
        let within = |v: f64, base: f64| v >= base / RANGE && v <= base * RANGE;
        let best = self
            .solid()
            .filter_map(|p| {
                let k = modulus_pa.map_or(k0, |g| k0 * g / p.equilibrium_pa);
                let c = c0 * p.relaxation_time_s / time_s;
                let cost = (k / k0).ln().abs() + (c / c0).ln().abs();
                (within(k, k0) && within(c, c0)).then_some((cost, p, k, c))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, p, k, c)) = best else {
            let (t0, t1) = self.time_range_s();
            let (g0, g1) = self.modulus_range_pa();
            anyhow::bail!(
                "--relaxation-time {time_s}{}: outside the measured range (allowed: {t0:.3} to {t1:.3} s, and a modulus of {g0:.0} to {g1:.0} Pa, with the stiffness and damping within {RANGE}x of the yolk's)",
                modulus_pa.map_or(String::new(), |g| format!(" --modulus {g}"))
            );
        };
        let mut spec = MaterialSpec::yolk_with(p.connections)?;
        spec.name = format!("c{}-suggested", p.connections);
        spec.stiffness_n_per_m = k as f32;
        spec.damping_n_s_per_m = c as f32;
        Ok(Suggestion {
            spec,
            predicted_time_s: time_s,
            predicted_modulus_pa: p.equilibrium_pa * k / k0,
        })
    }
}

/// The configuration the inverse measures with: `cfg` with its step held over at least
/// eight target times (so the plateau is reached; at most [`MAX_HOLD_S`]), for the curves and the suggestion alike
/// (the envelope's fit depends on the hold).
pub fn config_for(cfg: &RheologyConfig, time_s: f64) -> RheologyConfig {
    RheologyConfig {
        hold_s: cfg.hold_s.max(8.0 * time_s).min(MAX_HOLD_S.max(cfg.hold_s)),
        ..*cfg
    }
}

/// Measures a suggestion; where it misses the target time by more than [`REFINE_ABOVE`],
/// corrects the damping by a secant in log-log through the last two (damping, time) pairs
/// (the first of them the curves' own point, at the measured material's damping) and
/// measures again, at most [`REFINEMENTS`] times. Returns each material measured with its
/// measurement.
pub fn measure_suggestion(
    s: &Suggestion,
    curves: &Curves,
    cfg: &RheologyConfig,
) -> anyhow::Result<Vec<(MaterialSpec, Measured)>> {
    let mut spec = s.spec.clone();
    let base = curves
        .points
        .iter()
        .find(|p| p.connections == spec.connections)
        .map(|p| (curves.damping_n_s_per_m as f64, p.relaxation_time_s));
    let mut rounds = vec![(spec.clone(), measure(&spec, cfg)?)];
    let mut last = base;
    for _ in 0..REFINEMENTS {
        let (ref done, m) = rounds[rounds.len() - 1];
        let (c1, t1) = (done.damping_n_s_per_m as f64, m.relaxation_time_s);
        if (t1 / s.predicted_time_s - 1.0).abs() <= REFINE_ABOVE {
            break;
        }
        // tau ~ c^slope through the two points; -1 (the scaling) where they coincide.
        let slope = match last {
            Some((c0, t0)) if (c1 / c0).ln().abs() > 1e-3 && t1 > 0.0 && t0 > 0.0 => {
                ((t1 / t0).ln() / (c1 / c0).ln()).clamp(-4.0, -0.25)
            }
            _ => -1.0,
        };
        let c2 = c1 * (s.predicted_time_s / t1).powf(1.0 / slope);
        last = Some((c1, t1));
        spec.damping_n_s_per_m = c2 as f32;
        rounds.push((spec.clone(), measure(&spec, cfg)?));
    }
    Ok(rounds)
}
