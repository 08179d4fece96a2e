//! Real time by resolution: where the scene's bead count cannot keep real time on this
//! machine, the largest count that does, with the material held (a scene in physical
//! units is the same material at any count: the builder converts it for the springs it
//! makes; see `body::units`).
//!
//! The count is found by measuring, not guessed: the scene is built at its own count and
//! a few steps are timed on the simulation's own workers ([`probe`]); the count that the
//! measured cost allows ([`Probe::count_for_real_time`]) is built and timed in turn, until
//! one keeps real time. The step's cost is about proportional to the beads (a fixed number
//! of springs per bead), and the stable step of the symplectic integrators grows as the
//! beads get fewer (explicit Euler's is set by the retardation time, the same at any
//! count), so the measured one is what decides.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::session::{Session, Setup};

/// The share of the simulation's workers' wall time that the steps of one simulated second
/// may take for a count to count as real time. Beside a software GPU the step measured
/// alone runs about a quarter slower in the viewer (the rasterizer shares the caches and
/// the memory bus: 0.28-0.35 ms against 0.24 ms at 4000 beads on a 2-core EPYC), and the
/// rest is the margin for the panel, the window and the clock's jitter.
pub const STEP_BUDGET: f64 = 0.7;
/// Bead counts offered are multiples of this.
pub const COUNT_QUANTUM: u32 = 500;
/// Wall time each probe's timed steps take at most (after [`WARM_STEPS`]).
const PROBE_TIME: Duration = Duration::from_millis(150);
/// Steps run before the timing starts (the first step sizes the grids).
const WARM_STEPS: u64 = 3;
/// Fewest and most timed steps of a probe.
const PROBE_STEPS: (u64, u64) = (8, 400);
/// Counts tried at most after the scene's own.
const TRIES: usize = 4;

/// What one bead count costs here: the wall ms of one step on the simulation's workers and
/// the step it takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe {
    pub beads: u32,
    pub step_ms: f64,
    pub dt_s: f64,
}

impl Probe {
    /// Simulated seconds per wall second that the steps alone allow.
    pub fn step_limit(&self) -> f64 {
        if self.step_ms > 0.0 {
            self.dt_s * 1e3 / self.step_ms
        } else {
            f64::INFINITY
        }
    }

    /// Whether this count keeps real time here within [`STEP_BUDGET`].
    pub fn keeps_real_time(&self) -> bool {
        self.step_limit() * STEP_BUDGET >= 1.0
    }

    /// The count the measured cost allows, with the cost proportional to the beads: a
    /// multiple of [`COUNT_QUANTUM`], at least one quantum, never above this count.
    pub fn count_for_real_time(&self) -> u32 {
        self.count_up_to(self.beads)
    }

    /// [`Probe::count_for_real_time`], up to `cap` beads.
    pub fn count_up_to(&self, cap: u32) -> u32 {
        let fit = self.beads as f64 * self.step_limit() * STEP_BUDGET;
        let quanta = (fit / COUNT_QUANTUM as f64).floor();
        let n = if quanta.is_finite() {
            (quanta.max(1.0) as u32).saturating_mul(COUNT_QUANTUM)
        } else {
            cap
        };
        n.min(cap).max(COUNT_QUANTUM.min(self.beads))
    }
}

/// The viewer's choice: the scene's own count as measured, and the count it runs at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    pub scene: Probe,
    pub chosen: Probe,
}

impl Fit {
    /// Whether the viewer runs fewer beads than the scene's.
    pub fn reduced(&self) -> bool {
        self.chosen.beads < self.scene.beads
    }
}

/// Times the steps of `session`'s simulation on a pool of `threads` workers (as the live
/// viewer runs them). The session's state moves on: probe a session built for it.
pub fn probe(session: &mut Session, threads: usize) -> anyhow::Result<Probe> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()?;
    let sim = &mut session.sim;
    let step_ms = pool.install(|| {
        sim.run(WARM_STEPS);
        let t = Instant::now();
        let mut n = 0;
        while n < PROBE_STEPS.0 || (n < PROBE_STEPS.1 && t.elapsed() < PROBE_TIME) {
            sim.run(1);
            n += 1;
        }
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    });
    if let Some(why) = sim.halted() {
        anyhow::bail!("the probe's steps stopped: {why}");
    }
    Ok(Probe {
        beads: session.body.positions.len() as u32,
        step_ms,
        dt_s: sim.params.dt_s as f64,
    })
}

