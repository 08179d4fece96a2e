//! A scripted live run of the window (`springbead bench interactive`): phases of drawn
//! frames with adaptive quality on or off, a record of every drawn frame, and each phase's
//! summary (frame-time percentiles, drawn fps, render scale, real-time factor, and whether
//! the body moved).

use std::fmt::Write as _;

/// One phase: `frames` drawn frames with adaptive quality `adaptive`, the camera turning
/// `orbit_deg` about the body each frame (0: still).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phase {
    pub frames: u64,
    pub adaptive: bool,
    pub orbit_deg: f32,
}

/// What a scripted run does.
#[derive(Clone, Debug, PartialEq)]
pub struct Script {
    pub phases: Vec<Phase>,
    /// Drive the sphere at this speed (m/s) towards the body's centre for this many
    /// simulated frames from the start.
    pub sphere_push: Option<(f32, u64)>,
}

impl Script {
    pub fn frames(&self) -> u64 {
        self.phases.iter().map(|p| p.frames).sum()
    }

    /// The phase of drawn frame `n` (0-based); the last one past the end.
    pub fn phase_of(&self, n: u64) -> usize {
        let mut end = 0;
        for (i, p) in self.phases.iter().enumerate() {
            end += p.frames;
            if n < end {
                return i;
            }
        }
        self.phases.len().saturating_sub(1)
    }
}

/// One drawn frame of a scripted run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    pub phase: usize,
    /// Wall ms since the frame before began (the first frame of a phase: its own time).
    pub frame_ms: f64,
    pub render_scale: f32,
    pub slices: u32,
    /// Wall seconds since the run began.
    pub wall_s: f64,
    /// The simulated frame drawn, its clock and steps.
    pub sim_frame: u64,
    pub sim_s: f64,
    pub steps: u64,
    /// Wall ms of the last simulated frame's steps over their count.
    pub step_ms: f64,
    pub steps_per_frame: u64,
    pub centroid_m: [f32; 3],
    pub sphere_m: Option<[f32; 3]>,
    /// This redraw's own stages, ms: the simulation's hand-over, the volume's upload and
    /// gradient, the slices, the panel, the way to the window.
    pub stages_ms: [f64; 6],
}

/// A phase's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSummary {
    pub phase: usize,
    pub adaptive: bool,
    pub orbit_deg: f32,
    pub frames: usize,
    pub frame_ms_p50: f64,
    pub frame_ms_p95: f64,
    /// 1000 / the median frame time.
    pub fps_p50: f64,
    /// Frames over the phase's wall time.
    pub fps_mean: f64,
    pub render_scale_p50: f32,
    pub slices_p50: u32,
    /// Simulated seconds per wall second over the phase.
    pub real_time_factor: f64,
    pub steps_per_s: f64,
    pub step_ms_p50: f64,
    pub steps_per_frame: u64,
    pub sim_frames: u64,
    /// How far the body's centroid moved over the phase, m.
    pub centroid_moved_m: f64,
    /// How far the sphere moved over the phase, m.
    pub sphere_moved_m: f64,
}

/// The `q`-quantile (0..1) of `xs` by the nearest rank; `NaN` when empty.
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((q.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d: f64 = (0..3).map(|i| (a[i] as f64 - b[i] as f64).powi(2)).sum();
    d.sqrt()
}

impl PhaseSummary {
    /// The summary of `phase` in `records` (`None` if it drew no frame).
    pub fn of(records: &[FrameRecord], phase: usize, p: &Phase) -> Option<Self> {
        let r: Vec<&FrameRecord> = records.iter().filter(|f| f.phase == phase).collect();
        let (first, last) = (*r.first()?, *r.last()?);
        let ms: Vec<f64> = r.iter().map(|f| f.frame_ms).collect();
        let p50 = quantile(&ms, 0.5);
        let wall = last.wall_s - first.wall_s;
        let per_s = |x: f64| if wall > 0.0 { x / wall } else { 0.0 };
        let scales: Vec<f64> = r.iter().map(|f| f.render_scale as f64).collect();
        let slices: Vec<f64> = r.iter().map(|f| f.slices as f64).collect();
        let step: Vec<f64> = r.iter().map(|f| f.step_ms).filter(|x| *x > 0.0).collect();
        Some(Self {
            phase,
            adaptive: p.adaptive,
            orbit_deg: p.orbit_deg,
            frames: r.len(),
            frame_ms_p50: p50,
            frame_ms_p95: quantile(&ms, 0.95),
            fps_p50: 1e3 / p50,
            fps_mean: per_s((r.len() - 1) as f64),
            render_scale_p50: quantile(&scales, 0.5) as f32,
            slices_p50: quantile(&slices, 0.5) as u32,
            real_time_factor: per_s(last.sim_s - first.sim_s),
            steps_per_s: per_s(last.steps.saturating_sub(first.steps) as f64),
            step_ms_p50: if step.is_empty() {
                0.0
            } else {
                quantile(&step, 0.5)
            },
            steps_per_frame: last.steps_per_frame,
            sim_frames: last.sim_frame.saturating_sub(first.sim_frame),
            centroid_moved_m: distance(first.centroid_m, last.centroid_m),
            sphere_moved_m: match (first.sphere_m, last.sphere_m) {
                (Some(a), Some(b)) => distance(a, b),
                _ => 0.0,
            },
        })
    }

    pub const CSV_HEADER: &'static str = "phase,adaptive_quality,orbit_deg_per_frame,frames,fps_p50,fps_mean,frame_ms_p50,frame_ms_p95,render_scale_p50,slices_p50,real_time_factor,steps_per_s,step_ms_p50,steps_per_frame,sim_frames,centroid_moved_m,sphere_moved_m";

    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{:.2},{:.2},{:.2},{:.2},{:.3},{},{:.4},{:.1},{:.4},{},{},{:.5},{:.5}",
            self.phase,
            if self.adaptive { "on" } else { "off" },
            self.orbit_deg,
            self.frames,
            self.fps_p50,
            self.fps_mean,
            self.frame_ms_p50,
            self.frame_ms_p95,
            self.render_scale_p50,
            self.slices_p50,
            self.real_time_factor,
            self.steps_per_s,
            self.step_ms_p50,
            self.steps_per_frame,
            self.sim_frames,
            self.centroid_moved_m,
            self.sphere_moved_m
        )
    }
}

