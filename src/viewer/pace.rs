//! How far from real time the simulation runs, and what would bring it there.

use std::collections::VecDeque;

/// The simulation's clock at one finished frame, seen at wall time `wall_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mark {
    pub wall_s: f64,
    pub sim_s: f64,
    pub steps: u64,
}

/// The simulation's pace over a stretch of wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pace {
    /// Simulated seconds per wall second (1: real time).
    pub real_time_factor: f64,
    pub steps_per_s: f64,
    /// Wall ms one step took (the last frame's steps over their count).
    pub step_ms: f64,
    pub steps_per_frame: u64,
    /// Simulated seconds a frame stands for.
    pub frame_s: f64,
    pub beads: usize,
}

impl Pace {
    /// The pace between two marks, with the last frame's step cost.
    pub fn between(
        first: &Mark,
        last: &Mark,
        step_ms: f64,
        steps_per_frame: u64,
        frame_s: f64,
        beads: usize,
    ) -> Option<Self> {
        let wall = last.wall_s - first.wall_s;
        if wall <= 0.0 || last.steps < first.steps {
            return None;
        }
        Some(Self {
            real_time_factor: (last.sim_s - first.sim_s) / wall,
            steps_per_s: (last.steps - first.steps) as f64 / wall,
            step_ms,
            steps_per_frame,
            frame_s,
            beads,
        })
    }

    /// Wall ms the steps of one frame cost.
    pub fn frame_cost_ms(&self) -> f64 {
        self.step_ms * self.steps_per_frame as f64
    }

    /// The highest real-time factor the step cost allows (a frame's simulated time over
    /// the wall time of its steps); `None` before any step was timed.
    pub fn step_limit(&self) -> Option<f64> {
        let cost = self.frame_cost_ms();
        (cost > 0.0).then(|| self.frame_s * 1e3 / cost)
    }

    /// Below real time (by more than 5 %: the clock's own jitter).
    pub fn behind(&self) -> bool {
        self.real_time_factor < 0.95
    }

    /// The bead count whose steps fit in real time here, when this one's do not: the step
    /// cost scales with the beads (a fixed number of springs per bead), and a fifth of the
    /// time is left for everything else. A multiple of 500, at least 500.
    pub fn beads_for_real_time(&self) -> Option<u32> {
        let limit = self.step_limit()?;
        if limit >= 1.0 {
            return None;
        }
        let fit = self.beads as f64 * limit * 0.8;
        Some(((fit / 500.0).floor() as u32).max(1) * 500)
    }
}

/// Marks of the last `span_s` seconds of wall time, and the first ever.
#[derive(Clone, Debug, Default)]
pub struct PaceWindow {
    marks: VecDeque<Mark>,
    first: Option<Mark>,
    span_s: f64,
}

impl PaceWindow {
    pub fn new(span_s: f64) -> Self {
        Self {
            marks: VecDeque::new(),
            first: None,
            span_s,
        }
    }

    /// Adds a mark; a clock that went back (a reset, a rebuild) starts the window again.
    pub fn push(&mut self, m: Mark) {
        if self
            .marks
            .back()
            .is_some_and(|b| m.steps < b.steps || m.sim_s < b.sim_s)
        {
            self.marks.clear();
            self.first = None;
        }
        self.first.get_or_insert(m);
        self.marks.push_back(m);
        while self
            .marks
            .front()
            .is_some_and(|f| m.wall_s - f.wall_s > self.span_s && self.marks.len() > 2)
        {
            self.marks.pop_front();
        }
    }

    /// First and last marks of the window.
    pub fn recent(&self) -> Option<(Mark, Mark)> {
        Some((*self.marks.front()?, *self.marks.back()?))
    }

    /// First mark since the clock last started, and the last.
    pub fn whole(&self) -> Option<(Mark, Mark)> {
        Some((self.first?, *self.marks.back()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(wall_s: f64, sim_s: f64, steps: u64) -> Mark {
        Mark {
            wall_s,
            sim_s,
            steps,
        }
    }

    #[test]
    fn the_factor_is_simulated_over_wall_time_and_the_limit_is_the_step_cost() {
        // 84 steps of 2 ms per 1/30 s frame: 168 ms of steps per 33.3 ms simulated.
        let p = Pace::between(
            &mark(10.0, 1.0, 840),
            &mark(12.0, 1.4, 2520),
            2.0,
            84,
            1.0 / 30.0,
            20_000,
        )
        .expect("pace");
        assert!((p.real_time_factor - 0.2).abs() < 1e-12);
        assert!((p.steps_per_s - 840.0).abs() < 1e-9);
        assert!((p.frame_cost_ms() - 168.0).abs() < 1e-9);
        let limit = p.step_limit().expect("limit");
        assert!((limit - 1000.0 / 30.0 / 168.0).abs() < 1e-12);
        assert!(p.behind());
        // 20 000 × 0.198 × 0.8 = 3175: rounded down to 3000.
        assert_eq!(p.beads_for_real_time(), Some(3000));
        let fast = Pace { step_ms: 0.1, ..p };
        assert_eq!(fast.beads_for_real_time(), None);
        let tiny = Pace { beads: 100, ..p };
        assert_eq!(tiny.beads_for_real_time(), Some(500));
        assert_eq!(
            Pace::between(&mark(1.0, 0.0, 0), &mark(1.0, 0.1, 3), 1.0, 3, 0.1, 1),
            None
        );
    }

    #[test]
    fn the_window_keeps_its_span_and_starts_again_when_the_clock_goes_back() {
        let mut w = PaceWindow::new(1.0);
        for i in 0..30 {
            w.push(mark(i as f64 * 0.1, i as f64 * 0.01, i * 10));
        }
        let (a, b) = w.recent().expect("marks");
        assert!(b.wall_s - a.wall_s <= 1.0 + 1e-9 && b.wall_s - a.wall_s > 0.8);
        assert_eq!(w.whole().expect("marks").0.wall_s, 0.0);
        w.push(mark(3.1, 0.0, 0));
        assert_eq!(w.whole(), Some((mark(3.1, 0.0, 0), mark(3.1, 0.0, 0))));
    }
}