/// The largest count of `setup`'s scene whose steps keep real time here on `threads`
/// workers, found by [`probe`] (the scene's own count where it keeps real time). Counts are
/// tried down from the scene's; each is built on the CPU and dropped (the viewer builds the
/// one chosen). Call it only for a scene that is the same material at any count
/// ([`crate::scene::Scene::same_material_at_any_count`]).
pub fn fit(setup: &Setup, base: Option<&Path>, threads: usize) -> anyhow::Result<Fit> {
    let scene_setup = Setup {
        beads: None,
        ..setup.clone()
    };
    let mut s = Session::new(&scene_setup, base, None)?;
    let scene = probe(&mut s, threads)?;
    drop(s);
    let mut chosen = scene;
    for _ in 0..TRIES {
        if chosen.keeps_real_time() || chosen.beads <= COUNT_QUANTUM {
            break;
        }
        let n = chosen.count_for_real_time();
        if n >= chosen.beads {
            break;
        }
        let mut s = Session::new(
            &Setup {
                beads: Some(n),
                ..scene_setup.clone()
            },
            base,
            None,
        )?;
        chosen = probe(&mut s, threads)?;
    }
    // A count that keeps real time by a margin: the one its own cost allows, if larger
    // (the first estimate came from a count whose cost per bead may differ).
    let up = chosen.count_up_to(scene.beads);
    if chosen.keeps_real_time() && chosen.beads < scene.beads && up > chosen.beads {
        let mut s = Session::new(
            &Setup {
                beads: Some(up),
                ..scene_setup.clone()
            },
            base,
            None,
        )?;
        let p = probe(&mut s, threads)?;
        if p.keeps_real_time() {
            chosen = p;
        }
    }
    log::info!(
        "real time here: {} beads ({:.2} ms per step of {:.2e} s, steps alone ×{:.2}); the scene's {} beads: {:.2} ms per step, ×{:.2}",
        chosen.beads,
        chosen.step_ms,
        chosen.dt_s,
        chosen.step_limit(),
        scene.beads,
        scene.step_ms,
        scene.step_limit()
    );
    Ok(Fit { scene, chosen })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn probe_of(beads: u32, step_ms: f64, dt_s: f64) -> Probe {
        Probe {
            beads,
            step_ms,
            dt_s,
        }
    }

    #[test]
    fn the_count_for_real_time_scales_the_beads_by_the_measured_limit() {
        // 20 000 beads, 1.25 ms per step of 0.4 ms: the steps alone allow ×0.32; within
        // the budget 20 000 × 0.32 × 0.7 = 4480, down to a multiple of 500.
        let p = probe_of(20_000, 1.25, 4e-4);
        assert!((p.step_limit() - 0.32).abs() < 1e-12);
        assert!(!p.keeps_real_time());
        assert_eq!(p.count_for_real_time(), 4000);
        // 4000 beads at 0.25 ms: ×1.6 alone, ×1.12 within the budget: real time.
        let q = probe_of(4000, 0.25, 4e-4);
        assert!(q.keeps_real_time());
        assert_eq!(q.count_for_real_time(), 4000);
        // Up to the scene's count: 4000 × 1.6 × 0.7 = 4480, a multiple of 500 down.
        assert_eq!(q.count_up_to(20_000), 4000);
        assert_eq!(probe_of(4000, 0.2, 4e-4).count_up_to(20_000), 5500);
        assert_eq!(probe_of(4000, 0.01, 4e-4).count_up_to(20_000), 20_000);
        // A very slow machine: one quantum, never none; a count below one quantum stays.
        assert_eq!(probe_of(20_000, 500.0, 4e-4).count_for_real_time(), 500);
        assert_eq!(probe_of(300, 500.0, 4e-4).count_for_real_time(), 300);
        // No step timed: nothing to change.
        assert!(probe_of(20_000, 0.0, 4e-4).keeps_real_time());
        assert_eq!(probe_of(20_000, 0.0, 4e-4).count_for_real_time(), 20_000);
    }
}