/// Every drawn frame as CSV.
pub fn frames_csv(records: &[FrameRecord]) -> String {
    let mut out = String::from(
        "drawn,phase,frame_ms,render_scale,slices,wall_s,sim_frame,sim_time_s,steps,step_ms,centroid_x_m,centroid_y_m,centroid_z_m,ms_tick,ms_upload,ms_gradient,ms_slices,ms_panel,ms_window\n",
    );
    for (i, f) in records.iter().enumerate() {
        let _ = writeln!(
            out,
            "{i},{},{:.3},{:.3},{},{:.4},{},{:.6},{},{:.4},{:.6},{:.6},{:.6},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2}",
            f.phase,
            f.frame_ms,
            f.render_scale,
            f.slices,
            f.wall_s,
            f.sim_frame,
            f.sim_s,
            f.steps,
            f.step_ms,
            f.centroid_m[0],
            f.centroid_m[1],
            f.centroid_m[2],
            f.stages_ms[0],
            f.stages_ms[1],
            f.stages_ms[2],
            f.stages_ms[3],
            f.stages_ms[4],
            f.stages_ms[5]
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(phase: usize, frame_ms: f64, wall_s: f64, sim_s: f64, steps: u64) -> FrameRecord {
        FrameRecord {
            phase,
            frame_ms,
            render_scale: 0.5,
            slices: 48,
            wall_s,
            sim_frame: steps / 10,
            sim_s,
            steps,
            step_ms: 2.0,
            steps_per_frame: 10,
            centroid_m: [0.0, wall_s as f32, 0.0],
            sphere_m: Some([wall_s as f32, 0.0, 0.0]),
            stages_ms: [0.0; 6],
        }
    }

    #[test]
    fn the_percentiles_and_the_real_time_factor_of_a_phase() {
        assert_eq!(quantile(&[5.0, 1.0, 4.0, 2.0, 3.0], 0.5), 3.0);
        assert_eq!(quantile(&[5.0, 1.0, 4.0, 2.0, 3.0], 0.95), 5.0);
        assert!(quantile(&[], 0.5).is_nan());
        let mut r: Vec<FrameRecord> = (0..21)
            .map(|i| {
                rec(
                    0,
                    if i == 20 { 100.0 } else { 40.0 },
                    i as f64 * 0.04,
                    i as f64 * 0.01,
                    i * 10,
                )
            })
            .collect();
        r.push(rec(1, 10.0, 5.0, 0.0, 0));
        let p = Phase {
            frames: 21,
            adaptive: true,
            orbit_deg: 0.0,
        };
        let s = PhaseSummary::of(&r, 0, &p).expect("phase 0");
        assert_eq!(s.frames, 21);
        assert_eq!((s.frame_ms_p50, s.frame_ms_p95), (40.0, 40.0));
        assert!((s.fps_p50 - 25.0).abs() < 1e-9);
        // 0.2 simulated s over 0.8 wall s; 200 steps over 0.8 s.
        assert!((s.real_time_factor - 0.25).abs() < 1e-9);
        assert!((s.steps_per_s - 250.0).abs() < 1e-9);
        assert!((s.centroid_moved_m - 0.8).abs() < 1e-6);
        assert_eq!(s.sim_frames, 20);
        assert!(PhaseSummary::of(&r, 2, &p).is_none());
        let script = Script {
            phases: vec![Phase { frames: 3, ..p }, Phase { frames: 2, ..p }],
            sphere_push: None,
        };
        assert_eq!(script.frames(), 5);
        assert_eq!(
            (script.phase_of(2), script.phase_of(3), script.phase_of(9)),
            (0, 1, 1)
        );
    }
}
